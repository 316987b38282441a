//! Scoring an estimate against the reference, and writing it out as the
//! message it recovers.

use std::time::Instant;

use anyhow::Result;
use chaomask_channel::MessageKind;
use chaomask_channel::message::{MessageWriter, resample_all};
use chaomask_core::metrics::{Scores, StreamMetrics, bit_errors, correlation, snr_db};
use chaomask_core::text;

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
}

/// What the estimates are scored against.
pub(super) enum Reference {
    None,
    Audio(Vec<f64>),
    Text(Vec<u8>),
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
}

impl Scorer<'_> {
    pub(super) fn score(&self, name: &str, file: &str, est: &[f64], t0: Instant) -> Result<Row> {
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
            MessageKind::Payload(_) => {
                anyhow::bail!(
                    "attack on a digital payload: not built yet (issue 13, deliverable 6)"
                )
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
