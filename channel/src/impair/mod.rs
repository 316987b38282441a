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
//! # Source layout
//!
//! `impair/mod.rs` holds the spec's types, the [`ImpairContext`] and the
//! [`Impairments`] chain that builds and drives the stages; `spec.rs` parses
//! and prints specs and defines [`ImpairError`]; `stages.rs` holds the
//! per-sample stages (AWGN, quantiser, gain, DC, delay line) and `filter.rs`
//! the `lowpass` Butterworth; `packet.rs` the datagram side
//! ([`PacketImpairments`], [`PacketImpairer`], [`PacketScheduler`]); `tests.rs`
//! the unit tests.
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

use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;

mod filter;
mod packet;
mod spec;
mod stages;
#[cfg(test)]
mod tests;

pub use packet::{PacketFate, PacketImpairer, PacketImpairments, PacketScheduler};
pub use spec::{ImpairError, ImpairErrorKind};

use filter::Butterworth4;
use stages::{DelayLine, Quantizer, Stage};

use ImpairErrorKind as K;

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

/// One value for each of the two signals.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PerSignal<T> {
    /// The sync signal's value.
    pub sync: T,
    /// The masked signal's value.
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

/// A parsed impairment spec; see the [module docs](self) for the syntax.
/// `Display` prints a canonical spec that parses back to an equal value.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ImpairSpec {
    /// Sample impairments, applied in this order.
    pub samples: Vec<SampleImpairment>,
    /// Datagram impairments (UDP only).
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
    /// Half the span of the masked quantiser; see `masked_center`.
    pub masked_full_scale: f64,
}

// ---------------------------------------------------------------- samples

/// A built impairment chain with its state; see the [module docs](self).
#[derive(Debug, Clone)]
pub struct Impairments {
    stages: Vec<Stage>,
    seed: u64,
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
