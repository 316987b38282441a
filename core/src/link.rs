//! The discrete-time link that the transmitter and receiver both step at
//! the sample clock.
//!
//! The master is the map `x_{n+1} = Q(Φ_h(x_n))`: one RK4 step of the free
//! oscillator, then x2 rounded to exactly what the wire can carry (`Q`), so
//! the sync signal arrives bit-exact. The slave is the same map with the
//! paper's control `u = β (y2 − x2)` sampled at the sample instant and
//! held over the step (a digital controller's zero-order hold):
//! `y_{n+1} = Q(Φ_h(y_n; u_n))`. If `y_n = x_n` then `u_n = 0` exactly and
//! `y_{n+1} = x_{n+1}` bit for bit: "receiver equals transmitter" is an
//! exact fixed point of the error map, so recovery is limited only by what
//! the channel does to the samples.

use crate::error::CoreError;
use crate::params::Params;
use crate::stepper::rk4_step;
use crate::system::Jerk;

/// Which state carries the message.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum MaskState {
    X1,
    X3,
}

impl MaskState {
    pub fn index(&self) -> usize {
        match self {
            MaskState::X1 => 0,
            MaskState::X3 => 2,
        }
    }
    pub fn number(&self) -> u8 {
        match self {
            MaskState::X1 => 1,
            MaskState::X3 => 3,
        }
    }
    pub fn from_number(n: u8) -> Option<MaskState> {
        match n {
            1 => Some(MaskState::X1),
            3 => Some(MaskState::X3),
            _ => None,
        }
    }
    pub fn parse(s: &str) -> Option<MaskState> {
        match s {
            "x1" | "1" => Some(MaskState::X1),
            "x3" | "3" => Some(MaskState::X3),
            _ => None,
        }
    }
}

/// What the wire can represent exactly; applied to x2 inside both loops.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Quant {
    /// f64 on the wire: nothing to round.
    None,
    /// f32 on the wire.
    F32,
    /// 16-bit PCM: `center + round((v - center) / scale * 32767) * scale / 32767`,
    /// clamped to ±32767 steps.
    Pcm16 { scale: f64, center: f64 },
}

impl Quant {
    #[inline(always)]
    pub fn apply(&self, v: f64) -> f64 {
        match *self {
            Quant::None => v,
            Quant::F32 => v as f32 as f64,
            Quant::Pcm16 { scale, center } => {
                pcm16_value(pcm16_quantize(v, scale, center), scale, center)
            }
        }
    }
}

/// 16-bit code of `v` on a grid of full scale `scale` around `center`.
#[inline(always)]
pub fn pcm16_quantize(v: f64, scale: f64, center: f64) -> i16 {
    let q = ((v - center) / scale * 32767.0).round();
    q.clamp(-32767.0, 32767.0) as i16
}

/// The value a 16-bit code stands for.
#[inline(always)]
pub fn pcm16_value(q: i16, scale: f64, center: f64) -> f64 {
    center + q as f64 * scale / 32767.0
}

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
/// [`rk4_step`]. Both are the same RK4 map; transmitter and receiver use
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
        for (m, (slope, off)) in [(p.a_neg, p.u_neg), (p.a_pos, p.u_pos)]
            .into_iter()
            .enumerate()
        {
            let z = Matrix3::new(0.0, 1.0, 0.0, 0.0, 0.0, 1.0, slope, p.b, p.c) * h;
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
    fn substep(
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
        let (a, d) = if m == 0 {
            (p.a_neg, p.u_neg)
        } else {
            (p.a_pos, p.u_pos)
        };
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

/// The transmitter's oscillator.
#[derive(Clone, Debug)]
pub struct MasterMap {
    prop: Propagator,
    q: Quant,
    pub x: [f64; 3],
}

impl MasterMap {
    pub fn new(p: Params, h: f64, q: Quant, x0: [f64; 3]) -> MasterMap {
        let mut x = x0;
        x[1] = q.apply(x[1]);
        MasterMap {
            prop: Propagator::new(p, h),
            q,
            x,
        }
    }
    /// Advance one sample.
    #[inline(always)]
    pub fn step(&mut self) {
        self.prop.step(&mut self.x, 0.0);
        self.x[1] = self.q.apply(self.x[1]);
    }
}

/// How the receiver's error `e2 = y2 - x2` (the only one it can see)
/// corrects its oscillator at each sample.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub enum Coupling {
    /// The paper's controller sampled and held: `u = beta e2` on x3' for
    /// the whole sample. Faithful for small dt; diverges once |beta| dt is
    /// large (at dt = 0.4, beta = -10 does).
    Held { beta: f64 },
    /// Designed on the discrete map: after the free step, `y -= l e2`
    /// (feedback from the same single error state, injected into all three
    /// states); see [`design_coupling`].
    Injection { l: [f64; 3] },
}

impl std::fmt::Display for Coupling {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Coupling::Held { beta } => write!(f, "held u = {beta} e2"),
            Coupling::Injection { l } => {
                write!(
                    f,
                    "designed injection y -= [{:.5}, {:.5}, {:.5}] e2",
                    l[0], l[1], l[2]
                )
            }
        }
    }
}

/// The receiver's oscillator, driven by the received x2 alone.
#[derive(Clone, Debug)]
pub struct SlaveMap {
    prop: Propagator,
    coupling: Coupling,
    q: Quant,
    pub y: [f64; 3],
}

impl SlaveMap {
    /// The paper's sampled-and-held controller `u = beta e2`.
    pub fn new(p: Params, beta: f64, h: f64, q: Quant, y0: [f64; 3]) -> SlaveMap {
        SlaveMap::with_coupling(p, Coupling::Held { beta }, h, q, y0)
    }

    pub fn with_coupling(
        p: Params,
        coupling: Coupling,
        dt: f64,
        q: Quant,
        y0: [f64; 3],
    ) -> SlaveMap {
        let mut y = y0;
        y[1] = q.apply(y[1]);
        SlaveMap {
            prop: Propagator::new(p, dt),
            coupling,
            q,
            y,
        }
    }

    pub fn coupling(&self) -> Coupling {
        self.coupling
    }

    /// Advance one sample given the master's x2 at this sample. With
    /// `y2 == x2` the correction is exactly zero in both laws.
    #[inline(always)]
    pub fn step(&mut self, x2: f64) {
        let e = self.y[1] - x2;
        match self.coupling {
            Coupling::Held { beta } => self.prop.step(&mut self.y, beta * e),
            Coupling::Injection { l } => {
                self.prop.step(&mut self.y, 0.0);
                self.y[0] -= l[0] * e;
                self.y[1] -= l[1] * e;
                self.y[2] -= l[2] * e;
            }
        }
        self.y[1] = self.q.apply(self.y[1]);
    }
}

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
    let a = Matrix3::new(0.0, 1.0, 0.0, 0.0, 0.0, 1.0, p.a_neg, p.b, p.c) * prop.h();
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
    let dur = 400.0f64.max(2000.0 * dt);
    let cle = link_cle(p, coupling, dt, [0.1, 0.0, 0.0], dur)?;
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

/// One coupled master+slave step (the hot loop the benchmark measures).
#[inline(always)]
pub fn coupled_step(m: &mut MasterMap, s: &mut SlaveMap) {
    let x2 = m.x[1];
    m.step();
    s.step(x2);
}

/// Transmitter: for each message sample, emit `[x2, x_k + m]` and advance.
#[derive(Clone, Debug)]
pub struct Transmitter {
    pub master: MasterMap,
    pub mask: MaskState,
}

impl Transmitter {
    /// Fill `out[i] = [sync, masked]` for `msg[i]` (already scaled; zeros
    /// for the lead-in). Allocation-free.
    #[inline]
    pub fn process_into(&mut self, msg: &[f64], out: &mut [[f64; 2]]) {
        let k = self.mask.index();
        for (m, o) in msg.iter().zip(out.iter_mut()) {
            *o = [self.master.x[1], self.master.x[k] + m];
            self.master.step();
        }
    }
}

/// Receiver: for each received `[sync, masked]`, emit `masked - y_k` and
/// advance the slave with the received sync.
#[derive(Clone, Debug)]
pub struct Receiver {
    pub slave: SlaveMap,
    pub mask: MaskState,
}

impl Receiver {
    /// Allocation-free. `out[i] = masked - y_k` and `e2[i] = |y2 - x2|`
    /// (the synchronisation error the receiver can see), both before the
    /// step.
    #[inline]
    pub fn process_into(&mut self, input: &[[f64; 2]], out: &mut [f64], e2: &mut [f64]) {
        let k = self.mask.index();
        for ((i, o), e) in input.iter().zip(out.iter_mut()).zip(e2.iter_mut()) {
            *o = i[1] - self.slave.y[k];
            *e = (self.slave.y[1] - i[0]).abs();
            self.slave.step(i[0]);
        }
    }

    /// Advance through `n` samples that never arrived: no sync signal, so
    /// the slave runs free (u = 0) and must re-lock afterwards.
    pub fn skip(&mut self, n: u64) {
        for _ in 0..n {
            let y2 = self.slave.y[1];
            self.slave.step(y2);
        }
    }
}

/// Headroom of every full scale over the attractor's range (25 %).
pub const HEADROOM: f64 = 1.25;

/// How the two channel signals map onto a bounded wire (16-bit file,
/// `--impair quantize`, a sound card): the sync signal on `±sync`, the
/// masked one on `masked_center ± masked`; each the attractor's range with
/// [`HEADROOM`], and the masked one also the message's peak. The one place
/// these scales are computed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FullScale {
    pub sync: f64,
    pub masked_center: f64,
    pub masked: f64,
}

impl FullScale {
    /// From the attractor's statistics, the masked state and the peak of
    /// the message as sent (gain × peak).
    pub fn of(stats: &AttractorStats, mask: MaskState, msg_peak: f64) -> FullScale {
        let k = mask.index();
        FullScale {
            sync: HEADROOM * stats.max[1].abs().max(stats.min[1].abs()),
            masked_center: 0.5 * (stats.max[k] + stats.min[k]),
            masked: HEADROOM * 0.5 * (stats.max[k] - stats.min[k]) + msg_peak,
        }
    }
}

/// Statistics of the attractor seen through the link's own map.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct AttractorStats {
    pub mean: [f64; 3],
    pub std: [f64; 3],
    pub rms: [f64; 3],
    pub min: [f64; 3],
    pub max: [f64; 3],
}

impl AttractorStats {
    /// Run the free map for `transient` then `duration` time units.
    pub fn measure(
        p: &Params,
        h: f64,
        x0: [f64; 3],
        transient: f64,
        duration: f64,
    ) -> Result<AttractorStats, CoreError> {
        let mut x = x0;
        crate::lyapunov::settle(p, &mut x, h, transient)?;
        let sys = Jerk::free(*p);
        let n = (duration / h).round().max(1.0) as usize;
        let (mut s1, mut s2) = ([0.0; 3], [0.0; 3]);
        let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        for _ in 0..n {
            rk4_step(&sys, &mut x, h);
            for i in 0..3 {
                s1[i] += x[i];
                s2[i] += x[i] * x[i];
                lo[i] = lo[i].min(x[i]);
                hi[i] = hi[i].max(x[i]);
            }
        }
        let nf = n as f64;
        let mean = s1.map(|v| v / nf);
        let rms = s2.map(|v| (v / nf).sqrt());
        let std = [0, 1, 2].map(|i| (s2[i] / nf - mean[i] * mean[i]).max(0.0).sqrt());
        if rms
            .iter()
            .any(|v| !v.is_finite() || *v > crate::lyapunov::DIVERGENCE_NORM)
        {
            return Err(CoreError::Diverged {
                t: transient + duration,
                norm: rms[0],
            });
        }
        Ok(AttractorStats {
            mean,
            std,
            rms,
            min: lo,
            max: hi,
        })
    }
}

/// Spectral peak of x2 in cycles per time unit: averaged, Hann-windowed
/// periodograms evaluated on a frequency grid (Goertzel), no FFT crate.
pub fn peak_frequency(p: &Params, x0: [f64; 3]) -> Result<f64, CoreError> {
    let h = 0.05;
    let mut x = x0;
    crate::lyapunov::settle(p, &mut x, 0.01, 200.0)?;
    let sys = Jerk::free(*p);
    let seg = 4096usize; // 204.8 time units per segment
    let segs = 8;
    let mut data = Vec::with_capacity(seg * segs);
    for _ in 0..seg * segs {
        // four RK4 sub-steps per sample for accuracy
        for _ in 0..4 {
            rk4_step(&sys, &mut x, h / 4.0);
        }
        data.push(x[1]);
    }
    let window: Vec<f64> = (0..seg)
        .map(|i| 0.5 - 0.5 * (2.0 * std::f64::consts::PI * i as f64 / seg as f64).cos())
        .collect();
    let (f_lo, f_hi, nf) = (0.01, 1.0, 400usize);
    let mut best = (0.0, f64::NEG_INFINITY);
    for j in 0..nf {
        let f = f_lo + (f_hi - f_lo) * j as f64 / (nf - 1) as f64;
        let w = 2.0 * std::f64::consts::PI * f * h;
        let coeff = 2.0 * w.cos();
        let mut power = 0.0;
        for s in 0..segs {
            let (mut s1, mut s2) = (0.0, 0.0);
            for (i, v) in data[s * seg..(s + 1) * seg].iter().enumerate() {
                let s0 = v * window[i] + coeff * s1 - s2;
                s2 = s1;
                s1 = s0;
            }
            power += s1 * s1 + s2 * s2 - coeff * s1 * s2;
        }
        if power > best.1 {
            best = (f, power);
        }
    }
    Ok(best.0)
}

/// Time units per sample that put the chaos's spectral peak (`nu_peak`
/// cycles per time unit) at `carrier_hz` for a sample clock `fs`: the peak
/// in Hz is `nu_peak * dt * fs`, so `dt = carrier_hz / (nu_peak * fs)`.
pub fn dt_for_carrier(nu_peak: f64, carrier_hz: f64, fs: f64) -> Result<f64, CoreError> {
    if !(carrier_hz.is_finite() && carrier_hz > 0.0 && carrier_hz < fs / 2.0) {
        return Err(CoreError::OutOfRange {
            what: "carrier frequency (Hz)".into(),
            value: carrier_hz,
            why: format!("must lie in (0, {}) for a {fs} Hz sample clock", fs / 2.0),
        });
    }
    if !(nu_peak.is_finite() && nu_peak > 0.0) {
        return Err(CoreError::OutOfRange {
            what: "spectral peak (cycles per time unit)".into(),
            value: nu_peak,
            why: "must be positive".into(),
        });
    }
    Ok(carrier_hz / (nu_peak * fs))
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
    for (k, slope) in [p.a_pos, p.a_neg].into_iter().enumerate() {
        let a = Matrix3::new(0.0, 1.0, 0.0, 0.0, 0.0, 1.0, slope, p.b, p.c) * prop.h();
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
/// coupled maps are run from eight receiver states spread over the
/// attractor's box, each until the whole error |y - x| has stayed below
/// 1e-10 for 20 time units; the slowest start counts. (A local exponent is
/// not enough: in the paper's mode A0 the error e1 is invisible in e2, so
/// e2 can look locked while e1 is still wrong.) An error if a start does
/// not lock within 5000 time units.
pub fn lock_samples(p: &Params, coupling: Coupling, dt: f64) -> Result<u64, CoreError> {
    let mut x0 = [0.3, 0.1, -0.2];
    crate::lyapunov::settle(p, &mut x0, dt.min(0.05), 100.0)?;
    let stay = (20.0 / dt).ceil() as u64;
    let max_n = (5000.0 / dt).ceil() as u64;
    let mut worst = 0;
    for k in 0..8 {
        let f = k as f64 / 7.0;
        let y0 = [
            -1.0 + 6.0 * f,
            2.5 - 5.0 * f,
            -2.0 + 4.0 * ((3 * k) % 8) as f64 / 7.0,
        ];
        let mut m = MasterMap::new(*p, dt, Quant::None, x0);
        let mut s = SlaveMap::with_coupling(*p, coupling, dt, Quant::None, y0);
        let (mut since, mut locked_at) = (0u64, None);
        for n in 0..max_n {
            coupled_step(&mut m, &mut s);
            let e = (0..3).map(|i| (m.x[i] - s.y[i]).abs()).fold(0.0, f64::max);
            if !e.is_finite() {
                break;
            }
            if e < 1e-10 {
                since += 1;
                if since == 1 {
                    locked_at = Some(n + 1);
                }
                if since >= stay {
                    break;
                }
            } else {
                since = 0;
                locked_at = None;
            }
        }
        match locked_at {
            Some(n) if since >= stay => worst = worst.max(n),
            _ => {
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

#[cfg(test)]
mod tests {
    use super::*;

    const H: f64 = 0.0096;

    #[test]
    fn synchronised_state_is_an_exact_fixed_point() {
        for q in [
            Quant::None,
            Quant::F32,
            Quant::Pcm16 {
                scale: 6.0,
                center: 0.0,
            },
        ] {
            let x0 = [0.3, 0.1, -0.2];
            let mut m = MasterMap::new(Params::PAPER, H, q, x0);
            let mut s = SlaveMap::new(Params::PAPER, -10.0, H, q, m.x);
            for _ in 0..100_000 {
                coupled_step(&mut m, &mut s);
                assert_eq!(m.x, s.y, "{q:?}");
            }
        }
    }

    #[test]
    fn slave_locks_from_a_different_state_and_message_comes_back() {
        // f64 wire: exact after the lead-in. In-loop f32 rounding of x2 leaves
        // a dead zone: once |e2| is below the f32 quantum the control is 0 and
        // e1, e3 drift until e2 shows again, so the floor is ~1e-7, not 0.
        for (q, tol) in [(Quant::None, 1e-9), (Quant::F32, 2e-6)] {
            check_lock(q, tol);
        }
    }

    fn check_lock(q: Quant, tol: f64) {
        let p = Params::PAPER;
        let mut tx = Transmitter {
            master: MasterMap::new(p, H, q, [0.3, 0.1, -0.2]),
            mask: MaskState::X1,
        };
        let mut rx = Receiver {
            slave: SlaveMap::new(p, -10.0, H, q, [-0.5, 0.4, 0.9]),
            mask: MaskState::X1,
        };
        let n = 120_000;
        let msg: Vec<f64> = (0..n)
            .map(|i| {
                if i < 80_000 {
                    0.0
                } else {
                    0.05 * (i as f64 * 0.01).sin()
                }
            })
            .collect();
        let mut wire = vec![[0.0; 2]; n];
        tx.process_into(&msg, &mut wire);
        let mut out = vec![0.0; n];
        let mut e2 = vec![0.0; n];
        rx.process_into(&wire, &mut out, &mut e2);
        let err: f64 = (80_000..n)
            .map(|i| (out[i] - msg[i]).abs())
            .fold(0.0, f64::max);
        assert!(err < tol, "{q:?}: max error {err:e}");
    }

    #[test]
    fn a_one_percent_wrong_key_loses_most_of_the_snr() {
        let p = Params::PAPER;
        let q = p.perturbed("c", 0.01).unwrap();
        let mut tx = Transmitter {
            master: MasterMap::new(p, H, Quant::None, [0.3, 0.1, -0.2]),
            mask: MaskState::X1,
        };
        let mut rx = Receiver {
            slave: SlaveMap::new(q, -10.0, H, Quant::None, [-0.5, 0.4, 0.9]),
            mask: MaskState::X1,
        };
        let n = 100_000;
        let msg: Vec<f64> = (0..n).map(|i| 0.05 * (i as f64 * 0.01).sin()).collect();
        let mut wire = vec![[0.0; 2]; n];
        tx.process_into(&msg, &mut wire);
        let mut out = vec![0.0; n];
        let mut e2 = vec![0.0; n];
        rx.process_into(&wire, &mut out, &mut e2);
        let (mut se, mut ss) = (0.0, 0.0);
        for i in 50_000..n {
            se += (out[i] - msg[i]).powi(2);
            ss += msg[i] * msg[i];
        }
        let snr = 10.0 * (ss / se).log10();
        assert!(snr < 40.0, "wrong key still gives {snr:.1} dB");
    }

    #[test]
    fn propagator_is_rk4_away_from_the_switch_and_continuous_across_it() {
        let p = Params::PAPER;
        let prop = Propagator::new(p, H);
        let mut a = [0.3, 0.1, -0.2];
        let (mut fast, mut events) = (0, 0);
        for _ in 0..50_000 {
            let before = a;
            let mut b = a;
            rk4_step(&Jerk { p, u: 0.0 }, &mut b, H);
            prop.step(&mut a, 0.0);
            let d = (0..3).map(|i| (a[i] - b[i]).abs()).fold(0.0, f64::max);
            if before[0].abs() > 0.1 {
                // plain RK4 inside a mode
                assert!(d < 1e-12, "step from {before:?}: {d:e}");
                fast += 1;
            } else if before[0].abs() < 0.01 {
                events += 1;
                // near the switch: close to the exact flow
                let mut r = crate::stepper::Reference::new(&p);
                let mut e = before;
                r.advance(&mut e, H);
                let de = (0..3).map(|i| (a[i] - e[i]).abs()).fold(0.0, f64::max);
                assert!(de < 1e-9, "from {before:?}: {de:e} off the exact flow");
            }
        }
        assert!(fast > 10_000 && events > 10, "{fast} {events}");
        // The whole-sample shortcut is the substep loop to rounding.
        let prop = Propagator::new(p, 0.406);
        assert!(prop.substeps() > 1);
        let mut a = [0.3, 0.1, -0.2];
        for _ in 0..20_000 {
            let mut b = a;
            for _ in 0..prop.substeps() {
                prop.substep(&mut b, 0.1, 0.0, &mut |_, _, _| {});
            }
            prop.step(&mut a, 0.1);
            let d = (0..3).map(|i| (a[i] - b[i]).abs()).fold(0.0, f64::max);
            assert!(d < 1e-12, "{d:e}");
            a = b;
        }
        // Continuity: states 1e-9 apart straddling x1 = 0 map 1e-9-ish apart.
        let prop = Propagator::new(p, 0.406);
        for k in 0..200 {
            let x2 = -1.5 + 3.0 * k as f64 / 199.0;
            for x1 in [-0.05, -0.01, -1e-6, 0.0, 1e-6, 0.01, 0.05] {
                let mut a = [x1, x2, 0.3];
                let mut b = [x1 + 1e-9, x2, 0.3];
                prop.step(&mut a, 0.0);
                prop.step(&mut b, 0.0);
                let d = (0..3).map(|i| (a[i] - b[i]).abs()).fold(0.0, f64::max);
                assert!(d < 1e-6, "from x1 = {x1}, x2 = {x2}: 1e-9 became {d:e}");
            }
        }
    }

    #[test]
    fn pcm16_grid_round_trips() {
        for v in [-3.0, -0.1234, 0.0, 2.5, 5.9] {
            let q = pcm16_quantize(v, 6.0, 0.0);
            let back = pcm16_value(q, 6.0, 0.0);
            assert!((back - v).abs() <= 6.0 / 32767.0 / 2.0 + 1e-15);
            assert_eq!(pcm16_quantize(back, 6.0, 0.0), q);
        }
        assert_eq!(pcm16_quantize(1e9, 6.0, 0.0), 32767);
    }

    #[test]
    fn paper_peak_frequency_matches_the_notes() {
        let f = peak_frequency(&Params::PAPER, [0.1, 0.0, 0.0]).unwrap();
        assert!((f - 0.154).abs() < 0.02, "peak {f}");
    }

    #[test]
    fn discrete_design_locks_globally_where_the_held_paper_gain_diverges() {
        let p = Params::PAPER;
        for dt in [dt_for_carrier(0.154, 1000.0, 16000.0).unwrap(), 0.1, 0.0096] {
            let paper = link_conditional_lyapunov(&p, -10.0, dt, [0.1, 0.0, 0.0], 400.0).unwrap();
            if dt > 0.4 {
                assert!(paper > 0.0, "held beta = -10 at dt {dt}: {paper}");
            }
            let (c, cle) = design_coupling(&p, dt, DESIGN_SIGMA).unwrap();
            assert!(cle < -0.05, "dt {dt}: {c} gives {cle}");
            // From far-away receiver states, not only near the lock.
            for k in 0..6 {
                let y0 = [
                    -1.0 + 0.4 * k as f64,
                    0.9 - 0.3 * k as f64,
                    0.5 - 0.2 * k as f64,
                ];
                let mut m = MasterMap::new(p, dt, Quant::None, [0.3, 0.1, -0.2]);
                let mut s = SlaveMap::with_coupling(p, c, dt, Quant::None, y0);
                let n = (300.0 / dt) as usize;
                for _ in 0..n {
                    coupled_step(&mut m, &mut s);
                }
                let e = (0..3).map(|i| (m.x[i] - s.y[i]).abs()).fold(0.0, f64::max);
                assert!(
                    e < 1e-12,
                    "dt {dt}, start {y0:?}: |e| = {e:e} after 300 time units"
                );
            }
        }
    }

    #[test]
    fn carrier_bounds() {
        assert!(dt_for_carrier(0.154, 9000.0, 16000.0).is_err());
        assert!(dt_for_carrier(0.154, -1.0, 16000.0).is_err());
        // 1 kHz peak at 16 kHz: 0.154 cycles per time unit, so 154 time
        // units per second, 0.406 per sample.
        let dt = dt_for_carrier(0.154, 1000.0, 16000.0).unwrap();
        assert!((dt - 1000.0 / (0.154 * 16000.0)).abs() < 1e-12);
        assert!((0.154 * dt * 16000.0 - 1000.0).abs() < 1e-9);
    }
}
