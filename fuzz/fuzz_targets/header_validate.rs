//! `Header::validate` on arbitrary header fields, and the encoder and
//! decoder around it.
//!
//! Checks, for every header:
//! - `validate` returns (no panic, no overflow) whatever the fields;
//! - a valid header encodes to exactly `encoded_len` bytes that decode to
//!   the same header; an invalid one encodes to bytes `decode` rejects
//!   (as `Frame::encode` documents) with the same error: `validate` and
//!   `decode` agree.
//!
//! Floats and the length fields are drawn so that the fuzzer reaches the
//! valid ranges too (libFuzzer's comparison tracing does not see float
//! comparisons): a float is raw bits, a small decimal, or one of the
//! boundary values; `message_len` may be the length the other fields imply,
//! give or take a little.
#![no_main]

use arbitrary::{Arbitrary, Unstructured};
use bytes::BytesMut;
use chaomask_channel::{
    Frame, Header, LinkDesign, MessageKind, PayloadContent, PayloadInfo, WireFormat,
};
use libfuzzer_sys::fuzz_target;

/// A float the fuzzer can steer into a range.
#[derive(Debug, Arbitrary)]
enum Float {
    Raw(f64),
    /// `mantissa * 10^-(exp % 8)`.
    Decimal(i32, u8),
    Special(u8),
}

const SPECIAL: [f64; 16] = [
    0.0,
    -0.0,
    f64::NAN,
    f64::INFINITY,
    f64::NEG_INFINITY,
    f64::MIN_POSITIVE,
    f64::MAX,
    f64::MIN,
    1e-3,
    1e-3 - 1e-18,
    1.0,
    1.0 - 1e-16,
    100.0,
    100.000_000_000_001,
    1e4,
    -1e4,
];

impl Float {
    fn value(&self) -> f64 {
        match *self {
            Float::Raw(x) => x,
            Float::Decimal(m, e) => f64::from(m) * 10f64.powi(-i32::from(e % 8)),
            Float::Special(i) => SPECIAL[usize::from(i) % SPECIAL.len()],
        }
    }
}

#[derive(Debug, Arbitrary)]
enum MessageLen {
    Absent,
    Raw(u64),
    /// What `kind`, `orig_len` and the rates imply, plus this.
    Implied(i8),
}

#[derive(Debug, Arbitrary)]
struct Fields {
    sample_rate: u32,
    text: bool,
    masked_state: u8,
    lead_in: u64,
    message_len: MessageLen,
    dt: Float,
    msg_gain: Float,
    wire: u8,
    sync_scale: Float,
    masked_center: Float,
    masked_scale: Float,
    orig_sample_rate: u32,
    orig_bits: u16,
    orig_float: bool,
    symbol_len: u32,
    text_amplitude: Float,
    orig_len: u64,
    held: bool,
    design: Float,
    /// A digital payload (wire v3) instead of audio or text.
    payload: bool,
    bits_per_symbol: u8,
    depth: u16,
    content: u8,
}

impl Fields {
    fn header(&self) -> Header {
        let kind = if self.payload {
            MessageKind::Payload(PayloadInfo {
                bits_per_symbol: self.bits_per_symbol,
                depth: self.depth,
                len: self.orig_len,
                content: match self.content % 3 {
                    0 => PayloadContent::Text,
                    1 => PayloadContent::File,
                    _ => PayloadContent::Age,
                },
            })
        } else if self.text {
            MessageKind::Text
        } else {
            MessageKind::Audio
        };
        let implied = || -> u64 {
            match kind {
                MessageKind::Text => (self.orig_len.min(1 << 21) + 10)
                    .saturating_mul(8)
                    .saturating_mul(u64::from(self.symbol_len)),
                MessageKind::Audio => (self.orig_len as f64 * f64::from(self.sample_rate)
                    / f64::from(self.orig_sample_rate.max(1)))
                .round() as u64,
                MessageKind::Payload(p) => {
                    chaomask_core::payload::PayloadParams::new(p.bits_per_symbol, p.depth)
                        .map(|q| q.symbol_count(p.len.min(1 << 40) + 32))
                        .unwrap_or(0)
                }
            }
        };
        Header {
            sample_rate: self.sample_rate,
            kind,
            masked_state: self.masked_state,
            lead_in: self.lead_in,
            message_len: match self.message_len {
                MessageLen::Absent => None,
                MessageLen::Raw(n) => Some(n),
                MessageLen::Implied(d) => Some(implied().saturating_add_signed(i64::from(d))),
            },
            dt: self.dt.value(),
            msg_gain: self.msg_gain.value(),
            wire: match self.wire % 3 {
                0 => WireFormat::F32,
                1 => WireFormat::F64,
                _ => WireFormat::Pcm16 {
                    sync_scale: self.sync_scale.value(),
                    masked_center: self.masked_center.value(),
                    masked_scale: self.masked_scale.value(),
                },
            },
            orig_sample_rate: self.orig_sample_rate,
            orig_bits: self.orig_bits,
            orig_float: self.orig_float,
            symbol_len: self.symbol_len,
            text_amplitude: self.text_amplitude.value(),
            orig_len: self.orig_len,
            design: if self.held {
                LinkDesign::Held {
                    beta: self.design.value(),
                }
            } else {
                LinkDesign::Injection {
                    sigma: self.design.value(),
                }
            },
        }
    }
}

fuzz_target!(|data: &[u8]| {
    let Ok(fields) = Fields::arbitrary_take_rest(Unstructured::new(data)) else {
        return;
    };
    let header = fields.header();
    let valid = header.validate();
    let frame = Frame::Header(header.clone());
    assert_eq!(frame.validate(), valid, "Frame::validate of a header");
    let mut buf = BytesMut::new();
    frame.encode(&mut buf);
    assert_eq!(buf.len(), frame.encoded_len());
    let decoded = Frame::decode(&mut buf);
    match (valid, decoded) {
        (Ok(()), Ok(Some(Frame::Header(back)))) => {
            assert!(buf.is_empty(), "a decoded header left bytes behind");
            assert_eq!(back, header, "header round trip");
        }
        (Ok(()), other) => panic!("a valid header does not decode: {other:?}\n{header:?}"),
        // The encoder writes only known tags, so decode fails for the
        // reason validate gives.
        (Err(e), Err(d)) => assert_eq!(e, d, "decode and validate disagree on why"),
        (Err(e), other) => {
            panic!("an invalid header ({e}) decodes: {other:?}\n{header:?}")
        }
    }
});
