//! What a sweep writes: the CSV headers, the run and point tables, the
//! plot (drawn by [`super::figure`]) and the printed summary.

use std::collections::BTreeMap;

use anyhow::Result;
use chaomask_channel::ImpairSpec;

use crate::out::OutDir;

use super::figure::{LogX, plot};
use super::grid::{Axis, Value, point};
use super::payload::is_payload;
use super::payload_out::PayloadSummary;
use super::run::RunStatus;
use super::stats::mean_ci;
use super::{RUN_HEADER, SweepRun, cell};

#[allow(clippy::too_many_arguments)]
pub(super) fn header_comments(
    a: &SweepRun,
    model: &str,
    input: &std::path::Path,
    n: usize,
    fs: f64,
    axes: &[Axis],
    extra: Option<&ImpairSpec>,
    nu: f64,
    payload_bytes: Option<u64>,
) -> Vec<String> {
    let mut c = vec![
        format!("chaomask sweep {}", env!("CARGO_PKG_VERSION")),
        format!("model: {model}"),
        format!("message: {} ({n} samples at {fs} Hz)", input.display()),
        format!(
            "base seed {}, {} seeds per point; run seed = splitmix64(base, point, rep)",
            a.seed, a.seeds
        ),
        format!(
            "chaos peak {nu:.6} cycles per time unit; receiver coupling and lead-in designed on the discrete map (link::design_coupling, sigma 2) unless beta (held u = beta e2) or sigma (the receiver's design only, as rx --sigma) is swept"
        ),
        format!(
            "status: ok, not-locked (|e2| at the last lead-in sample >= max({}, {} x RMS of what the channel changed in the sync)), diverged (non-finite, or |e2| > {} x the sync RMS; left out of the means)",
            "1e-5 on f32, 1e-9 on f64",
            super::run::LOCK_NOISE_FACTOR,
            super::run::DIVERGED_E2
        ),
        format!(
            "defaults: snr inf, beta designed, level_db -30, mask x1, no quantisation, no mismatch, carrier 1000 Hz, wire f32; extra impairments: {}",
            extra
                .map(|e| e.to_string())
                .unwrap_or_else(|| "none".into())
        ),
        format!(
            "postfilter: {}",
            a.postfilter.clone().unwrap_or_else(|| "none".into())
        ),
    ];
    if let Some(bytes) = payload_bytes {
        // The message WAV gives only the sample rate.
        c[2] = format!("sample rate: {fs} Hz (the rate of {})", input.display());
        c.extend(super::payload::header_comments(bytes));
    }
    for ax in axes {
        c.push(format!(
            "axis {} = {}",
            ax.name,
            ax.values
                .iter()
                .map(Value::text)
                .collect::<Vec<_>>()
                .join(",")
        ));
    }
    c
}

pub(super) struct RunRow {
    pub(super) point: usize,
    pub(super) rep: u32,
    pub(super) fields: Vec<String>,
}

/// One grid point's runs: how many, their status counts, and the runs
/// whose numbers are measurements (a diverged receiver's are not).
pub(super) struct PointRuns<'a> {
    pub(super) point: usize,
    pub(super) n: usize,
    /// `ok`, `diverged` or `not-locked` (every run), or `mixed`.
    pub(super) status: &'static str,
    pub(super) n_not_locked: usize,
    pub(super) n_diverged: usize,
    pub(super) measured: Vec<&'a RunRow>,
    /// The axes' labels at this point, by axis name.
    pub(super) values: BTreeMap<String, String>,
}

/// `rows` grouped by point, in point order; column `status_col` holds
/// each run's [`RunStatus`] (unreadable counts as diverged).
pub(super) fn by_point<'a>(
    axes: &[Axis],
    rows: &'a [RunRow],
    status_col: usize,
) -> Vec<PointRuns<'a>> {
    let mut groups: BTreeMap<usize, Vec<&RunRow>> = BTreeMap::new();
    for r in rows {
        groups.entry(r.point).or_default().push(r);
    }
    let status =
        |r: &RunRow| RunStatus::parse(&r.fields[status_col]).unwrap_or(RunStatus::Diverged);
    groups
        .into_iter()
        .map(|(p, all)| {
            let count = |s: RunStatus| all.iter().filter(|r| status(r) == s).count();
            let (n_not_locked, n_diverged) =
                (count(RunStatus::NotLocked), count(RunStatus::Diverged));
            let point_status = if n_not_locked + n_diverged == 0 {
                "ok"
            } else if n_diverged == all.len() {
                "diverged"
            } else if n_not_locked == all.len() {
                "not-locked"
            } else {
                "mixed"
            };
            let (_, labels) = point(axes, p);
            PointRuns {
                point: p,
                n: all.len(),
                status: point_status,
                n_not_locked,
                n_diverged,
                measured: all
                    .iter()
                    .copied()
                    .filter(|r| status(r) != RunStatus::Diverged)
                    .collect(),
                values: axes
                    .iter()
                    .zip(labels)
                    .map(|(a, l)| (a.name.to_string(), l))
                    .collect(),
            }
        })
        .collect()
}

#[derive(serde::Serialize)]
pub(super) struct PointSummary {
    pub(super) point: usize,
    pub(super) values: BTreeMap<String, String>,
    pub(super) n: usize,
    /// `ok` (every run locked), `not-locked` or `diverged` (every run),
    /// else `mixed`; the counts say how many of each.
    pub(super) status: String,
    pub(super) n_not_locked: usize,
    pub(super) n_diverged: usize,
    pub(super) snr_mean_db: f64,
    pub(super) snr_ci95_db: f64,
    pub(super) seg_snr_mean_db: f64,
    pub(super) postfilter_mean_db: f64,
    pub(super) postfilter_gain_db: f64,
    pub(super) theory_db: Option<f64>,
}

/// Additive noise on the masked signal only: recovered SNR = channel SNR
/// plus the masking ratio (dB), both relative to the masked state's RMS.
pub(super) fn theory(values: &BTreeMap<String, String>) -> Option<f64> {
    let level: f64 = values
        .get("level_db")
        .and_then(|v| v.parse().ok())
        .unwrap_or(-30.0);
    let snr: f64 = values
        .get("snr_masked")
        .or_else(|| values.get("snr_both"))
        .and_then(|v| if v == "inf" { None } else { v.parse().ok() })?;
    Some(snr + level)
}

/// A sweep's point table: the audio scores, or a payload's error rates.
#[derive(serde::Serialize)]
#[serde(untagged)]
pub(super) enum Summary {
    Audio(Vec<PointSummary>),
    Payload(Vec<PayloadSummary>),
}

impl Summary {
    pub(super) fn print(&self, axes: &[Axis]) {
        match self {
            Summary::Audio(s) => print_summary(axes, s),
            Summary::Payload(s) => super::payload_out::print_summary(axes, s),
        }
    }
}

/// The per-run CSV's columns for this grid.
pub(super) fn run_header(axes: &[Axis]) -> &'static [&'static str] {
    if is_payload(axes) {
        &super::payload::RUN_HEADER
    } else {
        &RUN_HEADER
    }
}

pub(super) fn write_results(
    out: &OutDir,
    comments: &[String],
    axes: &[Axis],
    rows: Vec<RunRow>,
    complete: bool,
) -> Result<Summary> {
    write_results_with(out, comments, axes, rows, complete, LogX::Auto)
}

/// [`write_results`] with the plot's x scale chosen by `log_x`.
pub(super) fn write_results_with(
    out: &OutDir,
    comments: &[String],
    axes: &[Axis],
    mut rows: Vec<RunRow>,
    complete: bool,
    log_x: LogX,
) -> Result<Summary> {
    rows.sort_by_key(|r| (r.point, r.rep));
    out.write_csv(
        "sweep-runs.csv",
        comments,
        run_header(axes),
        rows.iter().map(|r| r.fields.clone()),
    )?;
    if is_payload(axes) {
        let summary = super::payload_out::summarise(out, comments, axes, &rows)?;
        if complete {
            super::ber_figure::plot(out, axes, &summary, log_x)?;
        }
        return Ok(Summary::Payload(summary));
    }
    let col = |r: &RunRow, i: usize| r.fields[i].parse::<f64>().unwrap_or(f64::NAN);
    let mut summary = Vec::new();
    for PointRuns {
        point: p,
        n,
        status,
        n_not_locked,
        n_diverged,
        measured: rs,
        values,
    } in by_point(axes, &rows, 7)
    {
        let snr: Vec<f64> = rs.iter().map(|r| col(r, 3)).collect();
        let seg: Vec<f64> = rs.iter().map(|r| col(r, 4)).collect();
        let pf: Vec<f64> = rs.iter().map(|r| col(r, 6)).collect();
        let (m, ci) = mean_ci(&snr);
        let pfm = mean_ci(&pf).0;
        summary.push(PointSummary {
            point: p,
            theory_db: theory(&values),
            values,
            n,
            status: status.into(),
            n_not_locked,
            n_diverged,
            snr_mean_db: m,
            snr_ci95_db: ci,
            seg_snr_mean_db: mean_ci(&seg).0,
            postfilter_mean_db: pfm,
            postfilter_gain_db: pfm - m,
        });
    }
    let mut header: Vec<&str> = axes.iter().map(|a| a.name).collect();
    header.extend([
        "point",
        "n",
        "status",
        "n_not_locked",
        "n_diverged",
        "snr_mean_db",
        "snr_ci95_db",
        "seg_snr_mean_db",
        "postfilter_mean_db",
        "postfilter_gain_db",
        "theory_db",
    ]);
    out.write_csv(
        "sweep.csv",
        comments,
        &header,
        summary.iter().map(|s| {
            let mut v: Vec<String> = axes.iter().map(|a| s.values[a.name].clone()).collect();
            v.extend([
                s.point.to_string(),
                s.n.to_string(),
                s.status.clone(),
                s.n_not_locked.to_string(),
                s.n_diverged.to_string(),
                cell(s.snr_mean_db),
                cell(s.snr_ci95_db),
                cell(s.seg_snr_mean_db),
                cell(s.postfilter_mean_db),
                cell(s.postfilter_gain_db),
                s.theory_db.map(cell).unwrap_or_default(),
            ]);
            v
        }),
    )?;
    if complete {
        plot(out, axes, &summary, log_x)?;
    }
    Ok(Summary::Audio(summary))
}

/// A point's status as the printed summary says it: `mixed` spelt out.
pub(super) fn status_text(
    status: &str,
    n: usize,
    n_not_locked: usize,
    n_diverged: usize,
) -> String {
    match status {
        "ok" | "diverged" | "not-locked" => status.to_string(),
        _ => format!("{n_not_locked} of {n} not locked, {n_diverged} diverged"),
    }
}

pub(super) fn print_summary(axes: &[Axis], summary: &[PointSummary]) {
    let mut head = String::new();
    for a in axes {
        head.push_str(&format!("{:>14}", a.name));
    }
    println!(
        "{head} {:>10} {:>8} {:>10} {:>10} {:>10}  status",
        "SNR dB", "±95%", "segSNR", "postfilt", "theory"
    );
    // A number, "inf" for an exact recovery, "-" when there is none.
    let v = |x: f64| {
        if x.is_nan() {
            "-".to_string()
        } else {
            format!("{x:.2}")
        }
    };
    for s in summary {
        let mut line = String::new();
        for a in axes {
            line.push_str(&format!("{:>14}", s.values[a.name]));
        }
        let status = status_text(&s.status, s.n, s.n_not_locked, s.n_diverged);
        println!(
            "{line} {:>10} {:>8} {:>10} {:>10} {:>10}  {status}",
            v(s.snr_mean_db),
            v(s.snr_ci95_db),
            v(s.seg_snr_mean_db),
            v(s.postfilter_mean_db),
            s.theory_db.map(v).unwrap_or_else(|| "-".into())
        );
    }
}
