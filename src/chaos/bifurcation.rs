//! `chaomask bifurcation`: Poincaré points and the largest exponent against
//! one parameter, as CSV and plots.

use anyhow::{Result, bail};
use chaomask_cli::Progress;
use chaomask_core::orbit::{OrbitClass, SpectrumConfig};
use chaomask_core::{Circuit, Params};
use clap::Args;
use rayon::prelude::*;
use serde::Serialize;

use super::axis::{Knob, parse_axis};
use super::column::{Column, column};
use super::{check_span, short};
use crate::model::ModelArgs;
use crate::out::{OutDir, num};
use crate::plot::{Plot, Series};

#[derive(Args, Debug)]
pub struct BifurcationArgs {
    #[command(flatten)]
    pub model: ModelArgs,
    /// The parameter and its range, NAME:FROM:TO: a, b, c, u0, u1, a_pos,
    /// or a circuit value R, Rv, R1, R2 (ohms, 47k style), Vd.
    #[arg(long, default_value = "c:-0.75:-0.55")]
    pub param: String,
    /// Parameter values (evenly spaced, ends included).
    #[arg(long, default_value_t = 300)]
    pub steps: usize,
    /// Time units discarded before the record, per value.
    #[arg(long, default_value_t = 500.0)]
    pub transient: f64,
    /// Time units of record per value.
    #[arg(long, default_value_t = 1000.0)]
    pub duration: f64,
    /// Section points kept per value (the last ones of the record).
    #[arg(long, default_value_t = 150)]
    pub points: usize,
    /// Output folder.
    #[arg(long, default_value = "out/bifurcation")]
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
struct BifurcationReport {
    model: String,
    param: String,
    from: f64,
    to: f64,
    steps: usize,
    base_value: f64,
    chaotic: usize,
    periodic: usize,
    other: usize,
    seconds: f64,
    files: Vec<String>,
}

pub fn bifurcation(a: &BifurcationArgs) -> Result<()> {
    let m = a.model.resolve()?;
    let (knob, lo, hi) = parse_axis(&a.param)?;
    if a.steps < 2 || a.steps > 100_000 {
        bail!("--steps = {} must be between 2 and 100000", a.steps);
    }
    let cfg = SpectrumConfig {
        transient: check_span("--transient", a.transient, 0.0, 1e6)?,
        duration: check_span("--duration", a.duration, 10.0, 1e6)?,
        ..SpectrumConfig::default()
    };
    let circuit = m.circuit.unwrap_or(Circuit::PAPER);
    let base_value = knob.value(&m.params, &circuit);
    let out = OutDir::open(&a.out, a.force)?;
    let t0 = std::time::Instant::now();
    a.verbosity.detail(format_args!(
        "chaomask bifurcation: {}; {} values of {} in [{lo}, {hi}], transient {} + record {} time units each",
        m.describe(),
        a.steps,
        knob.name(),
        cfg.transient,
        cfg.duration
    ));
    let pb = Progress::new("bifurcation", "values", a.steps as u64, a.verbosity);
    let cols: Vec<Column> = (0..a.steps)
        .into_par_iter()
        .map(|i| {
            let v = lo + (hi - lo) * i as f64 / (a.steps - 1) as f64;
            let (mut p, mut c) = (m.params, circuit);
            knob.set(&mut p, &mut c, v);
            let col = column(&p, v, &cfg, a.points);
            pb.inc(1);
            col
        })
        .collect();
    pb.finish();
    let seconds = t0.elapsed().as_secs_f64();
    let name = knob.name();
    let csv_points = out.write_csv(
        "bifurcation-points.csv",
        &[
            m.describe(),
            format!(
                "Poincaré section x1 = 0, x2 > 0 of the exact flow from (0.1, 0, 0); transient {}, record {} time units; last {} points per value",
                cfg.transient, cfg.duration, a.points
            ),
        ],
        &[name, "x2", "x3"],
        cols.iter().flat_map(|c| {
            c.points
                .iter()
                .map(|q| vec![num(c.value), num(q[0]), num(q[1])])
                .collect::<Vec<_>>()
        }),
    )?;
    let csv_l = out.write_csv(
        "bifurcation-lyapunov.csv",
        &[m.describe()],
        &[name, "lambda1", "class", "period_k"],
        cols.iter().map(|c| {
            vec![
                num(c.value),
                num(c.lambda1),
                c.class.to_string(),
                c.period_k.map(|k| k.to_string()).unwrap_or_default(),
            ]
        }),
    )?;
    let base_label = format!("{} = {}", m.source, short(base_value));
    let in_range = base_value >= lo.min(hi) && base_value <= lo.max(hi);
    let mut vlines = Vec::new();
    if in_range {
        vlines.push((base_value, base_label.clone()));
    }
    // The paper's own point, when the model is not it.
    let paper_value = knob.value(&Params::PAPER, &Circuit::PAPER);
    if paper_value != base_value && paper_value >= lo.min(hi) && paper_value <= lo.max(hi) {
        vlines.push((
            paper_value,
            format!("paper: {name} = {}", short(paper_value)),
        ));
    }
    // The default key's point too, for a model parameter (its circuit
    // differs from the paper's in Rv, which a circuit knob would not show).
    let key_value = knob.value(&Params::DEFAULT, &Circuit::PAPER);
    if matches!(knob, Knob::Model(_))
        && key_value != base_value
        && key_value != paper_value
        && key_value >= lo.min(hi)
        && key_value <= lo.max(hi)
    {
        vlines.push((key_value, format!("default key: {name} = {key_value:.3}")));
    }
    Plot {
        title: format!("Bifurcation diagram: x2 on the section x1 = 0 against {name}"),
        x_label: format!("{name}{}", knob.unit()),
        y_label: "x2 at x1 = 0 (upward)".into(),
        series: vec![Series::points(
            "section points",
            cols.iter()
                .flat_map(|c| c.points.iter().map(move |q| (c.value, q[0])))
                .collect(),
        )],
        vlines: vlines.clone(),
        x_range: Some((lo.min(hi), lo.max(hi))),
        ..Plot::default()
    }
    .save(&out, "bifurcation")?;
    Plot {
        title: format!("Largest Lyapunov exponent (with saltation) against {name}"),
        x_label: format!("{name}{}", knob.unit()),
        y_label: "largest exponent (per time unit RC)".into(),
        series: vec![Series::line(
            "largest exponent",
            cols.iter()
                .filter(|c| c.lambda1.is_finite())
                .map(|c| (c.value, c.lambda1))
                .collect(),
        )],
        hlines: vec![(0.0, "exponent 0: chaotic above".into())],
        vlines,
        x_range: Some((lo.min(hi), lo.max(hi))),
        ..Plot::default()
    }
    .save(&out, "bifurcation-lyapunov")?;
    let count = |k: OrbitClass| cols.iter().filter(|c| c.class == k).count();
    let report = BifurcationReport {
        model: m.describe(),
        param: name.into(),
        from: lo,
        to: hi,
        steps: a.steps,
        base_value,
        chaotic: count(OrbitClass::Chaotic),
        periodic: count(OrbitClass::Periodic),
        other: a.steps - count(OrbitClass::Chaotic) - count(OrbitClass::Periodic),
        seconds,
        files: vec![
            csv_points.display().to_string(),
            csv_l.display().to_string(),
            out.file("bifurcation.svg").display().to_string(),
            out.file("bifurcation-lyapunov.svg").display().to_string(),
        ],
    };
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    if a.verbosity.quiet {
        return Ok(());
    }
    println!(
        "chaomask bifurcation — {} against {name} in [{lo}, {hi}], {} values in {seconds:.1} s",
        report.model, a.steps
    );
    println!(
        "chaotic {}, periodic {}, other {} (equilibrium, unbounded, or undetermined within the record: `chaomask orbit` decides one point)",
        report.chaotic, report.periodic, report.other
    );
    println!("files: {}", report.files.join(", "));
    Ok(())
}
