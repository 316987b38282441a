//! Where the chaos is: `orbit` (classify a key's orbit), `bifurcation`
//! (Poincaré points and the largest exponent against one parameter) and
//! `lyapunov-map` (the largest exponent over two parameters). All on the
//! exact event-located flow with saltation ([`chaomask_core::orbit`]).
//!
//! # Layout
//! - [`mod@orbit`]: `orbit`, its flags and report.
//! - [`mod@bifurcation`]: `bifurcation`, its flags and report.
//! - [`mod@lyapunov_map`]: `lyapunov-map`, its flags and summary.
//! - [`mod@heat`]: the heat-map picture `lyapunov-map` draws.
//! - [`mod@axis`]: a parameter axis `NAME:FROM:TO` and the knob it turns.
//! - [`mod@column`]: one parameter point classified, as both sweeps need it.
//!
//! Here: the range checks and number format they share (progress:
//! [`chaomask_cli::Progress`]).

mod axis;
mod bifurcation;
mod column;
mod heat;
mod lyapunov_map;
mod orbit;

use anyhow::{Result, bail};

pub use bifurcation::{BifurcationArgs, bifurcation};
pub use lyapunov_map::{LyapunovMapArgs, lyapunov_map};
pub use orbit::{OrbitArgs, orbit};

fn check_span(name: &str, v: f64, lo: f64, hi: f64) -> Result<f64> {
    if !(v.is_finite() && v >= lo && v <= hi) {
        bail!("{name} = {v} must lie in [{lo}, {hi}]");
    }
    Ok(v)
}

fn short(v: f64) -> String {
    if v.abs() >= 1000.0 {
        format!("{:.4}k", v / 1000.0)
    } else {
        format!("{v}")
    }
}
