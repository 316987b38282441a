//! A payload sweep's point table (`sweep.csv`), printed summary and
//! JSON: the runs' error counts pooled per point (sums of errors over sums
//! of symbols or bits, not means of rates), beside the theory at the
//! pooled measured noise and at the nominal one.

use std::collections::BTreeMap;

use anyhow::Result;
use chaomask_core::payload::Pam;
use chaomask_core::payload::theory::{bit_error_rate_exact, symbol_error_rate};

use crate::out::OutDir;

use super::cell;
use super::grid::{Axis, point};
use super::output::{PointRuns, RunRow, by_point, status_text};
use super::payload::{col, nominal_sigma};

#[derive(serde::Serialize)]
pub(super) struct PayloadSummary {
    pub(super) point: usize,
    pub(super) values: BTreeMap<String, String>,
    pub(super) bits_per_symbol: u8,
    pub(super) coding: bool,
    pub(super) n: usize,
    pub(super) status: String,
    pub(super) n_not_locked: usize,
    pub(super) n_diverged: usize,
    pub(super) symbols: u64,
    pub(super) symbol_errors: u64,
    pub(super) ser: f64,
    /// Bits the symbols carried (coded stream with coding on).
    pub(super) coded_bits: u64,
    pub(super) bit_errors: u64,
    pub(super) ber: f64,
    /// RMS over the runs of each run's noise std (level units).
    pub(super) sigma: f64,
    pub(super) sigma_nominal: Option<f64>,
    pub(super) theory_ser: f64,
    pub(super) theory_ber: f64,
    pub(super) theory_ser_nominal: Option<f64>,
    pub(super) theory_ber_nominal: Option<f64>,
    pub(super) data_bits: u64,
    pub(super) residual_bit_errors: u64,
    pub(super) residual_ber: f64,
    pub(super) codewords: u64,
    pub(super) codewords_failed: u64,
}

pub(super) const POINT_HEADER: [&str; 23] = [
    "point",
    "n",
    "status",
    "n_not_locked",
    "n_diverged",
    "symbols",
    "symbol_errors",
    "ser",
    "coded_bits",
    "bit_errors",
    "ber",
    "sigma",
    "sigma_nominal",
    "theory_ser",
    "theory_ber",
    "theory_ser_nominal",
    "theory_ber_nominal",
    "ber_over_theory_nominal",
    "data_bits",
    "residual_bit_errors",
    "residual_ber",
    "codewords",
    "codewords_failed",
];

/// Pool the runs per point (diverged runs left out, as the audio means
/// leave them out) and write `sweep.csv`.
pub(super) fn summarise(
    out: &OutDir,
    comments: &[String],
    axes: &[Axis],
    rows: &[RunRow],
) -> Result<Vec<PayloadSummary>> {
    let int = |r: &RunRow, name: &str| r.fields[col(name)].parse::<u64>().unwrap_or(0);
    let float = |r: &RunRow, name: &str| r.fields[col(name)].parse::<f64>().unwrap_or(f64::NAN);
    let mut summary = Vec::new();
    for PointRuns {
        point: p,
        n,
        status,
        n_not_locked,
        n_diverged,
        measured: rs,
        values,
    } in by_point(axes, rows, col("status"))
    {
        let (pt, _) = point(axes, p);
        let bits = pt.bits_per_symbol.expect("a payload point");
        let pam = Pam::new(bits)?;
        let sum = |name: &str| rs.iter().map(|r| int(r, name)).sum::<u64>();
        let ratio = |a: u64, b: u64| {
            if b == 0 {
                f64::NAN
            } else {
                a as f64 / b as f64
            }
        };
        let (symbols, symbol_errors) = (sum("symbols"), sum("symbol_errors"));
        let (coded_bits, bit_errors) = (sum("coded_bits"), sum("bit_errors"));
        let (data_bits, residual_bit_errors) = (sum("data_bits"), sum("residual_bit_errors"));
        let sigma = if rs.is_empty() {
            f64::NAN
        } else {
            (rs.iter().map(|r| float(r, "sigma").powi(2)).sum::<f64>() / rs.len() as f64).sqrt()
        };
        let sigma_nominal = nominal_sigma(pam, pt.snr_masked, pt.level_db);
        summary.push(PayloadSummary {
            point: p,
            values,
            bits_per_symbol: bits,
            coding: pt.coding,
            n,
            status: status.into(),
            n_not_locked,
            n_diverged,
            symbols,
            symbol_errors,
            ser: ratio(symbol_errors, symbols),
            coded_bits,
            bit_errors,
            ber: ratio(bit_errors, coded_bits),
            sigma,
            sigma_nominal,
            theory_ser: symbol_error_rate(bits, sigma),
            theory_ber: bit_error_rate_exact(bits, sigma),
            theory_ser_nominal: sigma_nominal.map(|s| symbol_error_rate(bits, s)),
            theory_ber_nominal: sigma_nominal.map(|s| bit_error_rate_exact(bits, s)),
            data_bits,
            residual_bit_errors,
            residual_ber: ratio(residual_bit_errors, data_bits),
            codewords: sum("codewords"),
            codewords_failed: sum("codewords_failed"),
        });
    }
    let mut header: Vec<&str> = axes.iter().map(|a| a.name).collect();
    header.extend(POINT_HEADER);
    let opt = |v: Option<f64>| v.map(cell).unwrap_or_default();
    out.write_csv(
        "sweep.csv",
        comments,
        &header,
        summary.iter().map(|s| {
            let mut v: Vec<String> = axes.iter().map(|a| s.values[a.name].clone()).collect();
            v.extend([
                s.point.to_string(),
                s.n.to_string(),
                s.status.clone(),
                s.n_not_locked.to_string(),
                s.n_diverged.to_string(),
                s.symbols.to_string(),
                s.symbol_errors.to_string(),
                cell(s.ser),
                s.coded_bits.to_string(),
                s.bit_errors.to_string(),
                cell(s.ber),
                cell(s.sigma),
                opt(s.sigma_nominal),
                cell(s.theory_ser),
                cell(s.theory_ber),
                opt(s.theory_ser_nominal),
                opt(s.theory_ber_nominal),
                opt(s.theory_ber_nominal.map(|t| s.ber / t)),
                s.data_bits.to_string(),
                s.residual_bit_errors.to_string(),
                cell(s.residual_ber),
                s.codewords.to_string(),
                s.codewords_failed.to_string(),
            ]);
            v
        }),
    )?;
    Ok(summary)
}

pub(super) fn print_summary(axes: &[Axis], summary: &[PayloadSummary]) {
    let mut head = String::new();
    for a in axes {
        head.push_str(&format!("{:>16}", a.name));
    }
    println!(
        "{head} {:>10} {:>10} {:>10} {:>10} {:>10} {:>12} {:>8}  status",
        "SER", "BER", "theory", "sigma", "nominal", "residual", "failed"
    );
    let e = |x: f64| {
        if x.is_nan() {
            "-".to_string()
        } else {
            format!("{x:.3e}")
        }
    };
    for s in summary {
        let mut line = String::new();
        for a in axes {
            line.push_str(&format!("{:>16}", s.values[a.name]));
        }
        let status = status_text(&s.status, s.n, s.n_not_locked, s.n_diverged);
        println!(
            "{line} {:>10} {:>10} {:>10} {:>10} {:>10} {:>12} {:>8}  {status}",
            e(s.ser),
            e(s.ber),
            s.theory_ber_nominal.map(e).unwrap_or_else(|| "-".into()),
            e(s.sigma),
            s.sigma_nominal.map(e).unwrap_or_else(|| "-".into()),
            e(s.residual_ber),
            s.codewords_failed,
        );
    }
}
