//! Opening into a file that appears only once the whole age file is
//! authenticated: the plaintext goes to a temporary file in the
//! destination's folder (`.NAME.XXXXXX.part`, so the rename never crosses
//! file systems), renamed into place on success and removed on any
//! failure. No partial plaintext is ever published.

use std::io::{self, BufWriter, Read, Write};
use std::path::Path;

use tempfile::NamedTempFile;

use crate::error::SealError;
use crate::stream::{Key, open};

/// Opens the age file `input` with `key` into `dest`. Without `force` an
/// existing `dest` is refused (up front, and again race-free at the
/// rename). Returns the plaintext's length.
pub fn open_to_file<R: Read>(
    key: Key<'_>,
    input: R,
    dest: &Path,
    force: bool,
) -> Result<u64, SealError> {
    let exists = || SealError::FileExists {
        path: dest.to_path_buf(),
    };
    if !force && dest.exists() {
        return Err(exists());
    }
    let mut tmp = part_file(dest)?;
    let n = {
        let mut w = BufWriter::with_capacity(64 * 1024, tmp.as_file_mut());
        let n = open(key, input, &mut w)?;
        w.flush().map_err(SealError::Output)?;
        n
    };
    persist(tmp, dest, force, exists)?;
    Ok(n)
}

/// A temporary file for `dest` in its folder, `.NAME.XXXXXX.part`, mode
/// 0600 (tempfile's default) — and it stays so: what is written here is
/// private (a secret key, or plaintext that was sealed because it is),
/// and nobody else reads it while it is unauthenticated.
pub fn part_file(dest: &Path) -> Result<NamedTempFile, SealError> {
    let dir = match dest.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let name = dest
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    tempfile::Builder::new()
        .prefix(&format!(".{name}."))
        .suffix(".part")
        .tempfile_in(dir)
        .map_err(|source| SealError::File {
            path: dest.to_path_buf(),
            source,
        })
}

/// Syncs a finished temporary and renames it to `dest`: replacing it with
/// `force`, else only if nothing is there (`exists` is the error then).
pub(crate) fn persist(
    tmp: NamedTempFile,
    dest: &Path,
    force: bool,
    exists: impl FnOnce() -> SealError,
) -> Result<(), SealError> {
    let file_err = |source| SealError::File {
        path: dest.to_path_buf(),
        source,
    };
    tmp.as_file().sync_all().map_err(file_err)?;
    let persisted = if force {
        tmp.persist(dest)
    } else {
        tmp.persist_noclobber(dest)
    };
    match persisted {
        Ok(_) => Ok(()),
        Err(e) if e.error.kind() == io::ErrorKind::AlreadyExists => Err(exists()),
        Err(e) => Err(file_err(e.error)),
    }
}
