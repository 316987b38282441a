//! chaomask-channel: the wire format and the transports that carry a
//! chaotic-masking stream (a sync signal and a masked signal per sample)
//! from transmitter to receiver.
//!
//! A stream is a [`Frame::Header`], Data frames of `[sync, masked]` pairs,
//! and a [`Frame::End`] with totals and a CRC. The same sans-IO frame code
//! serves TCP (a `tokio_util` codec), UDP (one frame per datagram) and WAV
//! files (the Header in a `cmsk` chunk).
//!
//! # Layout
//!
//! - [`frame`] — the versioned [`Frame`] type, its byte layout, bounds,
//!   [`Crc`] and the PCM16 quantiser. No I/O.
//! - [`codec`] — [`FrameCodec`], the `tokio_util::codec` shim over `frame`.
//! - [`endpoint`] — [`Endpoint`], parsed from `tcp://`, `udp://`, `file:`,
//!   `audio[:DEVICE]`.
//! - [`transport`] — [`FrameSender`] / [`FrameReceiver`] over the `tcp`,
//!   `udp` and `file` transports (and `audio`, cpal, with the `audio`
//!   feature), with their options and [`UdpStats`].
//! - [`impair`] — seeded channel impairments parsed from a spec such as
//!   `awgn:30dB;delay:0.5;loss:2%`: [`Impairments`] on sample pairs (sans-IO,
//!   allocation-free), [`PacketImpairer`] / [`PacketScheduler`] for datagrams,
//!   with their own [`ImpairError`].
//! - [`message`] — the message audio: [`MessageReader`] / [`MessageWriter`]
//!   for WAV files of any common PCM layout (mono `f64` in `[-1, 1]`), and the
//!   delay-compensated fixed-ratio [`Resampler`] to and from the simulation rate.
//! - [`analog`] — sans-IO framing for a sound card's two analog channels:
//!   preamble, in-band header, gain/DC/scale recovery, [`LevelMeter`].
//! - [`error`] — [`ChannelError`], the one transport error type.
//!
//! # Example
//!
//! ```
//! use bytes::BytesMut;
//! use chaomask_channel::{Data, Frame, SampleKind};
//!
//! let frame = Frame::Data(Data { seq: 0, first_sample: 0, format: SampleKind::F32,
//!                                pairs: vec![[0.5, -1.25]] });
//! let mut buf = BytesMut::new();
//! frame.encode(&mut buf);
//! assert_eq!(Frame::decode(&mut buf).unwrap(), Some(frame));
//! assert_eq!(Frame::decode(&mut buf).unwrap(), None); // nothing left
//! ```

#![warn(missing_docs)]

pub mod analog;
pub mod atomic;
pub mod codec;
pub mod endpoint;
pub mod error;
pub mod frame;
pub mod impair;
pub mod message;
mod riff;
pub mod shutdown;
pub mod transport;

pub use analog::{AnalogDecoder, AnalogEncoder, AnalogScale, LevelMeter, Levels};
pub use codec::FrameCodec;
pub use endpoint::Endpoint;
pub use error::ChannelError;
pub use frame::{
    Crc, Data, End, Frame, FrameError, Header, LinkDesign, MAX_FRAME_BYTES, MAX_PAIRS_PER_FRAME,
    MAX_PAYLOAD_BYTES, MessageKind, PAYLOAD_DIGEST_LEN, PayloadContent, PayloadDigest, PayloadInfo,
    SampleKind, VERSION, WireFormat, pcm16_quantize, pcm16_value,
};
pub use impair::{
    ImpairContext, ImpairError, ImpairErrorKind, ImpairSpec, Impairments, PacketFate,
    PacketImpairer, PacketImpairments, PacketScheduler, PerSignal, SampleImpairment,
};
pub use message::{
    MAX_MESSAGE_FRAMES, MessageReader, MessageWriter, Resampler, SampleFormat, WavInfo,
    read_message, read_message_from, resample_all,
};
pub use transport::{
    AudioDeviceInfo, AudioOptions, FileIntegrity, FrameReceiver, FrameSender, MeterFn, RecvOptions,
    SendOptions, UdpStats, format_audio_devices, list_audio_devices, negotiate_audio_rate,
    stderr_meter,
};
