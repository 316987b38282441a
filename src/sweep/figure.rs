//! The sweep's picture: recovered SNR against the first numeric axis, one
//! series per combination of the other axes, the additive-noise theory
//! dashed on top; axes and legend in words with units; a log x axis for
//! key errors and geometric grids (`--log-x`).

use anyhow::{Result, bail};

use crate::out::OutDir;
use crate::plot::{Plot, Series};

use super::grid::{Axis, Value};
use super::output::PointSummary;

/// `--log-x`: a log x axis always (`on`, the flag alone), never (`off`),
/// or (`auto`, the default) for a key-error axis with positive values and
/// for any geometrically spaced grid.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum LogX {
    #[default]
    Auto,
    On,
    Off,
}

/// How the x axis is drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum XScale {
    Linear,
    Log,
    /// A key error of both signs on a log axis: |error|, the negative
    /// errors as series of their own.
    LogAbs,
}

/// The axis the plot puts on x: the first numeric one.
pub(super) fn x_axis(axes: &[Axis]) -> Option<&Axis> {
    axes.iter().find(|a| matches!(a.values[0], Value::Num(_)))
}

/// Whether the finite values are at least three positive numbers with one
/// common ratio (other than 1) in the order given, as `1e-6,1e-5,...` or
/// `1,2,4,8`.
pub(super) fn geometric(values: &[f64]) -> bool {
    let v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.len() < 3 || v.iter().any(|&x| x <= 0.0) {
        return false;
    }
    let r = v[1] / v[0];
    (r - 1.0).abs() > 1e-9 && v.windows(2).all(|w| ((w[1] / w[0]) / r - 1.0).abs() < 1e-6)
}

/// Decide the x scale for `axis` (see [`LogX`]); an explicit `--log-x`
/// the values cannot honour is an error, before anything runs. A key error
/// (`mismatch`) of both signs is drawn as |error| with the sign in the
/// legend; 0 cannot be shown on a log axis and is refused.
pub(super) fn x_scale(axis: Option<&Axis>, req: LogX) -> Result<XScale> {
    let Some(axis) = axis else {
        if req == LogX::On {
            bail!("--log-x: the grid has no numeric axis to put on x");
        }
        return Ok(XScale::Linear);
    };
    let v: Vec<f64> = axis
        .values
        .iter()
        .map(Value::num)
        .filter(|x| x.is_finite())
        .collect();
    let positive = !v.is_empty() && v.iter().all(|&x| x > 0.0);
    let key = axis.name == "mismatch";
    match req {
        LogX::Off => Ok(XScale::Linear),
        LogX::Auto if positive && (key || geometric(&v)) => Ok(XScale::Log),
        LogX::Auto => Ok(XScale::Linear),
        LogX::On if positive => Ok(XScale::Log),
        LogX::On if key && v.contains(&0.0) => bail!(
            "--log-x: the key error axis `mismatch` has the value 0, which a log axis cannot show (leave 0 out of the grid, or drop --log-x)"
        ),
        LogX::On => match v.iter().copied().find(|&x| x <= 0.0) {
            Some(_) if key => Ok(XScale::LogAbs),
            Some(x) => bail!(
                "--log-x: the x axis `{}` has the value {x}; a log axis needs positive values (drop --log-x)",
                axis.name
            ),
            None => bail!("--log-x: the x axis `{}` has no finite values", axis.name),
        },
    }
}

/// An axis as a quantity and its unit suffix, for labels and titles.
pub(super) fn quantity(name: &str) -> (&'static str, &'static str) {
    match name {
        "snr_masked" => ("channel SNR on the masked signal", " (dB)"),
        "snr_sync" => ("channel SNR on the sync signal", " (dB)"),
        "snr_both" => ("channel SNR on both signals", " (dB)"),
        "beta" => ("coupling gain beta", ""),
        "level_db" => ("masking level", " (dB)"),
        "bits" => ("quantisation", " (bits)"),
        "mismatch" => ("relative key error", ""),
        "carrier_hz" => ("carrier frequency", " (Hz)"),
        "bits_per_symbol" => ("bits per PAM symbol", ""),
        _ => ("value", ""),
    }
}

/// One axis value as legend text: `sync SNR 40 dB`, `f64 wire`, `right key`.
pub(super) fn value_text(name: &str, v: &str) -> String {
    let inf = v == "inf";
    match name {
        "snr_masked" if inf => "no noise on the masked signal".into(),
        "snr_masked" => format!("masked-signal SNR {v} dB"),
        "snr_sync" if inf => "no noise on the sync signal".into(),
        "snr_sync" => format!("sync SNR {v} dB"),
        "snr_both" if inf => "no channel noise".into(),
        "snr_both" => format!("channel SNR {v} dB"),
        "beta" => format!("beta {v}"),
        "level_db" => format!("masking {v} dB"),
        "mask" => format!("mask {v}"),
        "bits" => format!("{v}-bit quantisation"),
        "mismatch" if v.parse::<f64>() == Ok(0.0) => "right key".into(),
        "mismatch" => format!("key error {v}"),
        "mismatch_param" => format!("error in {v}"),
        "carrier_hz" => format!("carrier {v} Hz"),
        "wire" => format!("{v} wire"),
        "bits_per_symbol" if v == "1" => "1 bit/symbol".into(),
        "bits_per_symbol" => format!("{v} bits/symbol"),
        "coding" if v == "on" => "RS(255,223) coded".into(),
        "coding" => "no code".into(),
        _ => format!("{name} {v}"),
    }
}

pub(super) fn plot(out: &OutDir, axes: &[Axis], summary: &[PointSummary], req: LogX) -> Result<()> {
    let Some(xa) = x_axis(axes) else {
        return Ok(());
    };
    let scale = x_scale(Some(xa), req)?;
    let xnum = |s: &PointSummary| s.values[xa.name].parse::<f64>().unwrap_or(f64::NAN);
    // One series per combination of the other axes (and, for |error|, per
    // sign), in the grid's order.
    let mut groups: Vec<(String, Vec<&PointSummary>)> = Vec::new();
    for s in summary {
        let mut words: Vec<String> = axes
            .iter()
            .filter(|a| a.name != xa.name)
            .map(|a| value_text(a.name, &s.values[a.name]))
            .collect();
        if scale == XScale::LogAbs {
            words.push(
                if xnum(s) < 0.0 {
                    "key error < 0"
                } else {
                    "key error > 0"
                }
                .into(),
            );
        }
        let key = words.join(", ");
        match groups.iter_mut().find(|g| g.0 == key) {
            Some(g) => g.1.push(s),
            None => groups.push((key, vec![s])),
        }
    }
    let x = |s: &PointSummary| {
        let v = xnum(s);
        if scale == XScale::LogAbs { v.abs() } else { v }
    };
    let mut series = Vec::new();
    for (name, pts) in &groups {
        let label = if name.is_empty() {
            "measured (mean, 95% CI)".to_string()
        } else {
            name.clone()
        };
        let mut s = Series::line_points(label, pts.iter().map(|p| (x(p), p.snr_mean_db)).collect());
        s.errors = pts
            .iter()
            .map(|p| {
                (
                    x(p),
                    p.snr_mean_db - p.snr_ci95_db,
                    p.snr_mean_db + p.snr_ci95_db,
                )
            })
            .collect();
        series.push(s);
        if pts.iter().any(|p| p.postfilter_mean_db.is_finite()) {
            let label = if name.is_empty() {
                "post-filtered".to_string()
            } else {
                format!("{name}, post-filtered")
            };
            series.push(Series::line_points(
                label,
                pts.iter().map(|p| (x(p), p.postfilter_mean_db)).collect(),
            ));
        }
    }
    // The theory depends on the channel SNR and the masking level only;
    // drawn dashed above the measured points, which sit on it.
    let mut theory: Vec<(f64, f64)> = summary
        .iter()
        .filter_map(|s| s.theory_db.map(|t| (x(s), t)))
        .collect();
    if !theory.is_empty() && !axes.iter().any(|a| a.name == "level_db") {
        theory.sort_by(|a, b| a.0.total_cmp(&b.0));
        theory.dedup_by(|a, b| a.0 == b.0);
        series.push(Series::theory(
            "theory: channel SNR + masking level (noise on the masked signal only)",
            theory,
        ));
    }
    let (q, unit) = quantity(xa.name);
    let x_label = if scale == XScale::LogAbs {
        format!("|{q}|{unit}, log scale")
    } else if scale == XScale::Log {
        format!("{q}{unit}, log scale")
    } else {
        format!("{q}{unit}")
    };
    Plot {
        title: format!("Recovered SNR vs {q}"),
        x_label,
        y_label: "recovered SNR (dB)".into(),
        series,
        log_x: scale != XScale::Linear,
        ..Plot::default()
    }
    .save(out, "sweep")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sweep::grid::parse_axis;

    fn scale(axis: &str, req: LogX) -> Result<XScale> {
        let a = parse_axis(axis).unwrap();
        x_scale(Some(&a), req)
    }

    #[test]
    fn key_error_and_geometric_axes_get_a_log_axis_by_default() {
        use XScale::*;
        let auto = LogX::Auto;
        assert_eq!(
            scale("mismatch=0.000001,0.00001,0.0001,0.001,0.01,0.1", auto).unwrap(),
            Log
        );
        // A key error need not be geometric.
        assert_eq!(scale("mismatch=0.01:0.05:0.01", auto).unwrap(), Log);
        // Zero or both signs: linear unless asked.
        assert_eq!(scale("mismatch=-0.05:0.05:0.01", auto).unwrap(), Linear);
        assert_eq!(scale("mismatch=0,0.001,0.01", auto).unwrap(), Linear);
        assert_eq!(
            scale("carrier_hz=250,500,1000,2000,4000", auto).unwrap(),
            Log
        );
        assert_eq!(scale("snr_masked=0:100:5", auto).unwrap(), Linear);
        assert_eq!(scale("beta=-20:0:0.5", auto).unwrap(), Linear);
        // An arithmetic grid of positive values is not log-spaced.
        assert_eq!(scale("carrier_hz=1000,2000,3000", auto).unwrap(), Linear);
        assert_eq!(scale("mismatch=0.001,0.01,0.1", LogX::Off).unwrap(), Linear);
    }

    #[test]
    fn an_explicit_log_x_is_honoured_or_refused_with_the_value() {
        use XScale::*;
        assert_eq!(scale("carrier_hz=1000,2000,3000", LogX::On).unwrap(), Log);
        assert_eq!(
            scale("mismatch=-0.01,-0.001,0.001,0.01", LogX::On).unwrap(),
            LogAbs
        );
        let e = scale("mismatch=-0.05:0.05:0.01", LogX::On)
            .unwrap_err()
            .to_string();
        assert!(e.contains("value 0") && e.contains("mismatch"), "{e}");
        let e = scale("level_db=-100:-20:10", LogX::On)
            .unwrap_err()
            .to_string();
        assert!(e.contains("level_db") && e.contains("-100"), "{e}");
        assert!(x_scale(None, LogX::On).is_err());
        assert_eq!(x_scale(None, LogX::Auto).unwrap(), Linear);
    }

    #[test]
    fn geometric_needs_one_ratio() {
        assert!(geometric(&[1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1]));
        assert!(geometric(&[8.0, 4.0, 2.0, 1.0]));
        assert!(!geometric(&[1.0, 2.0, 4.0, 9.0]));
        assert!(!geometric(&[1.0, 10.0]));
        assert!(!geometric(&[-1.0, -10.0, -100.0]));
        assert!(!geometric(&[5.0, 5.0, 5.0]));
        // `inf` (no noise) is left out of the spacing.
        assert!(geometric(&[f64::INFINITY, 10.0, 100.0, 1000.0]));
    }

    #[test]
    fn axis_words_have_units() {
        assert_eq!(
            quantity("snr_masked"),
            ("channel SNR on the masked signal", " (dB)")
        );
        assert_eq!(quantity("carrier_hz").1, " (Hz)");
        assert_eq!(value_text("snr_sync", "inf"), "no noise on the sync signal");
        assert_eq!(value_text("snr_sync", "40"), "sync SNR 40 dB");
        assert_eq!(value_text("mismatch", "0"), "right key");
        assert_eq!(value_text("mismatch", "0.01"), "key error 0.01");
        assert_eq!(value_text("wire", "f64"), "f64 wire");
    }
}
