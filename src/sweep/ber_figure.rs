//! A payload sweep's picture: two panels side by side, bit error rate on a
//! log scale against the first numeric axis other than bits per symbol
//! (the channel SNR, usually). Left: the uncoded (hard-decision) rate per
//! series, the Gray M-PAM theory at the nominal noise dashed on top, one
//! curve per bits per symbol. Right: the residual rate after decoding.
//! A rate of zero cannot sit on a log axis: it is drawn on a floor line
//! below every measurable rate, and the legend says so and how many bits
//! it is zero in.

use anyhow::Result;
use chaomask_core::payload::Pam;
use chaomask_core::payload::theory::bit_error_rate_exact;
use plotters::prelude::{DrawingArea, DrawingBackend};

use crate::out::OutDir;
use crate::plot::{Picture, Plot, Series, save_svg_png};

use super::figure::{LogX, XScale, quantity, value_text, x_scale};
use super::grid::{Axis, Value};
use super::payload::nominal_sigma;
use super::payload_out::PayloadSummary;

/// Panels side by side, sharing the picture's width evenly.
struct Row(Vec<Plot>);

impl Picture for Row {
    fn draw_on<DB: DrawingBackend>(
        &self,
        root: DrawingArea<DB, plotters::coord::Shift>,
    ) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        for (p, area) in self.0.iter().zip(root.split_evenly((1, self.0.len()))) {
            p.draw_on(area)?;
        }
        Ok(())
    }
}

/// A theory curve's bits per symbol and masking level (as the grid
/// writes it; empty when the level is not swept).
type TheoryKey = (u8, String);

/// Tick labels of a log10 axis: `1e-4`, `1`, or `3.2e-5` between decades.
fn pow10_label(v: &f64) -> String {
    let r = v.round();
    if (v - r).abs() < 1e-6 {
        if r == 0.0 {
            "1".into()
        } else {
            format!("1e{}", r as i64)
        }
    } else {
        format!("{:.1e}", 10f64.powf(*v))
    }
}

/// The axis on x: the first numeric one that is not bits per symbol
/// (that one labels the series), else bits per symbol itself.
pub(super) fn payload_x_axis(axes: &[Axis]) -> Option<&Axis> {
    let numeric = |a: &&Axis| matches!(a.values[0], Value::Num(_));
    axes.iter()
        .filter(numeric)
        .find(|a| a.name != "bits_per_symbol")
        .or_else(|| axes.iter().find(|a| a.name == "bits_per_symbol"))
}

/// A measured rate (`errors` in `bits`) as log10, or the floor for zero.
fn log_rate(errors: u64, bits: u64, floor: f64) -> f64 {
    if bits == 0 {
        f64::NAN
    } else if errors == 0 {
        floor
    } else {
        (errors as f64 / bits as f64).log10()
    }
}

pub(super) fn plot(
    out: &OutDir,
    axes: &[Axis],
    summary: &[PayloadSummary],
    req: LogX,
) -> Result<()> {
    let Some(xa) = payload_x_axis(axes) else {
        return Ok(());
    };
    let scale = x_scale(Some(xa), req)?;
    if scale == XScale::LogAbs {
        anyhow::bail!(
            "--log-x: a payload sweep's x axis `{}` must be positive",
            xa.name
        );
    }
    let x = |s: &PayloadSummary| s.values[xa.name].parse::<f64>().unwrap_or(f64::NAN);
    let mut groups: Vec<(String, Vec<&PayloadSummary>)> = Vec::new();
    for s in summary {
        let key = axes
            .iter()
            .filter(|a| a.name != xa.name)
            .map(|a| value_text(a.name, &s.values[a.name]))
            .collect::<Vec<_>>()
            .join(", ");
        match groups.iter_mut().find(|g| g.0 == key) {
            Some(g) => g.1.push(s),
            None => groups.push((key, vec![s])),
        }
    }
    // Below every measurable rate: a third of one error in the most bits
    // any point counted, rounded down to a tenth of a decade.
    let most = summary
        .iter()
        .map(|s| s.coded_bits.max(s.data_bits))
        .max()
        .unwrap_or(1)
        .max(1);
    let floor = ((0.3 / most as f64).log10() * 10.0).floor() / 10.0;
    let zero_line = |zeros: Option<u64>| -> Vec<(f64, String)> {
        zeros
            .map(|n| {
                vec![(
                    floor,
                    format!("0 errors (in at least {n} bits a point) are drawn on this line"),
                )]
            })
            .unwrap_or_default()
    };
    let label = |name: &str| {
        if name.is_empty() {
            "measured".to_string()
        } else {
            name.to_string()
        }
    };
    let mut raw = Vec::new();
    let mut residual = Vec::new();
    let (mut raw_zero, mut res_zero): (Option<u64>, Option<u64>) = (None, None);
    for (name, pts) in &groups {
        raw.push(Series::line_points(
            label(name),
            pts.iter()
                .map(|p| (x(p), log_rate(p.bit_errors, p.coded_bits, floor)))
                .collect(),
        ));
        residual.push(Series::line_points(
            label(name),
            pts.iter()
                .map(|p| (x(p), log_rate(p.residual_bit_errors, p.data_bits, floor)))
                .collect(),
        ));
        for p in pts {
            if p.bit_errors == 0 && p.coded_bits > 0 {
                raw_zero = Some(raw_zero.map_or(p.coded_bits, |n| n.min(p.coded_bits)));
            }
            if p.residual_bit_errors == 0 && p.data_bits > 0 {
                res_zero = Some(res_zero.map_or(p.data_bits, |n| n.min(p.data_bits)));
            }
        }
    }
    // The theory at the nominal noise, one curve per bits per symbol and
    // masking level: smooth when x is the masked channel's SNR, else
    // through the points.
    let snr_x = matches!(xa.name, "snr_masked" | "snr_both");
    let mut curves: Vec<(TheoryKey, Vec<(f64, f64)>)> = Vec::new();
    for s in summary {
        let level = s.values.get("level_db").cloned().unwrap_or_default();
        let key = (s.bits_per_symbol, level);
        if !curves.iter().any(|c| c.0 == key) {
            curves.push((key, Vec::new()));
        }
    }
    let xs: Vec<f64> = summary.iter().map(x).filter(|v| v.is_finite()).collect();
    let (x0, x1) = xs
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    for ((bits, level), pts) in curves.iter_mut() {
        let pam = Pam::new(*bits)?;
        let level_db: f64 = level.parse().unwrap_or(-30.0);
        if snr_x && x1 > x0 {
            for i in 0..=400 {
                let snr = x0 + (x1 - x0) * i as f64 / 400.0;
                if let Some(sg) = nominal_sigma(pam, snr, level_db) {
                    pts.push((snr, bit_error_rate_exact(*bits, sg).log10()));
                }
            }
        } else {
            pts.extend(
                summary
                    .iter()
                    .filter(|s| {
                        s.bits_per_symbol == *bits
                            && s.values.get("level_db").cloned().unwrap_or_default() == *level
                    })
                    .filter_map(|s| s.theory_ber_nominal.map(|t| (x(s), t.log10()))),
            );
            pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        }
        pts.retain(|p| p.1 >= floor);
    }
    let several_levels = axes.iter().any(|a| a.name == "level_db");
    for ((bits, level), pts) in curves {
        if pts.is_empty() {
            continue;
        }
        let mut name = format!(
            "M-PAM theory at the nominal noise, {}",
            value_text("bits_per_symbol", &bits.to_string())
        );
        if several_levels {
            name.push_str(&format!(", masking {level} dB"));
        }
        raw.push(Series::theory(name, pts));
    }
    let (q, unit) = quantity(xa.name);
    let x_label = if scale == XScale::Log {
        format!("{q}{unit}, log scale")
    } else {
        format!("{q}{unit}")
    };
    let panel = |title: String, series: Vec<Series>, zeros: Option<u64>| Plot {
        title,
        x_label: x_label.clone(),
        y_label: "bit error rate (log scale)".into(),
        series,
        hlines: zero_line(zeros),
        log_x: scale == XScale::Log,
        // Up to a rate of 1, fixed: the legend finds an empty corner
        // (low SNR, low rate) rather than stretching the log axis.
        y_range: Some((floor - 0.3, 0.05)),
        y_fmt: Some(pow10_label),
        ..Plot::default()
    };
    let row = Row(vec![
        panel(format!("Uncoded bit error rate vs {q}"), raw, raw_zero),
        panel(
            "Residual bit error rate after decoding".to_string(),
            residual,
            res_zero,
        ),
    ]);
    save_svg_png(&row, out, "sweep", (1600, 640))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sweep::grid::parse_axis;

    #[test]
    fn the_x_axis_is_the_snr_not_the_bits() {
        let axes = vec![
            parse_axis("bits_per_symbol=1,2").unwrap(),
            parse_axis("coding=on,off").unwrap(),
            parse_axis("snr_masked=30:40:5").unwrap(),
        ];
        assert_eq!(payload_x_axis(&axes).unwrap().name, "snr_masked");
        assert_eq!(payload_x_axis(&axes[..2]).unwrap().name, "bits_per_symbol");
    }

    #[test]
    fn zero_sits_on_the_floor_and_ticks_read_as_rates() {
        assert_eq!(log_rate(0, 1000, -4.0), -4.0);
        assert_eq!(log_rate(1, 1000, -4.0), -3.0);
        assert!(log_rate(0, 0, -4.0).is_nan());
        assert_eq!(pow10_label(&-5.0), "1e-5");
        assert_eq!(pow10_label(&0.0), "1");
        assert_eq!(pow10_label(&-4.5), "3.2e-5");
    }
}
