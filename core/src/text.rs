//! Text messages as keyed symbols on the sample clock.
//!
//! Frame: a 16-bit preamble `0xC3A5`, the payload length (u32 LE), the
//! UTF-8 bytes, and a CRC-32 (IEEE) of the length and payload. Each bit is a
//! symbol of `symbol_len` samples at `+A` (1) or `-A` (0), most significant
//! bit first. The receiver knows the alignment from the lead-in; it
//! averages each symbol and takes the sign.

use crate::error::CoreError;

/// The frame's first 16 bits (sent big-endian, most significant bit
/// first).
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

/// Symbols (`±amplitude`) for a text, all at once (see [`Symbols`] for the
/// streamed form a transmitter uses).
pub fn modulate(text: &[u8], symbol_len: usize, amplitude: f64) -> Result<Vec<f64>, CoreError> {
    let mut sym = Symbols::new(text, symbol_len)?;
    let mut out = Vec::with_capacity(sym.len());
    sym.fill(&mut out, usize::MAX);
    if amplitude != 1.0 {
        out.iter_mut().for_each(|v| *v *= amplitude);
    }
    Ok(out)
}

/// A text's symbols (`±1`), produced on demand: the memory is the framed
/// bytes, not 8 x `symbol_len` samples per byte.
#[derive(Clone, Debug)]
pub struct Symbols {
    framed: Vec<u8>,
    symbol_len: usize,
    pos: usize,
}

impl Symbols {
    /// The symbols of `text`'s frame, `symbol_len` samples a bit; refuses a
    /// `symbol_len` of 0 and a text longer than [`MAX_TEXT_BYTES`].
    pub fn new(text: &[u8], symbol_len: usize) -> Result<Symbols, CoreError> {
        if symbol_len == 0 {
            return Err(CoreError::BadText {
                why: "symbol length is 0".into(),
            });
        }
        Ok(Symbols {
            framed: frame_bytes(text)?,
            symbol_len,
            pos: 0,
        })
    }

    /// Samples in all.
    pub fn len(&self) -> usize {
        self.framed.len() * 8 * self.symbol_len
    }

    /// Whether there are no samples (never, for a frame).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Append up to `max` further samples to `out`; returns how many.
    pub fn fill(&mut self, out: &mut Vec<f64>, max: usize) -> usize {
        let n = (self.len() - self.pos).min(max);
        for i in self.pos..self.pos + n {
            let bit = i / self.symbol_len;
            let b = (self.framed[bit / 8] >> (7 - bit % 8)) & 1;
            out.push(if b == 1 { 1.0 } else { -1.0 });
        }
        self.pos += n;
        n
    }
}

/// The receiver's side of [`Symbols`]: each symbol's samples summed as
/// they arrive (8 bytes per bit, not per sample), then decided by sign.
#[derive(Clone, Debug)]
pub struct SymbolSums {
    symbol_len: usize,
    sums: Vec<f64>,
    samples: u64,
}

impl SymbolSums {
    /// `symbol_len` must be positive.
    pub fn new(symbol_len: usize) -> SymbolSums {
        assert!(symbol_len > 0, "symbol length 0");
        SymbolSums {
            symbol_len,
            sums: Vec::new(),
            samples: 0,
        }
    }

    /// The next received samples, in order.
    pub fn push(&mut self, x: &[f64]) {
        self.push_divided(x, 1.0);
    }

    /// The next received samples, each divided by `divisor` (the
    /// transmitter's gain) first.
    pub fn push_divided(&mut self, x: &[f64], divisor: f64) {
        for &v in x {
            let bit = (self.samples / self.symbol_len as u64) as usize;
            if bit == self.sums.len() {
                self.sums.push(0.0);
            }
            self.sums[bit] += v / divisor;
            self.samples += 1;
        }
    }

    /// Hard decisions for the complete bytes received.
    pub fn bits(&self) -> Vec<u8> {
        let complete = (self.samples / self.symbol_len as u64) as usize;
        let nbytes = complete / 8;
        let mut out = vec![0u8; nbytes];
        for (i, byte) in out.iter_mut().enumerate() {
            for k in 0..8 {
                // The sign of the sum is the sign of the mean.
                if self.sums[i * 8 + k] > 0.0 {
                    *byte |= 1 << (7 - k);
                }
            }
        }
        out
    }

    /// Decode the framed text.
    pub fn demodulate(&self) -> Result<DecodedText, CoreError> {
        decode_frame(self.bits())
    }
}

/// Hard decisions, one bit per symbol.
pub fn demodulate_bits(samples: &[f64], symbol_len: usize) -> Vec<u8> {
    let mut s = SymbolSums::new(symbol_len);
    s.push(samples);
    s.bits()
}

/// A text frame as decoded: its bytes and what checked.
#[derive(Clone, Debug, PartialEq)]
pub struct DecodedText {
    /// All framed bytes as received (preamble .. CRC), for bit counting.
    pub raw: Vec<u8>,
    /// The text's bytes, as many as the length field says.
    pub payload: Vec<u8>,
    /// Whether the first 16 bits are [`PREAMBLE`].
    pub preamble_ok: bool,
    /// Whether the CRC-32 over the length and the text matches the frame's.
    pub crc_ok: bool,
}

/// Decode a framed text from recovered symbols.
pub fn demodulate(samples: &[f64], symbol_len: usize) -> Result<DecodedText, CoreError> {
    if symbol_len == 0 {
        return Err(CoreError::BadText {
            why: "symbol length is 0".into(),
        });
    }
    decode_frame(demodulate_bits(samples, symbol_len))
}

/// Decode a framed text from its hard-decided bytes.
fn decode_frame(raw: Vec<u8>) -> Result<DecodedText, CoreError> {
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
    fn streamed_symbols_and_sums_equal_the_whole_forms() {
        let text = "streamed, in odd chunks".as_bytes();
        let whole = modulate(text, 7, 1.0).unwrap();
        let mut sym = Symbols::new(text, 7).unwrap();
        assert_eq!(sym.len(), whole.len());
        let mut streamed = Vec::new();
        while sym.fill(&mut streamed, 13) > 0 {}
        assert_eq!(streamed, whole);
        let noisy: Vec<f64> = whole
            .iter()
            .enumerate()
            .map(|(i, v)| v * 0.2 + 0.1 * ((i as f64) * 0.37).sin())
            .collect();
        let mut sums = SymbolSums::new(7);
        for c in noisy.chunks(11) {
            sums.push(c);
        }
        assert_eq!(sums.bits(), demodulate_bits(&noisy, 7));
        let d = sums.demodulate().unwrap();
        assert_eq!(d, demodulate(&noisy, 7).unwrap());
        // A partial last symbol is not decided.
        let mut part = SymbolSums::new(7);
        part.push(&whole[..7 * 8 * 3 + 5]);
        assert_eq!(part.bits().len(), 3);
    }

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
