//! The key by search: a receiver's own sync error `y2 − x2` is observable
//! without the key; minimise it (Nelder–Mead polish, multi-start over a
//! box of plausible circuit values).

use std::time::Instant;

use rand::{RngExt, SeedableRng};

use crate::link::{Coupling, Quant, SlaveMap};
use crate::params::Params;

/// RMS of a receiver's own synchronisation error `y2 − x2` (observable
/// without the key) over the second half of the first `n` sync samples.
pub fn sync_error(
    sync: &[f64],
    dt: f64,
    params: Params,
    beta: Coupling,
    y0: [f64; 3],
    n: usize,
) -> f64 {
    let n = n.min(sync.len());
    let mut slave = SlaveMap::with_coupling(params, beta, dt, Quant::None, y0);
    let (mut acc, mut cnt) = (0.0, 0usize);
    for (k, &x2) in sync[..n].iter().enumerate() {
        if k >= n / 2 {
            let e = slave.y[1] - x2;
            acc += e * e;
            cnt += 1;
        }
        slave.step(x2);
        if !slave.y[1].is_finite() || slave.y[1].abs() > 1e6 {
            return f64::INFINITY;
        }
    }
    if cnt == 0 {
        return f64::INFINITY;
    }
    (acc / cnt as f64).sqrt()
}

/// The largest absolute difference between two keys' parameters.
pub fn max_abs_error(fit: &Params, truth: &Params) -> f64 {
    to_vec6(fit)
        .iter()
        .zip(to_vec6(truth))
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max)
}

/// The six parameters as a vector: a_neg, u_neg, a_pos, u_pos, b, c.
pub fn to_vec6(p: &Params) -> [f64; 6] {
    [p.a_neg, p.u_neg, p.a_pos, p.u_pos, p.b, p.c]
}

fn from_vec6(v: &[f64; 6]) -> Params {
    Params {
        a_neg: v[0],
        u_neg: v[1],
        a_pos: v[2],
        u_pos: v[3],
        b: v[4],
        c: v[5],
    }
}

/// Nelder–Mead minimisation of `cost` from `x0` with initial steps `step`,
/// at most `evals` evaluations.
fn nelder_mead(
    cost: impl Fn(&[f64; 6]) -> f64,
    x0: [f64; 6],
    step: [f64; 6],
    evals: usize,
) -> ([f64; 6], f64) {
    let mut pts: Vec<([f64; 6], f64)> = Vec::with_capacity(7);
    pts.push((x0, cost(&x0)));
    for j in 0..6 {
        let mut x = x0;
        x[j] += step[j];
        pts.push((x, cost(&x)));
    }
    let mut used = 7;
    let lerp = |a: &[f64; 6], b: &[f64; 6], t: f64| -> [f64; 6] {
        std::array::from_fn(|j| a[j] + t * (b[j] - a[j]))
    };
    while used < evals {
        pts.sort_by(|a, b| a.1.total_cmp(&b.1));
        let worst = pts[6];
        let centroid: [f64; 6] =
            std::array::from_fn(|j| pts[..6].iter().map(|p| p.0[j]).sum::<f64>() / 6.0);
        let xr = lerp(&centroid, &worst.0, -1.0);
        let fr = cost(&xr);
        used += 1;
        if fr < pts[0].1 {
            let xe = lerp(&centroid, &worst.0, -2.0);
            let fe = cost(&xe);
            used += 1;
            pts[6] = if fe < fr { (xe, fe) } else { (xr, fr) };
        } else if fr < pts[5].1 {
            pts[6] = (xr, fr);
        } else {
            let xc = if fr < worst.1 {
                lerp(&centroid, &worst.0, -0.5)
            } else {
                lerp(&centroid, &worst.0, 0.5)
            };
            let fc = cost(&xc);
            used += 1;
            if fc < worst.1.min(fr) {
                pts[6] = (xc, fc);
            } else {
                let best = pts[0].0;
                for p in pts.iter_mut().skip(1) {
                    p.0 = lerp(&best, &p.0, 0.5);
                    p.1 = cost(&p.0);
                }
                used += 6;
            }
        }
    }
    pts.sort_by(|a, b| a.1.total_cmp(&b.1));
    pts[0]
}

/// Polishes a fitted key by minimising the sync error a receiver holding
/// it sees (Nelder–Mead, restarted with smaller simplices). Only public
/// data: the sync signal, the header's dt, the eavesdropper's own gain.
pub fn polish(
    sync: &[f64],
    dt: f64,
    start: Params,
    beta: Coupling,
    y0: [f64; 3],
    n: usize,
) -> (Params, f64) {
    polish_scales(sync, dt, start, beta, y0, n, &[1e-2, 1e-3, 1e-4, 1e-5])
}

/// [`polish`] with the given sequence of relative simplex sizes.
fn polish_scales(
    sync: &[f64],
    dt: f64,
    start: Params,
    beta: Coupling,
    y0: [f64; 3],
    n: usize,
    scales: &[f64],
) -> (Params, f64) {
    let cost = |v: &[f64; 6]| sync_error(sync, dt, from_vec6(v), beta, y0, n);
    let mut x = to_vec6(&start);
    let mut f = cost(&x);
    for &scale in scales {
        let step: [f64; 6] = std::array::from_fn(|j| scale * x[j].abs().max(0.1));
        let (xn, fx) = nelder_mead(cost, x, step, 400);
        if fx < f {
            x = xn;
            f = fx;
        }
    }
    (from_vec6(&x), f)
}

/// The box the multi-start draws keys from: what an eavesdropper who knows
/// the circuit family (not the values) would call plausible, per
/// parameter `[a_neg, u_neg, a_pos, u_pos, b, c]`.
pub const KEY_BOX: [(f64, f64); 6] = [
    (-10.0, 0.0),
    (-2.0, 2.0),
    (-2.0, 2.0),
    (-2.0, 2.0),
    (-3.0, 0.0),
    (-2.0, 0.0),
];

/// Most extra polish rounds [`multi_start`] gives its winner.
const REFINE_ROUNDS: usize = 12;

/// Simplex sizes of those rounds: the first two large enough to leave the
/// local minimum next to the key (u_neg ≈ −1.56 instead of 0.7, sync error
/// 1.4e−2) where the plain polish stops.
const REFINE_SCALES: [f64; 6] = [0.3, 0.1, 1e-2, 1e-3, 1e-4, 1e-5];

/// [`sync_error`] with a gain designed from `p` itself (`None` if none locks).
fn sync_error_designed(sync: &[f64], dt: f64, p: Params, y0: [f64; 3], n: usize) -> Option<f64> {
    let (c, _) = crate::link::design_coupling(&p, dt, crate::link::DESIGN_SIGMA).ok()?;
    Some(sync_error(sync, dt, p, c, y0, n))
}

/// Keys [`multi_start`] draws per batch.
pub const BATCH: usize = 10;

/// [`multi_start`] stops once the sync error is this fraction of the sync
/// signal's RMS: the true key's error is the wire's floor (6e−8 of 1.5 on
/// f32, 7e−5 on 16-bit), the nearest wrong minimum found sits at 1e−2.
pub const FOUND_REL: f64 = 1e-3;

/// What [`multi_start`] did.
#[derive(Clone, Debug, serde::Serialize)]
pub struct MultiStart {
    /// Seed of the key draws.
    pub seed: u64,
    /// Most keys it would draw (`--fit-starts`).
    pub max_starts: usize,
    /// Keys drawn before it stopped.
    pub starts: usize,
    /// Batches of up to [`BATCH`] draws run.
    pub batches: usize,
    /// Draws whose receiver gain could not be designed (no lock, unbounded).
    pub undesignable: usize,
    /// Draws polished (per batch, the `keep` lowest sync errors).
    pub polished: usize,
    /// Whether the sync error fell to [`FOUND_REL`] of the sync RMS.
    pub found: bool,
    /// RMS of the receiver's sync error with the key found.
    pub sync_error: f64,
    /// The key with the lowest sync error found.
    pub params: Params,
    /// Wall-clock seconds the search took.
    pub elapsed_s: f64,
}

/// The best key of one batch of draws: each with a gain designed from
/// itself, the `keep` lowest sync errors polished, the best polished again
/// with larger simplices while that helps. Returns (key, sync error,
/// undesignable, polished).
fn batch_best(
    sync: &[f64],
    dt: f64,
    y0: [f64; 3],
    n: usize,
    draws: &[[f64; 6]],
    keep: usize,
) -> (Params, f64, usize, usize) {
    use rayon::prelude::*;
    let scored: Vec<Option<([f64; 6], Coupling, f64)>> = draws
        .par_iter()
        .map(|v| {
            let p = from_vec6(v);
            let (c, _) = crate::link::design_coupling(&p, dt, crate::link::DESIGN_SIGMA).ok()?;
            Some((*v, c, sync_error(sync, dt, p, c, y0, n)))
        })
        .collect();
    let undesignable = scored.iter().filter(|s| s.is_none()).count();
    let mut ok: Vec<([f64; 6], Coupling, f64)> = scored.into_iter().flatten().collect();
    ok.sort_by(|a, b| a.2.total_cmp(&b.2));
    ok.truncate(keep);
    let pol: Vec<(Params, f64)> = ok
        .par_iter()
        .map(|(v, c, _)| {
            let (p, e) = polish(sync, dt, from_vec6(v), *c, y0, n);
            // Judge every candidate with a gain designed from itself.
            (p, sync_error_designed(sync, dt, p, y0, n).unwrap_or(e))
        })
        .collect();
    let (mut params, mut err) = pol
        .into_iter()
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap_or((from_vec6(&[0.0; 6]), f64::INFINITY));
    for _ in 0..REFINE_ROUNDS {
        if !err.is_finite() {
            break;
        }
        let Ok((c, _)) = crate::link::design_coupling(&params, dt, crate::link::DESIGN_SIGMA)
        else {
            break;
        };
        let (p, _) = polish_scales(sync, dt, params, c, y0, n, &REFINE_SCALES);
        let e = sync_error_designed(sync, dt, p, y0, n).unwrap_or(f64::INFINITY);
        if e >= err {
            break;
        }
        let gain = err / e;
        (params, err) = (p, e);
        if gain < 1.5 {
            break;
        }
    }
    (params, err, undesignable, ok.len())
}

/// Multi-start key search from the sync signal alone: keys drawn uniformly
/// from [`KEY_BOX`] (seeded) in batches of [`BATCH`], each batch reduced to
/// its best key by `batch_best`, until the receiver's sync error falls to
/// [`FOUND_REL`] of the sync RMS over the same samples (the eavesdropper
/// can see that: it is the wire's floor) or `max_starts` keys are drawn.
/// `drawn` is told how many keys are drawn after each batch (for a
/// progress display; the search itself does no I/O).
#[allow(clippy::too_many_arguments)]
pub fn multi_start(
    sync: &[f64],
    dt: f64,
    y0: [f64; 3],
    n: usize,
    max_starts: usize,
    keep: usize,
    seed: u64,
    drawn: &dyn Fn(usize),
) -> MultiStart {
    let t0 = Instant::now();
    let n = n.min(sync.len());
    let half = &sync[n / 2..n];
    let rms = (half.iter().map(|v| v * v).sum::<f64>() / half.len().max(1) as f64).sqrt();
    let mut rng = rand::rngs::Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut ms = MultiStart {
        seed,
        max_starts,
        starts: 0,
        batches: 0,
        undesignable: 0,
        polished: 0,
        found: false,
        sync_error: f64::INFINITY,
        params: from_vec6(&[0.0; 6]),
        elapsed_s: 0.0,
    };
    while ms.starts < max_starts && !ms.found {
        let b = BATCH.min(max_starts - ms.starts);
        let draws: Vec<[f64; 6]> = (0..b)
            .map(|_| std::array::from_fn(|j| rng.random_range(KEY_BOX[j].0..KEY_BOX[j].1)))
            .collect();
        let (p, e, und, pol) = batch_best(sync, dt, y0, n, &draws, keep);
        ms.starts += b;
        ms.batches += 1;
        ms.undesignable += und;
        ms.polished += pol;
        if e < ms.sync_error {
            ms.params = p;
            ms.sync_error = e;
        }
        ms.found = ms.sync_error <= FOUND_REL * rms;
        drawn(ms.starts);
    }
    ms.elapsed_s = t0.elapsed().as_secs_f64();
    ms
}
