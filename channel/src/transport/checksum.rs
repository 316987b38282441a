//! The transmission file's checksums: a `csum` chunk after the data
//! chunk holding a CRC-32 of the `cmsk` header chunk and one CRC-32 per
//! block of [`FILE_FRAME_PAIRS`](super::file::FILE_FRAME_PAIRS) sample
//! pairs, so a reader verifies the header before it trusts a field of it
//! and locates a damaged block to the sample.
//!
//! ```text
//! csum  version u32 = 1, block_pairs u32, header_crc u32, n_blocks u32,
//!       n_blocks x crc32 u32 (of the block's raw data bytes),
//!       table_crc u32 (of everything before it in the chunk)
//! ```
//!
//! All little-endian. A RIFF reader that does not know `csum` (hound,
//! sox) stops at the data chunk or skips it.

/// The chunk's id.
pub const CSUM_CHUNK: [u8; 4] = *b"csum";
/// The layout version written.
pub const CSUM_VERSION: u32 = 1;
/// Bytes of the chunk's body around the per-block CRCs.
pub const CSUM_FIXED: usize = 20;

/// Running CRC-32 per block of `block_bytes` raw bytes.
#[derive(Debug)]
pub(crate) struct BlockCrcs {
    block_bytes: usize,
    filled: usize,
    hasher: crc32fast::Hasher,
    crcs: Vec<u32>,
}

impl BlockCrcs {
    pub(crate) fn new(block_bytes: usize) -> BlockCrcs {
        BlockCrcs {
            block_bytes,
            filled: 0,
            hasher: crc32fast::Hasher::new(),
            crcs: Vec::new(),
        }
    }

    /// The next raw bytes, in file order.
    pub(crate) fn update(&mut self, mut b: &[u8]) {
        while !b.is_empty() {
            let k = (self.block_bytes - self.filled).min(b.len());
            self.hasher.update(&b[..k]);
            self.filled += k;
            b = &b[k..];
            if self.filled == self.block_bytes {
                let h = std::mem::replace(&mut self.hasher, crc32fast::Hasher::new());
                self.crcs.push(h.finalize());
                self.filled = 0;
            }
        }
    }

    /// Every block's CRC, a short last block included.
    pub(crate) fn finish(mut self) -> Vec<u32> {
        if self.filled > 0 {
            self.crcs.push(self.hasher.finalize());
        }
        self.crcs
    }
}

/// The `csum` chunk's body.
pub(crate) fn encode(header_crc: u32, block_pairs: u32, crcs: &[u32]) -> Vec<u8> {
    let mut v = Vec::with_capacity(CSUM_FIXED + 4 * crcs.len());
    for x in [CSUM_VERSION, block_pairs, header_crc, crcs.len() as u32] {
        v.extend_from_slice(&x.to_le_bytes());
    }
    for c in crcs {
        v.extend_from_slice(&c.to_le_bytes());
    }
    let table = crc32fast::hash(&v);
    v.extend_from_slice(&table.to_le_bytes());
    v
}

/// A decoded `csum` chunk.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Table {
    pub block_pairs: u32,
    pub header_crc: u32,
    pub crcs: Vec<u32>,
}

/// Decode a `csum` body; `Err` says why it is unusable.
pub(crate) fn decode(b: &[u8]) -> Result<Table, String> {
    if b.len() < CSUM_FIXED || !(b.len() - CSUM_FIXED).is_multiple_of(4) {
        return Err(format!("csum chunk of {} bytes is malformed", b.len()));
    }
    let word = |i: usize| u32::from_le_bytes([b[4 * i], b[4 * i + 1], b[4 * i + 2], b[4 * i + 3]]);
    let (body, table) = b.split_at(b.len() - 4);
    if crc32fast::hash(body) != u32::from_le_bytes([table[0], table[1], table[2], table[3]]) {
        return Err("the csum chunk fails its own checksum".into());
    }
    if word(0) != CSUM_VERSION {
        return Err(format!(
            "csum chunk version {} (expected {CSUM_VERSION})",
            word(0)
        ));
    }
    let n = word(3) as usize;
    if n != (b.len() - CSUM_FIXED) / 4 {
        return Err(format!("csum chunk lists {n} blocks in {} bytes", b.len()));
    }
    Ok(Table {
        block_pairs: word(1),
        header_crc: word(2),
        crcs: (0..n).map(|i| word(4 + i)).collect(),
    })
}

/// What a file reader's checksums found.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FileIntegrity {
    /// The file carries checksums (files written before them do not).
    pub verified: bool,
    /// Blocks read and checked.
    pub blocks: u64,
    /// Blocks whose data failed their checksum.
    pub bad_blocks: u64,
    /// The first damaged block's samples, `[from, to)`.
    pub first_bad: Option<(u64, u64)>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn block_crcs_do_not_depend_on_how_the_bytes_are_fed() {
        let bytes: Vec<u8> = (0..10_000u32).map(|i| (i * 7 % 251) as u8).collect();
        let mut a = BlockCrcs::new(4096);
        a.update(&bytes);
        let mut b = BlockCrcs::new(4096);
        for c in bytes.chunks(333) {
            b.update(c);
        }
        let (a, b) = (a.finish(), b.finish());
        assert_eq!(a, b);
        assert_eq!(a.len(), 3);
        assert_eq!(a[0], crc32fast::hash(&bytes[..4096]));
        assert_eq!(a[2], crc32fast::hash(&bytes[8192..]));
    }

    #[test]
    fn the_table_round_trips_and_refuses_any_flipped_bit() {
        let body = encode(0xdead_beef, 4096, &[1, 2, 3]);
        let t = decode(&body).unwrap();
        assert_eq!(t.header_crc, 0xdead_beef);
        assert_eq!(t.crcs, vec![1, 2, 3]);
        for bit in 0..body.len() * 8 {
            let mut b = body.clone();
            b[bit / 8] ^= 1 << (bit % 8);
            assert!(decode(&b).is_err(), "bit {bit}");
        }
        assert!(decode(&body[..body.len() - 4]).is_err());
    }
}
