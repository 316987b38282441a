//! What the fuzz targets share: a scratch folder for the files they write.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// Prefix of the scratch folders, in the system's temporary folder.
const PREFIX: &str = "chaomask-fuzz-";

/// This process's scratch folder (`$TMPDIR/chaomask-fuzz-PID`), made on
/// first use; a target rewrites its files there for every input.
///
/// libFuzzer ends a run with `exit`, which drops no Rust value, so a
/// `TempDir` would be left behind by every run. Instead each run first
/// removes the folders of runs whose process is gone (this one's is at
/// most one folder, until the next run).
pub fn scratch_dir() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let tmp = std::env::temp_dir();
        remove_stale(&tmp);
        let dir = tmp.join(format!("{PREFIX}{}", std::process::id()));
        // A folder of a process that had this PID before is stale too.
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir(&dir).expect("a scratch folder");
        dir
    })
}

/// Removes `tmp/chaomask-fuzz-PID` folders whose process has exited.
fn remove_stale(tmp: &Path) {
    let Ok(entries) = std::fs::read_dir(tmp) else {
        return;
    };
    for e in entries.flatten() {
        let name = e.file_name();
        let Some(pid) = name
            .to_str()
            .and_then(|n| n.strip_prefix(PREFIX))
            .and_then(|p| p.parse::<u32>().ok())
        else {
            continue;
        };
        if !Path::new(&format!("/proc/{pid}")).exists() {
            let _ = std::fs::remove_dir_all(e.path());
        }
    }
}
