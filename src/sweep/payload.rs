//! The payload axes (`bits_per_symbol`, `coding`): one run sends seeded
//! random bytes as Gray PAM levels under the chaos, at the transmitter's
//! level rule, through the same link as the audio runs, and counts the
//! hard-decision errors against the sent labels (uncoded rates), the
//! noise in level units, the M-PAM theory at the measured and the nominal
//! noise, and what is left wrong after decoding (residual rates).

use anyhow::Result;
use chaomask_channel::ImpairSpec;
use chaomask_core::Params;
use chaomask_core::link::Coupling;
use chaomask_core::payload::measure::{
    SymbolErrors, byte_errors, decode_residual, symbol_errors, uncoded_bytes, uncoded_labels,
};
use chaomask_core::payload::theory::{bit_error_rate_exact, symbol_error_rate};
use chaomask_core::payload::{DEFAULT_DEPTH, Pam, PayloadEncoder, PayloadParams};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{Rng, SeedableRng};

use super::grid::{Axis, Point};
use super::run::{RunStatus, Scale, transmit};

/// The payload's bytes come from xoshiro256++ seeded with the run seed
/// XOR this ("PAYLOAD!"), so they differ from the noise's stream.
pub(super) const PAYLOAD_SALT: u64 = 0x5041_594c_4f41_4421;

/// `--payload-bytes` by default: 2^15 bytes, 262 144 data bits a run, so
/// a bit error rate of 1e-5 is a few errors a run.
pub(super) const DEFAULT_PAYLOAD_BYTES: u64 = 1 << 15;

/// The most `--payload-bytes` (16 MiB: 134 M samples a run at 1 bit).
pub(super) const MAX_PAYLOAD_BYTES: u64 = 1 << 24;

/// Whether the grid sends a payload instead of the message WAV.
pub(super) fn is_payload(axes: &[Axis]) -> bool {
    axes.iter().any(|a| a.name == "bits_per_symbol")
}

/// The per-run CSV's columns for a payload sweep.
pub(super) const RUN_HEADER: [&str; 23] = [
    "point",
    "rep",
    "seed",
    "payload_seed",
    "symbols",
    "symbol_errors",
    "bit_errors",
    "ser",
    "ber",
    "sigma",
    "sigma_nominal",
    "theory_ser",
    "theory_ber",
    "theory_ser_nominal",
    "theory_ber_nominal",
    "data_bits",
    "residual_byte_errors",
    "residual_bit_errors",
    "residual_ber",
    "codewords",
    "codewords_failed",
    "coded_bits",
    "status",
];

/// The column of `name` in [`RUN_HEADER`].
pub(super) fn col(name: &str) -> usize {
    RUN_HEADER
        .iter()
        .position(|c| *c == name)
        .expect("a payload run column")
}

/// The header lines a payload sweep adds: what was sent and what every
/// column means.
pub(super) fn header_comments(bytes: u64) -> Vec<String> {
    vec![
        format!(
            "payload: {bytes} random bytes a run from xoshiro256++ seeded with run seed XOR {PAYLOAD_SALT:#018x} (payload_seed); coding on = core::payload RS(255,223) + interleaver depth {DEFAULT_DEPTH}, off = the bytes straight into Gray PAM labels (MSB first); levels times gain = 10^(level_db/20) x the masked state's AC RMS / Pam::rms (the transmitter's rule), decided by Pam::decide of recovered / gain"
        ),
        "payload uncoded rates: ser, ber = hard decisions against the sent labels (with coding on, those of the coded stream; the bits include the last symbol's pad bits); sigma = std of recovered minus sent level (level units, full scale +-1)".to_string(),
        "payload theory: channel SNR is relative to the masked state's AC RMS, the RMS the level rule scales to, so the masked channel's noise alone is sigma_nominal = Pam::rms x 10^(-(snr_masked + level_db)/20) (empty without masked-channel noise; sync noise and the wire are not in it, sigma measures them); theory_ser = 2(1-1/M) Q(d/(2 sigma)), theory_ber = theory::bit_error_rate_exact, at sigma (measured) and at sigma_nominal (_nominal)".to_string(),
        "payload residual: data errors after decoding every codeword (one beyond repair, counted in codewords_failed, keeps its bytes as received); with coding off the decided bytes themselves".to_string(),
    ]
}

/// The noise std in level units that the masked channel's SNR alone
/// implies (see [`header_comments`]); `None` without masked-channel noise.
pub(super) fn nominal_sigma(pam: Pam, snr_masked_db: f64, level_db: f64) -> Option<f64> {
    snr_masked_db
        .is_finite()
        .then(|| pam.rms() * 10f64.powf(-(snr_masked_db + level_db) / 20.0))
}

/// One payload run's counts.
pub(super) struct PayloadRun {
    pub(super) payload_seed: u64,
    pub(super) bits: u8,
    pub(super) uncoded: SymbolErrors,
    pub(super) sigma: f64,
    pub(super) sigma_nominal: Option<f64>,
    pub(super) data_bits: u64,
    pub(super) residual_bytes: u64,
    pub(super) residual_bits: u64,
    pub(super) codewords: u64,
    pub(super) codewords_failed: u64,
    pub(super) status: RunStatus,
}

/// A rate as the CSV writes it: empty when there is nothing to divide by.
fn rate(num: u64, den: u64) -> String {
    if den == 0 {
        String::new()
    } else {
        crate::out::num(num as f64 / den as f64)
    }
}

impl PayloadRun {
    /// The run's CSV row (point, rep and seed first, as [`RUN_HEADER`]).
    pub(super) fn fields(&self, point: usize, rep: u32, seed: u64) -> Vec<String> {
        let u = &self.uncoded;
        let k = self.bits;
        let cell = super::cell;
        let opt = |v: Option<f64>| v.map(cell).unwrap_or_default();
        let coded_bits = u.symbols * k as u64;
        vec![
            point.to_string(),
            rep.to_string(),
            seed.to_string(),
            self.payload_seed.to_string(),
            u.symbols.to_string(),
            u.symbol_errors.to_string(),
            u.bit_errors.to_string(),
            rate(u.symbol_errors, u.symbols),
            rate(u.bit_errors, coded_bits),
            cell(self.sigma),
            opt(self.sigma_nominal),
            cell(symbol_error_rate(k, self.sigma)),
            cell(bit_error_rate_exact(k, self.sigma)),
            opt(self.sigma_nominal.map(|s| symbol_error_rate(k, s))),
            opt(self.sigma_nominal.map(|s| bit_error_rate_exact(k, s))),
            self.data_bits.to_string(),
            self.residual_bytes.to_string(),
            self.residual_bits.to_string(),
            rate(self.residual_bits, self.data_bits),
            self.codewords.to_string(),
            self.codewords_failed.to_string(),
            coded_bits.to_string(),
            self.status.as_str().to_string(),
        ]
    }
}

/// One payload run at grid point `pt` (which has `bits_per_symbol`):
/// `len` seeded random bytes sent and measured.
#[allow(clippy::too_many_arguments)]
pub(super) fn run_payload(
    key: &Params,
    sc: &Scale,
    coupling: Coupling,
    pt: &Point,
    len: u64,
    fs: f64,
    extra: Option<&ImpairSpec>,
    seed: u64,
) -> Result<PayloadRun> {
    let bits = pt
        .bits_per_symbol
        .expect("a payload run has bits per symbol");
    let params = PayloadParams::new(bits, DEFAULT_DEPTH)?;
    let pam = params.pam();
    let payload_seed = seed ^ PAYLOAD_SALT;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(payload_seed);
    let mut data = vec![0u8; len as usize];
    rng.fill_bytes(&mut data);
    let mut sent = Vec::new();
    let levels: Vec<f64> = if pt.coding {
        let mut enc = PayloadEncoder::new(params);
        let mut levels = Vec::new();
        enc.push(&data, &mut levels);
        enc.finish(&mut levels);
        // The levels are exact: deciding them gives the sent labels.
        sent.extend(levels.iter().map(|&x| pam.decide(x)));
        levels
    } else {
        uncoded_labels(&data, pam, &mut sent);
        sent.iter().map(|&l| pam.level(l)).collect()
    };
    let gain = sc.gain(pt.mask, pt.level_db, pam.rms());
    let (rec, status) = transmit(key, sc, coupling, pt, &levels, gain, fs, extra, seed)?;
    let decided: Vec<u32> = rec.iter().map(|&x| pam.decide(x)).collect();
    let uncoded = symbol_errors(&sent, &decided);
    let n = rec.len().max(1) as f64;
    let mean = rec.iter().zip(&levels).map(|(r, l)| r - l).sum::<f64>() / n;
    let var = rec
        .iter()
        .zip(&levels)
        .map(|(r, l)| (r - l - mean) * (r - l - mean))
        .sum::<f64>()
        / n;
    let (residual_bytes, residual_bits, codewords, codewords_failed) = if pt.coding {
        let r = decode_residual(params, &data, &decided);
        (r.byte_errors, r.bit_errors, r.codewords, r.codewords_failed)
    } else {
        let got = uncoded_bytes(&decided, bits, data.len());
        let (b, n) = byte_errors(&data, &got);
        (b, n, 0, 0)
    };
    Ok(PayloadRun {
        payload_seed,
        bits,
        uncoded,
        sigma: var.sqrt(),
        sigma_nominal: nominal_sigma(pam, pt.snr_masked, pt.level_db),
        data_bits: 8 * len,
        residual_bytes,
        residual_bits,
        codewords,
        codewords_failed,
        status,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_nominal_noise_follows_the_level_rule() {
        // 2 levels (RMS 1) at -30 dB under a 40 dB channel: 10 dB, sigma
        // 10^-0.5.
        let pam = Pam::new(1).unwrap();
        let s = nominal_sigma(pam, 40.0, -30.0).unwrap();
        assert!((s - 10f64.powf(-0.5)).abs() < 1e-15);
        let pam = Pam::new(4).unwrap();
        let s = nominal_sigma(pam, 60.0, -20.0).unwrap();
        assert!((s - pam.rms() * 1e-2).abs() < 1e-15);
        assert_eq!(nominal_sigma(pam, f64::INFINITY, -30.0), None);
    }

    #[test]
    fn run_columns_are_named_once() {
        for (i, c) in RUN_HEADER.iter().enumerate() {
            assert_eq!(col(c), i);
        }
        assert_eq!(RUN_HEADER[..3], super::super::RUN_HEADER[..3]);
        assert_eq!(RUN_HEADER.last(), super::super::RUN_HEADER.last());
    }
}
