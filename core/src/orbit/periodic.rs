//! Periodic orbits on the Poincaré section x1 = 0, x2 > 0: Newton
//! refinement of `P^k(s) = s` with the Floquet multipliers of the
//! monodromy matrix, the section's scale, and the detection of a period in
//! a record of section points.

use nalgebra::{Matrix2, Matrix3, Vector2};
use serde::Serialize;

use super::MAX_PERIOD_K;
use crate::error::CoreError;
use crate::flow::{Flow, Pwa, StopAt};
use crate::params::Params;

/// A Floquet multiplier.
#[derive(Clone, Copy, Debug, Serialize, PartialEq)]
pub struct Multiplier {
    /// Real part.
    pub re: f64,
    /// Imaginary part.
    pub im: f64,
    /// Modulus.
    pub abs: f64,
}

/// A periodic orbit of the flow, `k` returns to the section x1 = 0, x2 > 0.
#[derive(Clone, Debug, Serialize)]
pub struct PeriodicOrbit {
    /// Returns to the section in one period.
    pub k: usize,
    /// Period (time units).
    pub period: f64,
    /// The section points `[x2, x3]` (x1 = 0), in order.
    pub points: Vec<[f64; 2]>,
    /// Time from each section point to the next.
    pub return_times: Vec<f64>,
    /// Eigenvalues of the monodromy matrix, largest modulus first (one is 1:
    /// the direction along the flow).
    pub floquet: Vec<Multiplier>,
    /// `ln|μ| / T` for each multiplier.
    pub floquet_exponents: [f64; 3],
    /// `|P^k(s) - s|` on the section after refinement.
    pub closure: f64,
}

/// What `k` returns to the section give: the point reached, the time
/// taken, every point passed (from the start), the return times, and the
/// monodromy matrix.
struct Returns {
    end: [f64; 2],
    period: f64,
    points: Vec<[f64; 2]>,
    times: Vec<f64>,
    monodromy: Matrix3<f64>,
}

/// `k` returns to the section from the section point `s = [x2, x3]`, the
/// monodromy matrix being the tangent with saltation from just after the
/// start's crossing to just after the last.
fn returns(p: &Params, s: [f64; 2], k: usize, h: f64) -> Result<Returns, CoreError> {
    returns_of(
        Flow::new(Pwa::jerk(p), &[0.0, s[0], s[1]], h, Some(0))?,
        s,
        k,
    )
}

/// [`returns`] on a flow already started at the section point `s`.
fn returns_of(mut f: Flow<4>, s: [f64; 2], k: usize) -> Result<Returns, CoreError> {
    let mut pts = vec![s];
    let mut times = Vec::with_capacity(k);
    let mut last_t = 0.0;
    for _ in 0..k {
        let stop = StopAt {
            switch: 0,
            upward: true,
        };
        let c = f
            .advance(1000.0, Some(stop), &mut |_| {})
            .ok_or(CoreError::OutOfRange {
                what: "return time to the section".into(),
                value: 1000.0,
                why: "the orbit did not come back to x1 = 0".into(),
            })?;
        pts.push([c.z[1], c.z[2]]);
        times.push(c.t - last_t);
        last_t = c.t;
    }
    let end = *pts.last().unwrap_or(&s);
    pts.pop();
    Ok(Returns {
        end,
        period: f.t(),
        points: pts,
        times,
        monodromy: *f.tangent(),
    })
}

/// Refine a period-`k` orbit from a nearby section point by Newton's method
/// on `P^k(s) - s` (the derivative from the monodromy projected onto the
/// section along the flow), and compute its Floquet multipliers.
pub fn periodic_orbit(
    p: &Params,
    s0: [f64; 2],
    k: usize,
    h: f64,
) -> Result<PeriodicOrbit, CoreError> {
    let mut s = s0;
    let mut best = None;
    for _ in 0..12 {
        let Returns {
            end,
            period,
            points: pts,
            times,
            monodromy: mono,
        } = returns(p, s, k, h)?;
        let r = Vector2::new(end[0] - s[0], end[1] - s[1]);
        let closure = r.norm();
        // Field just after the crossing at the end point (x1 = 0, mode x1 >= 0).
        let field = nalgebra::Vector3::new(end[0], end[1], p.u_pos + p.b * end[0] + p.c * end[1]);
        // Project M onto the section: delta_sec = (I - F e1^T / F1) M delta.
        let mut proj = Matrix3::<f64>::identity();
        for i in 0..3 {
            proj[(i, 0)] -= field[i] / field[0];
        }
        let dp3 = proj * mono;
        let dp = Matrix2::new(dp3[(1, 1)], dp3[(1, 2)], dp3[(2, 1)], dp3[(2, 2)]);
        best = Some((closure, period, pts, times, mono));
        if closure < 1e-12 * (1.0 + s[0].abs() + s[1].abs()) {
            break;
        }
        let Some(inv) = (dp - Matrix2::identity()).try_inverse() else {
            break;
        };
        let step = inv * r;
        s = [s[0] - step[0], s[1] - step[1]];
    }
    let (closure, period, pts, times, mono) = best.expect("at least one Newton pass");
    let floquet = sorted_eigenvalues(&mono);
    let fe = [0, 1, 2].map(|i| floquet[i].abs.ln() / period);
    Ok(PeriodicOrbit {
        k,
        period,
        points: pts,
        return_times: times,
        floquet,
        floquet_exponents: fe,
        closure,
    })
}

/// The slave's error monodromy over one period of a periodic master: its
/// multipliers and `ln|μ| / T` (largest first). By Floquet theory these
/// are the exact conditional exponents on the synchronised state when the
/// master runs on `orbit`.
#[derive(Clone, Debug, Serialize)]
pub struct ConditionalFloquet {
    /// The error monodromy's multipliers.
    pub multipliers: Vec<Multiplier>,
    /// `ln|μ| / T` of each multiplier, per time unit, largest first.
    pub exponents: [f64; 3],
    /// The master's period, in time units.
    pub period: f64,
}

/// The error dynamics of a slave driven through `law`, linearised on the
/// synchronised state ([`super::spectrum::error_tangent_modes`]), over one
/// period of the master's cycle `orbit`, with the saltation at each of its
/// crossings.
pub fn conditional_floquet(
    p: &Params,
    law: crate::system::ControlLaw,
    orbit: &PeriodicOrbit,
    h: f64,
) -> Result<ConditionalFloquet, CoreError> {
    let s = *orbit.points.first().ok_or(CoreError::OutOfRange {
        what: "periodic orbit section points".into(),
        value: 0.0,
        why: "the orbit has none".into(),
    })?;
    let h = super::spectrum::conditional_step(law, h);
    let (modes, saltation) = super::spectrum::error_tangent_modes(p, law);
    let f = Flow::new(Pwa::jerk(p), &[0.0, s[0], s[1]], h, Some(0))?
        .with_tangent_modes(modes, saltation)?;
    let r = returns_of(f, s, orbit.k)?;
    let multipliers = sorted_eigenvalues(&r.monodromy);
    let exponents = [0, 1, 2].map(|i| multipliers[i].abs.ln() / r.period);
    Ok(ConditionalFloquet {
        multipliers,
        exponents,
        period: r.period,
    })
}

/// Eigenvalues of a 3×3 matrix as multipliers, largest modulus first.
fn sorted_eigenvalues(m: &Matrix3<f64>) -> Vec<Multiplier> {
    let mut v: Vec<Multiplier> = m
        .complex_eigenvalues()
        .iter()
        .map(|z| Multiplier {
            re: z.re,
            im: z.im,
            abs: z.norm(),
        })
        .collect();
    v.sort_by(|a, b| b.abs.total_cmp(&a.abs));
    v
}

/// The section points' size (at least 1): tolerances are relative to it.
pub fn section_scale(points: &[[f64; 2]]) -> f64 {
    points
        .iter()
        .map(|q| q[0].abs().max(q[1].abs()))
        .fold(1.0, f64::max)
}

/// The smallest `k <= MAX_PERIOD_K` with `|s_i - s_(i-k)| < tol` over the
/// last `4k` section points (at least 16), if any.
pub fn detect_period(points: &[[f64; 2]], tol: f64) -> Option<usize> {
    (1..=MAX_PERIOD_K).find(|&k| {
        let span = (4 * k).max(16);
        if points.len() < span + k {
            return false;
        }
        let n = points.len();
        (n - span..n).all(|i| {
            let (a, b) = (points[i], points[i - k]);
            ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt() < tol
        })
    })
}
