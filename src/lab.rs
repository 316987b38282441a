//! The synchronisation lab: `simulate phase`, `simulate sync` (`scan` is in `scan.rs`).

use anyhow::{Result, bail};
use chaomask_core::lyapunov::settle;
use chaomask_core::sync::{Integrator, SyncConfig, run_sync};
use chaomask_core::windows::quartiles;
use chaomask_core::{ControlLaw, Gains};
use clap::{Args, Subcommand};
use rand::{RngExt, SeedableRng};
use serde::Serialize;

use crate::model::{ModelArgs, finite, fmt_seconds, parse_gains};
use crate::out::{OutDir, num};
use crate::plot::{Plot, Series};

/// Paper's simulated time constant of the e1 decay (RC units), section VI.
pub const PAPER_TAU_SIM_RC: f64 = 5.0;
/// Paper's measured time constant (seconds).
pub const PAPER_TAU_EXPT_S: f64 = 300e-6;

#[derive(Subcommand, Debug)]
pub enum SimulateCmd {
    /// The master's phase portrait (x1 against x2), as in the paper's figure.
    Phase(PhaseArgs),
    /// Master and slave from different states, control on at T = 0.
    Sync(SyncArgs),
}

#[derive(Args, Debug)]
pub struct PhaseArgs {
    #[command(flatten)]
    pub model: ModelArgs,
    /// Time units to draw after the transient.
    #[arg(long, default_value_t = 500.0)]
    pub duration: f64,
    /// Sample interval of the drawn orbit (time units; exact flow).
    #[arg(long, default_value_t = 0.005)]
    pub h: f64,
    /// Output folder for the CSV and the pictures.
    #[arg(long, default_value = "out/phase")]
    pub out: std::path::PathBuf,
    /// Write into an output folder that holds other files.
    #[arg(long)]
    pub force: bool,
    #[command(flatten)]
    pub verbosity: chaomask_cli::Verbosity,
}

#[derive(Args, Debug)]
pub struct SyncArgs {
    #[command(flatten)]
    pub model: ModelArgs,
    /// u = beta e2 (the paper's scheme).
    #[arg(long, default_value_t = -10.0, allow_hyphen_values = true)]
    pub beta: f64,
    /// Full gain vector instead, e.g. alpha=-2,beta=-3.
    #[arg(long)]
    pub gains: Option<String>,
    /// Use the section-IV feedback-linearisation baseline u = f(x1) - f(y1) + K E.
    #[arg(long)]
    pub feedback_linearization: bool,
    /// Seed for the initial states (printed with the result).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Also run this many seeds (--seed, --seed + 1, ...) and report the
    /// median and quartiles of the sync time and the decay time constant
    /// over them (the trace and pictures are the first seed's).
    #[arg(long, default_value_t = 1)]
    pub seeds: usize,
    /// Start the slave this far from the master (in a seeded direction)
    /// instead of at a seeded state in [-1, 1)^3: a slave 1e-6 off tests
    /// the synchronised state's local stability directly.
    #[arg(long)]
    pub near: Option<f64>,
    /// Time units to simulate.
    #[arg(long, default_value_t = 300.0)]
    pub duration: f64,
    /// Look interval (time units): how often the error is looked at (the
    /// trace, the sync time, the envelope's peaks); the exact flow's
    /// trajectory does not depend on it. With --rk4 it is the RK4 step
    /// (use 0.002 or less there).
    #[arg(long, default_value_t = 0.05)]
    pub h: f64,
    /// Integrate with fixed-step RK4 across the switch instead of the exact
    /// event-located flow (for comparison).
    #[arg(long)]
    pub rk4: bool,
    /// Run the integration this many times and report the median time of
    /// one (`integrate_s`: the integration and its error trace alone, no
    /// files; for benchmarks such as bench/odeint_vs_exact.sh).
    #[arg(long, default_value_t = 1)]
    pub repeat: usize,
    /// |E| below this and staying below counts as synchronised.
    /// (As `rx --sync-threshold`; formerly --threshold, still accepted.)
    #[arg(long = "sync-threshold", alias = "threshold", default_value_t = 1e-6)]
    pub threshold: f64,
    /// Relative mismatch of one slave parameter, e.g. c=0.01.
    #[arg(long)]
    pub mismatch: Option<String>,
    /// Output folder for the CSV and the pictures.
    #[arg(long, default_value = "out/sync")]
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

pub fn phase(a: &PhaseArgs) -> Result<()> {
    let m = a.model.resolve()?;
    finite("--duration", a.duration)?;
    check_h(a.h)?;
    let l = m.check_chaotic(false)?;
    a.verbosity
        .detail(format_args!("chaomask simulate phase: {}", m.describe()));
    let x0 = m.start_state();
    let mut flow = chaomask_core::flow::jerk_flow(&m.params, x0, a.h)?;
    chaomask_core::flow::settle_flow(&mut flow, 200.0)?;
    let n = (a.duration / a.h) as usize;
    let every = (n / 20_000).max(1);
    let mut pts = Vec::with_capacity(n / every + 1);
    for i in 0..n {
        flow.step(&mut |_| {});
        if i % every == 0 {
            let s = flow.state();
            pts.push((i as f64 * a.h, [s[0], s[1], s[2]]));
        }
    }
    let out = OutDir::open(&a.out, a.force)?;
    let csv = out.write_csv(
        "phase.csv",
        &[
            m.describe(),
            format!(
                "exact event-located flow sampled every {} time units, after 200 time units of transient",
                a.h
            ),
        ],
        &["T", "t_s", "x1", "x2", "x3"],
        pts.iter()
            .map(|(t, x)| vec![num(*t), num(t * m.rc), num(x[0]), num(x[1]), num(x[2])]),
    )?;
    Plot {
        title: format!("Phase portrait x1 vs x2 ({})", m.source),
        x_label: "x2".into(),
        y_label: "x1".into(),
        series: vec![Series::line(
            "master",
            pts.iter().map(|(_, x)| (x[1], x[0])).collect(),
        )],
        ..Plot::default()
    }
    .save(&out, "phase")?;
    if a.verbosity.quiet {
        return Ok(());
    }
    println!("phase portrait: {}", m.describe());
    println!(
        "the master's orbit (exact flow with saltation): {}",
        l.summary()
    );
    println!("files: {} and phase.svg/.png beside it", csv.display());
    Ok(())
}

pub(crate) fn check_h(h: f64) -> Result<()> {
    if !(h.is_finite() && h > 0.0 && h <= 0.1) {
        bail!("--h = {h} must be in (0, 0.1] time units");
    }
    Ok(())
}

#[derive(Serialize)]
struct SyncReport {
    model: String,
    seed: u64,
    law: String,
    gains: Gains,
    x0: [f64; 3],
    y0: [f64; 3],
    h: f64,
    threshold: f64,
    sync_time_rc: Option<f64>,
    sync_time_s: Option<f64>,
    final_error: f64,
    max_error: f64,
    tau_rc: Option<f64>,
    tau_s: Option<f64>,
    tau_fit_r2: Option<f64>,
    paper_tau_sim_rc: f64,
    paper_tau_sim_s: f64,
    paper_tau_expt_s: f64,
    integrator: Integrator,
    /// Median wall time of one integration (with its error trace) over
    /// `--repeat` runs.
    integrate_s: f64,
    repeat: usize,
    /// The spread over `--seeds` (absent for one seed).
    over_seeds: Option<SeedSpread>,
    files: Vec<String>,
}

/// Sync time and decay time constant over several seeds.
#[derive(Serialize)]
struct SeedSpread {
    seeds: usize,
    /// Seeds whose slave synchronised within the duration.
    locked: usize,
    /// `[q1, median, q3]` over the seeds that locked (RC).
    sync_time_rc: Option<[f64; 3]>,
    /// `[q1, median, q3]` over the seeds that locked with a decay fit (RC).
    tau_rc: Option<[f64; 3]>,
    /// Largest final |E| over the seeds.
    worst_final_error: f64,
}

/// The master's and the slave's start for one seed: the master from the
/// key's initial state (or (0.1, 0, 0)) plus U(±0.1), settled 100 +
/// U(0, 100) time units; the slave U[-1, 1)^3, or `near` away from the
/// master in a seeded direction.
fn sync_starts(
    m: &chaomask_cli::Model,
    seed: u64,
    near: Option<f64>,
) -> Result<([f64; 3], [f64; 3])> {
    let mut rng = rand::rngs::Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut x0 = m.start_state();
    for v in x0.iter_mut() {
        *v += rng.random_range(-0.1..0.1);
    }
    settle(
        &m.params,
        &mut x0,
        0.01,
        100.0 + rng.random_range(0.0..100.0),
    )?;
    let y: [f64; 3] = std::array::from_fn(|_| rng.random_range(-1.0..1.0));
    let y0 = match near {
        Some(d) => {
            let n = (y[0] * y[0] + y[1] * y[1] + y[2] * y[2]).sqrt().max(1e-300);
            std::array::from_fn(|i| x0[i] + d * y[i] / n)
        }
        None => y,
    };
    Ok((x0, y0))
}

pub fn sync(a: &SyncArgs) -> Result<()> {
    let m = a.model.resolve()?;
    check_h(a.h)?;
    finite("--beta", a.beta)?;
    finite("--duration", a.duration)?;
    if !(a.threshold > 0.0 && a.threshold.is_finite()) {
        bail!("--sync-threshold = {} must be positive", a.threshold);
    }
    m.check_chaotic(false)?;
    a.verbosity
        .detail(format_args!("chaomask simulate sync: {}", m.describe()));
    let gains = match &a.gains {
        Some(s) => parse_gains(s)?,
        None => Gains::beta(a.beta),
    };
    let law = if a.feedback_linearization {
        ControlLaw::FeedbackLinearization(gains)
    } else {
        ControlLaw::Linear(gains)
    };
    let slave = match &a.mismatch {
        Some(s) => {
            let (k, v) = s.split_once('=').ok_or_else(|| {
                anyhow::anyhow!("--mismatch `{s}` is not NAME=RELATIVE, e.g. c=0.01")
            })?;
            let v: f64 = v
                .parse()
                .map_err(|_| anyhow::anyhow!("--mismatch `{s}`: `{v}` is not a number"))?;
            m.params.perturbed(k, finite("--mismatch", v)?)?
        }
        None => m.params,
    };
    if a.seeds == 0 || a.seeds > 10_000 {
        bail!("--seeds = {} must be between 1 and 10000", a.seeds);
    }
    if let Some(d) = a.near
        && !(d.is_finite() && d > 0.0 && d <= 10.0)
    {
        bail!("--near = {d} must be in (0, 10]");
    }
    let (x0, y0) = sync_starts(&m, a.seed, a.near)?;
    let cfg = SyncConfig {
        master: m.params,
        slave,
        law,
        x0,
        y0,
        h: a.h,
        duration: a.duration,
        threshold: a.threshold,
        record_every: ((a.duration / a.h) as usize / 20_000).max(1),
        integrator: if a.rk4 {
            Integrator::Rk4
        } else {
            Integrator::Exact
        },
    };
    if a.repeat == 0 || a.repeat > 10_000 {
        bail!("--repeat = {} must be between 1 and 10000", a.repeat);
    }
    let mut times = Vec::with_capacity(a.repeat);
    let mut r = None;
    for _ in 0..a.repeat {
        let t0 = std::time::Instant::now();
        let run = run_sync(&cfg)?;
        times.push(t0.elapsed().as_secs_f64());
        r = Some(run);
    }
    let r = r.expect("at least one run");
    let over_seeds = if a.seeds > 1 {
        use rayon::prelude::*;
        let runs: Vec<chaomask_core::sync::SyncResult> = (0..a.seeds as u64)
            .into_par_iter()
            .map(|k| -> Result<_> {
                let (x0, y0) = sync_starts(&m, a.seed + k, a.near)?;
                Ok(run_sync(&SyncConfig {
                    x0,
                    y0,
                    ..cfg.clone()
                })?)
            })
            .collect::<Result<_>>()?;
        let times: Vec<f64> = runs.iter().filter_map(|r| r.sync_time).collect();
        // A decay time only where the slave did synchronise.
        let taus: Vec<f64> = runs
            .iter()
            .filter(|r| r.sync_time.is_some())
            .filter_map(|r| r.fit.map(|f| f.tau))
            .collect();
        Some(SeedSpread {
            seeds: a.seeds,
            locked: times.len(),
            sync_time_rc: quartiles(&times),
            tau_rc: quartiles(&taus),
            worst_final_error: runs.iter().map(|r| r.final_error).fold(0.0, f64::max),
        })
    } else {
        None
    };
    times.sort_by(f64::total_cmp);
    let integrate_s = times[times.len() / 2];
    let out = OutDir::open(&a.out, a.force)?;
    let csv = out.write_csv(
        "sync.csv",
        &[
            m.describe(),
            format!(
                "law {}, seed {}, x0 {x0:?}, y0 {y0:?}, {} h = {}",
                law_name(&law),
                a.seed,
                if a.rk4 { "RK4" } else { "exact flow" },
                a.h
            ),
        ],
        &["T", "t_s", "e1", "e_norm", "x1", "y1"],
        r.trace.iter().map(|p| {
            vec![
                num(p.t),
                num(p.t * m.rc),
                num(p.e1),
                num(p.e_norm),
                num(p.x1),
                num(p.y1),
            ]
        }),
    )?;
    let end_t = r
        .sync_time
        .map(|t| (t * 1.5).max(20.0))
        .unwrap_or(a.duration)
        .min(a.duration);
    Plot {
        title: format!(
            "e1(T), control on at T = 0 ({law_name})",
            law_name = law_name(&law)
        ),
        x_label: "time T (RC time constants)".into(),
        y_label: "e1 = y1 - x1 (slave minus master)".into(),
        series: vec![Series::line(
            "e1",
            r.trace
                .iter()
                .filter(|p| p.t <= end_t)
                .map(|p| (p.t, p.e1))
                .collect(),
        )],
        ..Plot::default()
    }
    .save(&out, "sync-e1")?;
    let mut series = vec![Series::line(
        "sync error |E|",
        r.trace
            .iter()
            .map(|p| (p.t, p.e_norm.max(1e-300).log10()))
            .collect(),
    )];
    if let Some(f) = &r.fit {
        series.push(Series::line(
            format!("envelope fit tau = {:.2} RC", f.tau),
            (0..200)
                .map(|i| {
                    let t = f.t_from + (f.t_to - f.t_from) * i as f64 / 199.0;
                    (t, (f.amplitude.ln() - t / f.tau) / std::f64::consts::LN_10)
                })
                .collect(),
        ));
    }
    Plot {
        title: "Synchronisation error |E|(T)".into(),
        x_label: "time T (RC time constants)".into(),
        y_label: "sync error |E| = |y - x| (log10)".into(),
        series,
        hlines: vec![(
            a.threshold.log10(),
            format!("sync threshold |E| = {:e}", a.threshold),
        )],
        ..Plot::default()
    }
    .save(&out, "sync-error")?;
    let report = SyncReport {
        model: m.describe(),
        seed: a.seed,
        law: law_name(&law),
        gains,
        x0,
        y0,
        h: a.h,
        threshold: a.threshold,
        sync_time_rc: r.sync_time,
        sync_time_s: r.sync_time.map(|t| t * m.rc),
        final_error: r.final_error,
        max_error: r.max_error,
        tau_rc: r.fit.map(|f| f.tau),
        tau_s: r.fit.map(|f| f.tau * m.rc),
        tau_fit_r2: r.fit.map(|f| f.r2),
        paper_tau_sim_rc: PAPER_TAU_SIM_RC,
        paper_tau_sim_s: PAPER_TAU_SIM_RC * chaomask_core::Circuit::PAPER.time_unit_s(),
        paper_tau_expt_s: PAPER_TAU_EXPT_S,
        integrator: cfg.integrator,
        integrate_s,
        repeat: a.repeat,
        over_seeds,
        files: vec![
            csv.display().to_string(),
            out.file("sync-e1.svg").display().to_string(),
            out.file("sync-error.svg").display().to_string(),
        ],
    };
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    if a.verbosity.quiet {
        return Ok(());
    }
    println!("chaomask simulate sync — {}", report.model);
    println!(
        "law: {}; {}; seed {}; x0 {}; y0 {}",
        report.law,
        if a.rk4 {
            format!("RK4 h = {}", a.h)
        } else {
            "exact event-located flow".to_string()
        },
        a.seed,
        fmt3(x0),
        fmt3(y0)
    );
    match r.sync_time {
        Some(t) => println!(
            "time to synchronise (|E| < {:e} from then on): {:.2} RC = {}",
            a.threshold,
            t,
            fmt_seconds(t * m.rc)
        ),
        None => println!(
            "did NOT synchronise within {} RC (|E| >= {:e} at the end)",
            a.duration, a.threshold
        ),
    }
    println!(
        "final |E| = {:.3e}, largest |E| = {:.3e}",
        r.final_error, r.max_error
    );
    match r.fit {
        Some(f) => println!(
            "e1 envelope time constant: tau = {:.2} RC = {} (fit over {} peaks, T {:.1}..{:.1}, r^2 = {:.3});  paper: tau_sim = 5 RC = 23.5 us, tau_expt = 300 us",
            f.tau,
            fmt_seconds(f.tau * m.rc),
            f.peaks,
            f.t_from,
            f.t_to,
            f.r2
        ),
        None => println!("no decaying envelope to fit"),
    }
    if let Some(s) = &report.over_seeds {
        let q = |v: &Option<[f64; 3]>| match v {
            Some(q) => format!("median {:.2}, quartiles [{:.2}, {:.2}]", q[1], q[0], q[2]),
            None => "none".into(),
        };
        println!(
            "over {} seeds from {}: {} synchronised; sync time (RC) {}; tau (RC) {}; largest final |E| {:.3e}",
            s.seeds,
            a.seed,
            s.locked,
            q(&s.sync_time_rc),
            q(&s.tau_rc),
            s.worst_final_error
        );
    }
    println!(
        "integration: {} (median of {} run(s), trace included, files not)",
        fmt_seconds(integrate_s),
        a.repeat
    );
    println!("files: {}", report.files.join(", "));
    Ok(())
}

fn fmt3(x: [f64; 3]) -> String {
    format!("[{:.4}, {:.4}, {:.4}]", x[0], x[1], x[2])
}

fn law_name(l: &ControlLaw) -> String {
    match l {
        ControlLaw::Linear(g) => {
            format!("linear u = {} e1 + {} e2 + {} e3", g.alpha, g.beta, g.gamma)
        }
        ControlLaw::FeedbackLinearization(g) => format!(
            "feedback linearisation u = f(x1) - f(y1) + {} e1 + {} e2 + {} e3",
            g.alpha, g.beta, g.gamma
        ),
    }
}
