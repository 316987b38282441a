//! The RK4 map both ends step: one sample as RK4 substeps, with the
//! switching surface located inside any substep whose stages straddle it.

use crate::params::{Mode, Params};

/// Longest RK4 substep of the link maps (time units): a sample of `dt`
/// is cut into `ceil(dt / MAX_SUBSTEP)` substeps, so the map follows the
/// oscillator whatever the carrier and sample rate.
pub const MAX_SUBSTEP: f64 = 0.25;

/// RK4 for the jerk oscillator at a fixed step, precomputed per mode.
///
/// Inside one affine mode `x' = A x + d + e3 u`, one classical RK4 step is
/// exactly `x <- T(hA) x + h S(hA) (d + e3 u)` with
/// `T(Z) = I + Z + Z^2/2 + Z^3/6 + Z^4/24` and `S(Z) = I + Z/2 + Z^2/6 + Z^3/24`.
/// When all four RK4 stages of a step lie on the same side of x1 = 0 (the
/// stage positions of x1 are cheap to compute), the step is that
/// matrix-vector product; otherwise it falls back to the generic
/// [`crate::stepper::rk4_step`]. Both are the same RK4 map; transmitter and receiver use
/// this one type, so their arithmetic is identical.
#[derive(Clone, Debug)]
pub struct Propagator {
    p: Params,
    /// RK4 substep (time units) and substeps per sample.
    h: f64,
    n: u32,
    /// [neg, pos] mode: T(hA), h S(hA) d, h S(hA) e3.
    t: [[[f64; 3]; 3]; 2],
    c: [[f64; 3]; 2],
    r: [[f64; 3]; 2],
    /// The whole sample in one mode: T^n, and (sum of T^j) applied to the
    /// offset and to the input direction.
    tt: [[[f64; 3]; 3]; 2],
    cc: [[f64; 3]; 2],
    rr: [[f64; 3]; 2],
}

impl Propagator {
    /// One sample of `dt` time units, as `ceil(dt / MAX_SUBSTEP)` RK4 substeps.
    pub fn new(p: Params, dt: f64) -> Propagator {
        use nalgebra::{Matrix3, Vector3};
        let n = ((dt / MAX_SUBSTEP).ceil() as u32).max(1);
        let h = dt / n as f64;
        let mut t = [[[0.0; 3]; 3]; 2];
        let mut c = [[0.0; 3]; 2];
        let mut r = [[0.0; 3]; 2];
        for mode in [Mode::A1, Mode::A0] {
            let m = mode.bit();
            let (a, d) = p.mode_system(mode);
            let off = d[2];
            let z = a * h;
            let i = Matrix3::identity();
            let z2 = z * z;
            let z3 = z2 * z;
            let z4 = z3 * z;
            let tm = i + z + z2 / 2.0 + z3 / 6.0 + z4 / 24.0;
            let sm = (i + z / 2.0 + z2 / 6.0 + z3 / 24.0) * h;
            let cm = sm * Vector3::new(0.0, 0.0, off);
            let rm = sm * Vector3::new(0.0, 0.0, 1.0);
            for a in 0..3 {
                for b in 0..3 {
                    t[m][a][b] = tm[(a, b)];
                }
                c[m][a] = cm[a];
                r[m][a] = rm[a];
            }
        }
        let (mut tt, mut cc, mut rr) = ([[[0.0; 3]; 3]; 2], [[0.0; 3]; 2], [[0.0; 3]; 2]);
        for m in 0..2 {
            let tm = Matrix3::from_fn(|i, j| t[m][i][j]);
            let mut pow = Matrix3::identity();
            let mut sum = Matrix3::zeros();
            for _ in 0..n {
                sum += pow;
                pow = tm * pow;
            }
            let cv = sum * Vector3::new(c[m][0], c[m][1], c[m][2]);
            let rv = sum * Vector3::new(r[m][0], r[m][1], r[m][2]);
            for a in 0..3 {
                for b in 0..3 {
                    tt[m][a][b] = pow[(a, b)];
                }
                cc[m][a] = cv[a];
                rr[m][a] = rv[a];
            }
        }
        Propagator {
            p,
            h,
            n,
            t,
            c,
            r,
            tt,
            cc,
            rr,
        }
    }

    /// The RK4 substep (time units).
    pub fn h(&self) -> f64 {
        self.h
    }

    /// RK4 substeps per sample.
    pub fn substeps(&self) -> u32 {
        self.n
    }

    /// The oscillator's parameters.
    pub fn params(&self) -> &Params {
        &self.p
    }

    /// One sample: the substeps with the input `u` held throughout. When
    /// x1 is far enough from 0 that no RK4 stage of the sample can reach it
    /// (a bound with a factor 2 of margin on the stage excursions), the
    /// substeps are one precomputed matrix-vector product, the same map.
    #[inline(always)]
    pub fn step(&self, x: &mut [f64; 3], u: f64) {
        self.step_observed(x, u, &mut |_, _, _| {});
    }

    /// [`Propagator::step`], calling `on(state, upward, tau)` at every
    /// located crossing of x1 = 0 (`tau`: time into the sample). The same
    /// map: the crossings are the ones the substeps locate anyway.
    #[inline(always)]
    pub fn step_observed(
        &self,
        x: &mut [f64; 3],
        u: f64,
        on: &mut impl FnMut(&[f64; 3], bool, f64),
    ) {
        if self.n > 1 {
            let dt = self.h * self.n as f64;
            let m = usize::from(!(x[0] < 0.0 || (x[0] == 0.0 && x[1] < 0.0)));
            // How far x1 can move in one sample, from the mode's Taylor
            // coefficients (50 % margin for the substeps' composition).
            let reach = ModePoly::new(&self.p, x, u, m).reach(dt);
            if x[0].abs() > 1.5 * reach + 1e-12 {
                let (t, c, r) = (&self.tt[m], &self.cc[m], &self.rr[m]);
                let v = *x;
                for i in 0..3 {
                    x[i] = t[i][0] * v[0] + t[i][1] * v[1] + t[i][2] * v[2] + c[i] + r[i] * u;
                }
                return;
            }
        }
        for j in 0..self.n {
            self.substep(x, u, j as f64 * self.h, on);
        }
    }

    /// One RK4 substep with the input `u` held.
    #[inline(always)]
    pub(super) fn substep(
        &self,
        x: &mut [f64; 3],
        u: f64,
        t0: f64,
        on: &mut impl FnMut(&[f64; 3], bool, f64),
    ) {
        let h = self.h;
        let p = &self.p;
        // x1 at the four RK4 stages.
        let k1 = p.f(x[0]) + p.b * x[1] + p.c * x[2] + u;
        let t2 = x[0] + 0.5 * h * x[1];
        let t3 = x[0] + 0.5 * h * (x[1] + 0.5 * h * x[2]);
        let t4 = x[0] + h * (x[1] + 0.5 * h * (x[2] + 0.5 * h * k1));
        const EPS: f64 = 1e-9;
        let m = if x[0] < -EPS && t2 < -EPS && t3 < -EPS && t4 < -EPS {
            0
        } else if x[0] > EPS && t2 > EPS && t3 > EPS && t4 > EPS {
            1
        } else {
            self.event_substep(x, u, h, t0, on);
            return;
        };
        let (t, c, r) = (&self.t[m], &self.c[m], &self.r[m]);
        let v = *x;
        for i in 0..3 {
            x[i] = t[i][0] * v[0] + t[i][1] * v[1] + t[i][2] * v[2] + c[i] + r[i] * u;
        }
    }
}

impl Propagator {
    /// RK4 of one mode's affine field (0: x1 < 0, 1: x1 >= 0) for a step
    /// `tau`, whatever side the stages fall on. For this linear field RK4
    /// is the fourth-order Taylor polynomial `x + sum_k tau^k / k! v_k`
    /// with `v_1 = A x + e3 (d + u)`, `v_k = A v_(k-1)`: [`ModePoly`].
    #[inline]
    fn rk4_mode(&self, x: &[f64; 3], u: f64, tau: f64, m: usize) -> [f64; 3] {
        ModePoly::new(&self.p, x, u, m).at(tau)
    }

    /// A substep whose RK4 stages straddle x1 = 0. Plain RK4 would evaluate
    /// f on both sides of its jump inside one step, which makes the map
    /// discontinuous: two states 1e-7 apart could land 1e-2 apart, and a
    /// locked receiver would lose lock now and then. Instead, follow the
    /// current mode's RK4 polynomial, locate where its x1 reaches 0
    /// (safeguarded Newton), and finish the substep in the other mode. The map is
    /// then continuous in the state, and equals the fast path's
    /// single-mode RK4 whenever x1 does not change sign.
    fn event_substep(
        &self,
        x: &mut [f64; 3],
        u: f64,
        h: f64,
        t0: f64,
        on: &mut impl FnMut(&[f64; 3], bool, f64),
    ) {
        let mut m = if x[0] < 0.0 || (x[0] == 0.0 && x[1] < 0.0) {
            0
        } else {
            1
        };
        let mut left = h;
        // Near a grazing contact x1 can cross and come back within one
        // substep: follow up to four crossings.
        for _ in 0..4 {
            let poly = ModePoly::new(&self.p, x, u, m);
            match Self::first_crossing(&poly, x[0], left, m) {
                None => {
                    *x = poly.at(left);
                    return;
                }
                Some(tau) => {
                    *x = poly.at(tau);
                    left -= tau;
                    on(x, m == 0, t0 + h - left);
                    m = 1 - m;
                    if left <= 0.0 {
                        return;
                    }
                }
            }
        }
        *x = self.rk4_mode(x, u, left, m);
    }

    /// Where mode `m`'s RK4 polynomial first takes x1 to the other side
    /// within `(0, h]`, or `None`: checked at quarter steps (a grazing
    /// dip and return inside a quarter goes unseen), then located by
    /// Newton's method on the polynomial, safeguarded by the bracket.
    fn first_crossing(poly: &ModePoly, x1: f64, h: f64, m: usize) -> Option<f64> {
        let inside = |v: f64| if m == 0 { v < 0.0 } else { v >= 0.0 };
        if x1.abs() > poly.reach(h) && inside(x1) {
            // The polynomial cannot reach x1 = 0 within h.
            return None;
        }
        let g = |tau: f64| poly.x1_at(tau);
        let (mut lo, mut glo) = (0.0, x1);
        let mut found = None;
        for k in 1..=4 {
            let tau = h * k as f64 / 4.0;
            let gt = g(tau);
            if !inside(gt) {
                found = Some((tau, gt));
                break;
            }
            (lo, glo) = (tau, gt);
        }
        let (mut hi, ghi) = found?;
        // Newton on the polynomial from the secant point, kept inside the
        // bracket (bisection when a step would leave it): quadratic once
        // close, and the bracket bounds it from the start.
        let mut tau = (lo * ghi - hi * glo) / (ghi - glo);
        if !(tau > lo && tau < hi) {
            tau = 0.5 * (lo + hi);
        }
        for _ in 0..60 {
            let gt = g(tau);
            if gt.abs() <= 1e-15 {
                // On the surface to rounding: done (the next mode starts here).
                return Some(tau);
            }
            if inside(gt) {
                lo = tau;
            } else {
                hi = tau;
            }
            if hi - lo <= 1e-15 * h {
                break;
            }
            let next = tau - gt / poly.dx1_at(tau);
            if (next - tau).abs() <= 1e-15 * h && next > lo && next < hi {
                // Converged to rounding without |x1| reaching 1e-15.
                return Some(next);
            }
            tau = if next > lo && next < hi {
                next
            } else {
                0.5 * (lo + hi)
            };
        }
        Some(hi)
    }
}

/// One mode's RK4 step as a polynomial in the step length (see
/// [`Propagator::rk4_mode`]): x1 at any `tau` costs four multiply-adds,
/// which makes locating a crossing cheap.
struct ModePoly {
    x: [f64; 3],
    v: [[f64; 3]; 4],
}

impl ModePoly {
    #[inline]
    fn new(p: &Params, x: &[f64; 3], u: f64, m: usize) -> ModePoly {
        let mode = Mode::from_bit(m);
        let (a, d) = (mode.slope(p), mode.offset(p));
        let av = |w: &[f64; 3]| [w[1], w[2], a * w[0] + p.b * w[1] + p.c * w[2]];
        let v1 = [x[1], x[2], a * x[0] + d + p.b * x[1] + p.c * x[2] + u];
        let v2 = av(&v1);
        let v3 = av(&v2);
        let v4 = av(&v3);
        ModePoly {
            x: *x,
            v: [v1, v2, v3, v4],
        }
    }

    #[inline]
    fn comp(&self, i: usize, tau: f64) -> f64 {
        let v = &self.v;
        self.x[i]
            + tau * (v[0][i] + tau / 2.0 * (v[1][i] + tau / 3.0 * (v[2][i] + tau / 4.0 * v[3][i])))
    }

    #[inline]
    fn x1_at(&self, tau: f64) -> f64 {
        self.comp(0, tau)
    }

    /// d(x1)/d(tau) along the polynomial.
    #[inline]
    fn dx1_at(&self, tau: f64) -> f64 {
        let v = &self.v;
        v[0][0] + tau * (v[1][0] + tau / 2.0 * (v[2][0] + tau / 3.0 * v[3][0]))
    }

    /// The most x1 can move along the polynomial within `tau`.
    #[inline]
    fn reach(&self, tau: f64) -> f64 {
        let v = &self.v;
        tau * (v[0][0].abs()
            + tau / 2.0 * (v[1][0].abs() + tau / 3.0 * (v[2][0].abs() + tau / 4.0 * v[3][0].abs())))
    }

    #[inline]
    fn at(&self, tau: f64) -> [f64; 3] {
        [self.comp(0, tau), self.comp(1, tau), self.comp(2, tau)]
    }
}
