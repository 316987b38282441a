//! Unit and property tests of the wire format: round trips of every frame
//! and wire, incremental and hostile input, bounds, the CRC and the PCM16
//! grid.

use super::*;
use bytes::{BufMut, BytesMut};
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
        // 123 456 samples at 48 kHz are 20 576 at 8 kHz.
        orig_len: 20_576,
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
    for content in [
        PayloadContent::Text,
        PayloadContent::File,
        PayloadContent::Age,
    ] {
        let f = Frame::Header(payload_header(12, 1_000_003, content));
        assert_eq!(round_trip(&f), f);
    }
}

pub(crate) fn payload_header(bits: u8, len: u64, content: PayloadContent) -> Header {
    let info = PayloadInfo {
        bits_per_symbol: bits,
        depth: 64,
        len,
        content,
    };
    Header {
        kind: MessageKind::Payload(info),
        message_len: Some(info.params().unwrap().symbol_count(info.coded_len())),
        orig_sample_rate: 0,
        orig_bits: 0,
        orig_len: len,
        ..header(WireFormat::Pcm16 {
            sync_scale: 20.0,
            masked_center: 25.0,
            masked_scale: 30.0,
        })
    }
}

#[test]
fn payload_headers_must_agree_with_themselves() {
    let good = payload_header(4, 5000, PayloadContent::Age);
    good.validate().unwrap();
    let mut bad = good.clone();
    bad.message_len = Some(bad.message_len.unwrap() - 1);
    let e = bad.validate().unwrap_err().to_string();
    assert!(e.contains("message_len") && e.contains("5000 bytes"), "{e}");
    let mut bad = good.clone();
    bad.orig_len = 4999;
    assert!(bad.validate().unwrap_err().to_string().contains("orig_len"));
    for (bits, depth) in [(0u8, 64u16), (17, 64), (4, 0), (4, 256)] {
        let mut bad = good.clone();
        bad.kind = MessageKind::Payload(PayloadInfo {
            bits_per_symbol: bits,
            depth,
            len: 5000,
            content: PayloadContent::Age,
        });
        let e = bad.validate().unwrap_err().to_string();
        assert!(e.contains("payload"), "{bits} {depth}: {e}");
    }
    // An unknown content tag is refused on decode.
    let mut buf = BytesMut::new();
    Frame::Header(good).encode(&mut buf);
    buf[PREFIX_LEN + 81] = 9;
    let e = Frame::decode(&mut buf).unwrap_err().to_string();
    assert!(e.contains("payload content"), "{e}");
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
    assert!(err.to_string().contains(&format!(
        "peer speaks wire version 7, this build speaks {VERSION}"
    )));
}

#[test]
fn garbage_is_rejected_at_the_first_byte() {
    let mut buf = BytesMut::from(&b"GET / HTTP/1.1\r\n"[..]);
    let e = Frame::decode(&mut buf).unwrap_err();
    assert!(matches!(e, FrameError::BadMagic { .. }));
    // Shown as the bytes read, escaped (it was a list of hex numbers).
    assert_eq!(
        e.to_string(),
        r#"not a chaomask frame: expected magic "CMSK", got "GET ""#
    );
    let mut buf = BytesMut::from(&b"X"[..]);
    assert!(matches!(
        Frame::decode(&mut buf),
        Err(FrameError::BadMagic { .. })
    ));
}

#[test]
fn oversize_is_rejected_before_the_payload_arrives() {
    let mut buf = BytesMut::from(&b"CMSK\x04\x02"[..]);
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
    let mut buf = BytesMut::from(&b"CMSK\x04\x09"[..]);
    assert_eq!(
        Frame::decode(&mut buf),
        Err(FrameError::UnknownFrameType { ty: 9 })
    );
    let mut buf = BytesMut::from(&b"CMSK\x04\x03"[..]);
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
    // Valid headers only: the message fields agree with each other (see
    // `Header::validate`), every other field anywhere in its range.
    let header = (
        (
            1u32..=1_000_000,
            any::<bool>(),
            any::<bool>(),
            0u64..MAX_STREAM_SAMPLES / 2,
        ),
        (
            any::<bool>(),
            MIN_DT..0.999f64,
            1e-6..1e4f64,
            arb_wire(),
            (0u8..4, 1u8..=16, 1u16..=255, 1u64..1 << 36),
        ),
        (
            1u32..=1_000_000,
            prop_oneof![Just(8u16), Just(16), Just(24), Just(32)],
            any::<bool>(),
            1u32..=MAX_SYMBOL_LEN,
            -1e3..1e3f64,
            0u64..=chaomask_core::text::MAX_TEXT_BYTES as u64,
        ),
    )
        .prop_map(
            |((sr, text, x3, lead), (known, dt, g, wire, pay), (osr, ob, of, sl, ta, n))| {
                let (pay_kind, bits, depth, len) = pay;
                let (kind, orig_len, message_len, osr, ob, sl) = if text && pay_kind > 0 {
                    let info = PayloadInfo {
                        bits_per_symbol: bits,
                        depth,
                        len,
                        content: [
                            PayloadContent::Text,
                            PayloadContent::File,
                            PayloadContent::Age,
                        ][pay_kind as usize - 1],
                    };
                    let m = info.params().unwrap().symbol_count(info.coded_len());
                    (MessageKind::Payload(info), len, m, 0, 0, 0)
                } else if text {
                    let m = chaomask_core::text::symbols_len(n as usize, sl as usize) as u64;
                    (MessageKind::Text, n, m, 0, 0, sl)
                } else {
                    // Within the resampler's factor of the sample rate.
                    let f = crate::message::MAX_RESAMPLE_FACTOR;
                    let osr = osr.clamp(sr.div_ceil(f), sr.saturating_mul(f).min(1_000_000));
                    let m = (n as f64 * sr as f64 / osr as f64).round() as u64;
                    (MessageKind::Audio, n, m, osr, ob, 0)
                };
                Frame::Header(Header {
                    sample_rate: sr,
                    kind,
                    masked_state: if x3 { 3 } else { 1 },
                    lead_in: lead,
                    message_len: known.then_some(message_len),
                    dt,
                    msg_gain: g,
                    wire,
                    orig_sample_rate: osr,
                    orig_bits: ob,
                    orig_float: of,
                    symbol_len: sl,
                    text_amplitude: ta,
                    orig_len,
                    design: if of {
                        LinkDesign::Held { beta: -g }
                    } else {
                        LinkDesign::Injection {
                            sigma: dt * MAX_DESIGN_SIGMA,
                        }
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
        let mut buf = BytesMut::from(&b"CMSK\x04"[..]);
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

#[test]
fn header_claims_that_would_cost_cpu_or_memory_are_refused_naming_the_field() {
    let ok = header(WireFormat::F32);
    ok.validate().unwrap();
    let text = Header {
        kind: MessageKind::Text,
        orig_sample_rate: 0,
        orig_bits: 0,
        symbol_len: 64,
        orig_len: 5,
        message_len: Some(chaomask_core::text::symbols_len(5, 64) as u64),
        ..ok.clone()
    };
    text.validate().unwrap();
    let cases: Vec<(&str, Header)> = vec![
        // dt = 1e12 pinned the receiver's coupling design forever.
        (
            "dt",
            Header {
                dt: 1e12,
                ..ok.clone()
            },
        ),
        (
            "dt",
            Header {
                dt: 1e-9,
                ..ok.clone()
            },
        ),
        (
            "lead_in",
            Header {
                lead_in: u64::MAX,
                ..ok.clone()
            },
        ),
        (
            "message_len",
            Header {
                message_len: Some(1 << 40),
                ..ok.clone()
            },
        ),
        // An audio length its original length does not imply.
        (
            "message_len",
            Header {
                message_len: Some(1 << 30),
                ..ok.clone()
            },
        ),
        (
            "orig_sample_rate",
            Header {
                orig_sample_rate: 0,
                ..ok.clone()
            },
        ),
        (
            "orig_bits",
            Header {
                orig_bits: 0,
                ..ok.clone()
            },
        ),
        (
            "design sigma",
            Header {
                design: LinkDesign::Injection { sigma: 1e300 },
                ..ok.clone()
            },
        ),
        (
            "design beta",
            Header {
                design: LinkDesign::Held { beta: f64::NAN },
                ..ok.clone()
            },
        ),
        // symbol_len 2^32 - 1 aborted the receiver before any data.
        (
            "symbol_len",
            Header {
                symbol_len: u32::MAX,
                ..text.clone()
            },
        ),
        (
            "symbol_len",
            Header {
                symbol_len: 0,
                ..text.clone()
            },
        ),
        (
            "orig_len",
            Header {
                orig_len: 1 << 40,
                ..text.clone()
            },
        ),
        (
            "message_len",
            Header {
                message_len: Some(1 << 36),
                ..text.clone()
            },
        ),
    ];
    for (field, h) in cases {
        let e = h.validate().unwrap_err().to_string();
        assert!(
            e.contains(&format!("header field {field} =")),
            "{field}: {e}"
        );
    }
}
