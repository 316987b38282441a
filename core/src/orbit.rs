//! What the oscillator really does: Lyapunov spectra with the saltation
//! term, periodic orbits and their Floquet multipliers, and a
//! classification (equilibrium, periodic, quasi-periodic, chaotic,
//! unbounded) of the continuous flow and of the transmitter's discrete
//! map.
//!
//! Three independent estimators, which the tests hold against each other:
//! the QR (Benettin–Shimada–Nagashima) spectrum of the tangent flow of
//! [`crate::flow`]; for a periodic orbit, `ln|μ| / T` of the multipliers of
//! its monodromy matrix (Newton-refined on the Poincaré section x1 = 0,
//! x2 > 0); and the two-trajectory estimate of the largest exponent on the
//! exact flow, which sees the jump of f without any tangent at all.

use nalgebra::{Matrix2, Matrix3, Vector2};
use serde::Serialize;

use crate::error::CoreError;
use crate::flow::{Flow, Pwa, StopAt};
use crate::link::Propagator;
use crate::lyapunov::DIVERGENCE_NORM;
use crate::params::Params;
use crate::system::ControlLaw;

/// Largest exponent (per time unit) above which a bounded, aperiodic orbit
/// counts as chaotic. The estimators' spread on periodic orbits over the
/// default horizon is below 1e-3.
pub const CHAOS_MIN_EXPONENT: f64 = 0.01;
/// Longest period (returns to the section) looked for.
pub const MAX_PERIOD_K: usize = 32;

/// Horizons and step of the exponent estimators (time units).
#[derive(Clone, Copy, Debug, Serialize)]
pub struct SpectrumConfig {
    /// How often the exact flow looks at the state (it does not change
    /// the answer, only the work per crossing).
    pub h: f64,
    pub transient: f64,
    pub duration: f64,
    /// QR re-orthonormalisation interval.
    pub renorm: f64,
}

impl Default for SpectrumConfig {
    fn default() -> Self {
        SpectrumConfig {
            h: 0.05,
            transient: 500.0,
            duration: 2000.0,
            renorm: 1.0,
        }
    }
}

/// Gram–Schmidt QR of the tangent: add `ln|R_ii|`, keep `Q`.
fn qr_step(t: &mut Matrix3<f64>, sums: &mut [f64; 3]) -> bool {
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

fn norm(x: &[f64]) -> f64 {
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

/// Conditional Lyapunov spectrum (Pecora & Carroll) of the slave driven
/// through `law`, on the synchronised state (slave = master at the start
/// of the average), continuous-time coupling: all three negative means the
/// synchronised state is locally stable.
pub fn conditional_spectrum(
    p: &Params,
    law: ControlLaw,
    x0: [f64; 3],
    cfg: &SpectrumConfig,
) -> Result<[f64; 3], CoreError> {
    let mut m = Flow::new(Pwa::jerk(p), &x0, cfg.h, None)?;
    crate::flow::settle_flow(&mut m, cfg.transient)?;
    let x = m.state();
    let s = [x[0], x[1], x[2], x[0], x[1], x[2]];
    let mut f = Flow::new(Pwa::coupled(p, p, law, true), &s, cfg.h, Some(3))?;
    flow_spectrum(&mut f, cfg.duration, cfg.renorm, &mut |_| {})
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

/// A Floquet multiplier.
#[derive(Clone, Copy, Debug, Serialize, PartialEq)]
pub struct Multiplier {
    pub re: f64,
    pub im: f64,
    pub abs: f64,
}

/// A periodic orbit of the flow, `k` returns to the section x1 = 0, x2 > 0.
#[derive(Clone, Debug, Serialize)]
pub struct PeriodicOrbit {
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
    let mut f = Flow::new(Pwa::jerk(p), &[0.0, s[0], s[1]], h, Some(0))?;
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
    let mut floquet: Vec<Multiplier> = mono
        .complex_eigenvalues()
        .iter()
        .map(|z| Multiplier {
            re: z.re,
            im: z.im,
            abs: z.norm(),
        })
        .collect();
    floquet.sort_by(|a, b| b.abs.total_cmp(&a.abs));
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

/// What an orbit does.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum OrbitClass {
    Equilibrium,
    Periodic,
    QuasiPeriodic,
    Chaotic,
    Unbounded,
}

impl std::fmt::Display for OrbitClass {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            OrbitClass::Equilibrium => "equilibrium",
            OrbitClass::Periodic => "periodic",
            OrbitClass::QuasiPeriodic => "quasi-periodic",
            OrbitClass::Chaotic => "chaotic",
            OrbitClass::Unbounded => "unbounded",
        })
    }
}

/// The classification of one orbit from one start.
#[derive(Clone, Debug, Serialize)]
pub struct Classification {
    pub class: OrbitClass,
    pub start: [f64; 3],
    /// Lyapunov spectrum (QR, with saltation) over the record, largest
    /// first; absent when the orbit is unbounded.
    pub lyapunov: Option<[f64; 3]>,
    pub lyapunov_sum: Option<f64>,
    pub kaplan_yorke: Option<f64>,
    /// Section points recorded after the transient.
    pub section_points: usize,
    pub periodic: Option<PeriodicOrbit>,
    /// Where the orbit ended (equilibrium: the fixed point).
    pub end: [f64; 3],
    pub transient: f64,
    pub duration: f64,
    /// One line on how the class was decided.
    pub why: String,
}

impl Classification {
    /// An orbit that left the bounded region (or no record yet): no
    /// exponents, no section.
    fn unbounded(
        start: [f64; 3],
        end: [f64; 3],
        transient: f64,
        duration: f64,
        why: String,
    ) -> Self {
        Classification {
            class: OrbitClass::Unbounded,
            start,
            lyapunov: None,
            lyapunov_sum: None,
            kaplan_yorke: None,
            section_points: 0,
            periodic: None,
            end,
            transient,
            duration,
            why,
        }
    }

    pub fn period_k(&self) -> Option<usize> {
        self.periodic.as_ref().map(|o| o.k)
    }
    pub fn period(&self) -> Option<f64> {
        self.periodic.as_ref().map(|o| o.period)
    }
    /// `periodic (period-4, T = 25.96)`, `chaotic (λ1 = 0.061)`.
    pub fn summary(&self) -> String {
        match (&self.class, &self.periodic, &self.lyapunov) {
            (OrbitClass::Periodic, Some(o), _) => {
                format!("periodic (period-{}, T = {:.4} time units)", o.k, o.period)
            }
            (OrbitClass::Chaotic, _, Some(l)) => {
                format!(
                    "chaotic (largest Lyapunov exponent {:+.4} per time unit)",
                    l[0]
                )
            }
            (c, _, Some(l)) => format!("{c} (largest Lyapunov exponent {:+.4})", l[0]),
            (c, _, None) => c.to_string(),
        }
    }
}

/// Section points closer than this (relative to the attractor's size) are
/// the same point of a cycle.
pub const FLOW_PERIOD_TOL: f64 = 1e-6;

/// Classify the free flow's orbit from `x0`: transient, then a record of
/// `cfg.duration` with the spectrum and the section points; a repeat of
/// the section points is a periodic orbit (refined, with its
/// multipliers); otherwise the largest exponent decides chaos.
pub fn classify_flow(
    p: &Params,
    x0: [f64; 3],
    cfg: &SpectrumConfig,
) -> Result<Classification, CoreError> {
    p.validate()?;
    let mut f = Flow::new(Pwa::jerk(p), &x0, cfg.h, Some(0))?;
    let unbounded = |f: &Flow<4>, why: String| {
        let end = [f.state()[0], f.state()[1], f.state()[2]];
        Classification::unbounded(x0, end, cfg.transient, cfg.duration, why)
    };
    if let Err(e) = crate::flow::settle_flow(&mut f, cfg.transient) {
        return Ok(unbounded(&f, e.to_string()));
    }
    let mut pts: Vec<[f64; 2]> = Vec::new();
    let spec = match flow_spectrum(&mut f, cfg.duration, cfg.renorm, &mut |c| {
        if c.switch == 0 && c.upward {
            pts.push([c.z[1], c.z[2]]);
        }
    }) {
        Ok(s) => s,
        Err(e) => return Ok(unbounded(&f, e.to_string())),
    };
    let end = [f.state()[0], f.state()[1], f.state()[2]];
    let mut c = Classification {
        class: OrbitClass::QuasiPeriodic,
        start: x0,
        lyapunov: Some(spec),
        lyapunov_sum: Some(spec.iter().sum()),
        kaplan_yorke: None,
        section_points: pts.len(),
        periodic: None,
        end,
        transient: cfg.transient,
        duration: cfg.duration,
        why: String::new(),
    };
    let speed = norm(f.field().as_slice().split_at(3).0);
    if pts.len() < 2 {
        if speed < 1e-6 {
            c.class = OrbitClass::Equilibrium;
            c.why = format!("no section crossings; |x'| = {speed:.1e} at the end");
            return Ok(c);
        }
        c.class = if spec[0] > CHAOS_MIN_EXPONENT {
            OrbitClass::Chaotic
        } else {
            OrbitClass::QuasiPeriodic
        };
        c.why = format!("fewer than two section crossings, still moving (|x'| = {speed:.1e})");
        return Ok(c);
    }
    let scale = section_scale(&pts);
    if let Some(k) = detect_period(&pts, FLOW_PERIOD_TOL * scale) {
        let last = pts[pts.len() - k];
        let orbit = periodic_orbit(p, last, k, cfg.h)?;
        c.class = OrbitClass::Periodic;
        c.why = format!(
            "the section points repeat every {k} returns (to {:.0e}); Newton closure {:.1e}",
            FLOW_PERIOD_TOL * scale,
            orbit.closure
        );
        c.periodic = Some(orbit);
        return Ok(c);
    }
    if spec[0] > CHAOS_MIN_EXPONENT {
        c.class = OrbitClass::Chaotic;
        c.kaplan_yorke = Some(kaplan_yorke(&spec));
        c.why = format!(
            "{} section points with no repeat up to period {MAX_PERIOD_K}, largest exponent {:+.4} > {CHAOS_MIN_EXPONENT}",
            pts.len(),
            spec[0]
        );
    } else {
        c.why = format!(
            "{} section points with no repeat up to period {MAX_PERIOD_K}, but largest exponent {:+.4} <= {CHAOS_MIN_EXPONENT} (quasi-periodic, or a cycle not yet converged)",
            pts.len(),
            spec[0]
        );
    }
    Ok(c)
}

/// Section points of the discrete map closer than this (relative) are the
/// same point: the map samples a cycle at a grid unrelated to its period,
/// so its section points of one cycle scatter by the map's own
/// (RK4) error, not by rounding.
pub const MAP_PERIOD_TOL: f64 = 1e-3;

/// Classify the transmitter's discrete map (the RK4 map with event-located
/// substeps that tx and rx step at `dt` time units per sample): the
/// spectrum from the map's finite-difference Jacobian (QR every sample,
/// per time unit), the section from the map's own crossings.
pub fn classify_map(
    p: &Params,
    dt: f64,
    x0: [f64; 3],
    transient: f64,
    duration: f64,
) -> Result<Classification, CoreError> {
    p.validate()?;
    if !(dt.is_finite() && dt > 0.0 && dt < 1.0) {
        return Err(CoreError::OutOfRange {
            what: "time units per sample".into(),
            value: dt,
            why: "must lie in (0, 1)".into(),
        });
    }
    let prop = Propagator::new(*p, dt);
    let mut x = x0;
    let mut c = Classification::unbounded(x0, x0, transient, duration, String::new());
    let n_tr = (transient / dt).ceil() as usize;
    for i in 0..n_tr {
        prop.step(&mut x, 0.0);
        if i % 64 == 0 && norm(&x).partial_cmp(&DIVERGENCE_NORM) != Some(std::cmp::Ordering::Less) {
            c.end = x;
            c.why = format!("diverged during the transient (|x| = {:.2e})", norm(&x));
            return Ok(c);
        }
    }
    let n = (duration / dt).ceil() as usize;
    let mut t = Matrix3::<f64>::identity();
    let mut sums = [0.0; 3];
    let mut pts: Vec<[f64; 2]> = Vec::new();
    let mut times: Vec<f64> = Vec::new();
    for i in 0..n {
        let mut jac = Matrix3::<f64>::zeros();
        for j in 0..3 {
            let eps = 1e-7 * (1.0 + x[j].abs());
            let (mut xp, mut xm) = (x, x);
            xp[j] += eps;
            xm[j] -= eps;
            prop.step(&mut xp, 0.0);
            prop.step(&mut xm, 0.0);
            for r in 0..3 {
                jac[(r, j)] = (xp[r] - xm[r]) / (2.0 * eps);
            }
        }
        prop.step_observed(&mut x, 0.0, &mut |z, upward, tau| {
            if upward {
                pts.push([z[1], z[2]]);
                times.push(i as f64 * dt + tau);
            }
        });
        t = jac * t;
        if norm(&x).partial_cmp(&DIVERGENCE_NORM) != Some(std::cmp::Ordering::Less)
            || !qr_step(&mut t, &mut sums)
        {
            c.end = x;
            c.why = format!("diverged after the transient (|x| = {:.2e})", norm(&x));
            return Ok(c);
        }
    }
    let total = n as f64 * dt;
    let spec = sums.map(|s| s / total);
    c.lyapunov = Some(spec);
    c.lyapunov_sum = Some(spec.iter().sum());
    c.section_points = pts.len();
    c.end = x;
    c.class = OrbitClass::QuasiPeriodic;
    let scale = section_scale(&pts);
    if pts.len() < 2 {
        c.class = OrbitClass::Equilibrium;
        c.why = "no section crossings after the transient".into();
        return Ok(c);
    }
    if let Some(k) = detect_period(&pts, MAP_PERIOD_TOL * scale) {
        let m = pts.len();
        let period = (times[m - 1] - times[m - 1 - k]).abs();
        c.class = OrbitClass::Periodic;
        c.periodic = Some(PeriodicOrbit {
            k,
            period,
            points: pts[m - k..].to_vec(),
            return_times: (m - k..m).map(|i| times[i] - times[i - 1]).collect(),
            floquet: Vec::new(),
            floquet_exponents: spec,
            closure: (0..k)
                .map(|i| {
                    let (a, b) = (pts[m - 1 - i], pts[m - 1 - i - k]);
                    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
                })
                .fold(0.0, f64::max),
        });
        c.why = format!(
            "the map's section points repeat every {k} returns to within {:.0e} (the map's own scatter)",
            MAP_PERIOD_TOL * scale
        );
        return Ok(c);
    }
    if spec[0] > CHAOS_MIN_EXPONENT {
        c.class = OrbitClass::Chaotic;
        c.kaplan_yorke = Some(kaplan_yorke(&spec));
        c.why = format!(
            "no repeat up to period {MAX_PERIOD_K}; largest exponent of the map {:+.4} per time unit",
            spec[0]
        );
    } else {
        c.why = format!(
            "no repeat up to period {MAX_PERIOD_K}, largest exponent {:+.4} <= {CHAOS_MIN_EXPONENT}",
            spec[0]
        );
    }
    Ok(c)
}

/// Starts used by the tool's checks and by `chaomask orbit`: the key's
/// initial state (or (0.1, 0, 0)) plus a seeded uniform offset of ±0.1 in
/// each state; start 0 is the base itself.
pub fn seeded_starts(base: [f64; 3], n: usize, seed: u64) -> Vec<[f64; 3]> {
    // SplitMix64: small, seeded, no dependency on an RNG crate.
    let mut s = seed;
    let mut next = move || {
        s = s.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = s;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..n)
        .map(|i| {
            if i == 0 {
                base
            } else {
                base.map(|b| b + 0.2 * next() - 0.1)
            }
        })
        .collect()
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)] // loops over the three states read best indexed
mod tests {
    use super::*;
    use crate::system::Gains;

    const X0: [f64; 3] = [0.1, 0.0, 0.0];

    #[test]
    fn paper_point_is_a_stable_period_4_cycle_by_three_estimators() {
        let p = Params::PAPER;
        let cfg = SpectrumConfig::default();
        let c = classify_flow(&p, X0, &cfg).unwrap();
        assert_eq!(c.class, OrbitClass::Periodic, "{}", c.why);
        let o = c.periodic.as_ref().unwrap();
        assert_eq!(o.k, 4);
        // The independent check's period: 4.72 + 7.15 + 5.89 + 8.20.
        assert!((o.period - 25.96).abs() < 0.02, "period {}", o.period);
        let l = c.lyapunov.unwrap();
        assert!(l[0].abs() < 0.005, "largest exponent {}", l[0]);
        assert!((l.iter().sum::<f64>() - p.c).abs() < 1e-3, "sum {l:?}");
        // One multiplier is 1 (along the flow), the others inside the
        // unit circle; their product is exp(c T) (det S = 1).
        assert!((o.floquet[0].abs - 1.0).abs() < 1e-6, "{:?}", o.floquet);
        assert!(o.floquet[1].abs < 1.0);
        let prod: f64 = o.floquet.iter().map(|m| m.abs).product();
        assert!(
            (prod.ln() - p.c * o.period).abs() < 1e-4,
            "{prod} vs {}",
            (p.c * o.period).exp()
        );
        // QR spectrum against ln|mu| / T.
        for i in 0..3 {
            assert!(
                (l[i] - o.floquet_exponents[i]).abs() < 0.005,
                "{i}: QR {} vs Floquet {}",
                l[i],
                o.floquet_exponents[i]
            );
        }
        // Two-trajectory estimate on the exact flow.
        let tt = two_trajectory_exponent(&p, X0, &cfg, 1e-8).unwrap();
        assert!(tt.abs() < 0.005, "two-trajectory {tt}");
    }

    #[test]
    fn a_chaotic_point_agrees_across_estimators_and_sums_to_the_trace() {
        // c = -0.63: broadband section (science notes).
        let p = Params {
            c: -0.63,
            ..Params::PAPER
        };
        let cfg = SpectrumConfig {
            duration: 4000.0,
            ..SpectrumConfig::default()
        };
        let c = classify_flow(&p, X0, &cfg).unwrap();
        assert_eq!(c.class, OrbitClass::Chaotic, "{}", c.why);
        let l = c.lyapunov.unwrap();
        assert!((l.iter().sum::<f64>() - p.c).abs() < 1e-3, "sum {l:?}");
        assert!(l[1].abs() < 0.01, "the flow direction's exponent {}", l[1]);
        let tt = two_trajectory_exponent(&p, X0, &cfg, 1e-8).unwrap();
        assert!(
            (tt - l[0]).abs() < 0.15 * l[0],
            "two-trajectory {tt} vs QR {}",
            l[0]
        );
        let ky = c.kaplan_yorke.unwrap();
        assert!((2.0..3.0).contains(&ky), "KY {ky}");
    }

    #[test]
    fn conditional_spectrum_locks_for_strong_gain_and_not_without() {
        let p = Params::PAPER;
        let cfg = SpectrumConfig {
            duration: 1000.0,
            ..SpectrumConfig::default()
        };
        let with =
            conditional_spectrum(&p, ControlLaw::Linear(Gains::beta(-10.0)), X0, &cfg).unwrap();
        assert!(with[0] < -0.01, "{with:?}");
        let without =
            conditional_spectrum(&p, ControlLaw::Linear(Gains::default()), X0, &cfg).unwrap();
        // Uncoupled, the slave's spectrum is the master's: about 0 on the cycle.
        assert!(without[0].abs() < 0.01, "{without:?}");
        // The trace of the slave block with u = beta e2 is still c.
        assert!((with.iter().sum::<f64>() - p.c).abs() < 1e-3, "{with:?}");
    }

    #[test]
    fn unbounded_and_equilibrium_are_told_apart() {
        let q = Params {
            c: 0.5,
            ..Params::PAPER
        };
        let c = classify_flow(&q, X0, &SpectrumConfig::default()).unwrap();
        assert_eq!(c.class, OrbitClass::Unbounded, "{}", c.why);
        // A stable equilibrium in the x >= 0 mode: f = -0.3 x + 0.15
        // there (s^3 + 0.66 s^2 + s + 0.3 is Hurwitz), at x1 = 0.5.
        let e = Params {
            a_pos: -0.3,
            u_pos: 0.15,
            ..Params::PAPER
        };
        let c = classify_flow(&e, [0.6, 0.0, 0.0], &SpectrumConfig::default()).unwrap();
        assert_eq!(c.class, OrbitClass::Equilibrium, "{}", c.why);
        assert!((c.end[0] - 0.5).abs() < 1e-6);
    }

    #[test]
    fn period_detection() {
        let cyc = [[1.0, 0.0], [2.0, 0.5], [3.0, -1.0]];
        let pts: Vec<[f64; 2]> = (0..60).map(|i| cyc[i % 3]).collect();
        assert_eq!(detect_period(&pts, 1e-9), Some(3));
        let noisy: Vec<[f64; 2]> = (0..60).map(|i| [(i as f64 * 1.7).sin(), 0.0]).collect();
        assert_eq!(detect_period(&noisy, 1e-3), None);
    }
}
