//! chaomask-tx: the transmitter. Reads a message (WAV or text), runs the
//! master oscillator on the message's sample clock, hides the message
//! under x1 or x3, and streams `[x2, x_k + m]` per sample to an endpoint.
//!
//! # Layout
//! - [`TxArgs`]: the flags (clap), validated into a [`plan::TxPlan`] once.
//! - [`plan`]: time scale, masking level, lead-in, wire format: everything
//!   decided before the first sample.
//! - [`run`]: the streaming loop (tokio, one thread).

#![warn(missing_docs)]

pub mod audio;
pub mod error;
pub mod payload;
pub mod plan;

use std::path::PathBuf;
use std::time::{Duration, Instant};

use chaomask_channel::{Crc, Data, End, Endpoint, Frame, FrameSender, SendOptions};
use chaomask_cli::{ModelArgs, fmt_seconds};
use clap::Parser;

pub use error::{Result, TxError};
pub use plan::{MessageSource, TxPlan};

/// Transmit a masked message.
#[derive(Parser, Debug, Clone)]
#[command(
    name = "chaomask-tx",
    version = chaomask_cli::VERSION,
    about = "chaomask transmitter"
)]
pub struct TxArgs {
    /// Message WAV (PCM 8/16/24/32-bit or 32-bit float, any channels, any
    /// rate), masked as audio; with --seal, --seal-passphrase-file,
    /// --sealed-input or --as-bytes, any file, sent byte for byte as a
    /// digital payload. `-` reads it from standard input (a streamed WAV,
    /// as sox or ffmpeg write to a pipe, is fine).
    #[arg(long, group = "message")]
    pub input: Option<PathBuf>,
    /// Seal --input (any file) with age to this recipient (age1…, as
    /// `chaomask keygen` prints it) and send the sealed file as a digital
    /// payload; `chaomask-rx --identity` opens it.
    #[arg(long, value_name = "AGE1…", requires = "input")]
    pub seal: Option<String>,
    /// Seal --input with age's scrypt passphrase mode instead; the
    /// passphrase is this file (the whole file, less one final line break).
    #[arg(long, conflicts_with = "seal", requires = "input")]
    pub seal_passphrase_file: Option<PathBuf>,
    /// --input is an age file already (sealed by `age` or `chaomask`):
    /// send it as the sealed payload, unchanged.
    #[arg(long, conflicts_with_all = ["seal", "seal_passphrase_file"], requires = "input")]
    pub sealed_input: bool,
    /// Send --input's bytes unsealed as a digital payload (any file; no
    /// confidentiality, see README Security).
    #[arg(long, conflicts_with_all = ["seal", "seal_passphrase_file", "sealed_input"], requires = "input")]
    pub as_bytes: bool,
    /// Payload bits per symbol (1 to 16), or `auto`: the most that the
    /// wire's noise floor (measured by a trial run of this link) carries
    /// with a 3 dB margin and a codeword failure rate under 1e-9.
    #[arg(long, default_value = "auto")]
    pub bits_per_symbol: String,
    /// Payload interleaver depth in RS codewords (1 to 255): a burst of
    /// bad samples is spread over this many codewords.
    #[arg(long, default_value_t = chaomask_core::payload::DEFAULT_DEPTH)]
    pub depth: u16,
    /// Message text (UTF-8).
    #[arg(long, group = "message")]
    pub text: Option<String>,
    /// Message text from a UTF-8 file (`-`: standard input).
    #[arg(long, group = "message")]
    pub text_file: Option<PathBuf>,
    /// Where to send: tcp://HOST:PORT, udp://HOST:PORT, file:PATH.wav, or
    /// audio or audio:DEVICE (the sound card; needs the `audio` feature).
    #[arg(
        long,
        required_unless_present = "list_devices",
        default_value = "",
        hide_default_value = true
    )]
    pub to: String,
    /// List the sound-card devices (for audio:DEVICE) and exit.
    #[arg(long)]
    pub list_devices: bool,
    /// What errors call `--input` (standard input, once spooled to a
    /// file whose path means nothing to the user); not a flag.
    #[arg(skip)]
    pub input_name: Option<std::path::PathBuf>,
    /// The model and key flags, shared with the receiver (clap ignores a
    /// doc comment on a flattened field).
    #[command(flatten)]
    pub model: ModelArgs,
    /// State that carries the message: x1 or x3.
    #[arg(long, default_value = "x1")]
    pub mask: String,
    /// Message RMS relative to the masked state's AC RMS (dB): its
    /// fluctuation about its mean, what actually covers the message (x1's
    /// mean carries nearly half its power and hides nothing).
    #[arg(long, default_value_t = -30.0, allow_hyphen_values = true)]
    pub level_db: f64,
    /// Where the sync signal x2's RMS frequency (sqrt(-b)/2pi cycles per
    /// time unit, or the key file's `carrier_nu`) sits in the audio band
    /// (Hz): sets the oscillator's time units per sample. Default: 1000, or fs/16 below a
    /// 16 kHz sample clock (500 Hz for 8 kHz telephone audio).
    #[arg(long)]
    pub carrier_hz: Option<f64>,
    /// Simulation sample rate (Hz); default: the WAV's own rate (16000 for text).
    #[arg(long)]
    pub rate: Option<u32>,
    /// Wire format: f32 | f64 (network) or pcm16 | f32 (file). Default:
    /// f32 on the network, pcm16 in a file.
    #[arg(long)]
    pub format: Option<String>,
    /// Pace the stream at the sample clock (default: as fast as the receiver takes it).
    #[arg(long)]
    pub realtime: bool,
    /// Pace the stream at this multiple of real time. UDP has no flow
    /// control, so udp:// defaults to 20x (a receiver's socket buffer
    /// overflows otherwise); TCP and files are unpaced by default.
    #[arg(long, conflicts_with = "realtime")]
    pub pace: Option<f64>,
    /// Seed for the master's initial state (printed; ignored when the key has one).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Design the lead-in for a receiver holding the paper's u = beta e2
    /// (default: for the receiver designed on the discrete map, as
    /// `chaomask-rx --beta auto`).
    #[arg(long, allow_hyphen_values = true)]
    pub design_beta: Option<f64>,
    /// Override the lead-in (seconds of pure chaos before the message).
    #[arg(long)]
    pub lead_in_s: Option<f64>,
    /// Text: send it as analog ±1 symbols of this many samples per bit
    /// (the text mode before payloads) instead of as a payload.
    #[arg(long)]
    pub symbol_len: Option<u32>,
    /// Sample pairs per data frame.
    #[arg(long, default_value_t = 4096)]
    pub frame_pairs: usize,
    /// Channel impairments applied to the transmitted signals, e.g.
    /// "awgn:masked=40dB;quantize:12;loss:2%" (loss/reorder/duplicate on
    /// udp:// only). See `chaomask_channel::impair` for the grammar.
    #[arg(long)]
    pub impair: Option<String>,
    /// Seed of the impairments' noise and packet fates (printed).
    #[arg(long, default_value_t = 7)]
    pub impair_seed: u64,
    /// Replace an existing transmission file.
    #[arg(long)]
    pub force: bool,
    /// Give up connecting after this many seconds.
    #[arg(long, default_value_t = 5.0)]
    pub connect_timeout_s: f64,
    /// UDP: send under this stream id (16 hex digits; default: derived
    /// from the key, as the receiver expects it by default, so a stranger
    /// without the key cannot take the reception; printed).
    #[arg(long)]
    pub stream_id: Option<String>,
    /// Give up when the receiver takes no data for this many seconds (a
    /// stopped or stalled receiver).
    #[arg(long, default_value_t = 30.0)]
    pub send_timeout_s: f64,
    /// Print the summary as JSON on stdout (one document).
    #[arg(long)]
    pub json: bool,
    /// `-v`/`-q` (clap ignores a doc comment on a flattened field).
    #[command(flatten)]
    pub verbosity: chaomask_cli::Verbosity,
}

/// Most bytes of a message WAV read from standard input (4 GiB, the
/// largest WAV there is).
pub const MAX_STDIN_BYTES: u64 = 1 << 32;

/// What was sent.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct TxReport {
    /// The endpoint sent to (`--to`).
    pub to: String,
    /// The oscillator model and its parameters, described.
    pub model: String,
    /// The key's seed.
    pub seed: u64,
    /// The master's start state `[x1, x2, x3]`.
    pub x0: [f64; 3],
    /// The state that carries the message: `x1` or `x3`.
    pub mask: String,
    /// The sample clock (Hz).
    pub sample_rate: u32,
    /// Oscillator time units per sample.
    pub dt: f64,
    /// Where the chaos (x2's spectral peak) sits on the sample clock (Hz).
    pub carrier_hz: f64,
    /// x2's spectral peak in the model's own time (cycles per time unit).
    pub carrier_nu: f64,
    /// Message RMS relative to the masked state's AC RMS (dB, `--level-db`).
    pub level_db: f64,
    /// Gain applied to the message (the receiver divides by it).
    pub msg_gain: f64,
    /// Samples of pure chaos before the message.
    pub lead_in: u64,
    /// The lead-in in seconds on the sample clock.
    pub lead_in_s: f64,
    /// The receiver map's conditional exponent with `design` (per time unit;
    /// negative: it synchronises).
    pub link_cle: f64,
    /// The receiver coupling the lead-in was designed for.
    pub design: String,
    /// Message samples after the lead-in.
    pub message_samples: u64,
    /// Samples sent in all (lead-in and message).
    pub total_samples: u64,
    /// Data frames sent.
    pub frames: u64,
    /// CRC-32 of the stream, as sent in its end frame.
    pub crc32: u32,
    /// The wire format's name.
    pub wire: String,
    /// The UDP session's stream id (16 hex digits).
    pub stream_id: Option<String>,
    /// The `--impair` specification applied, if any.
    pub impair: Option<String>,
    /// Seed of the impairments' randomness (`--impair-seed`).
    pub impair_seed: u64,
    /// The digital payload's shape and rate (payloads only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub payload: Option<plan::PayloadPlan>,
    /// What the plan noted for the user (downmixing, resampling, ...).
    pub notes: Vec<String>,
    /// Wall time of the run (seconds).
    pub elapsed_s: f64,
    /// Stream seconds sent per wall second.
    pub realtime_factor: f64,
}

/// Transmit as the flags ask (or list the sound-card devices) and report
/// what was sent.
pub fn run(args: &TxArgs) -> Result<TxReport> {
    let t0 = Instant::now();
    if args.list_devices {
        audio::print_devices()?;
        return Ok(TxReport::default());
    }
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(TxError::Runtime)?;
    // The signal handlers go in first, before standard input is spooled
    // or the key checked: a signal at any point takes the one shutdown
    // path (and a transmission file's temporary is removed with the
    // stream it belongs to).
    let mut stop = Box::pin({
        let _in_runtime = rt.enter();
        chaomask_channel::shutdown::os_shutdown()
    });
    let owned = args.clone();
    let prepared = rt.block_on(async {
        tokio::select! {
            r = tokio::task::spawn_blocking(move || prepare_run(owned)) => Ok(r),
            why = &mut stop => Err(why),
        }
    });
    let (_spool, args, endpoint, mut plan) = match prepared {
        Ok(Ok(r)) => r?,
        Ok(Err(join)) => std::panic::resume_unwind(join.into_panic()),
        Err(why) => {
            // The preparation may be blocked reading standard input: leave
            // it, do not wait for it.
            rt.shutdown_background();
            return Err(TxError::StoppedBeforeStream(why));
        }
    };
    let args = &args;
    args.verbosity.detail(format_args!(
        "chaomask-tx: plan: {}; sample clock {} Hz, dt = {:.6} time units/sample (chaos peak at {} Hz); lead-in {} samples for {}; {} message samples; wire {}",
        plan.model.describe(),
        plan.header.sample_rate,
        plan.header.dt,
        plan.link.carrier_hz,
        plan.header.lead_in,
        plan.link.coupling,
        plan.header.message_len.unwrap_or(0),
        plan.header.wire.name()
    ));
    // A signal drops the stream where it stands.
    let report = rt.block_on(async {
        tokio::select! {
            r = stream(args, &endpoint, &mut plan, t0) => r,
            why = &mut stop => Err(TxError::Stopped(why)),
        }
    })?;
    let text = if args.json {
        Some(serde_json::to_string_pretty(&report).map_err(TxError::Report)? + "\n")
    } else {
        args.verbosity.normal().then(|| format_report(&report))
    };
    if let Some(text) = text {
        // A failing stdout comes after the transmission: say it was made.
        chaomask_cli::write_stdout(&text).map_err(|source| TxError::ReportNotPrinted {
            to: args.to.clone(),
            source,
        })?;
    }
    Ok(report)
}

/// Everything before the stream, off the signal-watching thread: standard
/// input spooled (`--input -`: the message is read twice, scanned then
/// streamed, so it goes to an anonymous temporary file first, bounded),
/// the endpoint, the audio rate, the plan (the key's orbit check).
fn prepare_run(args: TxArgs) -> Result<(Option<chaomask_cli::Spool>, TxArgs, Endpoint, TxPlan)> {
    let mut spool = None;
    let args = if args.input.as_deref() == Some(std::path::Path::new("-")) {
        let s = chaomask_cli::spool_stdin(MAX_STDIN_BYTES)?;
        let a = TxArgs {
            input: Some(s.path().to_path_buf()),
            input_name: Some("standard input".into()),
            ..args
        };
        spool = Some(s);
        a
    } else {
        args
    };
    let endpoint = Endpoint::parse(&args.to)?;
    let args = audio::prepare(&args, &endpoint)?;
    let plan = TxPlan::new(&args, &endpoint)?;
    Ok((spool, args, endpoint, plan))
}

async fn stream(
    args: &TxArgs,
    endpoint: &Endpoint,
    plan: &mut TxPlan,
    t0: Instant,
) -> Result<TxReport> {
    let opts = SendOptions {
        force: args.force,
        connect_timeout: plan.connect_timeout,
        udp_stream_id: Some(
            args.stream_id
                .as_deref()
                .map(|s| chaomask_cli::stream_id("--stream-id", s))
                .transpose()?
                .unwrap_or_else(|| plan.model.stream_id()),
        ),
    };
    let mut sender = FrameSender::open_with(endpoint, &opts, &audio::options(args, plan))
        .await
        .map_err(|source| TxError::Endpoint {
            during: "opening",
            endpoint: args.to.clone(),
            source,
        })?;
    let mut impair = plan.impairments(args)?;
    let stream_id = sender.udp_stream_id();
    if let (Some(spec), FrameSender::Udp(u)) = (&plan.impair_spec, &mut sender)
        && !spec.packet.is_none()
    {
        u.set_packet_impairments(spec.packet, args.impair_seed)?;
    }
    let bound = SendBound {
        endpoint: &args.to,
        timeout_s: args.send_timeout_s,
        timeout: plan.send_timeout,
        total: plan.total_samples(),
    };
    bound
        .send(&mut sender, &Frame::Header(plan.header.clone()), 0)
        .await?;
    let kind = plan.header.wire.sample_kind();
    let fs = plan.header.sample_rate as f64;
    let n_frame = args.frame_pairs;
    let mut msg = Vec::with_capacity(n_frame);
    let mut pairs = vec![[0.0; 2]; n_frame];
    let mut crc = Crc::with_header(&plan.header);
    let (mut sent, mut seq) = (0u64, 0u64);
    let pace = match (args.realtime, args.pace, endpoint) {
        (true, _, _) => Some(1.0),
        (false, Some(x), _) => Some(x),
        (false, None, Endpoint::Udp { .. }) => Some(20.0),
        _ => None,
    };
    // Paced sends (--realtime, --pace, UDP) take as long as the message:
    // their progress is shown (the sound card has its level meter).
    let progress = match (pace, endpoint) {
        (Some(_), e) if !matches!(e, Endpoint::Audio { .. }) => chaomask_cli::Progress::new(
            "chaomask-tx",
            "samples",
            plan.total_samples(),
            args.verbosity,
        ),
        _ => chaomask_cli::Progress::silent(),
    };
    let start = tokio::time::Instant::now();
    loop {
        msg.clear();
        plan.next_block(&mut msg, n_frame)?;
        if msg.is_empty() {
            break;
        }
        pairs.resize(msg.len(), [0.0; 2]);
        plan.tx.process_into(&msg, &mut pairs);
        if let Some(imp) = impair.as_mut() {
            imp.process(&mut pairs);
        }
        let data = Data {
            seq,
            first_sample: sent,
            format: kind,
            pairs: std::mem::take(&mut pairs),
        };
        crc.update_frame(&data);
        let frame = Frame::Data(data);
        bound.send(&mut sender, &frame, sent).await?;
        if let Frame::Data(d) = frame {
            pairs = d.pairs;
        }
        sent += msg.len() as u64;
        seq += 1;
        progress.set(sent);
        if let Some(x) = pace {
            tokio::time::sleep_until(start + Duration::from_secs_f64(sent as f64 / fs / x)).await;
        }
    }
    let end = End {
        total_samples: sent,
        total_frames: seq,
        crc32: crc.value(),
    };
    progress.finish();
    bound.send(&mut sender, &Frame::End(end), sent).await?;
    sender.finish().await.map_err(|source| TxError::Endpoint {
        during: "finishing",
        endpoint: args.to.clone(),
        source,
    })?;
    if sent != plan.total_samples() {
        return Err(TxError::Shortfall {
            sent,
            planned: plan.total_samples(),
        });
    }
    let elapsed = t0.elapsed().as_secs_f64();
    Ok(TxReport {
        to: args.to.clone(),
        model: plan.model.describe(),
        seed: args.seed,
        x0: plan.x0,
        mask: args.mask.clone(),
        sample_rate: plan.header.sample_rate,
        dt: plan.header.dt,
        carrier_hz: plan.link.carrier_hz,
        carrier_nu: plan.link.carrier_nu,
        level_db: args.level_db,
        msg_gain: plan.header.msg_gain,
        lead_in: plan.header.lead_in,
        lead_in_s: plan.header.lead_in as f64 / fs,
        link_cle: plan.link.cle,
        design: plan.link.coupling.to_string(),
        message_samples: plan.header.message_len.unwrap_or(0),
        total_samples: sent,
        frames: seq,
        crc32: end.crc32,
        wire: plan.header.wire.name().to_string(),
        stream_id: stream_id.map(|id| format!("{id:016x}")),
        impair: plan.impair_spec.as_ref().map(|s| s.to_string()),
        impair_seed: args.impair_seed,
        payload: plan.payload.clone(),
        notes: plan.notes.clone(),
        elapsed_s: elapsed,
        realtime_factor: sent as f64 / fs / elapsed,
    })
}

/// Every send is bounded in time, and a failure names the endpoint and
/// how far the stream got.
struct SendBound<'a> {
    endpoint: &'a str,
    timeout_s: f64,
    timeout: Duration,
    total: u64,
}

impl SendBound<'_> {
    async fn send(&self, sender: &mut FrameSender, frame: &Frame, sent: u64) -> Result<()> {
        match tokio::time::timeout(self.timeout, sender.send(frame)).await {
            Ok(Ok(())) => Ok(()),
            Ok(Err(source)) => Err(TxError::Send {
                endpoint: self.endpoint.to_string(),
                sent,
                total: self.total,
                source,
            }),
            Err(_) => Err(TxError::SendTimeout {
                endpoint: self.endpoint.to_string(),
                after_s: self.timeout_s,
                sent,
                total: self.total,
            }),
        }
    }
}

/// The human report.
fn format_report(r: &TxReport) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let _ = writeln!(s, "chaomask-tx -> {}", r.to);
    let _ = writeln!(s, "  key: {}", r.model);
    let _ = writeln!(
        s,
        "  master x0 = [{:.5}, {:.5}, {:.5}] (seed {}); message under {} at {} dB",
        r.x0[0], r.x0[1], r.x0[2], r.seed, r.mask, r.level_db
    );
    let _ = writeln!(
        s,
        "  sample clock {} Hz, dt = {:.6} time units/sample (x2 at {:.6} cycles/unit -> {} Hz)",
        r.sample_rate, r.dt, r.carrier_nu, r.carrier_hz
    );
    let _ = writeln!(
        s,
        "  lead-in {} samples = {} (receiver map CLE {:.4}/unit with {})",
        r.lead_in,
        fmt_seconds(r.lead_in_s),
        r.link_cle,
        r.design
    );
    let _ = writeln!(
        s,
        "  sent {} samples ({} message) in {} frames, wire {}, crc32 {:08x}",
        r.total_samples, r.message_samples, r.frames, r.wire, r.crc32
    );
    if let Some(p) = &r.payload {
        let _ = writeln!(
            s,
            "  payload: {} bytes ({}{}), {} bits per symbol ({}), interleaver depth {}, {:.3} bits per sample",
            p.bytes,
            p.content,
            p.sealed_with
                .map(|w| format!(", sealed to {w} from {} bytes", p.plain_bytes))
                .unwrap_or_default(),
            p.bits_per_symbol,
            p.chosen,
            p.depth,
            p.bits_per_sample
        );
        if let (Some(f), Some(m), Some(ser), Some(fail)) = (
            p.noise_floor,
            p.noise_max,
            p.trial_symbol_error_rate,
            p.predicted_codeword_failure,
        ) {
            let _ = writeln!(
                s,
                "  floor trial: recovery error RMS {f:.2e}, max {m:.2e} of the level full scale; symbol errors {ser:.1e} at {} bits, codeword failure {fail:.1e} expected",
                p.bits_per_symbol
            );
        }
    }
    if let Some(id) = &r.stream_id {
        let _ = writeln!(
            s,
            "  UDP stream id {id} (chaomask-rx --stream-id {id} accepts only it)"
        );
    }
    for n in &r.notes {
        let _ = writeln!(s, "  note: {n}");
    }
    let _ = writeln!(
        s,
        "  {:.3} s wall, {:.1}x real time",
        r.elapsed_s, r.realtime_factor
    );
    s
}
