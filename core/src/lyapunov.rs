//! Largest Lyapunov exponents of the free master and largest conditional
//! exponents of the driven slave (Pecora & Carroll, PRL 64, 821, 1990),
//! negative when the synchronised state is stable.
//!
//! [`master_lyapunov`] and [`conditional_lyapunov`] are the exact
//! event-located flow with saltation ([`crate::orbit`]). The `_rk4`
//! versions are the two-trajectory method on fixed-step RK4 across the
//! switch, kept for comparison only: RK4 evaluates f on both sides of its
//! jump inside a step, and its exponent does not converge with h (for the
//! paper's periodic orbit it reports about +0.15 where the truth is 0).

use crate::error::CoreError;
use crate::params::Params;
use crate::stepper::rk4_step;
use crate::system::{ControlLaw, Coupled, Jerk};

/// Settings shared by the exponent estimators (dimensionless time).
#[derive(Clone, Copy, Debug)]
pub struct LyapunovConfig {
    /// Step of the RK4 versions (time units); the exact versions look at the
    /// state every `max(h, 0.05)`.
    pub h: f64,
    /// Time units run before the exponent is measured.
    pub transient: f64,
    /// Time units the exponent is averaged over.
    pub duration: f64,
    /// Renormalisation interval, in time units.
    pub renorm_every: f64,
    /// Initial separation of the RK4 versions' two trajectories.
    pub d0: f64,
}

impl Default for LyapunovConfig {
    fn default() -> Self {
        LyapunovConfig {
            h: 0.01,
            transient: 200.0,
            duration: 2000.0,
            renorm_every: 1.0,
            d0: 1e-8,
        }
    }
}

/// Bound past which a trajectory counts as divergent.
pub const DIVERGENCE_NORM: f64 = 1e6;

pub(crate) fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// One Benettin renormalisation: `ln(|y - x| / d0)`, with `y` pulled back
/// to distance `d0` from `x` along the same direction; `None` when the
/// separation is not finite.
pub(crate) fn renormalize(x: &[f64], y: &mut [f64], d0: f64) -> Option<f64> {
    let dn = x
        .iter()
        .zip(y.iter())
        .map(|(a, b)| (b - a) * (b - a))
        .sum::<f64>()
        .sqrt();
    if !dn.is_finite() {
        return None;
    }
    let dn = dn.max(1e-300);
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi = xi + (*yi - xi) * d0 / dn;
    }
    Some((dn / d0).ln())
}

/// Run the free master for `t` time units, failing on divergence.
pub fn settle(p: &Params, x: &mut [f64; 3], h: f64, t: f64) -> Result<(), CoreError> {
    let sys = Jerk::free(*p);
    let n = (t / h).round() as usize;
    for i in 0..n {
        rk4_step(&sys, x, h);
        if i % 64 == 0 {
            let r = norm(x);
            if r.is_nan() || r >= DIVERGENCE_NORM {
                return Err(CoreError::Diverged {
                    t: i as f64 * h,
                    norm: r,
                });
            }
        }
    }
    Ok(())
}

/// The exact estimators' settings for a [`LyapunovConfig`]: its horizons,
/// and a look interval of at least 0.05 (the exact flow's answer does not
/// depend on it).
fn exact_cfg(cfg: &LyapunovConfig) -> crate::orbit::SpectrumConfig {
    crate::orbit::SpectrumConfig {
        h: cfg.h.max(0.05),
        transient: cfg.transient,
        duration: cfg.duration,
        renorm: cfg.renorm_every,
        max_duration: cfg.duration,
    }
}

/// Largest Lyapunov exponent of the free master (per time unit), on the
/// exact flow with saltation.
pub fn master_lyapunov(p: &Params, x0: [f64; 3], cfg: &LyapunovConfig) -> Result<f64, CoreError> {
    Ok(crate::orbit::lyapunov_spectrum(p, x0, &exact_cfg(cfg))?[0])
}

/// Largest conditional Lyapunov exponent of the slave driven through
/// `law` (continuous-time coupling, per time unit): the error dynamics
/// linearised on the synchronised state along the master's exact flow,
/// with the saltation at every crossing
/// ([`crate::orbit::conditional_spectrum`]).
pub fn conditional_lyapunov(
    p: &Params,
    law: ControlLaw,
    x0: [f64; 3],
    cfg: &LyapunovConfig,
) -> Result<f64, CoreError> {
    Ok(crate::orbit::conditional_spectrum(p, law, x0, &exact_cfg(cfg))?[0])
}

/// Largest Lyapunov exponent of the free master by two trajectories on
/// fixed-step RK4 (for comparison: misses the jump's saltation).
pub fn master_lyapunov_rk4(
    p: &Params,
    x0: [f64; 3],
    cfg: &LyapunovConfig,
) -> Result<f64, CoreError> {
    let mut x = x0;
    settle(p, &mut x, cfg.h, cfg.transient)?;
    let sys = Jerk::free(*p);
    let mut y = [x[0] + cfg.d0, x[1], x[2]];
    let per = (cfg.renorm_every / cfg.h).round().max(1.0) as usize;
    let blocks = (cfg.duration / cfg.renorm_every).round().max(1.0) as usize;
    let mut sum = 0.0;
    for b in 0..blocks {
        for _ in 0..per {
            rk4_step(&sys, &mut x, cfg.h);
            rk4_step(&sys, &mut y, cfg.h);
        }
        let r = norm(&x);
        if r.is_nan() || r >= DIVERGENCE_NORM {
            return Err(CoreError::Diverged {
                t: cfg.transient + b as f64 * cfg.renorm_every,
                norm: r,
            });
        }
        match renormalize(&x, &mut y, cfg.d0) {
            Some(l) => sum += l,
            None => return Ok(f64::INFINITY),
        }
    }
    Ok(sum / (blocks as f64 * per as f64 * cfg.h))
}

/// Largest conditional Lyapunov exponent by two trajectories on RK4
/// (for comparison).
pub fn conditional_lyapunov_rk4(
    p: &Params,
    law: ControlLaw,
    x0: [f64; 3],
    cfg: &LyapunovConfig,
) -> Result<f64, CoreError> {
    let mut x = x0;
    settle(p, &mut x, cfg.h, cfg.transient)?;
    let sys = Coupled {
        master: *p,
        slave: *p,
        law,
        on: true,
    };
    let mut s = [x[0], x[1], x[2], x[0] + cfg.d0, x[1], x[2]];
    let per = (cfg.renorm_every / cfg.h).round().max(1.0) as usize;
    let blocks = (cfg.duration / cfg.renorm_every).round().max(1.0) as usize;
    let mut sum = 0.0;
    for _ in 0..blocks {
        for _ in 0..per {
            rk4_step(&sys, &mut s, cfg.h);
        }
        let (x, y) = s.split_at_mut(3);
        match renormalize(x, y, cfg.d0) {
            Some(l) => sum += l,
            None => return Ok(f64::INFINITY),
        }
    }
    Ok(sum / (blocks as f64 * per as f64 * cfg.h))
}

/// Check that the free master is chaotic: bounded and with a positive
/// largest exponent (above `min_exponent`). Returns the exponent.
pub fn require_chaotic(p: &Params, x0: [f64; 3], cfg: &LyapunovConfig) -> Result<f64, CoreError> {
    let l = master_lyapunov(p, x0, cfg)?;
    if l < 0.01 {
        return Err(CoreError::NotChaotic {
            why: "no positive Lyapunov exponent (the motion settles to a fixed point or a cycle)"
                .to_string(),
            lyapunov: l,
        });
    }
    Ok(l)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::system::Gains;

    const X0: [f64; 3] = [0.1, 0.0, 0.0];

    /// The paper's point is a period-4 cycle: the exact estimator says 0,
    /// RK4 across the switch says about +0.15 (the artefact this project
    /// once reported), and the default key is chaotic by both.
    #[test]
    fn paper_master_is_periodic_and_rk4_is_fooled() {
        let cfg = LyapunovConfig::default();
        let l = master_lyapunov(&Params::PAPER, X0, &cfg).unwrap();
        assert!(l.abs() < 0.005, "exact lambda = {l}");
        let rk4 = master_lyapunov_rk4(&Params::PAPER, X0, &cfg).unwrap();
        assert!(rk4 > 0.08, "RK4 lambda = {rk4}");
        let d = master_lyapunov(&Params::DEFAULT, X0, &cfg).unwrap();
        assert!(d > 0.05, "default key lambda = {d}");
    }

    #[test]
    fn a_stable_parameter_set_is_rejected() {
        // a weak slope a = -1 settles onto a cycle.
        let mut p = Params::PAPER;
        p.a_neg = -1.0;
        let err = require_chaotic(&p, X0, &LyapunovConfig::default()).unwrap_err();
        assert!(
            matches!(
                err,
                CoreError::NotChaotic { .. } | CoreError::Diverged { .. }
            ),
            "{err}"
        );
        // Positive c makes it blow up.
        let mut q = Params::PAPER;
        q.c = 0.5;
        let err = require_chaotic(&q, X0, &LyapunovConfig::default()).unwrap_err();
        assert!(matches!(err, CoreError::Diverged { .. }), "{err}");
    }

    #[test]
    fn beta_minus_10_has_negative_conditional_exponent_and_no_control_does_not() {
        let cfg = LyapunovConfig {
            duration: 1000.0,
            ..LyapunovConfig::default()
        };
        let with = conditional_lyapunov(
            &Params::DEFAULT,
            ControlLaw::Linear(Gains::beta(-10.0)),
            X0,
            &cfg,
        )
        .unwrap();
        assert!(with < -0.01, "CLE with beta=-10: {with}");
        let without = conditional_lyapunov(
            &Params::DEFAULT,
            ControlLaw::Linear(Gains::default()),
            X0,
            &cfg,
        )
        .unwrap();
        assert!(without > 0.05, "CLE without control: {without}");
    }
}
