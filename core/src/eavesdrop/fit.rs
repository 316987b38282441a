//! The key from the sync signal alone: least squares on x2's derivatives,
//! with the integration constant found by where f must switch (x1 = 0).

use crate::error::CoreError;
use crate::params::Params;

use super::dsp::{differentiate, integrate};

fn fit_failed(why: &str) -> CoreError {
    CoreError::OutOfRange {
        what: "parameter fit".into(),
        value: f64::NAN,
        why: why.into(),
    }
}

/// Parameters fitted to a sync signal.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct Fit {
    /// The fitted parameters.
    pub params: Params,
    /// The integration constant: x1 = ∫x2 dt + offset.
    pub offset: f64,
    /// RMS of the fit's residual (in x3 units per segment).
    pub rms_residual: f64,
    /// Segments in the least squares.
    pub segments: usize,
}

/// The public signals prepared for the fit: x1 without its constant,
/// x2, and x3 = dx2/dt.
struct FitData {
    h: f64,
    i: Vec<f64>,
    x2: Vec<f64>,
    x3: Vec<f64>,
}

/// Cubic Hermite on one step: values p0, p1, slopes m0, m1 (per step).
#[derive(Clone, Copy)]
struct Hermite {
    k: [f64; 4],
}

impl Hermite {
    fn new(p0: f64, p1: f64, m0: f64, m1: f64) -> Hermite {
        Hermite {
            k: [
                p0,
                m0,
                -3.0 * p0 - 2.0 * m0 + 3.0 * p1 - m1,
                2.0 * p0 + m0 - 2.0 * p1 + m1,
            ],
        }
    }
    fn at(&self, s: f64) -> f64 {
        let k = &self.k;
        k[0] + s * (k[1] + s * (k[2] + s * k[3]))
    }
    /// ∫_0^s in step units.
    fn integral(&self, s: f64) -> f64 {
        let k = &self.k;
        s * (k[0] + s * (k[1] / 2.0 + s * (k[2] / 3.0 + s * k[3] / 4.0)))
    }
    /// A root in (0, 1) when the end values differ in sign (bisection).
    fn root(&self) -> f64 {
        let (mut lo, mut hi) = (0.0, 1.0);
        let neg_lo = self.at(0.0) < 0.0;
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if (self.at(mid) < 0.0) == neg_lo {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        0.5 * (lo + hi)
    }
}

/// One segment's regressors `[∫x1 (x1<0), t (x1<0), ∫x1 (x1≥0), t (x1≥0),
/// Δx1, Δx2]` and target `Δx3`, from `x3' = f(x1) + b x2 + c x3` integrated
/// between two samples whose difference stencils do not straddle a switch.
fn segment(d: &FitData, offset: f64, p: usize, q: usize) -> ([f64; 6], f64) {
    let h = d.h;
    let mut a = [0.0; 6];
    for n in p..q {
        let herm = Hermite::new(
            d.i[n] + offset,
            d.i[n + 1] + offset,
            h * d.x2[n],
            h * d.x2[n + 1],
        );
        let (v0, v1) = (herm.at(0.0), herm.at(1.0));
        if (v0 < 0.0) == (v1 < 0.0) {
            let (ix, side) = (h * herm.integral(1.0), if v0 < 0.0 { 0 } else { 2 });
            a[side] += ix;
            a[side + 1] += h;
        } else {
            let s = herm.root();
            let first = h * herm.integral(s);
            let second = h * (herm.integral(1.0) - herm.integral(s));
            let (s0, s1) = if v0 < 0.0 { (0, 2) } else { (2, 0) };
            a[s0] += first;
            a[s0 + 1] += h * s;
            a[s1] += second;
            a[s1 + 1] += h * (1.0 - s);
        }
    }
    a[4] = d.i[q] - d.i[p];
    a[5] = d.x2[q] - d.x2[p];
    (a, d.x3[q] - d.x3[p])
}

/// Sample indices whose five-point stencil sees x1 = i + offset on one side.
fn clean_points(d: &FitData, offset: f64) -> Vec<usize> {
    let n = d.i.len();
    let neg: Vec<bool> = d.i.iter().map(|v| v + offset < 0.0).collect();
    (3..n.saturating_sub(3))
        .filter(|&k| (k - 2..=k + 2).all(|j| neg[j] == neg[k]))
        .collect()
}

/// `m θ = v` (6×6) by nalgebra's LU with partial pivoting; `None` if singular.
fn solve6(m: [[f64; 6]; 6], v: [f64; 6]) -> Option<[f64; 6]> {
    let a = nalgebra::Matrix6::from_fn(|r, c| m[r][c]);
    let x = a.lu().solve(&nalgebra::Vector6::from_column_slice(&v))?;
    x.iter()
        .all(|e| e.is_finite())
        .then(|| std::array::from_fn(|k| x[k]))
}

/// Least squares for one offset: (θ, mean squared residual, segments).
fn fit_at(d: &FitData, offset: f64) -> Option<([f64; 6], f64, usize)> {
    let pts = clean_points(d, offset);
    let segs: Vec<([f64; 6], f64)> = pts
        .windows(2)
        .filter(|w| w[1] - w[0] <= 16)
        .map(|w| segment(d, offset, w[0], w[1]))
        .collect();
    // Both sides of the switch must be seen.
    let (neg_t, pos_t) = segs
        .iter()
        .fold((0.0, 0.0), |(a, b), (r, _)| (a + r[1], b + r[3]));
    if segs.len() < 32 || neg_t < 20.0 * d.h || pos_t < 20.0 * d.h {
        return None;
    }
    // Scale columns so the normal equations are well conditioned.
    let mut scale = [0.0f64; 6];
    for (r, _) in &segs {
        for j in 0..6 {
            scale[j] = scale[j].max(r[j].abs());
        }
    }
    if scale.contains(&0.0) {
        return None;
    }
    let mut m = [[0.0; 6]; 6];
    let mut v = [0.0; 6];
    for (r, y) in &segs {
        let z: [f64; 6] = std::array::from_fn(|j| r[j] / scale[j]);
        for a in 0..6 {
            for b in 0..6 {
                m[a][b] += z[a] * z[b];
            }
            v[a] += z[a] * y;
        }
    }
    let th = solve6(m, v)?;
    let th: [f64; 6] = std::array::from_fn(|j| th[j] / scale[j]);
    let ss: f64 = segs
        .iter()
        .map(|(r, y)| {
            let e = y - (0..6).map(|j| r[j] * th[j]).sum::<f64>();
            e * e
        })
        .sum();
    Some((th, ss / segs.len() as f64, segs.len()))
}

/// Fits `(a_neg, u_neg, a_pos, u_pos, b, c)` to a sync signal `x2` sampled
/// every `h` time units, using at most `max_samples` samples.
///
/// x3 = dx2/dt (five-point), x1 = ∫x2 dt + C with C unknown. For each C
/// the equation `x3' = f(x1) + b x2 + c x3`, integrated between samples
/// whose difference stencils do not straddle a switch (the integral of f
/// across a switch taken on a cubic Hermite through x1 and x2), is linear
/// in the six parameters. A wrong C puts the switch in the wrong place and
/// leaves a large residual: a grid over C, then a golden-section search.
pub fn fit_params(x2: &[f64], h: f64, max_samples: usize) -> Result<Fit, CoreError> {
    let x2 = &x2[..x2.len().min(max_samples)];
    if x2.len() < 256 {
        return Err(CoreError::OutOfRange {
            what: "sync samples for the fit".into(),
            value: x2.len() as f64,
            why: "at least 256 are needed to fit the oscillator".into(),
        });
    }
    let d = FitData {
        h,
        i: integrate(x2, h),
        x2: x2.to_vec(),
        x3: differentiate(x2, h),
    };
    let lo_i = d.i.iter().copied().fold(f64::INFINITY, f64::min);
    let hi_i = d.i.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    // The switch x1 = 0 must lie inside x1's range: C in (−max I, −min I).
    let (c_lo, c_hi) = (-hi_i, -lo_i);
    let cost = |c: f64| fit_at(&d, c).map(|r| r.1).unwrap_or(f64::INFINITY);
    const GRID: usize = 120;
    let grid: Vec<f64> = (1..GRID)
        .map(|k| c_lo + (c_hi - c_lo) * k as f64 / GRID as f64)
        .collect();
    let costs: Vec<f64> = grid.iter().map(|&c| cost(c)).collect();
    let best = (0..costs.len())
        .min_by(|&a, &b| costs[a].total_cmp(&costs[b]))
        .filter(|&k| costs[k].is_finite())
        .ok_or_else(|| {
            fit_failed(
                "no integration constant gave a usable fit (is this a jerk oscillator's x2?)",
            )
        })?;
    let step = (c_hi - c_lo) / GRID as f64;
    let (mut a, mut b) = (grid[best] - step, grid[best] + step);
    let g = (5f64.sqrt() - 1.0) / 2.0;
    let (mut x, mut y) = (b - g * (b - a), a + g * (b - a));
    let (mut fx, mut fy) = (cost(x), cost(y));
    for _ in 0..60 {
        if fx < fy {
            b = y;
            y = x;
            fy = fx;
            x = b - g * (b - a);
            fx = cost(x);
        } else {
            a = x;
            x = y;
            fx = fy;
            y = a + g * (b - a);
            fy = cost(y);
        }
    }
    let offset = if fx < fy { x } else { y };
    let (th, ms, segments) =
        fit_at(&d, offset).ok_or_else(|| fit_failed("the refined fit failed"))?;
    Ok(Fit {
        params: Params {
            a_neg: th[0],
            u_neg: th[1],
            a_pos: th[2],
            u_pos: th[3],
            b: th[4],
            c: th[5],
        },
        offset,
        rms_residual: ms.sqrt(),
        segments,
    })
}
