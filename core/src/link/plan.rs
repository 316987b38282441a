//! The link plan: everything both ends derive from the key, the sample
//! rate, the carrier and the receiver coupling, computed in one place (the
//! transmitter, the in-process sweep and the lab all build from it).
//!
//! time scale (x2's RMS frequency, or the key's own, at the carrier) → attractor
//! statistics → the receiver coupling designed on the map → the lead-in
//! that covers its lock → message gain and full scales on demand, and the
//! seeded start states.

use rand::{RngExt, SeedableRng};

use super::{
    AttractorStats, Coupling, FullScale, MaskState, design_coupling, dt_for_carrier,
    lead_in_samples, link_conditional_lyapunov, lock_samples, rms_frequency,
};
use crate::error::CoreError;
use crate::params::Params;

/// Time units the master runs before it transmits, plus a seeded extra of
/// up to [`MASTER_SETTLE_SPREAD`], so that seeds give different stretches
/// of the attractor.
pub const MASTER_SETTLE: f64 = 100.0;
/// See [`MASTER_SETTLE`].
pub const MASTER_SETTLE_SPREAD: f64 = 100.0;
/// Transient and record (time units) of the attractor statistics that set
/// the gain and the full scales.
pub const STATS_TRANSIENT: f64 = 100.0;
/// See [`STATS_TRANSIENT`].
pub const STATS_DURATION: f64 = 2000.0;
/// Decades the local exponent must shrink an error by within the lead-in.
pub const LOCK_DECADES: f64 = 10.0;
/// Start of the statistics and of the seeded master state (before its
/// offset), unless the key file gives one.
pub const BASE_STATE: [f64; 3] = [0.1, 0.0, 0.0];

/// Where the chaos's spectral peak goes by default (Hz): 1 kHz, or fs/16
/// below a 16 kHz sample clock (so 8 kHz telephone audio gets 500 Hz, the
/// same time step as 1 kHz at 16 kHz; 1 kHz at 8 kHz is a time step the
/// receiver cannot lock at).
pub fn default_carrier_hz(fs: f64) -> f64 {
    1000f64.min(fs / 16.0)
}

/// The receiver coupling a link is planned for (the header carries it).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Design {
    /// The injection gain designed on the discrete map with error decay
    /// `sigma` per time unit (`chaomask-rx --sigma`).
    Injection {
        /// The error's designed decay rate, per time unit (poles at
        /// `exp(-sigma dt)`, …).
        sigma: f64,
    },
    /// The paper's `u = beta e2`, sampled and held (`chaomask-rx --beta`).
    Held {
        /// The controller gain on e2.
        beta: f64,
    },
}

impl std::fmt::Display for Design {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Design::Injection { sigma } => {
                write!(f, "the designed injection with sigma = {sigma}")
            }
            Design::Held { beta } => write!(f, "the held u = beta e2 with beta = {beta}"),
        }
    }
}

/// The derived quantities of one link (see the module doc).
#[derive(Clone, Debug)]
pub struct LinkPlan {
    /// The key's parameters.
    pub params: Params,
    /// Sample rate (Hz).
    pub fs: f64,
    /// The frequency (Hz) x2's `carrier_nu` is placed at.
    pub carrier_hz: f64,
    /// The frequency of x2 placed at the carrier (cycles per time unit):
    /// [`rms_frequency`], or the key file's `carrier_nu`.
    pub carrier_nu: f64,
    /// Time units per sample.
    pub dt: f64,
    /// The coupling asked for.
    pub design: Design,
    /// The receiver's coupling, as built from `design`.
    pub coupling: Coupling,
    /// The receiver map's conditional exponent (per time unit).
    pub cle: f64,
    /// Samples of pure chaos before the message.
    pub lead_in: u64,
    /// The attractor's statistics on the link's own map.
    pub stats: AttractorStats,
    /// The key file's initial state: the master starts exactly there.
    /// Without one it starts seeded around [`BASE_STATE`]
    /// ([`LinkPlan::master_start`]).
    pub initial: Option<[f64; 3]>,
}

impl LinkPlan {
    /// Plan a link at x2's RMS frequency ([`rms_frequency`]). `initial` is
    /// the key file's initial state, if it gives one (the statistics start
    /// there, and so does the master); `lead_in` overrides the measured
    /// one.
    pub fn new(
        params: &Params,
        fs: f64,
        carrier_hz: f64,
        design: Design,
        initial: Option<[f64; 3]>,
        lead_in: Option<u64>,
    ) -> Result<LinkPlan, CoreError> {
        let nu = rms_frequency(params)?;
        Self::with_nu(params, fs, carrier_hz, nu, design, initial, lead_in)
    }

    /// The master's start for run `seed`: the key's initial state when it
    /// has one (every seed alike), else [`master_start`] around
    /// [`BASE_STATE`]. The one rule tx, the sweep and the report follow.
    pub fn master_start(&self, seed: u64) -> Result<[f64; 3], CoreError> {
        match self.initial {
            Some(x) => Ok(x),
            None => master_start(&self.params, BASE_STATE, seed),
        }
    }

    /// [`LinkPlan::new`] with the frequency of x2 that goes at the carrier
    /// given (a key file's `carrier_nu`).
    pub fn with_nu(
        params: &Params,
        fs: f64,
        carrier_hz: f64,
        carrier_nu: f64,
        design: Design,
        initial: Option<[f64; 3]>,
        lead_in: Option<u64>,
    ) -> Result<LinkPlan, CoreError> {
        let base = initial.unwrap_or(BASE_STATE);
        let dt = dt_for_carrier(carrier_nu, carrier_hz, fs)?;
        let stats = AttractorStats::measure(params, dt, base, STATS_TRANSIENT, STATS_DURATION)?;
        let (coupling, cle) = match design {
            Design::Injection { sigma } => design_coupling(params, dt, sigma)?,
            Design::Held { beta } => (
                Coupling::Held { beta },
                link_conditional_lyapunov(params, beta, dt, base, super::design::cle_duration(dt))?,
            ),
        };
        let lead_in = match lead_in {
            Some(n) => n,
            // The slower of the measured global lock (x 1.5) and the local
            // exponent's decades.
            None => {
                let local = lead_in_samples(cle, dt, LOCK_DECADES)?;
                let global = lock_samples(params, coupling, dt)?;
                local.max(global + global / 2)
            }
        };
        Ok(LinkPlan {
            params: *params,
            fs,
            carrier_hz,
            carrier_nu,
            dt,
            design,
            coupling,
            cle,
            lead_in,
            stats,
            initial,
        })
    }

    /// The message gain that puts a message of RMS `msg_rms` at `level_db`
    /// under the masked state's AC RMS.
    pub fn gain(&self, mask: MaskState, level_db: f64, msg_rms: f64) -> f64 {
        10f64.powf(level_db / 20.0) * self.stats.std[mask.index()] / msg_rms
    }

    /// The full scales for a message whose peak as sent is `msg_peak`.
    pub fn full_scale(&self, mask: MaskState, msg_peak: f64) -> FullScale {
        FullScale::of(&self.stats, mask, msg_peak)
    }
}

/// The master's seeded start: `base` plus a uniform ±0.1 in each state,
/// then [`MASTER_SETTLE`] + U(0, [`MASTER_SETTLE_SPREAD`]) time units of the
/// free oscillator. The one distribution tx and the sweep draw from.
pub fn master_start(params: &Params, base: [f64; 3], seed: u64) -> Result<[f64; 3], CoreError> {
    let mut rng = rand::rngs::Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut x = base;
    for v in x.iter_mut() {
        *v += rng.random_range(-0.1..0.1);
    }
    let settle = MASTER_SETTLE + rng.random_range(0.0..MASTER_SETTLE_SPREAD);
    crate::lyapunov::settle(params, &mut x, 0.01, settle)?;
    Ok(x)
}

/// The receiver's seeded start: uniform in [-1, 1) in each state. The one
/// distribution rx, the sweep and the attack draw from.
pub fn receiver_start(seed: u64) -> [f64; 3] {
    let mut rng = rand::rngs::Xoshiro256PlusPlus::seed_from_u64(seed);
    std::array::from_fn(|_| rng.random_range(-1.0..1.0))
}
