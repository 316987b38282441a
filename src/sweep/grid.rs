//! The grid: axes, their values, the points and the run seeds.

use anyhow::Result;
use chaomask_core::Params;
use chaomask_core::link::MaskState;

/// Axis names in the order the CSV lists them.
pub(super) const AXES: [&str; 14] = [
    "snr_masked",
    "snr_sync",
    "snr_both",
    "beta",
    "sigma",
    "level_db",
    "mask",
    "bits",
    "mismatch",
    "mismatch_param",
    "carrier_hz",
    "wire",
    "bits_per_symbol",
    "coding",
];

#[derive(Clone, Debug, PartialEq)]
pub(super) enum Value {
    Num(f64),
    Word(String),
}

impl Value {
    pub(super) fn text(&self) -> String {
        match self {
            Value::Num(v) if v.is_infinite() => "inf".into(),
            Value::Num(v) => format!("{v}"),
            Value::Word(w) => w.clone(),
        }
    }
    pub(super) fn num(&self) -> f64 {
        match self {
            Value::Num(v) => *v,
            Value::Word(_) => f64::NAN,
        }
    }
}

#[derive(Clone, Debug)]
pub(super) struct Axis {
    pub(super) name: &'static str,
    pub(super) values: Vec<Value>,
}

pub(super) fn parse_axis(s: &str) -> Result<Axis> {
    let (name, vals) = s.split_once('=').ok_or_else(|| {
        anyhow::anyhow!("bad axis `{s}`: expected NAME=VALUES, e.g. snr_masked=0:80:5")
    })?;
    let name = AXES
        .iter()
        .find(|a| **a == name.trim())
        .copied()
        .ok_or_else(|| {
            anyhow::anyhow!(
                "bad axis `{s}`: unknown name `{name}` (known: {})",
                AXES.join(", ")
            )
        })?;
    let bad = |why: String| anyhow::anyhow!("bad axis `{s}`: {why}");
    let words = matches!(name, "mask" | "mismatch_param" | "wire" | "coding");
    let values: Vec<Value> = if words {
        vals.split(',')
            .map(|w| w.trim().to_string())
            .filter(|w| !w.is_empty())
            .map(Value::Word)
            .collect()
    } else if vals.matches(':').count() == 2 {
        let p: Vec<&str> = vals.split(':').collect();
        let f = |t: &str| -> Result<f64> {
            let v: f64 = t
                .trim()
                .parse()
                .map_err(|_| bad(format!("`{t}` is not a number")))?;
            if !v.is_finite() {
                return Err(bad(format!("range bound `{t}` must be finite")));
            }
            Ok(v)
        };
        let (a, b, st) = (f(p[0])?, f(p[1])?, f(p[2])?);
        if st == 0.0 || (b - a) * st < 0.0 {
            return Err(bad(format!("step {st} does not go from {a} to {b}")));
        }
        let n = ((b - a) / st + 1e-9).floor() as usize + 1;
        if n > 100_000 {
            return Err(bad(format!("{n} values is too many")));
        }
        // Round away the float noise of a + i * step (0.030000000000000002).
        (0..n)
            .map(|i| Value::Num(((a + st * i as f64) * 1e9).round() / 1e9 + 0.0))
            .collect()
    } else {
        vals.split(',')
            .map(str::trim)
            .filter(|t| !t.is_empty())
            .map(|t| {
                if t == "inf" {
                    Ok(Value::Num(f64::INFINITY))
                } else {
                    let v: f64 = t
                        .parse()
                        .map_err(|_| bad(format!("`{t}` is not a number")))?;
                    if v.is_nan() {
                        return Err(bad("NaN is not a value".into()));
                    }
                    Ok(Value::Num(v))
                }
            })
            .collect::<Result<_>>()?
    };
    if values.is_empty() {
        return Err(bad("no values".into()));
    }
    for v in &values {
        match (name, v) {
            ("mask", Value::Word(w)) if MaskState::parse(w).is_none() => {
                return Err(bad(format!("mask `{w}` is not x1 or x3")));
            }
            ("wire", Value::Word(w)) if w != "f32" && w != "f64" => {
                return Err(bad(format!("wire `{w}` is not f32 or f64")));
            }
            ("coding", Value::Word(w)) if w != "on" && w != "off" => {
                return Err(bad(format!("coding `{w}` is not on or off")));
            }
            ("bits_per_symbol", Value::Num(b))
                if !(b.fract() == 0.0
                    && (1.0..=f64::from(chaomask_core::payload::MAX_BITS_PER_SYMBOL))
                        .contains(b)) =>
            {
                return Err(bad(format!(
                    "bits per symbol {b} must be a whole number from 1 to {}",
                    chaomask_core::payload::MAX_BITS_PER_SYMBOL
                )));
            }
            ("mismatch_param", Value::Word(w)) if Params::PAPER.perturbed(w, 0.0).is_err() => {
                return Err(bad(format!(
                    "parameter `{w}` is not one of a, a_pos, b, c, u0, u1"
                )));
            }
            ("bits", Value::Num(b)) if !(b.fract() == 0.0 && (2.0..=32.0).contains(b)) => {
                return Err(bad(format!("bits {b} must be a whole number from 2 to 32")));
            }
            ("carrier_hz", Value::Num(f)) if !(f.is_finite() && *f > 0.0) => {
                return Err(bad(format!("carrier {f} Hz must be positive")));
            }
            // The header's bound on a design (channel::Header::validate).
            ("sigma", Value::Num(v)) if !(v.is_finite() && *v > 0.0 && *v <= 100.0) => {
                return Err(bad(format!(
                    "sigma {v} must be positive and at most 100 (per time unit)"
                )));
            }
            ("beta" | "level_db" | "mismatch", Value::Num(v)) if !v.is_finite() => {
                return Err(bad(format!("{v} must be finite")));
            }
            _ => {}
        }
    }
    Ok(Axis { name, values })
}

/// One grid point: every axis's value (swept or default).
#[derive(Clone, Debug)]
pub(super) struct Point {
    pub(super) snr_masked: f64,
    pub(super) snr_sync: f64,
    /// `None`: the gain designed for the point's time scale.
    pub(super) beta: Option<f64>,
    /// The receiver's design decay rate (`chaomask-rx --sigma`); `None`:
    /// the one the transmitter sized its lead-in for.
    pub(super) sigma: Option<f64>,
    pub(super) level_db: f64,
    pub(super) mask: MaskState,
    pub(super) bits: Option<u8>,
    pub(super) mismatch: f64,
    pub(super) mismatch_param: String,
    pub(super) carrier_hz: f64,
    /// The pairs cross an f64 wire (else f32).
    pub(super) wire_f64: bool,
    /// A digital payload of this many bits per PAM symbol instead of the
    /// message WAV.
    pub(super) bits_per_symbol: Option<u8>,
    /// The payload's RS code and interleaver (else the bytes straight
    /// into PAM labels).
    pub(super) coding: bool,
}

pub(super) fn point(axes: &[Axis], idx: usize) -> (Point, Vec<String>) {
    let mut p = Point {
        snr_masked: f64::INFINITY,
        snr_sync: f64::INFINITY,
        beta: None,
        sigma: None,
        level_db: -30.0,
        mask: MaskState::X1,
        bits: None,
        mismatch: 0.0,
        mismatch_param: "c".into(),
        carrier_hz: 1000.0,
        wire_f64: false,
        bits_per_symbol: None,
        coding: true,
    };
    let mut rest = idx;
    let mut labels = Vec::new();
    // Last axis varies fastest.
    let mut picks = vec![0; axes.len()];
    for (i, a) in axes.iter().enumerate().rev() {
        picks[i] = rest % a.values.len();
        rest /= a.values.len();
    }
    for (a, &k) in axes.iter().zip(&picks) {
        let v = &a.values[k];
        labels.push(v.text());
        match a.name {
            "snr_masked" => p.snr_masked = v.num(),
            "snr_sync" => p.snr_sync = v.num(),
            "snr_both" => {
                p.snr_masked = v.num();
                p.snr_sync = v.num();
            }
            "beta" => p.beta = Some(v.num()),
            "sigma" => p.sigma = Some(v.num()),
            "level_db" => p.level_db = v.num(),
            "mask" => p.mask = MaskState::parse(&v.text()).expect("validated"),
            "bits" => p.bits = Some(v.num() as u8),
            "mismatch" => p.mismatch = v.num(),
            "mismatch_param" => p.mismatch_param = v.text(),
            "carrier_hz" => p.carrier_hz = v.num(),
            "wire" => p.wire_f64 = v.text() == "f64",
            "bits_per_symbol" => p.bits_per_symbol = Some(v.num() as u8),
            "coding" => p.coding = v.text() == "on",
            _ => unreachable!("validated axis"),
        }
    }
    (p, labels)
}
