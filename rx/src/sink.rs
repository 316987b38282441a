//! Where recovered samples go. The receiver hands every recovered sample
//! (lead-in included) to a [`Sink`] with its stream index; the sink keeps
//! the message part, undoes the transmitter's gain, and either streams it
//! into a WAV at the original rate and depth or collects text symbols.
//! With a reference it scores the recovery as it goes: the samples as the
//! output file holds them (after its format's rounding and clipping, mono,
//! computed by the writer's own encoder), and also the recovered signal
//! before that rounding (what an in-process sweep scores).

use std::path::Path;

use chaomask_channel::message::{MessageReader, MessageWriter, Resampler, SampleFormat};
use chaomask_channel::{Header, MessageKind};
use chaomask_core::filter::{Fir, FirStream};
use chaomask_core::metrics::{Scores, StreamMetrics, bit_errors};
use chaomask_core::text;

use crate::payload::{PayloadOptions, PayloadSink};
use crate::report::Scored;
use crate::{Result, RxError};

/// What the sink measured once finished, and its output, complete but not
/// yet in place.
#[derive(Default)]
pub struct Finished {
    /// Of the output as its file holds it (written or not).
    pub scores: Scores,
    /// What the scores are of.
    pub scored: Scored,
    /// What the sink noted for the user.
    pub notes: Vec<String>,
    /// Message samples (at the original rate) padded with silence at the
    /// end because they never arrived.
    pub padded: u64,
    /// The recovered message, complete but not yet in place.
    pub output: Option<Output>,
    /// A payload's decoding, repair and opening.
    pub payload: Option<crate::payload::PayloadReport>,
    /// `--keep-ciphertext`: the recovered age file, not yet in place.
    pub ciphertext: Option<Output>,
}

/// A recovered message ready to be put in place. The receiver decides
/// where: its name on success, a `.failed` name when asked to keep a
/// failed reception, or nowhere (dropping it removes the temporary).
pub enum Output {
    /// A WAV, streamed to a temporary beside the destination.
    Audio(MessageWriter),
    /// Decoded text, held in memory.
    Text(Vec<u8>),
    /// A finished temporary file beside the destination.
    Part(tempfile::NamedTempFile),
}

impl Output {
    /// Put the output at `path`.
    pub fn commit(self, path: &Path, force: bool) -> Result<()> {
        match self {
            Output::Audio(w) => {
                w.finish_as(path)?;
            }
            Output::Text(bytes) => {
                chaomask_channel::atomic::write_atomic(path, &bytes, force)?;
            }
            Output::Part(t) => {
                chaomask_channel::atomic::persist(t, path, force)?;
            }
        }
        Ok(())
    }
}

/// Where recovered samples go: by the header's message kind.
pub enum Sink {
    /// A WAV at the original rate and depth.
    Audio(Box<AudioSink>),
    /// Text.
    Text(TextSink),
    /// A digital payload.
    Payload(Box<PayloadSink>),
}

/// The sink of an audio message: post-filter, resampling back to the
/// original rate, the output WAV and its scores against a reference.
pub struct AudioSink {
    lead_in: u64,
    msg_len: u64,
    orig_len: u64,
    gain: f64,
    post: Option<FirStream>,
    filtered: Vec<f64>,
    resampler: Option<Resampler>,
    writer: Option<MessageWriter>,
    reference: Option<MessageReader>,
    ref_buf: Vec<f64>,
    /// The output's format, whether or not a file is written.
    format: SampleFormat,
    written: Vec<f64>,
    /// Samples the output format clips, counted as they are scored.
    scored_clipped: u64,
    /// Scores of the samples as written, and of the signal before.
    metrics: StreamMetrics,
    signal_metrics: StreamMetrics,
    /// Samples at the original rate handed on so far.
    done: u64,
    scratch: Vec<f64>,
    resampled: Vec<f64>,
}

/// The sink of a text message: each bit symbol's samples summed, then
/// decided and checked against the text's CRC and a reference.
pub struct TextSink {
    lead_in: u64,
    /// Each symbol's recovered samples summed as they arrive: memory by
    /// what arrived, 8 bytes per bit.
    sums: text::SymbolSums,
    msg_len: u64,
    gain: f64,
    wants_output: bool,
    reference: Option<Vec<u8>>,
}

/// Parse `LOW-HIGH` (Hz) into the receiver's post-filter, and a note when
/// its upper edge lies above the stream's Nyquist frequency (it is taken
/// there: the rate is only known from the header).
pub fn parse_band(band: &str, fs: f64) -> Result<(Fir, Option<String>)> {
    let (lo, hi) = band.trim_end_matches("Hz").split_once('-').ok_or_else(|| {
        RxError::usage(format!(
            "--postfilter `{band}` is not LOW-HIGH in Hz, e.g. 100-4000"
        ))
    })?;
    let lo: f64 = lo
        .trim()
        .parse()
        .map_err(|_| RxError::usage(format!("--postfilter `{band}`: `{lo}` is not a number")))?;
    let hi: f64 = hi
        .trim()
        .parse()
        .map_err(|_| RxError::usage(format!("--postfilter `{band}`: `{hi}` is not a number")))?;
    let note = (hi > fs / 2.0).then(|| {
        format!(
            "--postfilter's upper edge {hi} Hz is above this {fs} Hz stream's Nyquist frequency: the band ends at {} Hz",
            fs / 2.0
        )
    });
    let fir =
        Fir::bandpass(lo, hi.min(fs / 2.0), fs, 511).map_err(|source| RxError::Postfilter {
            band: band.to_string(),
            source,
        })?;
    Ok((fir, note))
}

/// Most text symbols a receiver accepts (bounded before allocating).
fn max_text_symbols(symbol_len: usize) -> u64 {
    text::symbols_len(text::MAX_TEXT_BYTES, symbol_len) as u64
}

impl Sink {
    /// The sink the header `h` calls for, with the flags' output,
    /// reference, `--force`, post-filter and payload options.
    pub fn new(
        h: &Header,
        output: Option<&Path>,
        reference: Option<&Path>,
        force: bool,
        post: Option<Fir>,
        payload: PayloadOptions,
    ) -> Result<Sink> {
        let msg_len = h.message_len.unwrap_or(0);
        match h.kind {
            MessageKind::Payload(info) => {
                if post.is_some() {
                    return Err(RxError::usage(
                        "--postfilter is for audio messages; a payload's levels are decided, not filtered",
                    ));
                }
                Ok(Sink::Payload(Box::new(PayloadSink::new(
                    info, h.lead_in, msg_len, h.msg_gain, output, reference, force, payload,
                )?)))
            }
            MessageKind::Audio => {
                if h.orig_sample_rate == 0 {
                    return Err(RxError::protocol(
                        "audio header without an original sample rate",
                    ));
                }
                let resampler = if h.orig_sample_rate != h.sample_rate {
                    Some(Resampler::new(h.sample_rate, h.orig_sample_rate)?)
                } else {
                    None
                };
                let format = SampleFormat::new(h.orig_bits, h.orig_float).ok_or_else(|| {
                    RxError::protocol(format!(
                        "audio header names a {}-bit{} original, which no WAV writer writes",
                        h.orig_bits,
                        if h.orig_float { " float" } else { "" }
                    ))
                })?;
                let writer = match output {
                    Some(p) => Some(MessageWriter::create(
                        p,
                        h.orig_sample_rate,
                        h.orig_bits,
                        h.orig_float,
                        force,
                    )?),
                    None => None,
                };
                let reference = match reference {
                    Some(p) => {
                        let r = MessageReader::open(p)?;
                        if r.info().sample_rate != h.orig_sample_rate {
                            return Err(RxError::ReferenceRate {
                                path: p.to_path_buf(),
                                rate: r.info().sample_rate,
                                sent: h.orig_sample_rate,
                            });
                        }
                        Some(r)
                    }
                    None => None,
                };
                Ok(Sink::Audio(Box::new(AudioSink {
                    lead_in: h.lead_in,
                    msg_len,
                    orig_len: h.orig_len,
                    gain: h.msg_gain,
                    post: post.map(FirStream::new),
                    filtered: Vec::new(),
                    resampler,
                    writer,
                    reference,
                    ref_buf: Vec::new(),
                    format,
                    written: Vec::new(),
                    scored_clipped: 0,
                    metrics: StreamMetrics::default(),
                    signal_metrics: StreamMetrics::default(),
                    done: 0,
                    scratch: Vec::new(),
                    resampled: Vec::new(),
                })))
            }
            MessageKind::Text => {
                let sl = h.symbol_len as usize;
                if sl == 0 {
                    return Err(RxError::protocol("text header with symbol length 0"));
                }
                if post.is_some() {
                    return Err(RxError::usage(
                        "--postfilter is for audio messages; text symbols are already averaged",
                    ));
                }
                if msg_len > max_text_symbols(sl) {
                    return Err(RxError::protocol(format!(
                        "text message of {msg_len} symbols is longer than the {} accepted",
                        max_text_symbols(sl)
                    )));
                }
                let reference = match reference {
                    Some(p) => Some(
                        chaomask_cli::read_bounded(p, text::MAX_TEXT_BYTES as u64)?.into_bytes(),
                    ),
                    None => None,
                };
                Ok(Sink::Text(TextSink {
                    lead_in: h.lead_in,
                    sums: text::SymbolSums::new(sl),
                    msg_len,
                    gain: h.msg_gain,
                    wants_output: output.is_some(),
                    reference,
                }))
            }
        }
    }

    /// Recovered samples `rec` starting at stream index `first`.
    pub fn push(&mut self, first: u64, rec: &[f64]) -> Result<()> {
        let (lead, len) = match self {
            Sink::Audio(a) => (a.lead_in, a.msg_len),
            Sink::Text(t) => (t.lead_in, t.msg_len),
            Sink::Payload(p) => (p.lead_in, p.msg_len),
        };
        let end = first + rec.len() as u64;
        if end <= lead || first >= lead + len {
            return Ok(());
        }
        let from = lead.saturating_sub(first) as usize;
        let to = ((lead + len).min(end) - first) as usize;
        let part = &rec[from..to];
        match self {
            Sink::Audio(a) => a.push(part),
            Sink::Text(t) => {
                t.sums.push_divided(part, t.gain);
                Ok(())
            }
            Sink::Payload(p) => p.push(part),
        }
    }

    /// `n` samples from stream index `first` never arrived: silence.
    pub fn gap(&mut self, first: u64, n: u64) -> Result<()> {
        const CHUNK: u64 = 1 << 16;
        let zeros = vec![0.0; CHUNK.min(n) as usize];
        let mut at = first;
        while at < first + n {
            let k = CHUNK.min(first + n - at);
            self.push(at, &zeros[..k as usize])?;
            at += k;
        }
        Ok(())
    }

    /// The end of the stream. A missing end of the message is padded with
    /// silence only up to `pad_limit` samples (the receiver's bound on
    /// missing data, see `max_gap`).
    pub fn finish(self, pad_limit: u64) -> Result<Finished> {
        match self {
            Sink::Audio(a) => a.finish(pad_limit),
            Sink::Text(t) => t.finish(),
            Sink::Payload(p) => p.finish(),
        }
    }
}

impl AudioSink {
    fn push(&mut self, part: &[f64]) -> Result<()> {
        self.scratch.clear();
        let inv = 1.0 / self.gain;
        self.scratch.extend(part.iter().map(|v| v * inv));
        if let Some(f) = &mut self.post {
            self.filtered.clear();
            f.push(&self.scratch, &mut self.filtered);
            std::mem::swap(&mut self.scratch, &mut self.filtered);
        }
        self.rate_convert()
    }

    /// The post-filter's last samples, at the end of the message.
    fn flush_post(&mut self) -> Result<()> {
        if let Some(f) = &mut self.post {
            self.scratch.clear();
            f.finish(&mut self.scratch);
            self.rate_convert()?;
        }
        Ok(())
    }

    /// `scratch` (at the simulation rate) on to the original rate and out.
    fn rate_convert(&mut self) -> Result<()> {
        match &mut self.resampler {
            None => {
                let s = std::mem::take(&mut self.scratch);
                self.emit(&s)?;
                self.scratch = s;
            }
            Some(r) => {
                self.resampled.clear();
                r.process(&self.scratch, &mut self.resampled)?;
                let s = std::mem::take(&mut self.resampled);
                self.emit(&s)?;
                self.resampled = s;
            }
        }
        Ok(())
    }

    /// Samples at the original rate: write, score, never past `orig_len`.
    fn emit(&mut self, x: &[f64]) -> Result<()> {
        let room = self.orig_len.saturating_sub(self.done) as usize;
        let x = &x[..x.len().min(room)];
        if x.is_empty() {
            return Ok(());
        }
        if let Some(w) = &mut self.writer {
            w.write(x)?;
        }
        if let Some(r) = &mut self.reference {
            self.ref_buf.clear();
            let got = r.read_mono(&mut self.ref_buf, x.len())?;
            self.written.clear();
            self.scored_clipped += self.format.as_written(&x[..got], &mut self.written);
            self.metrics.push(&self.ref_buf[..got], &self.written);
            self.signal_metrics.push(&self.ref_buf[..got], &x[..got]);
        }
        self.done += x.len() as u64;
        Ok(())
    }

    fn finish(mut self, pad_limit: u64) -> Result<Finished> {
        self.flush_post()?;
        if let Some(mut r) = self.resampler.take() {
            let mut tail = Vec::new();
            r.finish(&mut tail)?;
            self.emit(&tail)?;
        }
        let mut notes = Vec::new();
        let missing = self.orig_len.saturating_sub(self.done);
        let padded = if missing <= pad_limit { missing } else { 0 };
        if missing > pad_limit {
            notes.push(format!(
                "{missing} samples missing at the end, more than the {pad_limit} filled with silence: the output is short"
            ));
        } else if padded > 0 {
            notes.push(format!(
                "padded {padded} missing samples at the end with silence"
            ));
            let zeros = vec![0.0; padded.min(1 << 16) as usize];
            while self.done < self.orig_len && padded > 0 {
                let k = (self.orig_len - self.done).min(zeros.len() as u64) as usize;
                self.emit(&zeros[..k])?;
            }
        }
        match &self.writer {
            Some(w) if w.clipped() > 0 => notes.push(format!(
                "{} samples were clipped to full scale in the output (its format is integer PCM)",
                w.clipped()
            )),
            None if self.scored_clipped > 0 => notes.push(format!(
                "{} samples would be clipped to full scale in the output (its format is integer PCM), and are scored clipped",
                self.scored_clipped
            )),
            _ => {}
        }
        let reference_channels = self.reference.as_ref().map(|r| r.info().channels);
        if let Some(ch) = reference_channels.filter(|&c| c > 1) {
            notes.push(format!(
                "the reference has {ch} channels; the transmitter sends one (it downmixes to the mean of the channels), so the output is mono and is scored against the reference's downmix"
            ));
        }
        if self.metrics.identical() {
            notes.push(format!(
                "the output equals the reference sample for sample ({} samples)",
                self.metrics.samples()
            ));
        }
        Ok(Finished {
            scores: match self.reference {
                Some(_) => self.metrics.scores(),
                None => Scores::default(),
            },
            scored: match &self.reference {
                Some(_) => {
                    let signal = self.signal_metrics.scores();
                    Scored {
                        scored: Some(format!(
                            "the output as its WAV holds it ({}, mono)",
                            self.format.describe()
                        )),
                        signal_snr_db: signal.snr_db,
                        signal_seg_snr_db: signal.seg_snr_db,
                        reference_channels,
                        downmixed: reference_channels.map(|c| c > 1),
                    }
                }
                None => Scored::default(),
            },
            notes,
            padded,
            output: self.writer.take().map(Output::Audio),
            ..Finished::default()
        })
    }
}

impl TextSink {
    fn finish(self) -> Result<Finished> {
        let mut f = Finished::default();
        match self.sums.demodulate() {
            Ok(d) => {
                f.scores.text_crc_ok = Some(d.crc_ok);
                if let Some(r) = &self.reference {
                    let want = text::frame_bytes(r)?;
                    f.scores.bits = Some(want.len() as u64 * 8);
                    f.scores.bit_errors = Some(bit_errors(&d.raw, &want));
                }
                if self.wants_output {
                    f.output = Some(Output::Text(d.payload));
                }
                if !d.crc_ok {
                    f.notes
                        .push("text CRC failed: the recovered text has errors".into());
                }
            }
            Err(e) => {
                f.scores.text_crc_ok = Some(false);
                f.notes.push(format!("text could not be decoded: {e}"));
                if let Some(r) = &self.reference {
                    let want = text::frame_bytes(r)?;
                    let got = self.sums.bits();
                    f.scores.bits = Some(want.len() as u64 * 8);
                    f.scores.bit_errors =
                        Some(bit_errors(&got[..got.len().min(want.len())], &want));
                }
            }
        }
        Ok(f)
    }
}
