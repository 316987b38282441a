//! `chaomask sweep`: the same transmitter → channel → receiver code, run
//! in-process over a grid of channel SNR, gain, masking level, masked
//! state, quantisation and key mismatch, several seeds per point, on all
//! cores; CSV plus a plot with the additive-noise theory line.
//! `--shard I/N` runs a deterministic slice; `sweep merge` joins slices
//! into exactly what one run writes.
//!
//! # Layout
//! - [`mod@grid`]: axes, values, points, run seeds.
//! - [`mod@run`]: the link plan per carrier and one in-process run.
//! - [`mod@stats`]: means and intervals over seeds.
//! - [`mod@output`]: CSV, summary.
//! - [`mod@figure`]: the plot.
//! - [`mod@payload`]: the payload axes' runs (bits per symbol, coding).
//! - [`mod@payload_out`]: a payload sweep's point table.
//! - [`mod@ber_figure`]: a payload sweep's bit error rate picture.
//! - [`mod@merge`]: joining shards.
//! - [`mod@folder`]: where a sweep writes by default.

mod ber_figure;
mod figure;
mod folder;
mod grid;
mod merge;
mod output;
mod payload;
mod payload_out;
mod run;
mod stats;

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Result, bail};
use chaomask_channel::ImpairSpec;
use chaomask_core::metrics;
use clap::{Args, Subcommand};
use rayon::prelude::*;

use crate::model::ModelArgs;
use crate::out::{OutDir, num};

use chaomask_core::link::{Coupling, design_coupling};
use figure::LogX;
use grid::{Axis, parse_axis, point};
use merge::merge;
use output::{RunRow, header_comments, write_results_with};
use run::{RunResult, Scale, run_one, run_seed, scale};

#[derive(Args, Debug)]
#[command(args_conflicts_with_subcommands = true)]
pub struct SweepArgs {
    #[command(subcommand)]
    pub cmd: Option<SweepSub>,
    #[command(flatten)]
    pub run: SweepRun,
}

#[derive(Subcommand, Debug)]
pub enum SweepSub {
    /// Join the `sweep-runs.csv` of several shards into one result.
    Merge(MergeArgs),
}

#[derive(Args, Debug)]
pub struct MergeArgs {
    /// The shards' sweep-runs.csv files (or their folders). Empty shards
    /// (more shards than grid points) are fine; every grid point must be
    /// in one of them.
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
    /// Output folder (default: the one the unsharded sweep writes to,
    /// out/sweep/AXES-HASH).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Write into an output folder that holds other files.
    #[arg(long)]
    pub force: bool,
    #[command(flatten)]
    pub verbosity: chaomask_cli::Verbosity,
}

#[derive(Args, Debug)]
pub struct SweepRun {
    #[command(flatten)]
    pub model: ModelArgs,
    /// A grid axis, NAME=VALUES, repeatable. Names: snr_masked, snr_sync,
    /// snr_both (dB, `inf` allowed), beta, sigma (the receiver's design
    /// decay rate, as rx --sigma), level_db, mask (x1,x3), bits,
    /// mismatch (relative error of the receiver's parameter), mismatch_param
    /// (a,b,c,u0,u1; default c), carrier_hz, wire (f32,f64: the network
    /// wire's sample format; default f32), bits_per_symbol (1 to 16: send a
    /// digital payload of seeded random bytes as Gray PAM instead of the
    /// message) with coding (on,off: the RS code and interleaver; default
    /// on). VALUES: FROM:TO:STEP or a,b,c.
    #[arg(long = "axis", value_name = "NAME=VALUES")]
    pub axes: Vec<String>,
    /// Replicates per grid point, each with its own seed (derived from
    /// --seed). Formerly --seeds, still accepted.
    #[arg(long = "replicates", alias = "seeds", default_value_t = 5)]
    pub seeds: u32,
    /// Base seed; every run's own seed is derived from it and written in the CSV.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Message WAV (mono or downmixed; its rate is the simulation rate).
    #[arg(long)]
    pub input: Option<PathBuf>,
    /// Seconds of the message to use.
    #[arg(long, default_value_t = 10.0)]
    pub duration_s: f64,
    /// Bytes of the payload each run sends, with a bits_per_symbol axis
    /// (default 32768: 262144 data bits a run).
    #[arg(long, value_name = "N")]
    pub payload_bytes: Option<u64>,
    /// Extra impairments applied after the swept ones (same grammar as `tx --impair`).
    #[arg(long)]
    pub impair: Option<String>,
    /// Also score the recovery band-limited to LOW-HIGH Hz (receiver post-filter).
    #[arg(long, value_name = "LOW-HIGH", num_args = 0..=1, default_missing_value = "100-4000")]
    pub postfilter: Option<String>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Run only grid points with index % N == I, I from 0 (for Slurm
    /// arrays, GNU parallel; a shard may be empty).
    #[arg(long, value_name = "I/N")]
    pub shard: Option<String>,
    /// Output folder (default: out/sweep/AXES-HASH, HASH of the settings;
    /// a shard's in its shard-I-of-N subfolder).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Write into an output folder that holds other files.
    #[arg(long)]
    pub force: bool,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
    /// Log x axis on the plot: `--log-x` (on) or `--log-x=off`; by default on
    /// for a key-error (mismatch) axis of positive values and a geometric grid.
    #[arg(long, value_enum, value_name = "WHEN", num_args = 0..=1, require_equals = true, default_value_t = LogX::Auto, default_missing_value = "on")]
    pub log_x: LogX,
    #[command(flatten)]
    pub verbosity: chaomask_cli::Verbosity,
}

const RUN_HEADER: [&str; 8] = [
    "point",
    "rep",
    "seed",
    "snr_db",
    "seg_snr_db",
    "correlation",
    "snr_postfilter_db",
    "status",
];

/// A measurement for the CSV: empty when it is not a number (a run
/// without a post-filter, a receiver that diverged: its `status` says
/// which), never a bare NaN.
fn cell(v: f64) -> String {
    if v.is_nan() { String::new() } else { num(v) }
}

/// An audio run's CSV row, as [`RUN_HEADER`].
fn audio_row(p: usize, r: u32, seed: u64, res: &RunResult) -> RunRow {
    RunRow {
        point: p,
        rep: r,
        fields: vec![
            p.to_string(),
            r.to_string(),
            seed.to_string(),
            cell(res.snr),
            cell(res.seg),
            cell(res.corr),
            cell(res.snr_pf),
            res.status.as_str().to_string(),
        ],
    }
}

pub fn run(a: &SweepArgs) -> Result<()> {
    match &a.cmd {
        Some(SweepSub::Merge(m)) => merge(m),
        None => sweep(&a.run),
    }
}

fn parse_shard(s: &str) -> Result<(usize, usize)> {
    let (i, n) = s
        .split_once('/')
        .ok_or_else(|| anyhow::anyhow!("--shard `{s}` is not I/N, e.g. 0/4"))?;
    let i: usize = i
        .trim()
        .parse()
        .map_err(|_| anyhow::anyhow!("--shard `{s}`: `{i}` is not a whole number"))?;
    let n: usize = n
        .trim()
        .parse()
        .map_err(|_| anyhow::anyhow!("--shard `{s}`: `{n}` is not a whole number"))?;
    if n == 0 || i >= n {
        bail!("--shard `{s}`: need 0 <= I < N");
    }
    Ok((i, n))
}

fn sweep(a: &SweepRun) -> Result<()> {
    let t0 = Instant::now();
    let model = a.model.resolve()?;
    if a.axes.is_empty() {
        bail!(
            "the grid is empty: give at least one --axis NAME=VALUES, e.g. --axis snr_masked=0:80:5"
        );
    }
    let axes: Vec<Axis> = a
        .axes
        .iter()
        .map(|s| parse_axis(s))
        .collect::<Result<_>>()?;
    for (i, ax) in axes.iter().enumerate() {
        if axes[..i].iter().any(|b| b.name == ax.name) {
            bail!("axis `{}` is given twice", ax.name);
        }
    }
    figure::x_scale(figure::x_axis(&axes), a.log_x)?;
    if axes.iter().any(|x| x.name == "beta") && axes.iter().any(|x| x.name == "sigma") {
        bail!(
            "axes `beta` and `sigma` exclude each other: sigma sets the designed coupling, beta replaces it with the held u = beta e2"
        );
    }
    if a.seeds == 0 || a.seeds > 10_000 {
        bail!("--replicates = {} must be between 1 and 10000", a.seeds);
    }
    if !(a.duration_s.is_finite() && a.duration_s > 0.0) {
        bail!("--duration-s = {} must be positive", a.duration_s);
    }
    let payload_bytes = if payload::is_payload(&axes) {
        let n = a.payload_bytes.unwrap_or(payload::DEFAULT_PAYLOAD_BYTES);
        if !(1..=payload::MAX_PAYLOAD_BYTES).contains(&n) {
            bail!(
                "--payload-bytes = {n} must be between 1 and {}",
                payload::MAX_PAYLOAD_BYTES
            );
        }
        Some(n)
    } else {
        if axes.iter().any(|x| x.name == "coding") {
            bail!("axis `coding` is the payload's: give a bits_per_symbol axis too");
        }
        if let Some(n) = a.payload_bytes {
            bail!("--payload-bytes = {n} needs a bits_per_symbol axis (a payload to send)");
        }
        None
    };
    let n_points: usize = axes.iter().map(|x| x.values.len()).product();
    if n_points > 1_000_000 {
        bail!("the grid has {n_points} points; at most 1000000");
    }
    let shard = a.shard.as_deref().map(parse_shard).transpose()?;
    let extra: Option<ImpairSpec> = a.impair.as_deref().map(str::parse).transpose()?;
    if let Some(e) = &extra
        && !e.packet.is_none()
    {
        bail!("--impair: loss, reorder and duplicate have no meaning in an in-process sweep");
    }
    let input = a
        .input
        .clone()
        .unwrap_or_else(|| crate::demo::sample("speech-16k-mono-s16.wav"));
    let (info, mut msg) = chaomask_channel::message::read_message(&input)?;
    let fs = info.sample_rate as f64;
    let n_keep = ((a.duration_s * fs) as usize).min(msg.len());
    msg.truncate(n_keep);
    let msg_rms = metrics::rms(&msg);
    if msg_rms == 0.0 {
        bail!("{} is silent", input.display());
    }
    let pf = match &a.postfilter {
        Some(band) => {
            let (fir, note) = chaomask_rx::sink::parse_band(band, fs)?;
            if let Some(n) = note {
                eprintln!("note: {n}");
            }
            Some(fir)
        }
        None => None,
    };
    let threads = a.threads.unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    });
    if threads == 0 || threads > 1024 {
        bail!("--threads = {threads} must be between 1 and 1024");
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()?;
    let key = model.params;
    let points: Vec<usize> = (0..n_points)
        .filter(|p| shard.is_none_or(|(i, n)| p % n == i))
        .collect();
    let mut carriers: Vec<f64> = points
        .iter()
        .map(|&p| point(&axes, p).0.carrier_hz)
        .collect();
    carriers.sort_by(f64::total_cmp);
    carriers.dedup();
    let mut designs: Vec<(u64, u64)> = points
        .iter()
        .filter_map(|&p| {
            let pt = point(&axes, p).0;
            pt.sigma.map(|s| (pt.carrier_hz.to_bits(), s.to_bits()))
        })
        .collect();
    designs.sort();
    designs.dedup();
    // The set-up (chaos check, time scales) runs in parallel too: it is
    // the serial part of a short sweep.
    let (chaotic, scales) = pool.install(|| {
        rayon::join(
            || model.check_chaotic(true),
            || -> Result<(f64, BTreeMap<u64, Scale>)> {
                let nu = model.carrier_nu()?;
                let v: Vec<(u64, Scale)> = carriers
                    .par_iter()
                    .map(|&c| Ok((c.to_bits(), scale(&key, model.initial, c, fs, nu)?)))
                    .collect::<Result<_>>()?;
                Ok((nu, v.into_iter().collect()))
            },
        )
    });
    chaotic?;
    // An empty shard has no carriers but the same header as the others.
    let (nu, scales) = scales?;
    // The receivers a `sigma` axis asks for, designed once per time scale
    // (as chaomask-rx --sigma; the transmitter's lead-in stays sized for
    // the default design).
    let couplings: BTreeMap<(u64, u64), Coupling> = pool.install(|| {
        designs
            .par_iter()
            .map(|&(c, sg)| {
                let dt = scales[&c].dt;
                Ok(((c, sg), design_coupling(&key, dt, f64::from_bits(sg))?.0))
            })
            .collect::<Result<_>>()
    })?;
    let jobs: Vec<(usize, u32)> = points
        .iter()
        .flat_map(|&p| (0..a.seeds).map(move |r| (p, r)))
        .collect();
    let bar = chaomask_cli::Progress::new("sweep", "runs", jobs.len() as u64, a.verbosity);
    let results: Vec<RunRow> = pool.install(|| {
        jobs.par_iter()
            .map(|&(p, r)| -> Result<_> {
                let (pt, _) = point(&axes, p);
                let sc = &scales[&pt.carrier_hz.to_bits()];
                let coupling = match (pt.beta, pt.sigma) {
                    (Some(beta), _) => Coupling::Held { beta },
                    (None, Some(sg)) => couplings[&(pt.carrier_hz.to_bits(), sg.to_bits())],
                    (None, None) => sc.coupling,
                };
                let seed = run_seed(a.seed, p, r);
                if let Some(len) = payload_bytes {
                    let res = payload::run_payload(
                        &key,
                        sc,
                        coupling,
                        &pt,
                        len,
                        fs,
                        extra.as_ref(),
                        seed,
                    )?;
                    bar.inc(1);
                    return Ok(RunRow {
                        point: p,
                        rep: r,
                        fields: res.fields(p, r, seed),
                    });
                }
                let res = run_one(
                    &key,
                    sc,
                    coupling,
                    &pt,
                    &msg,
                    msg_rms,
                    fs,
                    extra.as_ref(),
                    pf.as_ref(),
                    seed,
                )?;
                bar.inc(1);
                Ok(audio_row(p, r, seed, &res))
            })
            .collect::<Result<_>>()
    })?;
    bar.finish();
    let elapsed = t0.elapsed().as_secs_f64();

    let comments = header_comments(
        a,
        &model.describe(),
        &input,
        msg.len(),
        fs,
        &axes,
        extra.as_ref(),
        nu,
        payload_bytes,
    );
    let n_runs = results.len();
    let out_path = match &a.out {
        Some(p) => p.clone(),
        None => folder::default_for(&axes, &comments, shard)?,
    };
    let out = OutDir::open(&out_path, a.force)?;
    let mut all_comments = comments.clone();
    if let Some((i, n)) = shard {
        all_comments.push(format!("shard {i}/{n}"));
    }
    let summary = write_results_with(
        &out,
        &all_comments,
        &axes,
        results,
        shard.is_none(),
        a.log_x,
    )?;
    let what = match payload_bytes {
        Some(n) => format!("{n} payload bytes"),
        None => format!("{:.2} s of audio", msg.len() as f64 / fs),
    };
    let speed = format!(
        "{n_runs} runs of {what} + {:.2} s lead-in at {} Hz on {threads} threads in {elapsed:.2} s",
        scales
            .values()
            .next()
            .map(|s| s.lead_in as f64 / fs)
            .unwrap_or(0.0),
        fs
    );
    if a.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({
                "elapsed_s": elapsed,
                "threads": threads,
                "runs": n_runs,
                "seed": a.seed,
                "points": summary,
            }))?
        );
    } else if a.verbosity.normal() {
        summary.print(&axes);
        println!("{speed}");
        println!("files: {}", out.path.display());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::grid::Value;
    use super::stats::mean_ci;
    use super::*;
    use chaomask_core::link::MaskState;

    #[test]
    fn axes_parse_and_reject() {
        let a = parse_axis("snr_masked=0:80:5").unwrap();
        assert_eq!(a.values.len(), 17);
        let a = parse_axis("snr_both=10,20,inf").unwrap();
        assert_eq!(a.values[2], Value::Num(f64::INFINITY));
        assert!(parse_axis("mask=x1,x3").is_ok());
        for bad in [
            "snr=1",
            "beta",
            "bits=1,40",
            "mask=x2",
            "beta=0:10:-1",
            "level_db=a,b",
            "mismatch_param=q",
            "beta=",
        ] {
            assert!(parse_axis(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn points_enumerate_the_grid() {
        let axes = vec![
            parse_axis("beta=-1,-2").unwrap(),
            parse_axis("mask=x1,x3").unwrap(),
        ];
        let (p, l) = point(&axes, 3);
        assert_eq!(p.beta, Some(-2.0));
        assert_eq!(p.mask, MaskState::X3);
        assert_eq!(l, vec!["-2", "x3"]);
    }

    #[test]
    fn seeds_differ_per_run() {
        assert_ne!(run_seed(1, 0, 0), run_seed(1, 0, 1));
        assert_ne!(run_seed(1, 0, 0), run_seed(1, 1, 0));
        assert_eq!(run_seed(7, 3, 2), run_seed(7, 3, 2));
    }

    #[test]
    fn ci_of_known_values() {
        let (m, ci) = mean_ci(&[1.0, 2.0, 3.0]);
        assert_eq!(m, 2.0);
        assert!((ci - 4.303 * (1.0f64 / 3.0).sqrt()).abs() < 1e-9);
    }
}
