//! [`PayloadEncoder`]: bytes in, PAM levels out, one superblock at a time
//! (memory is one superblock, whatever the payload's length).

use super::block::{Superblock, labels};
use super::rs::{self, Parity};
use super::{Pam, PayloadParams, RS_K, RS_N};

/// Streaming payload encoder. Push bytes as they come; each completed
/// superblock's levels are appended to the caller's buffer; [`finish`]
/// flushes the last, short superblock.
///
/// [`finish`]: PayloadEncoder::finish
pub struct PayloadEncoder {
    params: PayloadParams,
    pam: Pam,
    rs: Parity,
    /// Codewords, row `r` at `r · 255`; pushed bytes land straight in
    /// their rows' data parts.
    codewords: Vec<u8>,
    /// Data bytes of the superblock being filled.
    filled: usize,
    regs: Vec<[u64; 4]>,
    /// The interleaved superblock and its labels.
    stream: Vec<u8>,
    labels: Vec<u16>,
    total: u64,
}

impl PayloadEncoder {
    /// An encoder for a payload with `params`.
    pub fn new(params: PayloadParams) -> Self {
        let depth = params.depth() as usize;
        Self {
            params,
            pam: params.pam(),
            rs: Parity::new(),
            codewords: vec![0; depth * RS_N],
            filled: 0,
            regs: rs::registers(depth),
            stream: Vec::with_capacity(depth * RS_N),
            labels: Vec::new(),
            total: 0,
        }
    }

    /// The parameters it encodes with.
    pub fn params(&self) -> PayloadParams {
        self.params
    }

    /// Bytes pushed so far.
    pub fn len(&self) -> u64 {
        self.total
    }

    /// Whether no byte was pushed yet.
    pub fn is_empty(&self) -> bool {
        self.total == 0
    }

    /// Adds `bytes`; the levels of every superblock they complete are
    /// appended to `out`.
    pub fn push(&mut self, mut bytes: &[u8], out: &mut Vec<f64>) {
        self.total += bytes.len() as u64;
        let cap = self.params.superblock_data();
        while !bytes.is_empty() {
            let (row, col) = (self.filled / RS_K, self.filled % RS_K);
            let take = (RS_K - col).min(bytes.len());
            let at = row * RS_N + col;
            self.codewords[at..at + take].copy_from_slice(&bytes[..take]);
            bytes = &bytes[take..];
            self.filled += take;
            if self.filled == cap {
                self.flush(out);
            }
        }
    }

    /// Flushes the last superblock and returns the payload's length in
    /// bytes (what the decoder must be told).
    pub fn finish(mut self, out: &mut Vec<f64>) -> u64 {
        if self.filled > 0 {
            self.flush(out);
        }
        self.total
    }

    fn flush(&mut self, out: &mut Vec<f64>) {
        let sb = Superblock::new(self.filled, self.params);
        let full = sb.full_rows();
        self.rs
            .encode_rows(&mut self.codewords, &mut self.regs[..full]);
        if full < sb.rows() {
            let at = full * RS_N;
            let data = self.filled - full * RS_K;
            let parity = self.rs.parity(&self.codewords[at..at + data]);
            self.codewords[at + data..at + sb.row_len(full)].copy_from_slice(&parity);
        }
        sb.interleave(&self.codewords, &mut self.stream);
        // Labels first, then levels: the second loop has no carried state
        // and runs several labels per instruction.
        self.labels.clear();
        self.labels
            .extend(labels(&self.stream, self.params.bits_per_symbol()).map(|l| l as u16));
        let pam = self.pam;
        out.extend(self.labels.iter().map(|&l| pam.level(l as u32)));
        self.filled = 0;
    }
}
