//! The per-sample stages a built [`Impairments`](super::Impairments) chain
//! runs: AWGN, quantiser, gain, DC and delay line (with its Lagrange
//! fractional-delay FIR), and the `lowpass` filter from `filter.rs`.

use rand::RngExt;
use rand::rngs::Xoshiro256PlusPlus;
use rand_distr::StandardNormal;

use super::FRACTIONAL_DELAY_TAPS;
use super::filter::Butterworth4;

#[derive(Debug, Clone)]
pub(super) enum Stage {
    /// Per signal: noise standard deviation and its PRNG; `None` = no noise.
    Awgn([Option<(f64, Xoshiro256PlusPlus)>; 2]),
    Quantize([Option<Quantizer>; 2]),
    Gain([f64; 2]),
    Dc([f64; 2]),
    Delay([Option<DelayLine>; 2]),
    Lowpass([Option<Butterworth4>; 2]),
}

impl Stage {
    pub(super) fn process(&mut self, pairs: &mut [[f64; 2]]) {
        match self {
            Stage::Awgn(noise) => {
                for (s, n) in noise.iter_mut().enumerate() {
                    if let Some((sigma, rng)) = n {
                        for p in pairs.iter_mut() {
                            let z: f64 = rng.sample(StandardNormal);
                            p[s] += *sigma * z;
                        }
                    }
                }
            }
            Stage::Quantize(q) => {
                for (s, q) in q.iter().enumerate() {
                    if let Some(q) = q {
                        for p in pairs.iter_mut() {
                            p[s] = q.apply(p[s]);
                        }
                    }
                }
            }
            Stage::Gain(g) => {
                for p in pairs.iter_mut() {
                    p[0] *= g[0];
                    p[1] *= g[1];
                }
            }
            Stage::Dc(d) => {
                for p in pairs.iter_mut() {
                    p[0] += d[0];
                    p[1] += d[1];
                }
            }
            Stage::Delay(lines) => {
                for (s, line) in lines.iter_mut().enumerate() {
                    if let Some(line) = line {
                        for p in pairs.iter_mut() {
                            p[s] = line.tick(p[s]);
                        }
                    }
                }
            }
            Stage::Lowpass(filters) => {
                for (s, filter) in filters.iter_mut().enumerate() {
                    if let Some(filter) = filter {
                        for p in pairs.iter_mut() {
                            p[s] = filter.tick(p[s]);
                        }
                    }
                }
            }
        }
    }
}

#[derive(Debug, Clone, Copy)]
pub(super) struct Quantizer {
    pub(super) center: f64,
    pub(super) scale: f64,
    pub(super) max_code: f64,
}

impl Quantizer {
    /// Same arithmetic as `pcm16_quantize` + `pcm16_value` (for 16 bits).
    #[inline]
    fn apply(&self, x: f64) -> f64 {
        let q = ((x - self.center) / self.scale * self.max_code).round();
        let q = if q.is_nan() {
            0.0
        } else {
            q.clamp(-self.max_code, self.max_code)
        };
        self.center + q * self.scale / self.max_code
    }
}

/// Ring buffer plus an optional Lagrange fractional-delay FIR.
#[derive(Debug, Clone)]
pub(super) struct DelayLine {
    buf: Vec<f64>,
    pos: usize,
    /// Whole samples between the input and the FIR's first tap.
    offset: usize,
    pub(super) taps: [f64; FRACTIONAL_DELAY_TAPS],
    pub(super) ntaps: usize,
}

impl DelayLine {
    pub(super) fn new(samples: f64) -> Self {
        let whole = samples.floor();
        let frac = samples - whole;
        let mut taps = [0.0; FRACTIONAL_DELAY_TAPS];
        let (offset, ntaps) = if frac == 0.0 {
            taps[0] = 1.0;
            (whole as usize, 1)
        } else {
            // Put the fractional point between the middle taps (d in [2, 3))
            // when the integer delay leaves room; otherwise d = samples.
            let centre = (FRACTIONAL_DELAY_TAPS / 2 - 1) as f64;
            let (offset, d) = if samples >= centre {
                ((whole - centre) as usize, frac + centre)
            } else {
                (0, samples)
            };
            for (k, tap) in taps.iter_mut().enumerate() {
                *tap = (0..FRACTIONAL_DELAY_TAPS)
                    .filter(|&j| j != k)
                    .map(|j| (d - j as f64) / (k as f64 - j as f64))
                    .product();
            }
            (offset, FRACTIONAL_DELAY_TAPS)
        };
        DelayLine {
            buf: vec![0.0; offset + ntaps],
            pos: 0,
            offset,
            taps,
            ntaps,
        }
    }

    #[inline]
    fn tick(&mut self, x: f64) -> f64 {
        let len = self.buf.len();
        self.buf[self.pos] = x;
        // Index of x[n - offset].
        let mut i = (self.pos + len - self.offset) % len;
        let y = if self.ntaps == 1 {
            self.buf[i]
        } else {
            let mut acc = 0.0;
            for &h in &self.taps[..self.ntaps] {
                acc += h * self.buf[i];
                i = if i == 0 { len - 1 } else { i - 1 };
            }
            acc
        };
        self.pos = if self.pos + 1 == len { 0 } else { self.pos + 1 };
        y
    }
}
