//! Scoring an estimate against the reference, and writing it out as the
//! message it recovers.

use std::time::Instant;

use anyhow::Result;
use chaomask_channel::message::{MessageWriter, resample_all};
use chaomask_channel::{MessageKind, PayloadContent, PayloadInfo};
use chaomask_core::metrics::{Scores, StreamMetrics, bit_errors, correlation, snr_db};
use chaomask_core::text;

use super::payload::{self, PayloadReport, PayloadRow};
use super::read::Transmission;
use crate::out::OutDir;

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
    /// A digital payload: what the decoder made of this row's estimate.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub payload: Option<PayloadRow>,
}

/// What the estimates are scored against.
pub(super) enum Reference {
    None,
    Audio(Vec<f64>),
    Text(Vec<u8>),
    /// A payload's original file (the plaintext, when sealed).
    Payload(Vec<u8>),
}

fn opt_f(v: Option<f64>) -> Option<f64> {
    v.filter(|x| !x.is_nan())
}

/// An estimate at the simulation rate, as audio at the original rate and
/// length.
pub(super) fn to_original(t: &Transmission, est: &[f64]) -> Result<Vec<f64>> {
    let h = &t.header;
    let mut y = if h.orig_sample_rate != 0 && h.orig_sample_rate != h.sample_rate {
        resample_all(est, h.sample_rate, h.orig_sample_rate)?
    } else {
        est.to_vec()
    };
    y.resize(h.orig_len as usize, 0.0);
    Ok(y)
}

pub(super) struct Scorer<'a> {
    pub(super) t: &'a Transmission,
    pub(super) reference: Reference,
    pub(super) out: OutDir,
    pub(super) payload: PayloadRun,
}

/// What scoring payload rows keeps between rows.
#[derive(Default)]
pub(super) struct PayloadRun {
    /// The labels of the symbols sent, from the legitimate receiver's
    /// bytes once it decoded whole (it is scored first).
    sent: Option<Vec<u16>>,
    /// The key-free row that recovered the most so far: (row, decoded
    /// whole, its bytes).
    best: Option<(String, bool, Vec<u8>)>,
}

impl Scorer<'_> {
    pub(super) fn score(
        &mut self,
        name: &str,
        file: &str,
        est: &[f64],
        t0: Instant,
    ) -> Result<Row> {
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
            MessageKind::Payload(info) => self.score_payload(&info, est, &mut row)?,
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

    /// Decodes a payload row's estimate and scores what came out.
    fn score_payload(&mut self, info: &PayloadInfo, est: &[f64], row: &mut Row) -> Result<()> {
        let d = payload::decode(info, est)?;
        let mut p = d.row;
        if row.needs_key && p.decoded && self.payload.sent.is_none() {
            self.payload.sent = Some(payload::sent_labels(info, &d.bytes)?);
        }
        if let Some(sent) = &self.payload.sent {
            let e = payload::symbol_errors(sent, &d.labels);
            p.symbol_errors_vs_sent = Some(e);
            p.symbol_error_rate_vs_sent = Some(e as f64 / sent.len().max(1) as f64);
        }
        if let (Reference::Payload(r), false) =
            (&self.reference, info.content == PayloadContent::Age)
        {
            let e = payload::byte_errors(r, &d.bytes);
            p.byte_errors = Some(e);
            p.identical_to_reference = Some(e == 0);
            row.scores.bits = Some(r.len().max(d.bytes.len()) as u64 * 8);
            row.scores.bit_errors = Some(bit_errors(r, &d.bytes));
            row.scores.identical_to_reference = Some(e == 0);
        }
        let rate = |r: Option<f64>| r.map_or("-".to_string(), |r| format!("{r:.2e}"));
        row.notes.push(match &p.why {
            None => format!(
                "decoded whole: {} bytes, {} repaired (uncoded symbol error rate {})",
                p.bytes_recovered,
                p.bytes_corrected,
                rate(p.uncoded_symbol_error_rate)
            ),
            Some(why) => format!("not decoded ({why}); {} bytes before it", p.bytes_recovered),
        });
        if p.non_finite_samples > 0 {
            row.notes.push(format!(
                "{} estimate samples not finite (the receiver diverged)",
                p.non_finite_samples
            ));
        }
        if p.constant_bytes {
            row.notes.push(format!(
                "all {} bytes are {:#04x}: a stuck receiver's constant levels decode as a valid codeword; not the payload",
                p.bytes_recovered, d.bytes[0]
            ));
        }
        if let Some(r) = p.symbol_error_rate_vs_sent {
            row.notes.push(format!(
                "symbol error rate against the symbols sent {r:.2e}"
            ));
        }
        let better = match &self.payload.best {
            None => p.bytes_recovered > 0,
            Some((_, whole, b)) => (p.decoded, p.bytes_recovered) > (*whole, b.len() as u64),
        };
        // A stuck receiver's bytes are not the payload.
        if !row.needs_key && better && !p.constant_bytes && p.non_finite_samples == 0 {
            self.payload.best = Some((row.name.clone(), p.decoded, d.bytes));
        }
        row.payload = Some(p);
        Ok(())
    }

    /// After every row: writes the best key-free row's bytes and says what
    /// they give (sealed: [`payload::examine_sealed`]).
    pub(super) fn payload_report(&mut self, rows: &mut [Row]) -> Result<Option<PayloadReport>> {
        let MessageKind::Payload(info) = self.t.header.kind else {
            return Ok(None);
        };
        let plain = match &self.reference {
            Reference::Payload(r) => Some(r.as_slice()),
            _ => None,
        };
        let mut rep = PayloadReport {
            content: self.t.header.kind.name().into(),
            bits_per_symbol: info.bits_per_symbol,
            depth: info.depth,
            bytes: info.len,
            best_row: None,
            best_row_decoded: false,
            recovered: None,
            recovered_bytes: 0,
            byte_errors: None,
            identical_to_reference: None,
            sealed: None,
        };
        let Some((name, whole, bytes)) = self.payload.best.take() else {
            return Ok(Some(rep));
        };
        let path = self
            .out
            .write(payload::recovered_name(info.content), &bytes)?;
        if let Some(row) = rows.iter_mut().find(|r| r.name == name) {
            row.output = Some(path.display().to_string());
            if let Some(p) = &row.payload {
                rep.byte_errors = p.byte_errors;
                rep.identical_to_reference = p.identical_to_reference;
            }
        }
        rep.best_row = Some(name);
        rep.best_row_decoded = whole;
        rep.recovered = Some(path.display().to_string());
        rep.recovered_bytes = bytes.len() as u64;
        if info.content == PayloadContent::Age {
            rep.sealed = Some(payload::examine_sealed(&bytes, plain));
        }
        Ok(Some(rep))
    }
}
