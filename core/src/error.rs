//! The one error type of `chaomask-core`.

use thiserror::Error;

/// What the core refuses or runs into.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum CoreError {
    /// A preset name [`crate::Params::preset`] does not know.
    #[error("unknown preset `{name}` (known: {known})")]
    UnknownPreset {
        /// The name given.
        name: String,
        /// The known names, comma-separated.
        known: String,
    },
    /// A parameter name [`crate::Params::perturbed`] does not know.
    #[error(
        "unknown parameter `{name}` (known: a_neg or a, a_pos, b, c, u_neg or u1, u_pos or u0)"
    )]
    UnknownParameter {
        /// The name given.
        name: String,
    },
    /// A value that must be finite is not (NaN or infinite).
    #[error("{what} is {value}, which is not a finite number")]
    NonFinite {
        /// What the value is (`parameter b`, …).
        what: String,
        /// The value.
        value: f64,
    },
    /// A circuit string [`crate::Circuit::parse`] refuses.
    #[error("bad circuit `{input}`: {why}")]
    BadCircuit {
        /// The string given.
        input: String,
        /// What is wrong with it.
        why: String,
    },
    /// A key file that does not parse, or whose initial state or
    /// `carrier_nu` is out of range.
    #[error("bad key file: {why}")]
    BadKey {
        /// What is wrong with it.
        why: String,
    },
    /// A setting or argument outside the range its computation accepts.
    #[error("{what} = {value} is out of range: {why}")]
    OutOfRange {
        /// What the value is (`step h`, …).
        what: String,
        /// The value.
        value: f64,
        /// The range it must be in, or why it is refused.
        why: String,
    },
    /// The free master has no positive Lyapunov exponent
    /// ([`crate::lyapunov::require_chaotic`]).
    #[error(
        "the free master is not chaotic for these parameters: {why} (largest Lyapunov exponent {lyapunov:.4} per time unit)"
    )]
    NotChaotic {
        /// What the motion does instead.
        why: String,
        /// The largest Lyapunov exponent found, per time unit.
        lyapunov: f64,
    },
    /// A trajectory left every bound (or became NaN).
    #[error(
        "the master diverged (|x| = {norm:.3e} at T = {t:.2}): these parameters have no bounded attractor"
    )]
    Diverged {
        /// When, in time units (or the end of the run that found it).
        t: f64,
        /// The size past the bound: a state's or an error's norm, or an
        /// RMS.
        norm: f64,
    },
    /// A text frame that cannot be built or read ([`crate::text`]).
    #[error("text frame: {why}")]
    BadText {
        /// What is wrong with it.
        why: String,
    },
}
