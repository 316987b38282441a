//! The attack's report (also written as `attack.json`) and its printed
//! table.

use std::path::Path;

use chaomask_channel::WireFormat;
use chaomask_core::Params;
use chaomask_core::eavesdrop::MultiStart;
use chaomask_core::eavesdrop::search::to_vec6;

use super::payload::PayloadReport;
use super::score::Row;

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
    /// A digital payload: the best key-free row's bytes and, sealed, what
    /// they give the eavesdropper.
    pub payload: Option<PayloadReport>,
    pub rows: Vec<Row>,
}

pub(super) fn wire_name(w: &WireFormat) -> &'static str {
    w.name()
}

fn cell(v: Option<f64>, prec: usize) -> String {
    match v {
        Some(x) if x.is_finite() => format!("{x:.prec$}"),
        Some(x) => format!("{x}"),
        None => "-".into(),
    }
}

pub(super) fn print_report(r: &AttackReport, out: &Path) {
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
    if let Some(p) = &r.payload {
        print_payload(p);
    }
    println!("  recovered messages in {}", out.display());
}

fn print_payload(p: &PayloadReport) {
    println!(
        "  payload: {}, {} bytes, {} bits per symbol, interleaver depth {}",
        p.content, p.bytes, p.bits_per_symbol, p.depth
    );
    let Some(best) = &p.best_row else {
        println!("    no key-free row recovered a byte");
        return;
    };
    println!(
        "    best key-free row: {best}, {} ({} bytes) -> {}",
        if p.best_row_decoded {
            "decoded whole"
        } else {
            "not decoded whole"
        },
        p.recovered_bytes,
        p.recovered.as_deref().unwrap_or("-")
    );
    if let Some(e) = p.byte_errors {
        println!(
            "    against the reference: {e} bytes differ{}",
            if e == 0 {
                ": the chaos layer kept nothing from the eavesdropper"
            } else {
                ""
            }
        );
    }
    let Some(s) = &p.sealed else {
        return;
    };
    println!(
        "    ciphertext byte entropy {:.5} bits/byte (uniform bytes of this length: 8 - {:.5}){}",
        s.ciphertext_entropy_bits_per_byte,
        s.uniform_entropy_bias_bits,
        match s.plaintext_entropy_bits_per_byte {
            Some(h) => format!("; the plaintext's {h:.5}"),
            None => String::new(),
        }
    );
    if let (Some(c), Some(n), Some(sigma)) = (
        s.correlation_with_plaintext,
        s.correlation_bytes,
        s.correlation_sigma,
    ) {
        println!(
            "    correlation with the plaintext {c:+.5} over {n} bytes (independent bytes: sigma {sigma:.5})"
        );
    }
    println!("    age header: {}", s.header_reveals);
    println!(
        "    opened with a fresh random identity ({}): {}",
        s.random_identity_recipient, s.open_with_random_identity
    );
    println!("    {}", s.note);
}
