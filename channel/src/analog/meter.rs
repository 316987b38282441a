//! Input levels: [`Levels`] (peak, RMS and clipped samples of one block)
//! and the [`LevelMeter`] that measures them in 0.1 s blocks.

use super::CLIP_LEVEL;

/// Peak and RMS of both channels over one block (linear, full scale 1).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Levels {
    /// Largest |sample| of each channel.
    pub peak: [f64; 2],
    /// RMS of each channel.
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
