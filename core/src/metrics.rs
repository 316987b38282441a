//! Recovery metrics: SNR, segmental SNR, correlation, bit errors.

/// `10 log10(sum ref^2 / sum (ref - rec)^2)` over the common length.
/// `+inf` for an exact recovery, `NaN` for empty or silent references.
pub fn snr_db(reference: &[f64], recovered: &[f64]) -> f64 {
    StreamMetrics::of(reference, recovered).snr_db()
}

/// Frames used by [`seg_snr_db`].
pub const SEG_FRAME: usize = 256;
/// Per-frame SNRs are clamped to this range (dB) before averaging.
pub const SEG_CLAMP: (f64, f64) = (-10.0, 150.0);
/// Resolution of the frame-energy histogram behind [`seg_snr_db`].
pub const SEG_BINS_PER_DECADE: f64 = 100.0;
/// Frame energies (sum of squares over a frame) the histogram spans, as
/// powers of ten; energies outside fall into the end bins.
const SEG_DECADES: (f64, f64) = (-60.0, 20.0);

/// Mean of per-frame SNRs over frames of [`SEG_FRAME`] samples, each clamped
/// to [`SEG_CLAMP`]; frames whose reference energy is below 1e-6 of the mean
/// frame energy (silence) are skipped. The silence test is decided on frame
/// energies binned at [`SEG_BINS_PER_DECADE`] per decade (so memory does not
/// grow with the length): a frame within 0.1 dB of the threshold may fall
/// either side.
pub fn seg_snr_db(reference: &[f64], recovered: &[f64]) -> f64 {
    StreamMetrics::of(reference, recovered).seg_snr_db()
}

/// Pearson correlation coefficient.
pub fn correlation(a: &[f64], b: &[f64]) -> f64 {
    StreamMetrics::of(a, b).correlation()
}

/// RMS of a signal.
pub fn rms(x: &[f64]) -> f64 {
    if x.is_empty() {
        return 0.0;
    }
    (x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64).sqrt()
}

/// Bits that differ between two byte strings (the shorter one padded with
/// bits that count as errors).
pub fn bit_errors(a: &[u8], b: &[u8]) -> u64 {
    let n = a.len().max(b.len());
    (0..n)
        .map(|i| match (a.get(i), b.get(i)) {
            (Some(x), Some(y)) => (x ^ y).count_ones() as u64,
            _ => 8,
        })
        .sum()
}

/// What a recovery scored against its reference: the fields a receiver's
/// and an attack's reports share (stable JSON keys). `None`: not measured
/// (no reference, the other message kind, or an undefined value such as the
/// SNR of a silent reference).
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct Scores {
    /// `None` also when [`Scores::identical_to_reference`]: the ratio
    /// has no finite value then.
    pub snr_db: Option<f64>,
    /// `None` also when identical (every frame would sit at the clamp).
    pub seg_snr_db: Option<f64>,
    /// Pearson correlation of the recovery with the reference.
    pub correlation: Option<f64>,
    /// Audio: every sample equals the reference's, bit for bit.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub identical_to_reference: Option<bool>,
    /// Text or bytes: bits that differ from the reference's
    /// ([`bit_errors`]).
    pub bit_errors: Option<u64>,
    /// Text or bytes: bits the errors are counted over.
    pub bits: Option<u64>,
    /// Text: whether its integrity check passed (the text frame's CRC, or
    /// a payload's digest).
    pub text_crc_ok: Option<bool>,
}

/// The same metrics accumulated sample by sample, so a receiver can score a
/// long recovery against a streamed reference in constant memory.
#[derive(Clone, Debug, Default)]
pub struct StreamMetrics {
    n: u64,
    /// Samples that differ from the reference at all.
    differing: u64,
    s: f64,
    e: f64,
    sr: f64,
    sy: f64,
    sry: f64,
    syy: f64,
    frame: (f64, f64, usize),
    /// Whole frames seen and the sum of their reference energies.
    frames: u64,
    frame_energy: f64,
    /// Per energy bin: (sum of clamped frame SNRs, frames) of frames with
    /// non-zero reference energy. Empty until the first frame ends.
    bins: Vec<(f64, u64)>,
}

impl StreamMetrics {
    /// The metrics of two whole signals.
    pub fn of(reference: &[f64], recovered: &[f64]) -> StreamMetrics {
        let mut m = StreamMetrics::default();
        m.push(reference, recovered);
        m
    }

    /// Adds the next samples of both signals (over their common length).
    pub fn push(&mut self, reference: &[f64], recovered: &[f64]) {
        for (&r, &y) in reference.iter().zip(recovered) {
            self.n += 1;
            self.differing += u64::from(r != y);
            self.s += r * r;
            self.e += (r - y) * (r - y);
            self.sr += r;
            self.sy += y;
            self.sry += r * y;
            self.syy += y * y;
            self.frame.0 += r * r;
            self.frame.1 += (r - y) * (r - y);
            self.frame.2 += 1;
            if self.frame.2 == SEG_FRAME {
                self.end_frame();
            }
        }
    }

    fn end_frame(&mut self) {
        let (s, e, _) = std::mem::take(&mut self.frame);
        self.frames += 1;
        self.frame_energy += s;
        if s > 0.0 {
            if self.bins.is_empty() {
                self.bins = vec![(0.0, 0); seg_bin_count()];
            }
            let db = (10.0 * (s / e).log10()).clamp(SEG_CLAMP.0, SEG_CLAMP.1);
            let bin = &mut self.bins[seg_bin(s)];
            bin.0 += db;
            bin.1 += 1;
        }
    }
    /// Samples scored so far.
    pub fn samples(&self) -> u64 {
        self.n
    }
    /// Samples that differ from the reference (by any amount).
    pub fn differing(&self) -> u64 {
        self.differing
    }
    /// Some samples were scored and every one equals its reference.
    pub fn identical(&self) -> bool {
        self.n > 0 && self.differing == 0
    }
    /// The audio scores (SNR, segmental SNR, correlation); NaN as `None`;
    /// an identical recovery says so instead of an infinite SNR.
    pub fn scores(&self) -> Scores {
        let identical = self.identical();
        let defined = |v: f64| Some(v).filter(|v| !v.is_nan() && !identical);
        Scores {
            snr_db: defined(self.snr_db()),
            seg_snr_db: defined(self.seg_snr_db()),
            correlation: Some(self.correlation()).filter(|v| !v.is_nan()),
            identical_to_reference: (self.n > 0).then_some(identical),
            ..Scores::default()
        }
    }
    /// As [`snr_db`], over the samples so far.
    pub fn snr_db(&self) -> f64 {
        if self.s == 0.0 {
            return f64::NAN;
        }
        10.0 * (self.s / self.e).log10()
    }
    /// As [`seg_snr_db`], over the whole frames so far.
    pub fn seg_snr_db(&self) -> f64 {
        if self.frames == 0 || self.bins.is_empty() {
            return f64::NAN;
        }
        let mean_s = self.frame_energy / self.frames as f64;
        // Frames in the threshold's bin and above count as speech.
        let first = seg_bin(1e-6 * mean_s);
        let (sum, n) = self.bins[first..]
            .iter()
            .fold((0.0, 0u64), |(s, n), b| (s + b.0, n + b.1));
        if n == 0 {
            return f64::NAN;
        }
        sum / n as f64
    }
    /// As [`correlation`], over the samples so far.
    pub fn correlation(&self) -> f64 {
        let n = self.n as f64;
        if self.n == 0 {
            return f64::NAN;
        }
        let cov = self.sry - self.sr * self.sy / n;
        let vr = self.s - self.sr * self.sr / n;
        let vy = self.syy - self.sy * self.sy / n;
        cov / (vr * vy).sqrt()
    }
}

fn seg_bin_count() -> usize {
    ((SEG_DECADES.1 - SEG_DECADES.0) * SEG_BINS_PER_DECADE) as usize
}

fn seg_bin(energy: f64) -> usize {
    let k = ((energy.log10() - SEG_DECADES.0) * SEG_BINS_PER_DECADE).floor();
    // NaN and -inf (energy 0) land in bin 0, like any tiny energy.
    if k.is_nan() || k < 0.0 {
        0
    } else {
        (k as usize).min(seg_bin_count() - 1)
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn streaming_equals_batch() {
        let r: Vec<f64> = (0..5000).map(|i| (i as f64 * 0.03).sin()).collect();
        let y: Vec<f64> = r
            .iter()
            .enumerate()
            .map(|(i, v)| v + 0.003 * (i as f64 * 1.3).cos())
            .collect();
        let mut m = StreamMetrics::default();
        for (a, b) in r.chunks(333).zip(y.chunks(333)) {
            m.push(a, b);
        }
        // chunked pushes equal one push of everything
        assert!((m.snr_db() - snr_db(&r, &y)).abs() < 1e-9);
        assert!((m.seg_snr_db() - seg_snr_db(&r, &y)).abs() < 1e-9);
        assert!((m.correlation() - correlation(&r, &y)).abs() < 1e-9);
        // and the correlation matches the two-pass textbook formula
        let (ma, mb) = (
            r.iter().sum::<f64>() / 5000.0,
            y.iter().sum::<f64>() / 5000.0,
        );
        let cov: f64 = r.iter().zip(&y).map(|(a, b)| (a - ma) * (b - mb)).sum();
        let va: f64 = r.iter().map(|a| (a - ma) * (a - ma)).sum();
        let vb: f64 = y.iter().map(|b| (b - mb) * (b - mb)).sum();
        assert!((m.correlation() - cov / (va * vb).sqrt()).abs() < 1e-9);
        assert_eq!(m.samples(), 5000);
        assert_eq!(m.differing(), 5000);
        assert_eq!(m.scores().identical_to_reference, Some(false));
    }

    #[test]
    fn an_identical_recovery_is_reported_as_such_not_as_an_infinite_snr() {
        let r: Vec<f64> = (0..2000).map(|i| (i as f64 * 0.03).sin()).collect();
        let m = StreamMetrics::of(&r, &r);
        assert!(m.identical());
        let s = m.scores();
        assert_eq!(s.identical_to_reference, Some(true));
        assert_eq!((s.snr_db, s.seg_snr_db), (None, None));
        assert!((s.correlation.unwrap() - 1.0).abs() < 1e-12);
        // one sample off by one ulp is not identical, and has an SNR
        let mut y = r.clone();
        y[1234] = f64::from_bits(y[1234].to_bits() + 1);
        let s = StreamMetrics::of(&r, &y).scores();
        assert_eq!(s.identical_to_reference, Some(false));
        assert!(s.snr_db.unwrap() > 250.0, "{:?}", s.snr_db);
        // nothing scored: neither
        assert_eq!(
            StreamMetrics::default().scores().identical_to_reference,
            None
        );
    }

    use super::*;

    /// Segmental SNR with every frame kept in memory and the exact
    /// threshold: what the histogram must reproduce.
    fn seg_snr_exact(r: &[f64], y: &[f64]) -> f64 {
        let frames: Vec<(f64, f64)> = r
            .chunks_exact(SEG_FRAME)
            .zip(y.chunks_exact(SEG_FRAME))
            .map(|(a, b)| {
                let s: f64 = a.iter().map(|v| v * v).sum();
                let e: f64 = a.iter().zip(b).map(|(p, q)| (p - q) * (p - q)).sum();
                (s, e)
            })
            .collect();
        let mean = frames.iter().map(|f| f.0).sum::<f64>() / frames.len() as f64;
        let vals: Vec<f64> = frames
            .iter()
            .filter(|f| f.0 > 1e-6 * mean)
            .map(|&(s, e)| (10.0 * (s / e).log10()).clamp(SEG_CLAMP.0, SEG_CLAMP.1))
            .collect();
        vals.iter().sum::<f64>() / vals.len() as f64
    }

    #[test]
    fn segmental_snr_skips_silence_in_constant_memory() {
        // Bursts at 1.0 and 0.3 amplitude, near-silence (1e-5: far below
        // the threshold) and exact silence, each with its own error level.
        let mut r = Vec::new();
        let mut y = Vec::new();
        for i in 0..200_000usize {
            let part = (i / 3000) % 4;
            let amp = [1.0, 1e-5, 0.3, 0.0][part];
            let err = [1e-3, 1e-6, 1e-2, 1e-4][part];
            let v = amp * (i as f64 * 0.05).sin();
            r.push(v);
            y.push(v + err * (i as f64 * 0.71).cos());
        }
        let exact = seg_snr_exact(&r, &y);
        let m = StreamMetrics::of(&r, &y);
        assert!(
            (m.seg_snr_db() - exact).abs() < 1e-9,
            "{} vs {exact}",
            m.seg_snr_db()
        );
        // the silent parts are skipped: the mean lies between the two
        // loud parts' SNRs (60 and 29.5 dB), not pulled towards 0
        assert!(exact > 40.0 && exact < 50.0, "{exact}");
        // memory is the fixed histogram, whatever the length
        assert_eq!(m.bins.len(), seg_bin_count());
    }

    #[test]
    fn snr_of_known_noise() {
        let r: Vec<f64> = (0..10_000).map(|i| (i as f64 * 0.1).sin()).collect();
        // error 0.01 * cos: power ratio (0.5)/(0.5e-4) = 1e4 -> 40 dB
        let y: Vec<f64> = r
            .iter()
            .enumerate()
            .map(|(i, v)| v + 0.01 * (i as f64 * 0.37).cos())
            .collect();
        assert!((snr_db(&r, &y) - 40.0).abs() < 0.1);
        assert!((seg_snr_db(&r, &y) - 40.0).abs() < 0.5);
        assert!(snr_db(&r, &r).is_infinite());
        assert!(correlation(&r, &y) > 0.999);
    }

    #[test]
    fn bit_errors_count() {
        assert_eq!(bit_errors(b"ab", b"ab"), 0);
        assert_eq!(bit_errors(&[0b1010], &[0b0101]), 4);
        assert_eq!(bit_errors(b"a", b"ab"), 8);
    }
}
