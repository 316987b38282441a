//! [`RxError`]: why a reception failed. Each variant names the value the
//! user can act on; causes are returned by `source()`, not repeated in the
//! message.

use std::path::PathBuf;

use chaomask_channel::ChannelError;
use chaomask_cli::CliError;
use chaomask_core::CoreError;
use thiserror::Error;

/// Everything `chaomask-rx` can fail with.
#[derive(Debug, Error)]
pub enum RxError {
    /// A flag's value is unusable (the message names the flag and value).
    #[error("{0}")]
    Usage(String),
    /// An output that exists, without `--force`.
    #[error("{} exists; pass --force to replace it", .0.display())]
    Exists(PathBuf),
    /// The key, a key file, the reference text or the key's orbit check.
    #[error(transparent)]
    Key(#[from] CliError),
    /// The channel layer: an endpoint's address, a frame, the wire.
    #[error(transparent)]
    Channel(#[from] ChannelError),
    /// Opening the endpoint.
    #[error("opening {endpoint}")]
    Endpoint {
        /// The endpoint as the user named it (`--from`).
        endpoint: String,
        /// Why it could not be opened.
        #[source]
        source: ChannelError,
    },
    /// The numerics refused (the coupling design, the text frame).
    #[error(transparent)]
    Core(#[from] CoreError),
    /// The `--postfilter` band could not be designed.
    #[error("--postfilter {band}")]
    Postfilter {
        /// The band as given (`LOW-HIGH`, Hz).
        band: String,
        /// Why the filter design refused it.
        #[source]
        source: CoreError,
    },
    /// The reference message is at another rate than the one sent.
    #[error("reference {} is at {rate} Hz but the message was sent from {sent} Hz", path.display())]
    ReferenceRate {
        /// The reference file (`--reference`).
        path: PathBuf,
        /// Its sample rate (Hz).
        rate: u32,
        /// The rate the message was sent from (Hz).
        sent: u32,
    },
    /// A temporary file of the payload (its spool, its output's part file).
    #[error("a temporary file for the payload")]
    Spool(#[source] std::io::Error),
    /// The reference message could not be read.
    #[error("reference {}", path.display())]
    Reference {
        /// The reference file (`--reference`).
        path: PathBuf,
        /// Why it could not be read.
        #[source]
        source: std::io::Error,
    },
    /// An identity or passphrase file, or writing what was opened.
    #[error(transparent)]
    Seal(#[from] chaomask_seal::SealError),
    /// The stream said something a receiver cannot use.
    #[error("{0}")]
    Protocol(String),
    /// No stream arrived (nobody connected, no datagram, an empty file).
    #[error("no stream arrived")]
    NoStream(#[source] ChannelError),
    /// The stream ended before its header.
    #[error("the stream ended before its header")]
    EmptyStream,
    /// The channel failed mid-stream.
    #[error("the stream broke after {received} samples ({})", broken_of(*.received, *.total))]
    Broken {
        /// Samples received before the break.
        received: u64,
        /// Samples the header planned.
        total: u64,
        /// Why the channel failed.
        #[source]
        source: ChannelError,
    },
    /// The stream closed before its end frame (TCP, files, audio).
    #[error("the stream closed after {received} of {total} samples without an end frame")]
    Truncated {
        /// Samples received.
        received: u64,
        /// Samples the header planned.
        total: u64,
    },
    /// Stopped by a signal before the stream ended.
    #[error("stopped by {0} before the stream ended: nothing was written")]
    Stopped(String),
    /// Stdout could not be written.
    #[error("writing to stdout")]
    Stdout(#[source] std::io::Error),
    /// The tokio runtime could not be started.
    #[error("starting the async runtime")]
    Runtime(#[source] std::io::Error),
    /// The report could not be serialised as JSON.
    #[error("writing the report")]
    Report(#[source] serde_json::Error),
    /// The report could not be printed on stdout after the output was
    /// written.
    #[error("{} was written, but the report could not be printed on stdout", output.display())]
    ReportNotPrinted {
        /// The output that was written.
        output: PathBuf,
        /// Why stdout could not be written.
        #[source]
        source: std::io::Error,
    },
    /// The reception's report could not be written after its output was.
    #[error("{} was written, but not the report {}", output.display(), report.display())]
    ReportAfterOutput {
        /// The output that was written.
        output: PathBuf,
        /// The report file that was not (`--metrics-json`).
        report: PathBuf,
        /// Why it could not be written.
        #[source]
        source: ChannelError,
    },
}

impl RxError {
    /// The exit code: the same classes as a reception's
    /// [`Outcome`](crate::Outcome) (3 nothing, 4 incomplete, 5 integrity),
    /// 1 when the receiver could not run.
    pub fn exit_code(&self) -> i32 {
        self.outcome()
            .map_or(crate::outcome::EXIT_ERROR, crate::Outcome::code)
    }

    /// The reception outcome this error amounts to, when it is one (no
    /// stream, a lost or an altered one); `None` when the receiver could
    /// not run.
    pub fn outcome(&self) -> Option<crate::Outcome> {
        use crate::Outcome;
        Some(match self {
            RxError::NoStream(source) if is_malformed(source) => Outcome::Integrity,
            RxError::NoStream(_) | RxError::EmptyStream => Outcome::Nothing,
            RxError::Truncated { .. } => Outcome::Incomplete,
            RxError::Broken { source, .. } if is_malformed(source) => Outcome::Integrity,
            RxError::Broken { .. } => Outcome::Incomplete,
            RxError::Protocol(_) => Outcome::Integrity,
            // A transmission file that does not open: cut short is
            // incomplete, damaged is integrity, as on the network.
            RxError::Channel(ChannelError::EmptyFile { .. }) => Outcome::Nothing,
            RxError::Channel(source) if is_truncated(source) => Outcome::Incomplete,
            RxError::Channel(source) if is_malformed(source) => Outcome::Integrity,
            _ => return None,
        })
    }

    /// Shorthand for a [`RxError::Usage`].
    pub fn usage(msg: impl Into<String>) -> RxError {
        RxError::Usage(msg.into())
    }

    /// Shorthand for a [`RxError::Protocol`].
    pub fn protocol(msg: impl Into<String>) -> RxError {
        RxError::Protocol(msg.into())
    }
}

/// Whether the channel delivered bytes that are not a valid stream (as
/// opposed to delivering too few).
/// `of 546 planned`, or, past the plan, `546 were planned`.
fn broken_of(received: u64, total: u64) -> String {
    if received <= total {
        format!("of {total} planned")
    } else {
        format!("the header planned {total}")
    }
}

/// Whether a transmission file ended before what it declares.
fn is_truncated(e: &ChannelError) -> bool {
    match e {
        ChannelError::TruncatedWav { .. } => true,
        ChannelError::BadWav { why, .. } => why.contains("truncated"),
        ChannelError::Checksum { what, .. } => what.contains("truncated"),
        _ => false,
    }
}

fn is_malformed(e: &ChannelError) -> bool {
    matches!(
        e,
        ChannelError::Frame(_)
            | ChannelError::BadDatagram { .. }
            | ChannelError::OutOfOrder { .. }
            | ChannelError::BadWav { .. }
            | ChannelError::Checksum { .. }
    )
}

/// `Result` with [`RxError`] as its default error.
pub type Result<T, E = RxError> = std::result::Result<T, E>;
