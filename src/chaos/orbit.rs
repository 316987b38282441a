//! `chaomask orbit`: classify a key's orbit from seeded starts (and, with
//! `--rate`, the transmitter's discrete map), as text or JSON.

use anyhow::{Result, bail};
use chaomask_core::link::dt_for_carrier;
use chaomask_core::orbit::{
    Classification, OrbitClass, SpectrumConfig, classify_flow, classify_map, seeded_starts,
};
use clap::Args;
use rayon::prelude::*;
use serde::Serialize;

use super::check_span;
use crate::model::{ModelArgs, fmt_seconds};

#[derive(Args, Debug)]
pub struct OrbitArgs {
    #[command(flatten)]
    pub model: ModelArgs,
    /// Number of seeded starts (start 0 is the key's initial state or
    /// (0.1, 0, 0); the others add a uniform ±0.1 to each state).
    #[arg(long, default_value_t = 20)]
    pub starts: usize,
    /// Seed of the starts (printed with the result).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Time units discarded before the record.
    #[arg(long, default_value_t = 500.0)]
    pub transient: f64,
    /// Time units of record (exponents, section points).
    #[arg(long, default_value_t = 2000.0)]
    pub duration: f64,
    /// Also classify the transmitter's discrete map at this sample rate (Hz)
    /// and --carrier-hz.
    #[arg(long)]
    pub rate: Option<f64>,
    /// Where the transmitter puts x2's RMS frequency (Hz), with --rate.
    #[arg(long, default_value_t = 1000.0)]
    pub carrier_hz: f64,
    /// Print the report as JSON on stdout.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub verbosity: chaomask_cli::Verbosity,
}

#[derive(Serialize)]
struct OrbitReport {
    model: String,
    seed: u64,
    starts: usize,
    /// The class every start agrees on, or `mixed`.
    class: String,
    period_k: Option<usize>,
    period_rc: Option<f64>,
    period_s: Option<f64>,
    lyapunov: Option<[f64; 3]>,
    lyapunov_sum: Option<f64>,
    kaplan_yorke: Option<f64>,
    floquet: Option<Vec<chaomask_core::orbit::Multiplier>>,
    largest_exponent_min: Option<f64>,
    largest_exponent_max: Option<f64>,
    /// `[q1, median, q3]` of the largest exponent over the starts.
    largest_exponent_quartiles: Option<[f64; 3]>,
    counts: Vec<(String, usize)>,
    runs: Vec<Classification>,
    map: Option<MapReport>,
}

#[derive(Serialize)]
struct MapReport {
    rate_hz: f64,
    carrier_hz: f64,
    dt: f64,
    class: String,
    period_k: Option<usize>,
    period_rc: Option<f64>,
    lyapunov: Option<[f64; 3]>,
    run: Classification,
}

pub fn orbit(a: &OrbitArgs) -> Result<()> {
    let m = a.model.resolve()?;
    if a.starts == 0 || a.starts > 1000 {
        bail!("--starts = {} must be between 1 and 1000", a.starts);
    }
    let cfg = SpectrumConfig {
        transient: check_span("--transient", a.transient, 0.0, 1e6)?,
        duration: check_span("--duration", a.duration, 10.0, 1e6)?,
        ..SpectrumConfig::default()
    };
    let base = m.start_state();
    let starts = seeded_starts(base, a.starts, a.seed);
    let runs: Vec<Classification> = starts
        .par_iter()
        .map(|&x0| classify_flow(&m.params, x0, &cfg))
        .collect::<Result<_, _>>()?;
    let mut counts: Vec<(String, usize)> = Vec::new();
    for r in &runs {
        let key = match r.period_k() {
            Some(k) => format!("{} (period-{k})", r.class),
            None => r.class.to_string(),
        };
        match counts.iter_mut().find(|(k, _)| *k == key) {
            Some((_, n)) => *n += 1,
            None => counts.push((key, 1)),
        }
    }
    let first = runs[0].clone();
    let agree = counts.len() == 1;
    let l1: Vec<f64> = runs
        .iter()
        .filter_map(|r| r.lyapunov.map(|l| l[0]))
        .collect();
    let map = match a.rate {
        Some(rate) => {
            check_span("--rate", rate, 1000.0, 1e6)?;
            let nu = m.carrier_nu()?;
            let dt = dt_for_carrier(nu, a.carrier_hz, rate)?;
            let run = classify_map(&m.params, dt, base, cfg.transient, cfg.duration)?;
            Some(MapReport {
                rate_hz: rate,
                carrier_hz: a.carrier_hz,
                dt,
                class: run.class.to_string(),
                period_k: run.period_k(),
                period_rc: run.period(),
                lyapunov: run.lyapunov,
                run,
            })
        }
        None => None,
    };
    let report = OrbitReport {
        model: m.describe(),
        seed: a.seed,
        starts: a.starts,
        class: if agree {
            first.class.to_string()
        } else {
            "mixed".into()
        },
        period_k: first.period_k().filter(|_| agree),
        period_rc: first.period().filter(|_| agree),
        period_s: first.period().filter(|_| agree).map(|t| t * m.rc),
        lyapunov: first.lyapunov,
        lyapunov_sum: first.lyapunov_sum,
        kaplan_yorke: first.kaplan_yorke,
        floquet: first.periodic.as_ref().map(|o| o.floquet.clone()),
        largest_exponent_min: l1.iter().copied().reduce(f64::min),
        largest_exponent_max: l1.iter().copied().reduce(f64::max),
        largest_exponent_quartiles: chaomask_core::windows::quartiles(&l1),
        counts,
        runs,
        map,
    };
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    if a.verbosity.quiet {
        return Ok(());
    }
    println!("chaomask orbit — {}", report.model);
    println!(
        "exact event-located flow with saltation; transient {} + record {} time units, followed up to {} until decided; {} starts, seed {}",
        cfg.transient, cfg.duration, cfg.max_duration, a.starts, a.seed
    );
    for (k, n) in &report.counts {
        println!("  {n:>4} start(s): {k}");
    }
    let x = first.start;
    println!(
        "start 0 ({}, {}, {}): {}",
        x[0],
        x[1],
        x[2],
        first.summary()
    );
    if let Some(l) = first.lyapunov {
        println!(
            "  Lyapunov spectrum [{:+.5}, {:+.5}, {:+.5}] per time unit, sum {:+.5} (trace c = {})",
            l[0],
            l[1],
            l[2],
            l.iter().sum::<f64>(),
            m.params.c
        );
    }
    if let (Some(lo), Some(hi)) = (report.largest_exponent_min, report.largest_exponent_max) {
        match &report.largest_exponent_quartiles {
            Some(q) => println!(
                "  largest exponent over the {} starts: median {:+.5}, quartiles [{:+.5}, {:+.5}], range {lo:+.5} .. {hi:+.5}",
                a.starts, q[1], q[0], q[2]
            ),
            None => println!("  largest exponent over the starts: {lo:+.5} .. {hi:+.5}"),
        }
    }
    if let Some(ky) = first.kaplan_yorke {
        println!("  Kaplan–Yorke dimension {ky:.4}");
    }
    if let Some(o) = &first.periodic {
        println!(
            "  period {:.6} time units = {} ({} returns to x1 = 0, x2 > 0; return times {})",
            o.period,
            fmt_seconds(o.period * m.rc),
            o.k,
            o.return_times
                .iter()
                .map(|t| format!("{t:.4}"))
                .collect::<Vec<_>>()
                .join(", ")
        );
        for (i, s) in o.points.iter().enumerate() {
            println!("    section point {i}: x2 = {:.8}, x3 = {:.8}", s[0], s[1]);
        }
        println!(
            "  Floquet multipliers {} (ln|mu|/T = [{:+.5}, {:+.5}, {:+.5}])",
            o.floquet
                .iter()
                .map(|z| if z.im == 0.0 {
                    format!("{:.6}", z.re)
                } else {
                    format!("{:.6}{:+.6}i", z.re, z.im)
                })
                .collect::<Vec<_>>()
                .join(", "),
            o.floquet_exponents[0],
            o.floquet_exponents[1],
            o.floquet_exponents[2]
        );
    }
    println!("  why: {}", first.why);
    if let Some(mr) = &report.map {
        println!(
            "transmitter's map at {} Hz, carrier {} Hz (dt = {:.4} time units per sample): {}",
            mr.rate_hz,
            mr.carrier_hz,
            mr.dt,
            mr.run.summary()
        );
        if let Some(l) = mr.lyapunov {
            println!(
                "  map spectrum [{:+.5}, {:+.5}, {:+.5}] per time unit; {}",
                l[0], l[1], l[2], mr.run.why
            );
        }
    }
    if first.class != OrbitClass::Chaotic {
        println!(
            "note: a non-chaotic carrier is a line spectrum (or a constant): a harmonic fit of the public sync signal removes it without the key"
        );
    }
    Ok(())
}
