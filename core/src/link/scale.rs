//! The link's time scale (the chaos's spectral peak placed at a carrier
//! frequency), the attractor's statistics through the link's own map, and
//! the full scales of the two signals on a bounded wire.

use super::MaskState;
use crate::error::CoreError;
use crate::params::Params;
use crate::stepper::rk4_step;
use crate::system::Jerk;

/// Headroom of every full scale over the attractor's range (25 %).
pub const HEADROOM: f64 = 1.25;

/// How the two channel signals map onto a bounded wire (16-bit file,
/// `--impair quantize`, a sound card): the sync signal on `±sync`, the
/// masked one on `masked_center ± masked`; each the attractor's range with
/// [`HEADROOM`], and the masked one also the message's peak. The one place
/// these scales are computed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FullScale {
    /// Full scale of the sync signal x2 around 0, with headroom.
    pub sync: f64,
    /// Centre of the masked signal's range.
    pub masked_center: f64,
    /// Half-range of the masked signal around `masked_center`: the
    /// attractor's with headroom, plus the message's peak.
    pub masked: f64,
}

impl FullScale {
    /// From the attractor's statistics, the masked state and the peak of
    /// the message as sent (gain × peak).
    pub fn of(stats: &AttractorStats, mask: MaskState, msg_peak: f64) -> FullScale {
        let k = mask.index();
        FullScale {
            sync: HEADROOM * stats.max[1].abs().max(stats.min[1].abs()),
            masked_center: 0.5 * (stats.max[k] + stats.min[k]),
            masked: HEADROOM * 0.5 * (stats.max[k] - stats.min[k]) + msg_peak,
        }
    }
}

/// Statistics of the attractor seen through the link's own map.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct AttractorStats {
    /// Mean of x1, x2, x3.
    pub mean: [f64; 3],
    /// Standard deviation of x1, x2, x3.
    pub std: [f64; 3],
    /// RMS of x1, x2, x3.
    pub rms: [f64; 3],
    /// Smallest x1, x2, x3 seen.
    pub min: [f64; 3],
    /// Largest x1, x2, x3 seen.
    pub max: [f64; 3],
}

impl AttractorStats {
    /// Run the free map for `transient` then `duration` time units.
    pub fn measure(
        p: &Params,
        h: f64,
        x0: [f64; 3],
        transient: f64,
        duration: f64,
    ) -> Result<AttractorStats, CoreError> {
        let mut x = x0;
        crate::lyapunov::settle(p, &mut x, h, transient)?;
        let sys = Jerk::free(*p);
        let n = (duration / h).round().max(1.0) as usize;
        let (mut s1, mut s2) = ([0.0; 3], [0.0; 3]);
        let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        for _ in 0..n {
            rk4_step(&sys, &mut x, h);
            for i in 0..3 {
                s1[i] += x[i];
                s2[i] += x[i] * x[i];
                lo[i] = lo[i].min(x[i]);
                hi[i] = hi[i].max(x[i]);
            }
        }
        let nf = n as f64;
        let mean = s1.map(|v| v / nf);
        let rms = s2.map(|v| (v / nf).sqrt());
        let std = [0, 1, 2].map(|i| (s2[i] / nf - mean[i] * mean[i]).max(0.0).sqrt());
        if rms
            .iter()
            .any(|v| !v.is_finite() || *v > crate::lyapunov::DIVERGENCE_NORM)
        {
            return Err(CoreError::Diverged {
                t: transient + duration,
                norm: rms[0],
            });
        }
        Ok(AttractorStats {
            mean,
            std,
            rms,
            min: lo,
            max: hi,
        })
    }
}

/// The frequency of x2 (cycles per time unit) a link places at its
/// carrier: x2's RMS frequency, `sqrt(-b) / (2 pi)`.
///
/// It is exact on every bounded orbit of the family, periodic or chaotic,
/// with no spectrum to estimate: time averages of derivatives of bounded
/// functions vanish, so `<x2 x3> = <x2 x2'> = 0` and
/// `<x2 f(x1)> = <d F(x1) / dt> = 0` (F an antiderivative of f); then
/// `x3' = f(x1) + b x2 + c x3` times x2 gives `-<x3^2> = b <x2^2>`, and
/// `std(x2') / std(x2) = sqrt(-b)`. So the time scale depends on b alone
/// and does not jump when the key changes at the rounding level (a
/// spectral peak does: the default key's x2 spectrum has two peaks of
/// nearly equal power, 0.124 and 0.186). A key file may set its own
/// (`carrier_nu`). `b >= 0` has no bounded oscillation (`<x3^2> >= 0`).
pub fn rms_frequency(p: &Params) -> Result<f64, CoreError> {
    if !(p.b.is_finite() && p.b < 0.0) {
        return Err(CoreError::OutOfRange {
            what: "parameter b".into(),
            value: p.b,
            why: "must be negative: x2's RMS frequency is sqrt(-b) / (2 pi), and b >= 0 has no bounded oscillation".into(),
        });
    }
    Ok((-p.b).sqrt() / (2.0 * std::f64::consts::PI))
}

/// Spectral peak of x2 in cycles per time unit: averaged, Hann-windowed
/// periodograms evaluated on a frequency grid (Goertzel), no FFT crate.
/// For description only (a peak's argmax jumps between nearly equal
/// peaks); the link's time scale is [`rms_frequency`].
pub fn peak_frequency(p: &Params, x0: [f64; 3]) -> Result<f64, CoreError> {
    let h = 0.05;
    let mut x = x0;
    crate::lyapunov::settle(p, &mut x, 0.01, 200.0)?;
    let sys = Jerk::free(*p);
    let seg = 4096usize; // 204.8 time units per segment
    let segs = 8;
    let mut data = Vec::with_capacity(seg * segs);
    for _ in 0..seg * segs {
        // four RK4 sub-steps per sample for accuracy
        for _ in 0..4 {
            rk4_step(&sys, &mut x, h / 4.0);
        }
        data.push(x[1]);
    }
    let window: Vec<f64> = (0..seg)
        .map(|i| 0.5 - 0.5 * (2.0 * std::f64::consts::PI * i as f64 / seg as f64).cos())
        .collect();
    let (f_lo, f_hi, nf) = (0.01, 1.0, 400usize);
    let mut best = (0.0, f64::NEG_INFINITY);
    for j in 0..nf {
        let f = f_lo + (f_hi - f_lo) * j as f64 / (nf - 1) as f64;
        let w = 2.0 * std::f64::consts::PI * f * h;
        let coeff = 2.0 * w.cos();
        let mut power = 0.0;
        for s in 0..segs {
            let (mut s1, mut s2) = (0.0, 0.0);
            for (i, v) in data[s * seg..(s + 1) * seg].iter().enumerate() {
                let s0 = v * window[i] + coeff * s1 - s2;
                s2 = s1;
                s1 = s0;
            }
            power += s1 * s1 + s2 * s2 - coeff * s1 * s2;
        }
        if power > best.1 {
            best = (f, power);
        }
    }
    Ok(best.0)
}

/// Smallest time step (time units per sample) a link may use: below it
/// the receiver's design and lock analysis, which run a fixed span of
/// time units, would cost more than `5e6` steps.
pub const MIN_DT: f64 = 1e-3;
/// Time steps must stay below this (the propagator's and the map
/// classification's range).
pub const MAX_DT: f64 = 1.0;

/// Whether `dt` is a time step a link may use: `MIN_DT <= dt < MAX_DT`.
pub fn dt_in_range(dt: f64) -> bool {
    (MIN_DT..MAX_DT).contains(&dt)
}

/// Time units per sample that put x2's frequency `nu_peak` (cycles per
/// time unit; [`rms_frequency`] unless the key sets one) at `carrier_hz`
/// for a sample clock `fs`: it lies at `nu_peak * dt * fs` Hz, so
/// `dt = carrier_hz / (nu_peak * fs)`.
pub fn dt_for_carrier(nu_peak: f64, carrier_hz: f64, fs: f64) -> Result<f64, CoreError> {
    if !(carrier_hz.is_finite() && carrier_hz > 0.0 && carrier_hz < fs / 2.0) {
        return Err(CoreError::OutOfRange {
            what: "carrier frequency (Hz)".into(),
            value: carrier_hz,
            why: format!("must lie in (0, {}) for a {fs} Hz sample clock", fs / 2.0),
        });
    }
    if !(nu_peak.is_finite() && nu_peak > 0.0) {
        return Err(CoreError::OutOfRange {
            what: "carrier frequency of x2 (cycles per time unit)".into(),
            value: nu_peak,
            why: "must be positive".into(),
        });
    }
    let dt = carrier_hz / (nu_peak * fs);
    if !dt_in_range(dt) {
        let (lo, hi) = (MIN_DT * nu_peak * fs, (MAX_DT * nu_peak * fs).min(fs / 2.0));
        return Err(CoreError::OutOfRange {
            what: "carrier frequency (Hz)".into(),
            value: carrier_hz,
            why: format!(
                "gives {dt:.3e} time units per sample at {fs} Hz, outside [{MIN_DT}, {MAX_DT}); use a carrier between {lo:.1} and {hi:.1} Hz"
            ),
        });
    }
    Ok(dt)
}
