//! The one error type of `chaomask-core`.

use thiserror::Error;

#[derive(Debug, Error, Clone, PartialEq)]
pub enum CoreError {
    #[error("unknown preset `{name}` (known: {known})")]
    UnknownPreset { name: String, known: String },
    #[error("unknown parameter `{name}` (known: a, a_pos, b, c, u0, u1)")]
    UnknownParameter { name: String },
    #[error("{what} is {value}, which is not a finite number")]
    NonFinite { what: String, value: f64 },
    #[error("bad circuit `{input}`: {why}")]
    BadCircuit { input: String, why: String },
    #[error("bad key file: {why}")]
    BadKey { why: String },
    #[error("{what} = {value} is out of range: {why}")]
    OutOfRange {
        what: String,
        value: f64,
        why: String,
    },
    #[error(
        "the free master is not chaotic for these parameters: {why} (largest Lyapunov exponent {lyapunov:.4} per time unit)"
    )]
    NotChaotic { why: String, lyapunov: f64 },
    #[error(
        "the master diverged (|x| = {norm:.3e} at T = {t:.2}): these parameters have no bounded attractor"
    )]
    Diverged { t: f64, norm: f64 },
    #[error("text frame: {why}")]
    BadText { why: String },
}
