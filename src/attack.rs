//! `chaomask attack`: an eavesdropper who has a transmission file but not
//! the key. Everything used here is public: the two signals (sync x2 and
//! masked s = x_k + m) and the header sent in the clear (time step per
//! sample, masked state, lead-in, message length and gain, rates).
//!
//! The attacks, each a function from the public data to a message estimate:
//!
//! - [`integration_attack`]: in a jerk system x1 = ∫x2 dt, so `s − ∫x2`
//!   is the message plus an integration constant (taken from the lead-in,
//!   where there is no message) and a slow quadrature drift (high-passed).
//! - [`differentiation_attack`]: x3 = dx2/dt, so `s − dx2/dt`.
//! - [`spectral_attack`]: high-pass s above the band where the masked
//!   state's chaos has its power, estimated from the sync signal's spectrum
//!   (|X1|² = |X2|²/ω², |X3|² = ω²|X2|²).
//! - [`fit_params`] + a receiver with the fitted key: the six parameters
//!   least-squared from the sync signal alone, the unknown integration
//!   constant found by where f must switch (x1 = 0).
//! - [`multi_start`] (`--fit-starts N`): keys drawn from a box of plausible
//!   circuit values, polished on the receiver's own sync error, until that
//!   error is at the wire's floor; finds the key where the least squares
//!   start is too far off (the default 1 kHz carrier at 16 kHz).
//!
//! Beside them: the legitimate receiver with the right key, and "no
//! attack" (s / gain itself) for scale.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use chaomask_channel::message::{MessageWriter, read_message, resample_all};
use chaomask_channel::transport::FileReceiver;
use chaomask_channel::{Endpoint, Frame, Header, MessageKind, WireFormat};
use chaomask_core::Params;
use chaomask_core::filter::Fir;
use chaomask_core::link::{Coupling, MaskState, Quant, Receiver, SlaveMap};
use chaomask_core::metrics::{Scores, StreamMetrics, bit_errors, correlation, snr_db};
use chaomask_core::text;
use clap::Args;
use rand::{RngExt, SeedableRng};

use crate::model::ModelArgs;
use crate::out::OutDir;

/// Most samples a transmission may hold (about 17 min at 16 kHz); the
/// attacks keep several full-length f64 signals in memory.
pub const MAX_SAMPLES: u64 = 1 << 24;

#[derive(Args, Debug)]
pub struct AttackArgs {
    /// The transmission: file:PATH.wav (as written by `chaomask tx --to file:...`).
    #[arg(long)]
    pub from: String,
    /// The original message (WAV or text file), for the scores.
    #[arg(long)]
    pub reference: Option<PathBuf>,
    /// The right key, for the legitimate receiver's row and to print beside
    /// the fitted parameters (the attacks never see it).
    #[command(flatten)]
    pub model: ModelArgs,
    /// Controller gain of the legitimate and the fitted-key receivers:
    /// `auto` (as `rx --beta auto`: designed for the discrete receiver map,
    /// from each receiver's own key) or a number.
    #[arg(long, default_value = "auto", allow_hyphen_values = true)]
    pub beta: String,
    /// Seed for the receivers' initial state (as `rx --seed`).
    #[arg(long, default_value_t = 2)]
    pub seed: u64,
    /// Integration attack: high-pass cut-off (Hz) that removes the
    /// quadrature's slow drift; 0 keeps only the constant from the lead-in.
    /// (With the chaos near 1 kHz the drift, not the speech, owns the band
    /// below 20 Hz: 28.2 dB with 20 Hz against 10.0 dB without.)
    #[arg(long, default_value_t = 20.0)]
    pub detrend_hz: f64,
    /// Spectral attack: keep the masked signal above the first frequency
    /// past the chaos's peak where the chaos predicted from the sync signal
    /// is this many dB under the masked signal's power.
    #[arg(long, default_value_t = 10.0)]
    pub spectral_margin_db: f64,
    /// Multi-start key search: draw up to this many keys from a box of
    /// plausible circuit values, in batches of 10, polish each batch's best
    /// `--fit-keep` on the receiver's own sync error, and stop once that
    /// error is at the wire's floor (0: off).
    #[arg(long, default_value_t = 0)]
    pub fit_starts: usize,
    /// Multi-start: how many of the best draws are polished.
    #[arg(long, default_value_t = 8)]
    pub fit_keep: usize,
    /// Multi-start: seed of the key draws.
    #[arg(long, default_value_t = 1)]
    pub fit_seed: u64,
    /// Output folder for the recovered messages.
    #[arg(long, default_value = "out/attack")]
    pub out: PathBuf,
    /// Write into an output folder that holds other files.
    #[arg(long)]
    pub force: bool,
    /// Print the report as JSON on stdout.
    #[arg(long)]
    pub json: bool,
}

/// What the eavesdropper has: the header and both signals.
pub struct Transmission {
    pub header: Header,
    pub sync: Vec<f64>,
    pub masked: Vec<f64>,
}

impl Transmission {
    pub fn mask(&self) -> Result<MaskState> {
        MaskState::from_number(self.header.masked_state).ok_or_else(|| {
            anyhow::anyhow!(
                "header names masked state {} (expected 1 or 3)",
                self.header.masked_state
            )
        })
    }

    /// The message samples (simulation rate) of a full-length residual
    /// `r ≈ gain · m`, divided by the message gain.
    pub fn message_part(&self, r: &[f64]) -> Vec<f64> {
        let lead = (self.header.lead_in as usize).min(r.len());
        let len = self.header.message_len.unwrap_or(0) as usize;
        let end = (lead + len).min(r.len());
        r[lead..end]
            .iter()
            .map(|v| v / self.header.msg_gain)
            .collect()
    }

    pub fn pairs(&self) -> Vec<[f64; 2]> {
        self.sync
            .iter()
            .zip(&self.masked)
            .map(|(&a, &b)| [a, b])
            .collect()
    }
}

/// Reads a whole transmission file into memory (bounded by [`MAX_SAMPLES`]).
pub fn read_transmission(path: &Path) -> Result<Transmission> {
    let mut rx = FileReceiver::open(path).with_context(|| format!("opening {}", path.display()))?;
    let header = match rx.recv()? {
        Some(Frame::Header(h)) => h,
        _ => bail!("{} does not start with a stream header", path.display()),
    };
    let planned = header
        .lead_in
        .saturating_add(header.message_len.unwrap_or(0));
    if planned > MAX_SAMPLES {
        bail!(
            "{} plans {planned} samples; the attack holds at most {MAX_SAMPLES} in memory (cut the message shorter)",
            path.display()
        );
    }
    let mut sync = Vec::with_capacity(planned as usize);
    let mut masked = Vec::with_capacity(planned as usize);
    while let Some(f) = rx.recv()? {
        match f {
            Frame::Header(_) => bail!("{}: a second header mid-stream", path.display()),
            Frame::End(_) => break,
            Frame::Data(d) => {
                if sync.len() as u64 + d.pairs.len() as u64 > MAX_SAMPLES {
                    bail!(
                        "{} holds more than {MAX_SAMPLES} samples, the most the attack keeps in memory",
                        path.display()
                    );
                }
                for p in &d.pairs {
                    sync.push(p[0]);
                    masked.push(p[1]);
                }
            }
        }
    }
    if sync.len() < 64 {
        bail!(
            "{} holds only {} samples; the attacks need at least 64",
            path.display(),
            sync.len()
        );
    }
    Ok(Transmission {
        header,
        sync,
        masked,
    })
}

// ---------------------------------------------------------------- numerics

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
fn fft(re: &mut [f64], im: &mut [f64]) {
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

// ---------------------------------------------------------------- attacks

/// `s − ∫x2 dt`: the constant from the lead-in's mean (no message there),
/// then a high-pass at `detrend_hz` (0: none) for the quadrature's drift.
/// Returns the message estimate (message samples, divided by the gain).
pub fn integration_attack(t: &Transmission, detrend_hz: f64) -> Result<Vec<f64>> {
    let i = integrate(&t.sync, t.header.dt);
    let mut r: Vec<f64> = t.masked.iter().zip(&i).map(|(s, v)| s - v).collect();
    let lead = (t.header.lead_in as usize).clamp(1, r.len());
    let c = r[..lead].iter().sum::<f64>() / lead as f64;
    r.iter_mut().for_each(|v| *v -= c);
    if detrend_hz > 0.0 {
        let fs = t.header.sample_rate as f64;
        let taps = ((6.0 * fs / detrend_hz) as usize).min(chaomask_core::filter::MAX_TAPS - 1);
        r = Fir::bandpass(detrend_hz, fs / 2.0, fs, taps)?.apply(&r);
    }
    Ok(t.message_part(&r))
}

/// `s − dx2/dt` (five-point difference). Message estimate.
pub fn differentiation_attack(t: &Transmission) -> Vec<f64> {
    let d = differentiate(&t.sync, t.header.dt);
    let r: Vec<f64> = t.masked.iter().zip(&d).map(|(s, v)| s - v).collect();
    t.message_part(&r)
}

/// The masked signal high-passed at `cut_hz`. Message estimate.
pub fn spectral_attack(t: &Transmission, cut_hz: f64) -> Result<Vec<f64>> {
    let fs = t.header.sample_rate as f64;
    let r = highpass(&t.masked, cut_hz, fs)?;
    Ok(t.message_part(&r))
}

fn highpass(x: &[f64], cut_hz: f64, fs: f64) -> Result<Vec<f64>> {
    if cut_hz >= fs / 2.0 {
        return Ok(vec![0.0; x.len()]);
    }
    Ok(Fir::bandpass(cut_hz, fs / 2.0, fs, 2049)?.apply(x))
}

/// `s / gain` itself.
pub fn no_attack(t: &Transmission) -> Vec<f64> {
    t.message_part(&t.masked)
}

/// A receiver with `params` (the right key, or a fitted one).
pub fn receive(t: &Transmission, params: Params, beta: Coupling, y0: [f64; 3]) -> Result<Vec<f64>> {
    let mut rx = Receiver {
        slave: SlaveMap::with_coupling(params, beta, t.header.dt, Quant::None, y0),
        mask: t.mask()?,
    };
    let pairs = t.pairs();
    let mut out = vec![0.0; pairs.len()];
    let mut e2 = vec![0.0; pairs.len()];
    rx.process_into(&pairs, &mut out, &mut e2);
    Ok(t.message_part(&out))
}

// ---------------------------------------------------------------- fit

/// Parameters fitted to a sync signal.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct Fit {
    pub params: Params,
    /// The integration constant: x1 = ∫x2 dt + offset.
    pub offset: f64,
    /// RMS of the fit's residual (in x3 units per segment).
    pub rms_residual: f64,
    /// Segments in the least squares.
    pub segments: usize,
}

/// The public signals prepared for the fit: x1 without its constant,
/// x2, and x3 = dx2/dt.
struct FitData {
    h: f64,
    i: Vec<f64>,
    x2: Vec<f64>,
    x3: Vec<f64>,
}

/// Cubic Hermite on one step: values p0, p1, slopes m0, m1 (per step).
#[derive(Clone, Copy)]
struct Hermite {
    k: [f64; 4],
}

impl Hermite {
    fn new(p0: f64, p1: f64, m0: f64, m1: f64) -> Hermite {
        Hermite {
            k: [
                p0,
                m0,
                -3.0 * p0 - 2.0 * m0 + 3.0 * p1 - m1,
                2.0 * p0 + m0 - 2.0 * p1 + m1,
            ],
        }
    }
    fn at(&self, s: f64) -> f64 {
        let k = &self.k;
        k[0] + s * (k[1] + s * (k[2] + s * k[3]))
    }
    /// ∫_0^s in step units.
    fn integral(&self, s: f64) -> f64 {
        let k = &self.k;
        s * (k[0] + s * (k[1] / 2.0 + s * (k[2] / 3.0 + s * k[3] / 4.0)))
    }
    /// A root in (0, 1) when the end values differ in sign (bisection).
    fn root(&self) -> f64 {
        let (mut lo, mut hi) = (0.0, 1.0);
        let neg_lo = self.at(0.0) < 0.0;
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if (self.at(mid) < 0.0) == neg_lo {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        0.5 * (lo + hi)
    }
}

/// One segment's regressors `[∫x1 (x1<0), t (x1<0), ∫x1 (x1≥0), t (x1≥0),
/// Δx1, Δx2]` and target `Δx3`, from `x3' = f(x1) + b x2 + c x3` integrated
/// between two samples whose difference stencils do not straddle a switch.
fn segment(d: &FitData, offset: f64, p: usize, q: usize) -> ([f64; 6], f64) {
    let h = d.h;
    let mut a = [0.0; 6];
    for n in p..q {
        let herm = Hermite::new(
            d.i[n] + offset,
            d.i[n + 1] + offset,
            h * d.x2[n],
            h * d.x2[n + 1],
        );
        let (v0, v1) = (herm.at(0.0), herm.at(1.0));
        if (v0 < 0.0) == (v1 < 0.0) {
            let (ix, side) = (h * herm.integral(1.0), if v0 < 0.0 { 0 } else { 2 });
            a[side] += ix;
            a[side + 1] += h;
        } else {
            let s = herm.root();
            let first = h * herm.integral(s);
            let second = h * (herm.integral(1.0) - herm.integral(s));
            let (s0, s1) = if v0 < 0.0 { (0, 2) } else { (2, 0) };
            a[s0] += first;
            a[s0 + 1] += h * s;
            a[s1] += second;
            a[s1 + 1] += h * (1.0 - s);
        }
    }
    a[4] = d.i[q] - d.i[p];
    a[5] = d.x2[q] - d.x2[p];
    (a, d.x3[q] - d.x3[p])
}

/// Sample indices whose five-point stencil sees x1 = i + offset on one side.
fn clean_points(d: &FitData, offset: f64) -> Vec<usize> {
    let n = d.i.len();
    let neg: Vec<bool> = d.i.iter().map(|v| v + offset < 0.0).collect();
    (3..n.saturating_sub(3))
        .filter(|&k| (k - 2..=k + 2).all(|j| neg[j] == neg[k]))
        .collect()
}

/// Solves `m θ = v` (6×6, partial pivoting); `None` if singular.
#[allow(clippy::needless_range_loop)] // row operations read clearer indexed
fn solve6(mut m: [[f64; 6]; 6], mut v: [f64; 6]) -> Option<[f64; 6]> {
    for col in 0..6 {
        let piv = (col..6).max_by(|&a, &b| m[a][col].abs().total_cmp(&m[b][col].abs()))?;
        if m[piv][col].abs() < 1e-300 {
            return None;
        }
        m.swap(col, piv);
        v.swap(col, piv);
        for r in col + 1..6 {
            let f = m[r][col] / m[col][col];
            for c in col..6 {
                m[r][c] -= f * m[col][c];
            }
            v[r] -= f * v[col];
        }
    }
    let mut x = [0.0; 6];
    for r in (0..6).rev() {
        let s: f64 = (r + 1..6).map(|c| m[r][c] * x[c]).sum();
        x[r] = (v[r] - s) / m[r][r];
    }
    Some(x)
}

/// Least squares for one offset: (θ, mean squared residual, segments).
fn fit_at(d: &FitData, offset: f64) -> Option<([f64; 6], f64, usize)> {
    let pts = clean_points(d, offset);
    let segs: Vec<([f64; 6], f64)> = pts
        .windows(2)
        .filter(|w| w[1] - w[0] <= 16)
        .map(|w| segment(d, offset, w[0], w[1]))
        .collect();
    // Both sides of the switch must be seen.
    let (neg_t, pos_t) = segs
        .iter()
        .fold((0.0, 0.0), |(a, b), (r, _)| (a + r[1], b + r[3]));
    if segs.len() < 32 || neg_t < 20.0 * d.h || pos_t < 20.0 * d.h {
        return None;
    }
    // Scale columns so the normal equations are well conditioned.
    let mut scale = [0.0f64; 6];
    for (r, _) in &segs {
        for j in 0..6 {
            scale[j] = scale[j].max(r[j].abs());
        }
    }
    if scale.contains(&0.0) {
        return None;
    }
    let mut m = [[0.0; 6]; 6];
    let mut v = [0.0; 6];
    for (r, y) in &segs {
        let z: [f64; 6] = std::array::from_fn(|j| r[j] / scale[j]);
        for a in 0..6 {
            for b in 0..6 {
                m[a][b] += z[a] * z[b];
            }
            v[a] += z[a] * y;
        }
    }
    let th = solve6(m, v)?;
    let th: [f64; 6] = std::array::from_fn(|j| th[j] / scale[j]);
    let ss: f64 = segs
        .iter()
        .map(|(r, y)| {
            let e = y - (0..6).map(|j| r[j] * th[j]).sum::<f64>();
            e * e
        })
        .sum();
    Some((th, ss / segs.len() as f64, segs.len()))
}

/// Fits `(a_neg, u_neg, a_pos, u_pos, b, c)` to a sync signal `x2` sampled
/// every `h` time units, using at most `max_samples` samples.
///
/// x3 = dx2/dt (five-point), x1 = ∫x2 dt + C with C unknown. For each C
/// the equation `x3' = f(x1) + b x2 + c x3`, integrated between samples
/// whose difference stencils do not straddle a switch (the integral of f
/// across a switch taken on a cubic Hermite through x1 and x2), is linear
/// in the six parameters. A wrong C puts the switch in the wrong place and
/// leaves a large residual: a grid over C, then a golden-section search.
pub fn fit_params(x2: &[f64], h: f64, max_samples: usize) -> Result<Fit> {
    let x2 = &x2[..x2.len().min(max_samples)];
    if x2.len() < 256 {
        bail!(
            "{} sync samples are too few to fit the oscillator",
            x2.len()
        );
    }
    let d = FitData {
        h,
        i: integrate(x2, h),
        x2: x2.to_vec(),
        x3: differentiate(x2, h),
    };
    let lo_i = d.i.iter().copied().fold(f64::INFINITY, f64::min);
    let hi_i = d.i.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    // The switch x1 = 0 must lie inside x1's range: C in (−max I, −min I).
    let (c_lo, c_hi) = (-hi_i, -lo_i);
    let cost = |c: f64| fit_at(&d, c).map(|r| r.1).unwrap_or(f64::INFINITY);
    const GRID: usize = 120;
    let grid: Vec<f64> = (1..GRID)
        .map(|k| c_lo + (c_hi - c_lo) * k as f64 / GRID as f64)
        .collect();
    let costs: Vec<f64> = grid.iter().map(|&c| cost(c)).collect();
    let best = (0..costs.len())
        .min_by(|&a, &b| costs[a].total_cmp(&costs[b]))
        .filter(|&k| costs[k].is_finite())
        .context("no integration constant gave a usable fit (is this a jerk oscillator's x2?)")?;
    let step = (c_hi - c_lo) / GRID as f64;
    let (mut a, mut b) = (grid[best] - step, grid[best] + step);
    let g = (5f64.sqrt() - 1.0) / 2.0;
    let (mut x, mut y) = (b - g * (b - a), a + g * (b - a));
    let (mut fx, mut fy) = (cost(x), cost(y));
    for _ in 0..60 {
        if fx < fy {
            b = y;
            y = x;
            fy = fx;
            x = b - g * (b - a);
            fx = cost(x);
        } else {
            a = x;
            x = y;
            fx = fy;
            y = a + g * (b - a);
            fy = cost(y);
        }
    }
    let offset = if fx < fy { x } else { y };
    let (th, ms, segments) = fit_at(&d, offset).context("the refined fit failed")?;
    Ok(Fit {
        params: Params {
            a_neg: th[0],
            u_neg: th[1],
            a_pos: th[2],
            u_pos: th[3],
            b: th[4],
            c: th[5],
        },
        offset,
        rms_residual: ms.sqrt(),
        segments,
    })
}

/// RMS of a receiver's own synchronisation error `y2 − x2` (observable
/// without the key) over the second half of the first `n` sync samples.
pub fn sync_error(
    sync: &[f64],
    dt: f64,
    params: Params,
    beta: Coupling,
    y0: [f64; 3],
    n: usize,
) -> f64 {
    let n = n.min(sync.len());
    let mut slave = SlaveMap::with_coupling(params, beta, dt, Quant::None, y0);
    let (mut acc, mut cnt) = (0.0, 0usize);
    for (k, &x2) in sync[..n].iter().enumerate() {
        if k >= n / 2 {
            let e = slave.y[1] - x2;
            acc += e * e;
            cnt += 1;
        }
        slave.step(x2);
        if !slave.y[1].is_finite() || slave.y[1].abs() > 1e6 {
            return f64::INFINITY;
        }
    }
    if cnt == 0 {
        return f64::INFINITY;
    }
    (acc / cnt as f64).sqrt()
}

fn to_vec6(p: &Params) -> [f64; 6] {
    [p.a_neg, p.u_neg, p.a_pos, p.u_pos, p.b, p.c]
}

fn from_vec6(v: &[f64; 6]) -> Params {
    Params {
        a_neg: v[0],
        u_neg: v[1],
        a_pos: v[2],
        u_pos: v[3],
        b: v[4],
        c: v[5],
    }
}

/// Nelder–Mead minimisation of `cost` from `x0` with initial steps `step`,
/// at most `evals` evaluations.
fn nelder_mead(
    cost: impl Fn(&[f64; 6]) -> f64,
    x0: [f64; 6],
    step: [f64; 6],
    evals: usize,
) -> ([f64; 6], f64) {
    let mut pts: Vec<([f64; 6], f64)> = Vec::with_capacity(7);
    pts.push((x0, cost(&x0)));
    for j in 0..6 {
        let mut x = x0;
        x[j] += step[j];
        pts.push((x, cost(&x)));
    }
    let mut used = 7;
    let lerp = |a: &[f64; 6], b: &[f64; 6], t: f64| -> [f64; 6] {
        std::array::from_fn(|j| a[j] + t * (b[j] - a[j]))
    };
    while used < evals {
        pts.sort_by(|a, b| a.1.total_cmp(&b.1));
        let worst = pts[6];
        let centroid: [f64; 6] =
            std::array::from_fn(|j| pts[..6].iter().map(|p| p.0[j]).sum::<f64>() / 6.0);
        let xr = lerp(&centroid, &worst.0, -1.0);
        let fr = cost(&xr);
        used += 1;
        if fr < pts[0].1 {
            let xe = lerp(&centroid, &worst.0, -2.0);
            let fe = cost(&xe);
            used += 1;
            pts[6] = if fe < fr { (xe, fe) } else { (xr, fr) };
        } else if fr < pts[5].1 {
            pts[6] = (xr, fr);
        } else {
            let xc = if fr < worst.1 {
                lerp(&centroid, &worst.0, -0.5)
            } else {
                lerp(&centroid, &worst.0, 0.5)
            };
            let fc = cost(&xc);
            used += 1;
            if fc < worst.1.min(fr) {
                pts[6] = (xc, fc);
            } else {
                let best = pts[0].0;
                for p in pts.iter_mut().skip(1) {
                    p.0 = lerp(&best, &p.0, 0.5);
                    p.1 = cost(&p.0);
                }
                used += 6;
            }
        }
    }
    pts.sort_by(|a, b| a.1.total_cmp(&b.1));
    pts[0]
}

/// Polishes a fitted key by minimising the sync error a receiver holding
/// it sees (Nelder–Mead, restarted with smaller simplices). Only public
/// data: the sync signal, the header's dt, the eavesdropper's own gain.
pub fn polish(
    sync: &[f64],
    dt: f64,
    start: Params,
    beta: Coupling,
    y0: [f64; 3],
    n: usize,
) -> (Params, f64) {
    polish_scales(sync, dt, start, beta, y0, n, &[1e-2, 1e-3, 1e-4, 1e-5])
}

/// [`polish`] with the given sequence of relative simplex sizes.
fn polish_scales(
    sync: &[f64],
    dt: f64,
    start: Params,
    beta: Coupling,
    y0: [f64; 3],
    n: usize,
    scales: &[f64],
) -> (Params, f64) {
    let cost = |v: &[f64; 6]| sync_error(sync, dt, from_vec6(v), beta, y0, n);
    let mut x = to_vec6(&start);
    let mut f = cost(&x);
    for &scale in scales {
        let step: [f64; 6] = std::array::from_fn(|j| scale * x[j].abs().max(0.1));
        let (xn, fx) = nelder_mead(cost, x, step, 400);
        if fx < f {
            x = xn;
            f = fx;
        }
    }
    (from_vec6(&x), f)
}

/// The box the multi-start draws keys from: what an eavesdropper who knows
/// the circuit family (not the values) would call plausible, per
/// parameter `[a_neg, u_neg, a_pos, u_pos, b, c]`.
pub const KEY_BOX: [(f64, f64); 6] = [
    (-10.0, 0.0),
    (-2.0, 2.0),
    (-2.0, 2.0),
    (-2.0, 2.0),
    (-3.0, 0.0),
    (-2.0, 0.0),
];

/// Most extra polish rounds [`multi_start`] gives its winner.
const REFINE_ROUNDS: usize = 12;

/// Simplex sizes of those rounds: the first two large enough to leave the
/// local minimum next to the key (u_neg ≈ −1.56 instead of 0.7, sync error
/// 1.4e−2) where the plain polish stops.
const REFINE_SCALES: [f64; 6] = [0.3, 0.1, 1e-2, 1e-3, 1e-4, 1e-5];

/// [`sync_error`] with a gain designed from `p` itself (`None` if none locks).
fn sync_error_designed(sync: &[f64], dt: f64, p: Params, y0: [f64; 3], n: usize) -> Option<f64> {
    let (c, _) =
        chaomask_core::link::design_coupling(&p, dt, chaomask_core::link::DESIGN_SIGMA).ok()?;
    Some(sync_error(sync, dt, p, c, y0, n))
}

/// Keys [`multi_start`] draws per batch.
pub const BATCH: usize = 10;

/// [`multi_start`] stops once the sync error is this fraction of the sync
/// signal's RMS: the true key's error is the wire's floor (6e−8 of 1.5 on
/// f32, 7e−5 on 16-bit), the nearest wrong minimum found sits at 1e−2.
pub const FOUND_REL: f64 = 1e-3;

/// What [`multi_start`] did.
#[derive(Clone, Debug, serde::Serialize)]
pub struct MultiStart {
    pub seed: u64,
    /// Most keys it would draw (`--fit-starts`).
    pub max_starts: usize,
    /// Keys drawn before it stopped.
    pub starts: usize,
    pub batches: usize,
    /// Draws whose receiver gain could not be designed (no lock, unbounded).
    pub undesignable: usize,
    /// Draws polished (per batch, the `keep` lowest sync errors).
    pub polished: usize,
    /// Whether the sync error fell to [`FOUND_REL`] of the sync RMS.
    pub found: bool,
    /// RMS of the receiver's sync error with the key found.
    pub sync_error: f64,
    pub params: Params,
    pub elapsed_s: f64,
}

/// The best key of one batch of draws: each with a gain designed from
/// itself, the `keep` lowest sync errors polished, the best polished again
/// with larger simplices while that helps. Returns (key, sync error,
/// undesignable, polished).
fn batch_best(
    sync: &[f64],
    dt: f64,
    y0: [f64; 3],
    n: usize,
    draws: &[[f64; 6]],
    keep: usize,
) -> (Params, f64, usize, usize) {
    use rayon::prelude::*;
    let scored: Vec<Option<([f64; 6], Coupling, f64)>> = draws
        .par_iter()
        .map(|v| {
            let p = from_vec6(v);
            let (c, _) =
                chaomask_core::link::design_coupling(&p, dt, chaomask_core::link::DESIGN_SIGMA)
                    .ok()?;
            Some((*v, c, sync_error(sync, dt, p, c, y0, n)))
        })
        .collect();
    let undesignable = scored.iter().filter(|s| s.is_none()).count();
    let mut ok: Vec<([f64; 6], Coupling, f64)> = scored.into_iter().flatten().collect();
    ok.sort_by(|a, b| a.2.total_cmp(&b.2));
    ok.truncate(keep);
    let pol: Vec<(Params, f64)> = ok
        .par_iter()
        .map(|(v, c, _)| {
            let (p, e) = polish(sync, dt, from_vec6(v), *c, y0, n);
            // Judge every candidate with a gain designed from itself.
            (p, sync_error_designed(sync, dt, p, y0, n).unwrap_or(e))
        })
        .collect();
    let (mut params, mut err) = pol
        .into_iter()
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap_or((from_vec6(&[0.0; 6]), f64::INFINITY));
    for _ in 0..REFINE_ROUNDS {
        if !err.is_finite() {
            break;
        }
        let Ok((c, _)) =
            chaomask_core::link::design_coupling(&params, dt, chaomask_core::link::DESIGN_SIGMA)
        else {
            break;
        };
        let (p, _) = polish_scales(sync, dt, params, c, y0, n, &REFINE_SCALES);
        let e = sync_error_designed(sync, dt, p, y0, n).unwrap_or(f64::INFINITY);
        if e >= err {
            break;
        }
        let gain = err / e;
        (params, err) = (p, e);
        if gain < 1.5 {
            break;
        }
    }
    (params, err, undesignable, ok.len())
}

/// Multi-start key search from the sync signal alone: keys drawn uniformly
/// from [`KEY_BOX`] (seeded) in batches of [`BATCH`], each batch reduced to
/// its best key by [`batch_best`], until the receiver's sync error falls to
/// [`FOUND_REL`] of the sync RMS over the same samples (the eavesdropper
/// can see that: it is the wire's floor) or `max_starts` keys are drawn.
pub fn multi_start(
    sync: &[f64],
    dt: f64,
    y0: [f64; 3],
    n: usize,
    max_starts: usize,
    keep: usize,
    seed: u64,
) -> MultiStart {
    let t0 = Instant::now();
    let n = n.min(sync.len());
    let half = &sync[n / 2..n];
    let rms = (half.iter().map(|v| v * v).sum::<f64>() / half.len().max(1) as f64).sqrt();
    let mut rng = rand::rngs::Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut ms = MultiStart {
        seed,
        max_starts,
        starts: 0,
        batches: 0,
        undesignable: 0,
        polished: 0,
        found: false,
        sync_error: f64::INFINITY,
        params: from_vec6(&[0.0; 6]),
        elapsed_s: 0.0,
    };
    while ms.starts < max_starts && !ms.found {
        let b = BATCH.min(max_starts - ms.starts);
        let draws: Vec<[f64; 6]> = (0..b)
            .map(|_| std::array::from_fn(|j| rng.random_range(KEY_BOX[j].0..KEY_BOX[j].1)))
            .collect();
        let (p, e, und, pol) = batch_best(sync, dt, y0, n, &draws, keep);
        ms.starts += b;
        ms.batches += 1;
        ms.undesignable += und;
        ms.polished += pol;
        if e < ms.sync_error {
            ms.params = p;
            ms.sync_error = e;
        }
        ms.found = ms.sync_error <= FOUND_REL * rms;
    }
    ms.elapsed_s = t0.elapsed().as_secs_f64();
    ms
}

// ---------------------------------------------------------------- command

/// One row of the report. JSON keys are stable.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct Row {
    /// Stable short id (also the output file's stem).
    pub name: String,
    /// Whether this row uses the legitimate key (only the legitimate
    /// receiver does; every attack is key-free).
    pub needs_key: bool,
    pub attack: String,
    #[serde(flatten)]
    pub scores: Scores,
    pub output: Option<String>,
    pub elapsed_s: f64,
    pub notes: Vec<String>,
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct FitReport {
    /// Least squares on the sync signal.
    pub fitted: Params,
    /// The fit after minimising the receiver's sync error.
    pub polished: Params,
    /// The legitimate key (`--key`/`--preset`), for comparison only.
    pub legitimate: Params,
    /// The integration constant found: x1 = ∫x2 dt + offset.
    pub offset: f64,
    pub rms_residual: f64,
    pub segments: usize,
    pub max_abs_error_fitted: f64,
    pub max_abs_error_polished: f64,
    /// RMS of y2 − x2 for a receiver holding each key.
    pub sync_error_fitted: f64,
    pub sync_error_polished: f64,
    pub sync_error_legitimate: f64,
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct AttackReport {
    pub from: String,
    pub kind: String,
    pub masked_state: u8,
    pub wire: String,
    pub sample_rate: u32,
    pub orig_sample_rate: u32,
    pub dt: f64,
    pub lead_in: u64,
    pub message_len: u64,
    pub msg_gain: f64,
    pub reference: Option<String>,
    pub legitimate_key: String,
    pub coupling: String,
    pub seed: u64,
    pub spectral_cut_hz: f64,
    pub spectral_margin_db: f64,
    pub detrend_hz: f64,
    pub fit: Option<FitReport>,
    pub multi_start: Option<MultiStart>,
    pub rows: Vec<Row>,
}

/// What the estimates are scored against.
enum Reference {
    None,
    Audio(Vec<f64>),
    Text(Vec<u8>),
}

fn wire_name(w: &WireFormat) -> &'static str {
    match w {
        WireFormat::F32 => "f32",
        WireFormat::F64 => "f64",
        WireFormat::Pcm16 { .. } => "pcm16",
    }
}

fn opt_f(v: Option<f64>) -> Option<f64> {
    v.filter(|x| !x.is_nan())
}

/// An estimate at the simulation rate, as audio at the original rate and
/// length.
fn to_original(t: &Transmission, est: &[f64]) -> Result<Vec<f64>> {
    let h = &t.header;
    let mut y = if h.orig_sample_rate != 0 && h.orig_sample_rate != h.sample_rate {
        resample_all(est, h.sample_rate, h.orig_sample_rate)?
    } else {
        est.to_vec()
    };
    y.resize(h.orig_len as usize, 0.0);
    Ok(y)
}

struct Scorer<'a> {
    t: &'a Transmission,
    reference: Reference,
    out: OutDir,
}

impl Scorer<'_> {
    fn score(&self, name: &str, file: &str, est: &[f64], t0: Instant) -> Result<Row> {
        let mut row = Row {
            name: file.to_string(),
            needs_key: file == "legitimate",
            attack: name.to_string(),
            ..Row::default()
        };
        match self.t.header.kind {
            MessageKind::Audio => {
                let y = to_original(self.t, est)?;
                if let Reference::Audio(r) = &self.reference {
                    row.scores = StreamMetrics::of(r, &y).scores();
                }
                let path = self.out.file(&format!("{file}.wav"));
                let rate = self.t.header.orig_sample_rate.max(1);
                let mut w = MessageWriter::create(&path, rate, 16, false, true)?;
                w.write(&y)?;
                w.finish()?;
                row.output = Some(path.display().to_string());
            }
            MessageKind::Text => {
                let sl = self.t.header.symbol_len as usize;
                if let Reference::Text(r) = &self.reference {
                    let want = text::frame_bytes(r)?;
                    let ideal = text::modulate(r, sl, 1.0)?;
                    row.scores.snr_db = opt_f(Some(snr_db(&ideal, est)));
                    row.scores.correlation = opt_f(Some(correlation(&ideal, est)));
                    let got = text::demodulate_bits(est, sl);
                    row.scores.bits = Some(want.len() as u64 * 8);
                    row.scores.bit_errors =
                        Some(bit_errors(&got[..got.len().min(want.len())], &want));
                }
                match text::demodulate(est, sl) {
                    Ok(d) => {
                        row.scores.text_crc_ok = Some(d.crc_ok);
                        let p = self.out.write(&format!("{file}.txt"), &d.payload)?;
                        row.output = Some(p.display().to_string());
                    }
                    Err(e) => {
                        row.scores.text_crc_ok = Some(false);
                        row.notes.push(format!("not decodable: {e}"));
                    }
                }
            }
        }
        row.elapsed_s = t0.elapsed().as_secs_f64();
        Ok(row)
    }
}

fn max_abs_error(fit: &Params, truth: &Params) -> f64 {
    to_vec6(fit)
        .iter()
        .zip(to_vec6(truth))
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max)
}

/// Sync samples the polish looks at: past the lead-in's lock, bounded.
fn polish_samples(h: &Header, len: usize) -> usize {
    (2 * h.lead_in as usize).clamp(4096, 60_000).min(len)
}

/// Most sync samples the parameter fit looks at.
const FIT_SAMPLES: usize = 200_000;

pub fn run(args: &AttackArgs) -> Result<()> {
    let path = match Endpoint::parse(&args.from)? {
        Endpoint::File { path } => path,
        other => bail!(
            "--from {other}: the attack reads a transmission file (file:PATH.wav); record one with `chaomask tx --to file:PATH.wav`"
        ),
    };
    if !(args.detrend_hz.is_finite() && args.detrend_hz >= 0.0) {
        bail!("--detrend-hz = {} must be 0 or positive", args.detrend_hz);
    }
    if !(args.spectral_margin_db.is_finite() && (0.0..=200.0).contains(&args.spectral_margin_db)) {
        bail!(
            "--spectral-margin-db = {} must lie between 0 and 200",
            args.spectral_margin_db
        );
    }
    let model = args.model.resolve()?;
    let t = read_transmission(&path)?;
    let h = t.header.clone();
    let mask = t.mask()?;
    let fs = h.sample_rate as f64;
    if args.detrend_hz >= fs / 2.0 {
        bail!(
            "--detrend-hz = {} must be below half the sample rate ({} Hz)",
            args.detrend_hz,
            fs / 2.0
        );
    }
    let reference = match (&args.reference, h.kind) {
        (None, _) => Reference::None,
        (Some(p), MessageKind::Audio) => {
            let (info, x) =
                read_message(p).with_context(|| format!("reading reference {}", p.display()))?;
            if info.sample_rate != h.orig_sample_rate {
                bail!(
                    "reference {} is at {} Hz but the message was sent from {} Hz",
                    p.display(),
                    info.sample_rate,
                    h.orig_sample_rate
                );
            }
            Reference::Audio(x)
        }
        (Some(p), MessageKind::Text) => Reference::Text(
            chaomask_cli::read_bounded(p, text::MAX_TEXT_BYTES as u64)?.into_bytes(),
        ),
    };
    let out = OutDir::open(&args.out, args.force)?;
    let sc = Scorer {
        t: &t,
        reference,
        out,
    };
    let mut rng = rand::rngs::Xoshiro256PlusPlus::seed_from_u64(args.seed);
    let y0: [f64; 3] = std::array::from_fn(|_| rng.random_range(-1.0..1.0));

    let mut rows = Vec::new();
    let t0 = Instant::now();
    // Each receiver's gain is designed from its own key (as `rx --beta`).
    let gain = |p: &Params| {
        chaomask_rx::resolve_coupling(&args.beta, chaomask_core::link::DESIGN_SIGMA, p, h.dt)
    };
    let beta = gain(&model.params)?;
    let est = receive(&t, model.params, beta, y0)?;
    let mut row = sc.score(
        &format!("legitimate receiver ({})", model.source),
        "legitimate",
        &est,
        t0,
    )?;
    row.notes.push("the right key".into());
    rows.push(row);

    let t0 = Instant::now();
    let mut row = sc.score("no attack (s / gain)", "no-attack", &no_attack(&t), t0)?;
    row.notes.push("for scale".into());
    rows.push(row);

    match mask {
        MaskState::X1 => {
            let t0 = Instant::now();
            let est = integration_attack(&t, args.detrend_hz)?;
            let mut row = sc.score("integration: s - int x2 dt", "integration", &est, t0)?;
            row.notes.push(if args.detrend_hz > 0.0 {
                format!(
                    "constant from the lead-in, drift high-passed at {} Hz",
                    args.detrend_hz
                )
            } else {
                "constant from the lead-in, no drift filter".into()
            });
            rows.push(row);
        }
        MaskState::X3 => {
            let t0 = Instant::now();
            let est = differentiation_attack(&t);
            let mut row = sc.score("differentiation: s - dx2/dt", "differentiation", &est, t0)?;
            row.notes.push("five-point central difference".into());
            rows.push(row);
        }
    }
    if mask == MaskState::X1 {
        let t0 = Instant::now();
        let est = crate::eavesdrop::integration6_attack(&t, 0.1);
        let mut row = sc.score(
            "integration, 6th order + quadratic detrend",
            "integration6",
            &est,
            t0,
        )?;
        row.notes
            .push("sixth-order quadrature; local quadratic trend over 0.1 s removed".into());
        rows.push(row);
    }
    for (from_sync, label, file) in [
        (true, "comb fit (fundamental from x2)", "comb-sync"),
        (
            false,
            "comb fit (from the masked signal alone)",
            "comb-masked",
        ),
    ] {
        let t0 = Instant::now();
        match crate::eavesdrop::comb_attack(&t, from_sync) {
            Ok(c) => {
                let mut row = sc.score(label, file, &c.estimate, t0)?;
                row.notes.push(format!(
                    "fundamental {:.4} Hz ({:.6} cycles per time unit), {} harmonics, explaining {:.2} % of the {} signal's AC power",
                    c.f0 * fs,
                    c.f0 / h.dt,
                    c.harmonics,
                    100.0 * c.explained,
                    if from_sync { "sync" } else { "masked" }
                ));
                rows.push(row);
            }
            Err(e) => rows.push(Row {
                name: file.into(),
                attack: label.into(),
                notes: vec![format!("comb fit failed: {e:#}")],
                ..Row::default()
            }),
        }
    }

    let t0 = Instant::now();
    let cut = chaos_band_edge(&t.sync, &t.masked, mask, h.dt, args.spectral_margin_db) * fs;
    let est = spectral_attack(&t, cut)?;
    let mut row = sc.score("spectral: high-pass s", "spectral", &est, t0)?;
    row.notes.push(format!(
        "cut {cut:.0} Hz (x{}'s chaos, predicted from the sync spectrum, {} dB under s above it)",
        mask.number(),
        args.spectral_margin_db
    ));
    if let (Reference::Audio(r), MessageKind::Audio, true) =
        (&sc.reference, h.kind, cut < h.orig_sample_rate as f64 / 2.0)
    {
        let ofs = h.orig_sample_rate as f64;
        let y = to_original(&t, &est)?;
        let rb = highpass(r, cut, ofs)?;
        let b = snr_db(&rb, &y);
        row.notes.push(format!(
            "{b:.2} dB against the reference high-passed the same way"
        ));
    }
    rows.push(row);

    let t0 = Instant::now();
    let fit_report = match fit_params(&t.sync, h.dt, FIT_SAMPLES) {
        Ok(f) => {
            // The eavesdropper designs its gain from its own fitted key.
            let fbeta = gain(&f.params).unwrap_or(beta);
            let est = receive(&t, f.params, fbeta, y0)?;
            let mut row = sc.score("parameter fit + receiver", "fitted-key", &est, t0)?;
            let err = max_abs_error(&f.params, &model.params);
            row.notes.push(format!(
                "least squares on {} sync samples; largest parameter error {err:.1e}",
                t.sync.len().min(FIT_SAMPLES)
            ));
            rows.push(row);
            let t1 = Instant::now();
            let n = polish_samples(&h, t.sync.len());
            let e_fit = sync_error(&t.sync, h.dt, f.params, fbeta, y0, n);
            let (pp, e_pol) = polish(&t.sync, h.dt, f.params, fbeta, y0, n);
            let est = receive(&t, pp, fbeta, y0)?;
            let mut row = sc.score(
                "parameter fit, polished + receiver",
                "polished-key",
                &est,
                t1,
            )?;
            let perr = max_abs_error(&pp, &model.params);
            row.notes.push(format!(
                "fit polished by minimising the receiver's own sync error ({e_fit:.1e} -> {e_pol:.1e} rms over {n} samples); largest parameter error {perr:.1e}"
            ));
            rows.push(row);
            Some(FitReport {
                fitted: f.params,
                polished: pp,
                legitimate: model.params,
                offset: f.offset,
                rms_residual: f.rms_residual,
                segments: f.segments,
                max_abs_error_fitted: err,
                max_abs_error_polished: perr,
                sync_error_fitted: e_fit,
                sync_error_polished: e_pol,
                sync_error_legitimate: sync_error(&t.sync, h.dt, model.params, beta, y0, n),
            })
        }
        Err(e) => {
            rows.push(Row {
                name: "fitted-key".into(),
                attack: "parameter fit + receiver".into(),
                notes: vec![format!("fit failed: {e:#}")],
                ..Row::default()
            });
            None
        }
    };

    let multi = if args.fit_starts > 0 {
        let t0 = Instant::now();
        let n = polish_samples(&h, t.sync.len());
        let ms = multi_start(
            &t.sync,
            h.dt,
            y0,
            n,
            args.fit_starts,
            args.fit_keep.max(1),
            args.fit_seed,
        );
        let mbeta = gain(&ms.params).unwrap_or(beta);
        let est = receive(&t, ms.params, mbeta, y0)?;
        let mut row = sc.score(
            "multi-start key search + receiver",
            "multi-start-key",
            &est,
            t0,
        )?;
        row.notes.push(format!(
            "{} of at most {} keys drawn (seed {}, {} batches, {} without a lockable gain, {} polished), {}: sync error {:.1e} rms over {n} samples; largest parameter error {:.1e}",
            ms.starts,
            ms.max_starts,
            ms.seed,
            ms.batches,
            ms.undesignable,
            ms.polished,
            if ms.found { "found" } else { "not found" },
            ms.sync_error,
            max_abs_error(&ms.params, &model.params)
        ));
        rows.push(row);
        Some(ms)
    } else {
        None
    };

    let report = AttackReport {
        from: args.from.clone(),
        kind: match h.kind {
            MessageKind::Audio => "audio".into(),
            MessageKind::Text => "text".into(),
        },
        masked_state: h.masked_state,
        wire: wire_name(&h.wire).into(),
        sample_rate: h.sample_rate,
        orig_sample_rate: h.orig_sample_rate,
        dt: h.dt,
        lead_in: h.lead_in,
        message_len: h.message_len.unwrap_or(0),
        msg_gain: h.msg_gain,
        reference: args.reference.as_ref().map(|p| p.display().to_string()),
        legitimate_key: model.source.clone(),
        coupling: beta.to_string(),
        seed: args.seed,
        spectral_cut_hz: cut,
        spectral_margin_db: args.spectral_margin_db,
        detrend_hz: args.detrend_hz,
        fit: fit_report,
        multi_start: multi,
        rows,
    };
    sc.out
        .write("attack.json", &serde_json::to_vec_pretty(&report)?)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_report(&report, &sc.out.path);
    }
    Ok(())
}

fn cell(v: Option<f64>, prec: usize) -> String {
    match v {
        Some(x) if x.is_finite() => format!("{x:.prec$}"),
        Some(x) => format!("{x}"),
        None => "-".into(),
    }
}

fn print_report(r: &AttackReport, out: &Path) {
    println!("chaomask attack <- {}", r.from);
    println!(
        "  {} under x{}, wire {}, {} Hz, dt {:.6}, lead-in {} samples, message {} samples, gain {:.4e}",
        r.kind, r.masked_state, r.wire, r.sample_rate, r.dt, r.lead_in, r.message_len, r.msg_gain
    );
    if r.reference.is_none() {
        println!("  no --reference: no scores, only the recovered messages");
    }
    println!(
        "{:<44} {:>9} {:>9} {:>8} {:>13}  notes",
        "attack", "SNR dB", "segSNR", "corr", "bit errors"
    );
    for row in &r.rows {
        let bits = match (row.scores.bit_errors, row.scores.bits) {
            (Some(e), Some(b)) => format!("{e}/{b}"),
            _ => "-".into(),
        };
        println!(
            "{:<44} {:>9} {:>9} {:>8} {:>13}  {}",
            row.attack,
            cell(row.scores.snr_db, 2),
            cell(row.scores.seg_snr_db, 2),
            cell(row.scores.correlation, 4),
            bits,
            row.notes.join("; ")
        );
    }
    if let Some(f) = &r.fit {
        println!(
            "  fitted key (integration constant {:.6}, residual rms {:.2e}, {} segments); receiver sync error rms: fitted {:.2e}, polished {:.2e}, legitimate {:.2e}",
            f.offset,
            f.rms_residual,
            f.segments,
            f.sync_error_fitted,
            f.sync_error_polished,
            f.sync_error_legitimate
        );
        println!(
            "    {:<6} {:>14} {:>14} {:>11}",
            "", "fitted", "polished", "legitimate"
        );
        let names = ["a_neg", "u_neg", "a_pos", "u_pos", "b", "c"];
        let (a, p, b) = (
            to_vec6(&f.fitted),
            to_vec6(&f.polished),
            to_vec6(&f.legitimate),
        );
        for j in 0..6 {
            println!(
                "    {:<6} {:>14.8} {:>14.8} {:>11.6}",
                names[j], a[j], p[j], b[j]
            );
        }
    }
    if let Some(m) = &r.multi_start {
        let v = to_vec6(&m.params);
        println!(
            "  multi-start key (seed {}, {} draws, {:.2} s, {}): a_neg {:.8} u_neg {:.8} a_pos {:.8} u_pos {:.8} b {:.8} c {:.8}; sync error rms {:.2e}",
            m.seed,
            m.starts,
            m.elapsed_s,
            if m.found { "found" } else { "not found" },
            v[0],
            v[1],
            v[2],
            v[3],
            v[4],
            v[5],
            m.sync_error
        );
    }
    println!("  recovered messages in {}", out.display());
}

#[cfg(test)]
mod tests {
    use super::*;
    use chaomask_core::link::MasterMap;

    #[test]
    fn quadrature_integrates_cosine_to_fourth_order() {
        let h = 0.01;
        let x: Vec<f64> = (0..4000).map(|n| (2.0 * n as f64 * h).cos()).collect();
        let i = integrate(&x, h);
        let worst = i
            .iter()
            .enumerate()
            .map(|(n, v)| (v - (2.0 * n as f64 * h).sin() / 2.0).abs())
            .fold(0.0, f64::max);
        // 11/720 h^5 |x''''| per step, 4000 steps: about 2e-9.
        assert!(worst < 5e-9, "worst error {worst:e}");
    }

    #[test]
    fn five_point_difference_matches_the_derivative() {
        let h = 0.01;
        let x: Vec<f64> = (0..2000).map(|n| (2.0 * n as f64 * h).sin()).collect();
        let d = differentiate(&x, h);
        let worst = (2..x.len() - 2)
            .map(|n| (d[n] - 2.0 * (2.0 * n as f64 * h).cos()).abs())
            .fold(0.0, f64::max);
        // h^4/30 |x^(5)| = 1.07e-8 for sin(2t) at h = 0.01.
        assert!(worst < 1.2e-8, "worst interior error {worst:e}");
        // ends are second order
        assert!((d[0] - 2.0).abs() < 1e-3 && (d[1] - 2.0).abs() < 1e-3);
    }

    #[test]
    fn fft_matches_a_direct_dft() {
        let x: Vec<f64> = (0..32).map(|n| ((n * n) as f64 * 0.37).sin()).collect();
        let (mut re, mut im) = (x.clone(), vec![0.0; 32]);
        fft(&mut re, &mut im);
        for k in 0..32 {
            let (mut a, mut b) = (0.0, 0.0);
            for (n, v) in x.iter().enumerate() {
                let w = -2.0 * std::f64::consts::PI * (k * n) as f64 / 32.0;
                a += v * w.cos();
                b += v * w.sin();
            }
            assert!((re[k] - a).abs() < 1e-9 && (im[k] - b).abs() < 1e-9);
        }
    }

    fn clean_sync(p: Params, h: f64, n: usize) -> Vec<f64> {
        let mut m = MasterMap::new(p, h, Quant::None, [0.1, 0.0, 0.0]);
        for _ in 0..(200.0 / h) as usize {
            m.step();
        }
        (0..n)
            .map(|_| {
                let v = m.x[1];
                m.step();
                v
            })
            .collect()
    }

    #[test]
    fn fit_recovers_the_papers_parameters_from_a_clean_sync_signal() {
        let h = 0.0096;
        let truth = Params::PAPER;
        let x2 = clean_sync(truth, h, 40_000);
        let fit = fit_params(&x2, h, 40_000).unwrap();
        let err = max_abs_error(&fit.params, &truth);
        assert!(err < 2e-2, "fitted {:?}, error {err:e}", fit.params);
        let y0 = [0.3, -0.2, 0.1];
        let (pol, e) = polish(
            &x2,
            h,
            fit.params,
            Coupling::Held { beta: -10.0 },
            y0,
            30_000,
        );
        let perr = max_abs_error(&pol, &truth);
        assert!(
            perr < 1e-3 && perr < err,
            "polished {pol:?}, error {perr:e}, sync error {e:e}"
        );
        assert!(e < 1e-6, "sync error {e:e}");
    }

    #[test]
    fn predicted_chaos_band_edge_lies_above_the_peak_for_a_pure_chaos_mask() {
        // Pure chaos plus a 3 kHz-ish tone: the edge falls between them.
        let h = 0.0096;
        let x2 = clean_sync(Params::PAPER, h, 1 << 15);
        let x1 = integrate(&x2, h);
        let s: Vec<f64> = x1
            .iter()
            .enumerate()
            .map(|(n, v)| v + 0.01 * (2.0 * std::f64::consts::PI * 0.2 * n as f64).sin())
            .collect();
        let edge = chaos_band_edge(&x2, &s, MaskState::X1, h, 10.0);
        assert!(edge > 1e-3 && edge < 0.2, "edge {edge}");
    }
}
