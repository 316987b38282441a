//! [`SealError`]: what sealing, opening and key handling refuse, each
//! variant saying what was wrong and, where it helps, what to do.

use std::io;
use std::path::PathBuf;

use thiserror::Error;

/// Why sealing, opening or reading and writing a key failed.
#[derive(Debug, Error)]
pub enum SealError {
    /// A recipient string that does not parse as an age X25519 recipient
    /// (`age1…`).
    #[error("bad recipient {input:?}: {why} (expected age1… as `chaomask keygen` prints it)")]
    BadRecipient {
        /// The string given, or a placeholder when it is a secret identity
        /// (which is never echoed).
        input: String,
        /// What is wrong with it.
        why: String,
    },
    /// An identity file with no, or more than one, `AGE-SECRET-KEY-1…`
    /// line, or one that does not parse, or that is not UTF-8.
    #[error("{path}: not an age identity file: {why}")]
    BadIdentityFile {
        /// The identity file.
        path: PathBuf,
        /// What is wrong with it.
        why: String,
    },
    /// A passphrase file that is not UTF-8 or holds an empty passphrase.
    #[error("{path}: bad passphrase file: {why}")]
    BadPassphraseFile {
        /// The passphrase file.
        path: PathBuf,
        /// What is wrong with it.
        why: String,
    },
    /// Writing an identity where a file already is (an identity is never
    /// overwritten).
    #[error(
        "{path}: already exists; an identity is never overwritten (remove it or choose another path)"
    )]
    IdentityExists {
        /// The identity file's path.
        path: PathBuf,
    },
    /// Opening into a destination that exists, without `force`.
    #[error("{path}: file exists; pass force to overwrite it")]
    FileExists {
        /// The destination.
        path: PathBuf,
    },
    /// An identity or passphrase file longer than its bound.
    #[error("{path}: more than the {max} bytes allowed for {what}")]
    FileTooLarge {
        /// The file read.
        path: PathBuf,
        /// The bound, in bytes.
        max: u64,
        /// What the file was read as ("an identity file", …).
        what: &'static str,
    },
    /// An I/O error on a named file (a key file, a temporary, the
    /// destination).
    #[error("{path}: {source}")]
    File {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: io::Error,
    },
    /// An I/O error reading the plaintext (sealing) or the age file
    /// (opening).
    #[error("reading the input: {0}")]
    Input(#[source] io::Error),
    /// An I/O error writing the age file (sealing) or the plaintext
    /// (opening).
    #[error("writing the output: {0}")]
    Output(#[source] io::Error),
    /// Input that does not start like an age file, is empty, or is of an
    /// age version this build does not know.
    #[error("not an age file: {why}")]
    NotAgeFile {
        /// What gave it away.
        why: String,
    },
    /// The file is not sealed to this identity's recipient (or its
    /// recipient stanza was altered).
    #[error(
        "wrong identity: the file is not sealed to this identity's recipient (or its recipient stanza was altered)"
    )]
    WrongIdentity,
    /// The passphrase does not open the file's scrypt stanza (or the
    /// stanza was altered).
    #[error("wrong passphrase (or the file's passphrase stanza was altered)")]
    WrongPassphrase,
    /// An identity given for a passphrase-sealed file.
    #[error("the file is sealed with a passphrase: open it with the passphrase, not an identity")]
    NeedsPassphrase,
    /// A passphrase given for a file sealed to a recipient.
    #[error("the file is sealed to a recipient: open it with its identity, not a passphrase")]
    NeedsIdentity,
    /// The age file was altered or truncated: a malformed header, a
    /// header MAC that does not match, a chunk that fails its tag, or a
    /// file that ends early, or another header error age reports.
    #[error("authentication failed: {why}")]
    AuthenticationFailed {
        /// Which check failed.
        why: String,
    },
    /// A passphrase-sealed file whose scrypt work factor is more than age
    /// accepts on this machine.
    #[error(
        "the file's passphrase work factor 2^{required} is more than this machine accepts (about 2^{target} takes a second here)"
    )]
    ExcessiveWork {
        /// The file's work factor, as log2 of scrypt's `N`.
        required: u8,
        /// The work factor that takes about a second here, as log2 of `N`.
        target: u8,
    },
    /// age refused to build the encryptor, or the scrypt work factor asked
    /// for is outside 2^1 to 2^30.
    #[error("age refused to seal: {why}")]
    Seal {
        /// age's reason, or the range the work factor missed.
        why: String,
    },
}
