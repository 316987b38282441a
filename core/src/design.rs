//! Controller design by modes (section V): the mode matrices A0 and A1 for
//! a gain vector K, their eigenvalues and verdicts, the exact single-gain
//! intervals from Routh–Hurwitz, and root loci of the paper's loops.
//!
//! Modes I/II share A0 (the slave's nonlinearity slope for x >= 0, i.e.
//! `a_pos`), modes III/IV share A1 (`a_neg`); II and IV add a bounded
//! input. A Hurwitz A0 and A1 is the paper's sufficient condition; the
//! conditional Lyapunov exponent ([`crate::lyapunov`]) is the numerical test.

use nalgebra::Matrix3;
use serde::Serialize;

use crate::params::Params;
use crate::system::Gains;

/// A complex number as `[re, im]` (serialises plainly).
pub type C64 = [f64; 2];

pub use crate::params::Mode;

/// The stability of one mode's closed-loop matrix.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Verdict {
    /// Every eigenvalue's real part below -[`MARGINAL_TOL`].
    Hurwitz,
    /// The largest real part within [`MARGINAL_TOL`] of zero.
    Marginal,
    /// An eigenvalue with a real part above [`MARGINAL_TOL`].
    Unstable,
}

/// The closed-loop mode matrix `[[0,1,0],[0,0,1],[slope+alpha, b+beta, c+gamma]]`.
pub fn mode_matrix(p: &Params, k: &Gains, mode: Mode) -> Matrix3<f64> {
    let (mut a, _) = p.mode_system(mode);
    a[(2, 0)] += k.alpha;
    a[(2, 1)] += k.beta;
    a[(2, 2)] += k.gamma;
    a
}

/// `det(sI - A) = s^3 + p2 s^2 + p1 s + p0`, returned as `[p2, p1, p0]`.
pub fn char_poly(p: &Params, k: &Gains, mode: Mode) -> [f64; 3] {
    // `+ 0.0` turns a negative zero into zero, for printing.
    [
        -(p.c + k.gamma) + 0.0,
        -(p.b + k.beta) + 0.0,
        -(mode.slope(p) + k.alpha) + 0.0,
    ]
}

/// Roots of the monic cubic `s^3 + p2 s^2 + p1 s + p0`, sorted by real part
/// (largest first). Eigenvalues of the companion matrix, polished by Newton.
pub fn cubic_roots(c: [f64; 3]) -> [C64; 3] {
    let m = Matrix3::new(0.0, 1.0, 0.0, 0.0, 0.0, 1.0, -c[2], -c[1], -c[0]);
    let ev = m.complex_eigenvalues();
    let mut r: Vec<nalgebra::Complex<f64>> = ev.iter().copied().collect();
    for z in r.iter_mut() {
        for _ in 0..3 {
            let pz = ((*z + c[0]) * *z + c[1]) * *z + c[2];
            let dz = (*z * 3.0 + c[0] * 2.0) * *z + c[1];
            if dz.norm() > 1e-300 {
                let step = pz / dz;
                if step.norm().is_finite() {
                    *z -= step;
                }
            }
        }
    }
    r.sort_by(|a, b| b.re.total_cmp(&a.re).then(b.im.total_cmp(&a.im)));
    [[r[0].re, r[0].im], [r[1].re, r[1].im], [r[2].re, r[2].im]]
}

/// Eigenvalues and verdict of one mode.
#[derive(Clone, Debug, Serialize)]
pub struct ModeReport {
    /// The mode.
    pub mode: Mode,
    /// The closed-loop mode matrix, by rows ([`mode_matrix`]).
    pub matrix: [[f64; 3]; 3],
    /// Its characteristic polynomial as `[p2, p1, p0]` ([`char_poly`]).
    pub char_poly: [f64; 3],
    /// Its eigenvalues, largest real part first.
    pub eigenvalues: [C64; 3],
    /// Largest real part (negative = stable margin).
    pub max_real: f64,
    /// Hurwitz, marginal or unstable, from `max_real`.
    pub verdict: Verdict,
}

/// Real parts within this of zero count as on the imaginary axis.
pub const MARGINAL_TOL: f64 = 1e-9;

/// The closed-loop matrix of `mode` with gains `k`, its eigenvalues and
/// verdict.
pub fn mode_report(p: &Params, k: &Gains, mode: Mode) -> ModeReport {
    let a = mode_matrix(p, k, mode);
    let cp = char_poly(p, k, mode);
    let eigenvalues = cubic_roots(cp);
    let max_real = eigenvalues[0][0];
    let verdict = if max_real < -MARGINAL_TOL {
        Verdict::Hurwitz
    } else if max_real <= MARGINAL_TOL {
        Verdict::Marginal
    } else {
        Verdict::Unstable
    };
    let mut matrix = [[0.0; 3]; 3];
    for (i, row) in matrix.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = a[(i, j)];
        }
    }
    ModeReport {
        mode,
        matrix,
        char_poly: cp,
        eigenvalues,
        max_real: if max_real.abs() <= MARGINAL_TOL {
            0.0
        } else {
            max_real
        },
        verdict,
    }
}

/// A single controller gain.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Gain {
    /// The gain on e1.
    Alpha,
    /// The gain on e2.
    Beta,
    /// The gain on e3.
    Gamma,
}

impl Gain {
    /// The three gains, alpha first.
    pub const ALL: [Gain; 3] = [Gain::Alpha, Gain::Beta, Gain::Gamma];
    /// `alpha`, `beta` or `gamma`.
    pub fn name(&self) -> &'static str {
        match self {
            Gain::Alpha => "alpha",
            Gain::Beta => "beta",
            Gain::Gamma => "gamma",
        }
    }
    /// The gain of a name (`alpha`, `beta`, `gamma`), its initial (`a`, `b`,
    /// `g`) or the error it multiplies (`e1`, `e2`, `e3`).
    pub fn parse(s: &str) -> Option<Gain> {
        match s {
            "alpha" | "a" | "e1" => Some(Gain::Alpha),
            "beta" | "b" | "e2" => Some(Gain::Beta),
            "gamma" | "g" | "e3" => Some(Gain::Gamma),
            _ => None,
        }
    }
    /// Gains with this one at `v` and the others zero.
    pub fn gains(&self, v: f64) -> Gains {
        let mut g = Gains::default();
        match self {
            Gain::Alpha => g.alpha = v,
            Gain::Beta => g.beta = v,
            Gain::Gamma => g.gamma = v,
        }
        g
    }
}

/// An open interval `(lo, hi)` of a gain; infinite ends allowed. `None`
/// bounds in JSON mean unbounded.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Interval {
    /// Lower end (excluded); `-inf` when unbounded.
    #[serde(serialize_with = "ser_bound")]
    pub lo: f64,
    /// Upper end (excluded); `+inf` when unbounded.
    #[serde(serialize_with = "ser_bound")]
    pub hi: f64,
}

fn ser_bound<S: serde::Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
    if v.is_finite() {
        s.serialize_some(v)
    } else {
        s.serialize_none()
    }
}

impl Interval {
    /// The whole real line.
    pub const ALL: Interval = Interval {
        lo: f64::NEG_INFINITY,
        hi: f64::INFINITY,
    };
    /// Whether no gain lies in it (`lo >= hi`).
    pub fn is_empty(&self) -> bool {
        self.lo >= self.hi
    }
    /// The gains in both intervals.
    pub fn intersect(&self, o: &Interval) -> Interval {
        Interval {
            lo: self.lo.max(o.lo),
            hi: self.hi.min(o.hi),
        }
    }
    /// Whether `x` lies strictly inside.
    pub fn contains(&self, x: f64) -> bool {
        x > self.lo && x < self.hi
    }
}

impl std::fmt::Display for Interval {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.is_empty() {
            return write!(f, "empty");
        }
        let b = |v: f64| {
            if v == f64::NEG_INFINITY {
                "-inf".to_string()
            } else if v == f64::INFINITY {
                "+inf".to_string()
            } else {
                format!("{:.6}", v + 0.0)
            }
        };
        write!(f, "({}, {})", b(self.lo), b(self.hi))
    }
}

/// The Hurwitz interval of one gain (others zero) for one mode, with the
/// Routh conditions that bound it.
#[derive(Clone, Debug, Serialize)]
pub struct GainInterval {
    /// The gain.
    pub gain: Gain,
    /// The mode.
    pub mode: Mode,
    /// The gains (the others zero) that make the mode's matrix Hurwitz.
    pub interval: Interval,
    /// Human-readable Routh conditions, in terms of the gain.
    pub conditions: Vec<String>,
    /// Why the interval is empty, when it is.
    pub empty_because: Option<String>,
}

/// Routh–Hurwitz for the monic cubic: p2 > 0, p1 > 0, p0 > 0, p2 p1 > p0.
/// With one gain g acting, each condition is affine in g: `k0 + k1 g > 0`.
pub fn gain_interval(p: &Params, gain: Gain, mode: Mode) -> GainInterval {
    let cp0 = char_poly(p, &Gains::default(), mode);
    // d(coefficient)/dg: exactly one coefficient moves, with slope -1.
    let idx = match gain {
        Gain::Gamma => 0,
        Gain::Beta => 1,
        Gain::Alpha => 2,
    };
    let coef = |i: usize| -> (f64, f64) { (cp0[i], if i == idx { -1.0 } else { 0.0 }) };
    let (p2, p1, p0) = (coef(0), coef(1), coef(2));
    // p2 p1 - p0: product of two affine terms, at most one of them moving.
    let prod = (p2.0 * p1.0 - p0.0, p2.0 * p1.1 + p2.1 * p1.0 - p0.1);
    debug_assert!(p2.1 * p1.1 == 0.0);
    let conds = [("p2", p2), ("p1", p1), ("p0", p0), ("p2*p1 - p0", prod)];
    let g = gain.name();
    let mut iv = Interval::ALL;
    let mut conditions = Vec::new();
    let mut empty_because = None;
    for (name, (k0, k1)) in conds {
        if k1 == 0.0 {
            if k0 <= 0.0 && empty_because.is_none() {
                let what = if k0 == 0.0 {
                    "an eigenvalue (or a pair) sits on the imaginary axis whatever the gain: marginal at best"
                } else {
                    "a root is in the right half-plane whatever the gain"
                };
                empty_because = Some(format!(
                    "{name} = {k0:.6} does not depend on {g}, and Routh needs it > 0: {what}"
                ));
                iv = Interval { lo: 0.0, hi: 0.0 };
            }
            conditions.push(format!("{name} = {k0:.6} > 0"));
        } else {
            let root = -k0 / k1 + 0.0;
            if k1 > 0.0 {
                iv = iv.intersect(&Interval {
                    lo: root,
                    hi: f64::INFINITY,
                });
                conditions.push(format!("{name}: {g} > {root:.6}"));
            } else {
                iv = iv.intersect(&Interval {
                    lo: f64::NEG_INFINITY,
                    hi: root,
                });
                conditions.push(format!("{name}: {g} < {root:.6}"));
            }
        }
    }
    if iv.is_empty() && empty_because.is_none() {
        empty_because = Some(format!(
            "the Routh conditions on {g} contradict each other ({})",
            conditions.join("; ")
        ));
    }
    GainInterval {
        gain,
        mode,
        interval: iv,
        conditions,
        empty_because,
    }
}

/// A0 and A1 intervals of one gain and their intersection.
#[derive(Clone, Debug, Serialize)]
pub struct GainDesign {
    /// The gain.
    pub gain: Gain,
    /// The interval for A0.
    pub a0: GainInterval,
    /// The interval for A1.
    pub a1: GainInterval,
    /// The gains that make both modes Hurwitz: the paper's sufficient
    /// condition for synchronisation.
    pub both: Interval,
    /// Why `both` is empty, when it is.
    pub empty_because: Option<String>,
}

/// The Hurwitz intervals of `gain` (the others zero) for A0 and A1, and
/// their intersection.
pub fn gain_design(p: &Params, gain: Gain) -> GainDesign {
    let a0 = gain_interval(p, gain, Mode::A0);
    let a1 = gain_interval(p, gain, Mode::A1);
    let both = a0.interval.intersect(&a1.interval);
    let empty_because = if both.is_empty() {
        Some(match (&a0.empty_because, &a1.empty_because) {
            (Some(w), _) => format!("A0: {w}"),
            (None, Some(w)) => format!("A1: {w}"),
            (None, None) => format!(
                "A0 needs {} in {} but A1 needs it in {}: they do not overlap",
                gain.name(),
                a0.interval,
                a1.interval
            ),
        })
    } else {
        None
    };
    GainDesign {
        gain,
        a0,
        a1,
        both,
        empty_because,
    }
}

/// One point of a root locus.
#[derive(Clone, Debug, Serialize)]
pub struct LocusPoint {
    /// The loop gain K = -(base + g) of the paper's block diagrams
    /// (K = 1 - beta for the beta loop with b = -1).
    pub k: f64,
    /// The controller gain this K corresponds to.
    pub gain_value: f64,
    /// The closed-loop poles at this K, largest real part first.
    pub roots: [C64; 3],
}

/// Root locus of `D(s) + K N(s)` for one gain and mode: N(s) = 1, s or s^2
/// for alpha, beta or gamma. For the beta loop this is the paper's figure:
/// A0: s (s^2 + 0.66 s + K), A1: s^3 + 0.66 s^2 + K s + 5.8.
pub fn root_locus(p: &Params, gain: Gain, mode: Mode, ks: &[f64]) -> Vec<LocusPoint> {
    let base = char_poly(p, &Gains::default(), mode);
    let idx = match gain {
        Gain::Gamma => 0,
        Gain::Beta => 1,
        Gain::Alpha => 2,
    };
    // In the coefficient idx, the closed loop has base[idx] - g; the loop
    // gain K is that whole coefficient, so g = base[idx] - K.
    ks.iter()
        .map(|&k| {
            let mut c = base;
            c[idx] = k;
            LocusPoint {
                k,
                gain_value: base[idx] - k,
                roots: cubic_roots(c),
            }
        })
        .collect()
}

/// The loop gain K at which a root of the locus crosses the imaginary axis
/// (the Routh boundary), for the beta loop of A1: K* = p0 / p2.
pub fn beta_loop_crossing(p: &Params, mode: Mode) -> Option<f64> {
    let c = char_poly(p, &Gains::default(), mode);
    if c[0] > 0.0 && c[2] > 0.0 {
        Some(c[2] / c[0])
    } else {
        None
    }
}

/// Default K grid for a locus: 0 to `k_max`, denser near 0.
pub fn locus_grid(k_max: f64, n: usize) -> Vec<f64> {
    (0..n)
        .map(|i| {
            let t = i as f64 / (n - 1) as f64;
            k_max * t * t
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    #[test]
    fn eigenvalues_match_closed_form_for_a0() {
        // A0 with beta: s (s^2 + 0.66 s + 1 - beta): 0 and -0.33 ± i sqrt(K - 0.33^2).
        let p = Params::PAPER;
        let r = mode_report(&p, &Gains::beta(-10.0), Mode::A0);
        let k = 11.0_f64;
        let w = (k - 0.33 * 0.33).sqrt();
        assert_eq!(r.verdict, Verdict::Marginal);
        assert_eq!(r.max_real, 0.0);
        assert!(close(r.eigenvalues[0][0], 0.0, 1e-12));
        assert!(close(r.eigenvalues[1][0], -0.33, 1e-12));
        assert!(close(r.eigenvalues[1][1].abs(), w, 1e-12));
        assert!(close(r.eigenvalues[2][1].abs(), w, 1e-12));
    }

    #[test]
    fn eigenvalues_satisfy_their_polynomial_for_a1() {
        let p = Params::PAPER;
        for beta in [-20.0, -10.0, -7.0, 0.0] {
            let r = mode_report(&p, &Gains::beta(beta), Mode::A1);
            let c = r.char_poly;
            // Vieta: sum = -p2, product = -p0.
            let s: f64 = r.eigenvalues.iter().map(|z| z[0]).sum();
            assert!(close(s, -c[0], 1e-10));
            let z: Vec<nalgebra::Complex<f64>> = r
                .eigenvalues
                .iter()
                .map(|z| nalgebra::Complex::new(z[0], z[1]))
                .collect();
            let prod = z[0] * z[1] * z[2];
            assert!(close(prod.re, -c[2], 1e-9) && close(prod.im, 0.0, 1e-9));
        }
        let stable = mode_report(&p, &Gains::beta(-10.0), Mode::A1);
        assert_eq!(stable.verdict, Verdict::Hurwitz);
        let unstable = mode_report(&p, &Gains::beta(-7.0), Mode::A1);
        assert_eq!(unstable.verdict, Verdict::Unstable);
    }

    #[test]
    fn beta_interval_matches_hand_routh() {
        // A1: s^3 + 0.66 s^2 + (1-beta) s + 5.8: Routh needs 0.66 (1-beta) > 5.8,
        // beta < 1 - 5.8/0.66 = -7.787878...; A0 has p0 = 0: empty (marginal).
        let p = Params::PAPER;
        let d = gain_design(&p, Gain::Beta);
        assert!(close(d.a1.interval.hi, 1.0 - 5.8 / 0.66, 1e-12));
        assert_eq!(d.a1.interval.lo, f64::NEG_INFINITY);
        assert!(d.a0.interval.is_empty());
        assert!(
            d.a0.empty_because
                .as_ref()
                .unwrap()
                .contains("imaginary axis")
        );
        assert!(d.both.is_empty());
        // With a_pos != 0 (Linz-Sprott), A0 gets a real Routh condition.
        let ls = gain_design(&Params::LINZ_SPROTT, Gain::Beta);
        // A0: s^3 + 0.6 s^2 + (1-beta) s - 1: p0 = -1 < 0 -> empty (unstable root).
        assert!(ls.a0.interval.is_empty());
        assert!(ls.a0.empty_because.unwrap().contains("right half-plane"));
    }

    #[test]
    fn alpha_and_gamma_intervals_match_hand_routh() {
        let p = Params::PAPER;
        // alpha: p0 = -(slope + alpha) > 0, p2 p1 = 0.66 > p0.
        // A0: alpha in (-0.66, 0); A1: alpha in (5.8 - 0.66, 5.8) = (5.14, 5.8). Disjoint.
        let d = gain_design(&p, Gain::Alpha);
        assert!(close(d.a0.interval.lo, -0.66, 1e-12) && close(d.a0.interval.hi, 0.0, 1e-12));
        assert!(close(d.a1.interval.lo, 5.14, 1e-12) && close(d.a1.interval.hi, 5.8, 1e-12));
        assert!(d.both.is_empty());
        assert!(d.empty_because.unwrap().contains("do not overlap"));
        // gamma: A1 needs (0.66 - gamma) * 1 > 5.8: gamma < -5.14; A0 marginal.
        let g = gain_design(&p, Gain::Gamma);
        assert!(close(g.a1.interval.hi, 0.66 - 5.8, 1e-12));
        assert!(g.a0.interval.is_empty());
    }

    #[test]
    fn intervals_agree_with_eigenvalues() {
        // Inside the interval: Hurwitz; just outside: not.
        let p = Params::PAPER;
        for gain in Gain::ALL {
            let d = gain_interval(&p, gain, Mode::A1);
            if d.interval.is_empty() {
                continue;
            }
            for edge in [d.interval.lo, d.interval.hi] {
                if !edge.is_finite() {
                    continue;
                }
                let inward = if edge == d.interval.lo { 1e-6 } else { -1e-6 };
                let inside = mode_report(&p, &gain.gains(edge + inward), Mode::A1);
                let outside = mode_report(&p, &gain.gains(edge - inward), Mode::A1);
                assert_eq!(inside.verdict, Verdict::Hurwitz, "{gain:?} at {edge}");
                assert_ne!(outside.verdict, Verdict::Hurwitz, "{gain:?} at {edge}");
            }
        }
    }

    #[test]
    fn root_locus_of_a1_crosses_at_the_routh_gain() {
        let p = Params::PAPER;
        let kstar = beta_loop_crossing(&p, Mode::A1).unwrap();
        assert!(close(kstar, 5.8 / 0.66, 1e-12));
        let pts = root_locus(&p, Gain::Beta, Mode::A1, &[kstar - 0.01, kstar + 0.01]);
        assert!(pts[0].roots[0][0] > 0.0);
        assert!(pts[1].roots[0][0] < 0.0);
        assert!(close(pts[1].gain_value, 1.0 - (kstar + 0.01), 1e-12));
    }
}
