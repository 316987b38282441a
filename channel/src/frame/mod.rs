//! The chaomask wire format: one versioned [`Frame`] type with sans-IO
//! [`Frame::encode`] / [`Frame::decode`] on [`bytes`], shared by the TCP
//! codec, single UDP datagrams and the WAV file's `cmsk` chunk.
//!
//! # Byte layout (version 4, everything little-endian)
//!
//! Every frame is a 10-byte prefix followed by a payload:
//!
//! | offset | size | field                                   |
//! |-------:|-----:|-----------------------------------------|
//! | 0      | 4    | magic `b"CMSK"`                         |
//! | 4      | 1    | wire version, [`VERSION`]               |
//! | 5      | 1    | frame type: 1 Header, 2 Data, 3 End     |
//! | 6      | 4    | payload length `u32` (≤ [`MAX_FRAME_BYTES`]) |
//! | 10     | len  | payload                                 |
//!
//! **Header** payload (96 bytes, or 120 when the wire is `Pcm16`):
//!
//! | off | size | field |
//! |----:|-----:|-------|
//! | 0  | 4 | `sample_rate` u32 (1..=1 000 000) |
//! | 4  | 1 | `kind`: 0 Audio, 1 Text (analog symbols), 2 Payload (digital) |
//! | 5  | 1 | `masked_state`: 1 or 3 |
//! | 6  | 1 | wire tag: 0 F32, 1 F64, 2 Pcm16 |
//! | 7  | 1 | flags: bit 0 `message_len` present, bit 1 `orig_float` (other bits must be 0) |
//! | 8  | 8 | `lead_in` u64 |
//! | 16 | 8 | `message_len` u64 (0 when absent) |
//! | 24 | 8 | `dt` f64 (finite, > 0) |
//! | 32 | 8 | `msg_gain` f64 (finite, ≠ 0) |
//! | 40 | 4 | `orig_sample_rate` u32 |
//! | 44 | 2 | `orig_bits` u16 (0, 8, 16, 24 or 32) |
//! | 46 | 2 | reserved: written 0, ignored on read |
//! | 48 | 4 | `symbol_len` u32 |
//! | 52 | 8 | `text_amplitude` f64 (finite) |
//! | 60 | 8 | `orig_len` u64: message length in samples at the original rate (audio) or bytes (text, payload) |
//! | 68 | 1 | `design`: the receiver coupling the lead-in was sized for: 0 designed injection, 1 the paper's held `u = beta e2` |
//! | 69 | 3 | reserved: written 0, ignored on read |
//! | 72 | 8 | `design` value f64: sigma (finite, > 0) for 0, beta (finite) for 1 |
//! | 80 | 1 | payload `bits_per_symbol` (1..=16; 0 unless Payload) |
//! | 81 | 1 | payload `content`: 0 text, 1 file bytes, 2 an age file (sealed) |
//! | 82 | 2 | payload interleaver `depth` u16 (1..=255) |
//! | 84 | 4 | reserved: written 0, ignored on read |
//! | 88 | 8 | payload length in bytes u64 (the ciphertext's when sealed; the SHA-256 trailer not counted) |
//! | 96 | 24 | Pcm16 only: `sync_scale`, `masked_center`, `masked_scale` f64 (finite; scales > 0) |
//!
//! A payload's coded bytes are its `len` bytes followed by their SHA-256
//! ([`PAYLOAD_DIGEST_LEN`] bytes, [`PayloadDigest`]): the receiver keeps
//! nothing whose digest does not match, so a decode that lands on another
//! valid codeword (a wrong key's output is all zeros, or a constant
//! pattern, and constant rows are RS codewords) is refused, sealed or not.
//! The digest is an integrity check against the channel, not a security
//! measure: anyone can recompute it; age authenticates a sealed file.
//!
//! Version 2 added `design` (the contract between the transmitter's
//! lead-in and the receiver's coupling); version 3 the digital payload
//! (bytes under the chaos, [`PayloadInfo`]); version 4 put the header
//! under the End frame's CRC ([`Crc::with_header`]), so that a header
//! altered on the way fails it.
//!
//! **Data** payload (24 + count · 2 · width bytes):
//!
//! | off | size | field |
//! |----:|-----:|-------|
//! | 0  | 8 | `seq` u64 |
//! | 8  | 8 | `first_sample` u64 |
//! | 16 | 1 | sample kind: 0 F32 (width 4), 1 F64 (width 8) |
//! | 17 | 3 | reserved: written 0, ignored on read |
//! | 20 | 4 | pair count u32 (≤ [`MAX_PAIRS_PER_FRAME`]) |
//! | 24 | … | `count` pairs, each `sync` then `masked`, as f32 or f64 |
//!
//! **End** payload (20 bytes): `total_samples` u64, `total_frames` u64,
//! `crc32` u32 (see [`Crc`]).
//!
//! Decoding checks before it parses (as mini-redis does): the prefix is
//! validated as soon as its bytes arrive, the length is bounded before
//! anything waits for or allocates the payload, and the payload length must
//! match the frame type exactly.
//!
//! # Source layout
//!
//! `frame/mod.rs` holds the frame types, their bounds and
//! [`Header::validate`]; `layout.rs` the byte layout above ([`Frame::encode`],
//! [`Frame::decode`] and each payload's writer and reader); `crc.rs` the
//! stream [`Crc`]; `tests.rs` the unit and property tests.

use chaomask_core::link::{MAX_DT, MIN_DT, dt_in_range};
use thiserror::Error;

mod crc;
mod layout;
#[cfg(test)]
mod tests;

pub use crc::Crc;

/// The wire version this build speaks.
pub const VERSION: u8 = 4;
/// Every frame starts with these four bytes.
pub const MAGIC: [u8; 4] = *b"CMSK";
/// Bytes before the payload: magic, version, type, payload length.
pub const PREFIX_LEN: usize = 10;
/// Largest payload accepted (1 MiB). Bounds every allocation in `decode`.
pub const MAX_FRAME_BYTES: usize = 1 << 20;
/// Largest pair count in one Data frame. F64 frames are further limited by
/// [`MAX_FRAME_BYTES`]; see [`SampleKind::max_pairs`].
pub const MAX_PAIRS_PER_FRAME: usize = 65_536;
/// Accepted range of `Header::sample_rate`, in Hz.
pub const SAMPLE_RATE_RANGE: std::ops::RangeInclusive<u32> = 1..=1_000_000;
/// Longest stream a header may announce (samples, lead-in included): 2^40,
/// about 260 days at 48 kHz. What a receiver allocates follows what
/// arrives, not this claim; the cap only keeps the arithmetic finite.
pub const MAX_STREAM_SAMPLES: u64 = 1 << 40;
/// Longest text symbol (samples per bit) a header may announce.
pub const MAX_SYMBOL_LEN: u32 = 1 << 16;
/// Largest design decay rate a header may name (per time unit).
pub const MAX_DESIGN_SIGMA: f64 = 100.0;
/// Largest |beta| of a held design a header may name.
pub const MAX_DESIGN_BETA: f64 = 1e4;

const DATA_FIXED_LEN: usize = 24;

/// Why bytes could not be decoded into a frame (or a frame is not fit to send).
#[derive(Debug, Error, Clone, PartialEq)]
pub enum FrameError {
    /// The prefix does not start with `b"CMSK"`.
    #[error("not a chaomask frame: expected magic \"CMSK\", got \"{}\"", got.escape_ascii())]
    BadMagic {
        /// The bytes found instead.
        got: Vec<u8>,
    },
    /// A frame of another wire version.
    #[error(
        "peer speaks wire version {got}, this build speaks {expected}; run the same chaomask version on both ends"
    )]
    VersionMismatch {
        /// The peer's wire version.
        got: u8,
        /// This build's, [`VERSION`].
        expected: u8,
    },
    /// A payload length over [`MAX_FRAME_BYTES`].
    #[error("frame payload of {len} bytes exceeds the limit of {max} bytes")]
    FrameTooLarge {
        /// The declared payload length, in bytes.
        len: usize,
        /// The limit, in bytes.
        max: usize,
    },
    /// A frame type byte other than 1, 2 or 3.
    #[error("unknown frame type {ty} (known: 1 Header, 2 Data, 3 End)")]
    UnknownFrameType {
        /// The type byte found.
        ty: u8,
    },
    /// A payload whose length does not fit its frame type.
    #[error("{frame} frame payload is {len} bytes, expected {expected}")]
    BadLength {
        /// The frame type, e.g. "Header".
        frame: &'static str,
        /// The payload length, in bytes.
        len: usize,
        /// The length its type requires, in bytes.
        expected: usize,
    },
    /// A Data frame with more pairs than [`SampleKind::max_pairs`].
    #[error("data frame carries {count} pairs, at most {max} fit in one {kind:?} frame")]
    TooManyPairs {
        /// Pairs in the frame.
        count: usize,
        /// Most pairs allowed for `kind`.
        max: usize,
        /// The frame's sample kind.
        kind: SampleKind,
    },
    /// A header sample rate outside [`SAMPLE_RATE_RANGE`].
    #[error("sample rate {rate} Hz is outside 1..=1000000 Hz")]
    BadSampleRate {
        /// The rate, in Hz.
        rate: u32,
    },
    /// A header field outside its bounds.
    #[error("header field {field} = {value} is invalid: {why}")]
    BadField {
        /// The field's name.
        field: &'static str,
        /// Its value, formatted.
        value: String,
        /// Why it is invalid.
        why: String,
    },
    /// Any other structural fault in a payload.
    #[error("malformed frame: {what}")]
    Malformed {
        /// What is wrong.
        what: String,
    },
}

/// What the message samples encode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MessageKind {
    /// Audio samples (from a message WAV file).
    Audio,
    /// Text as analog ±1 symbols of `symbol_len` samples a bit (the
    /// original text mode, `chaomask-tx --symbol-len`).
    Text,
    /// Bytes as a digital payload (`chaomask_core::payload`): one PAM
    /// level a sample, levels times `msg_gain`.
    Payload(PayloadInfo),
}

impl MessageKind {
    /// `audio`, `text`, `payload-text`, `payload-file` or `sealed`.
    pub fn name(&self) -> &'static str {
        match self {
            MessageKind::Audio => "audio",
            MessageKind::Text => "text",
            MessageKind::Payload(p) => match p.content {
                PayloadContent::Text => "payload-text",
                PayloadContent::File => "payload-file",
                PayloadContent::Age => "sealed",
            },
        }
    }
}

/// Longest payload a header may announce (bytes): 2^40.
pub const MAX_PAYLOAD_BYTES: u64 = 1 << 40;

/// A digital payload's shape: what its decoder must be told.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PayloadInfo {
    /// Bits per PAM symbol (1..=16).
    pub bits_per_symbol: u8,
    /// Interleaver depth in codewords (1..=255).
    pub depth: u16,
    /// Bytes carried (for a sealed payload, the age file's).
    pub len: u64,
    /// What the bytes are.
    pub content: PayloadContent,
}

/// Bytes of the SHA-256 trailer after a payload's bytes.
pub const PAYLOAD_DIGEST_LEN: u64 = 32;

/// The SHA-256 of a payload's bytes, fed as they pass.
#[derive(Clone, Default)]
pub struct PayloadDigest(sha2::Sha256);

impl PayloadDigest {
    /// A digest of no bytes yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Feeds the next `bytes`.
    pub fn update(&mut self, bytes: &[u8]) {
        sha2::Digest::update(&mut self.0, bytes);
    }

    /// The SHA-256 of every byte fed.
    pub fn finish(self) -> [u8; PAYLOAD_DIGEST_LEN as usize] {
        let mut out = [0u8; PAYLOAD_DIGEST_LEN as usize];
        out.copy_from_slice(&sha2::Digest::finalize(self.0));
        out
    }

    /// The digest of `bytes`, all at once.
    pub fn of(bytes: &[u8]) -> [u8; PAYLOAD_DIGEST_LEN as usize] {
        let mut d = Self::new();
        d.update(bytes);
        d.finish()
    }
}

impl PayloadInfo {
    /// Bytes the codec carries: the payload and its digest.
    pub fn coded_len(&self) -> u64 {
        self.len + PAYLOAD_DIGEST_LEN
    }

    /// The codec parameters, once validated.
    pub fn params(&self) -> Result<chaomask_core::payload::PayloadParams, FrameError> {
        chaomask_core::payload::PayloadParams::new(self.bits_per_symbol, self.depth).map_err(|e| {
            FrameError::BadField {
                field: "payload",
                value: format!("{} bits, depth {}", self.bits_per_symbol, self.depth),
                why: e.to_string(),
            }
        })
    }
}

/// What a payload's bytes are.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PayloadContent {
    /// UTF-8 text (the receiver writes a `.txt`).
    Text,
    /// A file's bytes, unsealed.
    File,
    /// An age file (age-encryption.org/v1): the receiver decrypts it.
    Age,
}

impl PayloadContent {
    pub(crate) fn tag(self) -> u8 {
        match self {
            PayloadContent::Text => 0,
            PayloadContent::File => 1,
            PayloadContent::Age => 2,
        }
    }
}

/// How a Data frame stores each value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SampleKind {
    /// 32-bit float (4 bytes a value).
    F32,
    /// 64-bit float (8 bytes a value).
    F64,
}

impl SampleKind {
    /// Bytes per value.
    pub const fn width(self) -> usize {
        match self {
            SampleKind::F32 => 4,
            SampleKind::F64 => 8,
        }
    }

    /// Most pairs one Data frame of this kind may carry.
    pub const fn max_pairs(self) -> usize {
        let by_bytes = (MAX_FRAME_BYTES - DATA_FIXED_LEN) / (2 * self.width());
        if by_bytes < MAX_PAIRS_PER_FRAME {
            by_bytes
        } else {
            MAX_PAIRS_PER_FRAME
        }
    }

    /// `x` as the receiver will see it after the trip through this kind.
    #[inline]
    pub fn round(self, x: f64) -> f64 {
        match self {
            SampleKind::F32 => x as f32 as f64,
            SampleKind::F64 => x,
        }
    }

    fn tag(self) -> u8 {
        match self {
            SampleKind::F32 => 0,
            SampleKind::F64 => 1,
        }
    }
}

/// How the two signals are represented on the wire.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum WireFormat {
    /// 32-bit float values.
    F32,
    /// 64-bit float values (lossless).
    F64,
    /// 16-bit PCM (WAV file transport only); see [`pcm16_quantize`].
    Pcm16 {
        /// Sync value at full scale (code 32767); the sync is centred on 0.
        sync_scale: f64,
        /// Masked value at code 0.
        masked_center: f64,
        /// Masked distance from `masked_center` at full scale (code 32767).
        masked_scale: f64,
    },
}

impl WireFormat {
    /// `f32`, `f64` or `pcm16`: the name `chaomask-tx --format` takes.
    pub fn name(&self) -> &'static str {
        match self {
            WireFormat::F32 => "f32",
            WireFormat::F64 => "f64",
            WireFormat::Pcm16 { .. } => "pcm16",
        }
    }

    /// The sample kind Data frames should use for this wire format.
    pub fn sample_kind(&self) -> SampleKind {
        match self {
            WireFormat::F32 => SampleKind::F32,
            WireFormat::F64 | WireFormat::Pcm16 { .. } => SampleKind::F64,
        }
    }

    /// A (sync, masked) pair as a receiver reads it back from this wire:
    /// f32's rounding, or the 16-bit file's quantiser and its inverse.
    pub fn round_pair(&self, p: [f64; 2]) -> [f64; 2] {
        match *self {
            WireFormat::F64 => p,
            WireFormat::F32 => [SampleKind::F32.round(p[0]), SampleKind::F32.round(p[1])],
            WireFormat::Pcm16 {
                sync_scale,
                masked_center,
                masked_scale,
            } => [
                pcm16_value(pcm16_quantize(p[0], sync_scale, 0.0), sync_scale, 0.0),
                pcm16_value(
                    pcm16_quantize(p[1], masked_scale, masked_center),
                    masked_scale,
                    masked_center,
                ),
            ],
        }
    }
}

/// Stream parameters, sent first.
#[derive(Debug, Clone, PartialEq)]
pub struct Header {
    /// Simulation / sample clock in Hz (1..=1 000 000).
    pub sample_rate: u32,
    /// What the message samples encode.
    pub kind: MessageKind,
    /// Which oscillator state carries the message: 1 (x1) or 3 (x3).
    pub masked_state: u8,
    /// Samples of pure chaos before the message.
    pub lead_in: u64,
    /// Message samples after the lead-in, when known.
    pub message_len: Option<u64>,
    /// Oscillator time units per sample (finite, > 0).
    pub dt: f64,
    /// Gain the transmitter applied to the message (the receiver divides by it).
    pub msg_gain: f64,
    /// How the two signals are represented on the wire.
    pub wire: WireFormat,
    /// Original audio rate (for the output WAV); 0 for text.
    pub orig_sample_rate: u32,
    /// Original bit depth (8/16/24/32); 0 for text.
    pub orig_bits: u16,
    /// The original was 32-bit float.
    pub orig_float: bool,
    /// Text: samples per bit symbol; 0 for audio.
    pub symbol_len: u32,
    /// Text: symbol amplitude; 0 for audio.
    pub text_amplitude: f64,
    /// Message length at the original rate (audio samples) or in bytes
    /// (text), so the receiver's output has exactly the original length.
    pub orig_len: u64,
    /// The receiver coupling the transmitter sized the lead-in for.
    pub design: LinkDesign,
}

/// The receiver coupling a transmission's lead-in was sized for, as the
/// header carries it: the link plan's own [`Design`](chaomask_core::link::Design)
/// (a receiver with another one may not be locked when the message
/// starts).
pub use chaomask_core::link::Design as LinkDesign;

/// A run of consecutive `[sync, masked]` sample pairs.
#[derive(Debug, Clone, PartialEq)]
pub struct Data {
    /// Frame sequence number, from 0.
    pub seq: u64,
    /// Index of `pairs[0]` in the whole stream.
    pub first_sample: u64,
    /// How each value is stored.
    pub format: SampleKind,
    /// `[sync, masked]`.
    pub pairs: Vec<[f64; 2]>,
}

/// Stream trailer: totals and a CRC over the header and every pair (see
/// [`Crc`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct End {
    /// Sample pairs sent in all Data frames.
    pub total_samples: u64,
    /// Data frames sent.
    pub total_frames: u64,
    /// CRC-32 over the header and every pair (see [`Crc`]).
    pub crc32: u32,
}

/// One unit on the wire.
#[derive(Debug, Clone, PartialEq)]
pub enum Frame {
    /// Stream parameters, sent first.
    Header(Header),
    /// A run of sample pairs.
    Data(Data),
    /// The trailer: totals and CRC, sent last.
    End(End),
}

impl Header {
    /// Checks every field against the bounds `decode` enforces.
    pub fn validate(&self) -> Result<(), FrameError> {
        if !SAMPLE_RATE_RANGE.contains(&self.sample_rate) {
            return Err(FrameError::BadSampleRate {
                rate: self.sample_rate,
            });
        }
        if self.masked_state != 1 && self.masked_state != 3 {
            return Err(bad_field(
                "masked_state",
                self.masked_state,
                "must be 1 (x1) or 3 (x3)",
            ));
        }
        if !dt_in_range(self.dt) {
            return Err(bad_field(
                "dt",
                self.dt,
                format!("must lie in [{MIN_DT}, {MAX_DT}) time units per sample"),
            ));
        }
        if self.lead_in > MAX_STREAM_SAMPLES {
            return Err(bad_field(
                "lead_in",
                self.lead_in,
                format!("must be at most {MAX_STREAM_SAMPLES} samples"),
            ));
        }
        if let Some(n) = self.message_len
            && n > MAX_STREAM_SAMPLES - self.lead_in
        {
            return Err(bad_field(
                "message_len",
                n,
                format!("lead-in plus message must be at most {MAX_STREAM_SAMPLES} samples"),
            ));
        }
        self.validate_message()?;
        if !(self.msg_gain.is_finite() && self.msg_gain != 0.0) {
            return Err(bad_field(
                "msg_gain",
                self.msg_gain,
                "must be finite and non-zero",
            ));
        }
        if !matches!(self.orig_bits, 0 | 8 | 16 | 24 | 32) {
            return Err(bad_field(
                "orig_bits",
                self.orig_bits,
                "must be 0, 8, 16, 24 or 32",
            ));
        }
        if !self.text_amplitude.is_finite() {
            return Err(bad_field(
                "text_amplitude",
                self.text_amplitude,
                "must be finite",
            ));
        }
        match self.design {
            LinkDesign::Injection { sigma } if !(sigma > 0.0 && sigma <= MAX_DESIGN_SIGMA) => {
                return Err(bad_field(
                    "design sigma",
                    sigma,
                    format!("must lie in (0, {MAX_DESIGN_SIGMA}] per time unit"),
                ));
            }
            LinkDesign::Held { beta } if !(beta.is_finite() && beta.abs() <= MAX_DESIGN_BETA) => {
                return Err(bad_field(
                    "design beta",
                    beta,
                    format!("must be finite, |beta| <= {MAX_DESIGN_BETA}"),
                ));
            }
            _ => {}
        }
        if let WireFormat::Pcm16 {
            sync_scale,
            masked_center,
            masked_scale,
        } = self.wire
        {
            for (field, v) in [("sync_scale", sync_scale), ("masked_scale", masked_scale)] {
                if !(v.is_finite() && v > 0.0) {
                    return Err(bad_field(field, v, "must be finite and > 0"));
                }
            }
            if !masked_center.is_finite() {
                return Err(bad_field("masked_center", masked_center, "must be finite"));
            }
        }
        Ok(())
    }
}

impl Header {
    /// The message fields agree with the kind and with each other: a text's
    /// length in symbols is what its byte count implies, an audio message's
    /// length what its original length and rate imply. A receiver sizes
    /// nothing from a field this has not checked.
    fn validate_message(&self) -> Result<(), FrameError> {
        match self.kind {
            MessageKind::Text => {
                if !(1..=MAX_SYMBOL_LEN).contains(&self.symbol_len) {
                    return Err(bad_field(
                        "symbol_len",
                        self.symbol_len,
                        format!("a text needs 1..={MAX_SYMBOL_LEN} samples per bit"),
                    ));
                }
                if self.orig_len > chaomask_core::text::MAX_TEXT_BYTES as u64 {
                    return Err(bad_field(
                        "orig_len",
                        self.orig_len,
                        format!(
                            "a text is at most {} bytes",
                            chaomask_core::text::MAX_TEXT_BYTES
                        ),
                    ));
                }
                let want = chaomask_core::text::symbols_len(
                    self.orig_len as usize,
                    self.symbol_len as usize,
                ) as u64;
                if self.message_len.is_some_and(|n| n != want) {
                    return Err(bad_field(
                        "message_len",
                        self.message_len.unwrap_or(0),
                        format!(
                            "a text of {} bytes at {} samples per bit is {want} samples",
                            self.orig_len, self.symbol_len
                        ),
                    ));
                }
            }
            MessageKind::Payload(p) => {
                let params = p.params()?;
                if !(1..=MAX_PAYLOAD_BYTES).contains(&p.len) {
                    return Err(bad_field(
                        "payload length",
                        p.len,
                        format!("must be 1..={MAX_PAYLOAD_BYTES} bytes"),
                    ));
                }
                if self.orig_len != p.len {
                    return Err(bad_field(
                        "orig_len",
                        self.orig_len,
                        format!("a payload's orig_len is its length, {} bytes", p.len),
                    ));
                }
                let want = params.symbol_count(p.coded_len());
                if self.message_len.is_some_and(|n| n != want) {
                    return Err(bad_field(
                        "message_len",
                        self.message_len.unwrap_or(0),
                        format!(
                            "a payload of {} bytes (and its digest) at {} bits per symbol, depth {}, is {want} samples",
                            p.len, p.bits_per_symbol, p.depth
                        ),
                    ));
                }
            }
            MessageKind::Audio => {
                if !SAMPLE_RATE_RANGE.contains(&self.orig_sample_rate) {
                    return Err(bad_field(
                        "orig_sample_rate",
                        self.orig_sample_rate,
                        "an audio message needs its original rate in 1..=1000000 Hz",
                    ));
                }
                if !crate::message::resample_factor_ok(self.orig_sample_rate, self.sample_rate) {
                    return Err(bad_field(
                        "orig_sample_rate",
                        self.orig_sample_rate,
                        format!(
                            "it differs from the sample rate {} Hz by more than {} times (no transmitter resamples that far)",
                            self.sample_rate,
                            crate::message::MAX_RESAMPLE_FACTOR
                        ),
                    ));
                }
                if self.orig_bits == 0 {
                    return Err(bad_field(
                        "orig_bits",
                        self.orig_bits,
                        "an audio message needs its original bit depth",
                    ));
                }
                // The transmitter's resampled length, to within rounding.
                let want = (self.orig_len as f64 * self.sample_rate as f64
                    / self.orig_sample_rate as f64)
                    .round();
                if let Some(n) = self.message_len
                    && (n as f64 - want).abs() > 1.0
                {
                    return Err(bad_field(
                        "message_len",
                        n,
                        format!(
                            "{} samples at {} Hz are {want} samples at {} Hz",
                            self.orig_len, self.orig_sample_rate, self.sample_rate
                        ),
                    ));
                }
            }
        }
        Ok(())
    }
}

fn bad_field(
    field: &'static str,
    value: impl std::fmt::Display,
    why: impl Into<String>,
) -> FrameError {
    FrameError::BadField {
        field,
        value: value.to_string(),
        why: why.into(),
    }
}

// The 16-bit grid is the one `chaomask-core` defines (its `Quant::Pcm16`
// uses it inside the oscillator loop), so both sides share one definition:
// `clamp(round((x - center) / scale * 32767))` to ±32767, NaN to 0, and
// back as `center + q * scale / 32767`.
pub use chaomask_core::link::{pcm16_quantize, pcm16_value};
