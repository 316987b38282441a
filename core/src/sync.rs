//! The synchronisation experiment of the paper's figure: master and slave
//! from different states, control switched on at T = 0; the error trace,
//! time to synchronise, final error, and the decay time constant fitted
//! to the envelope of e1.

use serde::Serialize;

use crate::error::CoreError;
use crate::params::Params;
use crate::stepper::rk4_step;
use crate::system::{ControlLaw, Coupled};

/// The settings of [`run_sync`].
#[derive(Clone, Debug)]
pub struct SyncConfig {
    /// The master's parameters.
    pub master: Params,
    /// The slave's parameters (different from the master's for a key
    /// mismatch).
    pub slave: Params,
    /// The slave's controller.
    pub law: ControlLaw,
    /// The master's initial state (x1, x2, x3).
    pub x0: [f64; 3],
    /// The slave's initial state (y1, y2, y3).
    pub y0: [f64; 3],
    /// Step in time units: the RK4 step, or how often the exact flow's error
    /// is looked at.
    pub h: f64,
    /// Length of the run, in time units.
    pub duration: f64,
    /// |E| below this, and staying below, counts as synchronised.
    pub threshold: f64,
    /// Keep every n-th step in the trace.
    pub record_every: usize,
    /// How master and slave are integrated.
    pub integrator: Integrator,
}

/// How master and slave are integrated.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Integrator {
    /// The exact event-located flow ([`crate::flow`]): no integrator error;
    /// `h` only sets how often the error is looked at.
    #[default]
    Exact,
    /// Fixed-step RK4 across the switch (first order at each crossing),
    /// kept for comparison.
    Rk4,
}

/// One recorded sample of the run.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct TracePoint {
    /// Time since the control was switched on, in time units.
    pub t: f64,
    /// The first error state `e1 = y1 - x1`.
    pub e1: f64,
    /// The error's norm `|E| = |y - x|`.
    pub e_norm: f64,
    /// The master's x1.
    pub x1: f64,
    /// The slave's y1.
    pub y1: f64,
}

/// An exponential `A exp(-t / tau)` fitted to envelope peaks.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct DecayFit {
    /// The decay time constant, in time units.
    pub tau: f64,
    /// The fitted `A`: the envelope at T = 0.
    pub amplitude: f64,
    /// Coefficient of determination of the log-linear fit.
    pub r2: f64,
    /// Number of envelope peaks the fit used.
    pub peaks: usize,
    /// Time of the first peak fitted (the largest), in time units.
    pub t_from: f64,
    /// Time of the last peak fitted, in time units.
    pub t_to: f64,
}

/// The outcome of [`run_sync`].
#[derive(Clone, Debug, Serialize)]
pub struct SyncResult {
    /// The last time `|E|` was at or above the threshold, after which it
    /// stays below (time units; 0 if it never was), or `None` if it still is
    /// at the end.
    pub sync_time: Option<f64>,
    /// `|E|` at the last recorded sample.
    pub final_error: f64,
    /// The largest `|E|` over the steps after T = 0.
    pub max_error: f64,
    /// The envelope fit of e1 ([`fit_envelope`]), if at least three peaks
    /// from the largest decay.
    pub fit: Option<DecayFit>,
    /// The recorded samples, every `record_every` steps from T = 0 (not
    /// serialised).
    #[serde(skip)]
    pub trace: Vec<TracePoint>,
}

fn norm3(a: &[f64]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

/// Runs the experiment: master and slave from `x0` and `y0`, the control
/// on from T = 0, for `duration`. Refuses a step `h` that is not positive
/// and finite, and fails when `|E|` passes 1e6 or becomes NaN.
pub fn run_sync(cfg: &SyncConfig) -> Result<SyncResult, CoreError> {
    if !(cfg.h > 0.0 && cfg.h.is_finite()) {
        return Err(CoreError::OutOfRange {
            what: "step h".into(),
            value: cfg.h,
            why: "must be positive".into(),
        });
    }
    let sys = Coupled {
        master: cfg.master,
        slave: cfg.slave,
        law: cfg.law,
        on: true,
    };
    let mut exact = match cfg.integrator {
        Integrator::Exact => Some(crate::flow::Flow::new(
            crate::flow::Pwa::coupled(&cfg.master, &cfg.slave, cfg.law, true),
            &[
                cfg.x0[0], cfg.x0[1], cfg.x0[2], cfg.y0[0], cfg.y0[1], cfg.y0[2],
            ],
            cfg.h,
            None,
        )?),
        Integrator::Rk4 => None,
    };
    let mut s = [
        cfg.x0[0], cfg.x0[1], cfg.x0[2], cfg.y0[0], cfg.y0[1], cfg.y0[2],
    ];
    let n = (cfg.duration / cfg.h).round() as usize;
    let every = cfg.record_every.max(1);
    let mut trace = Vec::with_capacity(n / every + 2);
    // All samples of |e1| and |E| are needed for the fit and sync time;
    // keep them at the trace resolution plus a fine running max.
    let mut last_above: Option<f64> = Some(0.0);
    let max_error: f64 = 0.0;
    let push = |trace: &mut Vec<TracePoint>, t: f64, s: &[f64; 6]| {
        let e = [s[3] - s[0], s[4] - s[1], s[5] - s[2]];
        trace.push(TracePoint {
            t,
            e1: e[0],
            e_norm: norm3(&e),
            x1: s[0],
            y1: s[3],
        });
    };
    push(&mut trace, 0.0, &s);
    let mut countdown = every;
    let threshold2 = cfg.threshold * cfg.threshold;
    let mut max_error2: f64 = 0.0;
    for i in 1..=n {
        match exact.as_mut() {
            Some(f) => {
                f.step(&mut |_| {});
                s.copy_from_slice(f.state());
            }
            None => rk4_step(&sys, &mut s, cfg.h),
        }
        // Squared norms in the tests: a square root on the branch's path
        // would stall every step.
        let e = [s[3] - s[0], s[4] - s[1], s[5] - s[2]];
        let en2 = e[0] * e[0] + e[1] * e[1] + e[2] * e[2];
        if en2.is_nan() || en2 > 1e12 {
            return Err(CoreError::Diverged {
                t: i as f64 * cfg.h,
                norm: en2.sqrt(),
            });
        }
        max_error2 = max_error2.max(en2);
        let t = i as f64 * cfg.h;
        if en2 >= threshold2 {
            last_above = Some(t);
        }
        // A countdown rather than `i % every`: a division per step would
        // cost as much as the step.
        countdown -= 1;
        if countdown == 0 {
            countdown = every;
            push(&mut trace, t, &s);
        }
    }
    let max_error = max_error.max(max_error2.sqrt());
    let final_error = trace.last().map(|p| p.e_norm).unwrap_or(f64::NAN);
    let sync_time = match last_above {
        Some(t) if t >= cfg.duration - cfg.h * 0.5 => None,
        other => other,
    };
    let fit = fit_envelope(&trace, 1e-12);
    Ok(SyncResult {
        sync_time,
        final_error,
        max_error,
        fit,
        trace,
    })
}

/// Fit `ln|e1|` at the local maxima of |e1| by least squares, from the
/// first peak until the envelope falls under `floor` (numerical noise).
pub fn fit_envelope(trace: &[TracePoint], floor: f64) -> Option<DecayFit> {
    let mut pts = Vec::new();
    for w in trace.windows(3) {
        let (a, b, c) = (w[0].e1.abs(), w[1].e1.abs(), w[2].e1.abs());
        if b > a && b >= c && b > floor {
            // The peak between the samples, by a parabola through the three
            // (so the fit does not depend on how often the trace is taken).
            let den = a - 2.0 * b + c;
            let (dt, peak) = if den < 0.0 {
                let x = 0.5 * (a - c) / den;
                (x * (w[2].t - w[0].t) / 2.0, b - 0.25 * (a - c) * x)
            } else {
                (0.0, b)
            };
            pts.push((w[1].t + dt, peak.ln()));
        }
    }
    // Start at the largest peak: before it the slave is still being pulled in.
    let start = pts
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.1.total_cmp(&b.1.1))
        .map(|(i, _)| i)?;
    let pts = &pts[start..];
    if pts.len() < 3 {
        return None;
    }
    let n = pts.len() as f64;
    let (sx, sy) = pts.iter().fold((0.0, 0.0), |a, p| (a.0 + p.0, a.1 + p.1));
    let (mx, my) = (sx / n, sy / n);
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for p in pts {
        sxx += (p.0 - mx) * (p.0 - mx);
        sxy += (p.0 - mx) * (p.1 - my);
        syy += (p.1 - my) * (p.1 - my);
    }
    if sxx == 0.0 {
        return None;
    }
    let slope = sxy / sxx;
    if slope >= 0.0 {
        return None;
    }
    let r2 = if syy > 0.0 {
        sxy * sxy / (sxx * syy)
    } else {
        1.0
    };
    Some(DecayFit {
        tau: -1.0 / slope,
        amplitude: (my - slope * mx).exp(),
        r2,
        peaks: pts.len(),
        t_from: pts[0].0,
        t_to: pts[pts.len() - 1].0,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::system::Gains;

    fn cfg(law: ControlLaw) -> SyncConfig {
        SyncConfig {
            master: Params::PAPER,
            slave: Params::PAPER,
            law,
            x0: [0.5, 0.2, -0.3],
            y0: [-0.4, 0.1, 0.6],
            h: 0.005,
            duration: 300.0,
            threshold: 1e-6,
            record_every: 4,
            integrator: Integrator::Exact,
        }
    }

    #[test]
    fn paper_design_synchronises() {
        let r = run_sync(&cfg(ControlLaw::Linear(Gains::beta(-10.0)))).unwrap();
        assert!(r.final_error < 1e-8, "final |E| = {}", r.final_error);
        assert!(r.sync_time.is_some());
        let fit = r.fit.unwrap();
        assert!(fit.tau > 0.5 && fit.tau < 100.0, "tau = {}", fit.tau);
    }

    #[test]
    fn without_control_it_does_not() {
        let r = run_sync(&cfg(ControlLaw::Linear(Gains::default()))).unwrap();
        assert!(r.sync_time.is_none());
        assert!(r.final_error > 0.1, "final |E| = {}", r.final_error);
    }

    #[test]
    fn feedback_linearisation_baseline_synchronises() {
        // u = f(x1) - f(y1) + K E with K making [[0,1,0],[0,0,1],[alpha,b+beta,c]] Hurwitz.
        let k = Gains {
            alpha: -2.0,
            beta: -3.0,
            gamma: 0.0,
        };
        let r = run_sync(&cfg(ControlLaw::FeedbackLinearization(k))).unwrap();
        assert!(r.final_error < 1e-8, "final |E| = {}", r.final_error);
    }

    /// The conditional exponent and the simulation agree for the default
    /// key: the exact CLE is negative at beta = -3.5 and positive at
    /// beta = -1.5 (threshold about -2.2, `chaomask scan`), and from 20
    /// seeded starts the slave locks at -3.5 and never at -1.5.
    #[test]
    fn threshold_and_simulation_agree_from_twenty_starts() {
        use crate::lyapunov::{LyapunovConfig, conditional_lyapunov};
        let p = Params::DEFAULT;
        let lcfg = LyapunovConfig {
            duration: 1000.0,
            ..LyapunovConfig::default()
        };
        let x0 = [0.1, 0.0, 0.0];
        let locks =
            conditional_lyapunov(&p, ControlLaw::Linear(Gains::beta(-3.5)), x0, &lcfg).unwrap();
        let fails =
            conditional_lyapunov(&p, ControlLaw::Linear(Gains::beta(-1.5)), x0, &lcfg).unwrap();
        assert!(locks < -0.02 && fails > 0.005, "CLE {locks} / {fails}");
        let starts = crate::orbit::seeded_starts([0.1, 0.0, 0.0], 20, 7);
        let slaves = crate::orbit::seeded_starts([0.0, 0.0, 0.0], 21, 8);
        for (k, (x0, y0)) in starts.iter().zip(&slaves[1..]).enumerate() {
            let mut x = *x0;
            let mut f = crate::flow::jerk_flow(&p, x, 0.05).unwrap();
            crate::flow::settle_flow(&mut f, 100.0).unwrap();
            x.copy_from_slice(f.state());
            let y = [
                x[0] + 10.0 * y0[0],
                x[1] + 10.0 * y0[1],
                x[2] + 10.0 * y0[2],
            ];
            let run = |beta: f64| {
                run_sync(&SyncConfig {
                    master: p,
                    slave: p,
                    law: ControlLaw::Linear(Gains::beta(beta)),
                    x0: x,
                    y0: y,
                    h: 0.05,
                    duration: 1500.0,
                    threshold: 1e-6,
                    record_every: 20,
                    integrator: Integrator::Exact,
                })
                .unwrap()
            };
            let good = run(-3.5);
            assert!(
                good.sync_time.is_some(),
                "start {k}: beta -3.5 did not lock"
            );
            let bad = run(-1.5);
            assert!(
                bad.sync_time.is_none() && bad.final_error > 1e-6,
                "start {k}: beta -1.5 locked (final |E| {})",
                bad.final_error
            );
        }
    }

    /// Lock iff the conditional exponent on the synchronised state is
    /// negative: 20 slaves started 1e-6 off a settled master, at gains
    /// away from the crossings (paper's values: positive up to about
    /// -1.28; default key: up to about -2.2).
    #[test]
    fn slaves_a_millionth_off_lock_iff_the_exponent_is_negative() {
        use crate::lyapunov::{LyapunovConfig, conditional_lyapunov};
        let cases: [(Params, &[f64], &[f64]); 2] = [
            (Params::PAPER, &[-0.5, -1.0, -1.2], &[-1.35, -2.0, -10.0]),
            (Params::DEFAULT, &[-1.5, -2.0], &[-3.0, -10.0]),
        ];
        let lcfg = LyapunovConfig::default();
        for (p, unstable, stable) in cases {
            let starts = crate::orbit::seeded_starts([0.1, 0.0, 0.0], 20, 11);
            let dirs = crate::orbit::seeded_starts([0.0, 0.0, 0.0], 21, 12);
            let gains: Vec<(f64, bool)> = unstable
                .iter()
                .map(|&b| (b, false))
                .chain(stable.iter().map(|&b| (b, true)))
                .collect();
            for (beta, locks) in gains {
                let law = ControlLaw::Linear(Gains::beta(beta));
                let cle = conditional_lyapunov(&p, law, [0.1, 0.0, 0.0], &lcfg).unwrap();
                assert_eq!(cle < 0.0, locks, "c = {}, beta {beta}: CLE {cle}", p.c);
                for (k, (x0, d)) in starts.iter().zip(&dirs[1..]).enumerate() {
                    let mut f = crate::flow::jerk_flow(&p, *x0, 0.05).unwrap();
                    crate::flow::settle_flow(&mut f, 300.0).unwrap();
                    let x = [f.state()[0], f.state()[1], f.state()[2]];
                    let n = norm3(d);
                    let y = [0, 1, 2].map(|i| x[i] + 1e-6 * d[i] / n);
                    let r = run_sync(&SyncConfig {
                        master: p,
                        slave: p,
                        law,
                        x0: x,
                        y0: y,
                        h: 0.05,
                        duration: 1500.0,
                        threshold: 1e-9,
                        record_every: 20,
                        integrator: Integrator::Exact,
                    })
                    .unwrap();
                    if locks {
                        assert!(
                            r.final_error < 1e-10,
                            "c = {}, beta {beta}, start {k}: final |E| {}",
                            p.c,
                            r.final_error
                        );
                    } else {
                        assert!(
                            r.final_error > 1e-3 || r.max_error > 1e-2,
                            "c = {}, beta {beta}, start {k}: stayed at |E| {} (max {})",
                            p.c,
                            r.final_error,
                            r.max_error
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn envelope_fit_recovers_a_known_decay() {
        let trace: Vec<TracePoint> = (0..4000)
            .map(|i| {
                let t = i as f64 * 0.01;
                TracePoint {
                    t,
                    e1: 2.0 * (-t / 5.0).exp() * (3.0 * t).cos(),
                    e_norm: 0.0,
                    x1: 0.0,
                    y1: 0.0,
                }
            })
            .collect();
        let f = fit_envelope(&trace, 1e-12).unwrap();
        assert!((f.tau - 5.0).abs() < 0.05, "tau = {}", f.tau);
        assert!(f.r2 > 0.999);
    }
}
