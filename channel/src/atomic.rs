//! Output files that appear whole or not at all: everything is written to a
//! temporary file next to the destination (`.NAME.XXXXXX.part`, so a rename
//! never crosses file systems) and renamed into place only when complete. A
//! failure or a panic before that leaves the destination as it was; the
//! temporary is removed when dropped.

use std::io::{self, Write};
use std::path::Path;

use tempfile::NamedTempFile;

use crate::ChannelError;

/// A temporary file for `path` in the same folder. Without `force` an
/// existing `path` is refused up front (and again, race-free, by
/// [`persist`]).
pub fn part_file(path: &Path, force: bool) -> Result<NamedTempFile, ChannelError> {
    if !force && path.exists() {
        return Err(ChannelError::FileExists {
            path: path.to_path_buf(),
        });
    }
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let prefix = format!(".{name}.");
    let mut b = tempfile::Builder::new();
    b.prefix(&prefix).suffix(".part");
    // An output is created as any file is, 0666 less the umask (tempfile's
    // own default, 0600, would ignore the user's umask).
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        b.permissions(std::fs::Permissions::from_mode(0o666));
    }
    if !dir.is_dir() {
        // Said plainly: tempfile's own error names its random part file.
        return Err(ChannelError::File {
            path: path.to_path_buf(),
            source: io::Error::new(
                io::ErrorKind::NotFound,
                format!("the folder {} does not exist", dir.display()),
            ),
        });
    }
    b.tempfile_in(dir).map_err(|source| ChannelError::File {
        path: path.to_path_buf(),
        // tempfile's message names the random part file: keep its kind
        // alone.
        source: io::Error::from(source.kind()),
    })
}

/// Renames a finished temporary into place: replacing `path` with `force`,
/// else only if nothing appeared there meanwhile.
pub fn persist(tmp: NamedTempFile, path: &Path, force: bool) -> Result<(), ChannelError> {
    let persisted = if force {
        tmp.persist(path)
    } else {
        tmp.persist_noclobber(path)
    };
    match persisted {
        Ok(_) => Ok(()),
        Err(e) if e.error.kind() == io::ErrorKind::AlreadyExists => Err(ChannelError::FileExists {
            path: path.to_path_buf(),
        }),
        Err(e) => Err(ChannelError::File {
            path: path.to_path_buf(),
            source: e.error,
        }),
    }
}

/// Writes `path` whole through a temporary: `fill` writes the contents.
pub fn write_with(
    path: &Path,
    force: bool,
    fill: impl FnOnce(&mut std::fs::File) -> io::Result<()>,
) -> Result<(), ChannelError> {
    let mut tmp = part_file(path, force)?;
    let file_err = |source| ChannelError::File {
        path: path.to_path_buf(),
        source,
    };
    fill(tmp.as_file_mut()).map_err(file_err)?;
    tmp.as_file_mut().sync_all().map_err(file_err)?;
    persist(tmp, path, force)
}

/// Writes `bytes` to `path` whole (see [`write_with`]).
pub fn write_atomic(path: &Path, bytes: &[u8], force: bool) -> Result<(), ChannelError> {
    write_with(path, force, |f| f.write_all(bytes))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[cfg(unix)]
    #[test]
    fn outputs_get_the_permissions_of_any_new_file() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("out.wav");
        write_atomic(&p, b"x", false).unwrap();
        let mode = std::fs::metadata(&p).unwrap().permissions().mode() & 0o777;
        // Whatever the umask, as a plain create would do: group and others
        // get what the umask leaves of 0666 (not always 0600).
        let plain = dir.path().join("plain");
        std::fs::write(&plain, b"x").unwrap();
        let want = std::fs::metadata(&plain).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, want, "{mode:o} vs {want:o}");
    }

    #[test]
    fn replaces_only_with_force_and_leaves_no_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("out.json");
        write_atomic(&p, b"one", false).unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"one");
        let e = write_atomic(&p, b"two", false).unwrap_err();
        assert!(matches!(e, ChannelError::FileExists { .. }), "{e}");
        assert_eq!(std::fs::read(&p).unwrap(), b"one");
        write_atomic(&p, b"two", true).unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"two");
        // a file appearing between the check and the rename is not clobbered
        let q = dir.path().join("late.wav");
        let tmp = part_file(&q, false).unwrap();
        std::fs::write(&q, b"theirs").unwrap();
        assert!(matches!(
            persist(tmp, &q, false),
            Err(ChannelError::FileExists { .. })
        ));
        assert_eq!(std::fs::read(&q).unwrap(), b"theirs");
        // a failed fill leaves nothing behind
        let r = dir.path().join("failed.csv");
        let e = write_with(&r, false, |_| Err(io::Error::other("disk full"))).unwrap_err();
        assert!(e.to_string().contains("disk full"), "{e}");
        assert!(!r.exists());
        let names: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert!(names.iter().all(|n| !n.ends_with(".part")), "{names:?}");
    }
}
