//! Sans-IO framing of a stream on an analog stereo path (a sound card and
//! a cable, or an audio server's loopback). No cpal here: this module is
//! compiled and tested in every build; `transport::audio` (feature
//! `audio`) only moves its samples to and from a device.
//!
//! A sound card carries two channels of samples in `[-1, 1]` and nothing
//! else: no frames, no start marker, and whatever gain, DC offset and
//! latency the path has. So a transmission is laid out in the signal itself
//! (all lengths in samples at the device rate `fs`; `chip = fs / 12000`):
//!
//! ```text
//! silence   0.3 s of zeros (the output stream settles)
//! preamble  PRE_CHIPS chips of a length-1023 m-sequence, ±PRE_LEVEL, both channels
//! guard     64 chips of zeros
//! header    HEADER_BYTES · 8 bits, BIT_CHIPS chips each (the m-sequence, ±), both channels
//! guard     64 chips of zeros
//! payload   lead_in + message_len pairs: left = sync / sync_scale,
//!           right = (masked − masked_center) / masked_scale
//! tail      0.3 s of zeros (covers the write-to-read latency)
//! ```
//!
//! The receiver finds the preamble by normalised cross-correlation
//! (insensitive to gain, DC and polarity), estimates each channel's gain and
//! DC from it by least squares, reads the header (the stream's [`Header`]
//! frame, which holds no key material, and the [`AnalogScale`], with a
//! CRC), then undoes gain, DC and scale on every payload sample. The
//! payload is centred on zero, so an AC-coupled input only loses the
//! chaos's slowest wander, not a large DC step.
//!
//! [`LevelMeter`] measures peak and RMS per channel in 0.1 s blocks; the
//! decoder refuses input that clips ([`ChannelError::InputClipping`]) or
//! that goes silent mid-stream ([`ChannelError::InputSilent`]).

use std::collections::VecDeque;
use std::time::Duration;

use bytes::BytesMut;

use crate::error::ChannelError;
use crate::frame::{Crc, Data, End, Frame, Header, SampleKind};

/// Chips in the preamble (one period of the m-sequence).
pub const PRE_CHIPS: usize = 1023;
/// Amplitude of the preamble and header chips.
pub const PRE_LEVEL: f64 = 0.5;
/// Chips per header bit.
pub const BIT_CHIPS: usize = 8;
/// Size of the in-band header block (bytes, fixed).
pub const HEADER_BYTES: usize = 160;
/// Chips of silence after the preamble and after the header.
pub const GUARD_CHIPS: usize = 64;
/// Seconds of silence before the preamble and after the payload.
pub const SILENCE_S: f64 = 0.3;
/// A sample at or above this magnitude counts as clipped.
pub const CLIP_LEVEL: f32 = 0.999;
/// Normalised correlation above which the preamble counts as found.
pub const DETECT_RHO: f64 = 0.6;
/// Payload pairs per Data frame yielded by the decoder.
pub const DECODE_FRAME_PAIRS: usize = 4096;
/// Peak below which a payload window counts as silent (−100 dBFS).
pub const SILENT_PEAK: f64 = 1e-5;

const MAGIC: [u8; 4] = *b"CMA1";

/// How the two signals are mapped into the `[-1, 1]` of a sound card.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AnalogScale {
    /// Left = sync / sync_scale.
    pub sync_scale: f64,
    /// Right = (masked − masked_center) / masked_scale.
    pub masked_center: f64,
    pub masked_scale: f64,
}

impl AnalogScale {
    /// Checks the scales are usable (finite, positive).
    pub fn validate(&self) -> Result<(), ChannelError> {
        let ok = self.sync_scale.is_finite()
            && self.sync_scale > 0.0
            && self.masked_scale.is_finite()
            && self.masked_scale > 0.0
            && self.masked_center.is_finite();
        if ok {
            Ok(())
        } else {
            Err(ChannelError::BadAnalogHeader {
                why: format!("unusable signal scale {self:?} (scales must be finite and > 0)"),
            })
        }
    }

    /// Device samples for one `[sync, masked]` pair.
    #[inline]
    pub fn to_analog(&self, p: [f64; 2]) -> [f64; 2] {
        [
            p[0] / self.sync_scale,
            (p[1] - self.masked_center) / self.masked_scale,
        ]
    }

    /// The `[sync, masked]` pair a (gain- and DC-corrected) device pair stands for.
    #[inline]
    pub fn from_analog(&self, a: [f64; 2]) -> [f64; 2] {
        [
            a[0] * self.sync_scale,
            a[1] * self.masked_scale + self.masked_center,
        ]
    }
}

/// Samples per chip at `fs`.
pub fn chip_len(fs: u32) -> usize {
    (fs as usize / 12_000).max(1)
}

/// The ±1 chips of the length-1023 m-sequence (x^10 + x^7 + 1, seed all ones).
pub fn m_sequence() -> Vec<f64> {
    let mut reg: u16 = 0x3ff;
    (0..PRE_CHIPS)
        .map(|_| {
            let out = reg & 1;
            let fb = (reg ^ (reg >> 3)) & 1;
            reg = (reg >> 1) | (fb << 9);
            if out == 1 { 1.0 } else { -1.0 }
        })
        .collect()
}

/// Where each part of a transmission lies, relative to the preamble's first sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layout {
    pub chip: usize,
    pub silence: usize,
    pub preamble: usize,
    pub header_at: usize,
    pub header_len: usize,
    pub payload_at: usize,
}

impl Layout {
    pub fn new(fs: u32) -> Layout {
        let chip = chip_len(fs);
        let preamble = PRE_CHIPS * chip;
        let header_at = preamble + GUARD_CHIPS * chip;
        let header_len = HEADER_BYTES * 8 * BIT_CHIPS * chip;
        Layout {
            chip,
            silence: (SILENCE_S * fs as f64).round() as usize,
            preamble,
            header_at,
            header_len,
            payload_at: header_at + header_len + GUARD_CHIPS * chip,
        }
    }
}

/// The header block: magic, body length, body (the Header frame and the
/// scale), CRC32 of everything before it, zero padding to [`HEADER_BYTES`].
pub fn encode_header(h: &Header, scale: &AnalogScale) -> Result<Vec<u8>, ChannelError> {
    let frame = Frame::Header(h.clone());
    frame.validate()?;
    scale.validate()?;
    let mut body = BytesMut::new();
    frame.encode(&mut body);
    for v in [scale.sync_scale, scale.masked_center, scale.masked_scale] {
        body.extend_from_slice(&v.to_le_bytes());
    }
    let mut out = Vec::with_capacity(HEADER_BYTES);
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&(body.len() as u16).to_le_bytes());
    out.extend_from_slice(&body);
    let crc = crc32fast::hash(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    if out.len() > HEADER_BYTES {
        return Err(ChannelError::BadAnalogHeader {
            why: format!("header block of {} bytes exceeds {HEADER_BYTES}", out.len()),
        });
    }
    out.resize(HEADER_BYTES, 0);
    Ok(out)
}

/// Inverse of [`encode_header`].
pub fn decode_header(b: &[u8]) -> Result<(Header, AnalogScale), ChannelError> {
    let bad = |why: String| ChannelError::BadAnalogHeader { why };
    if b.len() < 6 || b[..4] != MAGIC {
        return Err(bad(format!(
            "no chaomask header after the preamble (got {:02x?})",
            &b[..b.len().min(4)]
        )));
    }
    let len = u16::from_le_bytes([b[4], b[5]]) as usize;
    if 6 + len + 4 > b.len() || len < 24 {
        return Err(bad(format!("header body length {len} is out of range")));
    }
    let crc = u32::from_le_bytes(b[6 + len..10 + len].try_into().expect("4 bytes"));
    if crc32fast::hash(&b[..6 + len]) != crc {
        return Err(bad(
            "header CRC mismatch: the path is too noisy or distorted for the header bits".into(),
        ));
    }
    let body = &b[6..6 + len];
    let (fb, sb) = body.split_at(len - 24);
    let mut bytes = BytesMut::from(fb);
    let h = match Frame::decode(&mut bytes) {
        Ok(Some(Frame::Header(h))) if bytes.is_empty() => h,
        Ok(_) => return Err(bad("header body is not exactly one Header frame".into())),
        Err(e) => return Err(bad(e.to_string())),
    };
    let f = |i: usize| f64::from_le_bytes(sb[8 * i..8 * i + 8].try_into().expect("8 bytes"));
    let scale = AnalogScale {
        sync_scale: f(0),
        masked_center: f(1),
        masked_scale: f(2),
    };
    scale.validate()?;
    Ok((h, scale))
}

/// Peak and RMS of both channels over one block (linear, full scale 1).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Levels {
    pub peak: [f64; 2],
    pub rms: [f64; 2],
    /// Samples at or above [`CLIP_LEVEL`] in the block.
    pub clipped: u64,
}

impl Levels {
    /// Decibels relative to full scale (−inf for 0 is shown as −200).
    pub fn dbfs(v: f64) -> f64 {
        if v > 0.0 { 20.0 * v.log10() } else { -200.0 }
    }

    /// One-line meter, e.g. `L  -3.1 dBFS pk  -9.8 rms | R ...`.
    pub fn meter_line(&self) -> String {
        let bar = |pk: f64| {
            let n = ((Self::dbfs(pk) + 60.0) / 3.0).clamp(0.0, 20.0) as usize;
            format!("{:<20}", "#".repeat(n))
        };
        format!(
            "L {:6.1} dBFS pk {:6.1} rms [{}] | R {:6.1} dBFS pk {:6.1} rms [{}]{}",
            Self::dbfs(self.peak[0]),
            Self::dbfs(self.rms[0]),
            bar(self.peak[0]),
            Self::dbfs(self.peak[1]),
            Self::dbfs(self.rms[1]),
            bar(self.peak[1]),
            if self.clipped > 0 { "  CLIP" } else { "" }
        )
    }
}

/// Peak/RMS per channel over blocks of `block` frames.
#[derive(Debug, Clone)]
pub struct LevelMeter {
    block: usize,
    n: usize,
    peak: [f64; 2],
    sum2: [f64; 2],
    clipped: u64,
}

impl LevelMeter {
    /// Blocks of 0.1 s at `fs`.
    pub fn new(fs: u32) -> LevelMeter {
        LevelMeter {
            block: (fs as usize / 10).max(1),
            n: 0,
            peak: [0.0; 2],
            sum2: [0.0; 2],
            clipped: 0,
        }
    }

    /// Feed interleaved stereo; calls `done` for every completed block.
    pub fn push(&mut self, interleaved: &[f32], mut done: impl FnMut(Levels)) {
        for fr in interleaved.chunks_exact(2) {
            for (c, &x) in fr.iter().enumerate() {
                let v = x.abs() as f64;
                self.peak[c] = self.peak[c].max(v);
                self.sum2[c] += v * v;
                if x.abs() >= CLIP_LEVEL {
                    self.clipped += 1;
                }
            }
            self.n += 1;
            if self.n == self.block {
                let nf = self.n as f64;
                done(Levels {
                    peak: self.peak,
                    rms: self.sum2.map(|s| (s / nf).sqrt()),
                    clipped: self.clipped,
                });
                *self = LevelMeter::new_block(self.block);
            }
        }
    }

    fn new_block(block: usize) -> LevelMeter {
        LevelMeter {
            block,
            n: 0,
            peak: [0.0; 2],
            sum2: [0.0; 2],
            clipped: 0,
        }
    }
}

/// Builds the device samples of a transmission (interleaved stereo f32).
#[derive(Debug, Clone)]
pub struct AnalogEncoder {
    fs: u32,
    layout: Layout,
    scale: Option<AnalogScale>,
    /// Payload samples that had to be clamped into [-1, 1].
    pub clipped: u64,
    /// Largest |device sample| of the payload.
    pub peak: f64,
}

impl AnalogEncoder {
    pub fn new(fs: u32) -> AnalogEncoder {
        AnalogEncoder {
            fs,
            layout: Layout::new(fs),
            scale: None,
            clipped: 0,
            peak: 0.0,
        }
    }

    pub fn layout(&self) -> Layout {
        self.layout
    }

    /// Silence, preamble, header and guards, appended to `out`. The
    /// header's rate must be the device rate.
    pub fn prelude(
        &mut self,
        h: &Header,
        scale: &AnalogScale,
        out: &mut Vec<f32>,
    ) -> Result<(), ChannelError> {
        if h.sample_rate != self.fs {
            return Err(ChannelError::BadAnalogHeader {
                why: format!(
                    "the stream runs at {} Hz but the device at {} Hz; run the simulation at the device rate",
                    h.sample_rate, self.fs
                ),
            });
        }
        let block = encode_header(h, scale)?;
        self.scale = Some(*scale);
        let l = self.layout;
        let seq = m_sequence();
        let zeros = |out: &mut Vec<f32>, n: usize| out.extend(std::iter::repeat_n(0.0f32, 2 * n));
        zeros(out, l.silence);
        for c in &seq {
            for _ in 0..l.chip {
                let v = (PRE_LEVEL * c) as f32;
                out.extend_from_slice(&[v, v]);
            }
        }
        zeros(out, GUARD_CHIPS * l.chip);
        for (i, bit) in bits(&block).enumerate() {
            let sign = if bit { 1.0 } else { -1.0 };
            for j in 0..BIT_CHIPS {
                let v = (PRE_LEVEL * sign * seq[(i * BIT_CHIPS + j) % PRE_CHIPS]) as f32;
                for _ in 0..l.chip {
                    out.extend_from_slice(&[v, v]);
                }
            }
        }
        zeros(out, GUARD_CHIPS * l.chip);
        Ok(())
    }

    /// Scaled payload pairs appended to `out`, clamped into [-1, 1].
    pub fn payload(&mut self, pairs: &[[f64; 2]], out: &mut Vec<f32>) -> Result<(), ChannelError> {
        let Some(scale) = self.scale else {
            return Err(ChannelError::OutOfOrder {
                what: "payload before the audio prelude (Header frame)".into(),
            });
        };
        for p in pairs {
            for v in scale.to_analog(*p) {
                let a = v.abs();
                self.peak = self.peak.max(a);
                if a > 1.0 {
                    self.clipped += 1;
                }
                out.push(v.clamp(-1.0, 1.0) as f32);
            }
        }
        Ok(())
    }

    /// The trailing silence.
    pub fn tail(&self, out: &mut Vec<f32>) {
        out.extend(std::iter::repeat_n(0.0f32, 2 * self.layout.silence));
    }
}

fn bits(bytes: &[u8]) -> impl Iterator<Item = bool> + '_ {
    bytes
        .iter()
        .flat_map(|b| (0..8).map(move |i| (b >> (7 - i)) & 1 == 1))
}

/// Gain and DC of one channel: received = gain · sent + dc.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChannelFit {
    pub gain: f64,
    pub dc: f64,
    /// Normalised correlation of the received preamble with the sent one.
    pub rho: f64,
}

enum State {
    Search,
    /// Preamble at absolute sample `at`; waiting for the header.
    Found {
        at: u64,
        rho: f64,
    },
    Payload {
        next: u64,
        end: u64,
        seq: u64,
        emitted: u64,
    },
    Done,
}

/// What the decoder found, for reports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lock {
    /// Absolute capture sample where the preamble starts.
    pub preamble_at: u64,
    pub fits: [ChannelFit; 2],
}

/// Finds a transmission in captured device samples and turns it back into
/// frames: a Header, Data frames of gain/DC/scale-corrected pairs, an End
/// whose CRC covers exactly the pairs yielded.
pub struct AnalogDecoder {
    fs: u32,
    layout: Layout,
    seq: Vec<f64>,
    /// Captured channels, from absolute sample `base`.
    l: Vec<f64>,
    r: Vec<f64>,
    base: u64,
    /// Next absolute offset to test for the preamble.
    search_at: u64,
    best: Option<(u64, f64)>,
    state: State,
    header: Option<(Header, AnalogScale)>,
    lock: Option<Lock>,
    frames: VecDeque<Frame>,
    crc: Crc,
    /// Largest |sample| seen while searching.
    search_peak: f64,
    captured: u64,
    window_peak: f64,
    window_n: usize,
}

impl AnalogDecoder {
    pub fn new(fs: u32) -> AnalogDecoder {
        AnalogDecoder {
            fs,
            layout: Layout::new(fs),
            seq: m_sequence(),
            l: Vec::new(),
            r: Vec::new(),
            base: 0,
            search_at: 0,
            best: None,
            state: State::Search,
            header: None,
            lock: None,
            frames: VecDeque::new(),
            crc: Crc::new(),
            search_peak: 0.0,
            captured: 0,
            window_peak: 0.0,
            window_n: 0,
        }
    }

    /// The header and scale, once read.
    pub fn header(&self) -> Option<&(Header, AnalogScale)> {
        self.header.as_ref()
    }

    /// Where the preamble was found and the fitted gains.
    pub fn lock(&self) -> Option<Lock> {
        self.lock
    }

    /// Largest |sample| seen before the preamble was found.
    pub fn search_peak(&self) -> f64 {
        self.search_peak
    }

    /// Samples captured so far (per channel).
    pub fn captured(&self) -> u64 {
        self.captured
    }

    /// Whether the preamble has been found.
    pub fn found(&self) -> bool {
        !matches!(self.state, State::Search)
    }

    pub fn is_done(&self) -> bool {
        matches!(self.state, State::Done)
    }

    /// The error to report when no preamble turned up within `after`.
    pub fn not_found(&self, after: Duration) -> ChannelError {
        let peak_dbfs = Levels::dbfs(self.search_peak);
        if self.search_peak < 1e-3 {
            ChannelError::InputSilent {
                after,
                peak_dbfs,
                during: "waiting for the transmitter's preamble",
            }
        } else {
            ChannelError::NoPreamble { after, peak_dbfs }
        }
    }

    /// Next decoded frame, if any.
    pub fn next_frame(&mut self) -> Option<Frame> {
        self.frames.pop_front()
    }

    /// Feed captured interleaved stereo samples.
    pub fn push(&mut self, interleaved: &[f32]) -> Result<(), ChannelError> {
        let searching = matches!(self.state, State::Search);
        for fr in interleaved.chunks_exact(2) {
            if searching {
                self.search_peak = self.search_peak.max(fr[0].abs().max(fr[1].abs()) as f64);
            }
            self.l.push(fr[0] as f64);
            self.r.push(fr[1] as f64);
        }
        self.captured += (interleaved.len() / 2) as u64;
        loop {
            let progressed = match self.state {
                State::Search => self.search()?,
                State::Found { at, rho } => self.read_header(at, rho)?,
                State::Payload { .. } => self.payload()?,
                State::Done => {
                    self.l.clear();
                    self.r.clear();
                    false
                }
            };
            if !progressed {
                break;
            }
        }
        Ok(())
    }

    fn end(&self) -> u64 {
        self.base + self.l.len() as u64
    }

    fn idx(&self, abs: u64) -> usize {
        (abs - self.base) as usize
    }

    /// Drop samples before `abs`.
    fn trim(&mut self, abs: u64) {
        if abs <= self.base {
            return;
        }
        let k = self.idx(abs).min(self.l.len());
        self.l.drain(..k);
        self.r.drain(..k);
        self.base += k as u64;
    }

    /// Normalised correlation of the preamble with channel `ch` at `abs`.
    fn rho(&self, ch: &[f64], i: usize) -> f64 {
        let chip = self.layout.chip;
        let n = self.layout.preamble;
        let w = &ch[i..i + n];
        let (mut s1, mut s2, mut c) = (0.0, 0.0, 0.0);
        for (j, &cj) in self.seq.iter().enumerate() {
            let mut b = 0.0;
            for &v in &w[j * chip..(j + 1) * chip] {
                b += v;
                s2 += v * v;
            }
            s1 += b;
            c += cj * b;
        }
        // Template mean and energy (the m-sequence has one more +1 than -1).
        let nf = n as f64;
        let pm = chip as f64 / nf;
        let var_p = nf - nf * pm * pm;
        let var_w = s2 - s1 * s1 / nf;
        if var_w <= 1e-20 {
            return 0.0;
        }
        (c - pm * s1) / (var_p * var_w).sqrt()
    }

    fn search(&mut self) -> Result<bool, ChannelError> {
        let n = self.layout.preamble;
        let chip = self.layout.chip;
        let refine = 2 * chip as u64;
        if self.search_at + n as u64 > self.end() {
            return Ok(false);
        }
        // Box sums over one chip and prefix sums of x and x^2 over the
        // buffer: each offset then costs one pass over the chips.
        let x = &self.l;
        let mut p1 = Vec::with_capacity(x.len() + 1);
        let mut p2 = Vec::with_capacity(x.len() + 1);
        let (mut a1, mut a2) = (0.0, 0.0);
        p1.push(0.0);
        p2.push(0.0);
        for &v in x {
            a1 += v;
            a2 += v * v;
            p1.push(a1);
            p2.push(a2);
        }
        let nf = n as f64;
        let pm = chip as f64 / nf;
        let var_p = nf - nf * pm * pm;
        let mut best = self.best;
        while self.search_at + n as u64 <= self.end() {
            let at = self.search_at;
            let i = self.idx(at);
            let s1 = p1[i + n] - p1[i];
            let var_w = (p2[i + n] - p2[i]) - s1 * s1 / nf;
            // Silence (or nearly): nothing to correlate.
            if var_w > 1e-12 * nf {
                let mut c = 0.0;
                for (j, &cj) in self.seq.iter().enumerate() {
                    let k = i + j * chip;
                    c += cj * (p1[k + chip] - p1[k]);
                }
                let rho = (c - pm * s1) / (var_p * var_w).sqrt();
                if rho.abs() >= DETECT_RHO
                    && best.is_none_or(|(_, b): (u64, f64)| rho.abs() > b.abs())
                {
                    best = Some((at, rho));
                }
            }
            self.search_at += 1;
            if let Some((b_at, b_rho)) = best
                && self.search_at > b_at + refine
            {
                self.best = None;
                self.state = State::Found {
                    at: b_at,
                    rho: b_rho,
                };
                return Ok(true);
            }
        }
        self.best = best;
        if best.is_none() {
            // Keep what a preamble starting at `search_at` needs.
            self.trim(self.search_at);
        }
        Ok(false)
    }

    fn fit(&self, ch: &[f64], i: usize, rho: f64) -> ChannelFit {
        let chip = self.layout.chip;
        let (mut sp, mut sr, mut spp, mut spr) = (0.0, 0.0, 0.0, 0.0);
        let n = self.layout.preamble;
        for m in 0..n {
            let p = PRE_LEVEL * self.seq[m / chip];
            let r = ch[i + m];
            sp += p;
            sr += r;
            spp += p * p;
            spr += p * r;
        }
        let nf = n as f64;
        let gain = (spr - sp * sr / nf) / (spp - sp * sp / nf);
        let dc = (sr - gain * sp) / nf;
        ChannelFit { gain, dc, rho }
    }

    fn read_header(&mut self, at: u64, rho: f64) -> Result<bool, ChannelError> {
        let l = self.layout;
        let need = at + (l.header_at + l.header_len) as u64;
        if self.end() < need {
            return Ok(false);
        }
        let i = self.idx(at);
        for (name, ch) in [("left", &self.l), ("right", &self.r)] {
            let clipped = ch[i..i + l.header_at + l.header_len]
                .iter()
                .filter(|v| v.abs() >= CLIP_LEVEL as f64)
                .count();
            if clipped > 0 {
                return Err(ChannelError::InputClipping {
                    channel: name,
                    count: clipped as u64,
                    during: "the preamble and header",
                });
            }
        }
        let fl = self.fit(&self.l, i, rho);
        let rho_r = self.rho(&self.r, i);
        if rho_r.abs() < DETECT_RHO {
            return Err(ChannelError::BadAnalogHeader {
                why: format!(
                    "the preamble is on the left channel but not on the right (correlation {rho_r:.2}): is the path stereo?"
                ),
            });
        }
        let fr = self.fit(&self.r, i, rho_r);
        let mut bytes = vec![0u8; HEADER_BYTES];
        let h0 = i + l.header_at;
        let per_bit = BIT_CHIPS * l.chip;
        for (b, byte) in bytes.iter_mut().enumerate() {
            for k in 0..8 {
                let bit = b * 8 + k;
                let mut acc = 0.0;
                for j in 0..BIT_CHIPS {
                    let c = self.seq[(bit * BIT_CHIPS + j) % PRE_CHIPS];
                    for s in 0..l.chip {
                        let at = h0 + bit * per_bit + j * l.chip + s;
                        acc +=
                            c * ((self.l[at] - fl.dc) / fl.gain + (self.r[at] - fr.dc) / fr.gain);
                    }
                }
                if acc > 0.0 {
                    *byte |= 1 << (7 - k);
                }
            }
        }
        let (h, scale) = decode_header(&bytes)?;
        if h.sample_rate != self.fs {
            return Err(ChannelError::BadAnalogHeader {
                why: format!(
                    "the transmitter ran at {} Hz but this capture is at {} Hz: pass --rate {} to the receiver",
                    h.sample_rate, self.fs, h.sample_rate
                ),
            });
        }
        let total = h.lead_in + h.message_len.unwrap_or(0);
        let start = at + l.payload_at as u64;
        self.lock = Some(Lock {
            preamble_at: at,
            fits: [fl, fr],
        });
        self.frames.push_back(Frame::Header(h.clone()));
        self.header = Some((h, scale));
        self.state = State::Payload {
            next: start,
            end: start + total,
            seq: 0,
            emitted: 0,
        };
        Ok(true)
    }

    fn payload(&mut self) -> Result<bool, ChannelError> {
        let State::Payload {
            next,
            end,
            seq,
            emitted,
        } = self.state
        else {
            unreachable!("payload state");
        };
        if next == end {
            self.frames.push_back(Frame::End(End {
                total_samples: emitted,
                total_frames: seq,
                crc32: self.crc.value(),
            }));
            self.state = State::Done;
            return Ok(true);
        }
        if self.end() <= next {
            self.trim(next);
            return Ok(false);
        }
        let k = ((self.end() - next).min(end - next) as usize).min(DECODE_FRAME_PAIRS);
        let lock = self.lock.expect("locked");
        let scale = self.header.as_ref().expect("header").1;
        let [fl, fr] = lock.fits;
        let i = self.idx(next);
        let silent_window = (self.fs as usize / 4).max(1);
        let mut pairs = Vec::with_capacity(k);
        for j in i..i + k {
            let (a, b) = (self.l[j], self.r[j]);
            for (v, name) in [(a, "left"), (b, "right")] {
                if v.abs() >= CLIP_LEVEL as f64 {
                    return Err(ChannelError::InputClipping {
                        channel: name,
                        count: 1,
                        during: "the payload",
                    });
                }
            }
            self.window_peak = self.window_peak.max(a.abs().max(b.abs()));
            self.window_n += 1;
            if self.window_n == silent_window {
                if self.window_peak < SILENT_PEAK {
                    return Err(ChannelError::InputSilent {
                        after: Duration::from_secs_f64(
                            (emitted + (j - i) as u64) as f64 / self.fs as f64,
                        ),
                        peak_dbfs: Levels::dbfs(self.window_peak),
                        during: "the payload (the transmitter stopped or the cable came out)",
                    });
                }
                self.window_peak = 0.0;
                self.window_n = 0;
            }
            pairs.push(scale.from_analog([(a - fl.dc) / fl.gain, (b - fr.dc) / fr.gain]));
        }
        self.crc.update(SampleKind::F64, &pairs);
        self.frames.push_back(Frame::Data(Data {
            seq,
            first_sample: emitted,
            format: SampleKind::F64,
            pairs,
        }));
        self.state = State::Payload {
            next: next + k as u64,
            end,
            seq: seq + 1,
            emitted: emitted + k as u64,
        };
        self.trim(next + k as u64);
        Ok(true)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::{MessageKind, WireFormat};

    fn header() -> Header {
        Header {
            sample_rate: 48_000,
            kind: MessageKind::Text,
            masked_state: 3,
            lead_in: 123_456,
            message_len: Some(9_999),
            dt: 0.0032,
            msg_gain: 0.0123,
            wire: WireFormat::F32,
            orig_sample_rate: 0,
            orig_bits: 0,
            orig_float: false,
            symbol_len: 64,
            text_amplitude: 0.0123,
            orig_len: 17,
            design: crate::frame::LinkDesign::Injection { sigma: 2.0 },
        }
    }

    const SCALE: AnalogScale = AnalogScale {
        sync_scale: 6.0,
        masked_center: 2.5,
        masked_scale: 5.25,
    };

    #[test]
    fn header_block_round_trips_and_rejects_a_flipped_bit() {
        let b = encode_header(&header(), &SCALE).unwrap();
        assert_eq!(b.len(), HEADER_BYTES);
        assert_eq!(decode_header(&b).unwrap(), (header(), SCALE));
        for bit in [0, 40, 300, 8 * 100] {
            let mut c = b.clone();
            c[bit / 8] ^= 1 << (bit % 8);
            assert!(decode_header(&c).is_err(), "bit {bit}");
        }
    }

    #[test]
    fn m_sequence_is_balanced_and_has_a_flat_autocorrelation() {
        let s = m_sequence();
        assert_eq!(s.iter().filter(|&&v| v > 0.0).count(), 512);
        for lag in 1..PRE_CHIPS {
            let c: f64 = (0..PRE_CHIPS)
                .map(|i| s[i] * s[(i + lag) % PRE_CHIPS])
                .sum();
            assert_eq!(c, -1.0, "lag {lag}");
        }
    }

    #[test]
    fn scale_maps_into_the_unit_interval_and_back() {
        let p = [-4.0, 6.0];
        let a = SCALE.to_analog(p);
        assert!(a.iter().all(|v| v.abs() <= 1.0));
        let q = SCALE.from_analog(a);
        assert!((q[0] - p[0]).abs() < 1e-12 && (q[1] - p[1]).abs() < 1e-12);
    }

    #[test]
    fn the_encoder_refuses_a_rate_other_than_the_device_rate() {
        let mut e = AnalogEncoder::new(44_100);
        let err = e.prelude(&header(), &SCALE, &mut Vec::new()).unwrap_err();
        assert!(err.to_string().contains("48000 Hz"), "{err}");
    }
}
