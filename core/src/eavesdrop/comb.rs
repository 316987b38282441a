//! Key-free eavesdroppers that exploit a periodic (or nearly periodic)
//! carrier and the exact relation x1' = x2 between the public sync signal
//! and the masked state:
//!
//! - **comb fit**: the carrier's fundamental is estimated (from the sync
//!   signal, or from the masked signal alone), then a harmonic series at
//!   that fundamental (every harmonic below Nyquist, and a constant) is
//!   fitted to the masked signal by least squares and removed. A periodic
//!   carrier is a line spectrum and goes away whole; a chaotic carrier's
//!   broadband remainder stays.
//! - **high-order integration**: `s − ∫x2 dt` with a sixth-order
//!   quadrature and local polynomial (Savitzky–Golay, quadratic) detrending
//!   of the integration constant and drift.

use nalgebra::{DMatrix, DVector};

use super::Recording;
use super::dsp::{integrate, power_spectrum};
use crate::error::CoreError;

type Result<T> = std::result::Result<T, CoreError>;

fn comb_error(why: String) -> CoreError {
    CoreError::OutOfRange {
        what: "comb fit".into(),
        value: f64::NAN,
        why,
    }
}

/// Phase-regression estimate of the frequency (cycles per sample) of the
/// line nearest `f_coarse`: the signal is demodulated at `f_coarse` in
/// blocks, and the slope of the unwrapped block phases gives the offset.
fn refine_line(x: &[f64], f_coarse: f64) -> f64 {
    let mut f = f_coarse;
    // Two passes: a short block first (wide capture), then a long one.
    for block in [256usize, 2048] {
        let nb = x.len() / block;
        if nb < 4 {
            continue;
        }
        let mut phases = Vec::with_capacity(nb);
        for b in 0..nb {
            let (mut re, mut im) = (0.0, 0.0);
            for i in 0..block {
                let n = b * block + i;
                let ph = -2.0 * std::f64::consts::PI * f * n as f64;
                let (s, c) = ph.sin_cos();
                re += x[n] * c;
                im += x[n] * s;
            }
            phases.push(im.atan2(re));
        }
        // Unwrap, then least-squares slope against the block centre.
        let mut un = Vec::with_capacity(nb);
        let mut acc = phases[0];
        un.push(acc);
        for w in phases.windows(2) {
            let mut d = w[1] - w[0];
            while d > std::f64::consts::PI {
                d -= 2.0 * std::f64::consts::PI;
            }
            while d < -std::f64::consts::PI {
                d += 2.0 * std::f64::consts::PI;
            }
            acc += d;
            un.push(acc);
        }
        let m = nb as f64;
        let tx: Vec<f64> = (0..nb).map(|b| (b as f64 + 0.5) * block as f64).collect();
        let (mx, my) = (tx.iter().sum::<f64>() / m, un.iter().sum::<f64>() / m);
        let (mut sxy, mut sxx) = (0.0, 0.0);
        for (t, p) in tx.iter().zip(&un) {
            sxy += (t - mx) * (p - my);
            sxx += (t - mx) * (t - mx);
        }
        f += sxy / sxx / (2.0 * std::f64::consts::PI);
    }
    f
}

/// `cos` and `sin` of `2π k f n` for `k = 1..=harmonics`, into `c` and `s`.
fn harmonics_at(f: f64, n: usize, c: &mut [f64], s: &mut [f64]) {
    let (s1, c1) = (2.0 * std::f64::consts::PI * f * n as f64).sin_cos();
    let (mut ck, mut sk) = (c1, s1);
    for k in 0..c.len() {
        c[k] = ck;
        s[k] = sk;
        (ck, sk) = (ck * c1 - sk * s1, sk * c1 + ck * s1);
    }
}

/// Least-squares fit of `a0 + Σ a_k cos(2π k f n) + b_k sin(2π k f n)` to
/// `x[fit]`; returns the fitted series over all of `x` and the fraction
/// of `x[fit]`'s power (about its mean) it explains.
pub fn fit_comb(x: &[f64], f: f64, fit: std::ops::Range<usize>) -> Result<(Vec<f64>, f64)> {
    let fit = fit.start.min(x.len())..fit.end.min(x.len());
    if !(f > 0.0 && f < 0.5) {
        return Err(comb_error(format!(
            "the fundamental {f} cycles per sample is outside (0, 0.5)"
        )));
    }
    let k = comb_harmonics(f);
    let p = 2 * k + 1;
    // Normal equations, lower triangle row by row (plain slices: this loop
    // is the attack's cost, n p^2 / 2).
    let mut g = vec![0.0; p * p];
    let mut rhs = vec![0.0; p];
    let (mut c, mut s) = (vec![0.0; k], vec![0.0; k]);
    let mut row = vec![0.0; p];
    for (n, &v) in x.iter().enumerate().take(fit.end).skip(fit.start) {
        harmonics_at(f, n, &mut c, &mut s);
        row[0] = 1.0;
        row[1..=k].copy_from_slice(&c);
        row[k + 1..].copy_from_slice(&s);
        for i in 0..p {
            let ri = row[i];
            rhs[i] += ri * v;
            let gi = &mut g[i * p..i * p + i + 1];
            for (gij, rj) in gi.iter_mut().zip(&row[..=i]) {
                *gij += ri * rj;
            }
        }
    }
    let mut gm = DMatrix::<f64>::from_fn(
        p,
        p,
        |i, j| {
            if j <= i { g[i * p + j] } else { g[j * p + i] }
        },
    );
    // A whisper of ridge: an aliased harmonic can fall within 1/n of an
    // in-band one.
    let ridge = 1e-12 * (0..p).map(|i| gm[(i, i)]).sum::<f64>() / p as f64;
    for i in 0..p {
        gm[(i, i)] += ridge;
    }
    let coef = gm
        .cholesky()
        .ok_or_else(|| {
            comb_error(format!(
                "the normal equations at {f} cycles per sample are singular"
            ))
        })?
        .solve(&DVector::from_vec(rhs));
    let mut out = vec![0.0; x.len()];
    for (n, o) in out.iter_mut().enumerate() {
        harmonics_at(f, n, &mut c, &mut s);
        let mut v = coef[0];
        for j in 0..k {
            v += coef[1 + j] * c[j] + coef[1 + k + j] * s[j];
        }
        *o = v;
    }
    let part = &x[fit.clone()];
    let mean = part.iter().sum::<f64>() / part.len() as f64;
    let total: f64 = part.iter().map(|v| (v - mean).powi(2)).sum();
    let resid: f64 = part
        .iter()
        .zip(&out[fit])
        .map(|(a, b)| (a - b).powi(2))
        .sum();
    Ok((out, 1.0 - resid / total.max(1e-300)))
}

/// Harmonics in the comb: every one below Nyquist, at most 64 (a periodic
/// carrier at the default time scale has about 30; a "fundamental" far
/// lower than that is not a line spectrum's, and more harmonics only cost
/// time). Adding the folded harmonics above Nyquist was tried: on the
/// paper's key it changed the recovery by 1 dB, so the limit is elsewhere:
/// the map's cycle is not an exact comb to better than about −60 dB.
pub fn comb_harmonics(f: f64) -> usize {
    (((0.5 / f) - 1e-9).floor().max(1.0) as usize).min(64)
}

/// Samples the comb's coefficients are fitted on (the fit costs
/// samples × harmonics²).
pub const COMB_FIT_SAMPLES: usize = 1 << 17;

/// What the comb attack found.
pub struct Comb {
    /// Fundamental (cycles per sample).
    pub f0: f64,
    /// Harmonics of `f0` in the comb.
    pub harmonics: usize,
    /// Fraction of the estimating signal's AC power the comb explains.
    pub explained: f64,
    /// Message estimate (message samples, divided by the gain).
    pub estimate: Vec<f64>,
}

/// The carrier's fundamental from `x`: the strongest line, refined by phase
/// regression, then the largest subharmonic `line / j` (j ≤ 8) whose comb
/// explains at least 99 % as much as the best one.
pub fn fundamental(x: &[f64]) -> Result<(f64, f64)> {
    let seg = 4096.min(x.len().next_power_of_two() / 2).max(256);
    let ps = power_spectrum(x, seg);
    let peak = ps
        .iter()
        .enumerate()
        .skip(2)
        .max_by(|a, b| a.1.total_cmp(b.1))
        .map(|(i, _)| i)
        .ok_or_else(|| comb_error("the signal is too short for a spectrum".into()))?;
    let line = refine_line(x, peak as f64 / seg as f64);
    // Score candidates on a bounded stretch (the comb fit is O(n K^2)).
    let probe = &x[..x.len().min(16_384)];
    let mut cands = Vec::new();
    for j in 1..=8 {
        let f = line / j as f64;
        if f * (probe.len() as f64) < 4.0 {
            break;
        }
        let (_, e) = fit_comb(probe, f, 0..probe.len())?;
        cands.push((f, e));
    }
    let best = cands.iter().map(|c| c.1).fold(f64::NEG_INFINITY, f64::max);
    let (f0, e) = cands
        .into_iter()
        .find(|c| c.1 >= 0.99 * best)
        .ok_or_else(|| comb_error("no candidate fundamental".into()))?;
    Ok((f0, e))
}

/// The comb attack: fundamental from the sync signal (`from_sync`) or from
/// the masked signal alone, comb fitted to the masked signal and removed.
pub fn comb_attack(t: &Recording, from_sync: bool) -> Result<Comb> {
    let src = if from_sync { &t.sync } else { &t.masked };
    // Skip the first quarter of the lead-in: the master may still be
    // settling onto its cycle there.
    let skip = (t.lead_in as usize / 4).min(src.len() / 4);
    let (f0, explained) = fundamental(&src[skip..])?;
    // Coefficients from a bounded stretch (hundreds of periods of a
    // carrier: plenty), removed from the whole signal.
    let (fit, _) = fit_comb(&t.masked, f0, skip..skip + COMB_FIT_SAMPLES)?;
    let r: Vec<f64> = t.masked.iter().zip(&fit).map(|(s, c)| s - c).collect();
    Ok(Comb {
        f0,
        harmonics: comb_harmonics(f0),
        explained,
        estimate: t.message_part(&r),
    })
}

/// Running integral with the sixth-order rule over each step,
/// `h/1440 (11, −93, 802, 802, −93, 11)` on `x[n−2..n+3]`, and the
/// fourth-order rule where the stencil does not fit.
pub fn integrate6(x: &[f64], h: f64) -> Vec<f64> {
    let n = x.len();
    let mut out = vec![0.0; n];
    if n < 6 {
        return integrate(x, h);
    }
    let four = integrate(x, h);
    for k in 0..n - 1 {
        let step = if k >= 2 && k + 3 < n {
            h / 1440.0
                * (11.0 * x[k - 2] - 93.0 * x[k - 1] + 802.0 * x[k] + 802.0 * x[k + 1]
                    - 93.0 * x[k + 2]
                    + 11.0 * x[k + 3])
        } else {
            four[k + 1] - four[k]
        };
        out[k + 1] = out[k] + step;
    }
    out
}

/// `x` minus its local quadratic trend: the Savitzky–Golay (quadratic)
/// smoothing over `2m + 1` samples, with the window shrunk at the ends.
pub fn detrend_quadratic(x: &[f64], m: usize) -> Vec<f64> {
    let n = x.len();
    let mut out = vec![0.0; n];
    for (i, o) in out.iter_mut().enumerate() {
        let mm = m.min(i).min(n - 1 - i);
        let trend = if mm < 2 {
            x[i]
        } else {
            let mf = mm as f64;
            let norm = (2.0 * mf - 1.0) * (2.0 * mf + 1.0) * (2.0 * mf + 3.0);
            let a = 3.0 * (3.0 * mf * mf + 3.0 * mf - 1.0);
            let mut acc = 0.0;
            for j in -(mm as i64)..=(mm as i64) {
                let c = (a - 15.0 * (j * j) as f64) / norm;
                acc += c * x[(i as i64 + j) as usize];
            }
            acc
        };
        *o = x[i] - trend;
    }
    out
}

/// `s − ∫x2 dt` by the sixth-order rule, detrended by a local quadratic
/// over `window_s` seconds. Message estimate.
pub fn integration6_attack(t: &Recording, window_s: f64) -> Vec<f64> {
    let i = integrate6(&t.sync, t.dt);
    let r: Vec<f64> = t.masked.iter().zip(&i).map(|(s, v)| s - v).collect();
    let m = ((window_s * t.sample_rate) / 2.0).round().max(2.0) as usize;
    t.message_part(&detrend_quadratic(&r, m))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn comb_removes_a_periodic_carrier_and_finds_its_fundamental() {
        // A carrier of period 63.9 samples with 6 harmonics plus a small
        // "message" tone away from the harmonics.
        let f0 = 1.0 / 63.9;
        let x: Vec<f64> = (0..50_000)
            .map(|n| {
                let t = n as f64;
                (1..=6)
                    .map(|k| {
                        (2.0 * std::f64::consts::PI * k as f64 * f0 * t + k as f64).cos() / k as f64
                    })
                    .sum::<f64>()
                    + 1e-3 * (2.0 * std::f64::consts::PI * 0.1234 * t).sin()
            })
            .collect();
        let (f, e) = fundamental(&x).unwrap();
        assert!((f - f0).abs() < 1e-8, "{f} vs {f0}");
        assert!(e > 0.999, "{e}");
        let (fit, _) = fit_comb(&x, f, 0..x.len()).unwrap();
        let resid: Vec<f64> = x.iter().zip(&fit).map(|(a, b)| a - b).collect();
        let p: f64 = resid.iter().map(|v| v * v).sum::<f64>() / resid.len() as f64;
        // What is left is the tone (power 5e-7), not the carrier (~0.7).
        assert!((p - 5e-7).abs() < 1e-7, "residual power {p}");
    }

    #[test]
    fn sixth_order_rule_beats_the_fourth_order_one() {
        let h = 0.4;
        let x: Vec<f64> = (0..400).map(|n| (0.9 * n as f64 * h).cos()).collect();
        let exact = |n: usize| (0.9 * n as f64 * h).sin() / 0.9;
        // Interior steps only (both start with low-order end rules).
        let d = |i: &[f64]| ((i[300] - i[10]) - (exact(300) - exact(10))).abs();
        let e4 = d(&integrate(&x, h));
        let e6 = d(&integrate6(&x, h));
        assert!(e6 < e4 / 5.0, "{e6} vs {e4}");
    }

    #[test]
    fn quadratic_detrend_removes_a_quadratic_and_keeps_a_tone() {
        let x: Vec<f64> = (0..5000)
            .map(|n| {
                let t = n as f64;
                1.0 + 1e-3 * t - 2e-7 * t * t + 0.01 * (0.3 * t).sin()
            })
            .collect();
        let d = detrend_quadratic(&x, 400);
        for (n, v) in d.iter().enumerate().skip(500).take(4000) {
            let tone = 0.01 * (0.3 * n as f64).sin();
            assert!((v - tone).abs() < 2e-4, "{n}: {v} vs {tone}");
        }
    }
}
