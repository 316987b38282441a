//! Sealing and opening as streams: `Read` in, `Write` out, 64 KiB at a
//! time, so memory stays flat whatever the size.
//!
//! **Opening publishes nothing by itself.** age authenticates each 64 KiB
//! chunk as it is read, and the end of the stream only at the end: the
//! bytes [`open`] has written when it returns an error (an altered chunk
//! further on, a truncated file) are unauthenticated. Write them
//! somewhere private and keep them only on `Ok` — [`crate::open_to_file`]
//! does exactly that.

use std::io::{self, BufRead, BufReader, Read, Write};
use std::iter;

use age::secrecy::SecretString;
use age::{DecryptError, Decryptor, Encryptor};

use crate::error::SealError;
use crate::keys::{Identity, Recipient};

const CHUNK: usize = 64 * 1024;
/// The first bytes of every age file, whatever its version.
const MAGIC: &[u8] = b"age-encryption.org/";
/// The first line of an age v1 file (binary, not armored), without its
/// newline: what this build writes and opens.
pub const V1_HEADER_LINE: &str = "age-encryption.org/v1";

/// What opens a sealed file.
#[derive(Clone, Copy)]
pub enum Key<'a> {
    /// The receiver's X25519 identity, for a file sealed to its recipient.
    Identity(&'a Identity),
    /// The passphrase, for a file sealed with one (age's scrypt stanza).
    Passphrase(&'a SecretString),
}

/// Seals `input` to `recipient`, writing the age file to `output`.
/// Returns the plaintext's length.
pub fn seal_to<R: Read, W: Write>(
    recipient: &Recipient,
    input: R,
    output: W,
) -> Result<u64, SealError> {
    #[allow(deprecated)] // X25519 on purpose: see `keys`.
    let r: &dyn age::Recipient = &recipient.0;
    let enc = Encryptor::with_recipients(iter::once(r))
        .map_err(|e| SealError::Seal { why: e.to_string() })?;
    seal_with(enc, input, output)
}

/// Seals `input` with `passphrase` (age's scrypt recipient, work factor
/// tuned to about a second on this machine).
pub fn seal_passphrase<R: Read, W: Write>(
    passphrase: &SecretString,
    input: R,
    output: W,
) -> Result<u64, SealError> {
    seal_with(
        Encryptor::with_user_passphrase(passphrase.clone()),
        input,
        output,
    )
}

/// [`seal_passphrase`] with scrypt work factor `N = 2^log_n` (1..=30),
/// for tests and slow machines: a low `log_n` makes the passphrase
/// cheap to guess.
pub fn seal_passphrase_with_work_factor<R: Read, W: Write>(
    passphrase: &SecretString,
    log_n: u8,
    input: R,
    output: W,
) -> Result<u64, SealError> {
    if !(1..=30).contains(&log_n) {
        return Err(SealError::Seal {
            why: format!("scrypt work factor 2^{log_n} is out of range (2^1 to 2^30)"),
        });
    }
    let mut r = age::scrypt::Recipient::new(passphrase.clone());
    r.set_work_factor(log_n);
    let enc = Encryptor::with_recipients(iter::once(&r as &dyn age::Recipient))
        .map_err(|e| SealError::Seal { why: e.to_string() })?;
    seal_with(enc, input, output)
}

fn seal_with<R: Read, W: Write>(enc: Encryptor, mut input: R, output: W) -> Result<u64, SealError> {
    let mut w = enc.wrap_output(output).map_err(SealError::Output)?;
    let mut buf = vec![0u8; CHUNK];
    let mut total = 0u64;
    loop {
        let n = match input.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => n,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(SealError::Input(e)),
        };
        w.write_all(&buf[..n]).map_err(SealError::Output)?;
        total += n as u64;
    }
    w.finish()
        .and_then(|mut out| out.flush())
        .map_err(SealError::Output)?;
    Ok(total)
}

/// Opens the age file `input` with `identity` into `output`; see the
/// module's note: on `Err`, what was written is not authenticated.
pub fn open_with<R: Read, W: Write>(
    identity: &Identity,
    input: R,
    output: W,
) -> Result<u64, SealError> {
    open(Key::Identity(identity), input, output)
}

/// Opens a passphrase-sealed age file; see [`open_with`].
pub fn open_passphrase<R: Read, W: Write>(
    passphrase: &SecretString,
    input: R,
    output: W,
) -> Result<u64, SealError> {
    open(Key::Passphrase(passphrase), input, output)
}

/// Opens the age file `input` with `key`, writing the plaintext to
/// `output` as it is authenticated chunk by chunk. Returns the
/// plaintext's length once the whole file is authenticated. On `Err`,
/// what was written is not to be trusted or shown: see the module's note.
pub fn open<R: Read, W: Write>(key: Key<'_>, input: R, mut output: W) -> Result<u64, SealError> {
    let mut input = BufReader::with_capacity(CHUNK, input);
    check_magic(&mut input)?;
    let dec = Decryptor::new_buffered(input).map_err(header_error)?;
    let mut reader = match key {
        Key::Identity(id) => {
            if dec.is_scrypt() {
                return Err(SealError::NeedsPassphrase);
            }
            #[allow(deprecated)]
            let id: &dyn age::Identity = &id.0;
            dec.decrypt(iter::once(id))
                .map_err(|e| key_error(e, false))?
        }
        Key::Passphrase(p) => {
            if !dec.is_scrypt() {
                return Err(SealError::NeedsIdentity);
            }
            let id = age::scrypt::Identity::new(p.clone());
            dec.decrypt(iter::once(&id as &dyn age::Identity))
                .map_err(|e| key_error(e, true))?
        }
    };
    let mut buf = vec![0u8; CHUNK];
    let mut total = 0u64;
    loop {
        let n = match reader.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => n,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(payload_error(e)),
        };
        output.write_all(&buf[..n]).map_err(SealError::Output)?;
        total += n as u64;
    }
    output.flush().map_err(SealError::Output)?;
    Ok(total)
}

/// Refuses input that does not start like an age file, so "not an age
/// file" and "an altered age file" are told apart.
fn check_magic<R: BufRead>(input: &mut R) -> Result<(), SealError> {
    let head = loop {
        match input.fill_buf() {
            Ok(h) => break h,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(SealError::Input(e)),
        }
    };
    if head.is_empty() {
        return Err(SealError::NotAgeFile {
            why: "it is empty".into(),
        });
    }
    let n = head.len().min(MAGIC.len());
    if head[..n] != MAGIC[..n] {
        return Err(SealError::NotAgeFile {
            why: "it does not start with \"age-encryption.org/\"".into(),
        });
    }
    Ok(())
}

fn header_error(e: DecryptError) -> SealError {
    match e {
        DecryptError::UnknownFormat => SealError::NotAgeFile {
            why: "an age format version this build does not know".into(),
        },
        DecryptError::InvalidHeader => auth("the age header is malformed (altered or truncated)"),
        DecryptError::Io(e) if e.kind() == io::ErrorKind::UnexpectedEof => {
            auth("the file ends inside its age header (truncated)")
        }
        DecryptError::Io(e) => SealError::Input(e),
        other => auth(&other.to_string()),
    }
}

fn key_error(e: DecryptError, passphrase: bool) -> SealError {
    match e {
        DecryptError::NoMatchingKeys | DecryptError::KeyDecryptionFailed if !passphrase => {
            SealError::WrongIdentity
        }
        DecryptError::NoMatchingKeys | DecryptError::DecryptionFailed if passphrase => {
            SealError::WrongPassphrase
        }
        DecryptError::InvalidMac => auth("the age header's MAC does not match (header altered)"),
        DecryptError::ExcessiveWork { required, target } => {
            SealError::ExcessiveWork { required, target }
        }
        other => header_error(other),
    }
}

/// A read error from age's stream: a chunk that fails its tag, or a file
/// that ends before its last chunk, is an authentication failure.
fn payload_error(e: io::Error) -> SealError {
    match e.kind() {
        io::ErrorKind::InvalidData => auth(&format!("a chunk of the payload was altered ({e})")),
        io::ErrorKind::UnexpectedEof => auth("the payload is truncated"),
        _ => SealError::Input(e),
    }
}

fn auth(why: &str) -> SealError {
    SealError::AuthenticationFailed { why: why.into() }
}
