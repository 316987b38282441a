//! The exponent estimators: the QR spectrum of a flow's tangent block (free
//! and conditional), the two-trajectory estimate of the largest exponent,
//! and the Kaplan–Yorke dimension of a spectrum.

use nalgebra::Matrix3;

use super::SpectrumConfig;
use crate::error::CoreError;
use crate::flow::{Flow, Pwa};
use crate::lyapunov::DIVERGENCE_NORM;
use crate::params::Params;
use crate::system::ControlLaw;

/// Gram–Schmidt QR of the tangent: add `ln|R_ii|`, keep `Q`.
pub(super) fn qr_step(t: &mut Matrix3<f64>, sums: &mut [f64; 3]) -> bool {
    let qr = t.qr();
    let r = qr.r();
    let mut q = qr.q();
    for i in 0..3 {
        let d = r[(i, i)];
        if !(d.is_finite() && d != 0.0) {
            return false;
        }
        sums[i] += d.abs().ln();
        if d < 0.0 {
            for k in 0..3 {
                q[(k, i)] = -q[(k, i)];
            }
        }
    }
    *t = q;
    true
}

pub(super) fn norm(x: &[f64]) -> f64 {
    x.iter().map(|v| v * v).sum::<f64>().sqrt()
}

/// The QR spectrum of a flow's tangent block over `duration`, calling
/// `each` with every located crossing. The flow must carry a block.
pub fn flow_spectrum<const D: usize>(
    flow: &mut Flow<D>,
    duration: f64,
    renorm: f64,
    each: &mut impl FnMut(&crate::flow::Crossing<D>),
) -> Result<[f64; 3], CoreError> {
    let blocks = (duration / renorm).round().max(1.0) as usize;
    let mut sums = [0.0; 3];
    *flow.tangent_mut() = Matrix3::identity();
    for _ in 0..blocks {
        flow.advance(renorm, None, each);
        let r = norm(flow.state());
        if !r.is_finite() || r >= DIVERGENCE_NORM {
            return Err(CoreError::Diverged {
                t: flow.t(),
                norm: r,
            });
        }
        if !qr_step(flow.tangent_mut(), &mut sums) {
            return Err(CoreError::Diverged {
                t: flow.t(),
                norm: f64::INFINITY,
            });
        }
    }
    let total = blocks as f64 * renorm;
    Ok(sums.map(|s| s / total))
}

/// Lyapunov spectrum (three exponents, largest first, per time unit) of
/// the free oscillator from `x0`, after the transient.
pub fn lyapunov_spectrum(
    p: &Params,
    x0: [f64; 3],
    cfg: &SpectrumConfig,
) -> Result<[f64; 3], CoreError> {
    let mut f = Flow::new(Pwa::jerk(p), &x0, cfg.h, Some(0))?;
    crate::flow::settle_flow(&mut f, cfg.transient)?;
    flow_spectrum(&mut f, cfg.duration, cfg.renorm, &mut |_| {})
}

/// The slave's error dynamics linearised on the synchronised state, per
/// mode of the master's flow ([`Pwa::jerk`]'s order), and whether the
/// tangent takes the master's saltation at its crossings.
///
/// With `u = K e` the slave is `y3' = f(y1) + b y2 + c y3 + K (y - x)`, so
/// at `y = x` the error obeys `e' = (A_m + e3 K) e`, `A_m` the master's
/// mode: the slave switches exactly when the master does, and its field
/// jumps by the same amount, so the saltation is the master's. With
/// feedback linearisation the slave uses `f(x1)`: the error matrix is the
/// same in both modes and there is no saltation.
pub fn error_tangent_modes(p: &Params, law: ControlLaw) -> (Vec<Matrix3<f64>>, bool) {
    let g = law.gains();
    let modes = (0..2)
        .map(|bit| {
            let mut a = p.mode_system(crate::params::Mode::from_bit(bit)).0;
            if matches!(law, ControlLaw::FeedbackLinearization(_)) {
                a[(2, 0)] = 0.0;
            }
            a[(2, 0)] += g.alpha;
            a[(2, 1)] += g.beta;
            a[(2, 2)] += g.gamma;
            a
        })
        .collect();
    (modes, matches!(law, ControlLaw::Linear(_)))
}

/// The step the conditional estimators use for `law`: `cfg.h`, shortened
/// so that strong gains keep `|A| h` within [`crate::flow::MAX_NORM_STEP`].
pub fn conditional_step(law: ControlLaw, h: f64) -> f64 {
    let g = law.gains();
    let norm = 8.0 + 2.0 * (g.alpha.abs() + g.beta.abs() + g.gamma.abs());
    h.min(crate::flow::MAX_NORM_STEP / norm)
}

/// Conditional Lyapunov spectrum (Pecora & Carroll) of the slave driven
/// through `law`, largest first, per time unit: the QR spectrum of the
/// error dynamics linearised on the synchronised state along the master's
/// trajectory ([`error_tangent_modes`]), with the saltation at every
/// crossing of the master. All three negative means the synchronised
/// state is locally stable. The state itself is the master's alone, so the
/// answer does not depend on whether that state is stable: a second,
/// coupled trajectory would drift off it by rounding when it is not.
/// The exponents sum to the error matrix's trace, `c + gamma`.
pub fn conditional_spectrum(
    p: &Params,
    law: ControlLaw,
    x0: [f64; 3],
    cfg: &SpectrumConfig,
) -> Result<[f64; 3], CoreError> {
    let h = conditional_step(law, cfg.h);
    let (modes, saltation) = error_tangent_modes(p, law);
    let mut f = Flow::new(Pwa::jerk(p), &x0, h, Some(0))?.with_tangent_modes(modes, saltation)?;
    crate::flow::settle_flow(&mut f, cfg.transient)?;
    flow_spectrum(&mut f, cfg.duration, cfg.renorm, &mut |_| {})
}

/// The largest conditional exponent by two trajectories, independent of
/// any tangent or saltation: master and a coupled slave `d0` away (the
/// full coupled flow, [`Pwa::coupled`]), the slave pulled back to `d0`
/// from the master along its error every `cfg.renorm` (Benettin), so it
/// stays near the synchronised state whether that is stable or not.
pub fn conditional_two_trajectory(
    p: &Params,
    law: ControlLaw,
    x0: [f64; 3],
    cfg: &SpectrumConfig,
    d0: f64,
) -> Result<f64, CoreError> {
    let h = conditional_step(law, cfg.h);
    let mut m = Flow::new(Pwa::jerk(p), &x0, h, None)?;
    crate::flow::settle_flow(&mut m, cfg.transient)?;
    let x = m.state();
    let s = [x[0], x[1], x[2], x[0] + d0, x[1], x[2]];
    let mut f = Flow::new(Pwa::coupled(p, p, law, true), &s, h, None)?;
    let blocks = (cfg.duration / cfg.renorm).round().max(1.0) as usize;
    let mut sum = 0.0;
    for _ in 0..blocks {
        f.advance(cfg.renorm, None, &mut |_| {});
        let z = f.state();
        let (xm, mut ys) = ([z[0], z[1], z[2]], [z[3], z[4], z[5]]);
        if norm(&xm) >= DIVERGENCE_NORM || !norm(&xm).is_finite() {
            return Err(CoreError::Diverged {
                t: f.t(),
                norm: norm(&xm),
            });
        }
        match crate::lyapunov::renormalize(&xm, &mut ys, d0) {
            Some(l) => sum += l,
            None => return Ok(f64::INFINITY),
        }
        f.set_state(&[xm[0], xm[1], xm[2], ys[0], ys[1], ys[2]]);
    }
    Ok(sum / (blocks as f64 * cfg.renorm))
}

/// Two-trajectory (Benettin) estimate of the largest exponent on the exact
/// flow: a second trajectory `d0` away, pulled back every `cfg.renorm`.
pub fn two_trajectory_exponent(
    p: &Params,
    x0: [f64; 3],
    cfg: &SpectrumConfig,
    d0: f64,
) -> Result<f64, CoreError> {
    let mut a = Flow::new(Pwa::jerk(p), &x0, cfg.h, None)?;
    crate::flow::settle_flow(&mut a, cfg.transient)?;
    let x = a.state();
    let mut b = Flow::new(Pwa::jerk(p), &[x[0] + d0, x[1], x[2]], cfg.h, None)?;
    let blocks = (cfg.duration / cfg.renorm).round().max(1.0) as usize;
    let mut sum = 0.0;
    for _ in 0..blocks {
        a.advance(cfg.renorm, None, &mut |_| {});
        b.advance(cfg.renorm, None, &mut |_| {});
        let (xa, xb) = (a.state(), b.state());
        let mut yb = [xb[0], xb[1], xb[2]];
        match crate::lyapunov::renormalize(xa, &mut yb, d0) {
            Some(l) => sum += l,
            None => return Ok(f64::INFINITY),
        }
        b.set_state(&yb);
    }
    Ok(sum / (blocks as f64 * cfg.renorm))
}

/// Kaplan–Yorke dimension of a spectrum sorted largest first.
pub fn kaplan_yorke(l: &[f64; 3]) -> f64 {
    let mut sum = 0.0;
    for (j, &v) in l.iter().enumerate() {
        if sum + v < 0.0 {
            return j as f64 + sum / v.abs();
        }
        sum += v;
    }
    3.0
}
