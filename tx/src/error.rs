//! [`TxError`]: why a transmission did not happen, or did not finish.

use chaomask_channel::{ChannelError, FrameError, ImpairError};
use chaomask_cli::CliError;
use chaomask_core::CoreError;
use thiserror::Error;

/// Everything `chaomask-tx` can fail with. Each variant names the value
/// the user can act on; causes are returned by `source()`, not repeated in
/// the message.
#[derive(Debug, Error)]
pub enum TxError {
    /// A flag's value is unusable (the message names the flag and value).
    #[error("{0}")]
    Usage(String),
    /// The key, a key file or the key's orbit check.
    #[error(transparent)]
    Key(#[from] CliError),
    /// The message WAV holds only zeros.
    #[error("{0} is silent: there is no message to hide")]
    SilentMessage(std::path::PathBuf),
    /// The channel layer: an endpoint's address, a frame, the wire.
    #[error(transparent)]
    Channel(#[from] ChannelError),
    /// Opening or finishing the endpoint.
    #[error("{during} {endpoint}")]
    Endpoint {
        /// What was being done: `opening`, `finishing`, `opening for playback`.
        during: &'static str,
        /// The endpoint as the user named it (`--to`).
        endpoint: String,
        /// Why it failed.
        #[source]
        source: ChannelError,
    },
    /// A frame could not be sent.
    #[error("sending to {endpoint} after {sent} of {total} samples")]
    Send {
        /// The endpoint as the user named it (`--to`).
        endpoint: String,
        /// Samples sent before the failure.
        sent: u64,
        /// Samples the stream was to carry (lead-in and message).
        total: u64,
        /// Why the send failed.
        #[source]
        source: ChannelError,
    },
    /// The receiver took nothing for `--send-timeout-s`.
    #[error(
        "{endpoint} took no data for {after_s} s after {sent} of {total} samples (is the receiver stopped? see --send-timeout-s)"
    )]
    SendTimeout {
        /// The endpoint as the user named it (`--to`).
        endpoint: String,
        /// How long the send waited (seconds, `--send-timeout-s`).
        after_s: f64,
        /// Samples sent before the stall.
        sent: u64,
        /// Samples the stream was to carry (lead-in and message).
        total: u64,
    },
    /// An `--impair` specification or its impairments.
    #[error(transparent)]
    Impair(#[from] ImpairError),
    /// The numerics refused (text too long, a start state that diverged).
    #[error(transparent)]
    Core(#[from] CoreError),
    /// The link plan (time scale, statistics, coupling design, lead-in).
    #[error("planning the link for the receiver coupling {design} at {fs} Hz")]
    Plan {
        /// The receiver coupling the lead-in is designed for.
        design: String,
        /// The sample clock (Hz).
        fs: u32,
        /// Why the plan failed.
        #[source]
        source: CoreError,
    },
    /// The stream header could not be built from the plan.
    #[error("building the stream header")]
    Header(#[source] FrameError),
    /// Stopped by a signal before the stream ended.
    #[error(
        "stopped by {0} before the stream ended: no transmission file is written; a receiver gets an incomplete stream"
    )]
    Stopped(String),
    /// Stopped by a signal before the stream started (reading standard
    /// input, checking the key): nothing was sent or written.
    #[error("stopped by {0} before the stream started: nothing was sent or written")]
    StoppedBeforeStream(String),
    /// The transmission was made, but its report could not be printed.
    #[error("the transmission to {to} was made, but the report could not be printed on stdout")]
    ReportNotPrinted {
        /// The endpoint the transmission went to (`--to`).
        to: String,
        /// Why stdout could not be written.
        #[source]
        source: std::io::Error,
    },
    /// The tokio runtime could not be started.
    #[error("starting the async runtime")]
    Runtime(#[source] std::io::Error),
    /// The report could not be serialised as JSON.
    #[error("writing the report")]
    Report(#[source] serde_json::Error),
    /// Sealing, a recipient or a passphrase file.
    #[error(transparent)]
    Seal(#[from] chaomask_seal::SealError),
    /// The payload codec's parameters (bits per symbol, depth).
    #[error(transparent)]
    Payload(#[from] chaomask_core::payload::PayloadError),
    /// The message or payload file could not be opened or read.
    #[error("{path}")]
    Input {
        /// The file, as errors name it (`--input`, or standard input's name).
        path: std::path::PathBuf,
        /// Why it could not be read.
        #[source]
        source: std::io::Error,
    },
    /// No temporary file could be made for the sealed payload.
    #[error("creating a temporary file for the sealed payload")]
    Spool(#[source] std::io::Error),
    /// The payload's bytes could not be read while streaming.
    #[error("reading the payload")]
    PayloadRead(#[source] std::io::Error),
    /// The stream ended short of its plan (a bug, not a user error).
    #[error("sent {sent} samples but planned {planned}")]
    Shortfall {
        /// Samples sent.
        sent: u64,
        /// Samples the plan called for.
        planned: u64,
    },
}

impl TxError {
    /// Shorthand for a [`TxError::Usage`].
    pub fn usage(msg: impl Into<String>) -> TxError {
        TxError::Usage(msg.into())
    }
}

/// `Result` with [`TxError`] as its default error.
pub type Result<T, E = TxError> = std::result::Result<T, E>;
