//! What the fuzz targets share: a scratch folder for the files they write.

use std::path::Path;
use std::sync::OnceLock;

/// A temporary folder for this process, made on first use and kept until
/// it exits; a target rewrites its files there for every input.
pub fn scratch_dir() -> &'static Path {
    static DIR: OnceLock<tempfile::TempDir> = OnceLock::new();
    DIR.get_or_init(|| tempfile::tempdir().expect("a temporary folder"))
        .path()
}
