//! `chaomask lyapunov-map`: the largest exponent over a grid of two
//! parameters, as CSV and a heat map.

use anyhow::{Result, bail};
use chaomask_cli::Progress;
use chaomask_core::orbit::{OrbitClass, SpectrumConfig};
use chaomask_core::{Circuit, Params};
use clap::Args;
use rayon::prelude::*;
use serde::Serialize;

use super::axis::parse_axis;
use super::column::{Column, column};
use super::heat::Heat;
use super::{check_span, short};
use crate::model::ModelArgs;
use crate::out::{OutDir, num};

#[derive(Args, Debug)]
pub struct LyapunovMapArgs {
    #[command(flatten)]
    pub model: ModelArgs,
    /// Horizontal axis NAME:FROM:TO (as for `bifurcation --param`).
    #[arg(long, default_value = "a:-6.5:-5.0")]
    pub x: String,
    /// Vertical axis NAME:FROM:TO.
    #[arg(long, default_value = "c:-0.75:-0.55")]
    pub y: String,
    /// Parameter values per axis (evenly spaced, ends included; as
    /// `bifurcation --steps`). Formerly --size, still accepted.
    #[arg(long = "steps", alias = "size", default_value_t = 60)]
    pub size: usize,
    /// Time units discarded before the record, per point.
    #[arg(long, default_value_t = 300.0)]
    pub transient: f64,
    /// Time units of record per point.
    #[arg(long, default_value_t = 1000.0)]
    pub duration: f64,
    /// Output folder.
    #[arg(long, default_value = "out/lyapunov-map")]
    pub out: std::path::PathBuf,
    /// Write into an output folder that holds other files.
    #[arg(long)]
    pub force: bool,
    /// Print the summary as JSON on stdout.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub verbosity: chaomask_cli::Verbosity,
}

#[derive(Serialize)]
struct MapSummary {
    model: String,
    x: String,
    y: String,
    size: usize,
    chaotic: usize,
    periodic: usize,
    other: usize,
    lambda1_max: f64,
    seconds: f64,
    files: Vec<String>,
}

pub fn lyapunov_map(a: &LyapunovMapArgs) -> Result<()> {
    let m = a.model.resolve()?;
    let (kx, x0, x1) = parse_axis(&a.x)?;
    let (ky, y0, y1) = parse_axis(&a.y)?;
    if a.size < 2 || a.size > 1000 {
        bail!("--steps = {} must be between 2 and 1000", a.size);
    }
    let cfg = SpectrumConfig {
        transient: check_span("--transient", a.transient, 0.0, 1e6)?,
        duration: check_span("--duration", a.duration, 10.0, 1e6)?,
        ..SpectrumConfig::default()
    };
    let circuit = m.circuit.unwrap_or(Circuit::PAPER);
    let n = a.size;
    let out = OutDir::open(&a.out, a.force)?;
    let t0 = std::time::Instant::now();
    a.verbosity.detail(format_args!(
        "chaomask lyapunov-map: {}; {n} x {n} points over {} x {}, transient {} + record {} time units each",
        m.describe(),
        a.x,
        a.y,
        cfg.transient,
        cfg.duration
    ));
    let pb = Progress::new("lyapunov-map", "points", (n * n) as u64, a.verbosity);
    let at = |lo: f64, hi: f64, i: usize| lo + (hi - lo) * i as f64 / (n - 1) as f64;
    let cells: Vec<(f64, f64, Column)> = (0..n * n)
        .into_par_iter()
        .map(|idx| {
            let (i, j) = (idx % n, idx / n);
            let (vx, vy) = (at(x0, x1, i), at(y0, y1, j));
            let (mut p, mut c) = (m.params, circuit);
            kx.set(&mut p, &mut c, vx);
            ky.set(&mut p, &mut c, vy);
            let col = column(&p, vx, &cfg, 0);
            pb.inc(1);
            (vx, vy, col)
        })
        .collect();
    pb.finish();
    let seconds = t0.elapsed().as_secs_f64();
    let csv = out.write_csv(
        "lyapunov-map.csv",
        &[
            m.describe(),
            format!(
                "largest Lyapunov exponent (QR with saltation, exact flow from (0.1, 0, 0)); transient {}, record {} time units",
                cfg.transient, cfg.duration
            ),
        ],
        &[kx.name(), ky.name(), "lambda1", "class", "period_k"],
        cells.iter().map(|(vx, vy, c)| {
            vec![
                num(*vx),
                num(*vy),
                num(c.lambda1),
                c.class.to_string(),
                c.period_k.map(|k| k.to_string()).unwrap_or_default(),
            ]
        }),
    )?;
    let base = (kx.value(&m.params, &circuit), ky.value(&m.params, &circuit));
    let title = format!(
        "Largest Lyapunov exponent over {} x {} ({})",
        kx.name(),
        ky.name(),
        m.source
    );
    let axes = (
        format!("{}{}", kx.name(), kx.unit()),
        format!("{}{}", ky.name(), ky.unit()),
    );
    let grid = Heat {
        title,
        axes,
        x: (x0, x1),
        y: (y0, y1),
        n,
        cells: cells.iter().map(|(_, _, c)| c.lambda1).collect(),
        mark: (
            base,
            format!("{} ({}, {})", m.source, short(base.0), short(base.1)),
        ),
        paper: {
            let pp = (
                kx.value(&Params::PAPER, &Circuit::PAPER),
                ky.value(&Params::PAPER, &Circuit::PAPER),
            );
            (pp != base).then_some(pp)
        },
    };
    grid.save(&out, "lyapunov-map")?;
    let count = |k: OrbitClass| cells.iter().filter(|c| c.2.class == k).count();
    let summary = MapSummary {
        model: m.describe(),
        x: a.x.clone(),
        y: a.y.clone(),
        size: n,
        chaotic: count(OrbitClass::Chaotic),
        periodic: count(OrbitClass::Periodic),
        other: n * n - count(OrbitClass::Chaotic) - count(OrbitClass::Periodic),
        lambda1_max: cells
            .iter()
            .map(|c| c.2.lambda1)
            .filter(|v| v.is_finite())
            .fold(f64::NEG_INFINITY, f64::max),
        seconds,
        files: vec![
            csv.display().to_string(),
            out.file("lyapunov-map.svg").display().to_string(),
            out.file("lyapunov-map.png").display().to_string(),
        ],
    };
    if a.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
        return Ok(());
    }
    if a.verbosity.quiet {
        return Ok(());
    }
    println!(
        "chaomask lyapunov-map — {} x {}, {n} x {n} points in {seconds:.1} s",
        a.x, a.y
    );
    println!(
        "chaotic {}, periodic {}, other {} (equilibrium, unbounded, or undetermined within the record: `chaomask orbit` decides one point); largest exponent up to {:.4}",
        summary.chaotic, summary.periodic, summary.other, summary.lambda1_max
    );
    println!("files: {}", summary.files.join(", "));
    Ok(())
}
