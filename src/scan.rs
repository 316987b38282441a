//! `chaomask scan`: the conditional Lyapunov exponent against one
//! controller gain (exact flow, and optionally the discrete receiver map).

use anyhow::{Result, bail};
use chaomask_core::ControlLaw;
use chaomask_core::design::Gain;
use chaomask_core::link::link_conditional_lyapunov;
use chaomask_core::lyapunov::{LyapunovConfig, conditional_lyapunov, master_lyapunov};
use clap::Args;
use rand::{RngExt, SeedableRng};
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
    /// Time units per exponent estimate.
    #[arg(long, default_value_t = 1000.0)]
    pub duration: f64,
    /// Look interval of the exact flow (time units; at least 0.05 is used:
    /// the exact flow's exponent does not depend on it).
    #[arg(long, default_value_t = 0.01)]
    pub h: f64,
    /// Also scan the discrete receiver map at this sample step (time units
    /// per sample), as the transmitter/receiver run it.
    #[arg(long)]
    pub dt: Option<f64>,
    /// Seed for the master's initial state (printed with the result).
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
    cle: f64,
    link_cle: Option<f64>,
}

#[derive(Serialize)]
struct ScanReport {
    model: String,
    gain: String,
    seed: u64,
    master_lyapunov: f64,
    points: Vec<ScanPoint>,
    /// Gain where the conditional exponent crosses zero (interpolated).
    threshold: Option<f64>,
    link_threshold: Option<f64>,
    fastest_gain: f64,
    fastest_cle: f64,
    /// Routh boundary of A1 for this gain (for comparison).
    routh_a1: String,
    paper: &'static str,
    files: Vec<String>,
}

fn zero_crossing(pts: &[(f64, f64)]) -> Option<f64> {
    pts.windows(2).find_map(|w| {
        let ((g0, l0), (g1, l1)) = (w[0], w[1]);
        if l0.is_finite() && l1.is_finite() && l0 >= 0.0 && l1 < 0.0 {
            Some(g0 + (g1 - g0) * l0 / (l0 - l1))
        } else {
            None
        }
    })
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
    if let Some(dt) = a.dt
        && !(dt.is_finite() && dt > 0.0 && dt < 1.0)
    {
        bail!("--dt = {dt} must be in (0, 1) time units per sample");
    }
    let mut rng = rand::rngs::Xoshiro256PlusPlus::seed_from_u64(a.seed);
    let mut x0 = m.initial.unwrap_or([0.1, 0.0, 0.0]);
    for v in x0.iter_mut() {
        *v += rng.random_range(-0.1..0.1);
    }
    let cfg = LyapunovConfig {
        h: a.h,
        duration: a.duration,
        ..LyapunovConfig::default()
    };
    a.verbosity
        .detail(format_args!("chaomask scan: {}", m.describe()));
    let lmax = master_lyapunov(&m.params, x0, &cfg)?;
    if lmax < 0.01 && a.verbosity.normal() {
        eprintln!(
            "warning: the free master is not chaotic ({} gives largest Lyapunov exponent {lmax:.4})",
            m.source
        );
    }
    let gains: Vec<f64> = (0..a.steps)
        .map(|i| a.from + (a.to - a.from) * i as f64 / (a.steps - 1) as f64)
        .collect();
    use rayon::prelude::*;
    let progress = chaomask_cli::Progress::new("scan", "gains", a.steps as u64, a.verbosity);
    let points: Vec<ScanPoint> = gains
        .par_iter()
        .map(|&g| -> Result<ScanPoint> {
            let cle = conditional_lyapunov(&m.params, ControlLaw::Linear(gain.gains(g)), x0, &cfg)?;
            let link_cle = match (a.dt, gain) {
                (Some(dt), Gain::Beta) => {
                    Some(link_conditional_lyapunov(&m.params, g, dt, x0, a.duration)?)
                }
                _ => None,
            };
            progress.inc(1);
            Ok(ScanPoint {
                gain: g,
                cle,
                link_cle,
            })
        })
        .collect::<Result<_>>()?;
    progress.finish();
    let cont: Vec<(f64, f64)> = points.iter().map(|p| (p.gain, p.cle)).collect();
    let threshold = zero_crossing(&cont);
    let link: Vec<(f64, f64)> = points
        .iter()
        .filter_map(|p| p.link_cle.map(|l| (p.gain, l)))
        .collect();
    let link_threshold = zero_crossing(&link);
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
                "largest conditional Lyapunov exponent vs {}; exact flow with saltation (look interval {}), {} time units each, seed {}, x0 {x0:?}; master exponent {lmax:.5}",
                gain.name(),
                a.h,
                a.duration,
                a.seed
            ),
        ],
        &[gain.name(), "cle", "link_cle"],
        points.iter().map(|p| {
            vec![num(p.gain), num(p.cle), p.link_cle.map(num).unwrap_or_default()]
        }),
    )?;
    let mut series = vec![Series::line_points("continuous coupling", cont.clone())];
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
    Plot {
        title: format!("Largest conditional Lyapunov exponent vs {}", gain.name()),
        x_label: format!("coupling gain {}", gain.name()),
        y_label: "largest conditional exponent (per RC)".into(),
        series,
        hlines: vec![(0.0, "exponent 0: locks below".into())],
        vlines,
        ..Plot::default()
    }
    .save(&out, "scan")?;
    let report = ScanReport {
        model: m.describe(),
        gain: gain.name().into(),
        seed: a.seed,
        master_lyapunov: lmax,
        threshold,
        link_threshold,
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
    if a.verbosity.quiet {
        return Ok(());
    }
    println!("chaomask scan — {}", report.model);
    println!(
        "seed {}; largest Lyapunov exponent of the free master: {lmax:.4} per time unit",
        a.seed
    );
    println!("{:>10} {:>14} {:>14}", gain.name(), "CLE", "receiver map");
    for p in &report.points {
        println!(
            "{:>10.3} {:>14.5} {:>14}",
            p.gain,
            p.cle,
            p.link_cle.map(|v| format!("{v:.5}")).unwrap_or_default()
        );
    }
    match threshold {
        Some(t) => println!(
            "synchronisation threshold (CLE crosses 0): {} = {t:.3}",
            gain.name()
        ),
        None => println!("the conditional exponent does not cross zero in this range"),
    }
    if let Some(t) = link_threshold {
        println!(
            "receiver-map threshold at dt = {}: {} = {t:.3}",
            a.dt.unwrap_or(0.0),
            gain.name()
        );
    }
    println!(
        "fastest convergence: {} = {:.3} (CLE {:.4} per RC, e-folding {:.1} RC)",
        gain.name(),
        fastest.0,
        fastest.1,
        -1.0 / fastest.1
    );
    println!(
        "Routh interval of A1 for {}: {}",
        gain.name(),
        report.routh_a1
    );
    println!("paper: {}", report.paper);
    println!("files: {}", report.files.join(", "));
    Ok(())
}
