//! Steppers: fixed-step RK4 (the workhorse that runs at the sample clock)
//! and an accurate reference for the free oscillator that propagates each
//! affine mode exactly with the matrix exponential and locates the
//! switching surface x1 = 0.

use nalgebra::{Matrix4, Vector4};

use crate::params::{Mode, Params};
use crate::system::System;

/// One classical RK4 step of size `h`, in place. State on the stack, no
/// allocation, static dispatch.
#[inline(always)]
pub fn rk4_step<const N: usize, S: System<N>>(sys: &S, x: &mut [f64; N], h: f64) {
    let mut k1 = [0.0; N];
    let mut k2 = [0.0; N];
    let mut k3 = [0.0; N];
    let mut k4 = [0.0; N];
    let mut t = [0.0; N];
    sys.deriv(x, &mut k1);
    for i in 0..N {
        t[i] = x[i] + 0.5 * h * k1[i];
    }
    sys.deriv(&t, &mut k2);
    for i in 0..N {
        t[i] = x[i] + 0.5 * h * k2[i];
    }
    sys.deriv(&t, &mut k3);
    for i in 0..N {
        t[i] = x[i] + h * k3[i];
    }
    sys.deriv(&t, &mut k4);
    let h6 = h / 6.0;
    for i in 0..N {
        x[i] += h6 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
}

/// `n` RK4 steps, calling `each` with the state after every step.
pub fn rk4_run<const N: usize, S: System<N>>(
    sys: &S,
    x: &mut [f64; N],
    h: f64,
    n: usize,
    mut each: impl FnMut(usize, &[f64; N]),
) {
    for i in 0..n {
        rk4_step(sys, x, h);
        each(i + 1, x);
    }
}

/// Reference trajectory of the free oscillator: within a mode the system is
/// affine, `x' = A x + d`, so `[x; 1](t) = exp(M t) [x; 1]` with the 4x4
/// augmented `M = [[A, d], [0, 0]]` (exact, also when A is singular as in
/// the paper's x >= 0 mode). Crossings of x1 = 0 are located by bisection to
/// machine precision, then propagation continues in the other mode.
pub struct Reference {
    m_neg: Matrix4<f64>,
    m_pos: Matrix4<f64>,
    /// Largest sub-step between crossing checks (time units).
    pub max_dt: f64,
    /// Number of crossings located so far.
    pub crossings: usize,
}

impl Reference {
    /// The reference integrator of `p`'s free oscillator (sub-steps of at most
    /// 0.01 time units).
    pub fn new(p: &Params) -> Reference {
        // The augmented [[A, d], [0, 0]] of each mode.
        let aug = |m: Mode| {
            let (a, d) = p.mode_system(m);
            let mut g = Matrix4::zeros();
            g.fixed_view_mut::<3, 3>(0, 0).copy_from(&a);
            g.fixed_view_mut::<3, 1>(0, 3).copy_from(&d);
            g
        };
        Reference {
            m_neg: aug(Mode::A1),
            m_pos: aug(Mode::A0),
            max_dt: 0.01,
            crossings: 0,
        }
    }

    fn flow(m: &Matrix4<f64>, z: &Vector4<f64>, t: f64) -> Vector4<f64> {
        (m * t).exp() * z
    }

    /// Advance `x` by `t` time units.
    pub fn advance(&mut self, x: &mut [f64; 3], t: f64) {
        let mut z = Vector4::new(x[0], x[1], x[2], 1.0);
        let mut left = t;
        // Which mode we are in; at x1 == 0 exactly the direction of motion
        // decides (x1' = x2), matching f's convention f(0) = u_pos.
        let mut neg = z[0] < 0.0 || (z[0] == 0.0 && z[1] < 0.0);
        while left > 0.0 {
            let dt = left.min(self.max_dt);
            let m = if neg { &self.m_neg } else { &self.m_pos };
            let znew = Self::flow(m, &z, dt);
            let crossed = if neg { znew[0] >= 0.0 } else { znew[0] < 0.0 };
            if !crossed {
                z = znew;
                left -= dt;
                continue;
            }
            // Bisect for the crossing time in (0, dt].
            let (mut lo, mut hi) = (0.0_f64, dt);
            for _ in 0..200 {
                let mid = 0.5 * (lo + hi);
                if mid <= lo || mid >= hi {
                    break;
                }
                let zm = Self::flow(m, &z, mid);
                let c = if neg { zm[0] >= 0.0 } else { zm[0] < 0.0 };
                if c {
                    hi = mid;
                } else {
                    lo = mid;
                }
            }
            z = Self::flow(m, &z, hi);
            left -= hi;
            neg = !neg;
            self.crossings += 1;
        }
        x.copy_from_slice(&[z[0], z[1], z[2]]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::system::Jerk;

    /// Inside the paper's x >= 0 mode the motion is x''' = c x'' + b x' + u0,
    /// so v = x2 solves v'' = c v' + b v + u0 in closed form.
    #[test]
    fn reference_matches_closed_form_inside_a_mode() {
        let p = Params::PAPER;
        // Start well inside x1 > 0 and stay there for a short time.
        let x0 = [3.0, 0.4, -0.2];
        let (sigma, omega) = (p.c / 2.0, (-(p.c * p.c + 4.0 * p.b)).sqrt() / 2.0);
        let vp = -p.u_pos / p.b; // particular solution of v
        let a0 = x0[1] - vp;
        let b0 = (x0[2] - sigma * a0) / omega;
        let v = |t: f64| vp + (sigma * t).exp() * (a0 * (omega * t).cos() + b0 * (omega * t).sin());
        let dv = |t: f64| {
            let e = (sigma * t).exp();
            let (c, s) = ((omega * t).cos(), (omega * t).sin());
            e * (sigma * (a0 * c + b0 * s) + omega * (-a0 * s + b0 * c))
        };
        // x1 = x1(0) + integral of v, by the closed-form antiderivative.
        let prim = |t: f64| {
            let e = (sigma * t).exp();
            let (c, s) = ((omega * t).cos(), (omega * t).sin());
            let d = sigma * sigma + omega * omega;
            vp * t + e * (a0 * (sigma * c + omega * s) + b0 * (sigma * s - omega * c)) / d
        };
        let mut r = Reference::new(&p);
        let mut x = x0;
        let mut t = 0.0;
        for _ in 0..10 {
            r.advance(&mut x, 0.1);
            t += 0.1;
            assert!(x[0] > 0.0, "left the mode");
            let x1 = x0[0] + prim(t) - prim(0.0);
            assert!((x[0] - x1).abs() < 1e-12, "x1 {} vs {}", x[0], x1);
            assert!((x[1] - v(t)).abs() < 1e-12, "x2 {} vs {}", x[1], v(t));
            assert!((x[2] - dv(t)).abs() < 1e-12, "x3 {} vs {}", x[2], dv(t));
        }
        assert_eq!(r.crossings, 0);
    }

    /// The x < 0 mode of the paper is x' = A1 x + d with A1 invertible, so
    /// x(t) = exp(A1 t)(x0 - xe) + xe with the equilibrium xe = (-u1/a, 0, 0):
    /// check the reference against this on an independent path
    /// (nalgebra's 3x3 exponential).
    #[test]
    fn reference_matches_equilibrium_form_in_negative_mode() {
        let p = Params::PAPER;
        let (a1, _) = p.mode_system(Mode::A1);
        let xe = nalgebra::Vector3::new(-p.u_neg / p.a_neg, 0.0, 0.0);
        let x0 = nalgebra::Vector3::new(-0.6, 0.05, 0.1);
        let mut r = Reference::new(&p);
        let mut x = [x0[0], x0[1], x0[2]];
        r.advance(&mut x, 0.05);
        let want = (a1 * 0.05).exp() * (x0 - xe) + xe;
        assert!(x[0] < 0.0);
        for i in 0..3 {
            assert!(
                (x[i] - want[i]).abs() < 1e-13,
                "{i}: {} vs {}",
                x[i],
                want[i]
            );
        }
    }

    /// RK4 against the reference over a short chaotic horizon with several
    /// crossings. The jump of f at 0 makes each crossing cost an O(h) local
    /// error (the stages weight the two sides wrongly), so RK4 is first
    /// order across crossings: error halves with h.
    #[test]
    fn rk4_agrees_with_reference_over_a_short_horizon() {
        let p = Params::PAPER;
        let x0 = [0.5, 0.2, -0.3];
        let horizon = 10.0;
        let mut r = Reference::new(&p);
        let mut xr = x0;
        r.advance(&mut xr, horizon);
        assert!(r.crossings >= 2, "only {} crossings", r.crossings);
        let err = |h: f64| {
            let n = (horizon / h).round() as usize;
            let mut x = x0;
            rk4_run(&Jerk::free(p), &mut x, h, n, |_, _| {});
            (0..3).map(|i| (x[i] - xr[i]).abs()).fold(0.0, f64::max)
        };
        // Fit the order over four step sizes (single ratios are noisy: the
        // crossing's position inside its step changes with h).
        let hs = [4e-3, 2e-3, 1e-3, 5e-4];
        let es: Vec<f64> = hs.iter().map(|&h| err(h)).collect();
        let (lx, ly): (Vec<f64>, Vec<f64>) =
            hs.iter().zip(&es).map(|(h, e)| (h.ln(), e.ln())).unzip();
        let (mx, my) = (lx.iter().sum::<f64>() / 4.0, ly.iter().sum::<f64>() / 4.0);
        let order = lx
            .iter()
            .zip(&ly)
            .map(|(x, y)| (x - mx) * (y - my))
            .sum::<f64>()
            / lx.iter().map(|x| (x - mx).powi(2)).sum::<f64>();
        assert!(es[2] < 2e-3, "RK4 error {:.2e} at h=1e-3", es[2]);
        assert!(
            (0.7..2.5).contains(&order),
            "observed order {order:.2}, errors {es:?}"
        );
    }

    /// Between crossings RK4 is fourth order.
    #[test]
    fn rk4_is_fourth_order_inside_a_mode() {
        let p = Params::PAPER;
        let x0 = [3.0, 0.4, -0.2];
        let mut r = Reference::new(&p);
        let mut xr = x0;
        r.advance(&mut xr, 1.0);
        assert_eq!(r.crossings, 0);
        let err = |h: f64| {
            let mut x = x0;
            rk4_run(
                &Jerk::free(p),
                &mut x,
                h,
                (1.0 / h).round() as usize,
                |_, _| {},
            );
            (0..3).map(|i| (x[i] - xr[i]).abs()).fold(0.0, f64::max)
        };
        let (e1, e2) = (err(0.1), err(0.05));
        assert!(e2 < 1e-7, "{e2:e}");
        assert!(e1 / e2 > 12.0, "ratio {:.1}", e1 / e2);
    }
}
