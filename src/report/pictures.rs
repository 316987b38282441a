//! The report's pictures, as PNG: a spectrogram of each signal, the chaos
//! carrier's spectrum against the message's, the waveform of the original
//! against the recovered message with the error, and the synchronisation
//! error against time. Drawn with plotters through `crate::plot` (its
//! font, colours and PNG encoder); the FFT is core's radix-2
//! `eavesdrop::fft`, which is all a 512-point spectrogram needs.

use anyhow::{Result, anyhow};
use chaomask_core::eavesdrop::{fft, power_spectrum};
use plotters::prelude::*;

use crate::plot::{Picture, Plot, Series};

/// Spectrogram frame length (samples) and the most columns drawn.
const NFFT: usize = 512;
const MAX_COLUMNS: usize = 480;
/// Dynamic range shown, dB under the strongest cell.
pub(super) const RANGE_DB: f64 = 90.0;

/// Short-time power spectrum of one signal, in dB under its strongest cell.
pub(super) struct Spectrogram {
    pub(super) title: String,
    fs: f64,
    hop: usize,
    seconds: f64,
    /// One column per frame, `NFFT / 2` bins from 0 Hz up.
    cols: Vec<Vec<f32>>,
}

impl Spectrogram {
    /// Hann frames of [`NFFT`] samples, evenly spread over `x` (at most
    /// [`MAX_COLUMNS`]), the mean of each removed.
    pub(super) fn of(title: impl Into<String>, x: &[f64], fs: f64) -> Spectrogram {
        let usable = x.len().saturating_sub(NFFT);
        let n_cols = (usable / (NFFT / 4) + 1).min(MAX_COLUMNS);
        let hop = if n_cols > 1 {
            usable / (n_cols - 1)
        } else {
            NFFT
        };
        let w: Vec<f64> = (0..NFFT)
            .map(|i| 0.5 - 0.5 * (2.0 * std::f64::consts::PI * i as f64 / NFFT as f64).cos())
            .collect();
        let (mut re, mut im) = (vec![0.0; NFFT], vec![0.0; NFFT]);
        let mut cols = Vec::with_capacity(n_cols);
        let mut peak = 0.0f64;
        for c in 0..n_cols {
            let start = c * hop;
            let frame = &x[start.min(x.len())..(start + NFFT).min(x.len())];
            let mean = frame.iter().sum::<f64>() / frame.len().max(1) as f64;
            for i in 0..NFFT {
                re[i] = frame.get(i).map_or(0.0, |v| (v - mean) * w[i]);
                im[i] = 0.0;
            }
            fft(&mut re, &mut im);
            let p: Vec<f64> = (0..NFFT / 2)
                .map(|k| re[k] * re[k] + im[k] * im[k])
                .collect();
            peak = p.iter().copied().fold(peak, f64::max);
            cols.push(p);
        }
        let floor = -RANGE_DB as f32;
        let cols = cols
            .into_iter()
            .map(|p| {
                p.into_iter()
                    .map(|v| {
                        if peak > 0.0 && v > 0.0 {
                            ((10.0 * (v / peak).log10()) as f32).max(floor)
                        } else {
                            floor
                        }
                    })
                    .collect()
            })
            .collect();
        Spectrogram {
            title: title.into(),
            fs,
            hop,
            seconds: x.len() as f64 / fs,
            cols,
        }
    }
}

/// Dark (quiet) to bright (loud): a five-stop ramp black, purple, red,
/// orange, pale yellow; `v` in [0, 1].
fn ramp(v: f64) -> RGBColor {
    const STOPS: [(f64, f64, f64); 5] = [
        (0.0, 0.0, 4.0),
        (81.0, 18.0, 124.0),
        (183.0, 55.0, 121.0),
        (252.0, 137.0, 97.0),
        (252.0, 253.0, 191.0),
    ];
    let v = v.clamp(0.0, 1.0) * (STOPS.len() - 1) as f64;
    let i = (v.floor() as usize).min(STOPS.len() - 2);
    let f = v - i as f64;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    let mix = |x: f64, y: f64| (x + (y - x) * f).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

impl Picture for Spectrogram {
    fn draw_on<DB: DrawingBackend>(
        &self,
        root: DrawingArea<DB, plotters::coord::Shift>,
    ) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        let e = |err: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("plot: {err:?}");
        root.fill(&WHITE).map_err(e)?;
        let khz = self.fs / 2000.0;
        let secs = self.seconds.max(1e-6);
        let mut chart = ChartBuilder::on(&root)
            .caption(&self.title, ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(36)
            .y_label_area_size(56)
            .build_cartesian_2d(0.0..secs, 0.0..khz)
            .map_err(e)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc("time (s)")
            .y_desc("kHz")
            .label_style(("sans-serif", 13))
            .draw()
            .map_err(e)?;
        let dt = self.hop as f64 / self.fs;
        let bin = khz / (NFFT / 2) as f64;
        let centre = NFFT as f64 / 2.0 / self.fs;
        chart
            .draw_series(self.cols.iter().enumerate().flat_map(|(c, col)| {
                let t = (c as f64 * dt + centre - dt / 2.0).max(0.0);
                let t1 = (t + dt).min(secs);
                col.iter().enumerate().map(move |(k, &db)| {
                    Rectangle::new(
                        [(t, k as f64 * bin), (t1, (k + 1) as f64 * bin)],
                        ramp(1.0 + db as f64 / RANGE_DB).filled(),
                    )
                })
            }))
            .map_err(e)?;
        root.present().map_err(e)?;
        Ok(())
    }
}

/// A dense trace drawn as one vertical stroke, from the smallest to the
/// largest value, per run of samples. (A polyline through such an
/// envelope zig-zags, and plotters' wide strokes spike at sharp corners.)
pub(super) struct Band {
    pub(super) title: String,
    pub(super) x_label: String,
    pub(super) y_label: String,
    /// Drawn in order.
    pub(super) series: Vec<BandSeries>,
    pub(super) hline: Option<(f64, String)>,
    pub(super) vline: Option<(f64, String)>,
}

/// A name, a colour and the columns `(x, low, high)`.
pub(super) type BandSeries = (String, RGBColor, Vec<(f64, f64, f64)>);

pub(super) const BLUE: RGBColor = RGBColor(31, 119, 180);
pub(super) const RED: RGBColor = RGBColor(214, 39, 40);

impl Picture for Band {
    fn draw_on<DB: DrawingBackend>(
        &self,
        root: DrawingArea<DB, plotters::coord::Shift>,
    ) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        let e = |err: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("plot: {err:?}");
        root.fill(&WHITE).map_err(e)?;
        // Only finite columns: one infinity in a trace (a receiver driven
        // to it) made plotters' tick search run forever.
        let finite =
            |&&(x, lo, hi): &&(f64, f64, f64)| x.is_finite() && lo.is_finite() && hi.is_finite();
        let cols = self.series.iter().flat_map(|s| s.2.iter()).filter(finite);
        let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for &(x, lo, hi) in cols {
            (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(lo), y1.max(hi));
        }
        if let Some((y, _)) = &self.hline
            && y.is_finite()
        {
            (y0, y1) = (y0.min(*y), y1.max(*y));
        }
        if x0 > x1 || y0 > y1 {
            (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
        }
        let pad = 0.04 * (y1 - y0).max(1e-12);
        let (y0, y1) = (y0 - pad, y1 + pad);
        let x1 = x1.max(x0 + 1e-9);
        let mut chart = ChartBuilder::on(&root)
            .caption(&self.title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(42)
            .y_label_area_size(70)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc(&self.x_label)
            .y_desc(&self.y_label)
            .label_style(("sans-serif", 14))
            .draw()
            .map_err(e)?;
        for (name, c, cols) in &self.series {
            let c = *c;
            chart
                .draw_series(
                    cols.iter()
                        .filter(finite)
                        .map(|&(x, lo, hi)| PathElement::new(vec![(x, lo), (x, hi)], c)),
                )
                .map_err(e)?
                .label(name.clone())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 16, y)], c.stroke_width(2))
                });
        }
        let grey = RGBColor(90, 90, 90);
        if let Some((y, label)) = &self.hline {
            chart
                .draw_series(LineSeries::new(vec![(x0, *y), (x1, *y)], grey))
                .map_err(e)?
                .label(label.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], grey));
        }
        if let Some((x, label)) = &self.vline {
            chart
                .draw_series(LineSeries::new(vec![(*x, y0), (*x, y1)], BLACK))
                .map_err(e)?
                .label(label.clone())
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], BLACK));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.4))
            .label_font(("sans-serif", 13))
            .draw()
            .map_err(e)?;
        root.present().map_err(e)?;
        Ok(())
    }
}

/// One panel of a [`Stack`].
pub(super) enum Panel {
    Plot(Plot),
    Band(Band),
}

/// Panels one above the other, sharing the picture's height evenly.
pub(super) struct Stack(pub(super) Vec<Panel>);

impl Picture for Stack {
    fn draw_on<DB: DrawingBackend>(
        &self,
        root: DrawingArea<DB, plotters::coord::Shift>,
    ) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        for (p, area) in self.0.iter().zip(root.split_evenly((self.0.len(), 1))) {
            match p {
                Panel::Plot(p) => p.draw_on(area)?,
                Panel::Band(b) => b.draw_on(area)?,
            }
        }
        Ok(())
    }
}

/// `x` (samples at `fs` from `t0` seconds) in at most `n` columns
/// `(time of the column's first sample, smallest, largest)`.
pub(super) fn columns(x: &[f64], fs: f64, t0: f64, n: usize) -> Vec<(f64, f64, f64)> {
    let per = x.len().div_ceil(n.max(1)).max(1);
    x.chunks(per)
        .enumerate()
        .map(|(b, c)| {
            let lo = c.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = c.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            (t0 + (b * per) as f64 / fs, lo, hi)
        })
        .collect()
}

/// Welch spectra (4096-point Hann segments) of the chaos carrier and of
/// the message as the channel carries it (times its gain), in dB on one
/// scale, 0 dB at the carrier's strongest bin. Both series must have the
/// same length, so that the two spectra are averaged alike.
pub(super) fn spectra(
    carrier: &[f64],
    message: &[f64],
    fs: f64,
    carrier_name: &str,
) -> (Plot, Vec<(f64, f64, f64)>) {
    const SEG: usize = 4096;
    let n = carrier.len().min(message.len());
    let seg = SEG.min(n.next_power_of_two() / 2).max(8);
    let pc = power_spectrum(&carrier[..n], seg);
    let pm = power_spectrum(&message[..n], seg);
    let top = pc.iter().skip(1).copied().fold(f64::MIN_POSITIVE, f64::max);
    let db = |v: f64| 10.0 * (v.max(top * 1e-20) / top).log10();
    let rows: Vec<(f64, f64, f64)> = (1..pc.len())
        .map(|k| (k as f64 * fs / seg as f64, db(pc[k]), db(pm[k])))
        .collect();
    let plot = Plot {
        title: "Chaos carrier against the message it hides".into(),
        x_label: "frequency (Hz)".into(),
        y_label: "power (dB, one scale)".into(),
        series: vec![
            Series::line(
                carrier_name.to_string(),
                rows.iter().map(|r| (r.0, r.1)).collect(),
            ),
            Series::line(
                "message x gain (as transmitted)",
                rows.iter().map(|r| (r.0, r.2)).collect(),
            ),
        ],
        y_range: Some((-140.0, 5.0)),
        ..Plot::default()
    };
    (plot, rows)
}

/// The original message against the recovered one (whole, and a 30 ms
/// window around the original's loudest sample), and the error
/// `recovered − original`, at the original rate `fs`.
pub(super) fn overlay(original: &[f64], recovered: &[f64], fs: f64, snr_db: f64) -> Stack {
    let n = original.len().min(recovered.len());
    let (o, r) = (&original[..n], &recovered[..n]);
    let err: Vec<f64> = o.iter().zip(r).map(|(a, b)| b - a).collect();
    let loud = (0..n)
        .max_by(|&a, &b| o[a].abs().total_cmp(&o[b].abs()))
        .unwrap_or(0);
    let half = ((0.015 * fs) as usize).max(1);
    let (w0, w1) = (loud.saturating_sub(half), (loud + half).min(n));
    let t0 = w0 as f64 / fs;
    let win = |x: &[f64]| -> Vec<(f64, f64)> {
        x[w0..w1]
            .iter()
            .enumerate()
            .map(|(i, v)| (t0 + i as f64 / fs, *v))
            .collect()
    };
    let rms = (err.iter().map(|v| v * v).sum::<f64>() / n.max(1) as f64).sqrt();
    let band = |title: String, y: &str, series| Band {
        title,
        x_label: "time (s)".into(),
        y_label: y.into(),
        series,
        hline: None,
        vline: None,
    };
    Stack(vec![
        Panel::Band(band(
            "Original and recovered message (they coincide)".into(),
            "amplitude",
            vec![
                ("original".into(), BLUE, columns(o, fs, 0.0, 900)),
                ("recovered".into(), RED, columns(r, fs, 0.0, 900)),
            ],
        )),
        Panel::Plot(Plot {
            title: format!(
                "30 ms around the loudest sample (t = {:.3} s)",
                loud as f64 / fs
            ),
            x_label: "time (s)".into(),
            y_label: "amplitude".into(),
            series: vec![
                Series::line("original", win(o)),
                Series::line("recovered", win(r)),
            ],
            ..Plot::default()
        }),
        Panel::Band(band(
            format!("Error: recovered - original (RMS {rms:.3e}, SNR {snr_db:.2} dB)"),
            "error",
            vec![("error".into(), BLUE, columns(&err, fs, 0.0, 900))],
        )),
    ])
}

/// Smallest |y2 − x2| drawn: an exact lock is 0.
pub(super) const E2_FLOOR: f64 = 1e-16;

/// log10 |y2 − x2| against time, with the lock threshold and the start of
/// the message: the whole transmission, and its first few lead-ins.
pub(super) fn sync_error(e2: &[f64], fs: f64, lead_in: u64, threshold: f64) -> Stack {
    let lg: Vec<f64> = e2.iter().map(|v| v.max(E2_FLOOR).log10()).collect();
    let start = (4 * lead_in as usize).max(64).min(lg.len());
    let panel = |title: String, x: &[f64]| {
        Panel::Band(Band {
            title,
            x_label: "time (s)".into(),
            y_label: "log10 |y2 - x2|".into(),
            series: vec![("|y2 - x2|".into(), BLUE, columns(x, fs, 0.0, 900))],
            hline: Some((threshold.log10(), format!("lock threshold {threshold:.1e}"))),
            vline: Some((lead_in as f64 / fs, "message starts".into())),
        })
    };
    Stack(vec![
        panel(
            "Synchronisation error |y2 - x2| of the receiver".into(),
            &lg,
        ),
        panel(
            format!(
                "The first {:.1} ms: locking in the lead-in",
                1e3 * start as f64 / fs
            ),
            &lg[..start],
        ),
    ])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_tone_lands_in_its_bin_of_the_spectrogram() {
        let fs = 16_000.0;
        // 2 kHz: bin 2000 / (16000 / 512) = 64 exactly.
        let x: Vec<f64> = (0..16_000)
            .map(|i| (2.0 * std::f64::consts::PI * 2000.0 * i as f64 / fs).sin())
            .collect();
        let s = Spectrogram::of("tone", &x, fs);
        assert!(s.cols.len() > 100 && s.cols.len() <= MAX_COLUMNS);
        for col in &s.cols {
            let best = (0..col.len())
                .max_by(|&a, &b| col[a].total_cmp(&col[b]))
                .unwrap();
            assert_eq!(best, 64);
            assert!(col[200] < -60.0, "far bin at {} dB", col[200]);
        }
    }

    #[test]
    fn columns_keep_each_runs_extremes() {
        let x: Vec<f64> = (0..1000).map(|i| ((i * 37) % 101) as f64 - 50.0).collect();
        let c = columns(&x, 1000.0, 0.5, 100);
        assert_eq!(c.len(), 100);
        assert_eq!(c[0].0, 0.5);
        assert!(c.iter().all(|&(_, lo, hi)| lo <= hi));
        let max = c.iter().map(|p| p.2).fold(f64::MIN, f64::max);
        let min = c.iter().map(|p| p.1).fold(f64::MAX, f64::min);
        assert_eq!((min, max), (-50.0, 50.0));
        assert!(c.windows(2).all(|w| w[0].0 < w[1].0));
    }

    #[test]
    fn the_ramp_runs_from_dark_to_bright() {
        let (a, b) = (ramp(0.0), ramp(1.0));
        assert!(a.0 as u32 + a.1 as u32 + a.2 as u32 <= 10);
        assert!(b.0 as u32 + b.1 as u32 + b.2 as u32 >= 690);
    }
}
