//! [`AnalogDecoder`]: finds the preamble in captured samples, fits each
//! channel's gain and DC ([`ChannelFit`], [`Lock`]), reads the header and
//! turns the payload back into frames, refusing clipped or silent input.

use std::collections::VecDeque;
use std::time::Duration;

use super::{
    AnalogScale, BIT_CHIPS, CLIP_LEVEL, DECODE_FRAME_PAIRS, DETECT_RHO, HEADER_BYTES, Layout,
    Levels, PRE_CHIPS, PRE_LEVEL, SILENT_PEAK, decode_header, m_sequence,
};
use crate::error::ChannelError;
use crate::frame::{Crc, Data, End, Frame, Header, SampleKind};

/// Gain and DC of one channel: received = gain · sent + dc.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChannelFit {
    /// Received amplitude per sent amplitude.
    pub gain: f64,
    /// Received offset, in device full-scale units.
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
    /// The fits of the two channels: sync (left), masked (right).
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
    /// A decoder for a capture at `fs` Hz, searching for the preamble.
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

    /// Whether the End frame has been produced.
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
        self.crc = Crc::with_header(&h);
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
