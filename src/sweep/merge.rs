//! `sweep merge`: join shards into exactly what one run writes.
//!
//! Shards belong together when their headers (every setting, the grid,
//! the base seed, the key) are the same and they split the grid the same
//! way (one N); an empty shard (more shards than grid points) carries the
//! same header and no runs. Every grid point must be in one shard.

use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::{Context, Result, bail};

use crate::out::OutDir;

use super::grid::{Axis, parse_axis};
use super::output::{RunRow, write_results};
use super::{MergeArgs, RUN_HEADER, folder, parse_shard};

/// Read the shards' sweep-runs.csv, check they belong to one sweep, and
/// write what a single run would have.
pub(super) fn merge(m: &MergeArgs) -> Result<()> {
    let mut comments: Option<Vec<String>> = None;
    let mut rows: Vec<RunRow> = Vec::new();
    // shard index -> the file it came from; and the N they split by
    let mut seen: BTreeMap<usize, PathBuf> = BTreeMap::new();
    let mut split: Option<(usize, PathBuf)> = None;
    for input in &m.inputs {
        let path = if input.is_dir() {
            input.join("sweep-runs.csv")
        } else {
            input.clone()
        };
        let meta =
            std::fs::metadata(&path).with_context(|| format!("reading {}", path.display()))?;
        if meta.len() > 1 << 30 {
            bail!(
                "{} is {} bytes; at most 1 GiB per shard",
                path.display(),
                meta.len()
            );
        }
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("reading {}", path.display()))?;
        let mut c: Vec<String> = Vec::new();
        let mut body = String::new();
        // An unsharded result counts as shard 0/1.
        let mut shard = (0, 1);
        for line in text.lines() {
            match line.strip_prefix("# ") {
                Some(rest) if body.is_empty() => match rest.strip_prefix("shard ") {
                    Some(s) => {
                        shard = parse_shard(s)
                            .with_context(|| format!("{}: bad shard line", path.display()))?;
                    }
                    None => c.push(rest.to_string()),
                },
                _ => {
                    body.push_str(line);
                    body.push('\n');
                }
            }
        }
        // A payload sweep's runs have their own columns.
        let want: &[&str] = if c.iter().any(|l| l.starts_with("axis bits_per_symbol = ")) {
            &super::payload::RUN_HEADER
        } else {
            &RUN_HEADER
        };
        match &comments {
            None => comments = Some(c),
            Some(prev) if *prev != c => {
                let (theirs, ours) = prev
                    .iter()
                    .map(Some)
                    .chain(std::iter::repeat(None))
                    .zip(c.iter().map(Some).chain(std::iter::repeat(None)))
                    .find(|(a, b)| a != b)
                    .unwrap_or((None, None));
                let q = |l: Option<&String>| l.map_or("nothing".to_string(), |l| format!("`{l}`"));
                bail!(
                    "{} comes from a different sweep: its header has {} where {} has {}",
                    path.display(),
                    q(ours),
                    m.inputs[0].display(),
                    q(theirs)
                )
            }
            _ => {}
        }
        let (i, n) = shard;
        match &split {
            None => split = Some((n, path.clone())),
            Some((n0, p0)) if *n0 != n => bail!(
                "{} is shard {i}/{n} but {} is of a split into {n0}: shards of different splits do not merge",
                path.display(),
                p0.display()
            ),
            _ => {}
        }
        if let Some(p0) = seen.insert(i, path.clone()) {
            bail!(
                "{} and {} are both shard {i}/{n}",
                p0.display(),
                path.display()
            );
        }
        let mut rd = csv::Reader::from_reader(body.as_bytes());
        let hdr: Vec<String> = rd.headers()?.iter().map(str::to_string).collect();
        if hdr != want {
            bail!(
                "{} is not a sweep-runs.csv (columns {:?})",
                path.display(),
                hdr
            );
        }
        for rec in rd.records() {
            let rec = rec.with_context(|| format!("reading {}", path.display()))?;
            let fields: Vec<String> = rec.iter().map(str::to_string).collect();
            if fields.len() != want.len() {
                bail!(
                    "{}: a row has {} fields, not {}",
                    path.display(),
                    fields.len(),
                    want.len()
                );
            }
            let point: usize = fields[0]
                .parse()
                .with_context(|| format!("bad point in {}", path.display()))?;
            let rep: u32 = fields[1]
                .parse()
                .with_context(|| format!("bad rep in {}", path.display()))?;
            rows.push(RunRow { point, rep, fields });
        }
    }
    let comments = comments.unwrap_or_default();
    // Rebuild the axes from the header to name the points.
    let axes: Vec<Axis> = comments
        .iter()
        .filter_map(|c| c.strip_prefix("axis "))
        .map(|s| {
            let (n, v) = s.split_once(" = ").unwrap_or((s, ""));
            parse_axis(&format!("{n}={v}"))
        })
        .collect::<Result<_>>()?;
    let n_points: usize = axes.iter().map(|a| a.values.len()).product();
    if let Some(r) = rows.iter().find(|r| r.point >= n_points) {
        bail!(
            "a run names point {}, beyond the {n_points} points of the grid",
            r.point
        );
    }
    rows.sort_by_key(|r| (r.point, r.rep));
    let before = rows.len();
    rows.dedup_by_key(|r| (r.point, r.rep));
    if rows.len() != before {
        bail!("{} runs appear in more than one shard", before - rows.len());
    }
    let points: std::collections::BTreeSet<usize> = rows.iter().map(|r| r.point).collect();
    if points.len() != n_points {
        bail!(
            "the shards cover {} of the {n_points} grid points: a shard is missing",
            points.len()
        );
    }
    let out_path = match &m.out {
        Some(p) => p.clone(),
        None => {
            let dir = folder::sweep_folder(&axes, &comments);
            folder::refuse_another_sweep(&dir, &comments)?;
            dir
        }
    };
    let out = OutDir::open(&out_path, m.force)?;
    write_results(&out, &comments, &axes, rows, true)?;
    if m.verbosity.quiet {
        return Ok(());
    }
    println!(
        "merged {} shard files into {}",
        m.inputs.len(),
        out.path.display()
    );
    Ok(())
}
