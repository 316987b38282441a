//! Where the chaos is: `orbit` (classify a key's orbit), `bifurcation`
//! (Poincaré points and the largest exponent against one parameter) and
//! `lyapunov-map` (the largest exponent over two parameters). All on the
//! exact event-located flow with saltation ([`chaomask_core::orbit`]).

use anyhow::{Result, bail};
use chaomask_core::link::{dt_for_carrier, peak_frequency};
use chaomask_core::orbit::{
    Classification, OrbitClass, SpectrumConfig, classify_flow, classify_map, seeded_starts,
};
use chaomask_core::{Circuit, Params};
use clap::Args;
use plotters::prelude::*;
use rayon::prelude::*;
use serde::Serialize;

use crate::model::{ModelArgs, fmt_seconds};
use crate::out::{OutDir, num};
use crate::plot::{Plot, Series};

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
    /// Chaos spectral peak of the transmitter's time scale (Hz), with --rate.
    #[arg(long, default_value_t = 1000.0)]
    pub carrier_hz: f64,
    /// Print the report as JSON on stdout.
    #[arg(long)]
    pub json: bool,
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

fn check_span(name: &str, v: f64, lo: f64, hi: f64) -> Result<f64> {
    if !(v.is_finite() && v >= lo && v <= hi) {
        bail!("{name} = {v} must lie in [{lo}, {hi}]");
    }
    Ok(v)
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
    let base = m.initial.unwrap_or([0.1, 0.0, 0.0]);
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
            let nu = peak_frequency(&m.params, base)?;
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
        counts,
        runs,
        map,
    };
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    println!("chaomask orbit — {}", report.model);
    println!(
        "exact event-located flow with saltation; transient {} + record {} time units; {} starts, seed {}",
        cfg.transient, cfg.duration, a.starts, a.seed
    );
    for (k, n) in &report.counts {
        println!("  {n:>4} start(s): {k}");
    }
    println!("start 0 {:?}: {}", first.start, first.summary());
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
        println!("  largest exponent over the starts: {lo:+.5} .. {hi:+.5}");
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

/// One parameter by name: the model's (a, b, c, u0, u1, a_pos) or a
/// circuit component (R, Rv, R1, R2 in ohms, Vd in volts; the others
/// keep the base circuit's values).
#[derive(Clone, Copy, Debug)]
enum Knob {
    Model(&'static str),
    Circuit(&'static str),
}

impl Knob {
    fn parse(s: &str) -> Result<Knob> {
        Ok(match s {
            "a" | "a_neg" => Knob::Model("a"),
            "b" => Knob::Model("b"),
            "c" => Knob::Model("c"),
            "u0" | "u_pos" => Knob::Model("u0"),
            "u1" | "u_neg" => Knob::Model("u1"),
            "a_pos" => Knob::Model("a_pos"),
            "R" | "r" => Knob::Circuit("R"),
            "Rv" | "rv" => Knob::Circuit("Rv"),
            "R1" | "r1" => Knob::Circuit("R1"),
            "R2" | "r2" => Knob::Circuit("R2"),
            "Vd" | "vd" => Knob::Circuit("Vd"),
            other => bail!(
                "unknown parameter `{other}` (model: a, b, c, u0, u1, a_pos; circuit: R, Rv, R1, R2, Vd)"
            ),
        })
    }
    fn name(&self) -> &'static str {
        match self {
            Knob::Model(n) | Knob::Circuit(n) => n,
        }
    }
    fn unit(&self) -> &'static str {
        match self {
            Knob::Model(_) => "",
            Knob::Circuit("Vd") => " (V)",
            Knob::Circuit(_) => " (ohm)",
        }
    }
    /// The base point's value of this knob.
    fn value(&self, p: &Params, c: &Circuit) -> f64 {
        match self {
            Knob::Model("a") => p.a_neg,
            Knob::Model("b") => p.b,
            Knob::Model("c") => p.c,
            Knob::Model("u0") => p.u_pos,
            Knob::Model("u1") => p.u_neg,
            Knob::Model(_) => p.a_pos,
            Knob::Circuit("R") => c.r,
            Knob::Circuit("Rv") => c.rv,
            Knob::Circuit("R1") => c.r1,
            Knob::Circuit("R2") => c.r2,
            Knob::Circuit(_) => c.vd,
        }
    }
    fn set(&self, p: &mut Params, c: &mut Circuit, v: f64) {
        match self {
            Knob::Model("a") => p.a_neg = v,
            Knob::Model("b") => p.b = v,
            Knob::Model("c") => p.c = v,
            Knob::Model("u0") => p.u_pos = v,
            Knob::Model("u1") => p.u_neg = v,
            Knob::Model(_) => p.a_pos = v,
            Knob::Circuit(n) => {
                match *n {
                    "R" => c.r = v,
                    "Rv" => c.rv = v,
                    "R1" => c.r1 = v,
                    "R2" => c.r2 = v,
                    _ => c.vd = v,
                }
                *p = c.params();
            }
        }
    }
}

/// `NAME:FROM:TO`.
fn parse_axis(s: &str) -> Result<(Knob, f64, f64)> {
    let parts: Vec<&str> = s.split(':').collect();
    if parts.len() != 3 {
        bail!("axis `{s}` is not NAME:FROM:TO (e.g. c:-0.75:-0.55)");
    }
    let knob = Knob::parse(parts[0])?;
    let num = |t: &str| -> Result<f64> {
        let v = chaomask_core::params::parse_engineering(t)
            .map_err(|why| anyhow::anyhow!("axis `{s}`: `{t}`: {why}"))?;
        if !v.is_finite() {
            bail!("axis `{s}`: `{t}` is not finite");
        }
        Ok(v)
    };
    let (lo, hi) = (num(parts[1])?, num(parts[2])?);
    if lo == hi {
        bail!("axis `{s}`: FROM and TO are equal");
    }
    Ok((knob, lo, hi))
}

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
}

struct Column {
    value: f64,
    class: OrbitClass,
    period_k: Option<usize>,
    lambda1: f64,
    points: Vec<[f64; 2]>,
}

fn bar(n: usize, what: &str) -> indicatif::ProgressBar {
    let b = indicatif::ProgressBar::new(n as u64);
    b.set_style(
        indicatif::ProgressStyle::with_template(&format!(
            "{what} {{bar:40}} {{pos}}/{{len}}, {{elapsed}} elapsed, eta {{eta}}"
        ))
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    b
}

/// Classify one parameter point, keeping the last `keep` section points.
fn column(p: &Params, value: f64, cfg: &SpectrumConfig, keep: usize) -> Column {
    use chaomask_core::flow::{Flow, Pwa, settle_flow};
    let fail = |class| Column {
        value,
        class,
        period_k: None,
        lambda1: f64::NAN,
        points: Vec::new(),
    };
    if p.validate().is_err() {
        return fail(OrbitClass::Unbounded);
    }
    let Ok(mut f) = Flow::new(Pwa::jerk(p), &[0.1, 0.0, 0.0], cfg.h, Some(0)) else {
        return fail(OrbitClass::Unbounded);
    };
    if settle_flow(&mut f, cfg.transient).is_err() {
        return fail(OrbitClass::Unbounded);
    }
    let mut pts = Vec::new();
    let Ok(l) = chaomask_core::orbit::flow_spectrum(&mut f, cfg.duration, cfg.renorm, &mut |c| {
        if c.switch == 0 && c.upward {
            pts.push([c.z[1], c.z[2]]);
        }
    }) else {
        return fail(OrbitClass::Unbounded);
    };
    let scale = chaomask_core::orbit::section_scale(&pts);
    let k =
        chaomask_core::orbit::detect_period(&pts, chaomask_core::orbit::FLOW_PERIOD_TOL * scale);
    let class = if pts.len() < 2 {
        OrbitClass::Equilibrium
    } else if k.is_some() {
        OrbitClass::Periodic
    } else if l[0] > chaomask_core::orbit::CHAOS_MIN_EXPONENT {
        OrbitClass::Chaotic
    } else {
        OrbitClass::QuasiPeriodic
    };
    let from = pts.len().saturating_sub(keep);
    Column {
        value,
        class,
        period_k: k,
        lambda1: l[0],
        points: pts[from..].to_vec(),
    }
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
    let pb = bar(a.steps, "bifurcation");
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
    pb.finish_and_clear();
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
        hlines: vec![(0.0, "zero".into())],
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
    println!(
        "chaomask bifurcation — {} against {name} in [{lo}, {hi}], {} values in {seconds:.1} s",
        report.model, a.steps
    );
    println!(
        "chaotic {}, periodic {}, other {} (equilibrium, quasi-periodic or unbounded)",
        report.chaotic, report.periodic, report.other
    );
    println!("files: {}", report.files.join(", "));
    Ok(())
}

fn short(v: f64) -> String {
    if v.abs() >= 1000.0 {
        format!("{:.4}k", v / 1000.0)
    } else {
        format!("{v}")
    }
}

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
    /// Grid points per axis.
    #[arg(long, default_value_t = 60)]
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
        bail!("--size = {} must be between 2 and 1000", a.size);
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
    let pb = bar(n * n, "lyapunov-map");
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
    pb.finish_and_clear();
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
    println!(
        "chaomask lyapunov-map — {} x {}, {n} x {n} points in {seconds:.1} s",
        a.x, a.y
    );
    println!(
        "chaotic {}, periodic {}, other {} (equilibrium, quasi-periodic or unbounded); largest exponent up to {:.4}",
        summary.chaotic, summary.periodic, summary.other, summary.lambda1_max
    );
    println!("files: {}", summary.files.join(", "));
    Ok(())
}

/// A heat map of the largest exponent: blue (≤ 0, periodic) to red
/// (chaotic), grey for unbounded, the base point marked.
struct Heat {
    title: String,
    axes: (String, String),
    x: (f64, f64),
    y: (f64, f64),
    n: usize,
    cells: Vec<f64>,
    mark: ((f64, f64), String),
    /// The paper's point, when the mark is another.
    paper: Option<(f64, f64)>,
}

impl Heat {
    fn colour(&self, v: f64, vmax: f64) -> RGBColor {
        if !v.is_finite() {
            return RGBColor(170, 170, 170);
        }
        if v <= 0.005 {
            // periodic / stable: blue, darker the more negative
            let s = (-v / 0.1).clamp(0.0, 1.0);
            return RGBColor((200.0 - 150.0 * s) as u8, (220.0 - 150.0 * s) as u8, 255);
        }
        let s = (v / vmax).clamp(0.0, 1.0);
        RGBColor(255, (235.0 * (1.0 - s)) as u8, (120.0 * (1.0 - s)) as u8)
    }

    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, plotters::coord::Shift>) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        let e = |err: DrawingAreaErrorKind<DB::ErrorType>| anyhow::anyhow!("plot: {err:?}");
        root.fill(&WHITE).map_err(e)?;
        let (xl, xh) = (self.x.0.min(self.x.1), self.x.0.max(self.x.1));
        let (yl, yh) = (self.y.0.min(self.y.1), self.y.0.max(self.y.1));
        let dx = (xh - xl) / (self.n - 1) as f64;
        let dy = (yh - yl) / (self.n - 1) as f64;
        let mut chart = ChartBuilder::on(&root)
            .caption(&self.title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(60)
            .build_cartesian_2d(xl - dx / 2.0..xh + dx / 2.0, yl - dy / 2.0..yh + dy / 2.0)
            .map_err(e)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc(&self.axes.0)
            .y_desc(&self.axes.1)
            .label_style(("sans-serif", 14))
            .draw()
            .map_err(e)?;
        let vmax = self
            .cells
            .iter()
            .copied()
            .filter(|v| v.is_finite())
            .fold(0.02, f64::max);
        let at = |lo: f64, hi: f64, i: usize| lo + (hi - lo) * i as f64 / (self.n - 1) as f64;
        chart
            .draw_series(self.cells.iter().enumerate().map(|(idx, &v)| {
                let (i, j) = (idx % self.n, idx / self.n);
                let (cx, cy) = (at(self.x.0, self.x.1, i), at(self.y.0, self.y.1, j));
                Rectangle::new(
                    [
                        (cx - dx / 2.0, cy - dy / 2.0),
                        (cx + dx / 2.0, cy + dy / 2.0),
                    ],
                    self.colour(v, vmax).filled(),
                )
            }))
            .map_err(e)?;
        let (bx, by) = self.mark.0;
        chart
            .draw_series(std::iter::once(Cross::new(
                (bx, by),
                8,
                BLACK.stroke_width(3),
            )))
            .map_err(e)?
            .label(self.mark.1.clone())
            .legend(|(x, y)| Cross::new((x + 8, y), 5, BLACK.stroke_width(2)));
        if let Some(pp) = self.paper {
            chart
                .draw_series(std::iter::once(Circle::new(pp, 7, BLACK.stroke_width(3))))
                .map_err(e)?
                .label(format!("paper ({}, {})", short(pp.0), short(pp.1)))
                .legend(|(x, y)| Circle::new((x + 8, y), 5, BLACK.stroke_width(2)));
        }
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(xl, yl), (xl, yl)],
                RGBColor(255, 0, 0).filled(),
            )))
            .map_err(e)?
            .label(format!("red: chaotic (largest exponent up to {vmax:.3})"))
            .legend(|(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], RED.filled()));
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(xl, yl), (xl, yl)],
                RGBColor(80, 90, 255).filled(),
            )))
            .map_err(e)?
            .label("blue: periodic or stable (exponent <= 0); grey: unbounded")
            .legend(|(x, y)| {
                Rectangle::new(
                    [(x, y - 5), (x + 12, y + 5)],
                    RGBColor(80, 90, 255).filled(),
                )
            });
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .background_style(WHITE.mix(0.9))
            .border_style(BLACK.mix(0.4))
            .label_font(("sans-serif", 13))
            .draw()
            .map_err(e)?;
        root.present().map_err(e)?;
        Ok(())
    }

    fn save(&self, out: &OutDir, stem: &str) -> Result<()> {
        crate::plot::save_svg_png(self, out, stem, (900, 700))
    }
}

impl crate::plot::Picture for Heat {
    fn draw_on<DB: DrawingBackend>(
        &self,
        root: DrawingArea<DB, plotters::coord::Shift>,
    ) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        self.draw(root)
    }
}
