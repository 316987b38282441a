//! `sweep merge`: join shards into exactly what one run writes.

use anyhow::{Context, Result, bail};

use crate::out::OutDir;

use super::grid::{Axis, parse_axis};
use super::output::{RunRow, write_results};
use super::{MergeArgs, RUN_HEADER};

/// Read the shards' sweep-runs.csv, check they belong to one sweep, and
/// write what a single run would have.
pub(super) fn merge(m: &MergeArgs) -> Result<()> {
    let mut comments: Option<Vec<String>> = None;
    let mut rows: Vec<RunRow> = Vec::new();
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
        for line in text.lines() {
            match line.strip_prefix("# ") {
                Some(rest) if body.is_empty() => {
                    if !rest.starts_with("shard ") {
                        c.push(rest.to_string());
                    }
                }
                _ => {
                    body.push_str(line);
                    body.push('\n');
                }
            }
        }
        match &comments {
            None => comments = Some(c),
            Some(prev) if *prev != c => bail!(
                "{} comes from a different sweep (its header differs from {})",
                path.display(),
                m.inputs[0].display()
            ),
            _ => {}
        }
        let mut rd = csv::Reader::from_reader(body.as_bytes());
        let hdr: Vec<String> = rd.headers()?.iter().map(str::to_string).collect();
        if hdr != RUN_HEADER {
            bail!(
                "{} is not a sweep-runs.csv (columns {:?})",
                path.display(),
                hdr
            );
        }
        for rec in rd.records() {
            let rec = rec.with_context(|| format!("reading {}", path.display()))?;
            let fields: Vec<String> = rec.iter().map(str::to_string).collect();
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
    let out = OutDir::open(&m.out, m.force)?;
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
