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
    /// An endpoint string that does not parse.
    #[error(
        "cannot parse endpoint {input:?}: {why} (expected tcp://HOST:PORT, udp://HOST:PORT, file:PATH.wav or audio[:DEVICE])"
    )]
    BadEndpoint {
        /// The endpoint string as given.
        input: String,
        /// What is wrong with it.
        why: String,
    },
    /// A frame that does not decode or encode.
    #[error(transparent)]
    Frame(#[from] FrameError),
    /// A TCP connect refused: nothing listens at the address.
    #[error("nobody is listening at {addr} (connection refused)")]
    ConnectionRefused {
        /// The address connected to.
        addr: String,
    },
    /// A TCP connect that failed for another reason.
    #[error("cannot connect to {addr}: {source}")]
    Connect {
        /// The address connected to.
        addr: String,
        /// The underlying I/O error.
        #[source]
        source: io::Error,
    },
    /// A socket that cannot bind its local address.
    #[error("cannot bind {addr}: {source}")]
    Bind {
        /// The address to bind.
        addr: String,
        /// The underlying I/O error.
        #[source]
        source: io::Error,
    },
    /// No UDP stream began within the wait, though datagrams arrived.
    #[error(
        "no UDP stream arrived in {after:?}: {ignored} datagrams were ignored, the last because {last}"
    )]
    NoUdpStream {
        /// How long the receiver waited.
        after: Duration,
        /// How many datagrams were ignored meanwhile.
        ignored: u64,
        /// Why the last ignored datagram was ignored.
        last: String,
    },
    /// An operation that did not finish in its time limit.
    #[error("timed out after {after:?} while {during}")]
    Timeout {
        /// What was being done, e.g. "waiting for a UDP sender".
        during: &'static str,
        /// The time limit that ran out.
        after: Duration,
    },
    /// A byte stream that ended part-way through a frame.
    #[error("stream ended in the middle of a frame ({pending} bytes of it received)")]
    Truncated {
        /// Bytes of the incomplete frame received.
        pending: usize,
    },
    /// A peer that closed the connection before sending the End frame.
    #[error("peer closed the connection after {frames} frames, before the End frame")]
    ClosedMidStream {
        /// Frames received before the close.
        frames: u64,
    },
    /// A UDP datagram that is not exactly one whole frame.
    #[error("UDP datagram from {from} is not exactly one frame: {why}")]
    BadDatagram {
        /// The datagram's sender.
        from: SocketAddr,
        /// What is wrong with it.
        why: String,
    },
    /// An output file that already exists (and replacing it was not asked).
    #[error("{path}: file exists (use --force to replace it)")]
    FileExists {
        /// The existing file.
        path: PathBuf,
    },
    /// An I/O error on a named file.
    #[error("{path}: {source}")]
    File {
        /// The file.
        path: PathBuf,
        /// The underlying I/O error.
        #[source]
        source: io::Error,
    },
    /// A WAV file that is not a usable chaomask transmission file.
    #[error("{path}: not a usable chaomask WAV file: {why}")]
    BadWav {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        why: String,
    },
    /// A WAV file whose data chunk is shorter than its header declares.
    #[error(
        "{path}: WAV file is truncated: the data chunk declares {declared} bytes but only {available} are present"
    )]
    TruncatedWav {
        /// The file.
        path: PathBuf,
        /// Data chunk length declared, in bytes.
        declared: u64,
        /// Data bytes actually present.
        available: u64,
    },
    /// A transmission file whose checksums (`cmsk`/`csum` chunks) do not match.
    #[error("{}: {what}", path.display())]
    Checksum {
        /// The file.
        path: PathBuf,
        /// What does not match.
        what: String,
    },
    /// A transmission file of 0 bytes: no stream in it.
    #[error("{}: the file is empty: no stream in it", path.display())]
    EmptyFile {
        /// The empty file.
        path: PathBuf,
    },
    /// A WAV file that would outgrow RIFF's 32-bit (4 GiB) size fields.
    #[error("{path}: WAV data would reach {bytes} bytes, beyond the 4 GiB RIFF limit")]
    WavTooLarge {
        /// The file being written.
        path: PathBuf,
        /// The data size it would reach, in bytes.
        bytes: u64,
    },
    /// Something a transport cannot carry (e.g. a sample format).
    #[error("{transport} cannot carry {what}")]
    Unsupported {
        /// The transport's name, e.g. "udp".
        transport: &'static str,
        /// What it cannot carry.
        what: String,
    },
    /// A frame sent or received out of the Header, Data…, End order.
    #[error("frame out of order: {what}")]
    OutOfOrder {
        /// What came out of order.
        what: String,
    },
    /// Any other I/O error.
    #[error("I/O error: {0}")]
    Io(#[from] io::Error),
    /// A message WAV file that cannot be read or written.
    #[error("{path}: not a usable message WAV file: {why}")]
    BadMessage {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        why: String,
    },
    /// An `audio` endpoint in a build without the `audio` feature.
    #[error(
        "this build has no sound-card support: rebuild with `--features audio` (needs libasound2-dev and pkg-config)"
    )]
    AudioUnavailable,
    /// A sound-card (cpal) device or stream error.
    #[error("audio device: {what}")]
    Audio {
        /// The device error.
        what: String,
    },
    /// Audio input that stayed silent.
    #[error(
        "the audio input is silent (peak {peak_dbfs:.1} dBFS) after {after:.1?} {during}: check that the transmitter is playing, the cable, and the capture device and its volume"
    )]
    InputSilent {
        /// How long the input was listened to.
        after: Duration,
        /// The input's peak level meanwhile, in dBFS.
        peak_dbfs: f64,
        /// What was being waited for.
        during: &'static str,
    },
    /// Audio input with signal but no chaomask preamble found in it.
    #[error(
        "no chaomask preamble in {after:.1?} of audio input (peak {peak_dbfs:.1} dBFS): is the transmitter running, at the same --rate, into this device?"
    )]
    NoPreamble {
        /// How long the input was searched.
        after: Duration,
        /// The input's peak level meanwhile, in dBFS.
        peak_dbfs: f64,
    },
    /// Audio input that reaches full scale.
    #[error(
        "the audio input clips ({count} samples at full scale on the {channel} channel during {during}): lower the playback or capture volume"
    )]
    InputClipping {
        /// Which channel clips (sync or masked).
        channel: &'static str,
        /// Samples at full scale.
        count: u64,
        /// Where in the stream, e.g. "the payload".
        during: &'static str,
    },
    /// An in-band analog stream header that does not decode.
    #[error("audio stream header: {why}")]
    BadAnalogHeader {
        /// What is wrong with it.
        why: String,
    },
    /// A sample-rate conversion that cannot be done.
    #[error("cannot resample {from_hz} Hz -> {to_hz} Hz: {why}")]
    Resample {
        /// The input rate, in Hz.
        from_hz: u32,
        /// The output rate, in Hz.
        to_hz: u32,
        /// Why not.
        why: String,
    },
}
