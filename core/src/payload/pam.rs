//! Gray-coded M-PAM: `k` bits per symbol, `M = 2^k` equally spaced levels
//! from −1 to +1 (spacing `2 / (M − 1)`), and the nearest-level hard
//! decision back. Level `i` (counted from −1 upwards) carries the Gray
//! label `i ^ (i >> 1)`, so neighbouring levels differ in one bit and the
//! usual small-noise error costs one bit.

use super::{MAX_BITS_PER_SYMBOL, PayloadError};

/// An M-PAM alphabet with Gray labels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pam {
    bits: u8,
    /// `M − 1`, the highest level index.
    top: u32,
    /// Level spacing, `2 / (M − 1)`.
    spacing: f64,
    /// `(M − 1) / 2`, levels per unit.
    scale: f64,
    /// `M − 1` as a float, for the clamp in [`Pam::decide`].
    top_level: f64,
}

impl Pam {
    /// The Gray `2^bits`-level alphabet; `bits` from 1 to
    /// [`MAX_BITS_PER_SYMBOL`].
    pub fn new(bits: u8) -> Result<Self, PayloadError> {
        if !(1..=MAX_BITS_PER_SYMBOL).contains(&bits) {
            return Err(PayloadError::BitsPerSymbol { bits });
        }
        let top = (1u32 << bits) - 1;
        Ok(Self {
            bits,
            top,
            spacing: 2.0 / top as f64,
            scale: top as f64 / 2.0,
            top_level: top as f64,
        })
    }

    /// Bits per symbol.
    pub fn bits(&self) -> u8 {
        self.bits
    }

    /// Number of levels, `M`.
    pub fn levels(&self) -> u32 {
        self.top + 1
    }

    /// Distance between neighbouring levels, `2 / (M − 1)`.
    pub fn spacing(&self) -> f64 {
        self.spacing
    }

    /// RMS of the levels when every level is equally likely (as for
    /// sealed or compressed bytes): `sqrt((M + 1) / (3 (M − 1)))`, from 1
    /// at two levels down to `1/√3` for many. The transmitter scales the
    /// levels so that this RMS sits at `--level-db` under the masked
    /// state, the same rule as audio's RMS.
    pub fn rms(&self) -> f64 {
        let m = self.levels() as f64;
        ((m + 1.0) / (3.0 * (m - 1.0))).sqrt()
    }

    /// The level carrying Gray label `label` (its low `k` bits).
    #[inline]
    pub fn level(&self, label: u32) -> f64 {
        let index = gray_decode(label & self.top);
        index as f64 * self.spacing - 1.0
    }

    /// The Gray label of the level nearest `x`. Values beyond ±1 decide
    /// for the outer levels; NaN decides for level 0 (−1): a wrong symbol
    /// for the error correction to repair, never a panic.
    #[inline]
    pub fn decide(&self, x: f64) -> u32 {
        // The index is `trunc((x + 1) · scale + 0.5)` clamped to
        // `0..=top`, NaN to 0; written so that a loop over many samples
        // runs several per instruction: the comparisons clamp (and send
        // NaN to 0, as `>` is false for it), and the truncation adds 2^52,
        // which leaves the rounded value in the low mantissa bits, then
        // steps down by one where that rounding went up. (`as u32` would
        // be one saturating conversion at a time, and `f64::floor` is a
        // libm call on baseline x86-64.)
        const TWO_52: f64 = 4_503_599_627_370_496.0;
        let v = (x + 1.0) * self.scale + 0.5;
        let v = if v > 0.0 { v } else { 0.0 };
        let v = if v < self.top_level {
            v
        } else {
            self.top_level
        };
        let m = v + TWO_52;
        let index = m.to_bits() as u32 - ((m - TWO_52) > v) as u32;
        gray_encode(index)
    }
}

/// The Gray label of level index `i`.
#[inline]
pub fn gray_encode(i: u32) -> u32 {
    i ^ (i >> 1)
}

/// The level index of Gray label `g` (prefix XOR of its bits).
#[inline]
pub fn gray_decode(g: u32) -> u32 {
    let mut i = g;
    i ^= i >> 16;
    i ^= i >> 8;
    i ^= i >> 4;
    i ^= i >> 2;
    i ^= i >> 1;
    i
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gray_is_a_bijection_with_one_bit_between_neighbours() {
        for bits in 1..=MAX_BITS_PER_SYMBOL {
            let m = 1u32 << bits;
            let mut seen = vec![false; m as usize];
            for i in 0..m {
                let g = gray_encode(i);
                assert!(g < m);
                assert!(!seen[g as usize], "label {g} twice at k = {bits}");
                seen[g as usize] = true;
                assert_eq!(gray_decode(g), i);
                if i > 0 {
                    assert_eq!((g ^ gray_encode(i - 1)).count_ones(), 1);
                }
            }
        }
    }

    #[test]
    fn levels_span_minus_one_to_one_equally_spaced() {
        for bits in 1..=MAX_BITS_PER_SYMBOL {
            let pam = Pam::new(bits).unwrap();
            let top = pam.levels() - 1;
            assert_eq!(pam.level(gray_encode(0)), -1.0);
            assert!((pam.level(gray_encode(top)) - 1.0).abs() < 1e-15);
            for i in 1..=top.min(4096) {
                let step = pam.level(gray_encode(i)) - pam.level(gray_encode(i - 1));
                assert!((step - pam.spacing()).abs() < 1e-12, "k = {bits}, i = {i}");
            }
        }
    }

    #[test]
    fn decisions_recover_every_label_within_half_a_spacing() {
        for bits in 1..=MAX_BITS_PER_SYMBOL {
            let pam = Pam::new(bits).unwrap();
            let nudge = 0.49 * pam.spacing();
            for label in (0..pam.levels()).step_by(1 + (pam.levels() as usize >> 10)) {
                let x = pam.level(label);
                assert_eq!(pam.decide(x), label);
                assert_eq!(pam.decide(x + nudge), label, "k = {bits} label {label} +");
                assert_eq!(pam.decide(x - nudge), label, "k = {bits} label {label} -");
            }
        }
    }

    #[test]
    fn out_of_range_and_nan_decide_for_the_outer_levels() {
        let pam = Pam::new(3).unwrap();
        assert_eq!(pam.decide(7.0), gray_encode(7));
        assert_eq!(pam.decide(f64::INFINITY), gray_encode(7));
        assert_eq!(pam.decide(-7.0), gray_encode(0));
        assert_eq!(pam.decide(f64::NEG_INFINITY), gray_encode(0));
        assert_eq!(pam.decide(f64::NAN), gray_encode(0));
    }

    /// The vectorisable decision is the plain rounding it replaces, on
    /// levels, between them and near every rounding boundary.
    #[test]
    fn decisions_are_truncation_of_the_scaled_value() {
        use rand::rngs::Xoshiro256PlusPlus;
        use rand::{RngExt, SeedableRng};
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(17);
        for bits in 1..=MAX_BITS_PER_SYMBOL {
            let pam = Pam::new(bits).unwrap();
            let plain = |x: f64| {
                let index = (((x + 1.0) * pam.scale + 0.5) as u32).min(pam.top);
                gray_encode(index)
            };
            for _ in 0..20_000 {
                let x: f64 = rng.random_range(-1.2..1.2);
                assert_eq!(pam.decide(x), plain(x), "k = {bits}, x = {x:e}");
                // Half-way between two levels, and one ulp either side.
                let i = rng.random_range(0..pam.top) as f64;
                let mid = (i + 0.5) * pam.spacing - 1.0;
                for y in [mid, mid.next_up(), mid.next_down()] {
                    assert_eq!(pam.decide(y), plain(y), "k = {bits}, x = {y:e}");
                }
            }
        }
    }

    #[test]
    fn bad_bit_counts_are_refused() {
        assert_eq!(Pam::new(0), Err(PayloadError::BitsPerSymbol { bits: 0 }));
        assert_eq!(Pam::new(17), Err(PayloadError::BitsPerSymbol { bits: 17 }));
    }
}
