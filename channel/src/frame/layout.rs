//! The byte layout of the [module docs](super) in code: [`Frame`]'s
//! `encode` / `decode` (with the prefix checked as its bytes arrive) and the
//! writer and reader of each payload.

use bytes::{Buf, BufMut, BytesMut};

use super::{
    DATA_FIXED_LEN, Data, End, Frame, FrameError, Header, LinkDesign, MAGIC, MAX_FRAME_BYTES,
    MessageKind, PREFIX_LEN, PayloadContent, PayloadInfo, SampleKind, VERSION, WireFormat,
    bad_field,
};

const TYPE_HEADER: u8 = 1;
const TYPE_DATA: u8 = 2;
const TYPE_END: u8 = 3;
const HEADER_LEN: usize = 96;
const HEADER_PCM16_EXTRA: usize = 24;
const END_LEN: usize = 20;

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
        MessageKind::Payload(_) => 2,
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
    match h.kind {
        MessageKind::Payload(p) => {
            dst.put_u8(p.bits_per_symbol);
            dst.put_u8(p.content.tag());
            dst.put_u16_le(p.depth);
            dst.put_u32_le(0);
            dst.put_u64_le(p.len);
        }
        _ => dst.put_bytes(0, 16),
    }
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
    let kind_tag = p.get_u8();
    if kind_tag > 2 {
        return Err(bad_field(
            "kind",
            kind_tag,
            "must be 0 (audio), 1 (text) or 2 (payload)",
        ));
    }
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
    let bits_per_symbol = p.get_u8();
    let content = p.get_u8();
    let depth = p.get_u16_le();
    p.advance(4);
    let payload_len = p.get_u64_le();
    let kind = match kind_tag {
        0 => MessageKind::Audio,
        1 => MessageKind::Text,
        _ => MessageKind::Payload(PayloadInfo {
            bits_per_symbol,
            depth,
            len: payload_len,
            content: match content {
                0 => PayloadContent::Text,
                1 => PayloadContent::File,
                2 => PayloadContent::Age,
                c => {
                    return Err(bad_field(
                        "payload content",
                        c,
                        "must be 0 (text), 1 (file) or 2 (age)",
                    ));
                }
            },
        }),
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
