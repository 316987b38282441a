//! Dynamics as types: a system writes its derivative into `&mut`.
//!
//! The paper's master oscillator, the driven slave and the master+slave
//! pair (whose difference is the error system of eq. 7) are three uses of
//! the same [`Jerk`] pieces, not three copies.

use crate::params::Params;

/// An autonomous ODE `x' = F(x)` of dimension `N`.
pub trait System<const N: usize> {
    /// `F(x)`, written into `dx`.
    fn deriv(&self, x: &[f64; N], dx: &mut [f64; N]);
}

/// The jerk oscillator (eq. 3) with a constant input `u` on x3'
/// (the slave of eq. 6 while a sampled control is held; `u = 0` is the
/// free master).
#[derive(Clone, Copy, Debug)]
pub struct Jerk {
    /// The oscillator's parameters.
    pub p: Params,
    /// The input added to x3', held constant.
    pub u: f64,
}

impl Jerk {
    /// The free oscillator, `u = 0` (the master).
    pub fn free(p: Params) -> Jerk {
        Jerk { p, u: 0.0 }
    }
}

impl System<3> for Jerk {
    #[inline(always)]
    fn deriv(&self, x: &[f64; 3], dx: &mut [f64; 3]) {
        dx[0] = x[1];
        dx[1] = x[2];
        dx[2] = self.p.f(x[0]) + self.p.b * x[1] + self.p.c * x[2] + self.u;
    }
}

/// Linear gains `u = alpha e1 + beta e2 + gamma e3` on the error `e = y - x`.
/// A zero gain means that state is not used.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize, Default)]
pub struct Gains {
    /// Gain on e1.
    pub alpha: f64,
    /// Gain on e2.
    pub beta: f64,
    /// Gain on e3.
    pub gamma: f64,
}

impl Gains {
    /// Only `beta` set, the others zero (the paper's x2 loop).
    pub fn beta(beta: f64) -> Gains {
        Gains {
            beta,
            ..Gains::default()
        }
    }
    /// The control `alpha e1 + beta e2 + gamma e3` for the error `e`.
    #[inline(always)]
    pub fn apply(&self, e: [f64; 3]) -> f64 {
        self.alpha * e[0] + self.beta * e[1] + self.gamma * e[2]
    }
    /// Which states the controller needs from the channel.
    pub fn states_used(&self) -> Vec<&'static str> {
        let mut v = Vec::new();
        if self.alpha != 0.0 {
            v.push("x1");
        }
        if self.beta != 0.0 {
            v.push("x2");
        }
        if self.gamma != 0.0 {
            v.push("x3");
        }
        v
    }
}

/// The controller of the slave.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ControlLaw {
    /// The paper's scheme: `u = K E`.
    Linear(Gains),
    /// Section IV baseline: `u = f(x1) - f(y1) + K E` (needs the master's x1
    /// and the nonlinearity at the receiver, which uses its own f for both).
    FeedbackLinearization(Gains),
}

impl ControlLaw {
    /// The gain vector K of either law.
    pub fn gains(&self) -> Gains {
        match *self {
            ControlLaw::Linear(g) | ControlLaw::FeedbackLinearization(g) => g,
        }
    }
}

/// Master and slave integrated together with continuous-time control:
/// state `[x1, x2, x3, y1, y2, y3]`. The slave may have its own (possibly
/// mismatched) parameters. `on = false` is the uncontrolled pair.
#[derive(Clone, Copy, Debug)]
pub struct Coupled {
    /// The master's parameters.
    pub master: Params,
    /// The slave's parameters.
    pub slave: Params,
    /// The control law.
    pub law: ControlLaw,
    /// Whether the control acts.
    pub on: bool,
}

impl System<6> for Coupled {
    #[inline(always)]
    fn deriv(&self, s: &[f64; 6], d: &mut [f64; 6]) {
        let m = Jerk::free(self.master);
        let (x, y) = ([s[0], s[1], s[2]], [s[3], s[4], s[5]]);
        let mut dx = [0.0; 3];
        m.deriv(&x, &mut dx);
        let u = if self.on {
            let e = [y[0] - x[0], y[1] - x[1], y[2] - x[2]];
            match self.law {
                ControlLaw::Linear(g) => g.apply(e),
                ControlLaw::FeedbackLinearization(g) => {
                    self.slave.f(x[0]) - self.slave.f(y[0]) + g.apply(e)
                }
            }
        } else {
            0.0
        };
        let mut dy = [0.0; 3];
        Jerk { p: self.slave, u }.deriv(&y, &mut dy);
        d[..3].copy_from_slice(&dx);
        d[3..].copy_from_slice(&dy);
    }
}
