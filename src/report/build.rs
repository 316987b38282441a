//! Assembling the report: the receiver's run, the signals written as WAVs
//! beside the page, their spectrograms, the figures, the metrics (table,
//! `metrics.csv`, `metrics.json`) and the page itself, all into one
//! output folder through its atomic writer.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use chaomask_channel::message::{MessageWriter, read_message};
use chaomask_channel::{Header, MessageKind};
use chaomask_core::metrics::{Scores, rms};
use chaomask_rx::RxReport;
use serde::Serialize;

use super::page::{self, Figure, MetricRow, Page, Setting, Signal, setting};
use super::pictures::{self, RANGE_DB, Spectrogram};
use super::receive::{Received, receive};
use crate::attack::read::Transmission;
use crate::attack::{AttackArgs, Attacked, Row};
use crate::model::Model;
use crate::out::{OutDir, num};
use crate::plot::save_png;

/// Most characters of a recovered text shown in the page.
const TEXT_SHOWN: usize = 20_000;

/// What the report needs: the attack's flags (transmission, reference,
/// key, seeds), its result, the folder to write into, and whether the key's
/// values may be shown.
pub(crate) struct Spec<'a> {
    pub(crate) args: &'a AttackArgs,
    pub(crate) attacked: &'a Attacked,
    pub(crate) out: &'a OutDir,
    pub(crate) show_key: bool,
}

/// What was written, for the caller's summary line.
pub(crate) struct Written {
    pub(crate) index: PathBuf,
    pub(crate) bytes: u64,
    pub(crate) files: usize,
}

/// A 16-bit WAV of `x` into `out`; the frames written.
fn write_wav(out: &OutDir, name: &str, rate: u32, x: &[f64]) -> Result<u64> {
    let mut w = MessageWriter::create(&out.file(name), rate, 16, false, true)?;
    w.write(x)?;
    Ok(w.finish()?)
}

/// A public signal for listening: its mean removed, its peak at 0.9.
fn listenable(x: &[f64]) -> Vec<f64> {
    let mean = x.iter().sum::<f64>() / x.len().max(1) as f64;
    let peak = x.iter().fold(0.0f64, |m, v| m.max((v - mean).abs()));
    let g = if peak > 0.0 { 0.9 / peak } else { 0.0 };
    x.iter().map(|v| (v - mean) * g).collect()
}

/// `src` beside the page: its name, copied into `out` when it lies elsewhere.
fn place(out: &OutDir, src: &Path) -> Result<String> {
    let name = src
        .file_name()
        .and_then(|n| n.to_str())
        .with_context(|| format!("{} has no file name", src.display()))?
        .to_string();
    let same = match (
        src.parent().map(Path::canonicalize),
        out.path.canonicalize(),
    ) {
        (Some(Ok(a)), Ok(b)) => a == b,
        _ => false,
    };
    if !same {
        let bytes = std::fs::read(src).with_context(|| format!("reading {}", src.display()))?;
        out.write(&name, &bytes)?;
    }
    Ok(name)
}

fn opt(v: Option<f64>) -> String {
    v.filter(|x| x.is_finite())
        .map(|x| format!("{x:.2}"))
        .unwrap_or_else(|| "-".into())
}

fn metric_row(name: &str, needs_key: bool, status: &str, s: &Scores, notes: &str) -> MetricRow {
    MetricRow {
        name: name.into(),
        needs_key,
        status: status.into(),
        snr_db: opt(s.snr_db),
        seg_snr_db: opt(s.seg_snr_db),
        correlation: s
            .correlation
            .filter(|x| x.is_finite())
            .map(|x| format!("{x:.4}"))
            .unwrap_or_else(|| "-".into()),
        bit_errors: match (s.bit_errors, s.bits) {
            (Some(e), Some(b)) => format!("{e}/{b}"),
            _ => "-".into(),
        },
        notes: notes.into(),
    }
}

/// `metrics.json`: the receiver's report (the key's values and the gain
/// derived from them left out unless shown), every eavesdropper's row, and
/// the trace's largest error over the message.
#[derive(Serialize)]
struct MetricsJson<'a> {
    transmission: String,
    kind: &'a str,
    masking_level_db: f64,
    receiver: RxReport,
    trace_residual_e2_max: f64,
    eavesdroppers: Vec<Row>,
    key_shown: bool,
}

/// A signal for the page: its player, spectrogram and note.
struct Sound<'a> {
    id: &'a str,
    label: String,
    rate: u32,
    samples: &'a [f64],
    wav: Option<String>,
    note: String,
}

/// An eavesdropper's recovered audio, read back from the file beside the page.
struct Heard {
    id: String,
    label: String,
    rate: u32,
    samples: Vec<f64>,
    wav: String,
}

/// The messages for the page: the public signals made listenable, the
/// original (its rate and samples), the recovered audio (its rate,
/// samples and file name beside the page) and the recovered text.
struct Messages {
    masked: Vec<f64>,
    sync: Vec<f64>,
    original: Option<(u32, Vec<f64>)>,
    recovered: Option<(u32, Vec<f64>, String)>,
    recovered_text: Option<String>,
}

/// What every step of the report reads: the flags, the transmission, the
/// key, the receiver's run, where the message lies and the eavesdroppers.
struct Build<'a> {
    spec: &'a Spec<'a>,
    a: &'a AttackArgs,
    t: &'a Transmission,
    h: &'a Header,
    out: &'a OutDir,
    model: Model,
    path: PathBuf,
    rec: Received,
    fs: u32,
    lead: usize,
    msg_end: usize,
    k: u8,
    eaves: Vec<&'a Row>,
}

/// Builds the whole report into `spec.out`.
pub(crate) fn build(spec: &Spec) -> Result<Written> {
    let b = Build::new(spec)?;
    let messages = b.messages()?;
    let heard = b.eavesdropper_audio()?;
    let sounds = b.sounds(&messages, &heard);
    let signals = b.spectrograms(&sounds)?;

    let mut figures = Vec::new();
    let level_db = b.spectrum(&mut figures)?;
    b.waveform(&messages, &mut figures)?;
    b.sync_error(&mut figures)?;

    let metrics = b.metrics(level_db)?;
    b.page(level_db, metrics, signals, figures, messages.recovered_text)
}

impl<'a> Build<'a> {
    /// The key resolved, the transmission file named, the receiver run.
    fn new(spec: &'a Spec<'a>) -> Result<Self> {
        let (a, t, out) = (spec.args, &spec.attacked.t, spec.out);
        let h = &t.header;
        let model = a.model.resolve()?;
        let path = match chaomask_channel::Endpoint::parse(&a.from)? {
            chaomask_channel::Endpoint::File { path } => path,
            other => {
                anyhow::bail!("--from {other}: a report reads a transmission file (file:PATH.wav)")
            }
        };
        let rec: Received = receive(a, &model, &path, t, &out.path)?;
        let fs = h.sample_rate;
        let lead = (h.lead_in as usize).min(t.sync.len());
        let msg_end = (lead + h.message_len.unwrap_or(0) as usize).min(t.sync.len());
        let k = t.mask.number();
        // Every eavesdropper's recovery (the attack wrote them; beside the page).
        let eaves: Vec<&Row> = spec
            .attacked
            .report
            .rows
            .iter()
            .filter(|r| !r.needs_key)
            .collect();
        Ok(Build {
            spec,
            a,
            t,
            h,
            out,
            model,
            path,
            rec,
            fs,
            lead,
            msg_end,
            k,
            eaves,
        })
    }

    /// The public signals written as WAVs, and the original and recovered
    /// messages read.
    fn messages(&self) -> Result<Messages> {
        let (a, t, h, out, rec, fs) = (self.a, self.t, self.h, self.out, &self.rec, self.fs);
        let masked = listenable(&t.masked);
        let sync = listenable(&t.sync);
        write_wav(out, "masked.wav", fs, &masked)?;
        write_wav(out, "sync.wav", fs, &sync)?;
        let original = match (&a.reference, h.kind) {
            (Some(p), MessageKind::Audio) => {
                let (info, x) = read_message(p)
                    .with_context(|| format!("reading reference {}", p.display()))?;
                write_wav(out, "original.wav", info.sample_rate, &x)?;
                Some((info.sample_rate, x))
            }
            _ => None,
        };
        let recovered = match (&rec.file, h.kind) {
            (Some(p), MessageKind::Audio) => {
                let (info, x) = read_message(p)?;
                Some((info.sample_rate, x, place(out, p)?))
            }
            _ => None,
        };
        let recovered_text = match (&rec.file, h.kind) {
            (Some(p), MessageKind::Text) => {
                let bytes =
                    chaomask_cli::read_bounded(p, chaomask_core::text::MAX_TEXT_BYTES as u64)
                        .unwrap_or_else(|_| {
                            String::from_utf8_lossy(&std::fs::read(p).unwrap_or_default())
                                .into_owned()
                        });
                Some(bytes)
            }
            _ => None,
        };
        Ok(Messages {
            masked,
            sync,
            original,
            recovered,
            recovered_text,
        })
    }

    /// Every eavesdropper's recovery placed beside the page; the audio ones
    /// read back for their players.
    fn eavesdropper_audio(&self) -> Result<Vec<Heard>> {
        let (h, out) = (self.h, self.out);
        let mut eave_audio = Vec::new();
        for r in &self.eaves {
            let Some(o) = &r.output else { continue };
            let p = Path::new(o);
            if h.kind == MessageKind::Text {
                place(out, p)?;
            } else {
                let (info, x) = read_message(p)?;
                eave_audio.push(Heard {
                    id: r.name.clone(),
                    label: r.attack.clone(),
                    rate: info.sample_rate,
                    samples: x,
                    wav: place(out, p)?,
                });
            }
        }
        Ok(eave_audio)
    }

    /// The page's sounds in order: original, masked, sync, recovered and
    /// every eavesdropper's.
    fn sounds<'s>(&self, m: &'s Messages, heard: &'s [Heard]) -> Vec<Sound<'s>> {
        let (fs, k, model, rec) = (self.fs, self.k, &self.model, &self.rec);
        let mut sounds: Vec<Sound> = Vec::new();
        if let Some((r, x)) = &m.original {
            sounds.push(Sound {
                id: "original",
                label: "Original message".into(),
                rate: *r,
                samples: x,
                wav: Some("original.wav".into()),
                note: "16-bit copy of the reference".into(),
            });
        }
        sounds.push(Sound {
            id: "masked",
            label: format!("Masked channel s = x{k} + gain m (public)"),
            rate: fs,
            samples: &m.masked,
            wav: Some("masked.wav".into()),
            note: "mean removed, peak normalised".into(),
        });
        sounds.push(Sound {
            id: "sync",
            label: "Sync signal x2 (public)".into(),
            rate: fs,
            samples: &m.sync,
            wav: Some("sync.wav".into()),
            note: "mean removed, peak normalised".into(),
        });
        if let Some((r, x, name)) = &m.recovered {
            sounds.push(Sound {
                id: "recovered",
                label: format!("Recovered message (legitimate receiver, {})", model.source),
                rate: *r,
                samples: x,
                wav: Some(name.clone()),
                note: format!("receiver status {}", rec.report.status.describe()),
            });
        }
        for e in heard {
            sounds.push(Sound {
                id: &e.id,
                label: format!("Eavesdropper: {}", e.label),
                rate: e.rate,
                samples: &e.samples,
                wav: Some(e.wav.clone()),
                note: "no key".into(),
            });
        }
        sounds
    }

    /// Each sound's spectrogram drawn; the page's signals.
    fn spectrograms(&self, sounds: &[Sound]) -> Result<Vec<Signal>> {
        let out = self.out;
        let mut signals = Vec::new();
        for s in sounds {
            let png = format!("spectrogram-{}", s.id);
            save_png(
                &Spectrogram::of(s.label.clone(), s.samples, s.rate as f64),
                out,
                &png,
                (900, 240),
            )?;
            signals.push(Signal {
                id: s.id.to_string(),
                label: s.label.clone(),
                audio: s.wav.clone(),
                duration_s: s.samples.len() as f64 / s.rate.max(1) as f64,
                sample_rate: s.rate,
                spectrogram: Some(format!("{png}.png")),
                note: s.note.clone(),
            });
        }
        Ok(signals)
    }

    /// The chaos carrier's spectrum against the message's (when the message
    /// is long enough); the masking level measured over the message (dB).
    fn spectrum(&self, figures: &mut Vec<Figure>) -> Result<f64> {
        let (t, out, rec, fs, k) = (self.t, self.out, &self.rec, self.fs, self.k);
        let (lead, msg_end) = (self.lead, self.msg_end);
        let carrier: Vec<f64> = (lead..msg_end)
            .map(|i| t.masked[i] - rec.unmasked[i])
            .collect();
        let message = &rec.unmasked[lead..msg_end];
        let level_db = 20.0 * (rms(message) / std_dev(&carrier)).log10();
        if carrier.len() >= 64 {
            let (plot, rows) = pictures::spectra(
                &carrier,
                message,
                fs as f64,
                &format!("chaos carrier x{k} (as the receiver rebuilds it, y{k})"),
            );
            save_png(&plot, out, "spectrum", (900, 420))?;
            out.write_csv(
                "spectrum.csv",
                &["Welch power, 4096-point Hann segments; dB on one scale, 0 dB at the carrier's strongest bin".into()],
                &["frequency_hz", "carrier_db", "message_db"],
                rows.iter().map(|r| vec![num(r.0), num(r.1), num(r.2)]),
            )?;
            figures.push(Figure {
                src: "spectrum.png".into(),
                alt: "spectrum of the chaos carrier and of the message".into(),
                caption: format!(
                    "Power spectra over the message: the chaos carrier x{k} against the message as transmitted (times its gain), on one scale. Masking rests on their overlap: the message sits {:.1} dB under the carrier's fluctuation, inside its band (spectrum.csv).",
                    -level_db
                ),
            });
        }
        Ok(level_db)
    }

    /// The original against the recovered waveform, when both are audio.
    fn waveform(&self, m: &Messages, figures: &mut Vec<Figure>) -> Result<()> {
        let (out, rec) = (self.out, &self.rec);
        if let (Some((r, o)), Some((_, x, _))) = (&m.original, &m.recovered) {
            let snr = rec.report.scores.snr_db.unwrap_or(f64::NAN);
            save_png(
                &pictures::overlay(o, x, *r as f64, snr),
                out,
                "waveform",
                (900, 780),
            )?;
            figures.push(Figure {
                src: "waveform.png".into(),
                alt: "original and recovered waveforms and the error".into(),
                caption: "The original message against the legitimate receiver's recovery, whole and in a 30 ms window, and the error between them.".into(),
            });
        }
        Ok(())
    }

    /// The receiver's synchronisation error against time (also as CSV).
    fn sync_error(&self, figures: &mut Vec<Figure>) -> Result<()> {
        let (h, out, rec, fs) = (self.h, self.out, &self.rec, self.fs);
        let thr = rec.report.sync_threshold;
        save_png(
            &pictures::sync_error(&rec.e2, fs as f64, h.lead_in, thr),
            out,
            "sync-error",
            (900, 640),
        )?;
        let cols = pictures::columns(&rec.e2, fs as f64, 0.0, 4000);
        out.write_csv(
            "sync-error.csv",
            &["|y2 - x2| of the legitimate receiver: the smallest and largest value of each run of samples from time_s".into()],
            &["time_s", "min_abs_e2", "max_abs_e2"],
            cols.iter().map(|p| vec![num(p.0), num(p.1), num(p.2)]),
        )?;
        figures.push(Figure {
            src: "sync-error.png".into(),
            alt: "synchronisation error against time".into(),
            caption: format!(
                "The receiver's synchronisation error |y2 - x2| (log scale, exact zeros drawn at {:.0e}); it locked after {} and the message starts at {:.4} s (sync-error.csv).",
                pictures::E2_FLOOR,
                rec.report
                    .sync_time_s
                    .map(|s| format!("{:.4} s", s))
                    .unwrap_or_else(|| "never".into()),
                h.lead_in as f64 / fs as f64
            ),
        });
        Ok(())
    }

    /// The metrics: the page's table, `metrics.csv` and `metrics.json`.
    fn metrics(&self, level_db: f64) -> Result<Vec<MetricRow>> {
        let (rec, model) = (&self.rec, &self.model);
        let trace_max = rec.e2[self.lead..].iter().copied().fold(0.0, f64::max);
        let mut metrics = vec![metric_row(
            &format!("legitimate receiver ({})", model.source),
            true,
            rec.report.status.describe(),
            &rec.report.scores,
            &rec.report.notes.join("; "),
        )];
        for r in &self.eaves {
            metrics.push(metric_row(
                &r.attack,
                false,
                "",
                &r.scores,
                &r.notes.join("; "),
            ));
        }
        let rows = self.eavesdropper_rows();
        self.write_metrics_csv(&rows)?;
        self.write_metrics_json(level_db, trace_max, rows)?;
        Ok(metrics)
    }

    /// The eavesdroppers' rows, each output named by its file beside the page.
    fn eavesdropper_rows(&self) -> Vec<Row> {
        self.eaves
            .iter()
            .map(|r| {
                let mut r = (*r).clone();
                r.output = r
                    .output
                    .as_deref()
                    .and_then(|o| Path::new(o).file_name())
                    .map(|n| n.to_string_lossy().into_owned());
                r
            })
            .collect()
    }

    /// `metrics.csv`: the legitimate receiver's scores, then every eavesdropper's.
    fn write_metrics_csv(&self, rows: &[Row]) -> Result<()> {
        let (a, out, rec) = (self.a, self.out, &self.rec);
        let csv_rows = std::iter::once((
            "legitimate".to_string(),
            true,
            rec.report.status.describe().to_string(),
            rec.report.scores.clone(),
        ))
        .chain(
            rows.iter()
                .map(|r| (r.name.clone(), false, String::new(), r.scores.clone())),
        );
        let o = |v: Option<f64>| v.map(num).unwrap_or_default();
        out.write_csv(
            "metrics.csv",
            &[format!(
                "chaomask report of {}; receiver seed {}",
                a.from, a.seed
            )],
            &[
                "receiver",
                "needs_key",
                "status",
                "snr_db",
                "seg_snr_db",
                "correlation",
                "bit_errors",
                "bits",
                "text_crc_ok",
            ],
            csv_rows.map(|(n, key, st, s)| {
                vec![
                    n,
                    key.to_string(),
                    st,
                    o(s.snr_db),
                    o(s.seg_snr_db),
                    o(s.correlation),
                    s.bit_errors.map(|v| v.to_string()).unwrap_or_default(),
                    s.bits.map(|v| v.to_string()).unwrap_or_default(),
                    s.text_crc_ok.map(|v| v.to_string()).unwrap_or_default(),
                ]
            }),
        )?;
        Ok(())
    }

    /// `metrics.json`: the receiver's report (the key's values left out
    /// unless shown), the eavesdroppers' rows and the trace's largest error.
    fn write_metrics_json(&self, level_db: f64, trace_max: f64, rows: Vec<Row>) -> Result<()> {
        let (spec, a, h, out, rec, model) =
            (self.spec, self.a, self.h, self.out, &self.rec, &self.model);
        let mut rx_report = rec.report.clone();
        if !spec.show_key {
            rx_report.model = model.source.clone();
            rx_report.coupling = rec.coupling.clone();
        }
        let json = MetricsJson {
            transmission: a.from.clone(),
            kind: if h.kind == MessageKind::Audio {
                "audio"
            } else {
                "text"
            },
            masking_level_db: level_db,
            receiver: rx_report,
            trace_residual_e2_max: trace_max,
            eavesdroppers: rows,
            key_shown: spec.show_key,
        };
        out.write("metrics.json", &serde_json::to_vec_pretty(&json)?)?;
        Ok(())
    }

    /// The key's values for the page, with `--show-key` only.
    fn key(&self) -> Option<Vec<Setting>> {
        let (model, rec) = (&self.model, &self.rec);
        self.spec.show_key.then(|| {
            let p = &model.params;
            vec![
                setting("a_neg", p.a_neg),
                setting("u_neg", p.u_neg),
                setting("a_pos", p.a_pos),
                setting("u_pos", p.u_pos),
                setting("b", p.b),
                setting("c", p.c),
                setting("receiver coupling", rec.report.coupling.clone()),
            ]
        })
    }

    /// The page itself, listing every file beside it; what was written.
    fn page(
        &self,
        level_db: f64,
        metrics: Vec<MetricRow>,
        signals: Vec<Signal>,
        figures: Vec<Figure>,
        recovered_text: Option<String>,
    ) -> Result<Written> {
        let (h, out, path) = (self.h, self.out, &self.path);
        let settings = settings(self.spec, &self.rec, &self.model, level_db);
        let key = self.key();
        let (text, cut) = match recovered_text {
            Some(s) if s.chars().count() > TEXT_SHOWN => {
                (Some(s.chars().take(TEXT_SHOWN).collect()), true)
            }
            other => (other, false),
        };
        let mut files: Vec<String> = std::fs::read_dir(&out.path)?
            .filter_map(|e| e.ok())
            .filter_map(|e| e.file_name().into_string().ok())
            .filter(|n| !n.starts_with('.') && n != "index.html")
            .collect();
        files.sort();
        let page = Page {
            title: format!("chaomask report: {}", path.display()),
            transmission: path.display().to_string(),
            kind: if h.kind == MessageKind::Audio {
                "audio".into()
            } else {
                "text".into()
            },
            settings,
            key,
            metrics,
            signals,
            figures,
            recovered_text: text,
            recovered_text_cut: cut,
            files: files.clone(),
            range_db: RANGE_DB,
        };
        let index = out.write("index.html", page::render(&page)?.as_bytes())?;
        let mut bytes = std::fs::metadata(&index)?.len();
        for f in &files {
            bytes += std::fs::metadata(out.file(f)).map(|m| m.len()).unwrap_or(0);
        }
        Ok(Written {
            index,
            bytes,
            files: files.len() + 1,
        })
    }
}

fn std_dev(x: &[f64]) -> f64 {
    let m = x.iter().sum::<f64>() / x.len().max(1) as f64;
    (x.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / x.len().max(1) as f64).sqrt()
}

/// The settings table: the transmission's header and the receiver's
/// choices, naming the key but never its values.
fn settings(
    spec: &Spec,
    rec: &Received,
    model: &crate::model::Model,
    level_db: f64,
) -> Vec<Setting> {
    let (a, t) = (spec.args, &spec.attacked.t);
    let h = &t.header;
    let fs = h.sample_rate as f64;
    let r = &rec.report;
    let mut s = vec![
        setting("key", &model.source),
        setting("masked state", format!("x{}", h.masked_state)),
        setting("wire", &spec.attacked.report.wire),
        setting("sample rate", format!("{} Hz", h.sample_rate)),
        setting("time step", format!("{:.4} time units per sample", h.dt)),
        setting(
            "lead-in",
            format!(
                "{} samples ({:.1} ms)",
                h.lead_in,
                1e3 * h.lead_in as f64 / fs
            ),
        ),
        setting(
            "message",
            format!(
                "{} samples ({:.3} s)",
                h.message_len.unwrap_or(0),
                h.message_len.unwrap_or(0) as f64 / fs
            ),
        ),
        setting(
            "masking level (measured)",
            format!("{level_db:.2} dB of x{}'s fluctuation", h.masked_state),
        ),
        setting("receiver coupling", &rec.coupling),
        setting("receiver seed", a.seed),
        setting("lock threshold", format!("{:.1e}", r.sync_threshold)),
        setting(
            "sync time",
            r.sync_time_s
                .map(|v| format!("{v:.4} s"))
                .unwrap_or_else(|| "not locked".into()),
        ),
        setting(
            "receiver status",
            format!("{} (exit {})", r.status.describe(), r.exit_code),
        ),
        setting("eavesdroppers' fit seed", a.fit_seed),
    ];
    if h.kind == MessageKind::Audio {
        s.insert(
            4,
            setting(
                "original audio",
                format!("{} Hz, {}-bit", h.orig_sample_rate, h.orig_bits),
            ),
        );
    } else {
        s.insert(
            4,
            setting(
                "text",
                format!("{} bytes, {} samples per bit", h.orig_len, h.symbol_len),
            ),
        );
    }
    if let Some(p) = &a.reference {
        s.push(setting("reference", p.display()));
    }
    s
}
