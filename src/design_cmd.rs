//! `chaomask design`: mode verdicts, exact single-gain intervals, root loci,
//! beside the paper's claims.

use anyhow::Result;
use chaomask_core::Gains;
use chaomask_core::design::{
    self, C64, Gain, GainDesign, LocusPoint, Mode, ModeReport, Verdict, beta_loop_crossing,
};
use clap::Args;
use serde::Serialize;

use crate::model::{Model, ModelArgs, finite, parse_gains};
use crate::out::{OutDir, num};
use crate::plot::{Plot, Series};

#[derive(Args, Debug)]
pub struct DesignArgs {
    #[command(flatten)]
    pub model: ModelArgs,
    /// Controller gain beta (u = beta e2), the paper's scheme.
    #[arg(long, default_value_t = -10.0, allow_hyphen_values = true)]
    pub beta: f64,
    /// Full gain vector instead of --beta, e.g. alpha=0,beta=-10,gamma=0.
    #[arg(long)]
    pub gains: Option<String>,
    /// Largest loop gain K on the root loci.
    #[arg(long, default_value_t = 30.0)]
    pub k_max: f64,
    /// Also design the receiver for the discrete map at this time step
    /// (time units per sample, e.g. 0.406 for a 1 kHz chaos peak at 16 kHz).
    #[arg(long)]
    pub dt: Option<f64>,
    /// Output folder for the root-locus CSV and plots.
    #[arg(long, default_value = "out/design")]
    pub out: std::path::PathBuf,
    /// Write into an output folder that holds other files.
    #[arg(long)]
    pub force: bool,
    /// Print JSON instead of the table.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub verbosity: chaomask_cli::Verbosity,
}

#[derive(Serialize)]
struct Claim {
    claim: &'static str,
    paper: String,
    computed: String,
}

#[derive(Serialize)]
struct DesignReport {
    model: String,
    params: chaomask_core::Params,
    time_unit_s: f64,
    gains: Gains,
    states_used: Vec<&'static str>,
    modes: Vec<ModeReport>,
    single_gain: Vec<GainDesign>,
    /// Loop gain K at which the beta loop of A1 crosses the imaginary axis.
    beta_loop_k_crossing_a1: Option<f64>,
    claims: Vec<Claim>,
    discrete: Option<DiscreteReport>,
    files: Vec<String>,
}

/// The receiver as the transmitter and receiver actually run it.
#[derive(Serialize)]
struct DiscreteReport {
    dt: f64,
    substeps: u32,
    /// The paper's gain, sampled and held.
    held_beta: f64,
    held_cle: f64,
    held_spectra: [[f64; 3]; 2],
    designed: String,
    designed_cle: f64,
    designed_spectra: [[f64; 3]; 2],
    lock_samples: Option<u64>,
}

/// Where the beta loop's locus crosses the imaginary axis.
#[derive(Debug, Clone, Copy, PartialEq)]
struct AxisCrossing {
    /// The Routh–Hurwitz loop gain K* ([`beta_loop_crossing`]).
    k: f64,
    /// The controller gain beta that K* is.
    beta: f64,
    /// The crossing roots are ±i omega.
    omega: f64,
}

/// At K* = a0 / a2 the cubic s^3 + a2 s^2 + K* s + a0 factors as
/// (s + a2)(s^2 + K*): the crossing roots are ±i sqrt(K*).
fn axis_crossing(p: &chaomask_core::Params, mode: Mode) -> Option<AxisCrossing> {
    let k = beta_loop_crossing(p, mode)?;
    let at = design::root_locus(p, Gain::Beta, mode, &[k]);
    Some(AxisCrossing {
        k,
        beta: at[0].gain_value,
        omega: k.sqrt(),
    })
}

fn fmt_c(z: &C64) -> String {
    if z[1].abs() < 1e-12 {
        format!("{:.4}", z[0])
    } else {
        format!("{:.4}{:+.4}i", z[0], z[1])
    }
}

fn fmt_eigs(e: &[C64; 3]) -> String {
    e.iter().map(fmt_c).collect::<Vec<_>>().join(", ")
}

pub fn run(a: &DesignArgs) -> Result<()> {
    let model: Model = a.model.resolve()?;
    finite("--beta", a.beta)?;
    finite("--k-max", a.k_max)?;
    if a.k_max <= 0.0 {
        anyhow::bail!("--k-max = {} must be positive", a.k_max);
    }
    model.check_chaotic(false)?;
    a.verbosity
        .detail(format_args!("chaomask design: {}", model.describe()));
    let p = model.params;
    let gains = match &a.gains {
        Some(s) => parse_gains(s)?,
        None => Gains::beta(a.beta),
    };
    let modes: Vec<ModeReport> = Mode::BOTH
        .iter()
        .map(|&m| design::mode_report(&p, &gains, m))
        .collect();
    for m in &modes {
        if m.verdict == Verdict::Unstable && a.verbosity.normal() {
            eprintln!(
                "warning: the design u = {} e1 + {} e2 + {} e3 leaves {} unstable (largest real part {:.4})",
                gains.alpha,
                gains.beta,
                gains.gamma,
                m.mode.label(),
                m.max_real
            );
        }
    }
    let single: Vec<GainDesign> = Gain::ALL
        .iter()
        .map(|&g| design::gain_design(&p, g))
        .collect();
    let kstar = beta_loop_crossing(&p, Mode::A1);

    // Root loci of the beta loops (the paper's figures), CSV + plots.
    let out = OutDir::open(&a.out, a.force)?;
    let ks = design::locus_grid(a.k_max, 600);
    let mut rows = Vec::new();
    let mut files = Vec::new();
    for mode in Mode::BOTH {
        let locus: Vec<LocusPoint> = design::root_locus(&p, Gain::Beta, mode, &ks);
        for pt in &locus {
            for (i, r) in pt.roots.iter().enumerate() {
                rows.push(vec![
                    format!("{mode:?}"),
                    num(pt.k),
                    num(pt.gain_value),
                    i.to_string(),
                    num(r[0]),
                    num(r[1]),
                ]);
            }
        }
        let mut series = vec![Series::points(
            format!("roots, K = 0..{}", a.k_max),
            locus
                .iter()
                .flat_map(|pt| pt.roots.iter().map(|r| (r[0], r[1])))
                .collect(),
        )];
        let start = design::root_locus(&p, Gain::Beta, mode, &[0.0]);
        series.push(Series::points(
            "open loop (K = 0)",
            start[0].roots.iter().map(|r| (r[0], r[1])).collect(),
        ));
        let kd = -(p.b + gains.beta);
        let at = design::root_locus(&p, Gain::Beta, mode, &[kd]);
        series.push(Series::points(
            format!("design K = {kd:.3} (beta = {})", gains.beta),
            at[0].roots.iter().map(|r| (r[0], r[1])).collect(),
        ));
        let mut notes = Vec::new();
        if let Some(x) = axis_crossing(&p, mode) {
            series.push(Series::points(
                format!(
                    "crosses Re s = 0 at K = {:.3} (beta = {:.3}), s = ±{:.3}i",
                    x.k, x.beta, x.omega
                ),
                vec![(0.0, x.omega), (0.0, -x.omega)],
            ));
            notes.push((0.0, x.omega, format!("K = {:.3}", x.k)));
        }
        let xmin = locus
            .iter()
            .flat_map(|pt| pt.roots.iter().map(|r| r[0]))
            .fold(f64::INFINITY, f64::min);
        let plot = Plot {
            title: format!(
                "Root locus, beta loop of {} ({})",
                mode.label(),
                model.source
            ),
            x_label: "real part of s (per RC)".into(),
            y_label: "imaginary part of s (rad per RC)".into(),
            series,
            x_bands: vec![(xmin.min(-0.1) - 1.0, 0.0, "stable region Re s < 0".into())],
            vlines: vec![(0.0, "imaginary axis Re s = 0".into())],
            notes,
            ..Plot::default()
        };
        let stem = format!("root-locus-{}", format!("{mode:?}").to_lowercase());
        plot.save(&out, &stem)?;
        files.push(out.file(&format!("{stem}.svg")).display().to_string());
        files.push(out.file(&format!("{stem}.png")).display().to_string());
    }
    let csv = out.write_csv(
        "root-locus.csv",
        &[
            model.describe(),
            "beta loop: closed-loop roots of det(sI - A) = s^3 - c s^2 + K s - slope, K = -(b + beta)".into(),
        ],
        &["mode", "K", "beta", "root", "re", "im"],
        rows,
    )?;
    files.insert(0, csv.display().to_string());

    let beta_d = &single[1];
    let a0_beta = &beta_d.a0;
    let claims = vec![
        Claim {
            claim: "A0 (modes I, II) stable with u = beta e2",
            paper: "Hurwitz for all K >= 0, i.e. beta <= 1".into(),
            computed: match &a0_beta.empty_because {
                Some(w) => format!("never strictly Hurwitz: {w}"),
                None => format!("Hurwitz for beta in {}", a0_beta.interval),
            },
        },
        Claim {
            claim: "A1 (modes III, IV) stable with u = beta e2",
            paper: "K >= 9, i.e. beta <= -8".into(),
            computed: match kstar {
                Some(k) => format!(
                    "K > {k:.6} (Routh p2 p1 > p0), i.e. beta in {}",
                    beta_d.a1.interval
                ),
                None => format!("beta in {}", beta_d.a1.interval),
            },
        },
        Claim {
            claim: "all four modes stable",
            paper: "beta <= -8".into(),
            computed: match &beta_d.empty_because {
                Some(w) => format!(
                    "no beta makes both A0 and A1 Hurwitz ({w}); the paper's sufficient condition is not met, so synchronisation rests on the conditional Lyapunov exponent (see `chaomask scan`)"
                ),
                None => format!("beta in {}", beta_d.both),
            },
        },
        Claim {
            claim: "design point",
            paper: "beta = -10 (simulation), beta <= -9.4 (experiment, Ri <= 5 kOhm)".into(),
            computed: format!(
                "beta = {}: A0 {} (max Re {:.4}), A1 {} (max Re {:.4})",
                gains.beta,
                verdict_str(modes[0].verdict),
                modes[0].max_real,
                verdict_str(modes[1].verdict),
                modes[1].max_real
            ),
        },
    ];

    let discrete = match a.dt {
        None => None,
        Some(dt) => {
            if !(dt.is_finite() && dt > 0.0 && dt < 10.0) {
                anyhow::bail!("--dt = {dt} must be in (0, 10) time units per sample");
            }
            use chaomask_core::link;
            let (c, cle) = link::design_coupling(&p, dt, link::DESIGN_SIGMA)?;
            let held = link::Coupling::Held { beta: gains.beta };
            Some(DiscreteReport {
                dt,
                substeps: link::Propagator::new(p, dt).substeps(),
                held_beta: gains.beta,
                held_cle: link::link_cle(
                    &p,
                    held,
                    dt,
                    chaomask_core::link::plan::BASE_STATE,
                    link::cle_duration(dt),
                )?,
                held_spectra: link::discrete_error_spectra(&p, held, dt),
                designed: c.to_string(),
                designed_cle: cle,
                designed_spectra: link::discrete_error_spectra(&p, c, dt),
                lock_samples: link::lock_samples(&p, c, dt).ok(),
            })
        }
    };
    let report = DesignReport {
        discrete,
        model: model.describe(),
        params: p,
        time_unit_s: model.rc,
        gains,
        states_used: gains.states_used(),
        modes,
        single_gain: single,
        beta_loop_k_crossing_a1: kstar,
        claims,
        files,
    };
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    if a.verbosity.quiet {
        return Ok(());
    }
    print_table(&report);
    Ok(())
}

fn verdict_str(v: Verdict) -> &'static str {
    match v {
        Verdict::Hurwitz => "Hurwitz",
        Verdict::Marginal => "marginal (eigenvalue on the imaginary axis)",
        Verdict::Unstable => "unstable",
    }
}

fn print_table(r: &DesignReport) {
    println!("chaomask design — {}", r.model);
    println!(
        "controller u = {} e1 + {} e2 + {} e3 (uses {} from the channel)",
        r.gains.alpha,
        r.gains.beta,
        r.gains.gamma,
        if r.states_used.is_empty() {
            "nothing".to_string()
        } else {
            r.states_used.join(", ")
        }
    );
    println!();
    println!(
        "{:<20} {:<40} {:>10}  verdict",
        "mode matrix", "eigenvalues", "max Re"
    );
    for m in &r.modes {
        println!(
            "{:<20} {:<40} {:>10.5}  {}",
            m.mode.label(),
            fmt_eigs(&m.eigenvalues),
            m.max_real,
            verdict_str(m.verdict)
        );
    }
    println!();
    println!("single-gain Hurwitz intervals (Routh–Hurwitz, exact; other gains zero):");
    println!("{:<7} {:<28} {:<28} {:<20}", "gain", "A0", "A1", "both");
    for g in &r.single_gain {
        println!(
            "{:<7} {:<28} {:<28} {:<20}",
            g.gain.name(),
            g.a0.interval.to_string(),
            g.a1.interval.to_string(),
            g.both.to_string()
        );
        if let Some(w) = &g.empty_because {
            println!("        why empty: {w}");
        }
    }
    println!();
    println!("paper vs computed:");
    for c in &r.claims {
        println!("- {}", c.claim);
        println!("    paper:    {}", c.paper);
        println!("    computed: {}", c.computed);
    }
    if let Some(dr) = &r.discrete {
        println!();
        println!(
            "the receiver on the discrete map at dt = {} ({} RK4 substeps a sample); per-sample error eigenvalue moduli [A0], [A1]:",
            dr.dt, dr.substeps
        );
        let f = |s: &[[f64; 3]; 2]| {
            s.iter()
                .map(|m| format!("[{:.3}, {:.3}, {:.3}]", m[0], m[1], m[2]))
                .collect::<Vec<_>>()
                .join(" ")
        };
        println!(
            "  paper's u = {} e2 held over the sample: {}  conditional exponent {:.4}/unit",
            dr.held_beta,
            f(&dr.held_spectra),
            dr.held_cle
        );
        println!(
            "  {}: {}  conditional exponent {:.4}/unit, locks from far in {} samples",
            dr.designed,
            f(&dr.designed_spectra),
            dr.designed_cle,
            dr.lock_samples
                .map(|n| n.to_string())
                .unwrap_or_else(|| "(did not lock)".into())
        );
    }
    println!();
    println!("files:");
    for f in &r.files {
        println!("  {f}");
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use chaomask_core::Params;

    #[test]
    fn the_crossing_marker_sits_on_the_locus_at_the_routh_gain() {
        let p = Params::PAPER;
        let x = axis_crossing(&p, Mode::A1).expect("A1's beta loop crosses");
        // Routh: 0.66 K > 5.8.
        assert!((x.k - 5.8 / 0.66).abs() < 1e-12, "{x:?}");
        assert!((x.beta - (-(x.k) - p.b)).abs() < 1e-12, "{x:?}");
        // The locus at K* has a root at each marker, ±i omega.
        let roots = design::root_locus(&p, Gain::Beta, Mode::A1, &[x.k])[0].roots;
        for w in [x.omega, -x.omega] {
            let hit = roots
                .iter()
                .any(|r| r[0].abs() < 1e-9 && (r[1] - w).abs() < 1e-9);
            assert!(hit, "no root at {w}i in {roots:?}");
        }
        // Just below K* the pair is unstable, just above it is stable.
        let re = |k: f64| {
            design::root_locus(&p, Gain::Beta, Mode::A1, &[k])[0]
                .roots
                .iter()
                .map(|r| r[0])
                .fold(f64::NEG_INFINITY, f64::max)
        };
        assert!(re(x.k * 0.99) > 0.0 && re(x.k * 1.01) < 0.0);
        // A0 keeps a root at s = 0 for every K: no crossing to mark.
        assert_eq!(axis_crossing(&p, Mode::A0), None);
    }
}
