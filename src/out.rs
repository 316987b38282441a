//! Output folders and atomic file writes.
//!
//! A command writes into its own folder (default `out/<command>`). The
//! folder gets a `.chaomask-out` marker; files in a marked folder are
//! chaomask's own and are replaced on the next run. A folder that exists,
//! has other files and no marker is refused unless `--force`, so nothing a
//! user had is overwritten. Every file is written to a temporary name in
//! the same folder and renamed into place, so no half-written output is
//! left behind.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

const MARKER: &str = ".chaomask-out";

pub struct OutDir {
    pub path: PathBuf,
}

impl OutDir {
    pub fn open(path: &Path, force: bool) -> Result<OutDir> {
        if path.exists() {
            if !path.is_dir() {
                bail!(
                    "output folder {} exists and is not a folder",
                    path.display()
                );
            }
            let marked = path.join(MARKER).exists();
            let empty = std::fs::read_dir(path)
                .with_context(|| format!("reading {}", path.display()))?
                .next()
                .is_none();
            if !marked && !empty && !force {
                bail!(
                    "refusing to write into {}: it holds files chaomask did not make (choose another --out, or pass --force)",
                    path.display()
                );
            }
        } else {
            std::fs::create_dir_all(path)
                .with_context(|| format!("creating output folder {}", path.display()))?;
        }
        std::fs::write(
            path.join(MARKER),
            b"files in this folder are written by chaomask\n",
        )
        .with_context(|| format!("writing into {}", path.display()))?;
        Ok(OutDir {
            path: path.to_path_buf(),
        })
    }

    pub fn file(&self, name: &str) -> PathBuf {
        self.path.join(name)
    }

    /// Write `bytes` to `name` atomically.
    pub fn write(&self, name: &str, bytes: &[u8]) -> Result<PathBuf> {
        let dest = self.file(name);
        write_atomic(&dest, |f| f.write_all(bytes).map_err(Into::into))?;
        Ok(dest)
    }

    /// Write a CSV from a header and rows (with optional `# ` comment lines
    /// first, for seeds and parameters).
    pub fn write_csv(
        &self,
        name: &str,
        comments: &[String],
        header: &[&str],
        rows: impl IntoIterator<Item = Vec<String>>,
    ) -> Result<PathBuf> {
        let mut buf = Vec::new();
        for c in comments {
            writeln!(buf, "# {c}")?;
        }
        {
            let mut w = csv::Writer::from_writer(&mut buf);
            w.write_record(header)?;
            for r in rows {
                w.write_record(&r)?;
            }
            w.flush()?;
        }
        self.write(name, &buf)
    }
}

/// Write through a temporary file next to `dest`, then rename into place.
pub fn write_atomic(
    dest: &Path,
    fill: impl FnOnce(&mut std::fs::File) -> Result<()>,
) -> Result<()> {
    // The output folder decides what may be replaced; the file is
    // replaced whole.
    let mut tmp = chaomask_channel::atomic::part_file(dest, true)?;
    fill(tmp.as_file_mut())?;
    tmp.as_file_mut()
        .sync_all()
        .with_context(|| format!("writing {}", dest.display()))?;
    chaomask_channel::atomic::persist(tmp, dest, true)?;
    Ok(())
}

/// Format a float for CSV/tables.
pub fn num(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.9e}")
    } else {
        format!("{v}")
    }
}
