//! The digital payload's receiving end (issue 13): recovered samples →
//! PAM decisions → RS repair → bytes, spooled to an anonymous temporary
//! file (memory stays flat), and at the end, when everything decoded,
//! opened (an age file, with `--identity` or `--passphrase-file`) or
//! copied (text, file bytes) into a temporary file beside the output.
//! Nothing is put in place here: the receiver commits the output only
//! when the whole reception is good, so no partial or unauthenticated
//! plaintext ever appears under the output's name.

use std::fs::File;
use std::io::{self, BufReader, BufWriter, Read, Seek, Write};
use std::path::{Path, PathBuf};

use chaomask_channel::{PAYLOAD_DIGEST_LEN, PayloadContent, PayloadDigest, PayloadInfo};
use chaomask_core::payload::{DecodeStats, Pam, PayloadDecoder, PayloadError};
use chaomask_seal::{Identity, Key, SealError, SecretString};
use serde::Serialize;

use crate::sink::{Finished, Output};
use crate::{Result, RxError};

/// What opens a sealed payload.
pub enum Opener {
    /// An age X25519 identity (`--identity`).
    Identity(Identity),
    /// An age passphrase (`--passphrase-file`).
    Passphrase(SecretString),
}

impl Opener {
    fn key(&self) -> Key<'_> {
        match self {
            Opener::Identity(i) => Key::Identity(i),
            Opener::Passphrase(p) => Key::Passphrase(p),
        }
    }
}

/// How a payload came out: the receiver's outcome follows from it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Verdict {
    /// Every codeword decoded (and, sealed, age authenticated every chunk).
    Ok,
    /// A codeword had more errors than the code repairs.
    Unrepairable,
    /// Every codeword decoded, but not to what was sent: the bytes' SHA-256
    /// differs from the one that closes the payload (a wrong key's output
    /// can be a valid codeword: all zeros, or a constant pattern).
    DigestMismatch,
    /// age refused the file: altered, truncated or not an age file.
    AuthenticationFailed,
    /// Sealed to another recipient, or another passphrase.
    WrongKey,
}

/// The payload's part of the receiver's report.
#[derive(Clone, Debug, Serialize)]
pub struct PayloadReport {
    /// What the payload holds: `payload-text`, `payload-file` or `sealed`.
    pub content: &'static str,
    /// Bits per level symbol.
    pub bits_per_symbol: u8,
    /// Interleaver depth (codewords).
    pub depth: u16,
    /// Bytes carried (the age file's when sealed).
    pub bytes: u64,
    /// Level symbols received (the message samples).
    pub symbols: u64,
    /// Payload bytes · 8 per sample, code and padding included.
    pub bits_per_sample: f64,
    /// How the payload came out.
    pub verdict: Verdict,
    /// Why, in words, when the verdict is not `ok`.
    pub why: Option<String>,
    /// Codewords decoded.
    pub codewords: u64,
    /// Wrong PAM decisions the error correction repaired.
    pub symbols_corrected: u64,
    /// Bytes the error correction repaired.
    pub bytes_corrected: u64,
    /// Bits the error correction repaired.
    pub bits_corrected: u64,
    /// Most bytes repaired in one codeword (of the 16 it can).
    pub worst_codeword: usize,
    /// Of the decisions before the repair (exact while everything
    /// decoded: every wrong decision was found and repaired).
    pub uncoded_symbol_error_rate: f64,
    /// The bit error rate before the repair (exact in the same way).
    pub uncoded_bit_error_rate: f64,
    /// RMS distance of the recovered samples from their nearest level
    /// (level units, full scale ±1): the link's noise floor as seen here
    /// (an underestimate once decisions go wrong).
    pub noise_floor: f64,
    /// The payload is an age file.
    pub sealed: bool,
    /// age authenticated the whole file (sealed payloads that were opened).
    pub authenticated: Option<bool>,
    /// Plaintext bytes (sealed payloads that were opened).
    pub plaintext_bytes: Option<u64>,
    /// Where `--keep-ciphertext` wrote the recovered age file.
    pub ciphertext: Option<String>,
}

/// Options the payload's end needs beyond the header.
pub struct PayloadOptions {
    /// What opens a sealed payload (`--identity`, `--passphrase-file`).
    pub opener: Option<Opener>,
    /// Where to write the recovered age file (`--keep-ciphertext`).
    pub keep_ciphertext: Option<PathBuf>,
}

/// The sink of a digital payload: decides levels, decodes and repairs
/// the codewords, checks the digest and opens a sealed file.
pub struct PayloadSink {
    pub(crate) lead_in: u64,
    pub(crate) msg_len: u64,
    inv_gain: f64,
    info: PayloadInfo,
    pam: Pam,
    decoder: Option<PayloadDecoder>,
    stats: DecodeStats,
    failure: Option<PayloadError>,
    levels: Vec<f64>,
    bytes: Vec<u8>,
    spool: BufWriter<File>,
    /// Bytes of the payload decoded so far (the digest trailer after).
    decoded: u64,
    digest: PayloadDigest,
    trailer: Vec<u8>,
    dev2: f64,
    devn: u64,
    output: Option<PathBuf>,
    reference: Option<PathBuf>,
    force: bool,
    opts: PayloadOptions,
}

impl PayloadSink {
    /// A payload sink for the header's `info`, its lead-in and message length
    /// (samples) and gain; `output`, `reference`, `force` and `opts` from the
    /// flags. Refuses a sealed payload with nothing to open or keep it.
    #[allow(clippy::too_many_arguments)] // each is one of the header's or the flags' facts
    pub fn new(
        info: PayloadInfo,
        lead_in: u64,
        msg_len: u64,
        gain: f64,
        output: Option<&Path>,
        reference: Option<&Path>,
        force: bool,
        opts: PayloadOptions,
    ) -> Result<PayloadSink> {
        let params = info
            .params()
            .map_err(|e| RxError::protocol(format!("payload header: {e}")))?;
        if info.content == PayloadContent::Age && opts.opener.is_none() {
            if opts.keep_ciphertext.is_none() {
                return Err(RxError::usage(
                    "this transmission is sealed (an age file): give --identity FILE or --passphrase-file FILE to open it, or --keep-ciphertext PATH to keep the sealed file only",
                ));
            }
            if output.is_some() {
                return Err(RxError::usage(
                    "this transmission is sealed and no --identity or --passphrase-file was given: --output cannot be written (--keep-ciphertext keeps the sealed file)",
                ));
            }
        }
        if info.content != PayloadContent::Age && opts.opener.is_some() {
            return Err(RxError::usage(format!(
                "--identity / --passphrase-file given, but this transmission is not sealed (it carries {}): nothing to open",
                chaomask_channel::MessageKind::Payload(info).name()
            )));
        }
        let spool = tempfile::tempfile().map_err(RxError::Spool)?;
        Ok(PayloadSink {
            lead_in,
            msg_len,
            inv_gain: 1.0 / gain,
            info,
            pam: params.pam(),
            decoder: Some(PayloadDecoder::new(params, info.coded_len())),
            stats: DecodeStats::default(),
            failure: None,
            levels: Vec::new(),
            bytes: Vec::new(),
            spool: BufWriter::with_capacity(1 << 18, spool),
            decoded: 0,
            digest: PayloadDigest::new(),
            trailer: Vec::with_capacity(PAYLOAD_DIGEST_LEN as usize),
            dev2: 0.0,
            devn: 0,
            output: output.map(Path::to_path_buf),
            reference: reference.map(Path::to_path_buf),
            force,
            opts,
        })
    }

    /// Recovered message samples, in order (missing ones as zeros).
    pub fn push(&mut self, part: &[f64]) -> Result<()> {
        self.levels.clear();
        self.levels.extend(part.iter().map(|v| v * self.inv_gain));
        for &v in &self.levels {
            let d = v - self.pam.level(self.pam.decide(v));
            if d.is_finite() {
                self.dev2 += d * d;
                self.devn += 1;
            }
        }
        let Some(dec) = self.decoder.as_mut() else {
            return Ok(());
        };
        self.bytes.clear();
        match dec.push(&self.levels, &mut self.bytes) {
            Ok(()) => {}
            Err(e) => {
                self.stats = dec.stats();
                self.failure = Some(e);
                self.decoder = None;
            }
        }
        let room = self
            .info
            .len
            .saturating_sub(self.decoded)
            .min(self.bytes.len() as u64) as usize;
        let (content, trailer) = self.bytes.split_at(room);
        self.digest.update(content);
        self.spool.write_all(content).map_err(RxError::Spool)?;
        self.trailer.extend_from_slice(trailer);
        self.decoded += room as u64;
        Ok(())
    }

    /// Decode what is left, check the digest, open a sealed file; the
    /// payload's report and its output, not yet in place.
    pub fn finish(mut self) -> Result<Finished> {
        if let Some(dec) = self.decoder.take() {
            match dec.finish() {
                Ok(s) => self.stats = s,
                Err(e) => self.failure = Some(e),
            }
        }
        let mut spool = self
            .spool
            .into_inner()
            .map_err(|e| RxError::Spool(e.into_error()))?;
        spool.rewind().map_err(RxError::Spool)?;
        let sealed = self.info.content == PayloadContent::Age;
        let s = self.stats;
        let k = self.info.bits_per_symbol as f64;
        let mut report = PayloadReport {
            content: chaomask_channel::MessageKind::Payload(self.info).name(),
            bits_per_symbol: self.info.bits_per_symbol,
            depth: self.info.depth,
            bytes: self.info.len,
            symbols: self.msg_len,
            bits_per_sample: 8.0 * self.info.len as f64 / self.msg_len.max(1) as f64,
            verdict: Verdict::Ok,
            why: None,
            codewords: s.codewords,
            symbols_corrected: s.symbols_corrected,
            bytes_corrected: s.bytes_corrected,
            bits_corrected: s.bits_corrected,
            worst_codeword: s.worst_codeword,
            uncoded_symbol_error_rate: s.symbols_corrected as f64 / s.symbols.max(1) as f64,
            uncoded_bit_error_rate: s.bits_corrected as f64 / (s.symbols.max(1) as f64 * k),
            noise_floor: (self.dev2 / self.devn.max(1) as f64).sqrt(),
            sealed,
            authenticated: None,
            plaintext_bytes: None,
            ciphertext: None,
        };
        let digest_ok = self.failure.is_none()
            && self.trailer.len() as u64 == PAYLOAD_DIGEST_LEN
            && self.trailer[..] == self.digest.clone().finish()[..];
        let mut f = Finished::default();
        // A text's integrity check, as scripts of the analog text mode read
        // it: for a payload text, that it decoded whole.
        if self.info.content == PayloadContent::Text {
            f.scores.text_crc_ok = Some(digest_ok);
        }
        let refused = match &self.failure {
            Some(e) => Some((Verdict::Unrepairable, e.to_string())),
            None if !digest_ok => Some((
                Verdict::DigestMismatch,
                "every codeword decoded, but the bytes' SHA-256 is not the one sent: they are not what was sent (a wrong key?)".to_string(),
            )),
            None => None,
        };
        if let Some((verdict, why)) = refused {
            report.verdict = verdict;
            let why = if sealed {
                report.authenticated = Some(false);
                format!("authentication failed: {why}")
            } else {
                why
            };
            f.notes.push(format!("{why}; nothing written"));
            report.why = Some(why);
            f.payload = Some(report);
            return Ok(f);
        }
        if s.bytes_corrected > 0 {
            f.notes.push(format!(
                "the error correction repaired {} bytes ({} bits, {} PAM decisions) over {} codewords, at most {} bytes in one (it repairs 16)",
                s.bytes_corrected,
                s.bits_corrected,
                s.symbols_corrected,
                s.codewords,
                s.worst_codeword
            ));
        }
        // The ciphertext is the age file as it arrived: kept only on success.
        if let Some(path) = &self.opts.keep_ciphertext {
            let mut part = chaomask_channel::atomic::part_file(path, self.force)?;
            io::copy(&mut spool, part.as_file_mut()).map_err(RxError::Spool)?;
            spool.rewind().map_err(RxError::Spool)?;
            f.ciphertext = Some(Output::Part(part));
            report.ciphertext = Some(path.display().to_string());
        }
        let reference = match &self.reference {
            Some(p) => Some(BufReader::new(File::open(p).map_err(|source| {
                RxError::Reference {
                    path: p.clone(),
                    source,
                }
            })?)),
            None => None,
        };
        let part = match &self.output {
            Some(p) if sealed => Some(chaomask_seal::private_part_file(p)?),
            Some(p) => Some(chaomask_channel::atomic::part_file(p, self.force)?),
            None => None,
        };
        let sink: Box<dyn Write> = match &part {
            Some(t) => Box::new(BufWriter::with_capacity(
                1 << 18,
                t.as_file().try_clone().map_err(RxError::Spool)?,
            )),
            None => Box::new(io::sink()),
        };
        let mut out = Compare::new(sink, reference);
        let opened = match (&self.opts.opener, sealed) {
            (Some(opener), true) => Some(chaomask_seal::open(
                opener.key(),
                BufReader::with_capacity(1 << 16, &mut spool),
                &mut out,
            )),
            (None, true) => None,
            (_, false) => {
                io::copy(&mut spool, &mut out).map_err(RxError::Spool)?;
                out.flush().map_err(RxError::Spool)?;
                None
            }
        };
        match opened {
            None => {}
            Some(Ok(n)) => {
                report.authenticated = Some(true);
                report.plaintext_bytes = Some(n);
            }
            Some(Err(e)) => {
                let verdict = match &e {
                    SealError::WrongIdentity
                    | SealError::WrongPassphrase
                    | SealError::NeedsIdentity
                    | SealError::NeedsPassphrase
                    | SealError::ExcessiveWork { .. } => Verdict::WrongKey,
                    SealError::AuthenticationFailed { .. } | SealError::NotAgeFile { .. } => {
                        report.authenticated = Some(false);
                        Verdict::AuthenticationFailed
                    }
                    SealError::Output(_) | SealError::Input(_) => return Err(RxError::Seal(e)),
                    _ => Verdict::AuthenticationFailed,
                };
                report.verdict = verdict;
                let why = match e {
                    SealError::NotAgeFile { why } => {
                        format!("authentication failed: the payload is not an age file ({why})")
                    }
                    e => e.to_string(),
                };
                f.notes.push(format!("{why}; nothing written"));
                report.why = Some(why);
                f.ciphertext = None;
                report.ciphertext = None;
                f.payload = Some(report);
                return Ok(f);
            }
        }
        let (n, cmp) = out.finish().map_err(RxError::Spool)?;
        if let Some(c) = cmp {
            f.scores.bits = Some(c.reference_len.max(n) * 8);
            f.scores.bit_errors = Some(c.bit_errors);
            f.scores.identical_to_reference = Some(c.bit_errors == 0);
            if c.bit_errors == 0 {
                f.notes.push(format!(
                    "the output equals the reference byte for byte ({n} bytes)"
                ));
            }
        }
        if let Some(t) = part {
            f.output = Some(Output::Part(t));
        }
        f.payload = Some(report);
        Ok(f)
    }
}

/// What a comparison with the reference found.
struct Compared {
    reference_len: u64,
    bit_errors: u64,
}

/// A writer that also compares what passes through with a reference.
struct Compare<W: Write> {
    inner: W,
    reference: Option<BufReader<File>>,
    buf: Vec<u8>,
    written: u64,
    bit_errors: u64,
    reference_len: u64,
}

impl<W: Write> Compare<W> {
    fn new(inner: W, reference: Option<BufReader<File>>) -> Self {
        Compare {
            inner,
            reference,
            buf: Vec::new(),
            written: 0,
            bit_errors: 0,
            reference_len: 0,
        }
    }

    fn finish(mut self) -> io::Result<(u64, Option<Compared>)> {
        self.inner.flush()?;
        let Some(mut r) = self.reference.take() else {
            return Ok((self.written, None));
        };
        // Reference bytes beyond the output: each one 8 bits wrong.
        let mut rest = [0u8; 1 << 14];
        loop {
            let n = r.read(&mut rest)?;
            if n == 0 {
                break;
            }
            self.reference_len += n as u64;
            self.bit_errors += 8 * n as u64;
        }
        Ok((
            self.written,
            Some(Compared {
                reference_len: self.reference_len,
                bit_errors: self.bit_errors,
            }),
        ))
    }
}

impl<W: Write> Write for Compare<W> {
    fn write(&mut self, data: &[u8]) -> io::Result<usize> {
        let n = self.inner.write(data)?;
        let data = &data[..n];
        self.written += n as u64;
        if let Some(r) = self.reference.as_mut() {
            self.buf.resize(n, 0);
            let mut got = 0;
            while got < n {
                let k = r.read(&mut self.buf[got..])?;
                if k == 0 {
                    break;
                }
                got += k;
            }
            self.reference_len += got as u64;
            self.bit_errors += data[..got]
                .iter()
                .zip(&self.buf[..got])
                .map(|(a, b)| (a ^ b).count_ones() as u64)
                .sum::<u64>();
            // Output bytes beyond the reference: each one 8 bits wrong.
            self.bit_errors += 8 * (n - got) as u64;
        }
        Ok(n)
    }

    fn flush(&mut self) -> io::Result<()> {
        self.inner.flush()
    }
}
