//! Keys: a receiver's X25519 [`Identity`] (secret, `AGE-SECRET-KEY-1…`),
//! its [`Recipient`] (public, `age1…`), identity files in the format
//! `age-keygen` writes (and `age -d -i` reads), and passphrase files.
//!
//! age 0.13 marks the classic X25519 type deprecated in favour of its
//! post-quantum hybrid; issue 13 asks for X25519 (`age1…`) recipients,
//! which the reference `age` command (Debian's 1.1) also reads, so this
//! module uses them on purpose.
#![allow(deprecated)]

use std::fmt;
use std::io::{Read, Write};
use std::path::Path;
use std::str::FromStr;

use age::secrecy::{ExposeSecret, SecretString};
use age::x25519;

use crate::error::SealError;

/// Largest identity file read (bytes), checked while reading.
pub const MAX_IDENTITY_FILE: u64 = 64 * 1024;
/// Largest passphrase file read (bytes).
pub const MAX_PASSPHRASE_FILE: u64 = 4 * 1024;

/// A receiver's secret X25519 identity.
#[derive(Clone)]
pub struct Identity(pub(crate) x25519::Identity);

/// The public recipient of an [`Identity`]: what a sender seals to.
#[derive(Clone, PartialEq, Eq)]
pub struct Recipient(pub(crate) x25519::Recipient);

/// A new identity and its recipient, from the operating system's random
/// source.
pub fn keygen() -> (Identity, Recipient) {
    let id = Identity(x25519::Identity::generate());
    let r = id.recipient();
    (id, r)
}

impl Identity {
    /// The public recipient that files for this identity are sealed to.
    pub fn recipient(&self) -> Recipient {
        Recipient(self.0.to_public())
    }

    /// The secret as `AGE-SECRET-KEY-1…`.
    pub fn to_secret_string(&self) -> SecretString {
        self.0.to_string()
    }
}

impl fmt::Debug for Identity {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Identity(secret of {})", self.recipient())
    }
}

impl FromStr for Identity {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        x25519::Identity::from_str(s.trim())
            .map(Identity)
            .map_err(|why| why.to_string())
    }
}

impl fmt::Display for Recipient {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.0.fmt(f)
    }
}

impl fmt::Debug for Recipient {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Recipient({})", self.0)
    }
}

impl FromStr for Recipient {
    type Err = SealError;

    fn from_str(s: &str) -> Result<Self, SealError> {
        x25519::Recipient::from_str(s.trim())
            .map(Recipient)
            .map_err(|why| SealError::BadRecipient {
                // A secret key pasted by mistake is not echoed back.
                input: if s.trim().to_ascii_uppercase().starts_with("AGE-SECRET-KEY-") {
                    "AGE-SECRET-KEY-… (a secret identity, not shown)".to_owned()
                } else {
                    s.to_owned()
                },
                why: if s.trim().to_ascii_uppercase().starts_with("AGE-SECRET-KEY-") {
                    "that is a secret identity: pass its public recipient (age1…), and keep the identity secret".to_owned()
                } else {
                    why.to_string()
                },
            })
    }
}

/// Writes `identity` to a new file at `path`, mode 0600, in
/// `age-keygen`'s format (comment lines, then the secret). An existing
/// `path` is refused, also if it appears while writing; the file appears
/// whole or not at all.
pub fn write_identity_file(path: &Path, identity: &Identity) -> Result<(), SealError> {
    let exists = || SealError::IdentityExists {
        path: path.to_path_buf(),
    };
    let file_err = |source| SealError::File {
        path: path.to_path_buf(),
        source,
    };
    if path.exists() {
        return Err(exists());
    }
    let mut tmp = crate::file::part_file(path)?;
    let text = format!(
        "# chaomask receiver identity (age X25519); keep it secret\n# public key: {}\n{}\n",
        identity.recipient(),
        identity.to_secret_string().expose_secret()
    );
    tmp.write_all(text.as_bytes()).map_err(file_err)?;
    crate::file::persist(tmp, path, false, exists)
}

/// Reads an identity file: `#` comment lines and blank lines, and one
/// `AGE-SECRET-KEY-1…` line (`age-keygen`'s format).
pub fn read_identity_file(path: &Path) -> Result<Identity, SealError> {
    let bytes = read_bounded(path, MAX_IDENTITY_FILE, "an identity file")?;
    let bad = |why: String| SealError::BadIdentityFile {
        path: path.to_path_buf(),
        why,
    };
    let text = std::str::from_utf8(&bytes).map_err(|_| bad("not UTF-8 text".into()))?;
    let keys: Vec<&str> = text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
        .collect();
    match keys.as_slice() {
        [key] => key
            .parse()
            .map_err(|why| bad(format!("its key line: {why}"))),
        [] => Err(bad("no AGE-SECRET-KEY-1… line".into())),
        more => Err(bad(format!(
            "{} key lines; expected one AGE-SECRET-KEY-1… line",
            more.len()
        ))),
    }
}

/// Reads a passphrase file: its text less one trailing newline (`\n` or
/// `\r\n`), not empty.
pub fn read_passphrase_file(path: &Path) -> Result<SecretString, SealError> {
    let bytes = read_bounded(path, MAX_PASSPHRASE_FILE, "a passphrase file")?;
    let bad = |why: &str| SealError::BadPassphraseFile {
        path: path.to_path_buf(),
        why: why.into(),
    };
    let text = String::from_utf8(bytes).map_err(|_| bad("not UTF-8 text"))?;
    let pass = text
        .strip_suffix("\r\n")
        .or_else(|| text.strip_suffix('\n'))
        .unwrap_or(&text);
    if pass.is_empty() {
        return Err(bad("the passphrase is empty"));
    }
    Ok(SecretString::from(pass.to_owned()))
}

/// The whole of `path`, refused past `max` bytes (counted while reading:
/// a device or a growing file says nothing true in its metadata).
fn read_bounded(path: &Path, max: u64, what: &'static str) -> Result<Vec<u8>, SealError> {
    let file_err = |source| SealError::File {
        path: path.to_path_buf(),
        source,
    };
    let file = std::fs::File::open(path).map_err(file_err)?;
    let mut bytes = Vec::new();
    file.take(max + 1)
        .read_to_end(&mut bytes)
        .map_err(file_err)?;
    if bytes.len() as u64 > max {
        return Err(SealError::FileTooLarge {
            path: path.to_path_buf(),
            max,
            what,
        });
    }
    Ok(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A secret identity passed where a recipient goes is refused without
    /// echoing it (it used to appear whole in the error line).
    #[test]
    fn a_secret_given_as_a_recipient_is_not_echoed() {
        let (id, _) = keygen();
        let secret = id.to_secret_string();
        let e = secret
            .expose_secret()
            .parse::<Recipient>()
            .unwrap_err()
            .to_string();
        assert!(!e.contains(&secret.expose_secret()[16..]), "{e}");
        assert!(e.contains("secret identity"), "{e}");
        let e = "age1nonsense".parse::<Recipient>().unwrap_err().to_string();
        assert!(e.contains("age1nonsense"), "{e}");
    }

    #[test]
    fn keygen_gives_a_matching_pair_in_age_syntax() {
        let (id, r) = keygen();
        let s = r.to_string();
        assert!(s.starts_with("age1") && s.len() == 62, "{s}");
        assert_eq!(s.parse::<Recipient>().unwrap(), r);
        let secret = id.to_secret_string();
        assert!(secret.expose_secret().starts_with("AGE-SECRET-KEY-1"));
        let back: Identity = secret.expose_secret().parse().unwrap();
        assert_eq!(back.recipient(), r);
        assert_ne!(keygen().1, r);
        // Debug never shows the secret.
        assert!(!format!("{id:?}").contains("AGE-SECRET-KEY"));
    }

    #[test]
    fn bad_recipients_say_what_was_given() {
        for bad in ["", "age1", "age1qqqq", "ssh-ed25519 AAAA"] {
            let e = bad.parse::<Recipient>().unwrap_err();
            assert!(matches!(e, SealError::BadRecipient { .. }), "{bad}: {e}");
            assert!(e.to_string().contains(&format!("{bad:?}")), "{e}");
        }
    }

    #[test]
    fn identity_file_is_0600_whole_and_never_overwritten() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("id.txt");
        let (id, r) = keygen();
        write_identity_file(&path, &id).unwrap();
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = std::fs::metadata(&path).unwrap().permissions().mode();
            assert_eq!(mode & 0o777, 0o600);
        }
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.contains(&format!("# public key: {r}")));
        assert_eq!(read_identity_file(&path).unwrap().recipient(), r);
        let (other, _) = keygen();
        let e = write_identity_file(&path, &other).unwrap_err();
        assert!(matches!(e, SealError::IdentityExists { .. }), "{e}");
        assert_eq!(std::fs::read_to_string(&path).unwrap(), text);
        // Nothing but the identity in the folder (no temporary left).
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn identity_files_that_are_not_one_key() {
        let dir = tempfile::tempdir().unwrap();
        let (a, _) = keygen();
        let (b, _) = keygen();
        let two = format!(
            "{}\n{}\n",
            a.to_secret_string().expose_secret(),
            b.to_secret_string().expose_secret()
        );
        for (name, text) in [
            ("empty", String::new()),
            ("comments", "# nothing\n\n".into()),
            ("two", two),
            ("garbage", "AGE-SECRET-KEY-1NOTAKEY\n".into()),
        ] {
            let p = dir.path().join(name);
            std::fs::write(&p, text).unwrap();
            let e = read_identity_file(&p).unwrap_err();
            assert!(
                matches!(e, SealError::BadIdentityFile { .. }),
                "{name}: {e}"
            );
        }
        let e = read_identity_file(Path::new("/dev/zero")).unwrap_err();
        assert!(matches!(e, SealError::FileTooLarge { .. }), "{e}");
        let e = read_identity_file(&dir.path().join("missing")).unwrap_err();
        assert!(matches!(e, SealError::File { .. }), "{e}");
    }

    #[test]
    fn passphrase_file_drops_one_newline() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("pass");
        std::fs::write(&p, "correct horse\n").unwrap();
        assert_eq!(
            read_passphrase_file(&p).unwrap().expose_secret(),
            "correct horse"
        );
        std::fs::write(&p, "two\r\n\n").unwrap();
        assert_eq!(read_passphrase_file(&p).unwrap().expose_secret(), "two\r\n");
        std::fs::write(&p, "\n").unwrap();
        assert!(matches!(
            read_passphrase_file(&p),
            Err(SealError::BadPassphraseFile { .. })
        ));
    }
}
