//! The classification (equilibrium, periodic, quasi-periodic, chaotic,
//! unbounded) of the continuous flow's orbit and of the transmitter's
//! discrete map.

use nalgebra::Matrix3;
use serde::Serialize;

use super::periodic::{PeriodicOrbit, detect_period, periodic_orbit, section_scale};
use super::spectrum::{flow_spectrum, kaplan_yorke, norm, qr_step};
use super::{CHAOS_MIN_EXPONENT, MAX_PERIOD_K, SpectrumConfig};
use crate::error::CoreError;
use crate::flow::{Flow, Pwa};
use crate::link::Propagator;
use crate::lyapunov::DIVERGENCE_NORM;
use crate::params::Params;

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
