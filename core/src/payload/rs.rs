//! The RS(255, 223) code both ends use: CCSDS's generator (field
//! polynomial x^8 + x^7 + x^2 + x + 1, first root 112, root gap 11) in the
//! conventional basis. Error correction is the `fec` crate's decoder;
//! encoding, and the decoder's test that a codeword arrived clean, are
//! [`Parity`]: a table-driven systematic encoder that gives the same
//! codewords as `fec`'s (checked by a property test) at a byte per table
//! look-up, with many rows stepped together.

use fec::RsDecoder;

use super::{RS_K, RS_N, RS_PARITY};

/// `fec`'s decoder for the code.
pub(crate) fn rs_decoder() -> RsDecoder {
    RsDecoder::new_ccsds()
}

/// The parity register: the 32 parity bytes as four big-endian words
/// (byte 0, the coefficient of x^31, in the top of word 0).
type Register = [u64; 4];

/// Systematic encoder: the parity of a row is the remainder of
/// `data(x) · x^32` modulo the generator `g(x)`, computed one data byte
/// at a time by the usual shift register. With `R` the remainder so far
/// and `m` the next byte, `R ← R · x + m · x^32 (mod g)`; the byte leaving
/// the top, `f = R_31 + m`, comes back as `f · (x^32 mod g)`, which is the
/// precomputed `table[f]`. A shortened row (fewer than 223 bytes) is the
/// full row with leading zero bytes, which leave the register at zero, so
/// it is the same loop over fewer bytes.
#[derive(Clone)]
pub(crate) struct Parity {
    table: Box<[Register; 256]>,
}

impl Parity {
    pub(crate) fn new() -> Self {
        // `f · (x^32 mod g)` is the parity of the one-byte message `f`;
        // it is linear in `f`, so `fec` is asked for the 8 single bits.
        let mut fec = fec::RsEncoder::new_ccsds();
        let mut basis = [[0u64; 4]; 8];
        let mut cw = [0u8; 1 + RS_PARITY];
        for (bit, b) in basis.iter_mut().enumerate() {
            fec.encode(&[1 << bit], &mut cw)
                .expect("one byte is a valid message");
            *b = register_of(cw[1..].try_into().expect("32 parity bytes"));
        }
        let mut table = Box::new([[0u64; 4]; 256]);
        for (f, t) in table.iter_mut().enumerate() {
            for (bit, b) in basis.iter().enumerate() {
                if f >> bit & 1 == 1 {
                    for w in 0..4 {
                        t[w] ^= b[w];
                    }
                }
            }
        }
        Self { table }
    }

    #[inline(always)]
    fn step(&self, reg: &mut Register, byte: u8) {
        let t = &self.table[((reg[0] >> 56) as u8 ^ byte) as usize];
        reg[0] = (reg[0] << 8 | reg[1] >> 56) ^ t[0];
        reg[1] = (reg[1] << 8 | reg[2] >> 56) ^ t[1];
        reg[2] = (reg[2] << 8 | reg[3] >> 56) ^ t[2];
        reg[3] = (reg[3] << 8) ^ t[3];
    }

    /// The 32 parity bytes of `data` (1 to 223 bytes; a shortened
    /// codeword when fewer).
    pub(crate) fn parity(&self, data: &[u8]) -> [u8; RS_PARITY] {
        debug_assert!(data.len() <= RS_K);
        let mut reg = [0u64; 4];
        for &b in data {
            self.step(&mut reg, b);
        }
        bytes_of(&reg)
    }

    /// Writes `data` and its parity to `codeword` (`data.len() + 32`
    /// bytes): what `fec`'s `encode` writes.
    pub(crate) fn encode(&self, data: &[u8], codeword: &mut [u8]) {
        let (head, parity) = codeword.split_at_mut(data.len());
        head.copy_from_slice(data);
        parity.copy_from_slice(&self.parity(data));
    }

    /// The parity registers of full rows: row `r` is
    /// `codewords[r · 255..][..223]`, its register goes to `regs[r]`.
    /// The rows are independent, so stepping them column by column keeps
    /// many table look-ups in flight instead of waiting on each in turn.
    fn registers(&self, codewords: &[u8], regs: &mut [Register]) {
        regs.fill([0; 4]);
        debug_assert!(codewords.len() >= regs.len() * RS_N);
        for j in 0..RS_K {
            for (reg, row) in regs.iter_mut().zip(codewords.chunks_exact(RS_N)) {
                self.step(reg, row[j]);
            }
        }
    }

    /// Fills the parity of the first `rows` full rows of `codewords` (row
    /// `r` at `r · 255`, its 223 data bytes in place); `regs` is scratch,
    /// at least `rows` long.
    pub(crate) fn encode_rows(&self, codewords: &mut [u8], regs: &mut [Register]) {
        self.registers(codewords, regs);
        for (row, reg) in codewords.chunks_mut(RS_N).zip(regs.iter()) {
            row[RS_K..].copy_from_slice(&bytes_of(reg));
        }
    }

    /// For each of the first `regs.len()` full rows of `codewords`,
    /// whether its parity is that of its data: a codeword, the one sent
    /// or another at least 33 bytes from it (which no decoder could tell
    /// apart), so there is nothing to repair.
    pub(crate) fn check_rows(
        &self,
        codewords: &[u8],
        regs: &mut [Register],
        clean: &mut Vec<bool>,
    ) {
        self.registers(codewords, regs);
        clean.clear();
        clean.extend(
            codewords
                .chunks(RS_N)
                .zip(regs.iter())
                .map(|(row, reg)| row[RS_K..] == bytes_of(reg)),
        );
    }
}

fn register_of(bytes: &[u8; RS_PARITY]) -> Register {
    let mut reg = [0u64; 4];
    for (w, chunk) in reg.iter_mut().zip(bytes.chunks_exact(8)) {
        *w = u64::from_be_bytes(chunk.try_into().expect("8 bytes"));
    }
    reg
}

fn bytes_of(reg: &Register) -> [u8; RS_PARITY] {
    let mut bytes = [0u8; RS_PARITY];
    for (chunk, w) in bytes.chunks_exact_mut(8).zip(reg) {
        chunk.copy_from_slice(&w.to_be_bytes());
    }
    bytes
}

/// Scratch for [`Parity::encode_rows`] and [`Parity::check_rows`]: one
/// register per row of the deepest superblock.
pub(crate) fn registers(rows: usize) -> Vec<Register> {
    vec![[0; 4]; rows]
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn fec_codeword(data: &[u8]) -> Vec<u8> {
        let mut cw = vec![0u8; data.len() + RS_PARITY];
        fec::RsEncoder::new_ccsds().encode(data, &mut cw).unwrap();
        cw
    }

    #[test]
    fn all_zero_data_has_zero_parity_and_one_byte_is_not_zero() {
        let p = Parity::new();
        assert_eq!(p.parity(&[0; RS_K]), [0; RS_PARITY]);
        assert_ne!(p.parity(&[1]), [0; RS_PARITY]);
        assert_eq!(p.parity(&[0, 0, 7]), p.parity(&[7]));
    }

    #[test]
    fn many_rows_at_once_match_one_at_a_time() {
        let p = Parity::new();
        let rows = 5;
        let mut cw: Vec<u8> = (0..rows * RS_N).map(|i| (i * 131 + 7) as u8).collect();
        let mut regs = registers(rows);
        p.encode_rows(&mut cw, &mut regs);
        for row in cw.chunks(RS_N) {
            assert_eq!(row, fec_codeword(&row[..RS_K]));
        }
        let mut clean = Vec::new();
        p.check_rows(&cw, &mut regs, &mut clean);
        assert_eq!(clean, vec![true; rows]);
        cw[2 * RS_N + 100] ^= 0x40;
        cw[4 * RS_N + 254] ^= 1;
        p.check_rows(&cw, &mut regs, &mut clean);
        assert_eq!(clean, vec![true, true, false, true, false]);
    }

    proptest! {
        #![proptest_config(ProptestConfig {
            cases: 256,
            rng_seed: proptest::test_runner::RngSeed::Fixed(20261217),
            ..ProptestConfig::default()
        })]
        /// Byte-identical to `fec`'s encoder, shortened codewords included.
        #[test]
        fn codewords_are_fecs(data in proptest::collection::vec(any::<u8>(), 1..=RS_K)) {
            let p = Parity::new();
            let mut cw = vec![0u8; data.len() + RS_PARITY];
            p.encode(&data, &mut cw);
            prop_assert_eq!(cw, fec_codeword(&data));
        }
    }
}
