//! Seeded channel impairments: what a real link does to a `[sync, masked]`
//! stream (noise, quantisation, gain and offset errors, delay, band-limiting)
//! and to the UDP datagrams that carry it (loss, reordering, duplication).
//!
//! Sans-IO: sample impairments are pure, stateful functions on slices
//! ([`Impairments::process`] works in place and allocates nothing), and packet
//! impairments only *decide* what should happen to each datagram
//! ([`PacketImpairer::fate`], or [`PacketScheduler`] to apply the decision);
//! a transport does the sending.
//!
//! # Spec syntax
//!
//! A spec is impairments separated by `;`, each `name[:args]`. Sample
//! impairments are applied in the order written; packet impairments are
//! collected into [`PacketImpairments`]. `none` (or an empty string) is the
//! clean channel. Whitespace around parts, keys and values is ignored.
//!
//! ```text
//! spec    = "none" | part { ";" part }
//! part    = name ":" args
//! args    = value                       (both signals)
//!         | key "=" value { "," key "=" value }
//! key     = "sync" | "masked" | "both"  (each signal at most once)
//! ```
//!
//! | impairment | value | a signal not named | meaning |
//! |---|---|---|---|
//! | `awgn` | SNR, `dB` suffix optional, or `inf` | `inf` (no noise) | additive white Gaussian noise at that SNR |
//! | `quantize` | bits, 2..=32, or `off` | `off` | uniform mid-tread quantiser over the context's full scale, clamped |
//! | `gain` | finite, > 0 | 1 | multiply |
//! | `dc` | finite | 0 | add an offset |
//! | `delay` | samples, 0..=[`MAX_DELAY_SAMPLES`], may be fractional | 0 | delay, zeros in front |
//! | `lowpass` | cutoff, `Hz` suffix optional, 0 < F < fs/2, or `off` | `off` | 4th-order Butterworth |
//! | `loss` | `P%`, 0..=100 | — | drop P% of datagrams |
//! | `reorder` | `P%`, 0..=100 | — | hold back P% of datagrams by 1..=[`MAX_REORDER_DELAY`] later ones |
//! | `duplicate` | `P%`, 0..=100 | — | send P% of datagrams twice |
//!
//! Packet impairments take one value (no keys), may each be given once, and
//! share one draw per datagram, so `loss + reorder + duplicate` must be at
//! most 100%; each rate is a fraction of *all* datagrams.
//!
//! Examples:
//!
//! ```text
//! awgn:30dB                                  both signals at 30 dB SNR
//! awgn:sync=40dB,masked=25                   different SNRs (dB is optional)
//! awgn:masked=20dB                           noise on the masked signal only
//! quantize:12;gain:0.98;dc:0.01              a 12-bit ADC with gain and offset error
//! delay:masked=0.5                           masked signal half a sample late
//! lowpass:4000Hz;awgn:both=30dB              band-limit, then receiver noise
//! loss:2%;reorder:1%;duplicate:0.5%          a lossy UDP path
//! ```
//!
//! # Semantics
//!
//! - **awgn**: the noise standard deviation is `rms / 10^(snr/20)`, where
//!   `rms` is [`ImpairContext::sync_rms`] or [`ImpairContext::masked_rms`]
//!   times the magnitude of every `gain` earlier in the chain. The power is a
//!   fixed parameter, not measured from the block, so block sizes cannot
//!   change the result. Each `awgn` stage and each signal has its own PRNG
//!   stream derived from the seed: changing the masked SNR (or adding a
//!   `gain`) leaves the sync noise realisation unchanged.
//! - **quantize:N**: codes `q = round((x - c) / fs * M)` clamped to `±M`,
//!   `M = 2^(N-1) - 1`, output `c + q * fs / M` (step `fs / M`), with `c = 0`
//!   and `fs = sync_full_scale` for sync, `c = masked_center` and
//!   `fs = masked_full_scale` for masked. `quantize:16` reproduces the WAV
//!   transport's [`pcm16_quantize`](crate::pcm16_quantize) exactly.
//! - **delay:S**: the integer part is a pure delay (exact); a fractional
//!   part uses a 6-tap (5th-order) Lagrange interpolator, with the
//!   fractional point between its middle taps when `S ≥ 2` and off-centre
//!   (still causal, total delay still exactly `S`) when `S < 2`. For a sine
//!   at frequency `f` the error is at most `2e-7` of the amplitude for
//!   `f ≤ fs/50`, `5e-5` for `f ≤ fs/20` and `2e-3` for `f ≤ fs/10`
//!   (measured by the tests over fractional parts 0.05..0.95 in both
//!   placements; about 1e-7, 2.2e-5, 1.3e-3). Centred, its gain is at most 1
//!   at every frequency; off-centre it rises towards fs/2, to at most 1.1
//!   for `1 ≤ S < 2` and 2.5 (at `S = 0.5`) for `S < 1`, so put broadband
//!   noise *after* a short fractional delay, or delay both signals by 2 more.
//! - **lowpass:F**: two RBJ biquads with `Q = 1/(2 cos(π/8))` and
//!   `1/(2 cos(3π/8))`, which is the bilinear transform (prewarped at F) of the
//!   analogue 4th-order Butterworth: `|H(f)|² = 1 / (1 + (tan(πf/fs) /
//!   tan(πF/fs))^8)`, -3 dB at F.
//!
//! State (filters, delay lines, PRNGs) lives in [`Impairments`], so a long
//! signal processed in blocks of any size gives bit-for-bit the output of one
//! call.
//!
//! # Example
//!
//! ```
//! use chaomask_channel::impair::{ImpairContext, ImpairSpec, Impairments, PacketFate,
//!                                PacketImpairer};
//!
//! let spec: ImpairSpec = "awgn:sync=40dB,masked=30dB;delay:3.5;loss:2%".parse().unwrap();
//! assert_eq!(spec.to_string(), "awgn:sync=40dB,masked=30dB;delay:3.5;loss:2%");
//!
//! let ctx = ImpairContext { sample_rate: 48_000.0, sync_rms: 1.0, masked_rms: 1.0,
//!                           sync_full_scale: 4.0, masked_center: 0.0, masked_full_scale: 4.0 };
//! let seed = 7;
//! let mut chain = Impairments::new(&spec, &ctx, seed).unwrap();
//! let mut pairs = vec![[1.0, -1.0]; 256];
//! chain.process(&mut pairs); // in place, no allocation
//! assert_eq!(pairs[0], [0.0, 0.0]); // the delay puts zeros in front
//!
//! let mut fates = PacketImpairer::new(spec.packet, seed).unwrap();
//! let dropped = (0..10_000).filter(|_| fates.fate() == PacketFate::Drop).count();
//! assert!((150..250).contains(&dropped));
//! ```

use std::fmt;
use std::str::FromStr;

use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use thiserror::Error;

/// Longest spec string accepted, in bytes.
pub const MAX_SPEC_LEN: usize = 4096;
/// Most sample impairments in one spec (each may own a delay line).
pub const MAX_STAGES: usize = 16;
/// Longest delay one `delay` stage may ask for, in samples.
pub const MAX_DELAY_SAMPLES: f64 = 1_000_000.0;
/// A reordered datagram is held back by 1..=this many later ones.
pub const MAX_REORDER_DELAY: u32 = 8;
/// Taps of the fractional-delay interpolator (a 5th-order Lagrange FIR).
pub const FRACTIONAL_DELAY_TAPS: usize = 6;

const NAMES: &str = "awgn, quantize, gain, dc, delay, lowpass, loss, reorder, duplicate";

/// One value for each of the two signals.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PerSignal<T> {
    pub sync: T,
    pub masked: T,
}

impl<T: Copy> PerSignal<T> {
    /// The same value for both signals.
    pub fn both(value: T) -> Self {
        PerSignal {
            sync: value,
            masked: value,
        }
    }

    fn as_array(&self) -> [T; 2] {
        [self.sync, self.masked]
    }
}

/// One sample-level impairment, as parsed. Values are the spec's units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SampleImpairment {
    /// SNR in dB; `f64::INFINITY` means no noise on that signal.
    Awgn(PerSignal<f64>),
    /// Bits (2..=32); `None` leaves that signal alone.
    Quantize(PerSignal<Option<u8>>),
    /// Linear gain (> 0).
    Gain(PerSignal<f64>),
    /// Offset added.
    Dc(PerSignal<f64>),
    /// Delay in samples (≥ 0, may be fractional).
    Delay(PerSignal<f64>),
    /// Cutoff in Hz; `None` leaves that signal unfiltered.
    Lowpass(PerSignal<Option<f64>>),
}

/// What to do to datagrams, in percent of all datagrams (0..=100 each, at
/// most 100 together).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PacketImpairments {
    /// Percent dropped.
    pub loss: f64,
    /// Percent held back by 1..=[`MAX_REORDER_DELAY`] later datagrams.
    pub reorder: f64,
    /// Percent sent twice.
    pub duplicate: f64,
}

/// A parsed impairment spec; see the [module docs](self) for the syntax.
/// `Display` prints a canonical spec that parses back to an equal value.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ImpairSpec {
    /// Sample impairments, applied in this order.
    pub samples: Vec<SampleImpairment>,
    pub packet: PacketImpairments,
}

impl ImpairSpec {
    /// True if the spec changes nothing (`none`).
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty() && self.packet == PacketImpairments::default()
    }
}

/// The signal parameters the impairments are relative to. Only the fields a
/// spec uses are checked: `sample_rate` for `lowpass`, the RMS values for
/// `awgn`, the full scales for `quantize`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImpairContext {
    /// Sample rate in Hz.
    pub sample_rate: f64,
    /// AC RMS (about its mean) of the clean sync signal; the AWGN reference.
    /// tx and the sweep pass the attractor's standard deviation.
    pub sync_rms: f64,
    /// AC RMS (about its mean) of the clean masked signal: x1's mean is
    /// nearly half its power and neither covers a message nor is hurt by
    /// white noise, so SNRs are counted against the fluctuation.
    pub masked_rms: f64,
    /// The sync quantiser covers `[-sync_full_scale, +sync_full_scale]`.
    pub sync_full_scale: f64,
    /// The masked quantiser covers `masked_center ± masked_full_scale`.
    pub masked_center: f64,
    pub masked_full_scale: f64,
}

/// Why a spec or one of its parts was rejected.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ImpairError {
    #[error("bad impairment {part:?}: {kind}")]
    Part { part: String, kind: ImpairErrorKind },
    #[error(
        "impairment spec {spec:?} has an empty part at position {index} (a doubled, leading or trailing `;`); write parts as name:args separated by `;`, or `none`"
    )]
    EmptyPart { spec: String, index: usize },
    #[error("impairment spec is {len} bytes long; at most {max} are accepted")]
    TooLong { len: usize, max: usize },
    #[error("impairment spec has {count} sample impairments; at most {max} are accepted")]
    TooManyStages { count: usize, max: usize },
    #[error(
        "loss + reorder + duplicate is {total}%; they are exclusive fates of one datagram, so they must add up to at most 100%"
    )]
    PacketTotal { total: f64 },
}

/// The reason inside [`ImpairError::Part`].
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ImpairErrorKind {
    #[error("unknown impairment {name:?}; known: {NAMES}")]
    UnknownName { name: String },
    #[error("needs a value, e.g. {example}")]
    MissingValue { example: &'static str },
    #[error("unknown key {key:?}; use sync=, masked= or both=")]
    UnknownKey { key: String },
    #[error("{key} is given twice (both= sets sync and masked); give each signal once")]
    DuplicateKey { key: &'static str },
    #[error("expected key=value, got {item:?}")]
    ExpectedKeyValue { item: String },
    #[error("{text:?} is not {want}")]
    BadNumber { text: String, want: &'static str },
    #[error("bits must be positive, got {bits}")]
    NegativeBits { bits: i64 },
    #[error("{bits} bits is more than the maximum of 32")]
    TooManyBits { bits: i64 },
    #[error("{bits} bits is too few; a mid-tread quantiser needs at least 2")]
    TooFewBits { bits: i64 },
    #[error("gain must be greater than 0, got {gain}")]
    NonPositiveGain { gain: f64 },
    #[error("delay must be at least 0 samples, got {samples}")]
    NegativeDelay { samples: f64 },
    #[error("delay of {samples} samples is longer than the maximum of {max}")]
    DelayTooLong { samples: f64, max: f64 },
    #[error("cutoff must be greater than 0 Hz, got {hz} Hz")]
    NonPositiveCutoff { hz: f64 },
    #[error(
        "cutoff {hz} Hz must be below half the sample rate ({nyquist} Hz); lower it or drop the lowpass"
    )]
    CutoffAboveNyquist { hz: f64, nyquist: f64 },
    #[error("{name} takes a percentage, e.g. {name}:2%")]
    MissingPercent { name: &'static str },
    #[error("{name} must be between 0% and 100%, got {percent}%")]
    PercentOutOfRange { name: &'static str, percent: f64 },
    #[error("{name} applies to whole datagrams; give one value, e.g. {name}:2%")]
    PerSignalPacket { name: &'static str },
    #[error("{name} is given twice; give it once")]
    Repeated { name: &'static str },
    #[error("needs context.{field} to be {want}, got {value}")]
    BadContext {
        field: &'static str,
        value: f64,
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

fn parse_snr(text: &str) -> Result<f64, K> {
    const WANT: &str = "an SNR in dB (e.g. 30dB) or inf";
    let v = number(strip_unit(text, "dB"), WANT)?;
    if v == f64::NEG_INFINITY {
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

// ---------------------------------------------------------------- samples

/// A built impairment chain with its state; see the [module docs](self).
#[derive(Debug, Clone)]
pub struct Impairments {
    stages: Vec<Stage>,
    seed: u64,
}

#[derive(Debug, Clone)]
enum Stage {
    /// Per signal: noise standard deviation and its PRNG; `None` = no noise.
    Awgn([Option<(f64, Xoshiro256PlusPlus)>; 2]),
    Quantize([Option<Quantizer>; 2]),
    Gain([f64; 2]),
    Dc([f64; 2]),
    Delay([Option<DelayLine>; 2]),
    Lowpass([Option<Butterworth4>; 2]),
}

impl Impairments {
    /// Build the sample part of `spec` (its packet part is ignored; see
    /// [`PacketImpairer`]). Fails if the spec needs a context field that is
    /// unusable, or a cutoff is not below `sample_rate / 2`.
    pub fn new(spec: &ImpairSpec, ctx: &ImpairContext, seed: u64) -> Result<Self, ImpairError> {
        if spec.samples.len() > MAX_STAGES {
            return Err(ImpairError::TooManyStages {
                count: spec.samples.len(),
                max: MAX_STAGES,
            });
        }
        let mut stages = Vec::with_capacity(spec.samples.len());
        // The AWGN reference follows the gain stages before it.
        let mut rms = [ctx.sync_rms, ctx.masked_rms];
        let mut awgn_index = 0u64;
        for imp in &spec.samples {
            let fail = |kind| ImpairError::Part {
                part: imp.to_string(),
                kind,
            };
            let stage = match imp {
                SampleImpairment::Awgn(snr) => {
                    let snr = snr.as_array();
                    let mut out = [None, None];
                    for s in 0..2 {
                        if snr[s].is_nan() || snr[s] == f64::NEG_INFINITY {
                            return Err(fail(K::BadNumber {
                                text: snr[s].to_string(),
                                want: "an SNR in dB (e.g. 30dB) or inf",
                            }));
                        }
                        if snr[s] == f64::INFINITY {
                            continue;
                        }
                        let field = ["sync_rms", "masked_rms"][s];
                        let base = [ctx.sync_rms, ctx.masked_rms][s];
                        if !(base.is_finite() && base >= 0.0) {
                            return Err(fail(K::BadContext {
                                field,
                                value: base,
                                want: "finite and ≥ 0",
                            }));
                        }
                        let sigma = rms[s] / 10f64.powf(snr[s] / 20.0);
                        let stream = 1 + 2 * awgn_index + s as u64;
                        out[s] = Some((sigma, stream_rng(seed, stream)));
                    }
                    awgn_index += 1;
                    Stage::Awgn(out)
                }
                SampleImpairment::Quantize(bits) => {
                    let scale = [ctx.sync_full_scale, ctx.masked_full_scale];
                    let center = [0.0, ctx.masked_center];
                    let mut out = [None, None];
                    for (s, b) in bits.as_array().into_iter().enumerate() {
                        let Some(b) = b else { continue };
                        if !(2..=32).contains(&b) {
                            return Err(fail(if b > 32 {
                                K::TooManyBits { bits: b.into() }
                            } else {
                                K::TooFewBits { bits: b.into() }
                            }));
                        }
                        if !(scale[s].is_finite() && scale[s] > 0.0) {
                            return Err(fail(K::BadContext {
                                field: ["sync_full_scale", "masked_full_scale"][s],
                                value: scale[s],
                                want: "finite and > 0",
                            }));
                        }
                        if !center[s].is_finite() {
                            return Err(fail(K::BadContext {
                                field: "masked_center",
                                value: center[s],
                                want: "finite",
                            }));
                        }
                        out[s] = Some(Quantizer {
                            center: center[s],
                            scale: scale[s],
                            max_code: ((1u64 << (b - 1)) - 1) as f64,
                        });
                    }
                    Stage::Quantize(out)
                }
                SampleImpairment::Gain(g) => {
                    let g = g.as_array();
                    for gain in g {
                        if !gain.is_finite() {
                            return Err(fail(K::BadNumber {
                                text: gain.to_string(),
                                want: "a finite gain > 0",
                            }));
                        }
                        if gain <= 0.0 {
                            return Err(fail(K::NonPositiveGain { gain }));
                        }
                    }
                    rms = [rms[0] * g[0], rms[1] * g[1]];
                    Stage::Gain(g)
                }
                SampleImpairment::Dc(d) => {
                    let d = d.as_array();
                    if let Some(bad) = d.iter().find(|v| !v.is_finite()) {
                        return Err(fail(K::BadNumber {
                            text: bad.to_string(),
                            want: "a finite offset",
                        }));
                    }
                    Stage::Dc(d)
                }
                SampleImpairment::Delay(d) => {
                    let mut out = [None, None];
                    for (s, samples) in d.as_array().into_iter().enumerate() {
                        if samples.is_nan() || samples < 0.0 {
                            return Err(fail(K::NegativeDelay { samples }));
                        }
                        if samples > MAX_DELAY_SAMPLES {
                            return Err(fail(K::DelayTooLong {
                                samples,
                                max: MAX_DELAY_SAMPLES,
                            }));
                        }
                        if samples > 0.0 {
                            out[s] = Some(DelayLine::new(samples));
                        }
                    }
                    Stage::Delay(out)
                }
                SampleImpairment::Lowpass(fc) => {
                    let mut out = [None, None];
                    for (s, hz) in fc.as_array().into_iter().enumerate() {
                        let Some(hz) = hz else { continue };
                        let fs = ctx.sample_rate;
                        if !(fs.is_finite() && fs > 0.0) {
                            return Err(fail(K::BadContext {
                                field: "sample_rate",
                                value: fs,
                                want: "finite and > 0",
                            }));
                        }
                        if hz.is_nan() || hz <= 0.0 {
                            return Err(fail(K::NonPositiveCutoff { hz }));
                        }
                        if hz >= fs / 2.0 {
                            return Err(fail(K::CutoffAboveNyquist {
                                hz,
                                nyquist: fs / 2.0,
                            }));
                        }
                        out[s] = Some(Butterworth4::new(hz, fs));
                    }
                    Stage::Lowpass(out)
                }
            };
            stages.push(stage);
        }
        Ok(Impairments { stages, seed })
    }

    /// Parse `spec` and build it: the one-liner for a CLI flag.
    pub fn from_spec(spec: &str, ctx: &ImpairContext, seed: u64) -> Result<Self, ImpairError> {
        Impairments::new(&spec.parse()?, ctx, seed)
    }

    /// The seed the noise streams were derived from (print it with results).
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// Impair `pairs` (`[sync, masked]`) in place, continuing from the state
    /// the previous call left. Allocates nothing.
    pub fn process(&mut self, pairs: &mut [[f64; 2]]) {
        for stage in &mut self.stages {
            stage.process(pairs);
        }
    }

    /// [`process`](Self::process) on a copy: the convenient, allocating form.
    pub fn apply(&mut self, pairs: &[[f64; 2]]) -> Vec<[f64; 2]> {
        let mut out = pairs.to_vec();
        self.process(&mut out);
        out
    }
}

impl Stage {
    fn process(&mut self, pairs: &mut [[f64; 2]]) {
        match self {
            Stage::Awgn(noise) => {
                for (s, n) in noise.iter_mut().enumerate() {
                    if let Some((sigma, rng)) = n {
                        for p in pairs.iter_mut() {
                            let z: f64 = rng.sample(StandardNormal);
                            p[s] += *sigma * z;
                        }
                    }
                }
            }
            Stage::Quantize(q) => {
                for (s, q) in q.iter().enumerate() {
                    if let Some(q) = q {
                        for p in pairs.iter_mut() {
                            p[s] = q.apply(p[s]);
                        }
                    }
                }
            }
            Stage::Gain(g) => {
                for p in pairs.iter_mut() {
                    p[0] *= g[0];
                    p[1] *= g[1];
                }
            }
            Stage::Dc(d) => {
                for p in pairs.iter_mut() {
                    p[0] += d[0];
                    p[1] += d[1];
                }
            }
            Stage::Delay(lines) => {
                for (s, line) in lines.iter_mut().enumerate() {
                    if let Some(line) = line {
                        for p in pairs.iter_mut() {
                            p[s] = line.tick(p[s]);
                        }
                    }
                }
            }
            Stage::Lowpass(filters) => {
                for (s, filter) in filters.iter_mut().enumerate() {
                    if let Some(filter) = filter {
                        for p in pairs.iter_mut() {
                            p[s] = filter.tick(p[s]);
                        }
                    }
                }
            }
        }
    }
}

/// SplitMix64's finaliser: a bijective 64-bit mix.
fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// An independent PRNG stream per `(seed, stream)`. Hashing both keeps
/// nearby seeds and nearby streams from sharing state words, which plain
/// `seed_from_u64(seed + stream)` would (it is SplitMix64 with a fixed step).
fn stream_rng(seed: u64, stream: u64) -> Xoshiro256PlusPlus {
    Xoshiro256PlusPlus::seed_from_u64(mix64(
        seed ^ mix64(stream.wrapping_add(0x9e37_79b9_7f4a_7c15)),
    ))
}

const PACKET_STREAM: u64 = u64::MAX;

#[derive(Debug, Clone, Copy)]
struct Quantizer {
    center: f64,
    scale: f64,
    max_code: f64,
}

impl Quantizer {
    /// Same arithmetic as `pcm16_quantize` + `pcm16_value` (for 16 bits).
    #[inline]
    fn apply(&self, x: f64) -> f64 {
        let q = ((x - self.center) / self.scale * self.max_code).round();
        let q = if q.is_nan() {
            0.0
        } else {
            q.clamp(-self.max_code, self.max_code)
        };
        self.center + q * self.scale / self.max_code
    }
}

/// Ring buffer plus an optional Lagrange fractional-delay FIR.
#[derive(Debug, Clone)]
struct DelayLine {
    buf: Vec<f64>,
    pos: usize,
    /// Whole samples between the input and the FIR's first tap.
    offset: usize,
    taps: [f64; FRACTIONAL_DELAY_TAPS],
    ntaps: usize,
}

impl DelayLine {
    fn new(samples: f64) -> Self {
        let whole = samples.floor();
        let frac = samples - whole;
        let mut taps = [0.0; FRACTIONAL_DELAY_TAPS];
        let (offset, ntaps) = if frac == 0.0 {
            taps[0] = 1.0;
            (whole as usize, 1)
        } else {
            // Put the fractional point between the middle taps (d in [2, 3))
            // when the integer delay leaves room; otherwise d = samples.
            let centre = (FRACTIONAL_DELAY_TAPS / 2 - 1) as f64;
            let (offset, d) = if samples >= centre {
                ((whole - centre) as usize, frac + centre)
            } else {
                (0, samples)
            };
            for (k, tap) in taps.iter_mut().enumerate() {
                *tap = (0..FRACTIONAL_DELAY_TAPS)
                    .filter(|&j| j != k)
                    .map(|j| (d - j as f64) / (k as f64 - j as f64))
                    .product();
            }
            (offset, FRACTIONAL_DELAY_TAPS)
        };
        DelayLine {
            buf: vec![0.0; offset + ntaps],
            pos: 0,
            offset,
            taps,
            ntaps,
        }
    }

    #[inline]
    fn tick(&mut self, x: f64) -> f64 {
        let len = self.buf.len();
        self.buf[self.pos] = x;
        // Index of x[n - offset].
        let mut i = (self.pos + len - self.offset) % len;
        let y = if self.ntaps == 1 {
            self.buf[i]
        } else {
            let mut acc = 0.0;
            for &h in &self.taps[..self.ntaps] {
                acc += h * self.buf[i];
                i = if i == 0 { len - 1 } else { i - 1 };
            }
            acc
        };
        self.pos = if self.pos + 1 == len { 0 } else { self.pos + 1 };
        y
    }
}

/// 4th-order Butterworth low-pass: two transposed direct-form II biquads.
#[derive(Debug, Clone)]
struct Butterworth4 {
    sections: [Biquad; 2],
}

#[derive(Debug, Clone)]
struct Biquad {
    b: [f64; 3],
    a: [f64; 2],
    s: [f64; 2],
}

impl Butterworth4 {
    fn new(cutoff: f64, sample_rate: f64) -> Self {
        let w0 = 2.0 * std::f64::consts::PI * cutoff / sample_rate;
        let (sin, cos) = w0.sin_cos();
        let section = |q: f64| {
            // RBJ cookbook low-pass = bilinear transform of 1/(s² + s/Q + 1),
            // prewarped at w0.
            let alpha = sin / (2.0 * q);
            let a0 = 1.0 + alpha;
            let b1 = (1.0 - cos) / a0;
            Biquad {
                b: [b1 / 2.0, b1, b1 / 2.0],
                a: [-2.0 * cos / a0, (1.0 - alpha) / a0],
                s: [0.0; 2],
            }
        };
        let q = |k: f64| 1.0 / (2.0 * (k * std::f64::consts::PI / 8.0).cos());
        Butterworth4 {
            sections: [section(q(1.0)), section(q(3.0))],
        }
    }

    #[inline]
    fn tick(&mut self, mut x: f64) -> f64 {
        for bq in &mut self.sections {
            let y = bq.b[0] * x + bq.s[0];
            bq.s[0] = bq.b[1] * x - bq.a[0] * y + bq.s[1];
            bq.s[1] = bq.b[2] * x - bq.a[1] * y;
            x = y;
        }
        x
    }
}

// ---------------------------------------------------------------- packets

impl PacketImpairments {
    /// No packet is ever lost, delayed or duplicated.
    pub fn is_none(&self) -> bool {
        self.loss == 0.0 && self.reorder == 0.0 && self.duplicate == 0.0
    }

    /// Check each rate is in 0..=100 and that they add up to at most 100.
    pub fn validate(&self) -> Result<(), ImpairError> {
        for (name, percent) in [
            ("loss", self.loss),
            ("reorder", self.reorder),
            ("duplicate", self.duplicate),
        ] {
            if !(0.0..=100.0).contains(&percent) {
                return Err(ImpairError::Part {
                    part: format!("{name}:{percent}%"),
                    kind: K::PercentOutOfRange { name, percent },
                });
            }
        }
        let total = self.loss + self.reorder + self.duplicate;
        if total > 100.0 {
            return Err(ImpairError::PacketTotal { total });
        }
        Ok(())
    }
}

/// What a sender should do with one datagram.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PacketFate {
    Deliver,
    Drop,
    DeliverTwice,
    /// Send it after the next `n` datagrams (1..=[`MAX_REORDER_DELAY`]).
    Delay(u32),
}

/// Seeded per-datagram decisions for [`PacketImpairments`].
#[derive(Debug, Clone)]
pub struct PacketImpairer {
    imp: PacketImpairments,
    rng: Xoshiro256PlusPlus,
}

impl PacketImpairer {
    /// The packet stream is derived from `seed` apart from the noise streams,
    /// so one seed can serve both [`Impairments`] and this.
    pub fn new(imp: PacketImpairments, seed: u64) -> Result<Self, ImpairError> {
        imp.validate()?;
        Ok(PacketImpairer {
            imp,
            rng: stream_rng(seed, PACKET_STREAM),
        })
    }

    /// The fate of the next datagram. One uniform draw picks among drop
    /// (`loss`%), delay (`reorder`%), twice (`duplicate`%) and deliver.
    pub fn fate(&mut self) -> PacketFate {
        let p = &self.imp;
        if p.loss == 0.0 && p.reorder == 0.0 && p.duplicate == 0.0 {
            return PacketFate::Deliver;
        }
        let u = self.rng.random::<f64>() * 100.0;
        if u < p.loss {
            PacketFate::Drop
        } else if u < p.loss + p.reorder {
            PacketFate::Delay(self.rng.random_range(1..=MAX_REORDER_DELAY))
        } else if u < p.loss + p.reorder + p.duplicate {
            PacketFate::DeliverTwice
        } else {
            PacketFate::Deliver
        }
    }
}

/// Applies [`PacketImpairer`] fates to a sequence of datagrams: push each in
/// send order and send what comes out, in order.
#[derive(Debug, Clone)]
pub struct PacketScheduler<T> {
    fates: PacketImpairer,
    /// Held-back datagrams and how many more pushes until they go.
    held: Vec<(u32, T)>,
}

impl<T: Clone> PacketScheduler<T> {
    pub fn new(imp: PacketImpairments, seed: u64) -> Result<Self, ImpairError> {
        Ok(PacketScheduler {
            fates: PacketImpairer::new(imp, seed)?,
            held: Vec::new(),
        })
    }

    /// Decide `packet`'s fate and append to `out` what should be sent now:
    /// `packet` (none, once or twice), then any held-back datagrams whose
    /// delay has run out. Returns the fate.
    pub fn push(&mut self, packet: T, out: &mut Vec<T>) -> PacketFate {
        let fate = self.fates.fate();
        match fate {
            PacketFate::Drop => {}
            PacketFate::Deliver => out.push(packet.clone()),
            PacketFate::DeliverTwice => {
                out.push(packet.clone());
                out.push(packet.clone());
            }
            PacketFate::Delay(_) => {}
        }
        // Count this push against the ones held earlier, then hold this one.
        let mut i = 0;
        while i < self.held.len() {
            self.held[i].0 -= 1;
            if self.held[i].0 == 0 {
                out.push(self.held.remove(i).1);
            } else {
                i += 1;
            }
        }
        if let PacketFate::Delay(n) = fate {
            self.held.push((n, packet));
        }
        fate
    }

    /// Append every held-back datagram to `out` (at the end of a stream).
    pub fn flush(&mut self, out: &mut Vec<T>) {
        out.extend(self.held.drain(..).map(|(_, p)| p));
    }
}

// ---------------------------------------------------------------- tests

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn ctx() -> ImpairContext {
        ImpairContext {
            sample_rate: 48_000.0,
            sync_rms: 1.0,
            masked_rms: 1.0,
            sync_full_scale: 4.0,
            masked_center: 0.5,
            masked_full_scale: 3.0,
        }
    }

    fn spec(s: &str) -> ImpairSpec {
        s.parse().unwrap_or_else(|e| panic!("{s:?}: {e}"))
    }

    fn kind(s: &str) -> ImpairErrorKind {
        match s.parse::<ImpairSpec>() {
            Err(ImpairError::Part { kind, .. }) => kind,
            other => panic!("{s:?}: expected a part error, got {other:?}"),
        }
    }

    /// A broadband, seeded test signal: two sines plus noise on each signal.
    fn signal(n: usize) -> Vec<[f64; 2]> {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(99);
        (0..n)
            .map(|i| {
                let t = i as f64;
                let a: f64 = rng.sample(StandardNormal);
                let b: f64 = rng.sample(StandardNormal);
                [
                    (0.01 * t).sin() + 0.3 * (0.7 * t).cos() + 0.2 * a,
                    0.5 + 2.0 * (0.003 * t).sin() + 0.4 * b,
                ]
            })
            .collect()
    }

    fn sine(n: usize, cycles_per_sample: f64) -> Vec<f64> {
        (0..n)
            .map(|i| (2.0 * PI * cycles_per_sample * i as f64).sin())
            .collect()
    }

    fn mean_square(x: impl Iterator<Item = f64>) -> f64 {
        let (mut s, mut n) = (0.0, 0usize);
        for v in x {
            s += v * v;
            n += 1;
        }
        s / n as f64
    }

    #[test]
    fn parses_the_full_example() {
        let s = spec(
            "awgn:sync=40dB,masked=40dB;quantize:12;gain:0.98;dc:0.01;delay:3.5;lowpass:4000Hz;loss:2%;reorder:1%;duplicate:0.5%",
        );
        use SampleImpairment::*;
        assert_eq!(
            s.samples,
            vec![
                Awgn(PerSignal::both(40.0)),
                Quantize(PerSignal::both(Some(12))),
                Gain(PerSignal::both(0.98)),
                Dc(PerSignal::both(0.01)),
                Delay(PerSignal::both(3.5)),
                Lowpass(PerSignal::both(Some(4000.0))),
            ]
        );
        assert_eq!(
            s.packet,
            PacketImpairments {
                loss: 2.0,
                reorder: 1.0,
                duplicate: 0.5
            }
        );
    }

    #[test]
    fn parses_per_signal_forms_and_defaults() {
        use SampleImpairment::*;
        let s = |t| spec(t).samples[0];
        assert_eq!(s("awgn:both=30dB"), Awgn(PerSignal::both(30.0)));
        assert_eq!(s("awgn:30"), Awgn(PerSignal::both(30.0)));
        assert_eq!(
            s("awgn:masked=25db"),
            Awgn(PerSignal {
                sync: f64::INFINITY,
                masked: 25.0
            })
        );
        assert_eq!(s("awgn:sync=inf"), Awgn(PerSignal::both(f64::INFINITY)));
        assert_eq!(
            s(" awgn : sync = 40 dB , masked = -3 "),
            Awgn(PerSignal {
                sync: 40.0,
                masked: -3.0
            })
        );
        assert_eq!(
            s("gain:sync=2"),
            Gain(PerSignal {
                sync: 2.0,
                masked: 1.0
            })
        );
        assert_eq!(
            s("dc:masked=-0.25"),
            Dc(PerSignal {
                sync: 0.0,
                masked: -0.25
            })
        );
        assert_eq!(
            s("delay:masked=0.5"),
            Delay(PerSignal {
                sync: 0.0,
                masked: 0.5
            })
        );
        assert_eq!(
            s("quantize:sync=8"),
            Quantize(PerSignal {
                sync: Some(8),
                masked: None
            })
        );
        assert_eq!(
            s("lowpass:sync=1000,masked=2e3hz"),
            Lowpass(PerSignal {
                sync: Some(1000.0),
                masked: Some(2000.0)
            })
        );
        assert!(spec("none").is_empty());
        assert!(spec("  ").is_empty());
        assert_eq!(spec("loss:0%;reorder:100%").packet.reorder, 100.0);
    }

    #[test]
    fn rejects_each_bad_case_naming_the_part() {
        let e = "gain:1;loss:120%".parse::<ImpairSpec>().unwrap_err();
        assert_eq!(
            e.to_string(),
            r#"bad impairment "loss:120%": loss must be between 0% and 100%, got 120%"#
        );
        assert!(matches!(kind("jitter:3"), K::UnknownName { name } if name == "jitter"));
        assert!(matches!(kind("gain:abc"), K::BadNumber { text, .. } if text == "abc"));
        assert!(matches!(kind("gain:nan"), K::BadNumber { .. }));
        assert!(matches!(kind("dc:inf"), K::BadNumber { .. }));
        assert!(matches!(kind("awgn:-inf"), K::BadNumber { .. }));
        assert!(matches!(kind("awgn:30dBm"), K::BadNumber { .. }));
        assert!(matches!(kind("quantize:-3"), K::NegativeBits { bits: -3 }));
        assert!(matches!(kind("quantize:33"), K::TooManyBits { bits: 33 }));
        assert!(matches!(kind("quantize:1"), K::TooFewBits { bits: 1 }));
        assert!(matches!(kind("quantize:12.5"), K::BadNumber { .. }));
        assert!(matches!(
            kind("loss:120%"),
            K::PercentOutOfRange { name: "loss", .. }
        ));
        assert!(matches!(kind("reorder:-1%"), K::PercentOutOfRange { .. }));
        assert!(matches!(kind("loss:2"), K::MissingPercent { name: "loss" }));
        assert!(matches!(kind("loss:sync=2%"), K::PerSignalPacket { .. }));
        assert!(matches!(
            kind("loss:1%;loss:2%"),
            K::Repeated { name: "loss" }
        ));
        assert!(matches!(kind("gain:0"), K::NonPositiveGain { .. }));
        assert!(matches!(kind("gain:-0.5"), K::NonPositiveGain { .. }));
        assert!(matches!(kind("delay:-1"), K::NegativeDelay { .. }));
        assert!(matches!(kind("delay:1e9"), K::DelayTooLong { .. }));
        assert!(matches!(kind("lowpass:0Hz"), K::NonPositiveCutoff { .. }));
        assert!(matches!(kind("awgn"), K::MissingValue { .. }));
        assert!(matches!(kind("awgn:"), K::MissingValue { .. }));
        assert!(matches!(kind("awgn:sync="), K::MissingValue { .. }));
        assert!(matches!(kind("awgn:left=3"), K::UnknownKey { key } if key == "left"));
        assert!(matches!(kind("awgn:sync=3,30"), K::ExpectedKeyValue { .. }));
        assert!(matches!(
            kind("awgn:sync=40,sync=30"),
            K::DuplicateKey { key: "sync" }
        ));
        assert!(matches!(
            kind("gain:both=2,masked=1"),
            K::DuplicateKey { key: "masked" }
        ));
        for bad in ["gain:1;;dc:0", ";gain:1", "gain:1;"] {
            assert!(
                matches!(
                    bad.parse::<ImpairSpec>(),
                    Err(ImpairError::EmptyPart { .. })
                ),
                "{bad}"
            );
        }
        assert!(matches!(
            "loss:60%;duplicate:50%".parse::<ImpairSpec>(),
            Err(ImpairError::PacketTotal { .. })
        ));
        assert!(matches!(
            "gain:1;".repeat(1000).parse::<ImpairSpec>(),
            Err(ImpairError::TooLong { .. })
        ));
        assert!(matches!(
            vec!["gain:1"; MAX_STAGES + 1]
                .join(";")
                .parse::<ImpairSpec>(),
            Err(ImpairError::TooManyStages { .. })
        ));
        // Cutoff against the sample rate is checked when building.
        let e = Impairments::from_spec("lowpass:24000Hz", &ctx(), 1).unwrap_err();
        assert_eq!(
            e.to_string(),
            r#"bad impairment "lowpass:24000Hz": cutoff 24000 Hz must be below half the sample rate (24000 Hz); lower it or drop the lowpass"#
        );
        let bad_ctx = ImpairContext {
            masked_full_scale: 0.0,
            ..ctx()
        };
        assert!(matches!(
            Impairments::from_spec("quantize:masked=8", &bad_ctx, 1),
            Err(ImpairError::Part {
                kind: K::BadContext {
                    field: "masked_full_scale",
                    ..
                },
                ..
            })
        ));
        // ...but only for the signals the spec touches.
        assert!(Impairments::from_spec("quantize:sync=8", &bad_ctx, 1).is_ok());
    }

    #[test]
    fn display_round_trips() {
        for s in [
            "none",
            "awgn:sync=40dB,masked=40dB;quantize:12;gain:0.98;dc:0.01;delay:3.5;lowpass:4000Hz;loss:2%;reorder:1%;duplicate:0.5%",
            "awgn:both=30dB",
            "awgn:masked=25",
            "awgn:sync=inf,masked=-3.25dB",
            "quantize:sync=8,masked=16;quantize:masked=off",
            "gain:sync=0.5;dc:masked=-1e-3;delay:sync=2.75,masked=0",
            "lowpass:sync=1234.5Hz;lowpass:off;quantize:off",
            "dc:0.1;gain:3;dc:-0.1",
            "duplicate:0.125%",
            "loss:0%",
        ] {
            let a = spec(s);
            let shown = a.to_string();
            assert_eq!(spec(&shown), a, "{s:?} -> {shown:?}");
            assert_eq!(spec(&shown).to_string(), shown, "canonical form is stable");
        }
        assert_eq!(spec("awgn:both=30dB").to_string(), "awgn:30dB");
        assert_eq!(spec("awgn:masked=25").to_string(), "awgn:masked=25dB");
        assert_eq!(spec("loss:0%").to_string(), "none");
    }

    #[test]
    fn awgn_hits_the_requested_snr() {
        let n = 1_000_000;
        let x: Vec<[f64; 2]> = sine(n, 0.0123)
            .into_iter()
            .map(|s| [s, 3.0 + 2.0 * s])
            .collect();
        let rms = |k: usize| mean_square(x.iter().map(|p| p[k])).sqrt();
        let c = ImpairContext {
            sync_rms: rms(0),
            masked_rms: rms(1),
            ..ctx()
        };
        for (sync_db, masked_db) in [(40.0, 25.0), (10.0, 0.0), (-5.0, 60.0)] {
            let mut chain =
                Impairments::from_spec(&format!("awgn:sync={sync_db},masked={masked_db}"), &c, 5)
                    .unwrap();
            let y = chain.apply(&x);
            for (k, want) in [(0, sync_db), (1, masked_db)] {
                let noise = mean_square(x.iter().zip(&y).map(|(a, b)| b[k] - a[k]));
                let snr = 10.0 * (rms(k).powi(2) / noise).log10();
                eprintln!("awgn signal {k}: asked {want} dB, measured {snr:.4} dB");
                assert!((snr - want).abs() < 0.2, "signal {k}: {snr} vs {want}");
            }
        }
        // A gain before the noise scales the reference with it.
        let mut chain = Impairments::from_spec("gain:0.1;awgn:20dB", &c, 5).unwrap();
        let y = chain.apply(&x);
        let noise = mean_square(x.iter().zip(&y).map(|(a, b)| b[0] - 0.1 * a[0]));
        let snr = 10.0 * ((0.1 * rms(0)).powi(2) / noise).log10();
        assert!((snr - 20.0).abs() < 0.2, "{snr}");
        // inf means no noise at all.
        let mut chain = Impairments::from_spec("awgn:sync=inf,masked=10", &c, 5).unwrap();
        let y = chain.apply(&x);
        assert!(x.iter().zip(&y).all(|(a, b)| a[0] == b[0]));
    }

    #[test]
    fn noise_is_seeded_and_streams_are_separate() {
        let x = signal(10_000);
        let run = |spec: &str, seed| {
            Impairments::from_spec(spec, &ctx(), seed)
                .unwrap()
                .apply(&x)
        };
        let a = run("awgn:sync=20,masked=30", 1);
        assert_eq!(a, run("awgn:sync=20,masked=30", 1));
        let b = run("awgn:sync=20,masked=30", 2);
        assert!(a.iter().zip(&b).all(|(p, q)| p[0] != q[0] && p[1] != q[1]));
        // Only the masked SNR changes: the sync noise is the same.
        let c = run("awgn:sync=20,masked=10", 1);
        assert!(a.iter().zip(&c).all(|(p, q)| p[0] == q[0] && p[1] != q[1]));
        let d = run("awgn:sync=20", 1);
        assert!(a.iter().zip(&d).all(|(p, q)| p[0] == q[0]));
        // Another stage in front does not move the noise either.
        let e = run("dc:0;awgn:sync=20,masked=30", 1);
        assert_eq!(a, e);
        // Two AWGN stages draw different noise.
        let f = run("awgn:sync=20;awgn:sync=20", 1);
        let n1: Vec<f64> = a.iter().zip(&x).map(|(p, q)| p[0] - q[0]).collect();
        let n2: Vec<f64> = f.iter().zip(&a).map(|(p, q)| p[0] - q[0]).collect();
        assert!(n1.iter().zip(&n2).filter(|(u, v)| u == v).count() < 10);
    }

    #[test]
    fn blocks_of_any_size_give_the_same_output() {
        let x = signal(20_000);
        for s in [
            "awgn:sync=20,masked=10",
            "quantize:sync=6,masked=9",
            "gain:sync=0.9,masked=1.1",
            "dc:0.01",
            "delay:sync=3,masked=17",
            "delay:0.3",
            "delay:sync=5.7,masked=1.25",
            "lowpass:sync=4000,masked=300",
            "awgn:sync=40dB,masked=40dB;quantize:12;gain:0.98;dc:0.01;delay:3.5;lowpass:4000Hz;loss:2%",
        ] {
            let whole = Impairments::from_spec(s, &ctx(), 11).unwrap().apply(&x);
            for sizes in [&[1usize][..], &[7], &[64], &[1000, 1, 3, 4096, 17]] {
                let mut chain = Impairments::from_spec(s, &ctx(), 11).unwrap();
                let mut y = x.clone();
                let mut rest = &mut y[..];
                for &n in sizes.iter().cycle() {
                    if rest.is_empty() {
                        break;
                    }
                    let (block, tail) = rest.split_at_mut(n.min(rest.len()));
                    chain.process(block);
                    rest = tail;
                }
                assert_eq!(y, whole, "{s:?} in blocks of {sizes:?}");
            }
        }
    }

    #[test]
    fn quantize_error_is_within_half_a_step_and_clamps() {
        let c = ctx();
        for bits in [2u32, 3, 8, 12, 16, 24, 32] {
            let mut chain = Impairments::from_spec(&format!("quantize:{bits}"), &c, 0).unwrap();
            let m = ((1u64 << (bits - 1)) - 1) as f64;
            let step = [c.sync_full_scale / m, c.masked_full_scale / m];
            let x: Vec<[f64; 2]> = (0..20_001)
                .map(|i| {
                    let u = i as f64 / 10_000.0 - 1.0; // -1..=1
                    [
                        u * c.sync_full_scale,
                        c.masked_center + u * c.masked_full_scale,
                    ]
                })
                .collect();
            let y = chain.apply(&x);
            for (a, b) in x.iter().zip(&y) {
                for k in 0..2 {
                    let err = (a[k] - b[k]).abs();
                    assert!(
                        err <= step[k] / 2.0 * (1.0 + 1e-9),
                        "{bits} bits: {a:?} -> {b:?}"
                    );
                }
            }
            // Zero is a level (mid-tread); out-of-range inputs clamp to full scale.
            let y = chain.apply(&[[0.0, c.masked_center], [1e9, -1e9], [f64::NAN, 0.0]]);
            assert_eq!(y[0], [0.0, c.masked_center]);
            assert_eq!(
                y[1],
                [c.sync_full_scale, c.masked_center - c.masked_full_scale]
            );
            assert_eq!(y[2][0], 0.0);
        }
        // 16 bits is the WAV transport's PCM16, bit for bit.
        let mut chain = Impairments::from_spec("quantize:16", &c, 0).unwrap();
        for p in signal(5000) {
            let y = chain.apply(&[p]);
            let want = [
                crate::pcm16_value(
                    crate::pcm16_quantize(p[0], c.sync_full_scale, 0.0),
                    c.sync_full_scale,
                    0.0,
                ),
                crate::pcm16_value(
                    crate::pcm16_quantize(p[1], c.masked_full_scale, c.masked_center),
                    c.masked_full_scale,
                    c.masked_center,
                ),
            ];
            assert_eq!(y[0], want);
        }
    }

    #[test]
    fn gain_and_dc() {
        let x = signal(100);
        let y = Impairments::from_spec("gain:sync=2,masked=0.5;dc:masked=1", &ctx(), 0)
            .unwrap()
            .apply(&x);
        for (a, b) in x.iter().zip(&y) {
            assert_eq!(*b, [2.0 * a[0], 0.5 * a[1] + 1.0]);
        }
    }

    #[test]
    fn integer_delay_is_exact() {
        let x = signal(1000);
        for d in [1usize, 3, 64, 999, 1500] {
            let y = Impairments::from_spec(&format!("delay:{d}"), &ctx(), 0)
                .unwrap()
                .apply(&x);
            for (n, p) in y.iter().enumerate() {
                let want = if n < d { [0.0; 2] } else { x[n - d] };
                assert_eq!(*p, want, "delay {d}, sample {n}");
            }
        }
        // One signal relative to the other.
        let y = Impairments::from_spec("delay:masked=2", &ctx(), 0)
            .unwrap()
            .apply(&x);
        assert!((2..1000).all(|n| y[n] == [x[n][0], x[n - 2][1]]));
    }

    /// Worst error of a delayed sine against the exact one, over the
    /// fractional parts 0.05..0.95 with the window off-centre (S < 2) and
    /// centred (S ≥ 2).
    fn fractional_delay_error(cycles_per_sample: f64) -> f64 {
        let n = 4000;
        let w = 2.0 * PI * cycles_per_sample;
        let mut worst = 0.0f64;
        for whole in [0.0, 1.0, 2.0, 7.0] {
            for i in 1..20 {
                let s = whole + i as f64 * 0.05;
                let x: Vec<[f64; 2]> = (0..n)
                    .map(|k| {
                        let v = (w * k as f64).sin();
                        [v, v]
                    })
                    .collect();
                let y = Impairments::from_spec(&format!("delay:{s}"), &ctx(), 0)
                    .unwrap()
                    .apply(&x);
                for (k, p) in y.iter().enumerate().skip(20) {
                    worst = worst.max((p[0] - (w * (k as f64 - s)).sin()).abs());
                }
            }
        }
        worst
    }

    #[test]
    fn fractional_delay_matches_a_sine_within_the_documented_error() {
        for (f, bound) in [(1.0 / 50.0, 2e-7), (1.0 / 20.0, 5e-5), (1.0 / 10.0, 2e-3)] {
            let err = fractional_delay_error(f);
            eprintln!("fractional delay, sine at fs*{f}: worst error {err:.3e}");
            assert!(err < bound, "f = {f} fs: {err} ≥ {bound}");
        }
    }

    /// Peak of `|H(e^jw)|` of the fractional-delay FIR, over a fine grid.
    fn fir_peak_gain(samples: f64) -> f64 {
        let line = DelayLine::new(samples);
        (0..=1000)
            .map(|i| {
                let w = PI * i as f64 / 1000.0;
                let (mut re, mut im) = (0.0, 0.0);
                for (k, h) in line.taps[..line.ntaps].iter().enumerate() {
                    re += h * (w * k as f64).cos();
                    im -= h * (w * k as f64).sin();
                }
                re.hypot(im)
            })
            .fold(0.0, f64::max)
    }

    #[test]
    fn fractional_delay_gain_is_as_documented() {
        let peak = |range: std::ops::Range<u32>| {
            range
                .map(|i| fir_peak_gain(i as f64 / 100.0))
                .fold(0.0, f64::max)
        };
        let centred = peak(201..900);
        let one_to_two = peak(101..200);
        let below_one = peak(1..100);
        eprintln!(
            "fractional delay peak gain: S>=2 {centred}, 1<=S<2 {one_to_two}, S<1 {below_one}"
        );
        assert!(centred <= 1.0 + 1e-12);
        assert!(one_to_two <= 1.1);
        assert!(below_one <= 2.51);
    }

    #[test]
    fn lowpass_follows_the_butterworth_response() {
        let fs = 48_000.0;
        let fc = 4000.0;
        let mut worst = 0.0f64;
        // Tones with a whole number of periods in the measured window.
        for tone in [400.0, 2000.0, 4000.0, 8000.0, 12_000.0] {
            let n = 48_000;
            let x: Vec<[f64; 2]> = sine(n, tone / fs).into_iter().map(|v| [v, v]).collect();
            let y = Impairments::from_spec("lowpass:4000Hz", &ctx(), 0)
                .unwrap()
                .apply(&x);
            let settled = 24_000;
            let gain_db = 10.0
                * (mean_square(y[settled..].iter().map(|p| p[0]))
                    / mean_square(x[settled..].iter().map(|p| p[0])))
                .log10();
            let ratio = (PI * tone / fs).tan() / (PI * fc / fs).tan();
            let want_db = -10.0 * (1.0 + ratio.powi(8)).log10();
            eprintln!("lowpass 4 kHz: {tone} Hz -> {gain_db:.4} dB (analytic {want_db:.4} dB)");
            worst = worst.max((gain_db - want_db).abs());
            assert_eq!(
                y.iter().map(|p| p[0]).collect::<Vec<_>>(),
                y.iter().map(|p| p[1]).collect::<Vec<_>>()
            );
            if tone == 400.0 {
                assert!(gain_db.abs() < 0.01, "passband: {gain_db} dB");
            }
            if tone == 12_000.0 {
                assert!(gain_db < -45.0, "stopband: {gain_db} dB");
            }
        }
        assert!(worst < 0.01, "{worst} dB off the analytic response");
    }

    #[test]
    fn packet_fates_hit_the_requested_rates() {
        let n = 100_000;
        for (l, r, d) in [
            (2.0, 1.0, 0.5),
            (30.0, 20.0, 10.0),
            (0.0, 0.0, 0.0),
            (100.0, 0.0, 0.0),
        ] {
            let imp = PacketImpairments {
                loss: l,
                reorder: r,
                duplicate: d,
            };
            let mut fates = PacketImpairer::new(imp, 3).unwrap();
            let mut counts = [0usize; 3];
            for _ in 0..n {
                match fates.fate() {
                    PacketFate::Drop => counts[0] += 1,
                    PacketFate::Delay(k) => {
                        assert!((1..=MAX_REORDER_DELAY).contains(&k));
                        counts[1] += 1
                    }
                    PacketFate::DeliverTwice => counts[2] += 1,
                    PacketFate::Deliver => {}
                }
            }
            for (got, want) in counts.iter().zip([l, r, d]) {
                let p = want / 100.0;
                let rate = *got as f64 / n as f64;
                // Five binomial standard deviations (and a floor for p = 0, 1).
                let tol = 5.0 * (p * (1.0 - p) / n as f64).sqrt() + 1e-9;
                eprintln!("packet rate: asked {want}%, measured {:.3}%", 100.0 * rate);
                assert!((rate - p).abs() <= tol, "{rate} vs {p}");
            }
        }
        let imp = spec("loss:2%").packet;
        let a: Vec<_> = {
            let mut f = PacketImpairer::new(imp, 1).unwrap();
            (0..1000).map(|_| f.fate()).collect()
        };
        let b: Vec<_> = {
            let mut f = PacketImpairer::new(imp, 2).unwrap();
            (0..1000).map(|_| f.fate()).collect()
        };
        assert_ne!(a, b);
        assert!(PacketImpairer::new(PacketImpairments { loss: 101.0, ..imp }, 1).is_err());
    }

    #[test]
    fn scheduler_delivers_every_surviving_packet_in_its_window() {
        let imp = spec("loss:5%;reorder:10%;duplicate:5%").packet;
        let mut sched = PacketScheduler::new(imp, 9).unwrap();
        let mut out = Vec::new();
        let mut fates = Vec::new();
        for i in 0..10_000u32 {
            fates.push(sched.push(i, &mut out));
        }
        sched.flush(&mut out);
        let mut seen = vec![0u32; fates.len()];
        let mut position = vec![0usize; fates.len()];
        for (k, &p) in out.iter().enumerate() {
            seen[p as usize] += 1;
            position[p as usize] = k;
        }
        let mut moved = 0;
        for (i, fate) in fates.iter().enumerate() {
            let want = match fate {
                PacketFate::Drop => 0,
                PacketFate::DeliverTwice => 2,
                _ => 1,
            };
            assert_eq!(seen[i], want, "packet {i}: {fate:?}");
            if matches!(fate, PacketFate::Delay(_)) {
                moved += 1;
                // Delayed packets come after at least the next one pushed.
                let next_on_time = fates
                    .get(i + 1)
                    .is_some_and(|f| matches!(f, PacketFate::Deliver | PacketFate::DeliverTwice));
                if next_on_time {
                    assert!(position[i] > position[i + 1], "packet {i}");
                }
            }
        }
        assert!(moved > 800);
    }
}
