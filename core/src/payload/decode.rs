//! [`PayloadDecoder`]: recovered samples in, checked bytes out, one
//! superblock at a time, counting what the error correction repaired.
//!
//! The samples' decisions (Gray labels) are kept until their superblock
//! is complete, then unpacked into bytes and deinterleaved into rows. A
//! row whose parity is that of its data (re-encoded with `rs::Parity`, all
//! rows of a superblock at once) arrived as sent, or as another codeword,
//! which no error correction could tell apart, and is taken as it is;
//! only the others go to `fec`'s decoder.
//!
//! A superblock's bytes are released only when all its codewords decode;
//! a codeword beyond repair is an error, and the decoder stops there
//! (never silently wrong bytes). Each repaired codeword is checked by
//! re-encoding its data: the result must be a codeword within 16 bytes
//! of what was received (which rules out a decoder "repair" that lands in
//! a shortened codeword's implicit zero padding).

use fec::RsDecoder;

use super::block::{Superblock, labels, unpack};
use super::rs::{self, Parity, rs_decoder};
use super::{Pam, PayloadError, PayloadParams, RS_K, RS_N, RS_PARITY, RS_T};

/// What a decode saw and repaired.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DecodeStats {
    /// Samples taken.
    pub symbols: u64,
    /// Superblocks decoded.
    pub superblocks: u64,
    /// Codewords decoded.
    pub codewords: u64,
    /// Wrong PAM decisions the error correction repaired.
    pub symbols_corrected: u64,
    /// Wrong bytes (RS symbols) repaired.
    pub bytes_corrected: u64,
    /// Wrong bits repaired.
    pub bits_corrected: u64,
    /// Most bytes repaired in one codeword (of the 16 it can).
    pub worst_codeword: usize,
}

/// Streaming payload decoder for a payload of known length.
pub struct PayloadDecoder {
    params: PayloadParams,
    pam: Pam,
    dec: RsDecoder,
    rs: Parity,
    len: u64,
    expected: u64,
    stats: DecodeStats,
    /// The superblock being received and how many of its symbols came.
    current: Superblock,
    got: usize,
    index: u64,
    /// The current superblock's decisions so far.
    labels: Vec<u16>,
    /// Received interleaved bytes, then (XORed) what was repaired.
    stream: Vec<u8>,
    corrected: Vec<u8>,
    codewords: Vec<u8>,
    regs: Vec<[u64; 4]>,
    clean: Vec<bool>,
    check: [u8; RS_N],
    msg: [u8; RS_K],
    failed: Option<PayloadError>,
}

impl PayloadDecoder {
    /// A decoder for `len` bytes sent with `params`.
    pub fn new(params: PayloadParams, len: u64) -> Self {
        let depth = params.depth() as usize;
        let mut d = Self {
            params,
            pam: params.pam(),
            dec: rs_decoder(),
            rs: Parity::new(),
            len,
            expected: params.symbol_count(len),
            stats: DecodeStats::default(),
            current: Superblock::new(1, params),
            got: 0,
            index: 0,
            labels: Vec::new(),
            stream: Vec::with_capacity(depth * RS_N + 4),
            corrected: Vec::with_capacity(depth * RS_N),
            codewords: vec![0; depth * RS_N],
            regs: rs::registers(depth),
            clean: Vec::with_capacity(depth),
            check: [0; RS_N],
            msg: [0; RS_K],
            failed: None,
        };
        d.current = d.superblock(0);
        d.labels.reserve(d.current.symbols());
        d
    }

    /// The parameters the payload was sent with.
    pub fn params(&self) -> PayloadParams {
        self.params
    }

    /// Symbols the payload has in all.
    pub fn expected_symbols(&self) -> u64 {
        self.expected
    }

    /// Symbols still to come.
    pub fn remaining_symbols(&self) -> u64 {
        self.expected - self.stats.symbols
    }

    /// What the decode has seen and repaired so far.
    pub fn stats(&self) -> DecodeStats {
        self.stats
    }

    /// Takes recovered samples (levels in [−1, 1]); the bytes of every
    /// superblock they complete are appended to `out` once all its
    /// codewords decode. More samples than the payload has are refused
    /// (none taken); a codeword beyond repair is an error, leaves `out`
    /// without that superblock's bytes, and ends the decode.
    pub fn push(&mut self, samples: &[f64], out: &mut Vec<u8>) -> Result<(), PayloadError> {
        if let Some(e) = &self.failed {
            return Err(PayloadError::Failed { why: e.to_string() });
        }
        let remaining = self.remaining_symbols();
        if samples.len() as u64 > remaining {
            return Err(PayloadError::TooManySymbols {
                extra: (samples.len() as u64 - remaining) as usize,
                expected: self.expected,
                len: self.len,
            });
        }
        let mut rest = samples;
        while !rest.is_empty() {
            let take = (self.current.symbols() - self.got).min(rest.len());
            let pam = self.pam;
            // A label has at most 16 bits.
            self.labels
                .extend(rest[..take].iter().map(|&x| pam.decide(x) as u16));
            rest = &rest[take..];
            self.got += take;
            self.stats.symbols += take as u64;
            if self.got == self.current.symbols()
                && let Err(e) = self.decode_superblock(out)
            {
                self.failed = Some(e.clone());
                return Err(e);
            }
        }
        Ok(())
    }

    /// Ends the decode: the statistics when every symbol came and every
    /// codeword decoded.
    pub fn finish(self) -> Result<DecodeStats, PayloadError> {
        if let Some(e) = self.failed {
            return Err(e);
        }
        let missing = self.remaining_symbols();
        if missing > 0 {
            return Err(PayloadError::Incomplete {
                missing,
                expected: self.expected,
                len: self.len,
            });
        }
        Ok(self.stats)
    }

    /// The layout of superblock `index`.
    fn superblock(&self, index: u64) -> Superblock {
        let cap = self.params.superblock_data() as u64;
        let data = (self.len - (index * cap).min(self.len)).min(cap);
        // Past the end (or an empty payload) there is no next superblock;
        // a 1-byte layout stands in and is never filled.
        Superblock::new(data.max(1) as usize, self.params)
    }

    fn decode_superblock(&mut self, out: &mut Vec<u8>) -> Result<(), PayloadError> {
        let sb = self.current;
        self.stream.clear();
        unpack(
            &self.labels,
            self.params.bits_per_symbol(),
            sb.stream_len(),
            &mut self.stream,
        );
        sb.deinterleave(&self.stream, &mut self.codewords);
        let full = sb.full_rows();
        self.rs
            .check_rows(&self.codewords, &mut self.regs[..full], &mut self.clean);
        let start = out.len();
        let mut repaired = false;
        for r in 0..sb.rows() {
            let n = sb.row_len(r);
            let data = n - RS_PARITY;
            let row = &mut self.codewords[r * RS_N..r * RS_N + n];
            let clean = match self.clean.get(r) {
                Some(&clean) => clean,
                None => row[data..] == self.rs.parity(&row[..data]),
            };
            if clean {
                out.extend_from_slice(&row[..data]);
                continue;
            }
            let unrepairable = PayloadError::Unrepairable {
                superblock: self.index,
                codeword: r,
                offset: self.index * self.params.superblock_data() as u64 + (r * RS_K) as u64,
            };
            if self.dec.decode(row, &mut self.msg).is_err() {
                out.truncate(start);
                return Err(unrepairable);
            }
            self.rs.encode(&self.msg[..data], &mut self.check[..n]);
            let fixed = row
                .iter()
                .zip(&self.check[..n])
                .filter(|(a, b)| a != b)
                .count();
            if fixed > RS_T {
                out.truncate(start);
                return Err(unrepairable);
            }
            row.copy_from_slice(&self.check[..n]);
            if fixed > 0 {
                repaired = true;
                self.stats.bytes_corrected += fixed as u64;
                self.stats.worst_codeword = self.stats.worst_codeword.max(fixed);
            }
            out.extend_from_slice(&self.msg[..data]);
        }
        if repaired {
            self.count_repairs(sb);
        }
        self.stats.codewords += sb.rows() as u64;
        self.stats.superblocks += 1;
        self.index += 1;
        self.current = self.superblock(self.index);
        self.got = 0;
        self.labels.clear();
        Ok(())
    }

    /// Bits and PAM decisions that differ between what came and what the
    /// repaired codewords say was sent (packing is linear: the labels of
    /// the XOR are the XOR of the labels).
    fn count_repairs(&mut self, sb: Superblock) {
        sb.interleave(&self.codewords, &mut self.corrected);
        for (c, s) in self.corrected.iter_mut().zip(&self.stream) {
            *c ^= s;
        }
        self.stats.bits_corrected += self
            .corrected
            .iter()
            .map(|b| b.count_ones() as u64)
            .sum::<u64>();
        self.stats.symbols_corrected += labels(&self.corrected, self.params.bits_per_symbol())
            .filter(|&l| l != 0)
            .count() as u64;
    }
}
