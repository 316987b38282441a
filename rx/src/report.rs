//! The receiver's report: its measurements (JSON keys are stable) and
//! the human summary, written to stdout.

use std::io::Write;

use chaomask_core::metrics::Scores;

use crate::{Outcome, Result, RxError};

/// The receiver's measurements. JSON keys are stable.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct RxReport {
    /// What the reception came to (see [`crate::outcome`]); its exit code.
    pub status: Outcome,
    /// The exit code that `status` gives.
    pub exit_code: i32,
    /// The endpoint received from (`--from`).
    pub from: String,
    /// The oscillator model and its parameters, described.
    pub model: String,
    /// The held gain, when `--beta` is a number.
    pub beta: Option<f64>,
    /// The coupling used, in words.
    pub coupling: String,
    /// The slave's seed for its start state.
    pub seed: u64,
    /// The message kind (`audio`, `text`, `payload-text`, ...).
    pub kind: String,
    /// The state that carried the message: 1 (x1) or 3 (x3).
    pub masked_state: u8,
    /// The sample clock (Hz).
    pub sample_rate: u32,
    /// Oscillator time units per sample.
    pub dt: f64,
    /// The wire format's name.
    pub wire: String,
    /// Samples of pure chaos before the message.
    pub lead_in: u64,
    /// Samples the stream covered (lead-in and message, gaps included).
    pub samples: u64,
    /// Samples that arrived with data (`samples` counts gaps too).
    pub samples_received: u64,
    /// Message samples after the lead-in (from the header).
    pub message_samples: u64,
    /// Data frames received.
    pub frames: u64,
    /// UDP frames lost.
    pub frames_lost: u64,
    /// Samples lost (never arrived).
    pub samples_lost: u64,
    /// UDP frames received more than once.
    pub duplicates: u64,
    /// UDP frames received out of order.
    pub reordered: u64,
    /// UDP datagrams ignored: another stream, another peer, not a frame.
    pub ignored_datagrams: u64,
    /// Gaps in the sample stream (runs of lost samples).
    pub gaps: u64,
    /// Longest time to re-lock after a gap (seconds); none without gaps.
    pub resync_max_s: Option<f64>,
    /// Mean time to re-lock after a gap (seconds); none without gaps.
    pub resync_mean_s: Option<f64>,
    /// |e2| below this counts as locked.
    pub sync_threshold: f64,
    /// Time to lock in the lead-in (seconds); none when not locked when
    /// the message started.
    pub sync_time_s: Option<f64>,
    /// The receiver was locked when the message started.
    pub locked_at_message: bool,
    /// RMS of |e2| over the message samples.
    pub residual_e2_rms: f64,
    /// Largest |e2| over the message samples.
    pub residual_e2_max: f64,
    /// The stream CRC matched; none when it could not be checked.
    pub crc_ok: Option<bool>,
    /// Scores of the output as its file holds it (after the output
    /// format's rounding and clipping, mono), whether or not it is written.
    #[serde(flatten)]
    pub scores: Scores,
    /// What the scores are of (JSON keys at the top level too).
    #[serde(flatten)]
    pub scored: Scored,
    /// A digital payload's decoding, repair and opening (payloads only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub payload: Option<crate::payload::PayloadReport>,
    /// Where the recovered message was written, if it was.
    pub output: Option<String>,
    /// Wall time of the reception (seconds).
    pub elapsed_s: f64,
    /// Stream seconds received per wall second.
    pub realtime_factor: f64,
    /// What the reception noted for the user.
    pub notes: Vec<String>,
    /// The receiver's unmasked state and sync error, sample by sample,
    /// when the caller asked for them (`RxArgs::record_trace`; the report
    /// plots them). Not part of the JSON.
    #[serde(skip)]
    pub trace: Option<Trace>,
}

/// What the receiver computed at every sample of one run: its unmasked
/// state (`y_k` less nothing: the message and the residual) and its sync
/// error e2 = y2 − x2. A gap (UDP loss) is NaN in both.
#[derive(Debug, Clone, Default)]
pub struct Trace {
    /// The unmasked state, one value per sample.
    pub unmasked: Vec<f64>,
    /// The sync error e2 = y2 − x2, one value per sample.
    pub e2: Vec<f64>,
}

/// What an audio reception's scores are of: the output as its file holds
/// it, against the reference's mono downmix; and the recovered signal
/// before the output format's rounding. All `None` without a reference.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct Scored {
    /// In words: `the output as its WAV holds it (16-bit integer PCM, mono)`.
    pub scored: Option<String>,
    /// The recovered signal's SNR before the output format's rounding
    /// (what an in-process `chaomask sweep` scores).
    pub signal_snr_db: Option<f64>,
    /// The recovered signal's segmental SNR before that rounding (dB).
    pub signal_seg_snr_db: Option<f64>,
    /// The reference's channels; the output is mono, so a reference of
    /// more is scored through its downmix (`downmixed`).
    pub reference_channels: Option<u16>,
    /// The reference was downmixed to mono to score it.
    pub downmixed: Option<bool>,
}

fn opt(v: Option<f64>, unit: &str) -> String {
    v.map(|x| format!("{x:.2}{unit}"))
        .unwrap_or_else(|| "-".into())
}

/// Write `text` to stdout. A closed stdout (`chaomask-rx ... | head -1`,
/// the usual way a script reads the listening line) is not an error: the
/// reception and its files are done by now.
pub(crate) fn print_stdout(text: &str) -> Result<()> {
    chaomask_cli::write_stdout(text).map_err(RxError::Stdout)
}

/// The human report.
pub(crate) fn format_report(r: &RxReport) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let _ = writeln!(s, "chaomask-rx <- {}", r.from);
    let _ = writeln!(
        s,
        "  status: {} (exit {})",
        r.status.describe(),
        r.exit_code
    );
    let _ = writeln!(
        s,
        "  key: {}; coupling: {}; slave seed {}",
        r.model, r.coupling, r.seed
    );
    let _ = writeln!(
        s,
        "  {} message under x{}, {} Hz, dt {:.6}, wire {}",
        r.kind, r.masked_state, r.sample_rate, r.dt, r.wire
    );
    let _ = writeln!(
        s,
        "  received {} samples in {} frames; lost {} samples ({} frames, {} gaps); duplicates {}, reordered {}",
        r.samples, r.frames, r.samples_lost, r.frames_lost, r.gaps, r.duplicates, r.reordered
    );
    if r.ignored_datagrams > 0 {
        let _ = writeln!(
            s,
            "  ignored {} datagrams (another stream or peer, or not a frame)",
            r.ignored_datagrams
        );
    }
    let _ = match r.sync_time_s {
        Some(t) => writeln!(
            s,
            "  locked after {t:.4} s (|e2| < {:e}); lead-in {:.4} s",
            r.sync_threshold,
            r.lead_in as f64 / r.sample_rate as f64
        ),
        None => writeln!(
            s,
            "  NOT locked when the message started (|e2| threshold {:e})",
            r.sync_threshold
        ),
    };
    if r.gaps > 0 {
        let _ = writeln!(
            s,
            "  re-locked after gaps: mean {}, max {}",
            opt(r.resync_mean_s, " s"),
            opt(r.resync_max_s, " s")
        );
    }
    let _ = writeln!(
        s,
        "  residual |e2| after lock: rms {:.3e}, max {:.3e}",
        r.residual_e2_rms, r.residual_e2_max
    );
    if let Some(ok) = r.crc_ok {
        let _ = writeln!(s, "  stream CRC: {}", if ok { "ok" } else { "MISMATCH" });
    }
    let corr = r
        .scores
        .correlation
        .map(|c| format!("{c:.6}"))
        .unwrap_or_else(|| "-".into());
    let scored = r.scored.scored.as_deref().unwrap_or("the output");
    if r.scores.identical_to_reference == Some(true) {
        let _ = writeln!(
            s,
            "  scored {scored}: identical to the reference, sample for sample"
        );
    } else if r.scores.snr_db.is_some() {
        let _ = writeln!(
            s,
            "  scored {scored}: SNR {}, segmental SNR {}, correlation {corr}",
            opt(r.scores.snr_db, " dB"),
            opt(r.scores.seg_snr_db, " dB"),
        );
    }
    if r.scored.signal_snr_db.is_some() {
        let _ = writeln!(
            s,
            "  the recovered signal before that rounding: SNR {}, segmental SNR {}",
            opt(r.scored.signal_snr_db, " dB"),
            opt(r.scored.signal_seg_snr_db, " dB"),
        );
    }
    if let Some(p) = &r.payload {
        let _ = writeln!(
            s,
            "  payload: {} bytes ({}), {} bits per symbol, depth {}, {:.3} bits per sample: {}",
            p.bytes,
            p.content,
            p.bits_per_symbol,
            p.depth,
            p.bits_per_sample,
            match p.verdict {
                crate::payload::Verdict::Ok => "decoded whole",
                crate::payload::Verdict::Unrepairable => "BEYOND REPAIR",
                crate::payload::Verdict::DigestMismatch => "NOT WHAT WAS SENT (digest)",
                crate::payload::Verdict::AuthenticationFailed => "AUTHENTICATION FAILED",
                crate::payload::Verdict::WrongKey => "NOT FOR THIS KEY",
            }
        );
        let _ = writeln!(
            s,
            "  before the repair: symbol error rate {:.2e}, bit error rate {:.2e} ({} wrong decisions); noise floor {:.2e} of the level full scale",
            p.uncoded_symbol_error_rate,
            p.uncoded_bit_error_rate,
            p.symbols_corrected,
            p.noise_floor
        );
        if let Some(a) = p.authenticated {
            let _ = writeln!(
                s,
                "  sealed (age): {}",
                if a {
                    format!(
                        "authenticated, {} bytes of plaintext",
                        p.plaintext_bytes.unwrap_or(0)
                    )
                } else {
                    "authentication failed".into()
                }
            );
        }
        if let (Some(b), Some(e)) = (r.scores.bits, r.scores.bit_errors) {
            let _ = writeln!(
                s,
                "  against the reference: {e} bit errors in {b} bits{}",
                if e == 0 { " (byte-identical)" } else { "" }
            );
        }
        if let Some(c) = &p.ciphertext {
            let _ = writeln!(s, "  kept the sealed file (age ciphertext) as {c}");
        }
    } else if let Some(b) = r.scores.bits {
        let _ = writeln!(
            s,
            "  text: {} bit errors out of {b}; CRC {}",
            r.scores.bit_errors.unwrap_or(0),
            match r.scores.text_crc_ok {
                Some(true) => "passed",
                Some(false) => "FAILED",
                None => "-",
            }
        );
    } else if let Some(ok) = r.scores.text_crc_ok {
        let _ = writeln!(s, "  text CRC {}", if ok { "passed" } else { "FAILED" });
    }
    if let Some(o) = &r.output {
        let _ = writeln!(s, "  wrote {o}");
    }
    for n in &r.notes {
        let _ = writeln!(s, "  note: {n}");
    }
    let _ = writeln!(
        s,
        "  {:.3} s wall from the header to the end, {:.1}x real time",
        r.elapsed_s, r.realtime_factor
    );
    s
}

/// `chaomask-rx: listening on WHERE` on standard error (unbuffered), also
/// with `--quiet`: a parent process waits for it.
pub(crate) fn announce(place: &str) {
    let _ = writeln!(std::io::stderr(), "chaomask-rx: listening on {place}");
}

/// The stream as its header describes it, and how it is received
/// (`--verbose`).
pub(crate) fn stream_line(
    h: &chaomask_channel::Header,
    coupling: &chaomask_core::link::Coupling,
    thr: f64,
) -> String {
    format!(
        "{} under x{}, {} Hz, dt = {:.6} time units/sample, wire {}, lead-in {} samples, {} message samples; coupling {coupling}; lock at |e2| < {thr:e}",
        format!("{:?}", h.kind).to_lowercase(),
        h.masked_state,
        h.sample_rate,
        h.dt,
        h.wire.name(),
        h.lead_in,
        h.message_len.unwrap_or(0)
    )
}
