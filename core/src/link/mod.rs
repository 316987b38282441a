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
//!
//! # Layout
//! - [`propagator`]: the RK4 map with event-located substeps ([`Propagator`]).
//! - [`maps`]: the transmitter's and receiver's oscillators and couplings.
//! - [`design`]: the receiver coupling designed on the map, its exponent,
//!   lock time and lead-in.
//! - [`plan`]: the link plan built from the key, the rate, the carrier and
//!   the coupling ([`LinkPlan`]), and the seeded start states.
//! - [`scale`]: the time scale (spectral peak → time units per sample), the
//!   attractor's statistics and the signals' full scales.

pub mod design;
pub mod maps;
pub mod plan;
pub mod propagator;
pub mod scale;

pub use design::{
    DESIGN_SIGMA, cle_duration, design_coupling, discrete_error_spectra, lead_in_samples, link_cle,
    link_conditional_lyapunov, lock_samples, lock_starts,
};
pub use maps::{Coupling, MasterMap, Receiver, SlaveMap, Transmitter, coupled_step};
pub use plan::{Design, LinkPlan, default_carrier_hz, master_start, receiver_start};
pub use propagator::{MAX_SUBSTEP, Propagator};
pub use scale::{
    AttractorStats, FullScale, HEADROOM, MAX_DT, MIN_DT, dt_for_carrier, dt_in_range,
    peak_frequency, rms_frequency,
};

/// Which state carries the message.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum MaskState {
    /// x1 carries the message.
    X1,
    /// x3 carries the message.
    X3,
}

impl MaskState {
    /// The state's index in `[x1, x2, x3]`.
    pub fn index(&self) -> usize {
        match self {
            MaskState::X1 => 0,
            MaskState::X3 => 2,
        }
    }
    /// The state's number: 1 or 3.
    pub fn number(&self) -> u8 {
        match self {
            MaskState::X1 => 1,
            MaskState::X3 => 3,
        }
    }
    /// The state numbered `n` (1 or 3).
    pub fn from_number(n: u8) -> Option<MaskState> {
        match n {
            1 => Some(MaskState::X1),
            3 => Some(MaskState::X3),
            _ => None,
        }
    }
    /// The state named `x1` or `x3` (or `1`, `3`).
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
    Pcm16 {
        /// Full scale: code ±32767 stands for `center ± scale`.
        scale: f64,
        /// The value of code 0.
        center: f64,
    },
}

impl Quant {
    /// `v` as the wire carries it.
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

#[cfg(test)]
mod tests;
