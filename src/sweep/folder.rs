//! Where a sweep writes when `--out` does not say: its own folder,
//! `out/sweep/AXES-HASH`, named by the swept axes and a hash of every
//! setting the results depend on (the CSV header's comment lines), so two
//! different sweeps never share a folder and the same sweep always finds
//! its own. A shard writes into `shard-I-of-N` under it, and `sweep merge`
//! of those shards writes where the unsharded sweep would have.

use std::path::{Path, PathBuf};

use anyhow::{Result, bail};

use super::grid::Axis;

/// The parent of every default sweep folder.
pub(super) const ROOT: &str = "out/sweep";

/// FNV-1a (64 bits) over the settings lines, as 12 hex digits: stable
/// across runs, platforms and versions of Rust (unlike `DefaultHasher`).
pub(super) fn settings_hash(comments: &[String]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for line in comments {
        for b in line.bytes().chain([b'\n']) {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    format!("{:012x}", h >> 16)
}

/// `out/sweep/AXES-HASH` for these settings (comments without any shard
/// line).
pub(super) fn sweep_folder(axes: &[Axis], comments: &[String]) -> PathBuf {
    let names: Vec<&str> = axes.iter().map(|a| a.name).collect();
    Path::new(ROOT).join(format!("{}-{}", names.join("-"), settings_hash(comments)))
}

/// The default output folder of a sweep or one of its shards. A folder of
/// that name holding another sweep (a hash collision, or files changed by
/// hand) is refused rather than replaced.
pub(super) fn default_for(
    axes: &[Axis],
    comments: &[String],
    shard: Option<(usize, usize)>,
) -> Result<PathBuf> {
    let base = sweep_folder(axes, comments);
    let dir = match shard {
        Some((i, n)) => base.join(format!("shard-{i}-of-{n}")),
        None => base,
    };
    refuse_another_sweep(&dir, comments)?;
    Ok(dir)
}

/// Refuse `dir` when its `sweep-runs.csv` was written with other settings.
pub(super) fn refuse_another_sweep(dir: &Path, comments: &[String]) -> Result<()> {
    use std::io::{BufRead, Read};
    let Ok(f) = std::fs::File::open(dir.join("sweep-runs.csv")) else {
        return Ok(());
    };
    // The header is a few hundred bytes: read no more than 1 MiB of it.
    let theirs: Vec<String> = std::io::BufReader::new(f.take(1 << 20))
        .lines()
        .map_while(|l| l.ok())
        .map_while(|l| l.strip_prefix("# ").map(str::to_string))
        .filter(|l| !l.starts_with("shard "))
        .collect();
    if theirs != comments {
        bail!(
            "{} holds a sweep with other settings (its sweep-runs.csv header differs): pass --out to choose a folder",
            dir.display()
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::super::grid::parse_axis;
    use super::*;

    #[test]
    fn the_folder_names_the_axes_and_changes_with_any_setting() {
        let axes = vec![
            parse_axis("snr_masked=0:10:5").unwrap(),
            parse_axis("mask=x1,x3").unwrap(),
        ];
        let c = vec!["base seed 1".to_string(), "axis mask = x1,x3".to_string()];
        let f = sweep_folder(&axes, &c);
        let name = f.file_name().unwrap().to_str().unwrap().to_string();
        assert!(name.starts_with("snr_masked-mask-"), "{name}");
        assert_eq!(name.len(), "snr_masked-mask-".len() + 12, "{name}");
        assert_eq!(f.parent().unwrap(), Path::new(ROOT));
        // deterministic, and any changed line changes it
        assert_eq!(f, sweep_folder(&axes, &c));
        let mut c2 = c.clone();
        c2[0] = "base seed 2".into();
        assert_ne!(f, sweep_folder(&axes, &c2));
        // a line split differently is another setting
        let c3 = vec!["base seed 1axis mask = x1,x3".to_string()];
        assert_ne!(settings_hash(&c), settings_hash(&c3));
        assert_eq!(
            default_for(&axes, &c, Some((3, 8))).unwrap(),
            f.join("shard-3-of-8")
        );
    }

    #[test]
    fn a_folder_of_another_sweep_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let c = vec!["base seed 1".to_string()];
        // nothing there yet, and our own sweep: fine
        refuse_another_sweep(dir.path(), &c).unwrap();
        std::fs::write(
            dir.path().join("sweep-runs.csv"),
            "# base seed 1\n# shard 0/2\npoint\n",
        )
        .unwrap();
        refuse_another_sweep(dir.path(), &c).unwrap();
        let e = refuse_another_sweep(dir.path(), &["base seed 2".to_string()])
            .unwrap_err()
            .to_string();
        assert!(e.contains("other settings") && e.contains("--out"), "{e}");
    }
}
