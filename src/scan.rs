//! `chaomask scan`: the largest conditional Lyapunov exponent against one
//! controller gain, from several master starts, with every synchronisation
//! window and the threshold beyond which the exponent stays negative.
//!
//! The exponent is the error dynamics linearised on the synchronised state
//! along the master's exact flow (saltation at every crossing,
//! [`chaomask_core::orbit::conditional_spectrum`]); beside it, for start 0,
//! an independent two-trajectory estimate on the coupled flow and, when the
//! master is periodic, the exact Floquet exponent of the error monodromy.

use anyhow::{Result, bail};
use chaomask_core::ControlLaw;
use chaomask_core::design::Gain;
use chaomask_core::link::link_conditional_lyapunov;
use chaomask_core::orbit::{
    OrbitClass, PeriodicOrbit, SpectrumConfig, classify_flow, conditional_floquet,
    conditional_spectrum, conditional_step, conditional_two_trajectory, lyapunov_spectrum,
    seeded_starts,
};
use chaomask_core::windows::{Windows, quartiles, sync_windows};
use clap::Args;
use rayon::prelude::*;
use serde::Serialize;

use crate::lab::check_h;
use crate::model::{ModelArgs, finite};
use crate::out::{OutDir, num};
use crate::plot::{Plot, Series};

#[derive(Args, Debug)]
pub struct ScanArgs {
    #[command(flatten)]
    pub model: ModelArgs,
    /// Which gain to scan: alpha | beta | gamma.
    #[arg(long, default_value = "beta")]
    pub gain: String,
    /// First gain value of the scan.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub from: f64,
    /// Last gain value of the scan.
    #[arg(long, default_value_t = -20.0, allow_hyphen_values = true)]
    pub to: f64,
    /// Gain values, evenly spaced from --from to --to (ends included).
    #[arg(long, default_value_t = 41)]
    pub steps: usize,
    /// Master starts (the key's initial state, or (0.1, 0, 0), and seeded
    /// offsets of ±0.1): the curve is their median, the threshold is given
    /// with its quartiles over them.
    #[arg(long, default_value_t = 8)]
    pub starts: usize,
    /// Time units per exponent estimate (after the transient).
    #[arg(long, default_value_t = 2000.0)]
    pub duration: f64,
    /// Time units the master runs before the estimate.
    #[arg(long, default_value_t = 500.0)]
    pub transient: f64,
    /// A gain synchronises when its exponent is below -margin (per time
    /// unit): the estimator's resolution, so that an exponent within it of
    /// 0 counts as no evidence either way.
    #[arg(long, default_value_t = 1e-3)]
    pub margin: f64,
    /// Look interval of the exact flow (time units; at least 0.05 is used,
    /// shortened for strong gains: the exact flow's exponent does not
    /// depend on it).
    #[arg(long, default_value_t = 0.01)]
    pub h: f64,
    /// Also scan the discrete receiver map at this sample step (time units
    /// per sample), as the transmitter/receiver run it.
    #[arg(long)]
    pub dt: Option<f64>,
    /// Seed for the master's starts (printed with the result).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Output folder for the CSV and the picture.
    #[arg(long, default_value = "out/scan")]
    pub out: std::path::PathBuf,
    /// Write into an output folder that holds other files.
    #[arg(long)]
    pub force: bool,
    /// Print the report as JSON on stdout.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub verbosity: chaomask_cli::Verbosity,
}

#[derive(Serialize)]
struct ScanPoint {
    gain: f64,
    /// Median over the starts.
    cle: f64,
    cle_q1: f64,
    cle_q3: f64,
    /// Start 0, two trajectories on the coupled flow (independent check).
    two_trajectory: f64,
    /// The error monodromy's Floquet exponent, when the master is periodic.
    floquet: Option<f64>,
    link_cle: Option<f64>,
}

/// The threshold from each start's own curve.
#[derive(Serialize)]
struct ThresholdSpread {
    /// Quartiles `[q1, median, q3]` over the starts that have one.
    quartiles: Option<[f64; 3]>,
    /// Starts whose curve has a threshold in the range.
    with: usize,
    /// Starts whose curve does not stay negative to the scan's end.
    without: usize,
    per_start: Vec<Option<f64>>,
}

#[derive(Serialize)]
struct ScanReport {
    model: String,
    gain: String,
    seed: u64,
    starts: usize,
    duration: f64,
    transient: f64,
    margin: f64,
    /// The look interval used for every gain (one master trajectory per
    /// start for the whole scan).
    h: f64,
    /// Median largest Lyapunov exponent of the free master over the starts.
    master_lyapunov: f64,
    /// How the free master's orbit from start 0 is classified.
    master_class: String,
    points: Vec<ScanPoint>,
    /// Every interval `[from, to]` (scan order) where the median exponent
    /// is below -margin, ends refined by bisection on the exponent.
    windows: Vec<[f64; 2]>,
    /// The gain beyond which the median exponent stays below -margin to the
    /// scan's end (the start of the last window, when it reaches the end).
    threshold: Option<f64>,
    threshold_over_starts: ThresholdSpread,
    link_windows: Vec<[f64; 2]>,
    link_threshold: Option<f64>,
    fastest_gain: f64,
    fastest_cle: f64,
    /// Routh boundary of A1 for this gain (for comparison).
    routh_a1: String,
    paper: &'static str,
    files: Vec<String>,
}

/// Median of finite values (NaN when none).
fn median(v: &[f64]) -> f64 {
    quartiles(v).map_or(f64::NAN, |q| q[1])
}

/// The exponent estimators of one scan: the same starts, the same look
/// interval for every gain.
struct Estimator<'a> {
    params: &'a chaomask_core::Params,
    gain: Gain,
    starts: Vec<[f64; 3]>,
    cfg: SpectrumConfig,
}

impl Estimator<'_> {
    fn law(&self, g: f64) -> ControlLaw {
        ControlLaw::Linear(self.gain.gains(g))
    }
    fn one(&self, g: f64, start: usize) -> Result<f64> {
        Ok(conditional_spectrum(self.params, self.law(g), self.starts[start], &self.cfg)?[0])
    }
    fn all(&self, g: f64) -> Result<Vec<f64>> {
        (0..self.starts.len())
            .into_par_iter()
            .map(|s| self.one(g, s))
            .collect()
    }
    fn median(&self, g: f64) -> Result<f64> {
        Ok(median(&self.all(g)?))
    }
}

pub fn scan(a: &ScanArgs) -> Result<()> {
    let m = a.model.resolve()?;
    let gain = Gain::parse(&a.gain)
        .ok_or_else(|| anyhow::anyhow!("--gain `{}` is not alpha, beta or gamma", a.gain))?;
    finite("--from", a.from)?;
    finite("--to", a.to)?;
    check_h(a.h)?;
    if a.steps < 2 || a.steps > 10_000 {
        bail!("--steps = {} must be between 2 and 10000", a.steps);
    }
    if a.starts == 0 || a.starts > 1000 {
        bail!("--starts = {} must be between 1 and 1000", a.starts);
    }
    if !(a.duration.is_finite() && a.duration >= 10.0 && a.duration <= 1e6) {
        bail!(
            "--duration = {} must be in [10, 1e6] time units",
            a.duration
        );
    }
    if !(a.transient.is_finite() && a.transient >= 0.0 && a.transient <= 1e6) {
        bail!(
            "--transient = {} must be in [0, 1e6] time units",
            a.transient
        );
    }
    if !(a.margin.is_finite() && a.margin >= 0.0 && a.margin < 1.0) {
        bail!("--margin = {} must be in [0, 1) per time unit", a.margin);
    }
    if let Some(dt) = a.dt
        && !(dt.is_finite() && dt > 0.0 && dt < 1.0)
    {
        bail!("--dt = {dt} must be in (0, 1) time units per sample");
    }
    let base = m.start_state();
    let strongest = a.from.abs().max(a.to.abs());
    let cfg = SpectrumConfig {
        h: conditional_step(ControlLaw::Linear(gain.gains(strongest)), a.h.max(0.05)),
        transient: a.transient,
        duration: a.duration,
        renorm: 1.0,
        max_duration: a.duration,
    };
    let est = Estimator {
        params: &m.params,
        gain,
        starts: seeded_starts(base, a.starts, a.seed),
        cfg,
    };
    a.verbosity
        .detail(format_args!("chaomask scan: {}", m.describe()));
    let lmax = median(
        &est.starts
            .par_iter()
            .map(|x0| Ok(lyapunov_spectrum(&m.params, *x0, &cfg)?[0]))
            .collect::<Result<Vec<f64>>>()?,
    );
    let class = classify_flow(&m.params, est.starts[0], &SpectrumConfig::default())?;
    let cycle: Option<PeriodicOrbit> = match class.class {
        OrbitClass::Periodic => class.periodic.clone(),
        _ => None,
    };
    if lmax < 0.01 && a.verbosity.normal() {
        eprintln!(
            "note: the free master is not chaotic ({}: {}); the scan measures the synchronised state on its orbit",
            m.source,
            class.summary()
        );
    }
    let gains: Vec<f64> = (0..a.steps)
        .map(|i| a.from + (a.to - a.from) * i as f64 / (a.steps - 1) as f64)
        .collect();
    let progress = chaomask_cli::Progress::new("scan", "gains", a.steps as u64, a.verbosity);
    let per_start: Vec<Vec<f64>> = gains
        .iter()
        .map(|&g| {
            let v = est.all(g);
            progress.inc(1);
            v
        })
        .collect::<Result<_>>()?;
    progress.finish();
    let points: Vec<ScanPoint> = gains
        .par_iter()
        .zip(&per_start)
        .map(|(&g, vals)| -> Result<ScanPoint> {
            let q = quartiles(vals).unwrap_or([f64::NAN; 3]);
            let law = est.law(g);
            let two_trajectory =
                conditional_two_trajectory(&m.params, law, est.starts[0], &cfg, 1e-8)?;
            let floquet = match &cycle {
                Some(o) => Some(conditional_floquet(&m.params, law, o, cfg.h)?.exponents[0]),
                None => None,
            };
            let link_cle = match (a.dt, gain) {
                (Some(dt), Gain::Beta) => Some(link_conditional_lyapunov(
                    &m.params,
                    g,
                    dt,
                    est.starts[0],
                    a.duration,
                )?),
                _ => None,
            };
            Ok(ScanPoint {
                gain: g,
                cle: q[1],
                cle_q1: q[0],
                cle_q3: q[2],
                two_trajectory,
                floquet,
                link_cle,
            })
        })
        .collect::<Result<_>>()?;
    // Refine to a thousandth of a grid step: far below the spread over starts.
    let tol = (a.to - a.from).abs() / (a.steps - 1) as f64 * 1e-3;
    let cont: Vec<(f64, f64)> = points.iter().map(|p| (p.gain, p.cle)).collect();
    let main = sync_windows(&cont, a.margin, tol, |g| est.median(g))?;
    let thresholds: Vec<Option<f64>> = (0..a.starts)
        .into_par_iter()
        .map(|s| -> Result<Option<f64>> {
            let curve: Vec<(f64, f64)> = gains
                .iter()
                .zip(&per_start)
                .map(|(&g, v)| (g, v[s]))
                .collect();
            Ok(sync_windows(&curve, a.margin, tol, |g| est.one(g, s))?.threshold)
        })
        .collect::<Result<_>>()?;
    let with: Vec<f64> = thresholds.iter().flatten().copied().collect();
    let spread = ThresholdSpread {
        quartiles: quartiles(&with),
        with: with.len(),
        without: a.starts - with.len(),
        per_start: thresholds,
    };
    let link: Vec<(f64, f64)> = points
        .iter()
        .filter_map(|p| p.link_cle.map(|l| (p.gain, l)))
        .collect();
    let link_w = match a.dt {
        Some(dt) if !link.is_empty() => sync_windows(&link, a.margin, tol, |g| {
            link_conditional_lyapunov(&m.params, g, dt, est.starts[0], a.duration)
        })?,
        _ => Windows::default(),
    };
    let fastest = points
        .iter()
        .filter(|p| p.cle.is_finite())
        .min_by(|a, b| a.cle.total_cmp(&b.cle))
        .map(|p| (p.gain, p.cle))
        .ok_or_else(|| anyhow::anyhow!("no finite exponent in the scan"))?;
    let routh =
        chaomask_core::design::gain_interval(&m.params, gain, chaomask_core::design::Mode::A1);
    let out = OutDir::open(&a.out, a.force)?;
    let csv = out.write_csv(
        "scan.csv",
        &[
            m.describe(),
            format!(
                "largest conditional Lyapunov exponent vs {}: error dynamics linearised on the synchronised state, exact flow with saltation (look interval {}), {} time units after {} each, median and quartiles over {} starts (seed {}); two_trajectory: start 0 on the coupled flow; floquet: the error monodromy on the master's cycle; master exponent {lmax:.5}",
                gain.name(),
                cfg.h,
                a.duration,
                a.transient,
                a.starts,
                a.seed
            ),
        ],
        &[gain.name(), "cle", "cle_q1", "cle_q3", "two_trajectory", "floquet", "link_cle"],
        points.iter().map(|p| {
            vec![
                num(p.gain),
                num(p.cle),
                num(p.cle_q1),
                num(p.cle_q3),
                num(p.two_trajectory),
                p.floquet.map(num).unwrap_or_default(),
                p.link_cle.map(num).unwrap_or_default(),
            ]
        }),
    )?;
    let mut series = vec![Series {
        errors: points
            .iter()
            .map(|p| (p.gain, p.cle_q1, p.cle_q3))
            .collect(),
        ..Series::line_points(
            format!(
                "QR on the synchronised state (median, quartiles over {} starts)",
                a.starts
            ),
            cont.clone(),
        )
    }];
    series.push(Series::points(
        "two trajectories (start 0)",
        points.iter().map(|p| (p.gain, p.two_trajectory)).collect(),
    ));
    if cycle.is_some() {
        series.push(Series::theory(
            "Floquet exponent of the error monodromy (exact)",
            points
                .iter()
                .filter_map(|p| p.floquet.map(|f| (p.gain, f)))
                .collect(),
        ));
    }
    if !link.is_empty() {
        series.push(Series::line_points(
            format!("receiver map at dt = {}", a.dt.unwrap_or(0.0)),
            link.clone(),
        ));
    }
    let mut vlines = Vec::new();
    if gain == Gain::Beta {
        vlines.push((-8.0, "paper: beta <= -8 (root locus)".to_string()));
        vlines.push((-9.4, "paper experiment: beta <= -9.4".to_string()));
    }
    if routh.interval.hi.is_finite() {
        vlines.push((
            routh.interval.hi,
            format!("Routh A1 boundary {:.3}", routh.interval.hi),
        ));
    }
    let x_bands = main
        .windows
        .iter()
        .enumerate()
        .map(|(i, w)| {
            let label = if i == 0 {
                format!("synchronises (exponent < -{})", a.margin)
            } else {
                String::new()
            };
            (w[0], w[1], label)
        })
        .collect();
    Plot {
        title: format!("Largest conditional Lyapunov exponent vs {}", gain.name()),
        x_label: format!("coupling gain {}", gain.name()),
        y_label: "largest conditional exponent (per RC)".into(),
        series,
        hlines: vec![(0.0, "exponent 0".into())],
        vlines,
        x_bands,
        ..Plot::default()
    }
    .save(&out, "scan")?;
    let report = ScanReport {
        model: m.describe(),
        gain: gain.name().into(),
        seed: a.seed,
        starts: a.starts,
        duration: a.duration,
        transient: a.transient,
        margin: a.margin,
        h: cfg.h,
        master_lyapunov: lmax,
        master_class: class.summary(),
        windows: main.windows,
        threshold: main.threshold,
        threshold_over_starts: spread,
        link_windows: link_w.windows,
        link_threshold: link_w.threshold,
        fastest_gain: fastest.0,
        fastest_cle: fastest.1,
        routh_a1: routh.interval.to_string(),
        paper: "root locus: beta <= -8 for all modes; experiment: synchronisation for beta <= -9.4",
        files: vec![
            csv.display().to_string(),
            out.file("scan.svg").display().to_string(),
        ],
        points,
    };
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    if !a.verbosity.quiet {
        print_report(&report, gain);
    }
    Ok(())
}

fn windows_text(w: &[[f64; 2]]) -> String {
    if w.is_empty() {
        return "none".into();
    }
    w.iter()
        .map(|[a, b]| format!("[{a:.3}, {b:.3}]"))
        .collect::<Vec<_>>()
        .join(", ")
}

fn print_report(r: &ScanReport, gain: Gain) {
    println!("chaomask scan — {}", r.model);
    println!(
        "seed {}, {} starts, {} time units each after {}; free master: {} (median largest exponent {:.4} per time unit)",
        r.seed, r.starts, r.duration, r.transient, r.master_class, r.master_lyapunov
    );
    println!(
        "{:>10} {:>10} {:>21} {:>10} {:>10} {:>12}",
        gain.name(),
        "CLE",
        "quartiles",
        "two-traj",
        "Floquet",
        "receiver map"
    );
    let opt = |v: Option<f64>| v.map(|v| format!("{v:.5}")).unwrap_or_default();
    for p in &r.points {
        println!(
            "{:>10.3} {:>10.5} {:>21} {:>10.5} {:>10} {:>12}",
            p.gain,
            p.cle,
            format!("[{:.5}, {:.5}]", p.cle_q1, p.cle_q3),
            p.two_trajectory,
            opt(p.floquet),
            opt(p.link_cle)
        );
    }
    println!(
        "synchronisation windows (exponent < -{}): {}",
        r.margin,
        windows_text(&r.windows)
    );
    match (r.threshold, &r.threshold_over_starts.quartiles) {
        (Some(t), Some(q)) => println!(
            "threshold (stays synchronising from here to {:.3}): {} = {t:.3}; over the starts median {:.3}, quartiles [{:.3}, {:.3}] ({} of {} starts have one)",
            r.points.last().map_or(f64::NAN, |p| p.gain),
            gain.name(),
            q[1],
            q[0],
            q[2],
            r.threshold_over_starts.with,
            r.starts
        ),
        (Some(t), None) => println!("threshold: {} = {t:.3}", gain.name()),
        (None, _) => {
            println!("no threshold: the exponent does not stay negative up to the end of the range")
        }
    }
    if !r.link_windows.is_empty() {
        println!(
            "receiver-map windows: {}; threshold {}",
            windows_text(&r.link_windows),
            r.link_threshold
                .map_or("none".to_string(), |t| format!("{t:.3}"))
        );
    }
    println!(
        "fastest convergence: {} = {:.3} (CLE {:.4} per RC, e-folding {:.1} RC)",
        gain.name(),
        r.fastest_gain,
        r.fastest_cle,
        -1.0 / r.fastest_cle
    );
    println!("Routh interval of A1 for {}: {}", gain.name(), r.routh_a1);
    println!("paper: {}", r.paper);
    println!("files: {}", r.files.join(", "));
}
