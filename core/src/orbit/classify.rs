//! The classification (equilibrium, periodic, quasi-periodic, chaotic,
//! unbounded) of the continuous flow's orbit and of the transmitter's
//! discrete map.

use nalgebra::Matrix3;
use serde::Serialize;

use super::periodic::{PeriodicOrbit, detect_period, periodic_orbit, section_scale};
use super::spectrum::{kaplan_yorke, norm, qr_step};
use super::{CHAOS_MIN_EXPONENT, CHAOS_SIGMAS, CONFIDENCE_BLOCKS, MAX_PERIOD_K, SpectrumConfig};
use crate::error::CoreError;
use crate::flow::{Flow, Pwa};
use crate::link::Propagator;
use crate::lyapunov::DIVERGENCE_NORM;
use crate::params::Params;

/// What an orbit does.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum OrbitClass {
    /// Settles to a fixed point: no section crossings and no motion at the end.
    Equilibrium,
    /// Closes on a cycle of the section map.
    Periodic,
    /// Bounded and aperiodic with its two largest exponents zero (a torus).
    QuasiPeriodic,
    /// Largest exponent above [`CHAOS_MIN_EXPONENT`], with confidence.
    Chaotic,
    /// Leaves the bounded region ([`DIVERGENCE_NORM`]) or becomes NaN.
    Unbounded,
    /// Bounded, but within the cap neither a converged cycle, nor chaos
    /// with confidence, nor a torus' two zero exponents.
    Undetermined,
}

impl std::fmt::Display for OrbitClass {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            OrbitClass::Equilibrium => "equilibrium",
            OrbitClass::Periodic => "periodic",
            OrbitClass::QuasiPeriodic => "quasi-periodic",
            OrbitClass::Chaotic => "chaotic",
            OrbitClass::Unbounded => "unbounded",
            OrbitClass::Undetermined => "undetermined",
        })
    }
}

/// The classification of one orbit from one start.
#[derive(Clone, Debug, Serialize)]
pub struct Classification {
    /// What the orbit does.
    pub class: OrbitClass,
    /// The initial state (x1, x2, x3).
    pub start: [f64; 3],
    /// Lyapunov spectrum (QR, with saltation) over the record, largest
    /// first; absent when the orbit is unbounded.
    pub lyapunov: Option<[f64; 3]>,
    /// Sum of the exponents (per time unit); absent when unbounded.
    pub lyapunov_sum: Option<f64>,
    /// Standard error of each exponent from the spread of its block
    /// estimates over the record (blocks of `duration / 8` of the minimum
    /// record).
    pub lyapunov_stderr: Option<[f64; 3]>,
    /// Blocks the record was measured in.
    pub blocks: usize,
    /// Kaplan–Yorke dimension, for a chaotic orbit only.
    pub kaplan_yorke: Option<f64>,
    /// Section points recorded after the transient.
    pub section_points: usize,
    /// The cycle, for a periodic orbit.
    pub periodic: Option<PeriodicOrbit>,
    /// Where the orbit ended (equilibrium: the fixed point).
    pub end: [f64; 3],
    /// Time units run before the record.
    pub transient: f64,
    /// Time units of the record.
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
            lyapunov_stderr: None,
            blocks: 0,
            kaplan_yorke: None,
            section_points: 0,
            periodic: None,
            end,
            transient,
            duration,
            why,
        }
    }

    /// Returns to the section per period, for a periodic orbit.
    pub fn period_k(&self) -> Option<usize> {
        self.periodic.as_ref().map(|o| o.k)
    }
    /// The period in time units, for a periodic orbit.
    pub fn period(&self) -> Option<f64> {
        self.periodic.as_ref().map(|o| o.period)
    }
    /// `periodic (period-4, T = 25.9627 time units)`, `chaotic (largest
    /// Lyapunov exponent +0.0687 per time unit)`.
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

/// The two largest exponents of a torus are both zero: within this (per
/// time unit) of 0, with three standard errors within it too. A stable cycle that has not
/// closed to the section tolerance within the default cap attracts slower
/// than about `ln(0.1 / 1e-6) / MAX_RECORD` = 6e-5 per time unit, so at
/// the cap this does not mistake such a cycle's second exponent for 0
/// unless it is slower still.
pub const TORUS_TOL: f64 = 1e-4;

/// Per-block QR sums of a record, and the statistics over them.
struct Blocks {
    sums: Vec<[f64; 3]>,
    len: f64,
}

impl Blocks {
    fn spectrum(&self) -> [f64; 3] {
        let total = self.len * self.sums.len() as f64;
        [0, 1, 2].map(|i| self.sums.iter().map(|b| b[i]).sum::<f64>() / total)
    }
    /// Standard error of each exponent's block mean.
    fn stderr(&self) -> [f64; 3] {
        let n = self.sums.len() as f64;
        let mean = self.spectrum();
        [0, 1, 2].map(|i| {
            let var = self
                .sums
                .iter()
                .map(|b| (b[i] / self.len - mean[i]).powi(2))
                .sum::<f64>()
                / (n - 1.0).max(1.0);
            (var / n).sqrt()
        })
    }
}

/// Advance `f` by one block of `renorms` QR intervals, recording section
/// points; the block's QR sums, or why the orbit left the bounded region.
fn record_block(
    f: &mut Flow<4>,
    renorms: usize,
    renorm: f64,
    pts: &mut Vec<[f64; 2]>,
) -> Result<[f64; 3], String> {
    let mut sums = [0.0; 3];
    for _ in 0..renorms {
        f.advance(renorm, None, &mut |c| {
            if c.switch == 0 && c.upward {
                pts.push([c.z[1], c.z[2]]);
            }
        });
        let r = norm(f.state());
        if !r.is_finite() || r >= DIVERGENCE_NORM {
            return Err(format!("diverged at t = {:.1} (|x| = {r:.2e})", f.t()));
        }
        if !qr_step(f.tangent_mut(), &mut sums) {
            return Err(format!("the tangent blew up at t = {:.1}", f.t()));
        }
    }
    Ok(sums)
}

/// Classify the free flow's orbit from `x0`. After the transient the orbit
/// is followed in blocks (the minimum record `cfg.duration` in
/// [`CONFIDENCE_BLOCKS`], then more of the same length, up to
/// `cfg.max_duration`), with its QR spectrum per block and its section
/// points, until one of:
/// - the section points repeat (to [`FLOW_PERIOD_TOL`]): **periodic**, the
///   cycle Newton-refined with its Floquet multipliers (a slowly attracting
///   cycle is followed until it has converged, not labelled by a fixed
///   record);
/// - the largest exponent's block mean is [`CHAOS_SIGMAS`] standard errors
///   above [`CHAOS_MIN_EXPONENT`] (after the minimum record): **chaotic**;
/// - the cap: **quasi-periodic** when the two largest exponents are both
///   zero (within [`TORUS_TOL`], to three standard errors: a torus),
///   **chaotic** when the largest is positive with confidence, else
///   **undetermined**.
pub fn classify_flow(
    p: &Params,
    x0: [f64; 3],
    cfg: &SpectrumConfig,
) -> Result<Classification, CoreError> {
    p.validate()?;
    let mut f = Flow::new(Pwa::jerk(p), &x0, cfg.h, Some(0))?;
    let unbounded = |f: &Flow<4>, record: f64, why: String| {
        let end = [f.state()[0], f.state()[1], f.state()[2]];
        Classification::unbounded(x0, end, cfg.transient, record, why)
    };
    if let Err(e) = crate::flow::settle_flow(&mut f, cfg.transient) {
        return Ok(unbounded(&f, 0.0, e.to_string()));
    }
    *f.tangent_mut() = Matrix3::identity();
    let renorms = ((cfg.duration / CONFIDENCE_BLOCKS as f64 / cfg.renorm).round() as usize).max(1);
    let mut blocks = Blocks {
        sums: Vec::new(),
        len: renorms as f64 * cfg.renorm,
    };
    let max_blocks =
        ((cfg.max_duration.max(cfg.duration) / blocks.len).round() as usize).max(CONFIDENCE_BLOCKS);
    let mut pts: Vec<[f64; 2]> = Vec::new();
    let verdict = loop {
        match record_block(&mut f, renorms, cfg.renorm, &mut pts) {
            Ok(b) => blocks.sums.push(b),
            Err(why) => return Ok(unbounded(&f, blocks.len * blocks.sums.len() as f64, why)),
        }
        let n = blocks.sums.len();
        if n < CONFIDENCE_BLOCKS {
            continue;
        }
        if let Some(v) = decide(p, &f, &pts, &blocks, n >= max_blocks, cfg)? {
            break v;
        }
    };
    let spec = blocks.spectrum();
    let (class, why, periodic) = verdict;
    Ok(Classification {
        class,
        start: x0,
        lyapunov: Some(spec),
        lyapunov_sum: Some(spec.iter().sum()),
        lyapunov_stderr: Some(blocks.stderr()),
        blocks: blocks.sums.len(),
        kaplan_yorke: (class == OrbitClass::Chaotic).then(|| kaplan_yorke(&spec)),
        section_points: pts.len(),
        periodic,
        end: [f.state()[0], f.state()[1], f.state()[2]],
        transient: cfg.transient,
        duration: blocks.len * blocks.sums.len() as f64,
        why,
    })
}

type Verdict = (OrbitClass, String, Option<PeriodicOrbit>);

/// The class after the blocks so far, or `None` to follow the orbit
/// further (never `None` at the cap, `last`).
fn decide(
    p: &Params,
    f: &Flow<4>,
    pts: &[[f64; 2]],
    blocks: &Blocks,
    last: bool,
    cfg: &SpectrumConfig,
) -> Result<Option<Verdict>, CoreError> {
    let spec = blocks.spectrum();
    let se = blocks.stderr();
    let record = blocks.len * blocks.sums.len() as f64;
    if pts.len() < 2 {
        let speed = norm(f.field().as_slice().split_at(3).0);
        if speed < 1e-6 {
            let why = format!("no section crossings; |x'| = {speed:.1e} at the end");
            return Ok(Some((OrbitClass::Equilibrium, why, None)));
        }
    } else {
        let scale = section_scale(pts);
        if let Some(k) = detect_period(pts, FLOW_PERIOD_TOL * scale) {
            let orbit = periodic_orbit(p, pts[pts.len() - k], k, cfg.h)?;
            let why = format!(
                "the section points repeat every {k} returns (to {:.0e}) after {record:.0} time units of record; Newton closure {:.1e}, largest non-trivial multiplier {:.4}",
                FLOW_PERIOD_TOL * scale,
                orbit.closure,
                nontrivial_multiplier(&orbit)
            );
            return Ok(Some((OrbitClass::Periodic, why, Some(orbit))));
        }
    }
    let chaos_sure = spec[0] - CHAOS_SIGMAS * se[0] > CHAOS_MIN_EXPONENT;
    if chaos_sure {
        let why = format!(
            "{} section points with no repeat up to period {MAX_PERIOD_K}; largest exponent {:+.4} ± {:.4} (standard error over {} blocks) > {CHAOS_MIN_EXPONENT} by {CHAOS_SIGMAS} standard errors",
            pts.len(),
            spec[0],
            se[0],
            blocks.sums.len()
        );
        return Ok(Some((OrbitClass::Chaotic, why, None)));
    }
    if !last {
        return Ok(None);
    }
    // Zero, and measured well enough to tell: a short record's spread
    // would call anything zero.
    let zero = |i: usize| spec[i].abs() <= TORUS_TOL && 3.0 * se[i] <= TORUS_TOL;
    let (class, what) = if zero(0) && zero(1) {
        (
            OrbitClass::QuasiPeriodic,
            "the two largest exponents are both zero (a torus)",
        )
    } else {
        (
            OrbitClass::Undetermined,
            "no cycle converged, no confident chaos, no torus",
        )
    };
    let why = format!(
        "{what}: {} section points with no repeat up to period {MAX_PERIOD_K} in {record:.0} time units (the cap); exponents {:+.4} ± {:.4}, {:+.4} ± {:.4}",
        pts.len(),
        spec[0],
        se[0],
        spec[1],
        se[1]
    );
    Ok(Some((class, why, None)))
}

/// The largest multiplier modulus other than the flow direction's 1.
fn nontrivial_multiplier(o: &PeriodicOrbit) -> f64 {
    let mut m: Vec<f64> = o.floquet.iter().map(|m| m.abs).collect();
    if let Some(i) = m
        .iter()
        .enumerate()
        .min_by(|a, b| (a.1 - 1.0).abs().total_cmp(&(b.1 - 1.0).abs()))
        .map(|(i, _)| i)
    {
        m.remove(i);
    }
    m.into_iter().fold(0.0, f64::max)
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
