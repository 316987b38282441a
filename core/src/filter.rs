//! Linear-phase FIR filters (Blackman-windowed sinc) with their delay
//! compensated, batch and streaming, for the receiver's post-filter and the
//! eavesdropper's spectral attacks. Streaming output equals batch output
//! to rounding; both are aligned with the input (zero group delay).

use crate::error::CoreError;

/// A symmetric FIR with an odd number of taps (delay `(taps - 1) / 2`).
#[derive(Clone, Debug)]
pub struct Fir {
    h: Vec<f64>,
}

/// Most taps accepted.
pub const MAX_TAPS: usize = 1 << 15;

fn sinc_lowpass(fc: f64, n: usize) -> Vec<f64> {
    // fc in cycles per sample (0 < fc < 0.5)
    let m = (n - 1) as f64 / 2.0;
    (0..n)
        .map(|i| {
            let t = i as f64 - m;
            let ideal = if t == 0.0 {
                2.0 * fc
            } else {
                (2.0 * std::f64::consts::PI * fc * t).sin() / (std::f64::consts::PI * t)
            };
            let w = 0.42 - 0.5 * (2.0 * std::f64::consts::PI * i as f64 / (n - 1) as f64).cos()
                + 0.08 * (4.0 * std::f64::consts::PI * i as f64 / (n - 1) as f64).cos();
            ideal * w
        })
        .collect()
}

impl Fir {
    /// Pass `lo_hz..hi_hz` (either end may be 0 or fs/2 for low- or
    /// high-pass). `taps` is made odd.
    pub fn bandpass(lo_hz: f64, hi_hz: f64, fs: f64, taps: usize) -> Result<Fir, CoreError> {
        let nyq = fs / 2.0;
        if !(fs.is_finite() && fs > 0.0) {
            return Err(CoreError::OutOfRange {
                what: "sample rate".into(),
                value: fs,
                why: "must be positive".into(),
            });
        }
        if !(lo_hz.is_finite()
            && hi_hz.is_finite()
            && lo_hz >= 0.0
            && hi_hz <= nyq
            && lo_hz < hi_hz)
        {
            return Err(CoreError::OutOfRange {
                what: format!("band {lo_hz}-{hi_hz} Hz"),
                value: lo_hz,
                why: format!("needs 0 <= low < high <= {nyq} Hz (half the sample rate)"),
            });
        }
        let n = (taps.clamp(3, MAX_TAPS)) | 1;
        let mut h = vec![0.0; n];
        if hi_hz < nyq {
            for (a, b) in h.iter_mut().zip(sinc_lowpass(hi_hz / fs, n)) {
                *a += b;
            }
        } else {
            h[(n - 1) / 2] += 1.0;
        }
        if lo_hz > 0.0 {
            for (a, b) in h.iter_mut().zip(sinc_lowpass(lo_hz / fs, n)) {
                *a -= b;
            }
        }
        Ok(Fir { h })
    }

    /// Filter length (odd).
    pub fn taps(&self) -> usize {
        self.h.len()
    }

    /// Group delay in samples, `(taps - 1) / 2`.
    pub fn delay(&self) -> usize {
        (self.h.len() - 1) / 2
    }

    /// Filter `x`, output aligned with the input (zeros outside `x`).
    /// Equals [`FirStream`] fed the same samples, to rounding.
    pub fn apply(&self, x: &[f64]) -> Vec<f64> {
        let n = self.h.len();
        let d = self.delay();
        // Zero-padded copy so the inner loop has no bounds juggling.
        let mut padded = vec![0.0; x.len() + n - 1];
        padded[n - 1 - d..n - 1 - d + x.len()].copy_from_slice(x);
        // out[i] = sum_k h[k] x[i + d - k] = sum_k h[k] padded[i + n - 1 - k]
        let rev: Vec<f64> = self.h.iter().rev().copied().collect();
        (0..x.len()).map(|i| dot(&padded[i..i + n], &rev)).collect()
    }

    /// Magnitude response at `f_hz`.
    pub fn gain_at(&self, f_hz: f64, fs: f64) -> f64 {
        let w = 2.0 * std::f64::consts::PI * f_hz / fs;
        let (mut re, mut im) = (0.0, 0.0);
        for (k, &c) in self.h.iter().enumerate() {
            re += c * (w * k as f64).cos();
            im -= c * (w * k as f64).sin();
        }
        (re * re + im * im).sqrt()
    }
}

/// Dot product with eight independent accumulators, so the compiler can
/// keep several multiply-adds in flight (and vectorise).
#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0f64; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for k in 0..8 {
            acc[k] += x[k] * y[k];
        }
    }
    let mut s = acc.iter().sum::<f64>();
    for (x, y) in ra.iter().zip(rb) {
        s += x * y;
    }
    s
}

/// Streaming form: push blocks, then `finish` flushes the last `delay`
/// samples, so the total output has exactly the input's length.
#[derive(Clone, Debug)]
pub struct FirStream {
    fir: Fir,
    hist: Vec<f64>,
    pos: usize,
    seen: u64,
    emitted: u64,
}

impl FirStream {
    /// A stream through `fir`, nothing pushed yet.
    pub fn new(fir: Fir) -> FirStream {
        let n = fir.h.len();
        FirStream {
            fir,
            // Each sample is stored twice, n apart, so the last n samples
            // are always one contiguous slice.
            hist: vec![0.0; 2 * n],
            pos: 0,
            seen: 0,
            emitted: 0,
        }
    }

    fn one(&mut self, v: f64) -> f64 {
        let n = self.fir.h.len();
        self.hist[self.pos] = v;
        self.hist[self.pos + n] = v;
        self.pos = (self.pos + 1) % n;
        // hist[pos..pos + n] holds the last n samples, oldest first; the
        // filter is symmetric, so oldest-first times h is the convolution.
        dot(&self.hist[self.pos..self.pos + n], &self.fir.h)
    }

    /// Filters the next samples; appends their output, delayed by
    /// [`Fir::delay`] samples, to `out` (the first `delay` inputs give none).
    pub fn push(&mut self, x: &[f64], out: &mut Vec<f64>) {
        let d = self.fir.delay() as u64;
        for &v in x {
            let y = self.one(v);
            self.seen += 1;
            if self.seen > d {
                out.push(y);
                self.emitted += 1;
            }
        }
    }

    /// Appends the last `delay` outputs (the input padded with zeros), so the
    /// output is as long as the input.
    pub fn finish(&mut self, out: &mut Vec<f64>) {
        while self.emitted < self.seen {
            let y = self.one(0.0);
            out.push(y);
            self.emitted += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn passes_in_band_and_stops_out_of_band() {
        // Blackman: transition about 5.5 fs / taps wide, stopband below -70 dB.
        let f = Fir::bandpass(300.0, 4000.0, 16000.0, 511).unwrap();
        assert!((f.gain_at(1000.0, 16000.0) - 1.0).abs() < 1e-3);
        assert!(f.gain_at(6000.0, 16000.0) < 1e-3);
        assert!(f.gain_at(0.0, 16000.0) < 1e-3);
        let lp = Fir::bandpass(0.0, 2000.0, 16000.0, 127).unwrap();
        assert!((lp.gain_at(0.0, 16000.0) - 1.0).abs() < 1e-3);
    }

    #[test]
    fn output_is_aligned_and_streaming_equals_batch() {
        let f = Fir::bandpass(0.0, 3000.0, 16000.0, 101).unwrap();
        let x: Vec<f64> = (0..5000)
            .map(|i| (i as f64 * 2.0 * std::f64::consts::PI * 500.0 / 16000.0).sin())
            .collect();
        let y = f.apply(&x);
        assert_eq!(y.len(), x.len());
        // in-band sine passes unchanged in phase away from the edges
        let err = (200..4800).map(|i| (y[i] - x[i]).abs()).fold(0.0, f64::max);
        assert!(err < 1e-3, "{err}");
        let mut s = FirStream::new(f);
        let mut z = Vec::new();
        for c in x.chunks(333) {
            s.push(c, &mut z);
        }
        s.finish(&mut z);
        assert_eq!(y.len(), z.len());
        let d = y
            .iter()
            .zip(&z)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(d < 1e-12, "{d}");
    }

    #[test]
    fn bad_bands_are_errors() {
        assert!(Fir::bandpass(4000.0, 100.0, 16000.0, 63).is_err());
        assert!(Fir::bandpass(0.0, 9000.0, 16000.0, 63).is_err());
        assert!(Fir::bandpass(-1.0, 100.0, 16000.0, 63).is_err());
    }
}
