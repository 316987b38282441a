//! What to expect from the payload in Gaussian noise, and how many bits per
//! symbol to ask for.
//!
//! The noise is `sigma`, the standard deviation of the recovered sample's
//! error in the units of the levels (full scale ±1): the receiver's
//! *noise floor*, the std of its recovery error relative to the full-scale
//! amplitude. With level spacing `d = 2 / (M − 1)`:
//!
//! - symbol error rate `SER = 2 (1 − 1/M) Q(d / (2 sigma))` (the two
//!   outer levels have one neighbour, the others two);
//! - bit error rate of Gray labels `BER ≈ SER / k` (a symbol error is
//!   nearly always a neighbour, one bit of `k`).
//!
//! The choice of `k` keeps the RS(255, 223) codeword failure probability
//! (more than 16 of its 255 bytes wrong) under a target at the floor
//! raised by a margin.

use super::{MAX_BITS_PER_SYMBOL, PayloadError, RS_N, RS_T};

/// The block failure probability `choose_bits_per_symbol` aims under.
pub const DEFAULT_TARGET_BLOCK_ERROR: f64 = 1e-9;
/// The margin on the measured floor (dB): the floor is taken this much
/// worse than measured (3 dB: √2 times the noise std).
pub const DEFAULT_MARGIN_DB: f64 = 3.0;

/// The Gaussian tail `Q(x) = P(N(0, 1) > x)`.
pub fn q(x: f64) -> f64 {
    0.5 * libm::erfc(x / std::f64::consts::SQRT_2)
}

/// Symbol error rate of `bits`-bit Gray PAM (levels in [−1, 1]) in
/// Gaussian noise of std `sigma`.
pub fn symbol_error_rate(bits: u8, sigma: f64) -> f64 {
    let m = (1u64 << bits) as f64;
    let d = 2.0 / (m - 1.0);
    2.0 * (1.0 - 1.0 / m) * q(d / (2.0 * sigma))
}

/// Bit error rate of `bits`-bit Gray PAM in Gaussian noise of std `sigma`
/// in the usual approximation `SER / bits` (every symbol error one bit):
/// good while errors are between neighbours, an underestimate once the
/// noise spans several levels (it never exceeds `1 / bits`).
pub fn bit_error_rate(bits: u8, sigma: f64) -> f64 {
    symbol_error_rate(bits, sigma) / bits as f64
}

/// The exact bit error rate of `bits`-bit Gray PAM with nearest-level
/// decisions in Gaussian noise of std `sigma`: every transmitted level,
/// every decision region within 12 std of it (the rest is under 1e-32),
/// weighted by the bits their labels differ in. The outer regions reach
/// to ±infinity. When that is more than 5e7 terms (16 bits at a noise of
/// many levels) every `s`-th transmitted level stands for its
/// neighbours.
pub fn bit_error_rate_exact(bits: u8, sigma: f64) -> f64 {
    use super::pam::gray_encode;
    let m = 1usize << bits;
    let top = m - 1;
    let z = 2.0 / top as f64 / sigma;
    let reach = (((12.0 / z).ceil() as usize) + 2).min(top);
    // tail[u] = Q((u - 1/2) z): the probability of landing u or more
    // levels up, past the boundary half a spacing below level +u.
    let tail: Vec<f64> = (0..=reach + 1).map(|u| q((u as f64 - 0.5) * z)).collect();
    let stride = (m * (2 * reach + 1) / 50_000_000).max(1);
    let (mut sum, mut levels) = (0.0, 0u64);
    for i in (0..m).step_by(stride) {
        let gi = gray_encode(i as u32);
        for j in i.saturating_sub(reach)..=(i + reach).min(top) {
            if j == i {
                continue;
            }
            let u = j.abs_diff(i);
            let outer = j == 0 || j == top;
            let p = tail[u] - if outer { 0.0 } else { tail[u + 1] };
            sum += p * (gi ^ gray_encode(j as u32)).count_ones() as f64;
        }
        levels += 1;
    }
    sum / (levels as f64 * bits as f64)
}

/// The most PAM symbols one byte of the interleaved stream can overlap:
/// `8 / k` when `k` divides 8 (symbols and bytes stay aligned), else
/// `floor((k + 6) / k) + 1` (a byte starting on a symbol's last bit).
pub fn symbols_per_byte(bits: u8) -> u32 {
    let k = bits as u32;
    if 8 % k == 0 { 8 / k } else { (k + 6) / k + 1 }
}

/// Probability that a byte is wrong when symbols err with probability
/// `ser` independently (union bound, at most 1).
pub fn byte_error_rate(bits: u8, ser: f64) -> f64 {
    (symbols_per_byte(bits) as f64 * ser).min(1.0)
}

/// Probability that a full RS codeword has more than [`RS_T`] wrong
/// bytes when each is wrong independently with probability `p`: the
/// binomial tail, summed in logs.
pub fn block_error_rate(p: f64) -> f64 {
    if p <= 0.0 {
        return 0.0;
    }
    if p >= 1.0 {
        return 1.0;
    }
    let n = RS_N as f64;
    let (lp, lq) = (p.ln(), (-p).ln_1p());
    let ln_choose =
        |j: f64| libm::lgamma(n + 1.0) - libm::lgamma(j + 1.0) - libm::lgamma(n - j + 1.0);
    let tail: f64 = (RS_T + 1..=RS_N)
        .map(|j| {
            let j = j as f64;
            (ln_choose(j) + j * lp + (n - j) * lq).exp()
        })
        .sum();
    tail.min(1.0)
}

/// The codeword failure probability at `bits` per symbol and noise std
/// `sigma`.
pub fn coded_block_error_rate(bits: u8, sigma: f64) -> f64 {
    block_error_rate(byte_error_rate(bits, symbol_error_rate(bits, sigma)))
}

/// The most bits per symbol whose codeword failure probability stays at
/// or under `target` when the noise std is `floor` raised by `margin_db`.
pub fn choose_bits_per_symbol(floor: f64, target: f64, margin_db: f64) -> Result<u8, PayloadError> {
    if !(floor.is_finite() && floor > 0.0) {
        return Err(PayloadError::NotPositive {
            what: "noise floor",
            value: floor,
        });
    }
    if !(target.is_finite() && target > 0.0) {
        return Err(PayloadError::NotPositive {
            what: "target block error",
            value: target,
        });
    }
    if !margin_db.is_finite() {
        return Err(PayloadError::NotPositive {
            what: "margin (dB)",
            value: margin_db,
        });
    }
    let sigma = floor * 10f64.powf(margin_db / 20.0);
    (1..=MAX_BITS_PER_SYMBOL)
        .rev()
        .find(|&k| coded_block_error_rate(k, sigma) <= target)
        .ok_or(PayloadError::NoRateFits { floor, target })
}

/// The noise std at which `bits`-bit Gray PAM has the exact bit error
/// rate `ber` (below 0.5; bisection on the monotone
/// [`bit_error_rate_exact`], to a relative 1e-9).
pub fn sigma_for_bit_error_rate(bits: u8, ber: f64) -> f64 {
    let (mut lo, mut hi) = (1e-9_f64, 10.0_f64);
    while hi / lo > 1.0 + 1e-9 {
        let mid = (lo * hi).sqrt();
        if bit_error_rate_exact(bits, mid) < ber {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    (lo * hi).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn q_matches_tabulated_values() {
        // Abramowitz & Stegun table 26.1 (upper tail of the normal).
        for (x, want) in [
            (0.0, 0.5),
            (1.0, 0.158_655_253_931_457),
            (2.0, 0.022_750_131_948_179),
            (3.0, 0.001_349_898_031_630),
            (5.0, 2.866_515_718_791_9e-7),
        ] {
            assert!(((q(x) - want) / want).abs() < 1e-9, "Q({x}) = {}", q(x));
        }
    }

    #[test]
    fn two_level_pam_is_antipodal_signalling() {
        // M = 2: SER = BER = Q(1 / sigma).
        for sigma in [0.2, 0.5, 1.0] {
            assert!((symbol_error_rate(1, sigma) - q(1.0 / sigma)).abs() < 1e-15);
            assert!((bit_error_rate(1, sigma) - q(1.0 / sigma)).abs() < 1e-15);
        }
    }

    #[test]
    fn block_error_is_the_binomial_tail() {
        // One byte error in 255 is never a failure; all wrong always is.
        assert_eq!(block_error_rate(0.0), 0.0);
        assert_eq!(block_error_rate(1.0), 1.0);
        // p = 1/2: the tail above 16 of 255 is 1 minus a tiny head.
        assert!((block_error_rate(0.5) - 1.0).abs() < 1e-12);
        // Small p: the first term C(255, 17) p^17 dominates.
        let p = 1e-3_f64;
        let first = (libm::lgamma(256.0) - libm::lgamma(18.0) - libm::lgamma(239.0)).exp()
            * p.powi(17)
            * (1.0 - p).powi(238);
        let tail = block_error_rate(p);
        assert!(
            tail >= first && tail < 1.02 * first,
            "tail {tail:e} first {first:e}"
        );
    }

    #[test]
    fn symbols_a_byte_can_touch() {
        let want = [8, 4, 4, 2, 3, 3, 2, 1, 2, 2, 2, 2, 2, 2, 2, 2];
        for (k, w) in (1..=16).zip(want) {
            assert_eq!(symbols_per_byte(k), w, "k = {k}");
        }
    }

    #[test]
    fn bits_chosen_at_known_floors() {
        let (t, m) = (DEFAULT_TARGET_BLOCK_ERROR, DEFAULT_MARGIN_DB);
        // A floor far under the 16-bit spacing (1/65 535 ≈ 1.5e-5): 16.
        assert_eq!(choose_bits_per_symbol(1e-7, t, m), Ok(16));
        // 1e-4 (−80 dB): with the margin sigma = 1.41e-4. k = 11: d/2 =
        // 4.9e-4 = 3.45 sigma, SER 5.6e-4, byte error 1.1e-3, 0.29 wrong
        // bytes a codeword: failure ~1e-24. k = 12: d/2 = 2.4e-4 =
        // 1.73 sigma, SER 0.08: ~40 wrong bytes a codeword.
        assert_eq!(choose_bits_per_symbol(1e-4, t, m), Ok(11));
        // 0.1 (−20 dB): k = 1 has d/2 = 7 sigma; k = 2 has d/2 = 2.4
        // sigma, SER 0.014, byte error 0.055, 14 wrong bytes a codeword.
        assert_eq!(choose_bits_per_symbol(0.1, t, m), Ok(1));
        // A floor at full scale carries nothing.
        assert_eq!(
            choose_bits_per_symbol(1.0, t, m),
            Err(PayloadError::NoRateFits {
                floor: 1.0,
                target: t
            })
        );
        assert!(choose_bits_per_symbol(0.0, t, m).is_err());
        assert!(choose_bits_per_symbol(f64::NAN, t, m).is_err());
    }

    #[test]
    fn the_choice_is_the_largest_that_meets_the_target() {
        for e in 0..40 {
            let floor = 10f64.powf(-7.0 + e as f64 * 0.15);
            let Ok(k) = choose_bits_per_symbol(floor, 1e-9, 3.0) else {
                continue;
            };
            let sigma = floor * 10f64.powf(3.0 / 20.0);
            assert!(coded_block_error_rate(k, sigma) <= 1e-9);
            if k < MAX_BITS_PER_SYMBOL {
                assert!(
                    coded_block_error_rate(k + 1, sigma) > 1e-9,
                    "floor {floor:e}"
                );
            }
        }
    }

    #[test]
    fn sigma_for_ber_inverts_the_theory() {
        for bits in [1, 3, 8, 12] {
            for ber in [1e-1, 1e-3, 1e-5] {
                let s = sigma_for_bit_error_rate(bits, ber);
                assert!(((bit_error_rate_exact(bits, s) - ber) / ber).abs() < 1e-6);
            }
        }
    }

    #[test]
    fn the_exact_ber_agrees_with_ser_over_k_at_low_noise_only() {
        // Two levels: exactly Q(1 / sigma).
        for sigma in [0.3, 1.0] {
            let e = bit_error_rate_exact(1, sigma);
            assert!(((e - q(1.0 / sigma)) / e).abs() < 1e-12);
        }
        for bits in [2, 4, 8, 16] {
            let d = 2.0 / ((1u64 << bits) - 1) as f64;
            // d/2 = 4 sigma: second neighbours are ~1e-13 of first ones.
            let (e, a) = (
                bit_error_rate_exact(bits, d / 8.0),
                bit_error_rate(bits, d / 8.0),
            );
            assert!(((e - a) / a).abs() < 1e-6, "k = {bits}: {e:e} vs {a:e}");
            if bits == 2 {
                continue;
            }
            // Noise of several levels: errors of several bits; the
            // approximation underestimates.
            let (e, a) = (
                bit_error_rate_exact(bits, 3.0 * d),
                bit_error_rate(bits, 3.0 * d),
            );
            assert!(e > 1.2 * a, "k = {bits}: {e:e} vs {a:e}");
        }
    }
}
