//! Synchronisation windows: every interval of a coupling gain where the
//! conditional exponent is negative, with its ends refined on the
//! exponent itself (bisection), and the threshold beyond which it stays
//! negative over the scanned range.
//!
//! The curve of the largest conditional exponent against a gain need not
//! be monotone (at the paper's values it is positive from 0 to about
//! −1.28, negative after; other keys have several windows), so a first
//! zero crossing on a grid is no threshold: it depends on the grid and
//! misses later positive stretches.

use serde::Serialize;

/// The windows of one exponent curve.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Windows {
    /// `[from, to]` of each interval where the exponent is below
    /// `-margin`, in the scan's order (`from` is the end nearer the first
    /// grid point).
    pub windows: Vec<[f64; 2]>,
    /// The gain beyond which (in the scan's direction) the exponent stays
    /// below `-margin` up to the scan's end: the `from` of the last window
    /// when that window reaches the last grid point.
    pub threshold: Option<f64>,
}

/// Windows of the exponent `f` on a grid of gains (in scan order) whose
/// values `grid` already holds, each end refined by bisection on `f` to
/// `tol` in the gain. A gain counts as synchronising when its exponent is
/// below `-margin` (the estimator's resolution: an exponent within
/// `margin` of 0 is not evidence of either). A non-finite exponent counts
/// as not synchronising.
pub fn sync_windows<E>(
    grid: &[(f64, f64)],
    margin: f64,
    tol: f64,
    mut f: impl FnMut(f64) -> Result<f64, E>,
) -> Result<Windows, E> {
    let neg = |v: f64| v.is_finite() && v < -margin;
    let mut out = Windows::default();
    let n = grid.len();
    let mut i = 0;
    while i < n {
        if !neg(grid[i].1) {
            i += 1;
            continue;
        }
        let mut j = i;
        while j + 1 < n && neg(grid[j + 1].1) {
            j += 1;
        }
        let from = if i == 0 {
            grid[0].0
        } else {
            edge(grid[i - 1].0, grid[i].0, tol, &mut f, &neg)?
        };
        let to = if j + 1 == n {
            grid[j].0
        } else {
            edge(grid[j + 1].0, grid[j].0, tol, &mut f, &neg)?
        };
        out.windows.push([from, to]);
        if j + 1 == n {
            out.threshold = Some(from);
        }
        i = j + 1;
    }
    Ok(out)
}

/// Bisection between `out` (not synchronising) and `inside`
/// (synchronising) until they are `tol` apart; the point on the inside.
fn edge<E>(
    mut out: f64,
    mut inside: f64,
    tol: f64,
    f: &mut impl FnMut(f64) -> Result<f64, E>,
    neg: &impl Fn(f64) -> bool,
) -> Result<f64, E> {
    for _ in 0..60 {
        if (inside - out).abs() <= tol {
            break;
        }
        let mid = 0.5 * (out + inside);
        if neg(f(mid)?) {
            inside = mid;
        } else {
            out = mid;
        }
    }
    Ok(inside)
}

/// The median and quartiles (linear interpolation) of finite values;
/// `None` when there are none.
pub fn quartiles(values: &[f64]) -> Option<[f64; 3]> {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let q = |p: f64| {
        let pos = p * (v.len() - 1) as f64;
        let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
        v[lo] + (v[hi] - v[lo]) * (pos - lo as f64)
    };
    Some([q(0.25), q(0.5), q(0.75)])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(f: impl Fn(f64) -> f64, from: f64, to: f64, n: usize) -> Vec<(f64, f64)> {
        (0..n)
            .map(|i| {
                let g = from + (to - from) * i as f64 / (n - 1) as f64;
                (g, f(g))
            })
            .collect()
    }

    /// Two windows, the second reaching the scan's end: both ends of the
    /// first refined, the threshold is the second's start, on any grid.
    #[test]
    fn windows_and_threshold_do_not_depend_on_the_grid() {
        // Negative on (-2.3, -3.1) and beyond -5.2.
        let f = |g: f64| -> f64 {
            if (-3.1..-2.3).contains(&g) || g < -5.2 {
                -0.05
            } else {
                0.05
            }
        };
        for n in [41, 401] {
            let w =
                sync_windows(&grid(f, 0.0, -20.0, n), 1e-3, 1e-6, |g| Ok::<_, ()>(f(g))).unwrap();
            assert_eq!(w.windows.len(), 2, "{n}: {w:?}");
            assert!((w.windows[0][0] + 2.3).abs() < 1e-5, "{n}: {w:?}");
            assert!((w.windows[0][1] + 3.1).abs() < 1e-5, "{n}: {w:?}");
            assert!((w.threshold.unwrap() + 5.2).abs() < 1e-5, "{n}: {w:?}");
            assert_eq!(w.windows[1][1], -20.0);
        }
    }

    /// A curve positive at the end has windows but no threshold; values
    /// within the margin of zero are not windows.
    #[test]
    fn no_threshold_when_the_end_does_not_lock() {
        let f = |g: f64| {
            if (-3.0..-1.0).contains(&g) {
                -0.05
            } else {
                0.0005
            }
        };
        let w = sync_windows(&grid(f, 0.0, -10.0, 21), 1e-3, 1e-6, |g| Ok::<_, ()>(f(g))).unwrap();
        assert_eq!(w.windows.len(), 1);
        assert_eq!(w.threshold, None);
        let flat = |_g: f64| -0.0005;
        let w = sync_windows(&grid(flat, 0.0, -10.0, 21), 1e-3, 1e-6, |g| {
            Ok::<_, ()>(flat(g))
        })
        .unwrap();
        assert!(w.windows.is_empty() && w.threshold.is_none(), "{w:?}");
    }

    #[test]
    fn quartiles_interpolate() {
        assert_eq!(quartiles(&[4.0, 1.0, 3.0, 2.0, 5.0]), Some([2.0, 3.0, 4.0]));
        assert_eq!(quartiles(&[f64::NAN]), None);
    }
}
