//! The in-band header block sent after the preamble: the stream's Header
//! frame and the [`AnalogScale`], framed by a magic and a length and
//! protected by a CRC.

use bytes::BytesMut;

use super::{AnalogScale, HEADER_BYTES};
use crate::error::ChannelError;
use crate::frame::{Frame, Header};

const MAGIC: [u8; 4] = *b"CMA1";

/// The header block: magic, body length, body (the Header frame and the
/// scale), CRC32 of everything before it, zero padding to [`HEADER_BYTES`].
pub fn encode_header(h: &Header, scale: &AnalogScale) -> Result<Vec<u8>, ChannelError> {
    let frame = Frame::Header(h.clone());
    frame.validate()?;
    scale.validate()?;
    let mut body = BytesMut::new();
    frame.encode(&mut body);
    for v in [scale.sync_scale, scale.masked_center, scale.masked_scale] {
        body.extend_from_slice(&v.to_le_bytes());
    }
    let mut out = Vec::with_capacity(HEADER_BYTES);
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&(body.len() as u16).to_le_bytes());
    out.extend_from_slice(&body);
    let crc = crc32fast::hash(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    if out.len() > HEADER_BYTES {
        return Err(ChannelError::BadAnalogHeader {
            why: format!("header block of {} bytes exceeds {HEADER_BYTES}", out.len()),
        });
    }
    out.resize(HEADER_BYTES, 0);
    Ok(out)
}

/// Inverse of [`encode_header`].
pub fn decode_header(b: &[u8]) -> Result<(Header, AnalogScale), ChannelError> {
    let bad = |why: String| ChannelError::BadAnalogHeader { why };
    if b.len() < 6 || b[..4] != MAGIC {
        return Err(bad(format!(
            "no chaomask header after the preamble (got {:02x?})",
            &b[..b.len().min(4)]
        )));
    }
    let len = u16::from_le_bytes([b[4], b[5]]) as usize;
    if 6 + len + 4 > b.len() || len < 24 {
        return Err(bad(format!("header body length {len} is out of range")));
    }
    let crc = u32::from_le_bytes(b[6 + len..10 + len].try_into().expect("4 bytes"));
    if crc32fast::hash(&b[..6 + len]) != crc {
        return Err(bad(
            "header CRC mismatch: the path is too noisy or distorted for the header bits".into(),
        ));
    }
    let body = &b[6..6 + len];
    let (fb, sb) = body.split_at(len - 24);
    let mut bytes = BytesMut::from(fb);
    let h = match Frame::decode(&mut bytes) {
        Ok(Some(Frame::Header(h))) if bytes.is_empty() => h,
        Ok(_) => return Err(bad("header body is not exactly one Header frame".into())),
        Err(e) => return Err(bad(e.to_string())),
    };
    let f = |i: usize| f64::from_le_bytes(sb[8 * i..8 * i + 8].try_into().expect("8 bytes"));
    let scale = AnalogScale {
        sync_scale: f(0),
        masked_center: f(1),
        masked_scale: f(2),
    };
    scale.validate()?;
    Ok((h, scale))
}
