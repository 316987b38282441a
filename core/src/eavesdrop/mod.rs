//! The eavesdroppers of `chaomask attack`: someone who has a transmission
//! but not the key. Everything used here is public: the two signals (sync x2 and
//! masked s = x_k + m) and the header sent in the clear (time step per
//! sample, masked state, lead-in, message length and gain, rates).
//!
//! The attacks, each a function from the public data to a message estimate:
//!
//! - [`integration_attack`]: in a jerk system x1 = ∫x2 dt, so `s − ∫x2`
//!   is the message plus an integration constant (taken from the lead-in,
//!   where there is no message) and a slow quadrature drift (high-passed).
//! - [`differentiation_attack`]: x3 = dx2/dt, so `s − dx2/dt`.
//! - [`spectral_attack`]: high-pass s above the band where the masked
//!   state's chaos has its power, estimated from the sync signal's spectrum
//!   (|X1|² = |X2|²/ω², |X3|² = ω²|X2|²).
//! - [`fit_params`] + a receiver with the fitted key: the six parameters
//!   least-squared from the sync signal alone, the unknown integration
//!   constant found by where f must switch (x1 = 0).
//! - [`multi_start`] (`--fit-starts N`): keys drawn from a box of plausible
//!   circuit values, polished on the receiver's own sync error, until that
//!   error is at the wire's floor; finds the key where the least squares
//!   start is too far off (the default 1 kHz carrier at 16 kHz).
//!
//! Beside them: the legitimate receiver with the right key, and "no
//! attack" (s / gain itself) for scale.
//! - [`comb`]: a harmonic comb fitted to the masked signal (removes a
//!   periodic carrier whole) and a sixth-order integration with local
//!   quadratic detrending.
//!
//! Pure numerics on the public samples ([`Recording`]); reading a
//! transmission file and scoring are the lab's.

pub mod comb;
pub mod dsp;
pub mod fit;
pub mod search;

pub use comb::{Comb, comb_attack, fit_comb, fundamental, integration6_attack};
pub use dsp::{chaos_band_edge, differentiate, fft, highpass, integrate, power_spectrum};
pub use fit::{Fit, fit_params};
pub use search::{MultiStart, multi_start, polish, sync_error};

use crate::error::CoreError;
use crate::filter::Fir;
use crate::link::{Coupling, MaskState, Quant, Receiver, SlaveMap};
use crate::params::Params;

/// What the eavesdropper has: the two public signals and the header's
/// numbers (sent in the clear).
#[derive(Clone, Debug)]
pub struct Recording {
    /// Time units per sample.
    pub dt: f64,
    /// Samples per second.
    pub sample_rate: f64,
    /// Samples of carrier alone before the message.
    pub lead_in: u64,
    /// Message samples after the lead-in.
    pub message_len: u64,
    /// The message's gain: the masked signal is the masked state plus gain ×
    /// message.
    pub msg_gain: f64,
    /// The state the message is added to.
    pub mask: MaskState,
    /// The sync signal x2, one value a sample.
    pub sync: Vec<f64>,
    /// The masked signal, one value a sample.
    pub masked: Vec<f64>,
}

impl Recording {
    /// The message samples (simulation rate) of a full-length residual
    /// `r ≈ gain · m`, divided by the message gain.
    pub fn message_part(&self, r: &[f64]) -> Vec<f64> {
        let lead = (self.lead_in as usize).min(r.len());
        let end = (lead + self.message_len as usize).min(r.len());
        r[lead..end].iter().map(|v| v / self.msg_gain).collect()
    }

    /// `[sync, masked]` per sample, as a [`Receiver`] takes them.
    pub fn pairs(&self) -> Vec<[f64; 2]> {
        self.sync
            .iter()
            .zip(&self.masked)
            .map(|(&a, &b)| [a, b])
            .collect()
    }
}
/// `s − ∫x2 dt`: the constant from the lead-in's mean (no message there),
/// then a high-pass at `detrend_hz` (0: none) for the quadrature's drift.
/// Returns the message estimate (message samples, divided by the gain).
pub fn integration_attack(t: &Recording, detrend_hz: f64) -> Result<Vec<f64>, CoreError> {
    let i = integrate(&t.sync, t.dt);
    let mut r: Vec<f64> = t.masked.iter().zip(&i).map(|(s, v)| s - v).collect();
    let lead = (t.lead_in as usize).clamp(1, r.len());
    let c = r[..lead].iter().sum::<f64>() / lead as f64;
    r.iter_mut().for_each(|v| *v -= c);
    if detrend_hz > 0.0 {
        let fs = t.sample_rate;
        let taps = ((6.0 * fs / detrend_hz) as usize).min(crate::filter::MAX_TAPS - 1);
        r = Fir::bandpass(detrend_hz, fs / 2.0, fs, taps)?.apply(&r);
    }
    Ok(t.message_part(&r))
}

/// `s − dx2/dt` (five-point difference). Message estimate.
pub fn differentiation_attack(t: &Recording) -> Vec<f64> {
    let d = differentiate(&t.sync, t.dt);
    let r: Vec<f64> = t.masked.iter().zip(&d).map(|(s, v)| s - v).collect();
    t.message_part(&r)
}

/// The masked signal high-passed at `cut_hz`. Message estimate.
pub fn spectral_attack(t: &Recording, cut_hz: f64) -> Result<Vec<f64>, CoreError> {
    let fs = t.sample_rate;
    let r = highpass(&t.masked, cut_hz, fs)?;
    Ok(t.message_part(&r))
}

/// `s / gain` itself.
pub fn no_attack(t: &Recording) -> Vec<f64> {
    t.message_part(&t.masked)
}

/// A receiver with `params` (the right key, or a fitted one).
pub fn receive(
    t: &Recording,
    params: Params,
    beta: Coupling,
    y0: [f64; 3],
) -> Result<Vec<f64>, CoreError> {
    let mut rx = Receiver {
        slave: SlaveMap::with_coupling(params, beta, t.dt, Quant::None, y0),
        mask: t.mask,
    };
    let pairs = t.pairs();
    let mut out = vec![0.0; pairs.len()];
    let mut e2 = vec![0.0; pairs.len()];
    rx.process_into(&pairs, &mut out, &mut e2);
    Ok(t.message_part(&out))
}

#[cfg(test)]
mod tests;
