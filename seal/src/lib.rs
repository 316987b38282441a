//! chaomask-seal: sealing a file for one receiver before it goes under the
//! chaos (issue 13: `chaomask keygen`, tx `--seal`, rx `--identity`). A thin layer
//! over the [`age`] crate, the Rust implementation of the
//! age-encryption.org/v1 format: X25519 recipients (`age1…`) or an scrypt
//! passphrase, ChaCha20-Poly1305 in 64 KiB chunks. Nothing here is
//! home-made cryptography; the files are plain age files that the
//! reference `age` command opens (tested in `tests/interop.rs`).
//!
//! # Publish only what is authenticated
//! age authenticates a sealed file chunk by chunk and its end only at the
//! end, so a streaming reader hands out plaintext *before* it knows the
//! file is whole: an altered chunk or a cut-off file is noticed only when
//! reached. [`open`] (and [`open_with`], [`open_passphrase`]) therefore
//! write into any `Write` and return `Ok` only once everything is
//! authenticated; on `Err` what they wrote must be thrown away. A
//! consumer that writes a file uses [`open_to_file`]: it decrypts into a
//! temporary file in the destination's folder and renames it into place
//! only on success, so no partial plaintext ever appears.
//!
//! ```
//! use chaomask_seal::{Key, keygen, open_with, seal_to};
//!
//! let (identity, recipient) = keygen();
//! let mut sealed = Vec::new();
//! seal_to(&recipient, &b"the secret"[..], &mut sealed)?;
//! let mut plain = Vec::new();
//! open_with(&identity, &sealed[..], &mut plain)?;
//! assert_eq!(plain, b"the secret");
//!
//! // Another identity gets a clear error, and nothing.
//! let (other, _) = keygen();
//! let mut nothing = Vec::new();
//! let e = open_with(&other, &sealed[..], &mut nothing).unwrap_err();
//! assert!(matches!(e, chaomask_seal::SealError::WrongIdentity));
//! assert!(nothing.is_empty());
//! # Ok::<(), chaomask_seal::SealError>(())
//! ```
//!
//! # Layout
//! - [`keys`]: [`Identity`], [`Recipient`], [`keygen`], identity files
//!   (0600, never overwritten) and passphrase files, read bounded.
//! - [`stream`]: [`seal_to`], [`seal_passphrase`], [`open`] and its two
//!   shorthands, streaming.
//! - [`file`](mod@file): [`open_to_file`], the temporary-then-rename opener.
//! - [`error`]: the one error type, [`SealError`].

#![warn(missing_docs)]

pub mod error;
pub mod file;
pub mod keys;
pub mod stream;

pub use age::secrecy::{ExposeSecret, SecretString};
pub use error::SealError;
pub use file::{open_to_file, part_file as private_part_file};
pub use keys::{
    Identity, Recipient, keygen, read_identity_file, read_passphrase_file, write_identity_file,
};
pub use stream::{
    Key, V1_HEADER_LINE, open, open_passphrase, open_with, seal_passphrase,
    seal_passphrase_with_work_factor, seal_to,
};
