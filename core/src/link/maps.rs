//! The transmitter's and the receiver's oscillators on the link map, and
//! how the receiver's single error corrects it.

use super::{MaskState, Propagator, Quant};
use crate::params::Params;

/// The transmitter's oscillator.
#[derive(Clone, Debug)]
pub struct MasterMap {
    prop: Propagator,
    q: Quant,
    /// The state `[x1, x2, x3]`, x2 as the wire carries it.
    pub x: [f64; 3],
}

impl MasterMap {
    /// The oscillator with parameters `p`, `h` time units per sample, from
    /// `x0` (its x2 quantised by `q`).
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
    Held {
        /// The controller gain on e2.
        beta: f64,
    },
    /// Designed on the discrete map: after the free step, `y -= l e2`
    /// (feedback from the same single error state, injected into all three
    /// states); see [`super::design_coupling`].
    Injection {
        /// The gains on e2 subtracted from y1, y2 and y3.
        l: [f64; 3],
    },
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
    /// The state `[y1, y2, y3]`, y2 as the wire carries it.
    pub y: [f64; 3],
}

impl SlaveMap {
    /// The paper's sampled-and-held controller `u = beta e2`.
    pub fn new(p: Params, beta: f64, h: f64, q: Quant, y0: [f64; 3]) -> SlaveMap {
        SlaveMap::with_coupling(p, Coupling::Held { beta }, h, q, y0)
    }

    /// The oscillator with parameters `p`, `dt` time units per sample and
    /// `coupling`, from `y0` (its y2 quantised by `q`).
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

    /// How the error corrects this oscillator.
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
    /// The oscillator.
    pub master: MasterMap,
    /// The state the message is added to.
    pub mask: MaskState,
}

impl Transmitter {
    /// Fill `out[i] = [sync, masked]` for `msg[i]` (already scaled; zeros
    /// for the lead-in). Allocation-free.
    ///
    /// # Panics
    /// When `out` is not as long as `msg` (a caller's bug: it used to
    /// truncate silently to the shorter).
    #[inline]
    pub fn process_into(&mut self, msg: &[f64], out: &mut [[f64; 2]]) {
        assert_eq!(
            msg.len(),
            out.len(),
            "Transmitter::process_into: {} message samples, {} output pairs",
            msg.len(),
            out.len()
        );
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
    /// The oscillator.
    pub slave: SlaveMap,
    /// The state the message was added to.
    pub mask: MaskState,
}

/// Most samples [`Receiver::skip`] free-runs the slave over (2^16: at the
/// default time step about 22 000 time units, hundreds of error
/// doublings).
pub const SKIP_FREE_RUN: u64 = 1 << 16;

impl Receiver {
    /// Allocation-free. `out[i] = masked - y_k` and `e2[i] = |y2 - x2|`
    /// (the synchronisation error the receiver can see), both before the
    /// step.
    ///
    /// # Panics
    /// When `out` or `e2` is not as long as `input` (a caller's bug: it
    /// used to truncate silently to the shortest).
    #[inline]
    pub fn process_into(&mut self, input: &[[f64; 2]], out: &mut [f64], e2: &mut [f64]) {
        assert!(
            out.len() == input.len() && e2.len() == input.len(),
            "Receiver::process_into: {} input pairs, {} outputs, {} errors",
            input.len(),
            out.len(),
            e2.len()
        );
        let k = self.mask.index();
        for ((i, o), e) in input.iter().zip(out.iter_mut()).zip(e2.iter_mut()) {
            *o = i[1] - self.slave.y[k];
            *e = (self.slave.y[1] - i[0]).abs();
            self.slave.step(i[0]);
        }
    }

    /// Advance through `n` samples that never arrived: no sync signal, so
    /// the slave runs free (u = 0) and must re-lock afterwards. At most
    /// [`SKIP_FREE_RUN`] steps are taken, whatever `n` claims.
    pub fn skip(&mut self, n: u64) {
        // Beyond a few thousand samples the free-running slave has
        // forgotten where it was (its error grows at the positive
        // exponent), so a longer gap costs no more than this.
        for _ in 0..n.min(SKIP_FREE_RUN) {
            let y2 = self.slave.y[1];
            self.slave.step(y2);
        }
    }
}
