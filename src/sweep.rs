//! `chaomask sweep`: the same transmitter → channel → receiver code, run
//! in-process over a grid of channel SNR, gain, masking level, masked
//! state, quantisation and key mismatch, several seeds per point, on all
//! cores; CSV plus a plot with the additive-noise theory line.
//! `--shard I/N` runs a deterministic slice; `sweep merge` joins slices
//! into exactly what one run writes.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use chaomask_channel::{ImpairContext, ImpairSpec, Impairments};
use chaomask_core::filter::Fir;
use chaomask_core::link::plan::BASE_STATE;
use chaomask_core::link::{
    Coupling, Design, LinkPlan, MaskState, MasterMap, Quant, Receiver, SlaveMap, Transmitter,
    master_start, peak_frequency, receiver_start,
};
use chaomask_core::metrics::{seg_snr_db, snr_db};
use chaomask_core::{Params, metrics};
use clap::{Args, Subcommand};
use rayon::prelude::*;

use crate::model::ModelArgs;
use crate::out::{OutDir, num};
use crate::plot::{Plot, Series};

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
    /// The shards' sweep-runs.csv files (or their folders).
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
    #[arg(long, default_value = "out/sweep")]
    pub out: PathBuf,
    #[arg(long)]
    pub force: bool,
}

#[derive(Args, Debug)]
pub struct SweepRun {
    #[command(flatten)]
    pub model: ModelArgs,
    /// A grid axis, NAME=VALUES, repeatable. Names: snr_masked, snr_sync,
    /// snr_both (dB, `inf` allowed), beta, level_db, mask (x1,x3), bits,
    /// mismatch (relative error of the receiver's parameter), mismatch_param
    /// (a,b,c,u0,u1; default c), carrier_hz, wire (f32,f64: the network
    /// wire's sample format; default f32). VALUES: FROM:TO:STEP or a,b,c.
    #[arg(long = "axis", value_name = "NAME=VALUES")]
    pub axes: Vec<String>,
    /// Seeds (replicates) per grid point.
    #[arg(long, default_value_t = 5)]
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
    /// Extra impairments applied after the swept ones (same grammar as `tx --impair`).
    #[arg(long)]
    pub impair: Option<String>,
    /// Also score the recovery band-limited to LOW-HIGH Hz (receiver post-filter).
    #[arg(long, value_name = "LOW-HIGH", num_args = 0..=1, default_missing_value = "100-4000")]
    pub postfilter: Option<String>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Run only grid points with index % N == I (for Slurm arrays, GNU parallel).
    #[arg(long, value_name = "I/N")]
    pub shard: Option<String>,
    #[arg(long, default_value = "out/sweep")]
    pub out: PathBuf,
    #[arg(long)]
    pub force: bool,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Axis names in the order the CSV lists them.
const AXES: [&str; 11] = [
    "snr_masked",
    "snr_sync",
    "snr_both",
    "beta",
    "level_db",
    "mask",
    "bits",
    "mismatch",
    "mismatch_param",
    "carrier_hz",
    "wire",
];

#[derive(Clone, Debug, PartialEq)]
enum Value {
    Num(f64),
    Word(String),
}

impl Value {
    fn text(&self) -> String {
        match self {
            Value::Num(v) if v.is_infinite() => "inf".into(),
            Value::Num(v) => format!("{v}"),
            Value::Word(w) => w.clone(),
        }
    }
    fn num(&self) -> f64 {
        match self {
            Value::Num(v) => *v,
            Value::Word(_) => f64::NAN,
        }
    }
}

#[derive(Clone, Debug)]
struct Axis {
    name: &'static str,
    values: Vec<Value>,
}

fn parse_axis(s: &str) -> Result<Axis> {
    let (name, vals) = s.split_once('=').ok_or_else(|| {
        anyhow::anyhow!("bad axis `{s}`: expected NAME=VALUES, e.g. snr_masked=0:80:5")
    })?;
    let name = AXES
        .iter()
        .find(|a| **a == name.trim())
        .copied()
        .ok_or_else(|| {
            anyhow::anyhow!(
                "bad axis `{s}`: unknown name `{name}` (known: {})",
                AXES.join(", ")
            )
        })?;
    let bad = |why: String| anyhow::anyhow!("bad axis `{s}`: {why}");
    let words = matches!(name, "mask" | "mismatch_param" | "wire");
    let values: Vec<Value> = if words {
        vals.split(',')
            .map(|w| w.trim().to_string())
            .filter(|w| !w.is_empty())
            .map(Value::Word)
            .collect()
    } else if vals.matches(':').count() == 2 {
        let p: Vec<&str> = vals.split(':').collect();
        let f = |t: &str| -> Result<f64> {
            let v: f64 = t
                .trim()
                .parse()
                .map_err(|_| bad(format!("`{t}` is not a number")))?;
            if !v.is_finite() {
                return Err(bad(format!("range bound `{t}` must be finite")));
            }
            Ok(v)
        };
        let (a, b, st) = (f(p[0])?, f(p[1])?, f(p[2])?);
        if st == 0.0 || (b - a) * st < 0.0 {
            return Err(bad(format!("step {st} does not go from {a} to {b}")));
        }
        let n = ((b - a) / st + 1e-9).floor() as usize + 1;
        if n > 100_000 {
            return Err(bad(format!("{n} values is too many")));
        }
        // Round away the float noise of a + i * step (0.030000000000000002).
        (0..n)
            .map(|i| Value::Num(((a + st * i as f64) * 1e9).round() / 1e9 + 0.0))
            .collect()
    } else {
        vals.split(',')
            .map(str::trim)
            .filter(|t| !t.is_empty())
            .map(|t| {
                if t == "inf" {
                    Ok(Value::Num(f64::INFINITY))
                } else {
                    let v: f64 = t
                        .parse()
                        .map_err(|_| bad(format!("`{t}` is not a number")))?;
                    if v.is_nan() {
                        return Err(bad("NaN is not a value".into()));
                    }
                    Ok(Value::Num(v))
                }
            })
            .collect::<Result<_>>()?
    };
    if values.is_empty() {
        return Err(bad("no values".into()));
    }
    for v in &values {
        match (name, v) {
            ("mask", Value::Word(w)) if MaskState::parse(w).is_none() => {
                return Err(bad(format!("mask `{w}` is not x1 or x3")));
            }
            ("wire", Value::Word(w)) if w != "f32" && w != "f64" => {
                return Err(bad(format!("wire `{w}` is not f32 or f64")));
            }
            ("mismatch_param", Value::Word(w)) if Params::PAPER.perturbed(w, 0.0).is_err() => {
                return Err(bad(format!(
                    "parameter `{w}` is not one of a, a_pos, b, c, u0, u1"
                )));
            }
            ("bits", Value::Num(b)) if !(b.fract() == 0.0 && (2.0..=32.0).contains(b)) => {
                return Err(bad(format!("bits {b} must be a whole number from 2 to 32")));
            }
            ("carrier_hz", Value::Num(f)) if !(f.is_finite() && *f > 0.0) => {
                return Err(bad(format!("carrier {f} Hz must be positive")));
            }
            ("beta" | "level_db" | "mismatch", Value::Num(v)) if !v.is_finite() => {
                return Err(bad(format!("{v} must be finite")));
            }
            _ => {}
        }
    }
    Ok(Axis { name, values })
}

/// One grid point: every axis's value (swept or default).
#[derive(Clone, Debug)]
struct Point {
    snr_masked: f64,
    snr_sync: f64,
    /// `None`: the gain designed for the point's time scale.
    beta: Option<f64>,
    level_db: f64,
    mask: MaskState,
    bits: Option<u8>,
    mismatch: f64,
    mismatch_param: String,
    carrier_hz: f64,
    /// The pairs cross an f64 wire (else f32).
    wire_f64: bool,
}

fn point(axes: &[Axis], idx: usize) -> (Point, Vec<String>) {
    let mut p = Point {
        snr_masked: f64::INFINITY,
        snr_sync: f64::INFINITY,
        beta: None,
        level_db: -30.0,
        mask: MaskState::X1,
        bits: None,
        mismatch: 0.0,
        mismatch_param: "c".into(),
        carrier_hz: 1000.0,
        wire_f64: false,
    };
    let mut rest = idx;
    let mut labels = Vec::new();
    // Last axis varies fastest.
    let mut picks = vec![0; axes.len()];
    for (i, a) in axes.iter().enumerate().rev() {
        picks[i] = rest % a.values.len();
        rest /= a.values.len();
    }
    for (a, &k) in axes.iter().zip(&picks) {
        let v = &a.values[k];
        labels.push(v.text());
        match a.name {
            "snr_masked" => p.snr_masked = v.num(),
            "snr_sync" => p.snr_sync = v.num(),
            "snr_both" => {
                p.snr_masked = v.num();
                p.snr_sync = v.num();
            }
            "beta" => p.beta = Some(v.num()),
            "level_db" => p.level_db = v.num(),
            "mask" => p.mask = MaskState::parse(&v.text()).expect("validated"),
            "bits" => p.bits = Some(v.num() as u8),
            "mismatch" => p.mismatch = v.num(),
            "mismatch_param" => p.mismatch_param = v.text(),
            "carrier_hz" => p.carrier_hz = v.num(),
            "wire" => p.wire_f64 = v.text() == "f64",
            _ => unreachable!("validated axis"),
        }
    }
    (p, labels)
}

/// splitmix64: a run's seed from the base seed, point and replicate.
fn run_seed(base: u64, point: usize, rep: u32) -> u64 {
    let mut z = base ^ (point as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ ((rep as u64) << 48);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// What depends only on the key and the time scale: computed once.
/// Everything a carrier's runs share: the link plan (core).
type Scale = LinkPlan;

fn scale(p: &Params, carrier: f64, fs: f64, nu: f64) -> Result<Scale> {
    let design = Design::Injection {
        sigma: chaomask_core::link::DESIGN_SIGMA,
    };
    Ok(LinkPlan::with_peak(
        p, fs, carrier, nu, design, BASE_STATE, None,
    )?)
}

struct RunResult {
    snr: f64,
    seg: f64,
    corr: f64,
    snr_pf: f64,
}

#[allow(clippy::too_many_arguments)]
fn run_one(
    key: &Params,
    sc: &Scale,
    pt: &Point,
    msg: &[f64],
    msg_rms: f64,
    fs: f64,
    extra: Option<&ImpairSpec>,
    pf: Option<&Fir>,
    seed: u64,
) -> Result<RunResult> {
    // The same seeded starts as `chaomask-tx --seed s` and
    // `chaomask-rx --seed s+1` (core::link::plan).
    let x0 = master_start(key, BASE_STATE, seed)?;
    let y0 = receiver_start(seed.wrapping_add(1));
    let k = pt.mask.index();
    let gain = sc.gain(pt.mask, pt.level_db, msg_rms);
    let mut tx = Transmitter {
        master: MasterMap::new(*key, sc.dt, Quant::None, x0),
        mask: pt.mask,
    };
    let rx_key = if pt.mismatch != 0.0 {
        key.perturbed(&pt.mismatch_param, pt.mismatch)?
    } else {
        *key
    };
    let mut rx = Receiver {
        slave: SlaveMap::with_coupling(
            rx_key,
            pt.beta
                .map(|beta| Coupling::Held { beta })
                .unwrap_or(sc.coupling),
            sc.dt,
            Quant::None,
            y0,
        ),
        mask: pt.mask,
    };
    let mut spec = String::new();
    if pt.snr_masked.is_finite() || pt.snr_sync.is_finite() {
        spec.push_str(&format!(
            "awgn:sync={}dB,masked={}dB",
            pt.snr_sync, pt.snr_masked
        ));
    }
    if let Some(b) = pt.bits {
        if !spec.is_empty() {
            spec.push(';');
        }
        spec.push_str(&format!("quantize:{b}"));
    }
    let mut spec: ImpairSpec = if spec.is_empty() {
        ImpairSpec::default()
    } else {
        spec.parse()?
    };
    if let Some(e) = extra {
        spec.samples.extend(e.samples.iter().cloned());
    }
    let s = &sc.stats;
    let msg_peak = gain * msg.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let f = chaomask_core::link::FullScale::of(s, pt.mask, msg_peak);
    let ctx = ImpairContext {
        sample_rate: fs,
        sync_rms: s.std[1],
        masked_rms: s.std[k],
        sync_full_scale: f.sync,
        masked_center: f.masked_center,
        masked_full_scale: f.masked,
    };
    let mut imp = if spec.samples.is_empty() {
        None
    } else {
        Some(Impairments::new(&spec, &ctx, seed ^ 0xA5A5)?)
    };
    let lead = sc.lead_in as usize;
    let total = lead + msg.len();
    const BLOCK: usize = 4096;
    let mut m = vec![0.0; BLOCK];
    let mut pairs = vec![[0.0; 2]; BLOCK];
    let mut out = vec![0.0; BLOCK];
    let mut e2 = vec![0.0; BLOCK];
    let mut rec = Vec::with_capacity(msg.len());
    let mut at = 0;
    while at < total {
        let n = BLOCK.min(total - at);
        for (i, v) in m[..n].iter_mut().enumerate() {
            let j = at + i;
            *v = if j >= lead { msg[j - lead] * gain } else { 0.0 };
        }
        tx.process_into(&m[..n], &mut pairs[..n]);
        if !pt.wire_f64 {
            // the network transports' default f32 wire
            for p in pairs[..n].iter_mut() {
                *p = [p[0] as f32 as f64, p[1] as f32 as f64];
            }
        }
        if let Some(i) = imp.as_mut() {
            i.process(&mut pairs[..n]);
        }
        rx.process_into(&pairs[..n], &mut out[..n], &mut e2[..n]);
        for (i, v) in out[..n].iter().enumerate() {
            if at + i >= lead {
                rec.push(v / gain);
            }
        }
        at += n;
    }
    let snr_pf = match pf {
        Some(f) => snr_db(msg, &f.apply(&rec)),
        None => f64::NAN,
    };
    Ok(RunResult {
        snr: snr_db(msg, &rec),
        seg: seg_snr_db(msg, &rec),
        corr: metrics::correlation(msg, &rec),
        snr_pf,
    })
}

/// Student-t 0.975 quantiles for n - 1 degrees of freedom.
fn t975(df: usize) -> f64 {
    const T: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
        2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
        2.052, 2.048, 2.045, 2.042,
    ];
    if df == 0 {
        f64::NAN
    } else if df <= 30 {
        T[df - 1]
    } else {
        1.96
    }
}

fn mean_ci(v: &[f64]) -> (f64, f64) {
    let finite: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    let n = finite.len();
    if n == 0 {
        return (f64::NAN, f64::NAN);
    }
    let m = finite.iter().sum::<f64>() / n as f64;
    if n == 1 {
        return (m, f64::NAN);
    }
    let var = finite.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (n - 1) as f64;
    (m, t975(n - 1) * (var / n as f64).sqrt())
}

const RUN_HEADER: [&str; 7] = [
    "point",
    "rep",
    "seed",
    "snr_db",
    "seg_snr_db",
    "correlation",
    "snr_postfilter_db",
];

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
    if a.seeds == 0 || a.seeds > 10_000 {
        bail!("--seeds = {} must be between 1 and 10000", a.seeds);
    }
    if !(a.duration_s.is_finite() && a.duration_s > 0.0) {
        bail!("--duration-s = {} must be positive", a.duration_s);
    }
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
        Some(band) => Some(chaomask_rx::sink::parse_band(band, fs)?),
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
    // The set-up (chaos check, time scales) runs in parallel too: it is
    // the serial part of a short sweep.
    let (chaotic, scales) = pool.install(|| {
        rayon::join(
            || model.check_chaotic(true),
            || -> Result<BTreeMap<u64, Scale>> {
                let nu = peak_frequency(&key, [0.1, 0.0, 0.0])?;
                let v: Vec<(u64, Scale)> = carriers
                    .par_iter()
                    .map(|&c| Ok((c.to_bits(), scale(&key, c, fs, nu)?)))
                    .collect::<Result<_>>()?;
                Ok(v.into_iter().collect())
            },
        )
    });
    chaotic?;
    let scales = scales?;
    let nu = scales
        .values()
        .next()
        .map(|s| s.nu_peak)
        .unwrap_or(f64::NAN);
    let jobs: Vec<(usize, u32)> = points
        .iter()
        .flat_map(|&p| (0..a.seeds).map(move |r| (p, r)))
        .collect();
    let bar = indicatif::ProgressBar::new(jobs.len() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "sweep {bar:40} {pos}/{len} runs, {elapsed} elapsed, eta {eta}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let results: Vec<(usize, u32, u64, RunResult)> = pool.install(|| {
        jobs.par_iter()
            .map(|&(p, r)| -> Result<_> {
                let (pt, _) = point(&axes, p);
                let sc = &scales[&pt.carrier_hz.to_bits()];
                let seed = run_seed(a.seed, p, r);
                let res = run_one(
                    &key,
                    sc,
                    &pt,
                    &msg,
                    msg_rms,
                    fs,
                    extra.as_ref(),
                    pf.as_ref(),
                    seed,
                )?;
                bar.inc(1);
                Ok((p, r, seed, res))
            })
            .collect::<Result<_>>()
    })?;
    bar.finish_and_clear();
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
    );
    let rows: Vec<RunRow> = results
        .iter()
        .map(|(p, r, seed, res)| RunRow {
            point: *p,
            rep: *r,
            fields: vec![
                p.to_string(),
                r.to_string(),
                seed.to_string(),
                num(res.snr),
                num(res.seg),
                num(res.corr),
                num(res.snr_pf),
            ],
        })
        .collect();
    let out = OutDir::open(&a.out, a.force)?;
    let mut all_comments = comments.clone();
    if let Some((i, n)) = shard {
        all_comments.push(format!("shard {i}/{n}"));
    }
    let summary = write_results(&out, &all_comments, &axes, rows, shard.is_none())?;
    let speed = format!(
        "{} runs of {:.2} s of audio + {:.2} s lead-in at {} Hz on {threads} threads in {elapsed:.2} s",
        results.len(),
        msg.len() as f64 / fs,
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
                "runs": results.len(),
                "seed": a.seed,
                "points": summary,
            }))?
        );
    } else {
        print_summary(&axes, &summary);
        println!("{speed}");
        println!("files: {}", out.path.display());
    }
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn header_comments(
    a: &SweepRun,
    model: &str,
    input: &std::path::Path,
    n: usize,
    fs: f64,
    axes: &[Axis],
    extra: Option<&ImpairSpec>,
    nu: f64,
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
            "chaos peak {nu:.6} cycles per time unit; receiver coupling and lead-in designed on the discrete map (link::design_coupling, sigma 2) unless beta (held u = beta e2) is swept"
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

struct RunRow {
    point: usize,
    rep: u32,
    fields: Vec<String>,
}

#[derive(serde::Serialize)]
struct PointSummary {
    point: usize,
    values: BTreeMap<String, String>,
    n: usize,
    snr_mean_db: f64,
    snr_ci95_db: f64,
    seg_snr_mean_db: f64,
    postfilter_mean_db: f64,
    postfilter_gain_db: f64,
    theory_db: Option<f64>,
}

/// Additive noise on the masked signal only: recovered SNR = channel SNR
/// plus the masking ratio (dB), both relative to the masked state's RMS.
fn theory(values: &BTreeMap<String, String>) -> Option<f64> {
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

fn write_results(
    out: &OutDir,
    comments: &[String],
    axes: &[Axis],
    mut rows: Vec<RunRow>,
    complete: bool,
) -> Result<Vec<PointSummary>> {
    rows.sort_by_key(|r| (r.point, r.rep));
    out.write_csv(
        "sweep-runs.csv",
        comments,
        &RUN_HEADER,
        rows.iter().map(|r| r.fields.clone()),
    )?;
    let mut by_point: BTreeMap<usize, Vec<&RunRow>> = BTreeMap::new();
    for r in &rows {
        by_point.entry(r.point).or_default().push(r);
    }
    let col = |r: &RunRow, i: usize| r.fields[i].parse::<f64>().unwrap_or(f64::NAN);
    let mut summary = Vec::new();
    for (p, rs) in &by_point {
        let (_, labels) = point(axes, *p);
        let values: BTreeMap<String, String> = axes
            .iter()
            .zip(labels)
            .map(|(a, l)| (a.name.to_string(), l))
            .collect();
        let snr: Vec<f64> = rs.iter().map(|r| col(r, 3)).collect();
        let seg: Vec<f64> = rs.iter().map(|r| col(r, 4)).collect();
        let pf: Vec<f64> = rs.iter().map(|r| col(r, 6)).collect();
        let (m, ci) = mean_ci(&snr);
        let pfm = mean_ci(&pf).0;
        summary.push(PointSummary {
            point: *p,
            theory_db: theory(&values),
            values,
            n: rs.len(),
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
                num(s.snr_mean_db),
                num(s.snr_ci95_db),
                num(s.seg_snr_mean_db),
                num(s.postfilter_mean_db),
                num(s.postfilter_gain_db),
                s.theory_db.map(num).unwrap_or_default(),
            ]);
            v
        }),
    )?;
    if complete {
        plot(out, axes, &summary)?;
    }
    Ok(summary)
}

fn plot(out: &OutDir, axes: &[Axis], summary: &[PointSummary]) -> Result<()> {
    // x: the first numeric axis; one series per combination of the others.
    let Some(xa) = axes.iter().find(|a| matches!(a.values[0], Value::Num(_))) else {
        return Ok(());
    };
    let mut groups: BTreeMap<String, Vec<&PointSummary>> = BTreeMap::new();
    for s in summary {
        let key: Vec<String> = axes
            .iter()
            .filter(|a| a.name != xa.name)
            .map(|a| format!("{}={}", a.name, s.values[a.name]))
            .collect();
        groups.entry(key.join(", ")).or_default().push(s);
    }
    let xnum = |s: &PointSummary| s.values[xa.name].parse::<f64>().unwrap_or(f64::NAN);
    let mut series = Vec::new();
    for (name, pts) in &groups {
        let label = if name.is_empty() {
            "measured (mean, 95% CI)".to_string()
        } else {
            name.clone()
        };
        let mut s = Series::line_points(
            label,
            pts.iter().map(|p| (xnum(p), p.snr_mean_db)).collect(),
        );
        s.errors = pts
            .iter()
            .map(|p| {
                (
                    xnum(p),
                    p.snr_mean_db - p.snr_ci95_db,
                    p.snr_mean_db + p.snr_ci95_db,
                )
            })
            .collect();
        series.push(s);
        if pts.iter().any(|p| p.postfilter_mean_db.is_finite()) {
            series.push(Series::line_points(
                format!("{name} post-filtered").trim().to_string(),
                pts.iter()
                    .map(|p| (xnum(p), p.postfilter_mean_db))
                    .collect(),
            ));
        }
    }
    let theory: Vec<(f64, f64)> = summary
        .iter()
        .filter_map(|s| s.theory_db.map(|t| (xnum(s), t)))
        .collect();
    // The theory line depends on the channel SNR and the masking level
    // only; drawn first so the measured points sit on top of it.
    if !theory.is_empty() && !axes.iter().any(|a| a.name == "level_db") {
        let mut t = theory;
        t.sort_by(|a, b| a.0.total_cmp(&b.0));
        t.dedup_by(|a, b| a.0 == b.0);
        series.insert(
            0,
            Series::line("theory: channel SNR + masking ratio (masked noise only)", t),
        );
    }
    Plot {
        title: format!("Recovered SNR vs {}", xa.name),
        x_label: xa.name.into(),
        y_label: "recovered SNR (dB)".into(),
        series,
        ..Plot::default()
    }
    .save(out, "sweep")
}

fn print_summary(axes: &[Axis], summary: &[PointSummary]) {
    let mut head = String::new();
    for a in axes {
        head.push_str(&format!("{:>14}", a.name));
    }
    println!(
        "{head} {:>10} {:>8} {:>10} {:>10} {:>10}",
        "SNR dB", "±95%", "segSNR", "postfilt", "theory"
    );
    for s in summary {
        let mut line = String::new();
        for a in axes {
            line.push_str(&format!("{:>14}", s.values[a.name]));
        }
        println!(
            "{line} {:>10.2} {:>8.2} {:>10.2} {:>10} {:>10}",
            s.snr_mean_db,
            s.snr_ci95_db,
            s.seg_snr_mean_db,
            if s.postfilter_mean_db.is_finite() {
                format!("{:.2}", s.postfilter_mean_db)
            } else {
                "-".into()
            },
            s.theory_db
                .map(|t| format!("{t:.2}"))
                .unwrap_or_else(|| "-".into())
        );
    }
}

/// Read the shards' sweep-runs.csv, check they belong to one sweep, and
/// write what a single run would have.
fn merge(m: &MergeArgs) -> Result<()> {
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
    println!(
        "merged {} shard files into {}",
        m.inputs.len(),
        out.path.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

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
