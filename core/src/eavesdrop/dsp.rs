//! Signal tools of the eavesdroppers: quadrature, differences, FFT,
//! power spectra and the band edge of the masked state's chaos.

use crate::error::CoreError;
use crate::filter::Fir;
use crate::link::MaskState;

/// Running integral of `x` sampled every `h`, `I[0] = 0`: the fourth-order
/// rule `h/24 (−x[n−1] + 13x[n] + 13x[n+1] − x[n+2])` per step, third-order
/// one-sided rules in the first and last step.
pub fn integrate(x: &[f64], h: f64) -> Vec<f64> {
    let n = x.len();
    let mut out = vec![0.0; n];
    if n < 2 {
        return out;
    }
    for k in 0..n - 1 {
        let step = if n < 3 {
            0.5 * h * (x[k] + x[k + 1])
        } else if k == 0 {
            h / 12.0 * (5.0 * x[0] + 8.0 * x[1] - x[2])
        } else if k + 2 >= n {
            h / 12.0 * (-x[k - 1] + 8.0 * x[k] + 5.0 * x[k + 1])
        } else {
            h / 24.0 * (-x[k - 1] + 13.0 * x[k] + 13.0 * x[k + 1] - x[k + 2])
        };
        out[k + 1] = out[k] + step;
    }
    out
}

/// dx/dt: the five-point central difference, second-order differences in
/// the two samples at each end.
pub fn differentiate(x: &[f64], h: f64) -> Vec<f64> {
    let n = x.len();
    let mut d = vec![0.0; n];
    if n < 3 {
        return d;
    }
    for k in 2..n.saturating_sub(2) {
        d[k] = (x[k - 2] - 8.0 * x[k - 1] + 8.0 * x[k + 1] - x[k + 2]) / (12.0 * h);
    }
    d[0] = (-3.0 * x[0] + 4.0 * x[1] - x[2]) / (2.0 * h);
    d[n - 1] = (3.0 * x[n - 1] - 4.0 * x[n - 2] + x[n - 3]) / (2.0 * h);
    if n >= 5 {
        d[1] = (x[2] - x[0]) / (2.0 * h);
        d[n - 2] = (x[n - 1] - x[n - 3]) / (2.0 * h);
    }
    d
}

/// In-place radix-2 FFT (`re.len()` a power of two).
pub fn fft(re: &mut [f64], im: &mut [f64]) {
    let n = re.len();
    debug_assert!(n.is_power_of_two() && im.len() == n);
    let mut j = 0;
    for i in 1..n {
        let mut bit = n >> 1;
        while j & bit != 0 {
            j ^= bit;
            bit >>= 1;
        }
        j |= bit;
        if i < j {
            re.swap(i, j);
            im.swap(i, j);
        }
    }
    let mut len = 2;
    while len <= n {
        let ang = -2.0 * std::f64::consts::PI / len as f64;
        for start in (0..n).step_by(len) {
            for k in 0..len / 2 {
                let (s, c) = (ang * k as f64).sin_cos();
                let (a, b) = (start + k, start + k + len / 2);
                let tr = re[b] * c - im[b] * s;
                let ti = re[b] * s + im[b] * c;
                re[b] = re[a] - tr;
                im[b] = im[a] - ti;
                re[a] += tr;
                im[a] += ti;
            }
        }
        len <<= 1;
    }
}

/// Welch power spectrum (Hann, half overlap, at most 512 segments spread
/// over the signal): `seg / 2 + 1` bins, bin `k` at `k / seg` cycles per
/// sample.
pub fn power_spectrum(x: &[f64], seg: usize) -> Vec<f64> {
    let seg = seg.next_power_of_two().max(8);
    let mut psd = vec![0.0; seg / 2 + 1];
    if x.len() < seg {
        return psd;
    }
    let starts = (x.len() - seg) / (seg / 2) + 1;
    let take = starts.min(512);
    let w: Vec<f64> = (0..seg)
        .map(|i| 0.5 - 0.5 * (2.0 * std::f64::consts::PI * i as f64 / seg as f64).cos())
        .collect();
    let (mut re, mut im) = (vec![0.0; seg], vec![0.0; seg]);
    for t in 0..take {
        let s = (t * starts / take) * (seg / 2);
        let mean = x[s..s + seg].iter().sum::<f64>() / seg as f64;
        for i in 0..seg {
            re[i] = (x[s + i] - mean) * w[i];
            im[i] = 0.0;
        }
        fft(&mut re, &mut im);
        for (k, p) in psd.iter_mut().enumerate() {
            *p += re[k] * re[k] + im[k] * im[k];
        }
    }
    psd
}

/// Where the masked state's chaos stops dominating the masked signal, in
/// cycles per sample. The chaos's spectrum there is predicted exactly from
/// the public sync signal (x1 = ∫x2 dt has |X2|²/ω², x3 = dx2/dt has
/// ω²|X2|², ω in radians per time unit from the header's dt) and compared
/// with the masked signal's: the edge is the first frequency above the
/// chaos's peak where the predicted chaos stays `margin_db` under the
/// masked signal's power. DC is left out (x1's mean is not in x2).
pub fn chaos_band_edge(
    sync: &[f64],
    masked: &[f64],
    mask: MaskState,
    dt: f64,
    margin_db: f64,
) -> f64 {
    const SEG: usize = 2048;
    let p2 = power_spectrum(sync, SEG);
    let ps = power_spectrum(masked, SEG);
    let margin = 10f64.powf(-margin_db / 10.0);
    let pred: Vec<f64> = (0..p2.len())
        .map(|k| {
            let w = 2.0 * std::f64::consts::PI * k as f64 / SEG as f64 / dt;
            match mask {
                _ if k == 0 => 0.0,
                MaskState::X1 => p2[k] / (w * w),
                MaskState::X3 => p2[k] * w * w,
            }
        })
        .collect();
    // Walk up from the chaos's peak to the first of three bins in a row
    // where the masked signal is something else (the wire's white noise
    // floor, differentiated, can rise again near Nyquist: ignore that).
    let peak = (1..pred.len())
        .max_by(|&a, &b| pred[a].total_cmp(&pred[b]))
        .unwrap_or(1);
    let clear = |k: usize| pred[k] <= margin * ps[k];
    let mut edge = pred.len();
    for k in peak + 1..pred.len().saturating_sub(2) {
        if clear(k) && clear(k + 1) && clear(k + 2) {
            edge = k;
            break;
        }
    }
    (edge as f64 / SEG as f64).min(0.5)
}

/// High-pass `x` at `cut_hz` (a 2049-tap linear-phase FIR); zero above
/// Nyquist.
pub fn highpass(x: &[f64], cut_hz: f64, fs: f64) -> Result<Vec<f64>, CoreError> {
    if cut_hz >= fs / 2.0 {
        return Ok(vec![0.0; x.len()]);
    }
    Ok(Fir::bandpass(cut_hz, fs / 2.0, fs, 2049)?.apply(x))
}
