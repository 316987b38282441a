//! The channel's transport tests, one test binary: TCP and UDP on
//! loopback ports the OS chooses, the transmission WAV file, and the
//! analogue (sound-card) path simulated without a sound card.

mod common;

mod analog;
mod tcp;
mod udp;
mod wav;
