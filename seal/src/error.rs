//! [`SealError`]: what sealing, opening and key handling refuse, each
//! variant saying what was wrong and, where it helps, what to do.

use std::io;
use std::path::PathBuf;

use thiserror::Error;

#[derive(Debug, Error)]
pub enum SealError {
    #[error("bad recipient {input:?}: {why} (expected age1… as `chaomask keygen` prints it)")]
    BadRecipient { input: String, why: String },
    #[error("{path}: not an age identity file: {why}")]
    BadIdentityFile { path: PathBuf, why: String },
    #[error("{path}: bad passphrase file: {why}")]
    BadPassphraseFile { path: PathBuf, why: String },
    #[error(
        "{path}: already exists; an identity is never overwritten (remove it or choose another path)"
    )]
    IdentityExists { path: PathBuf },
    #[error("{path}: file exists; pass force to overwrite it")]
    FileExists { path: PathBuf },
    #[error("{path}: more than the {max} bytes allowed for {what}")]
    FileTooLarge {
        path: PathBuf,
        max: u64,
        what: &'static str,
    },
    #[error("{path}: {source}")]
    File {
        path: PathBuf,
        #[source]
        source: io::Error,
    },
    #[error("reading the input: {0}")]
    Input(#[source] io::Error),
    #[error("writing the output: {0}")]
    Output(#[source] io::Error),
    #[error("not an age file: {why}")]
    NotAgeFile { why: String },
    #[error(
        "wrong identity: the file is not sealed to this identity's recipient (or its recipient stanza was altered)"
    )]
    WrongIdentity,
    #[error("wrong passphrase (or the file's passphrase stanza was altered)")]
    WrongPassphrase,
    #[error("the file is sealed with a passphrase: open it with the passphrase, not an identity")]
    NeedsPassphrase,
    #[error("the file is sealed to a recipient: open it with its identity, not a passphrase")]
    NeedsIdentity,
    #[error("authentication failed: {why}")]
    AuthenticationFailed { why: String },
    #[error(
        "the file's passphrase work factor 2^{required} is more than this machine accepts (about 2^{target} takes a second here)"
    )]
    ExcessiveWork { required: u8, target: u8 },
    #[error("age refused to seal: {why}")]
    Seal { why: String },
}
