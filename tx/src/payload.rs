//! The digital payload (issue 13): a file's bytes, a text's bytes or a
//! sealed (age) file, carried as PAM levels under the chaos by
//! `chaomask_core::payload`.
//!
//! - [`prepare`]: what the bytes are and where they are read from. A
//!   file to seal is sealed first, into an anonymous temporary file (the
//!   header must carry the sealed length; memory stays flat however long
//!   the file), and streamed from there.
//! - [`PayloadSource`]: bytes → levels, a superblock at a time.
//! - [`measure_floor`]: the wire's noise floor, measured by running this
//!   very link (master, wire rounding, impairments, the designed
//!   receiver) over a trial of random levels, for `--bits-per-symbol auto`.

use std::fs::File;
use std::io::{self, BufReader, Read, Seek};
use std::path::Path;

use chaomask_channel::{Impairments, PayloadContent, PayloadDigest, WireFormat};
use chaomask_core::Params;
use chaomask_core::link::{
    Coupling, MaskState, MasterMap, Quant, Receiver, SlaveMap, Transmitter, receiver_start,
};
use chaomask_core::payload::{PayloadEncoder, PayloadParams};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{Rng, SeedableRng};

use crate::{Result, TxArgs, TxError};

/// Bytes read from the payload's source at a time.
const READ_CHUNK: usize = 1 << 16;

/// Samples of random levels the floor trial runs after the lead-in.
pub const FLOOR_TRIAL: usize = 1 << 16;

/// Most lead-in samples a floor trial runs (2^20).
pub const FLOOR_MAX_LEAD: u64 = 1 << 20;

/// The receiver seed the floor trial assumes (`chaomask-rx`'s default).
pub const FLOOR_RX_SEED: u64 = 2;

/// Bits per symbol `auto` picks on the sound card, where the floor cannot
/// be simulated (an unknown path's gain, DC and noise).
///
/// Measured through the PulseAudio float32 null-sink loopback
/// (`.ci/audio-loopback.sh`), the README's speech sample sealed, at the
/// default −30 dB, one run each: verdict ok, byte-identical and zero wrong
/// PAM decisions at 5, 6, 7, 8, 9, 10, 12, 13 and 14 bits per symbol,
/// with a noise floor of 6.3e-7 level units at every width (the f32 sink
/// and the gain fit; the half spacing at 14 bits is 6.1e-5, 40 dB above
/// it). The other widths' runs were broken by playback underruns of the
/// loaded machine (tx stopped, or a glitch desynchronised the stream:
/// `unrepairable` with a floor near 1), not by the floor:
///
/// ```text
/// cargo build --release --features audio
/// . .ci/audio-loopback.sh && audio_loopback_up
/// BITS="1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16" scripts/audio-payload-bits.sh
/// ```
///
/// The loopback is bit-exact, a cable is not: a card's −80 dBFS floor caps
/// a −30 dB recovery near 43 dB (README, Audio channel), 4.1e-3 level
/// units, and 5 bits keep the half spacing (1/31) 7.9 of those away
/// (5.6 with 3 dB margin): 5 is the choice, with 9 bits of margin on the
/// loopback; ask for more with `--bits-per-symbol N` on a clean path.
pub const AUDIO_AUTO_BITS: u8 = 5;

/// What a payload carries and where its bytes come from.
pub struct Prepared {
    /// What the payload holds (text, a file, or an age-sealed file).
    pub content: PayloadContent,
    /// Bytes to send (the sealed file's when sealed).
    pub len: u64,
    /// Where those bytes are read from.
    pub reader: Box<dyn Read + Send>,
    /// Bytes of the file before sealing (equal to `len` unsealed).
    pub plain_len: u64,
    /// What the payload was sealed to (an age recipient or passphrase), if
    /// sealed.
    pub sealed_with: Option<&'static str>,
}

/// Open or seal the payload's bytes as the flags ask.
pub fn prepare(args: &TxArgs, text: Option<Vec<u8>>) -> Result<Prepared> {
    if let Some(bytes) = text {
        let plain_len = bytes.len() as u64;
        if args.sealed_input || args.as_bytes {
            return Err(TxError::usage(
                "--sealed-input and --as-bytes take --input FILE, not --text or --text-file",
            ));
        }
        // Sealing asked for text too: the text is sealed, never sent in
        // the clear (it used to go unsealed, silently).
        if let Some((spool, with)) = seal(args, io::Cursor::new(&bytes))? {
            return Prepared::of_file(spool, PayloadContent::Age, plain_len, Some(with))
                .map_err(TxError::Spool);
        }
        return Ok(Prepared {
            content: PayloadContent::Text,
            len: plain_len,
            reader: Box::new(io::Cursor::new(bytes)),
            plain_len,
            sealed_with: None,
        });
    }
    let path = args
        .input
        .as_deref()
        .ok_or_else(|| TxError::usage("a payload needs --input FILE"))?;
    let input_err = |source| TxError::Input {
        path: args
            .input_name
            .clone()
            .unwrap_or_else(|| path.to_path_buf()),
        source,
    };
    let mut file = File::open(path).map_err(input_err)?;
    if !file.metadata().map_err(input_err)?.is_file() {
        // A FIFO or a device: read it once, whole, into an anonymous
        // spool, whose length the header can announce.
        let mut s = spool()?;
        io::copy(&mut file, &mut s).map_err(input_err)?;
        s.rewind().map_err(input_err)?;
        file = s;
    }
    let plain_len = file.metadata().map_err(input_err)?.len();
    let (content, sealed_with, file) = if let Some((spool, with)) = seal(args, &file)? {
        (PayloadContent::Age, Some(with), spool)
    } else if args.sealed_input {
        check_age_file(path, &file)?;
        (PayloadContent::Age, None, file)
    } else {
        (PayloadContent::File, None, file)
    };
    let prepared = Prepared::of_file(file, content, plain_len, sealed_with).map_err(input_err)?;
    if prepared.len == 0 {
        return Err(TxError::usage(format!(
            "--input {} is empty: there is no payload to send",
            path.display()
        )));
    }
    Ok(prepared)
}

impl Prepared {
    /// `file` read from its start, exactly the length it has now (the
    /// length the header announces, even if the file grows).
    fn of_file(
        mut file: File,
        content: PayloadContent,
        plain_len: u64,
        sealed_with: Option<&'static str>,
    ) -> io::Result<Prepared> {
        file.rewind()?;
        let len = file.metadata()?.len();
        Ok(Prepared {
            content,
            len,
            reader: Box::new(BufReader::with_capacity(READ_CHUNK, file).take(len)),
            plain_len,
            sealed_with,
        })
    }
}

/// `input` sealed into an anonymous spool as `--seal` or
/// `--seal-passphrase-file` asks, with how; `None` when neither is given.
fn seal(args: &TxArgs, input: impl Read) -> Result<Option<(File, &'static str)>> {
    if let Some(r) = &args.seal {
        let recipient: chaomask_seal::Recipient = r.parse()?;
        let mut spool = spool()?;
        chaomask_seal::seal_to(&recipient, BufReader::new(input), &mut spool)?;
        return Ok(Some((spool, "an age X25519 recipient")));
    }
    if let Some(pf) = &args.seal_passphrase_file {
        let pass = chaomask_seal::read_passphrase_file(pf)?;
        let mut spool = spool()?;
        chaomask_seal::seal_passphrase(&pass, BufReader::new(input), &mut spool)?;
        return Ok(Some((spool, "an age scrypt passphrase")));
    }
    Ok(None)
}

/// An anonymous temporary file (removed by the OS when closed).
fn spool() -> Result<File> {
    tempfile::tempfile().map_err(TxError::Spool)
}

/// `--sealed-input`: the file must at least start as an age file does.
fn check_age_file(path: &Path, mut file: &File) -> Result<()> {
    let line = chaomask_seal::V1_HEADER_LINE.as_bytes();
    let mut head = [0u8; 64];
    let want = line.len() + 1;
    let mut got = 0;
    while got < want {
        match file.read(&mut head[got..want]) {
            Ok(0) => break,
            Ok(n) => got += n,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(source) => {
                return Err(TxError::Input {
                    path: path.to_path_buf(),
                    source,
                });
            }
        }
    }
    if got < want || &head[..line.len()] != line || head[line.len()] != b'\n' {
        return Err(TxError::usage(format!(
            "--sealed-input: {} is not an age file (it does not start with \"{}\"; armored files are not accepted)",
            path.display(),
            chaomask_seal::V1_HEADER_LINE
        )));
    }
    Ok(())
}

/// Bytes in, levels (in [−1, 1]) out, as the transmitter asks for them.
pub struct PayloadSource {
    reader: Box<dyn Read + Send>,
    encoder: Option<PayloadEncoder>,
    digest: Option<PayloadDigest>,
    buf: Vec<u8>,
    expected: u64,
    read: u64,
}

impl PayloadSource {
    /// A source of `prepared`'s bytes encoded as levels with `params`.
    pub fn new(prepared: Prepared, params: PayloadParams) -> PayloadSource {
        PayloadSource {
            reader: prepared.reader,
            encoder: Some(PayloadEncoder::new(params)),
            digest: Some(PayloadDigest::new()),
            buf: vec![0; READ_CHUNK],
            expected: prepared.len,
            read: 0,
        }
    }

    /// Appends the levels of at least one more superblock to `out`
    /// (nothing once all are out).
    pub fn fill(&mut self, out: &mut Vec<f64>) -> Result<()> {
        let start = out.len();
        while out.len() == start {
            let Some(enc) = self.encoder.as_mut() else {
                return Ok(());
            };
            let n = loop {
                match self.reader.read(&mut self.buf) {
                    Ok(n) => break n,
                    Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                    Err(e) => return Err(TxError::PayloadRead(e)),
                }
            };
            if n == 0 {
                if self.read != self.expected {
                    return Err(TxError::PayloadRead(io::Error::new(
                        io::ErrorKind::UnexpectedEof,
                        format!(
                            "the payload ended after {} of its {} bytes (the input changed while it was sent)",
                            self.read, self.expected
                        ),
                    )));
                }
                // The bytes' SHA-256 closes the payload (see the header).
                let mut enc = self.encoder.take().expect("checked above");
                let digest = self.digest.take().expect("taken once").finish();
                enc.push(&digest, out);
                enc.finish(out);
                return Ok(());
            }
            self.read += n as u64;
            if let Some(d) = self.digest.as_mut() {
                d.update(&self.buf[..n]);
            }
            enc.push(&self.buf[..n], out);
        }
        Ok(())
    }
}

/// The link a floor trial runs.
pub struct Trial<'a> {
    /// The model's parameters.
    pub params: Params,
    /// Oscillator time units per sample.
    pub dt: f64,
    /// The master's start state `[x1, x2, x3]`.
    pub x0: [f64; 3],
    /// The state that carries the levels.
    pub mask: MaskState,
    /// The receiver coupling.
    pub coupling: Coupling,
    /// Samples of pure chaos before the levels.
    pub lead_in: u64,
    /// Level full scale on the masked state (the payload's `msg_gain`).
    pub gain: f64,
    /// The wire format the samples cross.
    pub wire: &'a WireFormat,
    /// The channel impairments, if any (none: a clean link).
    pub impairments: Option<Impairments>,
    /// Seed of the trial's random levels.
    pub seed: u64,
}

/// The noise floor of this link: the receiver's recovered level minus
/// the sent one, in level units (full scale ±1), over [`FLOOR_TRIAL`]
/// samples of uniformly random levels after the lead-in.
pub fn measure_floor(mut t: Trial<'_>) -> Floor {
    let mut tx = Transmitter {
        master: MasterMap::new(t.params, t.dt, Quant::None, t.x0),
        mask: t.mask,
    };
    let mut rx = Receiver {
        slave: SlaveMap::with_coupling(
            t.params,
            t.coupling,
            t.dt,
            Quant::None,
            receiver_start(FLOOR_RX_SEED),
        ),
        mask: t.mask,
    };
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(t.seed);
    // Uniform in [-1, 1): 53 random bits.
    let mut level = move || (rng.next_u64() >> 11) as f64 * (2.0 / (1u64 << 53) as f64) - 1.0;
    const BLOCK: usize = 4096;
    // The receiver locks well inside the lead-in (it is sized for several
    // decades of decay); a lead-in set by hand to an hour is not run.
    let lead = t.lead_in.min(FLOOR_MAX_LEAD) as usize;
    let total = lead + FLOOR_TRIAL;
    let (mut msg, mut sent) = (Vec::with_capacity(BLOCK), Vec::with_capacity(BLOCK));
    let mut pairs = vec![[0.0; 2]; BLOCK];
    let (mut out, mut e2) = (vec![0.0; BLOCK], vec![0.0; BLOCK]);
    let mut at = 0usize;
    let mut dev = Vec::with_capacity(FLOOR_TRIAL);
    while at < total {
        let k = BLOCK.min(total - at);
        msg.clear();
        sent.clear();
        for i in at..at + k {
            let level = if i < lead { 0.0 } else { level() };
            sent.push(level);
            msg.push(level * t.gain);
        }
        tx.process_into(&msg, &mut pairs[..k]);
        for p in &mut pairs[..k] {
            *p = t.wire.round_pair(*p);
        }
        if let Some(imp) = t.impairments.as_mut() {
            imp.process(&mut pairs[..k]);
        }
        rx.process_into(&pairs[..k], &mut out[..k], &mut e2[..k]);
        for i in 0..k {
            if at + i >= lead {
                let d = out[i] / t.gain - sent[i];
                dev.push(if d.is_finite() {
                    d.abs()
                } else {
                    f64::INFINITY
                });
            }
        }
        at += k;
    }
    dev.sort_by(f64::total_cmp);
    Floor { dev }
}

/// What a floor trial saw: every recovered level's distance from the one
/// sent (level units, full scale ±1), sorted.
pub struct Floor {
    dev: Vec<f64>,
}

impl Floor {
    /// The RMS distance (what a Gaussian model would call the noise std).
    pub fn rms(&self) -> f64 {
        let s: f64 = self.dev.iter().map(|d| d * d).sum();
        (s / self.dev.len().max(1) as f64).sqrt()
    }

    /// The largest distance.
    pub fn max(&self) -> f64 {
        self.dev.last().copied().unwrap_or(0.0)
    }

    /// The trial's symbol error rate at `bits` per symbol with the noise
    /// `margin` times larger: the fraction of samples whose distance
    /// times `margin` reaches half the level spacing. The recovery error
    /// is not Gaussian (bursts where x1 crosses a switching plane, tails
    /// far heavier than the RMS implies), so the rate is counted, not
    /// modelled; a count of zero is reported as the rule-of-three bound
    /// `3 / n` (95 % confidence).
    pub fn symbol_error_rate(&self, bits: u8, margin: f64) -> f64 {
        let half = 1.0 / ((1u64 << bits) - 1) as f64;
        let limit = half / margin;
        let first_bad = self.dev.partition_point(|&d| d < limit);
        let bad = self.dev.len() - first_bad;
        let n = self.dev.len().max(1) as f64;
        (bad as f64 / n).max(3.0 / n)
    }
}
