//! Whole-codec tests: round trips, seeded Gaussian noise, bursts, blocks
//! beyond repair, and the Monte-Carlo check of the uncoded bit error rate
//! against the theory.

use proptest::prelude::*;
use rand::rngs::Xoshiro256PlusPlus;
use rand::{Rng, RngExt, SeedableRng};
use rand_distr::StandardNormal;

use super::theory::{
    bit_error_rate, bit_error_rate_exact, sigma_for_bit_error_rate, symbol_error_rate,
};
use super::*;

fn params(bits: u8, depth: u16) -> PayloadParams {
    PayloadParams::new(bits, depth).unwrap()
}

fn bytes(len: usize, seed: u64) -> Vec<u8> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    (0..len).map(|_| rng.next_u32() as u8).collect()
}

fn encode(p: PayloadParams, data: &[u8]) -> Vec<f64> {
    let mut enc = PayloadEncoder::new(p);
    let mut levels = Vec::new();
    enc.push(data, &mut levels);
    let len = enc.finish(&mut levels);
    assert_eq!(len, data.len() as u64);
    assert_eq!(levels.len() as u64, p.symbol_count(len));
    levels
}

fn decode(
    p: PayloadParams,
    len: usize,
    levels: &[f64],
) -> Result<(Vec<u8>, DecodeStats), PayloadError> {
    let mut dec = PayloadDecoder::new(p, len as u64);
    let mut out = Vec::new();
    dec.push(levels, &mut out)?;
    let stats = dec.finish()?;
    Ok((out, stats))
}

fn add_noise(levels: &mut [f64], sigma: f64, seed: u64) {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    for v in levels.iter_mut() {
        let n: f64 = rng.sample(StandardNormal);
        *v += sigma * n;
    }
}

#[test]
fn round_trip_without_noise_for_every_width() {
    for bits in 1..=MAX_BITS_PER_SYMBOL {
        let p = params(bits, 3);
        let sb = p.superblock_data();
        for len in [0, 1, 31, RS_K - 1, RS_K, RS_K + 1, sb, sb + 1, 2 * sb + 500] {
            let data = bytes(len, 7 + len as u64);
            let levels = encode(p, &data);
            let (out, stats) = decode(p, len, &levels).unwrap();
            assert_eq!(out, data, "k = {bits}, len = {len}");
            assert_eq!(stats.bytes_corrected, 0);
            assert_eq!(stats.symbols, levels.len() as u64);
        }
    }
}

#[test]
fn the_default_depth_round_trips_and_costs_the_code_rate() {
    let p = params(12, DEFAULT_DEPTH);
    let data = bytes(100_000, 3);
    let levels = encode(p, &data);
    assert_eq!(decode(p, data.len(), &levels).unwrap().0, data);
    // 255/223 coded bits per data bit, 12 per sample, plus padding.
    let per_bit = p.samples_per_bit(data.len() as u64);
    let ideal = 255.0 / 223.0 / 12.0;
    assert!(
        per_bit >= ideal && per_bit < 1.01 * ideal,
        "{per_bit} vs {ideal}"
    );
}

#[test]
fn gaussian_noise_at_raw_ber_1e_3_is_repaired_exactly() {
    let seed = 20261217;
    let bits = 4;
    let sigma = sigma_for_bit_error_rate(bits, 1e-3);
    let p = params(bits, DEFAULT_DEPTH);
    let data = bytes(40_000, seed);
    let mut levels = encode(p, &data);
    add_noise(&mut levels, sigma, seed);
    let (out, stats) = decode(p, data.len(), &levels).unwrap();
    println!("seed {seed}: k = {bits}, sigma = {sigma:.4e}, {stats:?}");
    assert_eq!(out, data);
    assert!(stats.bytes_corrected > 0 && stats.symbols_corrected > 0);
    assert!(stats.worst_codeword <= RS_T);
    // The count of repaired decisions is the raw symbol error rate.
    let ser = stats.symbols_corrected as f64 / stats.symbols as f64;
    let want = symbol_error_rate(bits, sigma);
    assert!(
        ser > want / 2.0 && ser < want * 2.0,
        "SER {ser:e} vs {want:e}"
    );
    let ber = stats.bits_corrected as f64 / (stats.symbols * bits as u64) as f64;
    assert!(ber > 0.5e-3 && ber < 2e-3, "BER {ber:e}");
}

/// Every sample in `range` moved to the level whose label has all `k`
/// bits flipped: every bit it carries is wrong.
fn wreck(p: PayloadParams, levels: &mut [f64], range: std::ops::Range<usize>) {
    let pam = p.pam();
    let all = pam.levels() - 1;
    for v in &mut levels[range] {
        *v = pam.level(pam.decide(*v) ^ all);
    }
}

#[test]
fn a_burst_within_the_interleavers_reach_is_repaired() {
    for bits in [8, 5, 3] {
        let p = params(bits, 4);
        let reach = p.burst_reach();
        let data = bytes(2 * p.superblock_data() + 300, bits as u64);
        let clean = encode(p, &data);
        let per_sb = block::Superblock::new(p.superblock_data(), p).symbols();
        // Inside the first superblock, and straddling the first boundary.
        for start in [100, per_sb - reach / 3] {
            let mut levels = clean.clone();
            wreck(p, &mut levels, start..start + reach);
            let (out, stats) = decode(p, data.len(), &levels)
                .unwrap_or_else(|e| panic!("k = {bits}, burst of {reach} at {start}: {e}"));
            assert_eq!(out, data);
            assert_eq!(
                stats.symbols_corrected, reach as u64,
                "k = {bits} at {start}"
            );
            assert_eq!(stats.bits_corrected, (reach * bits as usize) as u64);
            assert!(stats.worst_codeword <= RS_T);
        }
    }
}

#[test]
fn a_burst_past_the_reach_of_a_shallow_interleaver_is_refused() {
    // Depth 1: 17 wrong bytes in one codeword.
    let p = params(8, 1);
    let data = bytes(3 * RS_K, 11);
    let mut levels = encode(p, &data);
    wreck(p, &mut levels, RS_N + 10..RS_N + 27);
    let mut dec = PayloadDecoder::new(p, data.len() as u64);
    let mut out = Vec::new();
    let err = dec.push(&levels, &mut out).unwrap_err();
    assert_eq!(
        err,
        PayloadError::Unrepairable {
            superblock: 1,
            codeword: 0,
            offset: RS_K as u64
        }
    );
    // The superblock before it was released; nothing of the bad one.
    assert_eq!(out, data[..RS_K]);
    assert!(matches!(
        dec.push(&[], &mut out),
        Err(PayloadError::Failed { .. })
    ));
    assert_eq!(dec.finish(), Err(err));
}

#[test]
fn sixteen_wrong_bytes_in_a_codeword_are_the_limit() {
    let p = params(8, 1);
    let data = bytes(RS_K, 12);
    let clean = encode(p, &data);
    let mut levels = clean.clone();
    wreck(p, &mut levels, 40..56);
    let (out, stats) = decode(p, data.len(), &levels).unwrap();
    assert_eq!(out, data);
    assert_eq!((stats.bytes_corrected, stats.worst_codeword), (16, 16));
    let mut levels = clean;
    wreck(p, &mut levels, 40..57);
    assert!(matches!(
        decode(p, data.len(), &levels),
        Err(PayloadError::Unrepairable { .. })
    ));
}

#[test]
fn a_wrecked_short_codeword_is_refused_not_miscorrected() {
    // A 1-byte payload: one shortened codeword of 33 bytes; all wrong.
    let p = params(8, 1);
    for seed in 0..50 {
        let data = bytes(1, seed);
        let mut levels = encode(p, &data);
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        for v in &mut levels {
            *v = rng.random_range(-1.0..1.0);
        }
        match decode(p, 1, &levels) {
            Err(PayloadError::Unrepairable { .. }) => {}
            Ok((out, _)) => assert_eq!(out, data, "seed {seed}: wrong bytes released"),
            Err(e) => panic!("seed {seed}: {e}"),
        }
    }
}

#[test]
fn too_many_and_too_few_symbols() {
    let p = params(6, 2);
    let data = bytes(1000, 5);
    let mut levels = encode(p, &data);
    let n = levels.len() as u64;
    levels.push(0.0);
    let mut dec = PayloadDecoder::new(p, 1000);
    let mut out = Vec::new();
    assert_eq!(
        dec.push(&levels, &mut out),
        Err(PayloadError::TooManySymbols {
            extra: 1,
            expected: n,
            len: 1000
        })
    );
    assert!(out.is_empty());
    dec.push(&levels[..10], &mut out).unwrap();
    assert_eq!(
        dec.finish(),
        Err(PayloadError::Incomplete {
            missing: n - 10,
            expected: n,
            len: 1000
        })
    );
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]
    #[test]
    fn chunking_changes_nothing(
        len in 0usize..2500,
        bits in 1u8..=16,
        depth in 1u16..=4,
        chunk in 1usize..700,
        seed in any::<u64>(),
    ) {
        let p = params(bits, depth);
        let data = bytes(len, seed);
        let whole = encode(p, &data);
        let mut enc = PayloadEncoder::new(p);
        let mut levels = Vec::new();
        for c in data.chunks(chunk) {
            enc.push(c, &mut levels);
        }
        enc.finish(&mut levels);
        prop_assert_eq!(&levels, &whole);
        let mut dec = PayloadDecoder::new(p, len as u64);
        let mut out = Vec::new();
        for c in levels.chunks(chunk / 2 + 1) {
            dec.push(c, &mut out).unwrap();
        }
        prop_assert_eq!(dec.remaining_symbols(), 0);
        dec.finish().unwrap();
        prop_assert_eq!(out, data);
    }
}

/// The uncoded bit error rate of the PAM decisions, measured on seeded
/// Gaussian noise, against the exact theory at several widths and at
/// noise levels where it says 1e-1 … 1e-4 (`SER / k` beside it, for
/// comparison). Run with `--nocapture` for the table; `CHAOMASK_BER_SEED`
/// replaces the seed.
#[test]
fn uncoded_ber_is_within_a_factor_of_two_of_theory() {
    let seed: u64 = std::env::var("CHAOMASK_BER_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1_311);
    println!("seed {seed}");
    println!(
        "{:>4} {:>10} {:>11} {:>11} {:>11} {:>7} {:>9}",
        "k", "sigma", "theory", "SER/k", "measured", "ratio", "bits"
    );
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    for bits in [1u8, 2, 4, 8, 12, 16] {
        let pam = Pam::new(bits).unwrap();
        for target in [1e-1, 1e-2, 1e-3, 1e-4] {
            let sigma = sigma_for_bit_error_rate(bits, target);
            let theory = bit_error_rate_exact(bits, sigma);
            let approx = bit_error_rate(bits, sigma);
            // About 400 expected errors: a ±5 % (1 std) estimate.
            let n = (400.0 / (target * bits as f64)) as u64;
            let mask = (1u32 << bits) - 1;
            let mut wrong = 0u64;
            for _ in 0..n {
                let label = rng.next_u32() & mask;
                let noise: f64 = rng.sample(StandardNormal);
                let got = pam.decide(pam.level(label) + sigma * noise);
                wrong += (got ^ label).count_ones() as u64;
            }
            let measured = wrong as f64 / (n * bits as u64) as f64;
            let ratio = measured / theory;
            println!(
                "{bits:>4} {sigma:>10.3e} {theory:>11.3e} {approx:>11.3e} {measured:>11.3e} {ratio:>7.3} {:>9}",
                n * bits as u64
            );
            assert!(
                (0.5..=2.0).contains(&ratio),
                "seed {seed}: k = {bits}, sigma {sigma:e}: measured {measured:e}, theory {theory:e}"
            );
        }
    }
}

#[test]
fn pam_rms_is_the_rms_of_equally_likely_levels() {
    for bits in [1u8, 2, 3, 8, 12] {
        let pam = Pam::new(bits).unwrap();
        let m = pam.levels();
        let ms: f64 = (0..m).map(|i| pam.level(i).powi(2)).sum::<f64>() / m as f64;
        assert!((ms.sqrt() - pam.rms()).abs() < 1e-12, "k = {bits}");
    }
    assert_eq!(Pam::new(1).unwrap().rms(), 1.0);
}

/// The levels as the format describes them, built with `fec`'s own
/// encoder: rows of 223, RS codewords, column by column, labels, levels.
fn reference_levels(p: PayloadParams, data: &[u8]) -> Vec<f64> {
    let mut rs = fec::RsEncoder::new_ccsds();
    let pam = p.pam();
    let mut levels = Vec::new();
    for chunk in data.chunks(p.superblock_data()) {
        let sb = block::Superblock::new(chunk.len(), p);
        let mut codewords = vec![0u8; sb.rows() * RS_N];
        for (r, row) in chunk.chunks(RS_K).enumerate() {
            rs.encode(row, &mut codewords[r * RS_N..r * RS_N + sb.row_len(r)])
                .unwrap();
        }
        let mut stream = Vec::new();
        sb.interleave(&codewords, &mut stream);
        block::pack(&stream, p.bits_per_symbol(), |l| levels.push(pam.level(l)));
    }
    levels
}

#[test]
fn the_levels_are_those_of_fecs_encoder() {
    for (bits, depth) in [(1, 1), (4, 3), (7, 2), (12, DEFAULT_DEPTH), (16, 5)] {
        let p = params(bits, depth);
        let sb = p.superblock_data();
        for len in [1, RS_K - 1, RS_K + 1, sb, 2 * sb + 3 * RS_K + 17] {
            let data = bytes(len, 1000 + len as u64);
            assert_eq!(
                encode(p, &data),
                reference_levels(p, &data),
                "k = {bits}, depth {depth}, len = {len}"
            );
        }
    }
}
