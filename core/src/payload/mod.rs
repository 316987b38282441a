//! The digital payload under the chaos (issue 13; tx and rx send every
//! sealed file, raw file and text through it): bytes → Reed–Solomon RS(255, 223) → block
//! interleaver → Gray-coded M-PAM levels in [−1, 1], one level per
//! sample, and back.
//!
//! # Format
//! The bytes are cut into *superblocks* of `223 · depth` data bytes (the
//! last one may be shorter). A superblock's data is split into rows of 223
//! bytes (the last row shorter), each row is encoded as one RS codeword
//! (the CCSDS (255, 223) code in its conventional basis, 32 parity bytes,
//! up to 16 byte errors repaired; a short row is a shortened codeword of
//! `len + 32` bytes), and the codewords are sent column by column (byte 0
//! of every row, then byte 1, …), so a burst of consecutive bad samples
//! lands on many codewords a few bytes each. The interleaved bytes are
//! read most significant bit first in groups of `bits_per_symbol` bits;
//! the superblock's last group is padded with zero bits, so every
//! superblock starts on a symbol. Each group is a Gray label; its level is
//! one of `M = 2^bits_per_symbol` equally spaced values from −1 to +1.
//!
//! The layout depends only on the total length, `bits_per_symbol` and
//! `depth`: the decoder is told all three (the link header will carry
//! them) and knows where every superblock ends.
//!
//! # Speed
//! Both ends work a superblock at a time and touch each byte a few
//! times: RS parity from a 256-entry table of 32-byte register updates,
//! all rows of a superblock stepped together (the rows are independent,
//! so many look-ups are in flight); labels read 4 bytes at a time;
//! levels and decisions in loops without carried state, which the
//! compiler runs several samples per instruction. The decoder hands a
//! codeword to `fec` only when its parity is not that of its data, so
//! clean codewords cost one re-encoding; repairs cost what `fec`'s
//! decoder costs (its syndromes, mostly), which bounds the decode speed
//! under noise. `cargo bench -p chaomask-core --bench payload` measures
//! it.
//!
//! # Layout
//! - [`pam`]: Gray M-PAM levels and nearest-level decisions.
//! - [`theory`]: symbol/bit error rates of Gray M-PAM in Gaussian noise,
//!   RS block failure, and the choice of bits per symbol from a measured
//!   noise floor.
//! - [`block`]: the superblock layout, the interleaver and bit packing.
//! - `rs`: the RS code: our table-driven encoder (the same codewords as
//!   `fec`'s) for encoding and for the clean-codeword test, `fec`'s
//!   decoder for repairs.
//! - [`encode`]: [`PayloadEncoder`], bytes in, levels out, streaming.
//! - [`decode`]: [`PayloadDecoder`], levels in, checked bytes out, with
//!   the count of what the error correction repaired.
//! - [`measure`]: error counts for experiments: decisions against the
//!   sent labels, a decode that counts codewords beyond repair and goes
//!   on, and the uncoded format (bytes straight into labels).

pub mod block;
pub mod decode;
pub mod encode;
pub mod measure;
pub mod pam;
mod rs;
pub mod theory;

#[cfg(test)]
mod tests;

pub use decode::{DecodeStats, PayloadDecoder};
pub use encode::PayloadEncoder;
pub use pam::Pam;

use thiserror::Error;

/// RS codeword length (bytes).
pub const RS_N: usize = 255;
/// RS data bytes per full codeword.
pub const RS_K: usize = 223;
/// RS parity bytes per codeword.
pub const RS_PARITY: usize = RS_N - RS_K;
/// Byte errors an RS codeword repairs.
pub const RS_T: usize = RS_PARITY / 2;
/// Most bits per PAM symbol (65 536 levels: a 16-bit wire's resolution).
pub const MAX_BITS_PER_SYMBOL: u8 = 16;
/// Deepest interleaver: a superblock of 255 codewords, 65 025 bytes.
pub const MAX_DEPTH: u16 = 255;
/// The default interleaver depth: 64 codewords, 16 320 bytes a
/// superblock; a run of bad samples carrying up to 8 184 bits (1 023
/// bytes) inside one superblock is repaired ([`PayloadParams::burst_reach`]).
pub const DEFAULT_DEPTH: u16 = 64;

/// What the payload codec refused.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum PayloadError {
    /// Bits per symbol outside 1 to [`MAX_BITS_PER_SYMBOL`].
    #[error("{bits} bits per symbol is out of range (1 to {MAX_BITS_PER_SYMBOL})")]
    BitsPerSymbol {
        /// The bits per symbol asked for.
        bits: u8,
    },
    /// An interleaver depth outside 1 to [`MAX_DEPTH`].
    #[error("interleaver depth {depth} is out of range (1 to {MAX_DEPTH})")]
    Depth {
        /// The depth asked for, in codewords.
        depth: u16,
    },
    /// A codeword with more than [`RS_T`] byte errors; the decode ends
    /// there.
    #[error(
        "payload block beyond repair: superblock {superblock}, codeword {codeword} (data bytes from {offset}) has more than {RS_T} byte errors"
    )]
    Unrepairable {
        /// The superblock's index, from 0.
        superblock: u64,
        /// The codeword's index in its superblock, from 0.
        codeword: usize,
        /// The offset in the payload of the codeword's first data byte.
        offset: u64,
    },
    /// More symbols pushed than the payload's length calls for.
    #[error("payload has {extra} more symbols than its {expected} (length {len} bytes)")]
    TooManySymbols {
        /// Symbols past the last one expected.
        extra: usize,
        /// Symbols the payload has in all.
        expected: u64,
        /// The payload's length, in bytes.
        len: u64,
    },
    /// The decode finished before all the payload's symbols arrived.
    #[error("payload incomplete: {missing} of its {expected} symbols missing (length {len} bytes)")]
    Incomplete {
        /// Symbols that did not arrive.
        missing: u64,
        /// Symbols the payload has in all.
        expected: u64,
        /// The payload's length, in bytes.
        len: u64,
    },
    /// Symbols pushed to a decoder that has already failed.
    #[error("the payload decoder already failed ({why}); nothing more is decoded")]
    Failed {
        /// The first failure.
        why: String,
    },
    /// Not even one bit per symbol keeps the codeword failure rate at or
    /// under the target ([`theory::choose_bits_per_symbol`]).
    #[error("no bits per symbol reach a block error of {target:e} at a noise floor of {floor:e}")]
    NoRateFits {
        /// The noise std, on the levels' scale of -1 to +1.
        floor: f64,
        /// The codeword failure probability asked for.
        target: f64,
    },
    /// A noise floor or target that is not finite and positive, or a
    /// margin that is not finite.
    #[error("{what} = {value} is not a finite positive number")]
    NotPositive {
        /// What the value is (`noise floor`, …).
        what: &'static str,
        /// The value.
        value: f64,
    },
}

/// The payload's shape: what the link header will carry.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PayloadParams {
    bits_per_symbol: u8,
    depth: u16,
}

impl PayloadParams {
    /// Checks `bits_per_symbol` (1 to [`MAX_BITS_PER_SYMBOL`]) and `depth`
    /// (1 to [`MAX_DEPTH`] codewords).
    pub fn new(bits_per_symbol: u8, depth: u16) -> Result<Self, PayloadError> {
        if !(1..=MAX_BITS_PER_SYMBOL).contains(&bits_per_symbol) {
            return Err(PayloadError::BitsPerSymbol {
                bits: bits_per_symbol,
            });
        }
        if !(1..=MAX_DEPTH).contains(&depth) {
            return Err(PayloadError::Depth { depth });
        }
        Ok(Self {
            bits_per_symbol,
            depth,
        })
    }

    /// Bits carried by each PAM symbol.
    pub fn bits_per_symbol(&self) -> u8 {
        self.bits_per_symbol
    }

    /// Interleaver depth: codewords in a full superblock.
    pub fn depth(&self) -> u16 {
        self.depth
    }

    /// The PAM alphabet these parameters use.
    pub fn pam(&self) -> Pam {
        Pam::new(self.bits_per_symbol).expect("bits per symbol checked in PayloadParams::new")
    }

    /// Data bytes in a full superblock.
    pub fn superblock_data(&self) -> usize {
        RS_K * self.depth as usize
    }

    /// Samples (symbols) a payload of `len` bytes occupies.
    pub fn symbol_count(&self, len: u64) -> u64 {
        let full = len / self.superblock_data() as u64;
        let tail = (len % self.superblock_data() as u64) as usize;
        let per_full = block::Superblock::new(self.superblock_data(), *self).symbols() as u64;
        let tail_symbols = if tail == 0 {
            0
        } else {
            block::Superblock::new(tail, *self).symbols() as u64
        };
        full * per_full + tail_symbols
    }

    /// Samples a payload of `len` bytes occupies per data bit: the cost of
    /// the code and the padding (about 255/223 · 1/`bits_per_symbol` for
    /// long payloads).
    pub fn samples_per_bit(&self, len: u64) -> f64 {
        if len == 0 {
            return 0.0;
        }
        self.symbol_count(len) as f64 / (8 * len) as f64
    }

    /// The longest run of consecutive bad samples inside one full
    /// superblock that is always repaired when nothing else in it is
    /// wrong: the run touches at most `ceil(run · bits / 8) + 1`
    /// consecutive interleaved bytes, which put at most [`RS_T`] bytes in
    /// any codeword while that is at most `RS_T · depth`.
    pub fn burst_reach(&self) -> usize {
        (RS_T * self.depth as usize - 1) * 8 / self.bits_per_symbol as usize
    }
}
