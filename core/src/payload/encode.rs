//! [`PayloadEncoder`]: bytes in, PAM levels out, one superblock at a time
//! (memory is one superblock, whatever the payload's length).

use fec::RsEncoder;

use super::block::{Superblock, pack};
use super::{Pam, PayloadParams, RS_K, RS_N};

/// The RS(255, 223) code both ends use: CCSDS's generator (field
/// polynomial x^8 + x^7 + x^2 + x + 1, first root 112, root gap 11) in the
/// conventional basis.
pub(crate) fn rs_encoder() -> RsEncoder {
    RsEncoder::new_ccsds()
}

/// Streaming payload encoder. Push bytes as they come; each completed
/// superblock's levels are appended to the caller's buffer; [`finish`]
/// flushes the last, short superblock.
///
/// [`finish`]: PayloadEncoder::finish
pub struct PayloadEncoder {
    params: PayloadParams,
    pam: Pam,
    rs: RsEncoder,
    /// Data of the superblock being filled.
    data: Vec<u8>,
    /// Codewords, row `r` at `r · 255`.
    codewords: Vec<u8>,
    /// The interleaved superblock.
    stream: Vec<u8>,
    total: u64,
}

impl PayloadEncoder {
    pub fn new(params: PayloadParams) -> Self {
        let depth = params.depth() as usize;
        Self {
            params,
            pam: params.pam(),
            rs: rs_encoder(),
            data: Vec::with_capacity(params.superblock_data()),
            codewords: vec![0; depth * RS_N],
            stream: Vec::with_capacity(depth * RS_N),
            total: 0,
        }
    }

    pub fn params(&self) -> PayloadParams {
        self.params
    }

    /// Bytes pushed so far.
    pub fn len(&self) -> u64 {
        self.total
    }

    pub fn is_empty(&self) -> bool {
        self.total == 0
    }

    /// Adds `bytes`; the levels of every superblock they complete are
    /// appended to `out`.
    pub fn push(&mut self, mut bytes: &[u8], out: &mut Vec<f64>) {
        self.total += bytes.len() as u64;
        let cap = self.params.superblock_data();
        while !bytes.is_empty() {
            let take = (cap - self.data.len()).min(bytes.len());
            self.data.extend_from_slice(&bytes[..take]);
            bytes = &bytes[take..];
            if self.data.len() == cap {
                self.flush(out);
            }
        }
    }

    /// Flushes the last superblock and returns the payload's length in
    /// bytes (what the decoder must be told).
    pub fn finish(mut self, out: &mut Vec<f64>) -> u64 {
        if !self.data.is_empty() {
            self.flush(out);
        }
        self.total
    }

    fn flush(&mut self, out: &mut Vec<f64>) {
        let sb = Superblock::new(self.data.len(), self.params);
        for (r, chunk) in self.data.chunks(RS_K).enumerate() {
            let row = &mut self.codewords[r * RS_N..r * RS_N + sb.row_len(r)];
            self.rs
                .encode(chunk, row)
                .expect("a row holds at most 223 data bytes");
        }
        sb.interleave(&self.codewords, &mut self.stream);
        out.reserve(sb.symbols());
        let pam = self.pam;
        pack(&self.stream, self.params.bits_per_symbol(), |label| {
            out.push(pam.level(label))
        });
        self.data.clear();
    }
}
