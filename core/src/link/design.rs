//! The receiver coupling designed on the discrete map, its conditional
//! exponent, how long it takes to lock, and the lead-in that covers it.

use super::{Coupling, MasterMap, Propagator, Quant, SlaveMap, coupled_step};
use crate::error::CoreError;
use crate::params::{Mode, Params};

/// Default decay rate (per time unit) of the designed receiver's error in
/// mode A1: poles at exp(-s dt), exp(-0.9 s dt), exp(-0.8 s dt).
pub const DESIGN_SIGMA: f64 = 2.0;

/// Design the receiver's gain on the discrete map: the error of the
/// receiver map in mode A1 (x1, y1 < 0) is `e <- (F - l C) e` with F the
/// per-sample RK4 transition of A1 and C = [0, 1, 0] (only e2 is seen);
/// Ackermann's formula places its eigenvalues at exp(-sigma dt),
/// exp(-0.9 sigma dt), exp(-0.8 sigma dt). Mode A0 of the paper keeps its
/// eigenvalue at 1 whatever the gain (e1 is unobservable there), so the
/// exponent of the whole switching map is measured, not assumed: returns
/// the coupling and the receiver map's conditional exponent (per time
/// unit), an error if it is not negative.
///
/// Why A1 alone, and not a gain that contracts both modes: for keys whose
/// slopes have opposite signs there is none. In continuous time the
/// error's characteristic polynomial under `e' = (A_m - L C) e` has the
/// constant term `-slope_m (1 - L1)`, which must be positive in a stable
/// mode: with slopes -1 and +1 (Linz–Sprott) one of the two is negative
/// whatever L is, and that mode keeps a real positive eigenvalue. The
/// per-sample map inherits it: `det(I - (F_m - l C))` is affine in l, and
/// for Linz–Sprott at dt = 0.406 the two modes' affine functions are
/// negatives of each other within 0.05 % per coefficient (-0.05862 + [0.14436,
/// -0.02932, 0.00199] . l in A0, +0.05862 - [0.14434, -0.02931, 0.00199] . l
/// in A1), so one mode has a real eigenvalue above 1 (bar a sliver of
/// gains where both determinants are within 1e-5 of 0: an eigenvalue at
/// 1 in each). The smallest max(rho_A0, rho_A1) over a grid of gains is
/// 1.00001. The A1 design leaves A0 expanding (radius 1.170 at sigma = 2)
/// and locks through the switching (exponent -0.65). The price is a
/// bounded capture region: a receiver far out along A0's expanding
/// direction runs off, and no gain removes that direction. From seeded
/// masters and the receiver's seeded starts (uniform in [-1, 1)^3), 72 of
/// 512 pairs run off at sigma = 2 (`examples/ls_study.rs`), and none of
/// the 1057 gains with an exponent below -0.05 on a grid of 7056 did
/// better than 13 of 128; [`lock_samples`] measures the lock from starts
/// in the key's basin.
pub fn design_coupling(p: &Params, dt: f64, sigma: f64) -> Result<(Coupling, f64), CoreError> {
    use nalgebra::{Matrix3, RowVector3, Vector3};
    if !(sigma.is_finite() && sigma > 0.0) {
        return Err(CoreError::OutOfRange {
            what: "design decay rate sigma".into(),
            value: sigma,
            why: "must be positive (per time unit)".into(),
        });
    }
    let prop = Propagator::new(*p, dt);
    let a = p.mode_system(Mode::A1).0 * prop.h();
    let i = Matrix3::identity();
    let t = i + a + a * a / 2.0 + a * a * a / 6.0 + a * a * a * a / 24.0;
    let mut f = i;
    for _ in 0..prop.substeps() {
        f = t * f;
    }
    let c = RowVector3::new(0.0, 1.0, 0.0);
    let o = Matrix3::from_rows(&[c, c * f, c * f * f]);
    let oi = o.try_inverse().ok_or_else(|| CoreError::OutOfRange {
        what: "a_neg".into(),
        value: p.a_neg,
        why: "x1 is not observable from x2 in mode A1: no gain on e2 can place its poles".into(),
    })?;
    let z = [
        (-sigma * dt).exp(),
        (-0.9 * sigma * dt).exp(),
        (-0.8 * sigma * dt).exp(),
    ];
    let a2 = -(z[0] + z[1] + z[2]);
    let a1 = z[0] * z[1] + z[0] * z[2] + z[1] * z[2];
    let a0 = -z[0] * z[1] * z[2];
    let phi = f * f * f + f * f * a2 + f * a1 + i * a0;
    let l = phi * oi * Vector3::new(0.0, 0.0, 1.0);
    let coupling = Coupling::Injection {
        l: [l[0], l[1], l[2]],
    };
    let cle = link_cle(p, coupling, dt, super::plan::BASE_STATE, cle_duration(dt))?;
    if cle.is_nan() || cle >= 0.0 {
        return Err(CoreError::OutOfRange {
            what: "time units per sample".into(),
            value: dt,
            why: format!(
                "the designed receiver ({coupling}) does not lock at this time scale (exponent {cle:.4}): change the carrier or sample rate"
            ),
        });
    }
    Ok((coupling, cle))
}

/// How long (time units) a link's conditional exponent is measured:
/// 2000 samples, and never under 400 time units. The one rule the
/// designed injection, the held coupling and `chaomask design` follow.
pub fn cle_duration(dt: f64) -> f64 {
    400.0f64.max(2000.0 * dt)
}

/// Largest conditional Lyapunov exponent of the *discrete* receiver map
/// (per time unit): how fast the receiver locks at this dt and beta.
pub fn link_conditional_lyapunov(
    p: &Params,
    beta: f64,
    h: f64,
    x0: [f64; 3],
    duration: f64,
) -> Result<f64, CoreError> {
    link_cle(p, Coupling::Held { beta }, h, x0, duration)
}

/// Largest conditional exponent of the receiver map with any coupling.
pub fn link_cle(
    p: &Params,
    coupling: Coupling,
    h: f64,
    x0: [f64; 3],
    duration: f64,
) -> Result<f64, CoreError> {
    let mut x = x0;
    crate::lyapunov::settle(p, &mut x, h.min(0.05), 100.0)?;
    let d0 = 1e-7;
    let mut m = MasterMap::new(*p, h, Quant::None, x);
    let mut s = SlaveMap::with_coupling(*p, coupling, h, Quant::None, [x[0] + d0, x[1], x[2]]);
    let per = ((1.0 / h).round() as usize).max(1);
    let blocks = ((duration / (per as f64 * h)).round() as usize).max(1);
    let mut sum = 0.0;
    for _ in 0..blocks {
        for _ in 0..per {
            coupled_step(&mut m, &mut s);
        }
        match crate::lyapunov::renormalize(&m.x, &mut s.y, d0) {
            Some(l) => sum += l,
            None => return Ok(f64::INFINITY),
        }
    }
    Ok(sum / (blocks as f64 * per as f64 * h))
}

/// Moduli of the eigenvalues of the receiver's linearised per-sample error
/// map in each mode, `[A0, A1]` (A0: x >= 0 slope, A1: x < 0), sorted
/// largest first: `F_m - l C` for the designed injection, `F_m + beta G_m C`
/// for the held law (G_m the held input's per-sample response). Inside 1
/// is contraction in that mode; the switching map can still differ.
pub fn discrete_error_spectra(p: &Params, coupling: Coupling, dt: f64) -> [[f64; 3]; 2] {
    use nalgebra::{Matrix3, RowVector3, Vector3};
    let prop = Propagator::new(*p, dt);
    let mut out = [[0.0; 3]; 2];
    for (k, mode) in Mode::BOTH.into_iter().enumerate() {
        let a = p.mode_system(mode).0 * prop.h();
        let i = Matrix3::identity();
        let t = i + a + a * a / 2.0 + a * a * a / 6.0 + a * a * a * a / 24.0;
        let s = (i + a / 2.0 + a * a / 6.0 + a * a * a / 24.0) * prop.h();
        let (mut f, mut g) = (i, Vector3::zeros());
        for _ in 0..prop.substeps() {
            g = t * g + s * Vector3::new(0.0, 0.0, 1.0);
            f = t * f;
        }
        let c = RowVector3::new(0.0, 1.0, 0.0);
        let m = match coupling {
            Coupling::Held { beta } => f + g * c * beta,
            Coupling::Injection { l } => f - Vector3::new(l[0], l[1], l[2]) * c,
        };
        let mut e: Vec<f64> = m.complex_eigenvalues().iter().map(|z| z.norm()).collect();
        e.sort_by(|x, y| y.total_cmp(x));
        out[k] = [e[0], e[1], e[2]];
    }
    out
}

/// Samples the receiver needs to lock from far away, measured: the
/// coupled maps are run from the eight [`lock_starts`], each until the
/// whole error |y - x| has stayed below 1e-10 for 20 time units; the
/// slowest start counts. (A local exponent is not enough: in the paper's
/// mode A0 the error e1 is invisible in e2, so e2 can look locked while e1
/// is still wrong.) An error if a start does not lock within 5000 time
/// units, or if the receiver runs off (a non-finite state counts as
/// running off, never as locked).
pub fn lock_samples(p: &Params, coupling: Coupling, dt: f64) -> Result<u64, CoreError> {
    let mut x0 = [0.3, 0.1, -0.2];
    crate::lyapunov::settle(p, &mut x0, dt.min(0.05), 100.0)?;
    let mut worst = 0;
    for y0 in lock_starts(p, dt, x0) {
        match lock_from(p, coupling, dt, x0, y0) {
            Some(n) => worst = worst.max(n),
            None => {
                return Err(CoreError::OutOfRange {
                    what: "time units per sample".into(),
                    value: dt,
                    why: format!(
                        "the receiver ({coupling}) does not lock from {y0:?} within 5000 time units"
                    ),
                });
            }
        }
    }
    Ok(worst)
}

/// The sample at which the receiver started at `y0` (the master at `x0`)
/// locked for good, as [`lock_samples`] judges it; `None` if it does not
/// within the horizon or runs off.
pub(crate) fn lock_from(
    p: &Params,
    coupling: Coupling,
    dt: f64,
    x0: [f64; 3],
    y0: [f64; 3],
) -> Option<u64> {
    let stay = (20.0 / dt).ceil() as u64;
    let mut m = MasterMap::new(*p, dt, Quant::None, x0);
    let mut s = SlaveMap::with_coupling(*p, coupling, dt, Quant::None, y0);
    let (mut since, mut locked_at) = (0u64, None);
    for n in 0..lock_horizon(dt) {
        coupled_step(&mut m, &mut s);
        // `f64::max` drops a NaN: folding the components with it, a
        // receiver that has run off to NaN would read as e = 0, locked.
        let d = [0, 1, 2].map(|i| (m.x[i] - s.y[i]).abs());
        if !d.iter().all(|v| v.is_finite()) {
            return None;
        }
        let e = d.into_iter().fold(0.0, f64::max);
        if e < 1e-10 {
            since += 1;
            if since == 1 {
                locked_at = Some(n + 1);
            }
            if since >= stay {
                return locked_at;
            }
        } else {
            since = 0;
            locked_at = None;
        }
    }
    None
}

/// Samples in the 5000 time units [`lock_samples`] waits for a lock.
fn lock_horizon(dt: f64) -> u64 {
    (5000.0 / dt).ceil() as u64
}

/// The eight receiver states [`lock_samples`] starts from, given a master
/// state `x_on` on the attractor: one pattern of fractions `(k/7, 1 - k/7,
/// (3k mod 8)/7)`, k = 0..8, laid over the box [-1, 5] x [-2.5, 2.5] x
/// [-2, 2], which holds most of the paper family's attractor (x1 from
/// -0.9 to 6-7).
///
/// That box is not every key's. Linz–Sprott's attractor spans only x1 in
/// [-2.5, 1.3], and its own free oscillator runs off to infinity from six
/// of the eight points (its x1 >= 0 mode has a real eigenvalue above 1).
/// No injection gain locks from all eight (the best of 13,175 gains on a
/// grid locks from five; see [`design_coupling`] for why some mode always
/// expands): demanding it fails every gain over states outside the key's
/// own basin. So a point from which the key's free map leaves
/// [`crate::lyapunov::DIVERGENCE_NORM`] within the lock horizon is
/// replaced by the same fractions of the key's own box (the extremes of
/// the free map from `x_on` over 2000 time units). Which points move
/// depends on the key and dt only, never on the gain being judged. The
/// default and paper keys stay bounded from all eight points, so their
/// starts, and every lead-in measured from them, are the fixed box's.
pub fn lock_starts(p: &Params, dt: f64, x_on: [f64; 3]) -> [[f64; 3]; 8] {
    let mut starts: [[f64; 3]; 8] = std::array::from_fn(|k| {
        let f = k as f64 / 7.0;
        [
            -1.0 + 6.0 * f,
            2.5 - 5.0 * f,
            -2.0 + 4.0 * ((3 * k) % 8) as f64 / 7.0,
        ]
    });
    let horizon = lock_horizon(dt);
    let escapes = |y0: [f64; 3]| {
        let mut m = MasterMap::new(*p, dt, Quant::None, y0);
        (0..horizon).any(|_| {
            m.step();
            let r = crate::lyapunov::norm(&m.x);
            r.is_nan() || r >= crate::lyapunov::DIVERGENCE_NORM
        })
    };
    let out: Vec<usize> = (0..8).filter(|&k| escapes(starts[k])).collect();
    if out.is_empty() {
        return starts;
    }
    let mut m = MasterMap::new(*p, dt, Quant::None, x_on);
    let (mut lo, mut hi) = (m.x, m.x);
    for _ in 0..(2000.0 / dt).ceil() as u64 {
        m.step();
        for i in 0..3 {
            lo[i] = lo[i].min(m.x[i]);
            hi[i] = hi[i].max(m.x[i]);
        }
    }
    for k in out {
        let f = [
            k as f64 / 7.0,
            1.0 - k as f64 / 7.0,
            ((3 * k) % 8) as f64 / 7.0,
        ];
        starts[k] = std::array::from_fn(|i| lo[i] + (hi[i] - lo[i]) * f[i]);
    }
    starts
}

/// Lead-in (samples) for the receiver to lock: the time for an O(10)
/// initial error to fall by `decades` decades at the conditional exponent
/// `cle` (< 0), times a safety factor of 1.5.
pub fn lead_in_samples(cle: f64, h: f64, decades: f64) -> Result<u64, CoreError> {
    if cle.is_nan() || cle >= 0.0 {
        return Err(CoreError::OutOfRange {
            what: "conditional Lyapunov exponent of the receiver".into(),
            value: cle,
            why: "must be negative for the receiver to lock: choose another beta or time scale"
                .into(),
        });
    }
    let t = 1.5 * (decades + 1.0) * std::f64::consts::LN_10 / -cle;
    Ok((t / h).ceil() as u64)
}
