//! Text messages as keyed symbols on the sample clock.
//!
//! Frame: a 16-bit preamble `0xC3A5`, the payload length (u32 LE), the
//! UTF-8 bytes, and a CRC-32 (IEEE) of the length and payload. Each bit is a
//! symbol of `symbol_len` samples at `+A` (1) or `-A` (0), most significant
//! bit first. The receiver knows the alignment from the lead-in; it
//! averages each symbol and takes the sign.

use crate::error::CoreError;

pub const PREAMBLE: u16 = 0xC3A5;
/// Longest text accepted (bytes), checked before allocating.
pub const MAX_TEXT_BYTES: usize = 1 << 20;

/// The framed bytes: preamble, length, payload, CRC.
pub fn frame_bytes(text: &[u8]) -> Result<Vec<u8>, CoreError> {
    if text.len() > MAX_TEXT_BYTES {
        return Err(CoreError::BadText {
            why: format!(
                "{} bytes is more than the {MAX_TEXT_BYTES} allowed",
                text.len()
            ),
        });
    }
    let mut v = Vec::with_capacity(text.len() + 10);
    v.extend_from_slice(&PREAMBLE.to_be_bytes());
    let len = (text.len() as u32).to_le_bytes();
    v.extend_from_slice(&len);
    v.extend_from_slice(text);
    let mut h = crc32fast::Hasher::new();
    h.update(&len);
    h.update(text);
    v.extend_from_slice(&h.finalize().to_le_bytes());
    Ok(v)
}

/// Number of message samples a text of `n` bytes occupies.
pub fn symbols_len(n_bytes: usize, symbol_len: usize) -> usize {
    (n_bytes + 10) * 8 * symbol_len
}

/// Symbols (`±amplitude`) for a text.
pub fn modulate(text: &[u8], symbol_len: usize, amplitude: f64) -> Result<Vec<f64>, CoreError> {
    let bytes = frame_bytes(text)?;
    let mut out = Vec::with_capacity(bytes.len() * 8 * symbol_len);
    for b in bytes {
        for k in (0..8).rev() {
            let v = if (b >> k) & 1 == 1 {
                amplitude
            } else {
                -amplitude
            };
            out.extend(std::iter::repeat_n(v, symbol_len));
        }
    }
    Ok(out)
}

/// Hard decisions, one bit per symbol.
pub fn demodulate_bits(samples: &[f64], symbol_len: usize) -> Vec<u8> {
    let nbytes = samples.len() / symbol_len / 8;
    let mut out = vec![0u8; nbytes];
    for (i, byte) in out.iter_mut().enumerate() {
        for k in 0..8 {
            let s = &samples[(i * 8 + k) * symbol_len..(i * 8 + k + 1) * symbol_len];
            let mean: f64 = s.iter().sum::<f64>() / symbol_len as f64;
            if mean > 0.0 {
                *byte |= 1 << (7 - k);
            }
        }
    }
    out
}

#[derive(Clone, Debug, PartialEq)]
pub struct DecodedText {
    /// All framed bytes as received (preamble .. CRC), for bit counting.
    pub raw: Vec<u8>,
    pub payload: Vec<u8>,
    pub preamble_ok: bool,
    pub crc_ok: bool,
}

/// Decode a framed text from recovered symbols.
pub fn demodulate(samples: &[f64], symbol_len: usize) -> Result<DecodedText, CoreError> {
    if symbol_len == 0 {
        return Err(CoreError::BadText {
            why: "symbol length is 0".into(),
        });
    }
    let raw = demodulate_bits(samples, symbol_len);
    if raw.len() < 10 {
        return Err(CoreError::BadText {
            why: format!(
                "only {} bytes of symbols received, a frame needs at least 10",
                raw.len()
            ),
        });
    }
    let preamble_ok = u16::from_be_bytes([raw[0], raw[1]]) == PREAMBLE;
    let len = u32::from_le_bytes([raw[2], raw[3], raw[4], raw[5]]) as usize;
    if len > MAX_TEXT_BYTES || len + 10 > raw.len() {
        return Err(CoreError::BadText {
            why: format!(
                "length field says {len} bytes but {} arrived (bit errors in the header?)",
                raw.len().saturating_sub(10)
            ),
        });
    }
    let payload = raw[6..6 + len].to_vec();
    let crc = u32::from_le_bytes([raw[6 + len], raw[7 + len], raw[8 + len], raw[9 + len]]);
    let mut h = crc32fast::Hasher::new();
    h.update(&raw[2..6]);
    h.update(&payload);
    let crc_ok = h.finalize() == crc;
    Ok(DecodedText {
        raw: raw[..len + 10].to_vec(),
        payload,
        preamble_ok,
        crc_ok,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_with_noise() {
        let text = "Kármán → Ω chaos".as_bytes();
        let mut s = modulate(text, 16, 0.1).unwrap();
        assert_eq!(s.len(), symbols_len(text.len(), 16));
        // add deterministic noise well below the amplitude
        for (i, v) in s.iter_mut().enumerate() {
            *v += 0.05 * ((i as f64) * 1.7).sin();
        }
        let d = demodulate(&s, 16).unwrap();
        assert!(d.preamble_ok && d.crc_ok);
        assert_eq!(d.payload, text);
    }

    #[test]
    fn corrupted_payload_fails_crc() {
        let mut s = modulate(b"hello", 8, 1.0).unwrap();
        let bit = 6 * 8 + 3; // inside the payload
        for v in &mut s[bit * 8..(bit + 1) * 8] {
            *v = -*v;
        }
        let d = demodulate(&s, 8).unwrap();
        assert!(!d.crc_ok);
        assert_eq!(
            crate::metrics::bit_errors(&d.raw, &frame_bytes(b"hello").unwrap()),
            1
        );
    }

    #[test]
    fn absurd_length_is_an_error() {
        let mut f = frame_bytes(b"x").unwrap();
        f[2..6].copy_from_slice(&u32::MAX.to_le_bytes());
        let s: Vec<f64> = f
            .iter()
            .flat_map(|b| {
                (0..8)
                    .rev()
                    .map(move |k| if (b >> k) & 1 == 1 { 1.0 } else { -1.0 })
            })
            .collect();
        assert!(demodulate(&s, 1).is_err());
    }
}
