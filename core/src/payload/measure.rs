//! Measuring a payload rather than receiving it: the hard decisions
//! against the sent labels (the *uncoded* symbol and bit errors), and a
//! decode that goes on past codewords beyond repair, counting them and the
//! data bytes and bits left wrong (the *residual* errors). The sweep's
//! error-rate axes use these; [`super::PayloadDecoder`], which refuses to
//! release wrong bytes, stops at the first bad codeword instead.
//!
//! Also the uncoded format the sweep compares the code with: the bytes
//! packed straight into Gray PAM labels, most significant bit first (the
//! payload's own packing, without the code and the interleaver).

use fec::RsDecoder;

use super::block::{Superblock, Unpacker, pack};
use super::rs::Parity;
use super::{Pam, PayloadParams, RS_K, RS_N, RS_PARITY, RS_T};

/// Symbol and bit errors of hard decisions against what was sent.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SymbolErrors {
    /// Symbols compared.
    pub symbols: u64,
    /// Symbols whose decided label differs from the sent one.
    pub symbol_errors: u64,
    /// Bits the labels differ in (of `symbols · bits`).
    pub bit_errors: u64,
}

/// Compares decided labels with sent ones, position by position (the
/// shorter length counts).
pub fn symbol_errors(sent: &[u32], decided: &[u32]) -> SymbolErrors {
    let mut e = SymbolErrors::default();
    for (&s, &d) in sent.iter().zip(decided) {
        let x = s ^ d;
        e.symbols += 1;
        e.symbol_errors += (x != 0) as u64;
        e.bit_errors += x.count_ones() as u64;
    }
    e
}

/// The labels of `bytes` packed straight into `pam`'s symbols (no code,
/// no interleaver; the last label padded with zero bits), appended to
/// `out`.
pub fn uncoded_labels(bytes: &[u8], pam: Pam, out: &mut Vec<u32>) {
    out.reserve((bytes.len() * 8).div_ceil(pam.bits() as usize));
    pack(bytes, pam.bits(), |l| out.push(l));
}

/// The bytes that `labels` (uncoded, as [`uncoded_labels`] makes them)
/// carry, the first `len` of them.
pub fn uncoded_bytes(labels: &[u32], bits: u8, len: usize) -> Vec<u8> {
    let mut un = Unpacker::new(bits);
    let mut out = Vec::with_capacity(len);
    for &l in labels {
        un.push(l, &mut out, len);
    }
    out
}

/// Data errors left after decoding.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Residual {
    /// Data bytes compared.
    pub data_bytes: u64,
    /// Data bytes that differ from the sent ones.
    pub byte_errors: u64,
    /// Data bits that differ (of `8 · data_bytes`).
    pub bit_errors: u64,
    /// Codewords decoded.
    pub codewords: u64,
    /// Codewords beyond repair (more than [`RS_T`] wrong bytes, or a
    /// "repair" that is not within [`RS_T`] bytes of what came); their
    /// data bytes are taken as received.
    pub codewords_failed: u64,
}

/// Differences between `got` and `want`, byte for byte: (bytes, bits).
pub fn byte_errors(want: &[u8], got: &[u8]) -> (u64, u64) {
    want.iter().zip(got).fold((0, 0), |(b, n), (w, g)| {
        let x = w ^ g;
        (b + (x != 0) as u64, n + x.count_ones() as u64)
    })
}

/// Decodes the decided labels of a whole coded payload (`params`, the
/// sent data `sent`, so its length) codeword by codeword, never stopping:
/// a codeword beyond repair is counted and its data bytes kept as they
/// came. The repair check is [`super::PayloadDecoder`]'s (the re-encoded
/// data within [`RS_T`] bytes of what came). Labels past the payload's
/// symbols are ignored; missing ones count as label 0.
pub fn decode_residual(params: PayloadParams, sent: &[u8], labels: &[u32]) -> Residual {
    let mut dec = RsDecoder::new_ccsds();
    let enc = Parity::new();
    let cap = params.superblock_data();
    let depth = params.depth() as usize;
    let mut r = Residual::default();
    let (mut stream, mut codewords) = (Vec::with_capacity(depth * RS_N), vec![0u8; depth * RS_N]);
    let (mut msg, mut check) = ([0u8; RS_K], [0u8; RS_N]);
    let mut at = 0usize;
    for data in sent.chunks(cap) {
        let sb = Superblock::new(data.len(), params);
        let mut un = Unpacker::new(params.bits_per_symbol());
        stream.clear();
        for i in at..at + sb.symbols() {
            un.push(
                labels.get(i).copied().unwrap_or(0),
                &mut stream,
                sb.stream_len(),
            );
        }
        at += sb.symbols();
        sb.deinterleave(&stream, &mut codewords);
        for (row, want) in data.chunks(RS_K).enumerate() {
            let n = sb.row_len(row);
            let cw = &codewords[row * RS_N..row * RS_N + n];
            let k = n - RS_PARITY;
            let repaired = match dec.decode(cw, &mut msg) {
                Ok(0) => true,
                Ok(_) => {
                    enc.encode(&msg[..k], &mut check[..n]);
                    cw.iter().zip(&check[..n]).filter(|(a, b)| a != b).count() <= RS_T
                }
                Err(_) => false,
            };
            let got: &[u8] = if repaired { &msg[..k] } else { &cw[..k] };
            let (b, bits) = byte_errors(want, got);
            r.byte_errors += b;
            r.bit_errors += bits;
            r.data_bytes += k as u64;
            r.codewords += 1;
            r.codewords_failed += (!repaired) as u64;
        }
    }
    r
}

#[cfg(test)]
mod tests {
    use super::super::PayloadEncoder;
    use super::*;

    fn coded(p: PayloadParams, data: &[u8]) -> Vec<u32> {
        let mut enc = PayloadEncoder::new(p);
        let mut levels = Vec::new();
        enc.push(data, &mut levels);
        enc.finish(&mut levels);
        let pam = p.pam();
        levels.iter().map(|&x| pam.decide(x)).collect()
    }

    fn data(len: usize) -> Vec<u8> {
        (0..len)
            .map(|i| ((i * 131 + 7) % 251) as u8 ^ (i >> 8) as u8)
            .collect()
    }

    #[test]
    fn symbol_errors_count_labels_and_bits() {
        let e = symbol_errors(&[0, 5, 7, 1], &[0, 4, 0, 1]);
        assert_eq!(
            e,
            SymbolErrors {
                symbols: 4,
                symbol_errors: 2,
                bit_errors: 4
            }
        );
    }

    #[test]
    fn uncoded_labels_round_trip() {
        let d = data(301);
        for bits in [1, 3, 8, 13, 16] {
            let pam = Pam::new(bits).unwrap();
            let mut l = Vec::new();
            uncoded_labels(&d, pam, &mut l);
            assert_eq!(l.len(), (301 * 8usize).div_ceil(bits as usize));
            assert_eq!(uncoded_bytes(&l, bits, d.len()), d, "k = {bits}");
        }
    }

    #[test]
    fn a_clean_payload_has_no_residual() {
        let p = PayloadParams::new(4, 3).unwrap();
        let d = data(3 * RS_K * 2 + 100);
        let r = decode_residual(p, &d, &coded(p, &d));
        assert_eq!(r.byte_errors + r.bit_errors + r.codewords_failed, 0);
        assert_eq!(r.data_bytes, d.len() as u64);
        assert_eq!(r.codewords, 7);
    }

    /// Bytes of codeword `row` of the first superblock, flipped in its
    /// interleaved position: `depth` bytes apart in the stream, so (at 8
    /// bits a symbol) one label each.
    fn spoil(labels: &mut [u32], depth: usize, row: usize, bytes: usize) {
        for j in 0..bytes {
            labels[j * depth + row] ^= 0x81;
        }
    }

    #[test]
    fn decoding_goes_on_past_a_codeword_beyond_repair() {
        let depth = 4;
        let p = PayloadParams::new(8, depth as u16).unwrap();
        let d = data(2 * depth * RS_K);
        let clean = coded(p, &d);
        // Row 1: 16 bytes wrong, repaired; row 2: 17 wrong (data bytes
        // among them), beyond repair; the second superblock is clean.
        let mut l = clean.clone();
        spoil(&mut l, depth, 1, RS_T);
        spoil(&mut l, depth, 2, RS_T + 1);
        let r = decode_residual(p, &d, &l);
        assert_eq!(r.codewords, 2 * depth as u64);
        assert_eq!(r.codewords_failed, 1);
        assert_eq!(r.byte_errors, (RS_T + 1) as u64);
        assert_eq!(r.bit_errors, 2 * (RS_T + 1) as u64);
        // PayloadDecoder agrees on the repairable part and stops at row 2.
        let mut dec = super::super::PayloadDecoder::new(p, d.len() as u64);
        let pam = p.pam();
        let levels: Vec<f64> = l.iter().map(|&x| pam.level(x)).collect();
        assert!(dec.push(&levels, &mut Vec::new()).is_err());
        let mut only_repairable = clean;
        spoil(&mut only_repairable, depth, 1, RS_T);
        assert_eq!(
            decode_residual(p, &d, &only_repairable),
            Residual {
                data_bytes: d.len() as u64,
                codewords: 2 * depth as u64,
                ..Residual::default()
            }
        );
    }

    #[test]
    fn byte_errors_count_bytes_and_bits() {
        assert_eq!(byte_errors(&[0, 1, 2, 0xff], &[0, 0, 2, 0]), (2, 9));
    }
}
