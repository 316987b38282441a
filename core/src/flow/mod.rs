//! The exact, event-located flow of a piecewise-affine system, with its
//! tangent map (saltation at every switch).
//!
//! Inside a mode the systems of this crate are affine, `x' = A x + d`, so
//! with the augmented state `z = [x; 1]` they are linear, `z' = M z` with
//! `M = [[A, d], [0, 0]]`, and `z(t) = exp(M t) z(0)` exactly (also where A
//! is singular, as in the paper's x ≥ 0 mode). A [`Flow`] steps by a
//! precomputed `exp(M h)` per mode; when a step may cross a switching
//! surface (a sign change of x1, or of the slave's y1, at the step's ends,
//! or a turning point inside it that could reach the surface) the step is
//! redone on the mode's Taylor series, which is summed to rounding, the
//! first crossing is located on it by safeguarded Newton, and the step
//! finishes in the next mode. So there is no integrator error at all
//! besides rounding: results do not depend on `h` (`h` only sets how often
//! the state is looked at).
//!
//! The tangent of a 3-state block (the master, or the slave for
//! conditional exponents) is carried along: `exp(A h)` within a mode and,
//! at a crossing of the surface `s = 0` of a state `s` in the block, the
//! saltation matrix `S = I + (F⁺ − F⁻) e_sᵀ / (e_sᵀ F⁻)`. The vector field
//! jumps there (f jumps by `u0 − u1`), and without `S` a tangent misses the
//! jump's effect on the neighbouring trajectories (the error behind the
//! "+0.15" that earlier versions reported for the paper's periodic orbit).
//! `det S = 1`, so volume still contracts at the trace.

use nalgebra::{Matrix3, SMatrix, SVector};

use crate::error::CoreError;
use crate::params::{Mode, Params};
use crate::system::ControlLaw;

/// Largest `‖M‖∞ h` accepted for the precomputed step (Taylor sums stay
/// well conditioned below it).
pub const MAX_NORM_STEP: f64 = 4.0;

/// A piecewise-affine system of `D - 1` states (augmented dimension `D`).
/// Mode `m` has bit `j` set when state `switches[j]` is on the `>= 0` side;
/// every switching state's derivative is the next state (`s' = z[s + 1]`),
/// as for x1 and y1 here.
#[derive(Clone, Debug)]
pub struct Pwa<const D: usize> {
    /// The augmented `D × D` matrix of each mode, indexed by mode bits
    /// (affine offsets in the last column).
    pub modes: Vec<SMatrix<f64, D, D>>,
    /// The switching states: bit `j` of a mode is state `switches[j]`'s side.
    pub switches: Vec<usize>,
}

/// The jerk row `x3' = a x1 + b x2 + c x3 + d` of one mode, as the
/// augmented 4×4 matrix.
fn jerk_rows<const D: usize>(m: &mut SMatrix<f64, D, D>, at: usize) {
    m[(at, at + 1)] = 1.0;
    m[(at + 1, at + 2)] = 1.0;
}

/// Mode `mode` of `p` ([`Params::mode_system`]) into the rows `at..at + 3`
/// of an augmented matrix whose constant-1 state is column `one`.
fn put_mode<const D: usize>(
    m: &mut SMatrix<f64, D, D>,
    at: usize,
    one: usize,
    p: &Params,
    mode: Mode,
) {
    let (a, d) = p.mode_system(mode);
    m.fixed_view_mut::<3, 3>(at, at).copy_from(&a);
    m.fixed_view_mut::<3, 1>(at, one).copy_from(&d);
}

impl Pwa<4> {
    /// The free oscillator: mode index = [`Mode::bit`] of x1 (0: A1,
    /// x1 < 0; 1: A0, x1 ≥ 0).
    pub fn jerk(p: &Params) -> Pwa<4> {
        let modes = (0..2)
            .map(|bit| {
                let mut m = SMatrix::<f64, 4, 4>::zeros();
                put_mode(&mut m, 0, 3, p, Mode::from_bit(bit));
                m
            })
            .collect();
        Pwa {
            modes,
            switches: vec![0],
        }
    }
}

impl Pwa<7> {
    /// Master `[x1, x2, x3]` and slave `[y1, y2, y3]` with continuous-time
    /// control (the paper's eq. 6): bit 0 is x1 ≥ 0, bit 1 is y1 ≥ 0, so
    /// the four modes are the paper's four. `on = false` is the
    /// uncontrolled pair.
    pub fn coupled(master: &Params, slave: &Params, law: ControlLaw, on: bool) -> Pwa<7> {
        let g = if on { law.gains() } else { Default::default() };
        let side = |p: &Params, bit: usize| {
            let m = Mode::from_bit(bit);
            (m.slope(p), m.offset(p))
        };
        let modes = (0..4)
            .map(|bits| {
                let (ya, yd) = side(slave, bits >> 1);
                let mut m = SMatrix::<f64, 7, 7>::zeros();
                put_mode(&mut m, 0, 6, master, Mode::from_bit(bits));
                jerk_rows(&mut m, 3);
                // y3' = f_s(y1) + b y2 + c y3 + K (y - x), or with feedback
                // linearisation f_s(x1) in place of f_s(y1).
                let (sa, sd) = match law {
                    ControlLaw::Linear(_) => (ya, yd),
                    ControlLaw::FeedbackLinearization(_) if on => {
                        let (fa, fd) = side(slave, bits);
                        m[(5, 0)] += fa;
                        (0.0, fd)
                    }
                    ControlLaw::FeedbackLinearization(_) => (ya, yd),
                };
                m[(5, 3)] = sa + g.alpha;
                m[(5, 4)] = slave.b + g.beta;
                m[(5, 5)] = slave.c + g.gamma;
                m[(5, 0)] -= g.alpha;
                m[(5, 1)] -= g.beta;
                m[(5, 2)] -= g.gamma;
                m[(5, 6)] = sd;
                m
            })
            .collect();
        Pwa {
            modes,
            switches: vec![0, 3],
        }
    }
}

impl<const D: usize> Pwa<D> {
    /// The mode of state `z`; exactly on a surface, the direction of motion
    /// decides (f(0) belongs to the `>= 0` side, as in [`Params::f`]).
    pub fn mode_of(&self, z: &SVector<f64, D>) -> usize {
        self.switches
            .iter()
            .enumerate()
            .map(|(j, &s)| usize::from(z[s] > 0.0 || (z[s] == 0.0 && z[s + 1] >= 0.0)) << j)
            .sum()
    }
}

/// A located crossing of a switching surface.
#[derive(Clone, Copy, Debug)]
pub struct Crossing<const D: usize> {
    /// When, on the flow's clock (time units).
    pub t: f64,
    /// Index into [`Pwa::switches`].
    pub switch: usize,
    /// From the `< 0` side to the `>= 0` side.
    pub upward: bool,
    /// The state on the surface (its switching component is exactly 0).
    pub z: SVector<f64, D>,
}

/// Stop condition for [`Flow::advance`]: the first crossing of this switch
/// in this direction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StopAt {
    /// Index into [`Pwa::switches`].
    pub switch: usize,
    /// From the `< 0` side to the `>= 0` side.
    pub upward: bool,
}

/// The Taylor series of `z(t) = exp(M t) z0`, summed to rounding for
/// `t <= span`.
struct Taylor<const D: usize> {
    c: Vec<SVector<f64, D>>,
}

impl<const D: usize> Taylor<D> {
    fn new(m: &SMatrix<f64, D, D>, z0: &SVector<f64, D>, span: f64) -> Taylor<D> {
        let scale = z0.amax().max(1e-300);
        let mut c = Vec::with_capacity(32);
        c.push(*z0);
        let mut k = 0usize;
        let mut tk = 1.0;
        loop {
            let next = m * c[k] / (k as f64 + 1.0);
            k += 1;
            tk *= span;
            let small = next.amax() * tk <= 1e-18 * scale;
            c.push(next);
            if (small && k >= 4) || k >= 120 {
                break;
            }
        }
        Taylor { c }
    }

    fn comp(&self, i: usize, t: f64) -> f64 {
        self.c.iter().rev().fold(0.0, |acc, v| acc * t + v[i])
    }

    fn dcomp(&self, i: usize, t: f64) -> f64 {
        self.c
            .iter()
            .enumerate()
            .skip(1)
            .rev()
            .fold(0.0, |acc, (k, v)| acc * t + k as f64 * v[i])
    }

    fn at(&self, t: f64) -> SVector<f64, D> {
        self.c
            .iter()
            .rev()
            .fold(SVector::zeros(), |acc, v| acc * t + v)
    }
}

/// `exp(M t)` by scaling and squaring around a Taylor sum (generic sizes;
/// nalgebra's `exp` needs type-level dimensions).
fn expm<const D: usize>(m: &SMatrix<f64, D, D>, t: f64) -> SMatrix<f64, D, D> {
    let norm = (m * t)
        .row_iter()
        .map(|r| r.abs().sum())
        .fold(0.0, f64::max);
    let mut squarings = 0;
    let mut scale = t;
    while norm * (scale / t) > 0.25 && squarings < 60 {
        scale *= 0.5;
        squarings += 1;
    }
    let a = m * scale;
    let mut term = SMatrix::<f64, D, D>::identity();
    let mut sum = term;
    for k in 1..40 {
        term = a * term / k as f64;
        sum += term;
        if term.amax() <= 1e-18 * sum.amax() {
            break;
        }
    }
    for _ in 0..squarings {
        sum = sum * sum;
    }
    sum
}

/// `exp(A t)` for a 3×3 block by its Taylor series (small `‖A t‖`).
fn exp3(a: &Matrix3<f64>, t: f64) -> Matrix3<f64> {
    let mut term = Matrix3::identity();
    let mut sum = term;
    for k in 1..120 {
        term = a * term * (t / k as f64);
        sum += term;
        if term.amax() <= 1e-18 * sum.amax() && k >= 4 {
            break;
        }
    }
    sum
}

/// The exact flow of a [`Pwa`] system, stepped by `h` time units.
#[derive(Clone, Debug)]
pub struct Flow<const D: usize> {
    sys: Pwa<D>,
    h: f64,
    step_exp: Vec<SMatrix<f64, D, D>>,
    z: SVector<f64, D>,
    mode: usize,
    t: f64,
    /// First state of the tracked 3-state tangent block, and its
    /// per-mode `exp(A h)` and `A`.
    block: Option<usize>,
    tangent: Matrix3<f64>,
    block_exp: Vec<Matrix3<f64>>,
    block_a: Vec<Matrix3<f64>>,
    /// Whether the block's tangent takes the saltation at a crossing of
    /// one of its own states (false for a tangent whose switching is
    /// driven from outside, [`Flow::with_tangent_modes`]).
    saltation: bool,
    crossings: u64,
}

impl<const D: usize> Flow<D> {
    /// Start at state `x` (the first `D - 1` components). `block`: the
    /// first index of a 3-state tangent block to carry (identity at start),
    /// or `None` for the state alone.
    pub fn new(sys: Pwa<D>, x: &[f64], h: f64, block: Option<usize>) -> Result<Flow<D>, CoreError> {
        let norm = sys
            .modes
            .iter()
            .map(|m| m.row_iter().map(|r| r.abs().sum()).fold(0.0, f64::max))
            .fold(0.0, f64::max);
        if !(h.is_finite() && h > 0.0 && h * norm <= MAX_NORM_STEP) {
            return Err(CoreError::OutOfRange {
                what: "exact-flow step h".into(),
                value: h,
                why: format!(
                    "must be positive and at most {:.4} for this system (|M| h <= {MAX_NORM_STEP})",
                    MAX_NORM_STEP / norm
                ),
            });
        }
        if x.len() != D - 1 || x.iter().any(|v| !v.is_finite()) {
            return Err(CoreError::NonFinite {
                what: "initial state".into(),
                value: x
                    .iter()
                    .copied()
                    .find(|v| !v.is_finite())
                    .unwrap_or(f64::NAN),
            });
        }
        let step_exp: Vec<_> = sys.modes.iter().map(|m| expm(m, h)).collect();
        let block_of =
            |m: &SMatrix<f64, D, D>, b: usize| Matrix3::from_fn(|i, j| m[(b + i, b + j)]);
        let (block_exp, block_a) = match block {
            Some(b) => (
                step_exp.iter().map(|e| block_of(e, b)).collect(),
                sys.modes.iter().map(|m| block_of(m, b)).collect(),
            ),
            None => (Vec::new(), Vec::new()),
        };
        let mut z = SVector::<f64, D>::zeros();
        z.as_mut_slice()[..D - 1].copy_from_slice(x);
        z[D - 1] = 1.0;
        let mode = sys.mode_of(&z);
        Ok(Flow {
            sys,
            h,
            step_exp,
            z,
            mode,
            t: 0.0,
            block,
            tangent: Matrix3::identity(),
            block_exp,
            block_a,
            saltation: true,
            crossings: 0,
        })
    }

    /// Carry the tangent block with other per-mode matrices than the
    /// system's own: `a[m]` in mode `m`, and at a crossing of one of the
    /// block's states the saltation of the system's own field (when
    /// `saltation`). This is the variational equation of a second system
    /// that switches exactly when this one does: the slave's error
    /// dynamics linearised on the synchronised state `y = x`, where the
    /// slave's field jumps by the master's jump at the master's crossing
    /// (the coupling is continuous there), so its saltation is the
    /// master's. The flow must carry a block.
    pub fn with_tangent_modes(
        mut self,
        a: Vec<Matrix3<f64>>,
        saltation: bool,
    ) -> Result<Flow<D>, CoreError> {
        if self.block.is_none() || a.len() != self.sys.modes.len() {
            return Err(CoreError::OutOfRange {
                what: "tangent modes".into(),
                value: a.len() as f64,
                why: format!(
                    "need a tangent block and one matrix per mode ({})",
                    self.sys.modes.len()
                ),
            });
        }
        let norm = a
            .iter()
            .map(|m| m.row_iter().map(|r| r.abs().sum()).fold(0.0, f64::max))
            .fold(0.0, f64::max);
        if !(norm.is_finite() && self.h * norm <= MAX_NORM_STEP) {
            return Err(CoreError::OutOfRange {
                what: "exact-flow step h".into(),
                value: self.h,
                why: format!(
                    "must be at most {:.4} for this tangent (|A| h <= {MAX_NORM_STEP})",
                    MAX_NORM_STEP / norm
                ),
            });
        }
        self.block_exp = a.iter().map(|m| expm(m, self.h)).collect();
        self.block_a = a;
        self.saltation = saltation;
        self.tangent = Matrix3::identity();
        Ok(self)
    }

    /// The look interval (time units): how far one [`Flow::step`] goes.
    pub fn h(&self) -> f64 {
        self.h
    }
    /// Time since the start (time units).
    pub fn t(&self) -> f64 {
        self.t
    }
    /// The state (the first `D - 1` components of the augmented state).
    pub fn state(&self) -> &[f64] {
        &self.z.as_slice()[..D - 1]
    }
    /// The current mode's bits (see [`Pwa`]).
    pub fn mode(&self) -> usize {
        self.mode
    }
    /// Crossings located so far.
    pub fn crossings(&self) -> u64 {
        self.crossings
    }
    /// The tangent block's map since the start, saltations included (identity
    /// without a block).
    pub fn tangent(&self) -> &Matrix3<f64> {
        &self.tangent
    }
    /// The tangent block, to re-orthonormalise or reset.
    pub fn tangent_mut(&mut self) -> &mut Matrix3<f64> {
        &mut self.tangent
    }
    /// Replace the state (the tangent is kept); the mode follows the state.
    pub fn set_state(&mut self, x: &[f64]) {
        self.z.as_mut_slice()[..D - 1].copy_from_slice(x);
        self.mode = self.sys.mode_of(&self.z);
    }
    /// The vector field at the current state.
    pub fn field(&self) -> SVector<f64, D> {
        self.sys.modes[self.mode] * self.z
    }

    /// Whether a step from `z` (mode `m`) to `zn` may touch a surface.
    #[inline]
    fn may_switch(&self, zn: &SVector<f64, D>) -> bool {
        self.sys.switches.iter().enumerate().any(|(j, &s)| {
            let pos = self.mode & (1 << j) != 0;
            let (v0, d0, v1, d1) = (self.z[s], self.z[s + 1], zn[s], zn[s + 1]);
            if pos {
                v1 < 0.0 || (d0 < 0.0 && d1 > 0.0) || v0 < 0.0
            } else {
                v1 >= 0.0 || (d0 > 0.0 && d1 < 0.0) || v0 > 0.0
            }
        })
    }

    /// One step of `h`; `on` sees every crossing located inside it.
    #[inline]
    pub fn step(&mut self, on: &mut impl FnMut(&Crossing<D>)) {
        self.step_until(None, on);
    }

    /// One step of `h` by the precomputed `exp(M h)` when it cannot touch a
    /// surface, else on the Taylor series; the first crossing matching
    /// `stop`, if the step reaches one (the step then ends there).
    #[inline]
    fn step_until(
        &mut self,
        stop: Option<StopAt>,
        on: &mut impl FnMut(&Crossing<D>),
    ) -> Option<Crossing<D>> {
        let zn = self.step_exp[self.mode] * self.z;
        if self.may_switch(&zn) {
            return self.advance_span(self.h, stop, on);
        }
        self.z = zn;
        if self.block.is_some() {
            self.tangent = self.block_exp[self.mode] * self.tangent;
        }
        self.t += self.h;
        None
    }

    /// Advance by `span` time units (whole steps, then the remainder), or
    /// until the first crossing matching `stop` (then the state is on the
    /// surface, after the switch and its saltation). Returns that crossing.
    pub fn advance(
        &mut self,
        span: f64,
        stop: Option<StopAt>,
        on: &mut impl FnMut(&Crossing<D>),
    ) -> Option<Crossing<D>> {
        let end = self.t + span;
        while self.t + self.h <= end {
            if let Some(c) = self.step_until(stop, on) {
                return Some(c);
            }
        }
        let left = end - self.t;
        if left > 0.0 {
            return self.advance_span(left, stop, on);
        }
        None
    }

    /// Where the polynomial of switching state `s` first leaves the side
    /// `pos` within `(0, span]`.
    fn first_exit(poly: &Taylor<D>, s: usize, pos: bool, span: f64) -> Option<f64> {
        let out = |v: f64| if pos { v < 0.0 } else { v >= 0.0 };
        // Toward the surface means x1' = z[s + 1] has the sign that moves
        // x1 to the other side.
        let toward = |d: f64| if pos { d < 0.0 } else { d > 0.0 };
        const PARTS: usize = 4;
        let mut lo = 0.0;
        let mut dlo = poly.comp(s + 1, 0.0);
        for k in 1..=PARTS {
            let hi = span * k as f64 / PARTS as f64;
            let vhi = poly.comp(s, hi);
            if out(vhi) {
                return Some(Self::root(poly, s, pos, lo, hi));
            }
            let dhi = poly.comp(s + 1, hi);
            if toward(dlo) && !toward(dhi) {
                // A turning point in (lo, hi): find it, check whether the
                // surface is reached before it.
                let te = Self::turning(poly, s + 1, lo, hi);
                if out(poly.comp(s, te)) {
                    return Some(Self::root(poly, s, pos, lo, te));
                }
            }
            lo = hi;
            dlo = dhi;
        }
        None
    }

    /// Root of the derivative component `d` in `(lo, hi)` (bisection: it is
    /// rarely needed).
    fn turning(poly: &Taylor<D>, d: usize, mut lo: f64, mut hi: f64) -> f64 {
        let slo = poly.comp(d, lo).signum();
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if mid <= lo || mid >= hi {
                break;
            }
            if poly.comp(d, mid).signum() == slo {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        0.5 * (lo + hi)
    }

    /// The crossing of state `s` in `(lo, hi]`, where it is inside at `lo`
    /// and outside at `hi`: Newton on the polynomial inside the bracket.
    fn root(poly: &Taylor<D>, s: usize, pos: bool, mut lo: f64, mut hi: f64) -> f64 {
        let out = |v: f64| if pos { v < 0.0 } else { v >= 0.0 };
        let mut t = 0.5 * (lo + hi);
        for _ in 0..100 {
            let g = poly.comp(s, t);
            if g == 0.0 {
                return t;
            }
            if out(g) {
                hi = t;
            } else {
                lo = t;
            }
            if hi - lo <= 4.0 * f64::EPSILON * hi.max(1e-300) {
                break;
            }
            let d = poly.dcomp(s, t);
            let next = t - g / d;
            if next > lo && next < hi && d != 0.0 {
                // Newton converges from one side, so the bracket alone
                // would not close: stop when the step is at rounding.
                if (next - t).abs() <= 4.0 * f64::EPSILON * t.abs().max(1e-300) {
                    return next;
                }
                t = next;
            } else {
                t = 0.5 * (lo + hi);
            }
        }
        hi
    }

    /// The slow path: advance `span` on Taylor series, locating crossings.
    fn advance_span(
        &mut self,
        span: f64,
        stop: Option<StopAt>,
        on: &mut impl FnMut(&Crossing<D>),
    ) -> Option<Crossing<D>> {
        let mut left = span;
        // A grazing orbit can touch several times; bound the work.
        for _ in 0..64 {
            let m = self.sys.modes[self.mode];
            let poly = Taylor::new(&m, &self.z, left);
            let mut first: Option<(f64, usize)> = None;
            for (j, &s) in self.sys.switches.iter().enumerate() {
                let pos = self.mode & (1 << j) != 0;
                if let Some(tc) = Self::first_exit(&poly, s, pos, left)
                    && first.is_none_or(|(t0, _)| tc < t0)
                {
                    first = Some((tc, j));
                }
            }
            let Some((tc, j)) = first else {
                self.z = poly.at(left);
                self.z[D - 1] = 1.0;
                if let Some(_b) = self.block {
                    self.tangent = exp3(&self.block_a[self.mode], left) * self.tangent;
                }
                self.t += left;
                return None;
            };
            let s = self.sys.switches[j];
            let mut z = poly.at(tc);
            z[s] = 0.0;
            z[D - 1] = 1.0;
            let upward = self.mode & (1 << j) == 0;
            let next = self.mode ^ (1 << j);
            if let Some(b) = self.block {
                self.tangent = exp3(&self.block_a[self.mode], tc) * self.tangent;
                if self.saltation && (b..b + 3).contains(&s) {
                    let before = m * z;
                    let after = self.sys.modes[next] * z;
                    let vel = before[s];
                    if vel != 0.0 {
                        let mut sal = Matrix3::<f64>::identity();
                        for i in 0..3 {
                            sal[(i, s - b)] += (after[b + i] - before[b + i]) / vel;
                        }
                        self.tangent = sal * self.tangent;
                    }
                }
            }
            self.z = z;
            self.mode = next;
            self.t += tc;
            left -= tc;
            self.crossings += 1;
            let c = Crossing {
                t: self.t,
                switch: j,
                upward,
                z,
            };
            on(&c);
            if stop.is_some_and(|st| st.switch == j && st.upward == upward) {
                return Some(c);
            }
            if left <= 0.0 {
                return None;
            }
        }
        // Pathological chattering: finish the span in the current mode.
        self.z = expm(&self.sys.modes[self.mode], left) * self.z;
        self.t += left;
        None
    }
}

/// The free oscillator's exact flow from `x0` (no tangent).
pub fn jerk_flow(p: &Params, x0: [f64; 3], h: f64) -> Result<Flow<4>, CoreError> {
    Flow::new(Pwa::jerk(p), &x0, h, None)
}

/// Advance `flow` by `t` time units, failing if it leaves the ball of
/// radius [`crate::lyapunov::DIVERGENCE_NORM`].
pub fn settle_flow<const D: usize>(flow: &mut Flow<D>, t: f64) -> Result<(), CoreError> {
    let end = flow.t() + t;
    while flow.t() < end {
        let span = (end - flow.t()).min(1.0);
        flow.advance(span, None, &mut |_| {});
        let r = flow.state().iter().map(|v| v * v).sum::<f64>().sqrt();
        if !r.is_finite() || r >= crate::lyapunov::DIVERGENCE_NORM {
            return Err(CoreError::Diverged {
                t: flow.t(),
                norm: r,
            });
        }
    }
    Ok(())
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)] // loops over the three states read best indexed
mod tests;
