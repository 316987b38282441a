//! The superblock: its layout (rows of RS codewords), the column-by-column
//! interleaver, and the packing of its bytes into `k`-bit symbol labels.
//! Both ends compute the same [`Superblock`] from a data length and the
//! [`PayloadParams`], so nothing about the layout is sent.

use super::{PayloadParams, RS_K, RS_N, RS_PARITY};

/// One superblock's layout.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Superblock {
    data_len: usize,
    rows: usize,
    /// Codeword length of the last row (255 unless its data is short).
    last_row_len: usize,
    bits: u8,
}

impl Superblock {
    /// The layout of a superblock carrying `data_len` bytes
    /// (`1..=params.superblock_data()`).
    pub fn new(data_len: usize, params: PayloadParams) -> Self {
        debug_assert!(data_len >= 1 && data_len <= params.superblock_data());
        let rows = data_len.div_ceil(RS_K);
        let last_data = data_len - (rows - 1) * RS_K;
        Self {
            data_len,
            rows,
            last_row_len: last_data + RS_PARITY,
            bits: params.bits_per_symbol(),
        }
    }

    /// Data bytes the superblock carries.
    pub fn data_len(&self) -> usize {
        self.data_len
    }

    /// Codewords (rows).
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Rows with a full 255-byte codeword: all, or all but the last.
    pub fn full_rows(&self) -> usize {
        if self.last_row_len == RS_N {
            self.rows
        } else {
            self.rows - 1
        }
    }

    /// Codeword length of row `r`.
    pub fn row_len(&self, r: usize) -> usize {
        if r + 1 == self.rows {
            self.last_row_len
        } else {
            RS_N
        }
    }

    /// Interleaved bytes: all codewords.
    pub fn stream_len(&self) -> usize {
        (self.rows - 1) * RS_N + self.last_row_len
    }

    /// Symbols: the stream's bits in groups of `k`, the last one padded.
    pub fn symbols(&self) -> usize {
        (self.stream_len() * 8).div_ceil(self.bits as usize)
    }

    /// Codewords (row `r` at `r · 255` in `codewords`) to the stream:
    /// byte 0 of every row, then byte 1, and so on (the short last row
    /// drops out once it ends).
    pub fn interleave(&self, codewords: &[u8], stream: &mut Vec<u8>) {
        stream.clear();
        for j in 0..RS_N {
            let rows = if j < self.last_row_len {
                self.rows
            } else {
                self.rows - 1
            };
            stream.extend((0..rows).map(|r| codewords[r * RS_N + j]));
        }
    }

    /// The inverse of [`Superblock::interleave`].
    pub fn deinterleave(&self, stream: &[u8], codewords: &mut [u8]) {
        let mut at = 0;
        for j in 0..RS_N {
            let rows = if j < self.last_row_len {
                self.rows
            } else {
                self.rows - 1
            };
            for (r, &b) in stream[at..at + rows].iter().enumerate() {
                codewords[r * RS_N + j] = b;
            }
            at += rows;
        }
    }
}

/// Splits `stream` into `bits`-bit labels, most significant bit first,
/// the last label padded with zero bits.
pub fn pack(stream: &[u8], bits: u8, emit: impl FnMut(u32)) {
    labels(stream, bits).for_each(emit)
}

/// The labels [`pack`] emits, as an iterator of known length (what the
/// encoder maps to levels). Label `i` starts at bit `i · bits` and lies
/// within the 4 bytes from byte `i · bits / 8`, so it is one unaligned
/// read, a shift and a mask; only the last few, whose 4 bytes would run
/// past the end, read byte by byte.
pub fn labels(stream: &[u8], bits: u8) -> impl ExactSizeIterator<Item = u32> + '_ {
    let k = bits as usize;
    let mask = (1u32 << k) - 1;
    let n = (stream.len() * 8).div_ceil(k);
    // Labels whose 4 bytes are all inside the stream.
    let whole = match stream.len().checked_sub(4) {
        Some(last) => (last * 8 / k + 1).min(n),
        None => 0,
    };
    (0..n).map(move |i| {
        let (byte, bit) = (i * k / 8, i * k % 8);
        let word = if i < whole {
            u32::from_be_bytes(stream[byte..byte + 4].try_into().expect("a 4-byte slice"))
        } else {
            (0..4).fold(0u32, |w, b| {
                (w << 8) | *stream.get(byte + b).unwrap_or(&0) as u32
            })
        };
        (word >> (32 - k - bit)) & mask
    })
}

/// The inverse of [`pack`] for a whole superblock: `labels` (each
/// `bits` bits) collected back into bytes, of which the first `len` are
/// appended to `out` (the pad bits after them are dropped). Bytes leave
/// four at a time; [`Unpacker`] is the one-label-at-a-time form.
pub fn unpack(labels: &[u16], bits: u8, len: usize, out: &mut Vec<u8>) {
    let end = out.len() + len;
    debug_assert!(labels.len() * bits as usize >= 8 * len);
    out.reserve(len + 4);
    let k = bits as u32;
    let (mut acc, mut have) = (0u64, 0u32);
    for &l in labels {
        // At most 31 + 16 bits are pending: they fit, and older bits
        // shifted out of the top are never read again.
        acc = (acc << k) | l as u64;
        have += k;
        if have >= 32 {
            have -= 32;
            out.extend_from_slice(&((acc >> have) as u32).to_be_bytes());
        }
    }
    while have >= 8 {
        have -= 8;
        out.push((acc >> have) as u8);
    }
    out.truncate(end);
}

/// Collects `bits`-bit labels back into bytes, up to a fixed length (the
/// pad bits after it are dropped).
#[derive(Clone, Debug)]
pub struct Unpacker {
    bits: u32,
    acc: u64,
    have: u32,
}

impl Unpacker {
    /// An empty unpacker of `bits`-bit labels.
    pub fn new(bits: u8) -> Self {
        Self {
            bits: bits as u32,
            acc: 0,
            have: 0,
        }
    }

    /// Adds one label; bytes it completes go to `out` while `out` is
    /// shorter than `len`.
    #[inline]
    pub fn push(&mut self, label: u32, out: &mut Vec<u8>, len: usize) {
        self.acc = (self.acc << self.bits) | label as u64;
        self.have += self.bits;
        while self.have >= 8 {
            self.have -= 8;
            if out.len() < len {
                out.push((self.acc >> self.have) as u8);
            }
        }
        self.acc &= (1u64 << self.have) - 1;
    }

    /// Drops the pad bits: the next label starts a new byte.
    pub fn reset(&mut self) {
        self.acc = 0;
        self.have = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params(bits: u8, depth: u16) -> PayloadParams {
        PayloadParams::new(bits, depth).unwrap()
    }

    #[test]
    fn layout_of_full_and_short_superblocks() {
        let p = params(12, 4);
        let full = Superblock::new(4 * RS_K, p);
        assert_eq!((full.rows(), full.stream_len()), (4, 4 * RS_N));
        assert_eq!(full.symbols(), (4 * RS_N * 8).div_ceil(12));
        // 3 full rows and 10 bytes: a shortened codeword of 42.
        let short = Superblock::new(3 * RS_K + 10, p);
        assert_eq!(short.rows(), 4);
        assert_eq!(short.row_len(3), 42);
        assert_eq!(short.stream_len(), 3 * RS_N + 42);
        let one = Superblock::new(1, p);
        assert_eq!((one.rows(), one.stream_len()), (1, 33));
    }

    #[test]
    fn interleaving_is_column_by_column_and_inverts() {
        let p = params(8, 3);
        let sb = Superblock::new(2 * RS_K + 5, p);
        let mut cw = vec![0u8; 3 * RS_N];
        for r in 0..3 {
            for j in 0..sb.row_len(r) {
                cw[r * RS_N + j] = (r * 100 + j) as u8;
            }
        }
        let mut stream = Vec::new();
        sb.interleave(&cw, &mut stream);
        assert_eq!(stream.len(), sb.stream_len());
        assert_eq!(&stream[..6], &[0, 100, 200, 1, 101, 201]);
        // Past the short row's 37 bytes only rows 0 and 1 remain.
        let at = 37 * 3;
        assert_eq!(&stream[at..at + 4], &[37, 137, 38, 138]);
        let mut back = vec![0u8; 3 * RS_N];
        sb.deinterleave(&stream, &mut back);
        assert_eq!(back, cw);
    }

    #[test]
    fn consecutive_stream_bytes_fall_in_different_rows() {
        let p = params(8, 16);
        let sb = Superblock::new(16 * RS_K, p);
        let mut cw = vec![0u8; 16 * RS_N];
        for r in 0..16 {
            cw[r * RS_N..(r + 1) * RS_N].fill(r as u8);
        }
        let mut stream = Vec::new();
        sb.interleave(&cw, &mut stream);
        for w in stream.windows(16) {
            let mut seen = [false; 16];
            for &r in w {
                assert!(!seen[r as usize]);
                seen[r as usize] = true;
            }
        }
    }

    #[test]
    fn packing_round_trips_for_every_width() {
        let stream: Vec<u8> = (0..97u32).map(|i| (i * 37 + 11) as u8).collect();
        for bits in 1..=16u8 {
            let mut labels = Vec::new();
            pack(&stream, bits, |l| labels.push(l));
            assert_eq!(labels.len(), (stream.len() * 8).div_ceil(bits as usize));
            assert!(labels.iter().all(|&l| l < 1 << bits));
            let mut un = Unpacker::new(bits);
            let mut out = Vec::new();
            for &l in &labels {
                un.push(l, &mut out, stream.len());
            }
            assert_eq!(out, stream, "k = {bits}");
        }
    }

    #[test]
    fn bulk_unpacking_is_the_inverse_of_packing() {
        let stream: Vec<u8> = (0..203u32).map(|i| (i * 89 + 5) as u8).collect();
        for bits in 1..=16u8 {
            for len in [0, 1, 2, 3, 4, 5, 17, 200, 203] {
                let labels: Vec<u16> = labels(&stream[..len], bits).map(|l| l as u16).collect();
                let mut out = vec![9u8];
                unpack(&labels, bits, len, &mut out);
                assert_eq!(out[0], 9);
                assert_eq!(&out[1..], &stream[..len], "k = {bits}, len = {len}");
            }
        }
    }

    #[test]
    fn packing_is_msb_first() {
        let mut labels = Vec::new();
        pack(&[0b1011_0011, 0b0100_0000], 3, |l| labels.push(l));
        // 101 100 110 100 0000 -> 101 100 110 100 000 0(00 pad)
        assert_eq!(labels, vec![0b101, 0b100, 0b110, 0b100, 0b000, 0b000]);
    }
}
