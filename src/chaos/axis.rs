//! A parameter axis `NAME:FROM:TO` ([`parse_axis`]) and the [`Knob`] it
//! turns: a model parameter or a circuit component.

use anyhow::{Result, bail};
use chaomask_core::{Circuit, Params};

/// One parameter by name: the model's (a, b, c, u0, u1, a_pos) or a
/// circuit component (R, Rv, R1, R2 in ohms, Vd in volts; the others
/// keep the base circuit's values).
#[derive(Clone, Copy, Debug)]
pub(super) enum Knob {
    Model(&'static str),
    Circuit(&'static str),
}

impl Knob {
    fn parse(s: &str) -> Result<Knob> {
        Ok(match s {
            "a" | "a_neg" => Knob::Model("a"),
            "b" => Knob::Model("b"),
            "c" => Knob::Model("c"),
            "u0" | "u_pos" => Knob::Model("u0"),
            "u1" | "u_neg" => Knob::Model("u1"),
            "a_pos" => Knob::Model("a_pos"),
            "R" | "r" => Knob::Circuit("R"),
            "Rv" | "rv" => Knob::Circuit("Rv"),
            "R1" | "r1" => Knob::Circuit("R1"),
            "R2" | "r2" => Knob::Circuit("R2"),
            "Vd" | "vd" => Knob::Circuit("Vd"),
            other => bail!(
                "unknown parameter `{other}` (model: a, b, c, u0, u1, a_pos; circuit: R, Rv, R1, R2, Vd)"
            ),
        })
    }
    pub(super) fn name(&self) -> &'static str {
        match self {
            Knob::Model(n) | Knob::Circuit(n) => n,
        }
    }
    pub(super) fn unit(&self) -> &'static str {
        match self {
            Knob::Model(_) => "",
            Knob::Circuit("Vd") => " (V)",
            Knob::Circuit(_) => " (ohm)",
        }
    }
    /// The base point's value of this knob.
    pub(super) fn value(&self, p: &Params, c: &Circuit) -> f64 {
        match self {
            Knob::Model("a") => p.a_neg,
            Knob::Model("b") => p.b,
            Knob::Model("c") => p.c,
            Knob::Model("u0") => p.u_pos,
            Knob::Model("u1") => p.u_neg,
            Knob::Model(_) => p.a_pos,
            Knob::Circuit("R") => c.r,
            Knob::Circuit("Rv") => c.rv,
            Knob::Circuit("R1") => c.r1,
            Knob::Circuit("R2") => c.r2,
            Knob::Circuit(_) => c.vd,
        }
    }
    pub(super) fn set(&self, p: &mut Params, c: &mut Circuit, v: f64) {
        match self {
            Knob::Model("a") => p.a_neg = v,
            Knob::Model("b") => p.b = v,
            Knob::Model("c") => p.c = v,
            Knob::Model("u0") => p.u_pos = v,
            Knob::Model("u1") => p.u_neg = v,
            Knob::Model(_) => p.a_pos = v,
            Knob::Circuit(n) => {
                match *n {
                    "R" => c.r = v,
                    "Rv" => c.rv = v,
                    "R1" => c.r1 = v,
                    "R2" => c.r2 = v,
                    _ => c.vd = v,
                }
                *p = c.params();
            }
        }
    }
}

/// `NAME:FROM:TO`.
pub(super) fn parse_axis(s: &str) -> Result<(Knob, f64, f64)> {
    let parts: Vec<&str> = s.split(':').collect();
    if parts.len() != 3 {
        bail!("axis `{s}` is not NAME:FROM:TO (e.g. c:-0.75:-0.55)");
    }
    let knob = Knob::parse(parts[0])?;
    let num = |t: &str| -> Result<f64> {
        let v = chaomask_core::params::parse_engineering(t)
            .map_err(|why| anyhow::anyhow!("axis `{s}`: `{t}`: {why}"))?;
        if !v.is_finite() {
            bail!("axis `{s}`: `{t}` is not finite");
        }
        Ok(v)
    };
    let (lo, hi) = (num(parts[1])?, num(parts[2])?);
    if lo == hi {
        bail!("axis `{s}`: FROM and TO are equal");
    }
    Ok((knob, lo, hi))
}
