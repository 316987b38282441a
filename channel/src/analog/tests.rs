//! Unit tests of the analog framing: the header block, the m-sequence, the
//! scale and the encoder's rate check.

use super::*;
use crate::frame::{Header, MessageKind, WireFormat};

fn header() -> Header {
    Header {
        sample_rate: 48_000,
        kind: MessageKind::Text,
        masked_state: 3,
        lead_in: 123_456,
        // 17 text bytes + 10 framing bytes, 8 bits of 64 samples each.
        message_len: Some(13_824),
        dt: 0.0032,
        msg_gain: 0.0123,
        wire: WireFormat::F32,
        orig_sample_rate: 0,
        orig_bits: 0,
        orig_float: false,
        symbol_len: 64,
        text_amplitude: 0.0123,
        orig_len: 17,
        design: crate::frame::LinkDesign::Injection { sigma: 2.0 },
    }
}

const SCALE: AnalogScale = AnalogScale {
    sync_scale: 6.0,
    masked_center: 2.5,
    masked_scale: 5.25,
};

#[test]
fn header_block_round_trips_and_rejects_a_flipped_bit() {
    let b = encode_header(&header(), &SCALE).unwrap();
    assert_eq!(b.len(), HEADER_BYTES);
    assert_eq!(decode_header(&b).unwrap(), (header(), SCALE));
    for bit in [0, 40, 300, 8 * 100] {
        let mut c = b.clone();
        c[bit / 8] ^= 1 << (bit % 8);
        assert!(decode_header(&c).is_err(), "bit {bit}");
    }
}

#[test]
fn m_sequence_is_balanced_and_has_a_flat_autocorrelation() {
    let s = m_sequence();
    assert_eq!(s.iter().filter(|&&v| v > 0.0).count(), 512);
    for lag in 1..PRE_CHIPS {
        let c: f64 = (0..PRE_CHIPS)
            .map(|i| s[i] * s[(i + lag) % PRE_CHIPS])
            .sum();
        assert_eq!(c, -1.0, "lag {lag}");
    }
}

#[test]
fn scale_maps_into_the_unit_interval_and_back() {
    let p = [-4.0, 6.0];
    let a = SCALE.to_analog(p);
    assert!(a.iter().all(|v| v.abs() <= 1.0));
    let q = SCALE.from_analog(a);
    assert!((q[0] - p[0]).abs() < 1e-12 && (q[1] - p[1]).abs() < 1e-12);
}

#[test]
fn the_encoder_refuses_a_rate_other_than_the_device_rate() {
    let mut e = AnalogEncoder::new(44_100);
    let err = e.prelude(&header(), &SCALE, &mut Vec::new()).unwrap_err();
    assert!(err.to_string().contains("48000 Hz"), "{err}");
}
