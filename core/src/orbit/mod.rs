//! What the oscillator really does: Lyapunov spectra with the saltation
//! term, periodic orbits and their Floquet multipliers, and a
//! classification (equilibrium, periodic, quasi-periodic, chaotic,
//! unbounded) of the continuous flow and of the transmitter's discrete
//! map.
//!
//! Three independent estimators, which the tests hold against each other:
//! the QR (Benettin–Shimada–Nagashima) spectrum of the tangent flow of
//! [`crate::flow`]; for a periodic orbit, `ln|μ| / T` of the multipliers of
//! its monodromy matrix (Newton-refined on the Poincaré section x1 = 0,
//! x2 > 0); and the two-trajectory estimate of the largest exponent on the
//! exact flow, which sees the jump of f without any tangent at all.
//!
//! Layout: `spectrum.rs` holds the exponent estimators, `periodic.rs` the
//! Newton periodic orbits and the period detection on the section,
//! `classify.rs` the classification of the flow and of the map; the shared
//! configuration, thresholds and seeded starts are here.

use serde::Serialize;

mod classify;
mod periodic;
mod spectrum;
#[cfg(test)]
#[allow(clippy::needless_range_loop)] // loops over the three states read best indexed
mod tests;

pub use classify::{
    Classification, FLOW_PERIOD_TOL, MAP_PERIOD_TOL, OrbitClass, TORUS_TOL, classify_flow,
    classify_map,
};
pub use periodic::{
    ConditionalFloquet, Multiplier, PeriodicOrbit, conditional_floquet, detect_period,
    periodic_orbit, section_scale,
};
pub use spectrum::{
    conditional_spectrum, conditional_step, conditional_two_trajectory, error_tangent_modes,
    flow_spectrum, kaplan_yorke, lyapunov_spectrum, two_trajectory_exponent,
};

/// Largest exponent (per time unit) above which a bounded, aperiodic orbit
/// counts as chaotic. The estimators' spread on periodic orbits over the
/// default horizon is below 1e-3.
pub const CHAOS_MIN_EXPONENT: f64 = 0.01;
/// Longest period (returns to the section) looked for.
pub const MAX_PERIOD_K: usize = 32;

/// Horizons and step of the exponent estimators (time units).
#[derive(Clone, Copy, Debug, Serialize)]
pub struct SpectrumConfig {
    /// How often the exact flow looks at the state (it does not change
    /// the answer, only the work per crossing).
    pub h: f64,
    /// Time units run before anything is measured.
    pub transient: f64,
    /// Time units of the record the exponents are measured over (the
    /// classification may follow the orbit further, up to `max_duration`).
    pub duration: f64,
    /// QR re-orthonormalisation interval.
    pub renorm: f64,
    /// The classification's cap (time units of record): an orbit that is
    /// neither converged to a cycle nor chaotic with confidence after
    /// `duration` is followed, block by block, up to this long.
    pub max_duration: f64,
}

/// Default [`SpectrumConfig::max_duration`]: enough for a cycle whose
/// multiplier is 0.995 (period about 26) to close from 0.1 away to the
/// section tolerance, about 60 000 time units.
pub const MAX_RECORD: f64 = 200_000.0;

/// Blocks the minimum record is cut into for the exponent's confidence.
pub const CONFIDENCE_BLOCKS: usize = 8;

/// A chaotic verdict needs the largest exponent's block mean this many
/// standard errors above [`CHAOS_MIN_EXPONENT`].
pub const CHAOS_SIGMAS: f64 = 3.0;

impl Default for SpectrumConfig {
    fn default() -> Self {
        SpectrumConfig {
            h: 0.05,
            transient: 500.0,
            duration: 2000.0,
            renorm: 1.0,
            max_duration: MAX_RECORD,
        }
    }
}

/// Starts used by the tool's checks and by `chaomask orbit`: the key's
/// initial state (or (0.1, 0, 0)) plus a seeded uniform offset of ±0.1 in
/// each state; start 0 is the base itself.
pub fn seeded_starts(base: [f64; 3], n: usize, seed: u64) -> Vec<[f64; 3]> {
    // SplitMix64: small, seeded, no dependency on an RNG crate.
    let mut s = seed;
    let mut next = move || {
        s = s.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = s;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..n)
        .map(|i| {
            if i == 0 {
                base
            } else {
                base.map(|b| b + 0.2 * next() - 0.1)
            }
        })
        .collect()
}
