//! chaomask-core: the numerics of chaotic masking with partial linear
//! feedback (Mistry, Dash & Tallur). Pure: no I/O, no async, no audio.
//!
//! # Layout
//! - [`params`]: the two-piece affine jerk oscillator's parameters, presets,
//!   circuit mapping and the TOML key file.
//! - [`system`]: dynamics as types: [`system::Jerk`] (master, slave),
//!   [`system::Coupled`] (master + slave), controller laws.
//! - [`stepper`]: fixed-step RK4 and the exact per-mode reference
//!   integrator with event location.
//! - [`design`]: mode matrices, eigenvalues, Routh–Hurwitz gain intervals,
//!   root loci.
//! - [`lyapunov`]: largest and conditional Lyapunov exponents.
//! - [`sync`]: the synchronisation experiment and envelope fit.
//! - [`link`]: the discrete-time transmitter/receiver maps at the sample clock.
//! - [`eavesdrop`]: the key-free and key-estimating attacks on a
//!   transmission's public signals.
//! - [`filter`]: linear-phase FIR band filters (post-filter, attacks).
//! - [`text`]: text framing as symbols.
//! - [`payload`]: the digital payload: Reed–Solomon, interleaving and Gray
//!   M-PAM levels, streaming (issue 13; every tx/rx payload).
//! - [`metrics`]: SNR, segmental SNR, correlation, bit errors.
//! - [`windows`]: synchronisation windows of a gain scan and its threshold.

#![warn(missing_docs)]

pub mod design;
pub mod eavesdrop;
pub mod error;
pub mod filter;
pub mod flow;
pub mod link;
pub mod lyapunov;
pub mod metrics;
pub mod orbit;
pub mod params;
pub mod payload;
pub mod stepper;
pub mod sync;
pub mod system;
pub mod text;
pub mod windows;

pub use error::CoreError;
pub use params::{Circuit, Key, Mode, Params};
pub use system::{ControlLaw, Gains};
