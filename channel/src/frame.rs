//! The chaomask wire format: one versioned [`Frame`] type with sans-IO
//! [`Frame::encode`] / [`Frame::decode`] on [`bytes`], shared by the TCP
//! codec, single UDP datagrams and the WAV file's `cmsk` chunk.
//!
//! # Byte layout (version 2, everything little-endian)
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
//! **Header** payload (80 bytes, or 104 when the wire is `Pcm16`):
//!
//! | off | size | field |
//! |----:|-----:|-------|
//! | 0  | 4 | `sample_rate` u32 (1..=1 000 000) |
//! | 4  | 1 | `kind`: 0 Audio, 1 Text |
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
//! | 60 | 8 | `orig_len` u64: message length in samples at the original rate (audio) or bytes (text) |
//! | 68 | 1 | `design`: the receiver coupling the lead-in was sized for: 0 designed injection, 1 the paper's held `u = beta e2` |
//! | 69 | 3 | reserved: written 0, ignored on read |
//! | 72 | 8 | `design` value f64: sigma (finite, > 0) for 0, beta (finite) for 1 |
//! | 80 | 24 | Pcm16 only: `sync_scale`, `masked_center`, `masked_scale` f64 (finite; scales > 0) |
//!
//! Version 2 added `design` (the contract between the transmitter's
//! lead-in and the receiver's coupling).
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

use bytes::{Buf, BufMut, BytesMut};
use thiserror::Error;

/// The wire version this build speaks.
pub const VERSION: u8 = 2;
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

const TYPE_HEADER: u8 = 1;
const TYPE_DATA: u8 = 2;
const TYPE_END: u8 = 3;
const HEADER_LEN: usize = 80;
const HEADER_PCM16_EXTRA: usize = 24;
const DATA_FIXED_LEN: usize = 24;
const END_LEN: usize = 20;

/// Why bytes could not be decoded into a frame (or a frame is not fit to send).
#[derive(Debug, Error, Clone, PartialEq)]
pub enum FrameError {
    #[error("not a chaomask frame: expected magic \"CMSK\", got {got:02x?}")]
    BadMagic { got: Vec<u8> },
    #[error(
        "peer speaks wire version {got}, this build speaks {expected}; run the same chaomask version on both ends"
    )]
    VersionMismatch { got: u8, expected: u8 },
    #[error("frame payload of {len} bytes exceeds the limit of {max} bytes")]
    FrameTooLarge { len: usize, max: usize },
    #[error("unknown frame type {ty} (known: 1 Header, 2 Data, 3 End)")]
    UnknownFrameType { ty: u8 },
    #[error("{frame} frame payload is {len} bytes, expected {expected}")]
    BadLength {
        frame: &'static str,
        len: usize,
        expected: usize,
    },
    #[error("data frame carries {count} pairs, at most {max} fit in one {kind:?} frame")]
    TooManyPairs {
        count: usize,
        max: usize,
        kind: SampleKind,
    },
    #[error("sample rate {rate} Hz is outside 1..=1000000 Hz")]
    BadSampleRate { rate: u32 },
    #[error("header field {field} = {value} is invalid: {why}")]
    BadField {
        field: &'static str,
        value: String,
        why: &'static str,
    },
    #[error("malformed frame: {what}")]
    Malformed { what: String },
}

/// What the message samples encode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MessageKind {
    Audio,
    Text,
}

/// How a Data frame stores each value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SampleKind {
    F32,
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
    F32,
    F64,
    /// 16-bit PCM (WAV file transport only); see [`pcm16_quantize`].
    Pcm16 {
        sync_scale: f64,
        masked_center: f64,
        masked_scale: f64,
    },
}

impl WireFormat {
    /// The sample kind Data frames should use for this wire format.
    pub fn sample_kind(&self) -> SampleKind {
        match self {
            WireFormat::F32 => SampleKind::F32,
            WireFormat::F64 | WireFormat::Pcm16 { .. } => SampleKind::F64,
        }
    }
}

/// Stream parameters, sent first.
#[derive(Debug, Clone, PartialEq)]
pub struct Header {
    /// Simulation / sample clock in Hz (1..=1 000 000).
    pub sample_rate: u32,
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

/// The receiver coupling a transmission's lead-in was sized for: a
/// receiver with another one may not be locked when the message starts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LinkDesign {
    /// The injection gain designed on the discrete map with error decay
    /// `sigma` per time unit (`chaomask-rx --sigma`).
    Injection { sigma: f64 },
    /// The paper's `u = beta e2`, sampled and held (`chaomask-rx --beta`).
    Held { beta: f64 },
}

impl std::fmt::Display for LinkDesign {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LinkDesign::Injection { sigma } => {
                write!(f, "the designed injection with sigma = {sigma}")
            }
            LinkDesign::Held { beta } => write!(f, "the held u = beta e2 with beta = {beta}"),
        }
    }
}

/// A run of consecutive `[sync, masked]` sample pairs.
#[derive(Debug, Clone, PartialEq)]
pub struct Data {
    /// Frame sequence number, from 0.
    pub seq: u64,
    /// Index of `pairs[0]` in the whole stream.
    pub first_sample: u64,
    pub format: SampleKind,
    /// `[sync, masked]`.
    pub pairs: Vec<[f64; 2]>,
}

/// Stream trailer: totals and a CRC over every pair (see [`Crc`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct End {
    pub total_samples: u64,
    pub total_frames: u64,
    pub crc32: u32,
}

/// One unit on the wire.
#[derive(Debug, Clone, PartialEq)]
pub enum Frame {
    Header(Header),
    Data(Data),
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
        if !(self.dt.is_finite() && self.dt > 0.0) {
            return Err(bad_field("dt", self.dt, "must be finite and > 0"));
        }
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
            LinkDesign::Injection { sigma } if !(sigma.is_finite() && sigma > 0.0) => {
                return Err(bad_field("design sigma", sigma, "must be finite and > 0"));
            }
            LinkDesign::Held { beta } if !beta.is_finite() => {
                return Err(bad_field("design beta", beta, "must be finite"));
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

fn bad_field(field: &'static str, value: impl std::fmt::Display, why: &'static str) -> FrameError {
    FrameError::BadField {
        field,
        value: value.to_string(),
        why,
    }
}

impl Frame {
    /// Payload length of this frame once encoded.
    pub fn payload_len(&self) -> usize {
        match self {
            Frame::Header(h) => match h.wire {
                WireFormat::Pcm16 { .. } => HEADER_LEN + HEADER_PCM16_EXTRA,
                _ => HEADER_LEN,
            },
            Frame::Data(d) => DATA_FIXED_LEN + d.pairs.len() * 2 * d.format.width(),
            Frame::End(_) => END_LEN,
        }
    }

    /// Total encoded length, prefix included.
    pub fn encoded_len(&self) -> usize {
        PREFIX_LEN + self.payload_len()
    }

    /// Checks that `decode` would accept this frame once encoded. Senders call
    /// this before [`Frame::encode`], which itself never fails.
    pub fn validate(&self) -> Result<(), FrameError> {
        match self {
            Frame::Header(h) => h.validate(),
            Frame::Data(d) => {
                let max = d.format.max_pairs();
                if d.pairs.len() > max {
                    Err(FrameError::TooManyPairs {
                        count: d.pairs.len(),
                        max,
                        kind: d.format,
                    })
                } else if d.first_sample.checked_add(d.pairs.len() as u64).is_none() {
                    Err(FrameError::Malformed {
                        what: format!(
                            "data frame first_sample {} + {} pairs overflows",
                            d.first_sample,
                            d.pairs.len()
                        ),
                    })
                } else {
                    Ok(())
                }
            }
            Frame::End(_) => Ok(()),
        }
    }

    /// Appends the encoded frame to `dst`. Does not validate: an invalid
    /// frame (see [`Frame::validate`]) encodes to bytes `decode` rejects.
    pub fn encode(&self, dst: &mut BytesMut) {
        let len = self.payload_len();
        dst.reserve(PREFIX_LEN + len);
        dst.put_slice(&MAGIC);
        dst.put_u8(VERSION);
        dst.put_u8(match self {
            Frame::Header(_) => TYPE_HEADER,
            Frame::Data(_) => TYPE_DATA,
            Frame::End(_) => TYPE_END,
        });
        dst.put_u32_le(len as u32);
        match self {
            Frame::Header(h) => encode_header(h, dst),
            Frame::Data(d) => encode_data(d, dst),
            Frame::End(e) => {
                dst.put_u64_le(e.total_samples);
                dst.put_u64_le(e.total_frames);
                dst.put_u32_le(e.crc32);
            }
        }
    }

    /// Decodes one frame from the front of `src`.
    ///
    /// Returns `Ok(None)` and consumes nothing when `src` holds only the
    /// beginning of a valid frame. On success the frame's bytes are consumed.
    /// Errors are reported as early as the offending bytes arrive.
    pub fn decode(src: &mut BytesMut) -> Result<Option<Frame>, FrameError> {
        let Some(payload_len) = check_prefix(src)? else {
            return Ok(None);
        };
        if src.len() < PREFIX_LEN + payload_len {
            // Bounded by MAX_FRAME_BYTES, so reserving is safe and saves the
            // I/O layer from growing the buffer piecemeal.
            src.reserve(PREFIX_LEN + payload_len - src.len());
            return Ok(None);
        }
        let ty = src[5];
        let payload = &src[PREFIX_LEN..PREFIX_LEN + payload_len];
        let frame = match ty {
            TYPE_HEADER => Frame::Header(decode_header(payload)?),
            TYPE_DATA => Frame::Data(decode_data(payload)?),
            TYPE_END => Frame::End(decode_end(payload)?),
            _ => unreachable!("check_prefix rejects unknown types"),
        };
        src.advance(PREFIX_LEN + payload_len);
        Ok(Some(frame))
    }
}

/// Validates whatever part of the prefix is present. Returns the payload
/// length once the whole prefix is there.
fn check_prefix(src: &[u8]) -> Result<Option<usize>, FrameError> {
    let n = src.len().min(MAGIC.len());
    if src[..n] != MAGIC[..n] {
        return Err(FrameError::BadMagic {
            got: src[..n].to_vec(),
        });
    }
    if src.len() > 4 && src[4] != VERSION {
        return Err(FrameError::VersionMismatch {
            got: src[4],
            expected: VERSION,
        });
    }
    if src.len() > 5 && !matches!(src[5], TYPE_HEADER | TYPE_DATA | TYPE_END) {
        return Err(FrameError::UnknownFrameType { ty: src[5] });
    }
    if src.len() < PREFIX_LEN {
        return Ok(None);
    }
    let len = u32::from_le_bytes([src[6], src[7], src[8], src[9]]) as usize;
    if len > MAX_FRAME_BYTES {
        return Err(FrameError::FrameTooLarge {
            len,
            max: MAX_FRAME_BYTES,
        });
    }
    Ok(Some(len))
}

fn encode_header(h: &Header, dst: &mut BytesMut) {
    dst.put_u32_le(h.sample_rate);
    dst.put_u8(match h.kind {
        MessageKind::Audio => 0,
        MessageKind::Text => 1,
    });
    dst.put_u8(h.masked_state);
    dst.put_u8(match h.wire {
        WireFormat::F32 => 0,
        WireFormat::F64 => 1,
        WireFormat::Pcm16 { .. } => 2,
    });
    dst.put_u8(u8::from(h.message_len.is_some()) | (u8::from(h.orig_float) << 1));
    dst.put_u64_le(h.lead_in);
    dst.put_u64_le(h.message_len.unwrap_or(0));
    dst.put_f64_le(h.dt);
    dst.put_f64_le(h.msg_gain);
    dst.put_u32_le(h.orig_sample_rate);
    dst.put_u16_le(h.orig_bits);
    dst.put_u16_le(0);
    dst.put_u32_le(h.symbol_len);
    dst.put_f64_le(h.text_amplitude);
    dst.put_u64_le(h.orig_len);
    let (tag, value) = match h.design {
        LinkDesign::Injection { sigma } => (0u8, sigma),
        LinkDesign::Held { beta } => (1u8, beta),
    };
    dst.put_u8(tag);
    dst.put_bytes(0, 3);
    dst.put_f64_le(value);
    if let WireFormat::Pcm16 {
        sync_scale,
        masked_center,
        masked_scale,
    } = h.wire
    {
        dst.put_f64_le(sync_scale);
        dst.put_f64_le(masked_center);
        dst.put_f64_le(masked_scale);
    }
}

fn decode_header(mut p: &[u8]) -> Result<Header, FrameError> {
    if p.len() < HEADER_LEN {
        return Err(FrameError::BadLength {
            frame: "header",
            len: p.len(),
            expected: HEADER_LEN,
        });
    }
    let total = p.len();
    let sample_rate = p.get_u32_le();
    let kind = match p.get_u8() {
        0 => MessageKind::Audio,
        1 => MessageKind::Text,
        k => return Err(bad_field("kind", k, "must be 0 (audio) or 1 (text)")),
    };
    let masked_state = p.get_u8();
    let wire_tag = p.get_u8();
    let expected = match wire_tag {
        0 | 1 => HEADER_LEN,
        2 => HEADER_LEN + HEADER_PCM16_EXTRA,
        t => {
            return Err(bad_field(
                "wire",
                t,
                "must be 0 (f32), 1 (f64) or 2 (pcm16)",
            ));
        }
    };
    if total != expected {
        return Err(FrameError::BadLength {
            frame: "header",
            len: total,
            expected,
        });
    }
    let flags = p.get_u8();
    if flags & !0b11 != 0 {
        return Err(bad_field("flags", flags, "unknown flag bits set"));
    }
    let lead_in = p.get_u64_le();
    let message_len = p.get_u64_le();
    let dt = p.get_f64_le();
    let msg_gain = p.get_f64_le();
    let orig_sample_rate = p.get_u32_le();
    let orig_bits = p.get_u16_le();
    let _reserved = p.get_u16_le();
    let symbol_len = p.get_u32_le();
    let text_amplitude = p.get_f64_le();
    let orig_len = p.get_u64_le();
    let design_tag = p.get_u8();
    p.advance(3);
    let design_value = p.get_f64_le();
    let design = match design_tag {
        0 => LinkDesign::Injection {
            sigma: design_value,
        },
        1 => LinkDesign::Held { beta: design_value },
        t => {
            return Err(bad_field(
                "design",
                t,
                "must be 0 (designed injection) or 1 (held beta)",
            ));
        }
    };
    let wire = match wire_tag {
        0 => WireFormat::F32,
        1 => WireFormat::F64,
        _ => WireFormat::Pcm16 {
            sync_scale: p.get_f64_le(),
            masked_center: p.get_f64_le(),
            masked_scale: p.get_f64_le(),
        },
    };
    let h = Header {
        sample_rate,
        kind,
        masked_state,
        lead_in,
        message_len: (flags & 1 != 0).then_some(message_len),
        dt,
        msg_gain,
        wire,
        orig_sample_rate,
        orig_bits,
        orig_float: flags & 2 != 0,
        symbol_len,
        text_amplitude,
        orig_len,
        design,
    };
    h.validate()?;
    Ok(h)
}

fn encode_data(d: &Data, dst: &mut BytesMut) {
    dst.put_u64_le(d.seq);
    dst.put_u64_le(d.first_sample);
    dst.put_u8(d.format.tag());
    dst.put_slice(&[0; 3]);
    dst.put_u32_le(d.pairs.len() as u32);
    // Write through a fixed stack buffer: one bounds check per chunk rather
    // than per value keeps the encoder well above loopback TCP speed.
    let mut buf = [0u8; 4096];
    match d.format {
        SampleKind::F32 => {
            for chunk in d.pairs.chunks(buf.len() / 8) {
                for (out, p) in buf.chunks_exact_mut(8).zip(chunk) {
                    out[..4].copy_from_slice(&(p[0] as f32).to_le_bytes());
                    out[4..].copy_from_slice(&(p[1] as f32).to_le_bytes());
                }
                dst.put_slice(&buf[..chunk.len() * 8]);
            }
        }
        SampleKind::F64 => {
            for chunk in d.pairs.chunks(buf.len() / 16) {
                for (out, p) in buf.chunks_exact_mut(16).zip(chunk) {
                    out[..8].copy_from_slice(&p[0].to_le_bytes());
                    out[8..].copy_from_slice(&p[1].to_le_bytes());
                }
                dst.put_slice(&buf[..chunk.len() * 16]);
            }
        }
    }
}

fn decode_data(mut p: &[u8]) -> Result<Data, FrameError> {
    if p.len() < DATA_FIXED_LEN {
        return Err(FrameError::BadLength {
            frame: "data",
            len: p.len(),
            expected: DATA_FIXED_LEN,
        });
    }
    let total = p.len();
    let seq = p.get_u64_le();
    let first_sample = p.get_u64_le();
    let format = match p.get_u8() {
        0 => SampleKind::F32,
        1 => SampleKind::F64,
        k => {
            return Err(FrameError::Malformed {
                what: format!("data frame sample kind {k} (known: 0 f32, 1 f64)"),
            });
        }
    };
    p.advance(3);
    let count = p.get_u32_le() as usize;
    if count > format.max_pairs() {
        return Err(FrameError::TooManyPairs {
            count,
            max: format.max_pairs(),
            kind: format,
        });
    }
    let expected = DATA_FIXED_LEN + count * 2 * format.width();
    if total != expected {
        return Err(FrameError::BadLength {
            frame: "data",
            len: total,
            expected,
        });
    }
    if first_sample.checked_add(count as u64).is_none() {
        return Err(FrameError::Malformed {
            what: format!("data frame first_sample {first_sample} + {count} pairs overflows"),
        });
    }
    // `count` is bounded above and matches the payload, so this is ≤ 1 MiB.
    let pairs = match format {
        SampleKind::F32 => p
            .chunks_exact(8)
            .map(|c| {
                [
                    f32::from_le_bytes([c[0], c[1], c[2], c[3]]) as f64,
                    f32::from_le_bytes([c[4], c[5], c[6], c[7]]) as f64,
                ]
            })
            .collect(),
        SampleKind::F64 => p
            .chunks_exact(16)
            .map(|c| {
                let (a, b) = c.split_at(8);
                [
                    f64::from_le_bytes(a.try_into().expect("8 bytes")),
                    f64::from_le_bytes(b.try_into().expect("8 bytes")),
                ]
            })
            .collect(),
    };
    Ok(Data {
        seq,
        first_sample,
        format,
        pairs,
    })
}

fn decode_end(mut p: &[u8]) -> Result<End, FrameError> {
    if p.len() != END_LEN {
        return Err(FrameError::BadLength {
            frame: "end",
            len: p.len(),
            expected: END_LEN,
        });
    }
    Ok(End {
        total_samples: p.get_u64_le(),
        total_frames: p.get_u64_le(),
        crc32: p.get_u32_le(),
    })
}

/// Running CRC-32 over a stream's pairs, so `End::crc32` can be checked.
///
/// Feed it every Data frame in sequence order. Each value is first rounded
/// to the frame's [`SampleKind`] (exactly what the receiver decodes), then
/// hashed as its `f64` little-endian bytes, `sync` before `masked`. Because
/// it hashes values rather than frames, how the stream is chunked does not
/// matter.
#[derive(Debug, Clone, Default)]
pub struct Crc {
    hasher: crc32fast::Hasher,
}

impl Crc {
    pub fn new() -> Self {
        Self::default()
    }

    /// Feeds `pairs` as they look after travelling as `kind`.
    pub fn update(&mut self, kind: SampleKind, pairs: &[[f64; 2]]) {
        let mut buf = [0u8; 4096];
        for chunk in pairs.chunks(buf.len() / 16) {
            for (out, p) in buf.chunks_exact_mut(16).zip(chunk) {
                out[..8].copy_from_slice(&kind.round(p[0]).to_le_bytes());
                out[8..].copy_from_slice(&kind.round(p[1]).to_le_bytes());
            }
            self.hasher.update(&buf[..chunk.len() * 16]);
        }
    }

    /// Feeds one Data frame.
    pub fn update_frame(&mut self, data: &Data) {
        self.update(data.format, &data.pairs);
    }

    /// The CRC of everything fed so far.
    pub fn value(&self) -> u32 {
        self.hasher.clone().finalize()
    }
}

// The 16-bit grid is the one `chaomask-core` defines (its `Quant::Pcm16`
// uses it inside the oscillator loop), so both sides share one definition:
// `clamp(round((x - center) / scale * 32767))` to ±32767, NaN to 0, and
// back as `center + q * scale / 32767`.
pub use chaomask_core::link::{pcm16_quantize, pcm16_value};

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    pub(crate) fn header(wire: WireFormat) -> Header {
        Header {
            sample_rate: 48_000,
            kind: MessageKind::Audio,
            masked_state: 3,
            lead_in: 1000,
            message_len: Some(123_456),
            dt: 0.001,
            msg_gain: 0.05,
            wire,
            orig_sample_rate: 8000,
            orig_bits: 16,
            orig_float: false,
            symbol_len: 0,
            text_amplitude: 0.0,
            orig_len: 0,
            design: LinkDesign::Injection { sigma: 2.0 },
        }
    }

    fn round_trip(f: &Frame) -> Frame {
        let mut buf = BytesMut::new();
        f.encode(&mut buf);
        assert_eq!(buf.len(), f.encoded_len());
        let got = Frame::decode(&mut buf).unwrap().unwrap();
        assert!(buf.is_empty());
        got
    }

    #[test]
    fn header_round_trips_for_every_wire() {
        for wire in [
            WireFormat::F32,
            WireFormat::F64,
            WireFormat::Pcm16 {
                sync_scale: 20.0,
                masked_center: 25.0,
                masked_scale: 30.0,
            },
        ] {
            let f = Frame::Header(header(wire));
            assert_eq!(round_trip(&f), f);
        }
        let mut text = header(WireFormat::F64);
        text.kind = MessageKind::Text;
        text.message_len = None;
        text.orig_float = true;
        text.symbol_len = 64;
        text.text_amplitude = 0.5;
        let f = Frame::Header(text);
        assert_eq!(round_trip(&f), f);
    }

    #[test]
    fn data_and_end_round_trip() {
        let pairs: Vec<[f64; 2]> = (0..1000)
            .map(|i| [i as f64 * 0.5, -(i as f64) * 0.25])
            .collect();
        for format in [SampleKind::F32, SampleKind::F64] {
            let f = Frame::Data(Data {
                seq: 7,
                first_sample: 7000,
                format,
                pairs: pairs.clone(),
            });
            assert_eq!(round_trip(&f), f);
        }
        let f = Frame::End(End {
            total_samples: 9,
            total_frames: 2,
            crc32: 0xdead_beef,
        });
        assert_eq!(round_trip(&f), f);
    }

    #[test]
    fn f32_data_is_rounded_by_the_sender() {
        let f = Frame::Data(Data {
            seq: 0,
            first_sample: 0,
            format: SampleKind::F32,
            pairs: vec![[0.1, 1.0 / 3.0]],
        });
        let Frame::Data(d) = round_trip(&f) else {
            panic!()
        };
        assert_eq!(d.pairs[0], [0.1f32 as f64, (1.0f32 / 3.0) as f64]);
    }

    #[test]
    fn every_prefix_of_a_frame_is_incomplete_and_consumes_nothing() {
        let mut whole = BytesMut::new();
        Frame::Header(header(WireFormat::F32)).encode(&mut whole);
        for n in 0..whole.len() {
            let mut part = BytesMut::from(&whole[..n]);
            assert_eq!(Frame::decode(&mut part), Ok(None), "prefix {n}");
            assert_eq!(part.len(), n);
        }
    }

    #[test]
    fn two_frames_in_one_buffer_decode_in_order() {
        let mut buf = BytesMut::new();
        let a = Frame::End(End {
            total_samples: 1,
            total_frames: 1,
            crc32: 1,
        });
        let b = Frame::Header(header(WireFormat::F64));
        a.encode(&mut buf);
        b.encode(&mut buf);
        buf.extend_from_slice(b"CM");
        assert_eq!(Frame::decode(&mut buf).unwrap(), Some(a));
        assert_eq!(Frame::decode(&mut buf).unwrap(), Some(b));
        assert_eq!(Frame::decode(&mut buf).unwrap(), None);
        assert_eq!(&buf[..], b"CM");
    }

    #[test]
    fn the_design_field_round_trips_and_is_checked() {
        let mut h = header(WireFormat::F32);
        for d in [
            LinkDesign::Injection { sigma: 2.0 },
            LinkDesign::Held { beta: -10.0 },
        ] {
            h.design = d;
            let mut buf = BytesMut::new();
            Frame::Header(h.clone()).encode(&mut buf);
            assert_eq!(
                Frame::decode(&mut buf).unwrap(),
                Some(Frame::Header(h.clone()))
            );
        }
        h.design = LinkDesign::Injection { sigma: -1.0 };
        assert!(h.validate().unwrap_err().to_string().contains("sigma"));
        // An unknown design tag (offset 68 of the payload) is refused.
        h.design = LinkDesign::Injection { sigma: 2.0 };
        let mut buf = BytesMut::new();
        Frame::Header(h).encode(&mut buf);
        buf[10 + 68] = 7;
        let e = Frame::decode(&mut buf).unwrap_err().to_string();
        assert!(e.contains("design"), "{e}");
    }

    #[test]
    fn version_mismatch_names_both_versions() {
        let mut buf = BytesMut::from(&b"CMSK\x07"[..]);
        let err = Frame::decode(&mut buf).unwrap_err();
        assert_eq!(
            err,
            FrameError::VersionMismatch {
                got: 7,
                expected: VERSION
            }
        );
        assert!(
            err.to_string()
                .contains("peer speaks wire version 7, this build speaks 2")
        );
    }

    #[test]
    fn garbage_is_rejected_at_the_first_byte() {
        let mut buf = BytesMut::from(&b"GET / HTTP/1.1\r\n"[..]);
        assert!(matches!(
            Frame::decode(&mut buf),
            Err(FrameError::BadMagic { .. })
        ));
        let mut buf = BytesMut::from(&b"X"[..]);
        assert!(matches!(
            Frame::decode(&mut buf),
            Err(FrameError::BadMagic { .. })
        ));
    }

    #[test]
    fn oversize_is_rejected_before_the_payload_arrives() {
        let mut buf = BytesMut::from(&b"CMSK\x02\x02"[..]);
        buf.put_u32_le(u32::MAX);
        assert_eq!(
            Frame::decode(&mut buf),
            Err(FrameError::FrameTooLarge {
                len: u32::MAX as usize,
                max: MAX_FRAME_BYTES
            })
        );
    }

    #[test]
    fn unknown_type_and_bad_lengths_are_errors() {
        let mut buf = BytesMut::from(&b"CMSK\x02\x09"[..]);
        assert_eq!(
            Frame::decode(&mut buf),
            Err(FrameError::UnknownFrameType { ty: 9 })
        );
        let mut buf = BytesMut::from(&b"CMSK\x02\x03"[..]);
        buf.put_u32_le(3);
        buf.put_slice(&[0; 3]);
        assert!(matches!(
            Frame::decode(&mut buf),
            Err(FrameError::BadLength { frame: "end", .. })
        ));
        // A data frame whose count disagrees with its length.
        let mut good = BytesMut::new();
        Frame::Data(Data {
            seq: 0,
            first_sample: 0,
            format: SampleKind::F32,
            pairs: vec![[1.0, 2.0]; 4],
        })
        .encode(&mut good);
        good[PREFIX_LEN + 20] = 5;
        assert!(matches!(
            Frame::decode(&mut good),
            Err(FrameError::BadLength { frame: "data", .. })
        ));
    }

    #[test]
    fn header_bounds_are_enforced_on_decode() {
        let mut h = header(WireFormat::F32);
        h.sample_rate = 2_000_000;
        let mut buf = BytesMut::new();
        Frame::Header(h).encode(&mut buf);
        assert_eq!(
            Frame::decode(&mut buf),
            Err(FrameError::BadSampleRate { rate: 2_000_000 })
        );
        let mut h = header(WireFormat::F32);
        h.dt = f64::NAN;
        let mut buf = BytesMut::new();
        Frame::Header(h).encode(&mut buf);
        assert!(matches!(
            Frame::decode(&mut buf),
            Err(FrameError::BadField { field: "dt", .. })
        ));
    }

    #[test]
    fn too_many_pairs_is_caught_by_validate() {
        let d = Frame::Data(Data {
            seq: 0,
            first_sample: 0,
            format: SampleKind::F64,
            pairs: vec![[0.0; 2]; SampleKind::F64.max_pairs() + 1],
        });
        assert!(matches!(d.validate(), Err(FrameError::TooManyPairs { .. })));
        assert_eq!(SampleKind::F32.max_pairs(), MAX_PAIRS_PER_FRAME);
    }

    #[test]
    fn crc_ignores_chunking_and_sees_rounding() {
        let pairs: Vec<[f64; 2]> = (0..5000).map(|i| [i as f64 / 7.0, 1.0]).collect();
        let mut whole = Crc::new();
        whole.update(SampleKind::F32, &pairs);
        let mut parts = Crc::new();
        for c in pairs.chunks(333) {
            parts.update(SampleKind::F32, c);
        }
        assert_eq!(whole.value(), parts.value());
        let mut f64crc = Crc::new();
        f64crc.update(SampleKind::F64, &pairs);
        assert_ne!(whole.value(), f64crc.value());
    }

    #[test]
    fn pcm16_quantiser_is_exact_and_clamps() {
        let (scale, center) = (30.0, 25.0);
        assert_eq!(pcm16_quantize(center, scale, center), 0);
        assert_eq!(pcm16_quantize(center + scale, scale, center), 32767);
        assert_eq!(pcm16_quantize(center - 10.0 * scale, scale, center), -32767);
        assert_eq!(pcm16_quantize(1e300, scale, center), 32767);
        assert_eq!(pcm16_quantize(f64::NAN, scale, center), 0);
        for q in [-32767i16, -1, 0, 1, 12345, 32767] {
            let v = pcm16_value(q, scale, center);
            assert_eq!(pcm16_quantize(v, scale, center), q);
        }
    }

    fn arb_wire() -> impl Strategy<Value = WireFormat> {
        prop_oneof![
            Just(WireFormat::F32),
            Just(WireFormat::F64),
            (1e-6..1e6f64, -1e6..1e6f64, 1e-6..1e6f64).prop_map(|(a, b, c)| {
                WireFormat::Pcm16 {
                    sync_scale: a,
                    masked_center: b,
                    masked_scale: c,
                }
            }),
        ]
    }

    fn arb_frame() -> impl Strategy<Value = Frame> {
        let header = (
            (1u32..=1_000_000, any::<bool>(), any::<bool>(), any::<u64>()),
            (
                proptest::option::of(any::<u64>()),
                1e-9..1e3f64,
                1e-6..1e6f64,
                arb_wire(),
            ),
            (
                any::<u32>(),
                prop_oneof![Just(0u16), Just(8), Just(16), Just(24), Just(32)],
                any::<bool>(),
                any::<u32>(),
                -1e3..1e3f64,
            ),
        )
            .prop_map(
                |((sr, text, x3, lead), (ml, dt, g, wire), (osr, ob, of, sl, ta))| {
                    Frame::Header(Header {
                        sample_rate: sr,
                        kind: if text {
                            MessageKind::Text
                        } else {
                            MessageKind::Audio
                        },
                        masked_state: if x3 { 3 } else { 1 },
                        lead_in: lead,
                        message_len: ml,
                        dt,
                        msg_gain: g,
                        wire,
                        orig_sample_rate: osr,
                        orig_bits: ob,
                        orig_float: of,
                        symbol_len: sl,
                        text_amplitude: ta,
                        orig_len: sl as u64 * 3,
                        design: if of {
                            LinkDesign::Held { beta: -g }
                        } else {
                            LinkDesign::Injection { sigma: dt }
                        },
                    })
                },
            );
        let data = (
            any::<u64>(),
            0u64..u64::MAX / 2,
            any::<bool>(),
            proptest::collection::vec(any::<[f64; 2]>(), 0..300),
        )
            .prop_map(|(seq, first, f32_, pairs)| {
                let format = if f32_ {
                    SampleKind::F32
                } else {
                    SampleKind::F64
                };
                Frame::Data(Data {
                    seq,
                    first_sample: first,
                    format,
                    pairs,
                })
            });
        let end = (any::<u64>(), any::<u64>(), any::<u32>()).prop_map(|(s, f, c)| {
            Frame::End(End {
                total_samples: s,
                total_frames: f,
                crc32: c,
            })
        });
        prop_oneof![header, data, end]
    }

    /// Compares with NaN == NaN (bitwise after rounding), since arbitrary
    /// f64 include NaNs.
    fn same(a: &Frame, b: &Frame) -> bool {
        match (a, b) {
            (Frame::Data(x), Frame::Data(y)) => {
                x.seq == y.seq
                    && x.first_sample == y.first_sample
                    && x.format == y.format
                    && x.pairs.len() == y.pairs.len()
                    && x.pairs.iter().zip(&y.pairs).all(|(p, q)| {
                        (0..2).all(|i| {
                            let r = x.format.round(p[i]);
                            r.to_bits() == q[i].to_bits() || (r.is_nan() && q[i].is_nan())
                        })
                    })
            }
            _ => a == b,
        }
    }

    proptest! {
        #[test]
        fn encode_decode_round_trips(f in arb_frame()) {
            prop_assert!(f.validate().is_ok());
            let mut buf = BytesMut::new();
            f.encode(&mut buf);
            let got = Frame::decode(&mut buf).unwrap().unwrap();
            prop_assert!(buf.is_empty());
            prop_assert!(same(&f, &got), "{f:?} != {got:?}");
        }

        #[test]
        fn decode_never_panics_on_garbage(bytes in proptest::collection::vec(any::<u8>(), 0..2048)) {
            let mut buf = BytesMut::from(&bytes[..]);
            let _ = Frame::decode(&mut buf);
            // Bounded: decode may reserve at most one maximal frame.
            prop_assert!(buf.capacity() <= PREFIX_LEN + MAX_FRAME_BYTES + bytes.len());
        }

        #[test]
        fn decode_never_panics_on_a_valid_prefix_with_garbage(
            ty in 0u8..5,
            len in any::<u32>(),
            rest in proptest::collection::vec(any::<u8>(), 0..512),
        ) {
            let mut buf = BytesMut::from(&b"CMSK\x02"[..]);
            buf.put_u8(ty);
            buf.put_u32_le(len);
            buf.put_slice(&rest);
            let before = buf.len();
            if let Ok(None) = Frame::decode(&mut buf) {
                prop_assert_eq!(buf.len(), before);
            }
            prop_assert!(buf.capacity() <= PREFIX_LEN + MAX_FRAME_BYTES + before);
        }
    }
}
