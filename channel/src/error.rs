//! [`ChannelError`]: everything that can go wrong moving frames through a
//! transport, each variant carrying the values a user needs to act on it.

use std::io;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use thiserror::Error;

use crate::frame::FrameError;

/// Errors from endpoints and transports.
#[derive(Debug, Error)]
pub enum ChannelError {
    #[error(
        "cannot parse endpoint {input:?}: {why} (expected tcp://HOST:PORT, udp://HOST:PORT, file:PATH.wav or audio[:DEVICE])"
    )]
    BadEndpoint { input: String, why: String },
    #[error(transparent)]
    Frame(#[from] FrameError),
    #[error("nobody is listening at {addr} (connection refused)")]
    ConnectionRefused { addr: String },
    #[error("cannot connect to {addr}: {source}")]
    Connect {
        addr: String,
        #[source]
        source: io::Error,
    },
    #[error("cannot bind {addr}: {source}")]
    Bind {
        addr: String,
        #[source]
        source: io::Error,
    },
    #[error(
        "no UDP stream arrived in {after:?}: {ignored} datagrams were ignored, the last because {last}"
    )]
    NoUdpStream {
        after: Duration,
        ignored: u64,
        last: String,
    },
    #[error("timed out after {after:?} while {during}")]
    Timeout {
        during: &'static str,
        after: Duration,
    },
    #[error("stream ended in the middle of a frame ({pending} bytes of it received)")]
    Truncated { pending: usize },
    #[error("peer closed the connection after {frames} frames, before the End frame")]
    ClosedMidStream { frames: u64 },
    #[error("UDP datagram from {from} is not exactly one frame: {why}")]
    BadDatagram { from: SocketAddr, why: String },
    #[error("{path}: file exists (use --force to replace it)")]
    FileExists { path: PathBuf },
    #[error("{path}: {source}")]
    File {
        path: PathBuf,
        #[source]
        source: io::Error,
    },
    #[error("{path}: not a usable chaomask WAV file: {why}")]
    BadWav { path: PathBuf, why: String },
    #[error(
        "{path}: WAV file is truncated: the data chunk declares {declared} bytes but only {available} are present"
    )]
    TruncatedWav {
        path: PathBuf,
        declared: u64,
        available: u64,
    },
    #[error("{}: {what}", path.display())]
    Checksum { path: PathBuf, what: String },
    /// A transmission file of 0 bytes: no stream in it.
    #[error("{}: the file is empty: no stream in it", path.display())]
    EmptyFile { path: PathBuf },
    #[error("{path}: WAV data would reach {bytes} bytes, beyond the 4 GiB RIFF limit")]
    WavTooLarge { path: PathBuf, bytes: u64 },
    #[error("{transport} cannot carry {what}")]
    Unsupported {
        transport: &'static str,
        what: String,
    },
    #[error("frame out of order: {what}")]
    OutOfOrder { what: String },
    #[error("I/O error: {0}")]
    Io(#[from] io::Error),
    #[error("{path}: not a usable message WAV file: {why}")]
    BadMessage { path: PathBuf, why: String },
    #[error(
        "this build has no sound-card support: rebuild with `--features audio` (needs libasound2-dev and pkg-config)"
    )]
    AudioUnavailable,
    #[error("audio device: {what}")]
    Audio { what: String },
    #[error(
        "the audio input is silent (peak {peak_dbfs:.1} dBFS) after {after:.1?} {during}: check that the transmitter is playing, the cable, and the capture device and its volume"
    )]
    InputSilent {
        after: Duration,
        peak_dbfs: f64,
        during: &'static str,
    },
    #[error(
        "no chaomask preamble in {after:.1?} of audio input (peak {peak_dbfs:.1} dBFS): is the transmitter running, at the same --rate, into this device?"
    )]
    NoPreamble { after: Duration, peak_dbfs: f64 },
    #[error(
        "the audio input clips ({count} samples at full scale on the {channel} channel during {during}): lower the playback or capture volume"
    )]
    InputClipping {
        channel: &'static str,
        count: u64,
        during: &'static str,
    },
    #[error("audio stream header: {why}")]
    BadAnalogHeader { why: String },
    #[error("cannot resample {from_hz} Hz -> {to_hz} Hz: {why}")]
    Resample {
        from_hz: u32,
        to_hz: u32,
        why: String,
    },
}
