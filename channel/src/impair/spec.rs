//! The spec text: [`ImpairSpec`]'s parser (`FromStr`) and canonical printer
//! (`Display`), and the errors a spec, or a chain built from one, is
//! rejected with ([`ImpairError`], [`ImpairErrorKind`]).

use std::fmt;
use std::str::FromStr;

use thiserror::Error;

use super::{
    ImpairSpec, MAX_DELAY_SAMPLES, MAX_SPEC_LEN, MAX_STAGES, PacketImpairments, PerSignal,
    SampleImpairment,
};

const NAMES: &str = "awgn, quantize, gain, dc, delay, lowpass, loss, reorder, duplicate";

/// Why a spec or one of its parts was rejected.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ImpairError {
    /// One `;`-separated part is bad.
    #[error("bad impairment {part:?}: {kind}")]
    Part {
        /// The part as written.
        part: String,
        /// What is wrong with it.
        kind: ImpairErrorKind,
    },
    /// An empty part (a doubled, leading or trailing `;`).
    #[error(
        "impairment spec {spec:?} has an empty part at position {index} (a doubled, leading or trailing `;`); write parts as name:args separated by `;`, or `none`"
    )]
    EmptyPart {
        /// The whole spec.
        spec: String,
        /// The empty part's position among the parts, from 0.
        index: usize,
    },
    /// A spec longer than [`MAX_SPEC_LEN`].
    #[error("impairment spec is {len} bytes long; at most {max} are accepted")]
    TooLong {
        /// The spec's length, in bytes.
        len: usize,
        /// The limit, in bytes.
        max: usize,
    },
    /// More sample impairments than [`MAX_STAGES`].
    #[error("impairment spec has {count} sample impairments; at most {max} are accepted")]
    TooManyStages {
        /// Sample impairments in the spec.
        count: usize,
        /// The limit.
        max: usize,
    },
    /// Packet impairment rates that add up to more than 100%.
    #[error(
        "loss + reorder + duplicate is {total}%; they are exclusive fates of one datagram, so they must add up to at most 100%"
    )]
    PacketTotal {
        /// The sum, in percent.
        total: f64,
    },
}

/// The reason inside [`ImpairError::Part`].
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ImpairErrorKind {
    /// A name that is no impairment.
    #[error("unknown impairment {name:?}; known: {NAMES}")]
    UnknownName {
        /// The name as written.
        name: String,
    },
    /// An impairment written without its value.
    #[error("needs a value, e.g. {example}")]
    MissingValue {
        /// A valid example of the part.
        example: &'static str,
    },
    /// A key other than `sync`, `masked` or `both`.
    #[error("unknown key {key:?}; use sync=, masked= or both=")]
    UnknownKey {
        /// The key as written.
        key: String,
    },
    /// A signal given a value twice.
    #[error("{key} is given twice (both= sets sync and masked); give each signal once")]
    DuplicateKey {
        /// The signal, `sync` or `masked`.
        key: &'static str,
    },
    /// An item in a key list that is not `key=value`.
    #[error("expected key=value, got {item:?}")]
    ExpectedKeyValue {
        /// The item as written.
        item: String,
    },
    /// A value that does not parse as what the impairment takes.
    #[error("{text:?} is not {want}")]
    BadNumber {
        /// The value as written.
        text: String,
        /// What was expected, e.g. "a whole number of bits from 2 to 32 (or off)".
        want: &'static str,
    },
    /// A `quantize` bit count below 1.
    #[error("bits must be positive, got {bits}")]
    NegativeBits {
        /// The bit count given.
        bits: i64,
    },
    /// A `quantize` bit count above 32.
    #[error("{bits} bits is more than the maximum of 32")]
    TooManyBits {
        /// The bit count given.
        bits: i64,
    },
    /// A `quantize` bit count of 1 (a mid-tread quantiser needs 2).
    #[error("{bits} bits is too few; a mid-tread quantiser needs at least 2")]
    TooFewBits {
        /// The bit count given.
        bits: i64,
    },
    /// A `gain` of 0 or less.
    #[error("gain must be greater than 0, got {gain}")]
    NonPositiveGain {
        /// The gain given.
        gain: f64,
    },
    /// A negative `delay`.
    #[error("delay must be at least 0 samples, got {samples}")]
    NegativeDelay {
        /// The delay given, in samples.
        samples: f64,
    },
    /// A `delay` over [`MAX_DELAY_SAMPLES`].
    #[error("delay of {samples} samples is longer than the maximum of {max}")]
    DelayTooLong {
        /// The delay given, in samples.
        samples: f64,
        /// The limit, in samples.
        max: f64,
    },
    /// A `lowpass` cutoff of 0 Hz or less.
    #[error("cutoff must be greater than 0 Hz, got {hz} Hz")]
    NonPositiveCutoff {
        /// The cutoff given, in Hz.
        hz: f64,
    },
    /// A `lowpass` cutoff at or above half the sample rate.
    #[error(
        "cutoff {hz} Hz must be below half the sample rate ({nyquist} Hz); lower it or drop the lowpass"
    )]
    CutoffAboveNyquist {
        /// The cutoff given, in Hz.
        hz: f64,
        /// Half the sample rate, in Hz.
        nyquist: f64,
    },
    /// A packet rate written without its `%`.
    #[error("{name} takes a percentage, e.g. {name}:2%")]
    MissingPercent {
        /// The impairment, e.g. `loss`.
        name: &'static str,
    },
    /// A packet rate outside 0..=100%.
    #[error("{name} must be between 0% and 100%, got {percent}%")]
    PercentOutOfRange {
        /// The impairment, e.g. `loss`.
        name: &'static str,
        /// The rate given, in percent.
        percent: f64,
    },
    /// A packet impairment given per-signal keys.
    #[error("{name} applies to whole datagrams; give one value, e.g. {name}:2%")]
    PerSignalPacket {
        /// The impairment, e.g. `loss`.
        name: &'static str,
    },
    /// A packet impairment given twice.
    #[error("{name} is given twice; give it once")]
    Repeated {
        /// The impairment, e.g. `loss`.
        name: &'static str,
    },
    /// An [`ImpairContext`](super::ImpairContext) field that the chain cannot use.
    #[error("needs context.{field} to be {want}, got {value}")]
    BadContext {
        /// The context field, e.g. `sample_rate`.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What the chain needs, e.g. "finite and > 0".
        want: &'static str,
    },
}

use ImpairErrorKind as K;

// ---------------------------------------------------------------- parsing

impl FromStr for ImpairSpec {
    type Err = ImpairError;

    fn from_str(s: &str) -> Result<Self, ImpairError> {
        if s.len() > MAX_SPEC_LEN {
            return Err(ImpairError::TooLong {
                len: s.len(),
                max: MAX_SPEC_LEN,
            });
        }
        let mut spec = ImpairSpec::default();
        let t = s.trim();
        if t.is_empty() || t == "none" {
            return Ok(spec);
        }
        let mut seen = [false; 3];
        for (index, part) in t.split(';').enumerate() {
            let part = part.trim();
            if part.is_empty() {
                return Err(ImpairError::EmptyPart {
                    spec: s.to_string(),
                    index,
                });
            }
            parse_part(part, &mut spec, &mut seen).map_err(|kind| ImpairError::Part {
                part: part.to_string(),
                kind,
            })?;
        }
        if spec.samples.len() > MAX_STAGES {
            return Err(ImpairError::TooManyStages {
                count: spec.samples.len(),
                max: MAX_STAGES,
            });
        }
        spec.packet.validate()?;
        Ok(spec)
    }
}

fn parse_part(part: &str, spec: &mut ImpairSpec, seen: &mut [bool; 3]) -> Result<(), K> {
    let (name, args) = match part.split_once(':') {
        Some((n, a)) => (n.trim(), Some(a.trim()).filter(|a| !a.is_empty())),
        None => (part, None),
    };
    let stage = match name {
        "awgn" => SampleImpairment::Awgn(per_signal(
            args,
            "awgn:both=30dB",
            f64::INFINITY,
            parse_snr,
        )?),
        "quantize" => {
            SampleImpairment::Quantize(per_signal(args, "quantize:12", None, parse_bits)?)
        }
        "gain" => SampleImpairment::Gain(per_signal(args, "gain:0.98", 1.0, parse_gain)?),
        "dc" => SampleImpairment::Dc(per_signal(args, "dc:0.01", 0.0, parse_dc)?),
        "delay" => SampleImpairment::Delay(per_signal(args, "delay:3.5", 0.0, parse_delay)?),
        "lowpass" => {
            SampleImpairment::Lowpass(per_signal(args, "lowpass:4000Hz", None, parse_cutoff)?)
        }
        "loss" | "reorder" | "duplicate" => {
            let (i, name, field) = match name {
                "loss" => (0, "loss", &mut spec.packet.loss),
                "reorder" => (1, "reorder", &mut spec.packet.reorder),
                _ => (2, "duplicate", &mut spec.packet.duplicate),
            };
            if std::mem::replace(&mut seen[i], true) {
                return Err(K::Repeated { name });
            }
            *field = parse_percent(name, args)?;
            return Ok(());
        }
        _ => {
            return Err(K::UnknownName {
                name: name.to_string(),
            });
        }
    };
    spec.samples.push(stage);
    Ok(())
}

/// `value` for both signals, or `key=value,...` with the rest at `default`.
fn per_signal<T: Copy>(
    args: Option<&str>,
    example: &'static str,
    default: T,
    parse: fn(&str) -> Result<T, K>,
) -> Result<PerSignal<T>, K> {
    let args = args.ok_or(K::MissingValue { example })?;
    if !args.contains('=') {
        return Ok(PerSignal::both(parse(args)?));
    }
    let mut set: [Option<T>; 2] = [None, None];
    for item in args.split(',') {
        let item = item.trim();
        let (key, value) = item.split_once('=').ok_or_else(|| K::ExpectedKeyValue {
            item: item.to_string(),
        })?;
        let value = value.trim();
        if value.is_empty() {
            return Err(K::MissingValue { example });
        }
        let slots: &[usize] = match key.trim() {
            "sync" => &[0],
            "masked" => &[1],
            "both" => &[0, 1],
            other => {
                return Err(K::UnknownKey {
                    key: other.to_string(),
                });
            }
        };
        let v = parse(value)?;
        for &i in slots {
            if set[i].replace(v).is_some() {
                return Err(K::DuplicateKey {
                    key: ["sync", "masked"][i],
                });
            }
        }
    }
    Ok(PerSignal {
        sync: set[0].unwrap_or(default),
        masked: set[1].unwrap_or(default),
    })
}

/// `text` without a case-insensitive `unit` suffix, trimmed.
fn strip_unit<'a>(text: &'a str, unit: &str) -> &'a str {
    let cut = text.len().saturating_sub(unit.len());
    match (text.get(..cut), text.get(cut..)) {
        (Some(head), Some(tail)) if tail.eq_ignore_ascii_case(unit) => head.trim_end(),
        _ => text,
    }
}

fn number(text: &str, want: &'static str) -> Result<f64, K> {
    match text.parse::<f64>() {
        Ok(v) if !v.is_nan() => Ok(v),
        _ => Err(K::BadNumber {
            text: text.to_string(),
            want,
        }),
    }
}

fn finite(text: &str, want: &'static str) -> Result<f64, K> {
    let v = number(text, want)?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(K::BadNumber {
            text: text.to_string(),
            want,
        })
    }
}

/// Lowest SNR an `awgn` stage takes: noise 10^6 times the signal's
/// power. Below it nothing of the signal is left to measure (at
/// −1000 dB a receiver only scores clipping).
pub const MIN_SNR_DB: f64 = -60.0;

fn parse_snr(text: &str) -> Result<f64, K> {
    const WANT: &str = "an SNR in dB from -60dB up (e.g. 30dB), or inf";
    let v = number(strip_unit(text, "dB"), WANT)?;
    if v < MIN_SNR_DB {
        return Err(K::BadNumber {
            text: text.to_string(),
            want: WANT,
        });
    }
    Ok(v)
}

fn parse_bits(text: &str) -> Result<Option<u8>, K> {
    if text.eq_ignore_ascii_case("off") {
        return Ok(None);
    }
    let bits: i64 = text.parse().map_err(|_| K::BadNumber {
        text: text.to_string(),
        want: "a whole number of bits from 2 to 32 (or off)",
    })?;
    match bits {
        ..0 => Err(K::NegativeBits { bits }),
        0..2 => Err(K::TooFewBits { bits }),
        33.. => Err(K::TooManyBits { bits }),
        _ => Ok(Some(bits as u8)),
    }
}

fn parse_gain(text: &str) -> Result<f64, K> {
    let gain = finite(text, "a finite gain > 0")?;
    if gain <= 0.0 {
        return Err(K::NonPositiveGain { gain });
    }
    Ok(gain)
}

fn parse_dc(text: &str) -> Result<f64, K> {
    finite(text, "a finite offset")
}

fn parse_delay(text: &str) -> Result<f64, K> {
    let samples = finite(text, "a finite delay in samples")?;
    if samples < 0.0 {
        return Err(K::NegativeDelay { samples });
    }
    if samples > MAX_DELAY_SAMPLES {
        return Err(K::DelayTooLong {
            samples,
            max: MAX_DELAY_SAMPLES,
        });
    }
    Ok(samples + 0.0) // -0 becomes +0
}

fn parse_cutoff(text: &str) -> Result<Option<f64>, K> {
    if text.eq_ignore_ascii_case("off") {
        return Ok(None);
    }
    let hz = finite(
        strip_unit(text, "Hz"),
        "a cutoff in Hz (e.g. 4000Hz) or off",
    )?;
    if hz <= 0.0 {
        return Err(K::NonPositiveCutoff { hz });
    }
    Ok(Some(hz))
}

fn parse_percent(name: &'static str, args: Option<&str>) -> Result<f64, K> {
    let args = args.ok_or(K::MissingPercent { name })?;
    if args.contains('=') {
        return Err(K::PerSignalPacket { name });
    }
    let text = args.strip_suffix('%').ok_or(K::MissingPercent { name })?;
    let percent = finite(text.trim_end(), "a percentage (e.g. 2%)")?;
    if !(0.0..=100.0).contains(&percent) {
        return Err(K::PercentOutOfRange { name, percent });
    }
    Ok(percent + 0.0)
}

// ---------------------------------------------------------------- display

impl fmt::Display for ImpairSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.is_empty() {
            return f.write_str("none");
        }
        let mut sep = "";
        for stage in &self.samples {
            write!(f, "{sep}{stage}")?;
            sep = ";";
        }
        let p = &self.packet;
        for (name, percent) in [
            ("loss", p.loss),
            ("reorder", p.reorder),
            ("duplicate", p.duplicate),
        ] {
            if percent != 0.0 {
                write!(f, "{sep}{name}:{percent}%")?;
                sep = ";";
            }
        }
        Ok(())
    }
}

impl fmt::Display for SampleImpairment {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fn db(v: &f64) -> String {
            if v.is_infinite() {
                "inf".into()
            } else {
                format!("{v}dB")
            }
        }
        fn plain(v: &f64) -> String {
            v.to_string()
        }
        fn bits(v: &Option<u8>) -> String {
            v.map_or("off".into(), |b| b.to_string())
        }
        fn hz(v: &Option<f64>) -> String {
            v.map_or("off".into(), |h| format!("{h}Hz"))
        }
        match self {
            SampleImpairment::Awgn(p) => write_per_signal(f, "awgn", p, f64::INFINITY, db),
            SampleImpairment::Quantize(p) => write_per_signal(f, "quantize", p, None, bits),
            SampleImpairment::Gain(p) => write_per_signal(f, "gain", p, 1.0, plain),
            SampleImpairment::Dc(p) => write_per_signal(f, "dc", p, 0.0, plain),
            SampleImpairment::Delay(p) => write_per_signal(f, "delay", p, 0.0, plain),
            SampleImpairment::Lowpass(p) => write_per_signal(f, "lowpass", p, None, hz),
        }
    }
}

fn write_per_signal<T: PartialEq>(
    f: &mut fmt::Formatter<'_>,
    name: &str,
    p: &PerSignal<T>,
    default: T,
    value: fn(&T) -> String,
) -> fmt::Result {
    if p.sync == p.masked {
        return write!(f, "{name}:{}", value(&p.sync));
    }
    write!(f, "{name}:")?;
    let mut sep = "";
    for (key, v) in [("sync", &p.sync), ("masked", &p.masked)] {
        if *v != default {
            write!(f, "{sep}{key}={}", value(v))?;
            sep = ",";
        }
    }
    Ok(())
}

impl fmt::Display for PacketImpairments {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        ImpairSpec {
            samples: Vec::new(),
            packet: *self,
        }
        .fmt(f)
    }
}
