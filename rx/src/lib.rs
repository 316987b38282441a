//! chaomask-rx: the receiver. Synchronises its slave oscillator from the
//! sync signal x2 alone (feedback from `e2 = y2 - x2`, designed for the
//! discrete map it steps, or the paper's `u = beta e2` held; at the
//! sample clock), recovers `m = s - y_k`, writes the message, and reports
//! how well it came back.
//!
//! # Layout
//! - [`RxArgs`]: the flags (clap).
//! - [`sink`]: where recovered samples go: a WAV at the original rate and
//!   depth (streamed), or decoded text; scoring against a reference.
//! - [`run`]: a reception from the flags (tokio, one thread); the steps
//!   of one (open, set up, frames, end, outcome, publish, report) are in
//!   `reception`.
//! - [`outcome`]: what a reception came to and its exit code.
//! - [`report`]: the measurements, the human summary and the
//!   "listening" line.
//! - `checks`: flag checks made before any work (loopback, output names).
//! - [`error`]: why a reception could not run or broke off.

#![warn(missing_docs)]

pub mod audio;
mod checks;
pub mod error;
mod lock;
pub mod outcome;
pub mod payload;
mod reception;
pub mod report;
pub mod sink;

use std::io::Write;
use std::path::PathBuf;

use chaomask_channel::{Endpoint, LinkDesign, RecvOptions, WireFormat};
use chaomask_cli::ModelArgs;
use chaomask_core::Params;
use chaomask_core::link::Coupling;
use clap::Parser;

pub use chaomask_channel::shutdown::os_shutdown;
pub use error::{Result, RxError};
pub use outcome::{Evidence, Outcome, failed_name};
pub use report::{RxReport, Trace};
use report::{format_report, print_stdout};

/// Receive and unmask a message.
#[derive(Parser, Debug, Clone)]
#[command(
    name = "chaomask-rx",
    version = chaomask_cli::VERSION,
    about = "chaomask receiver",
    after_help = "Exit codes (the same on every transport):\n  \
        0  ok: the message arrived whole, locked, every check passed\n  \
        1  could not run (a flag, a file, the key, a signal)\n  \
        2  the command line did not parse\n  \
        3  nothing received\n  \
        4  incomplete: samples or the end of the stream were lost\n  \
        5  integrity: a CRC or checksum failed, or a frame broke the protocol\n  \
        6  not locked before the message (wrong key?), or the receiver diverged\n  \
        7  sealed payload: not for this --identity (or a wrong passphrase)\n\
        On codes 2-7 nothing is written to --output (see --keep-failed; a\n\
        payload's bytes are never written unless they decoded whole and, sealed,\n\
        age authenticated them). Code 1 after an output was written means only\n\
        the report could not be written; the error names the output."
)]
pub struct RxArgs {
    /// Where to receive: tcp://HOST:PORT (listen), udp://HOST:PORT (bind),
    /// file:PATH.wav, or audio or audio:DEVICE (the sound card; `audio` feature).
    #[arg(
        long,
        required_unless_present = "list_devices",
        default_value = "",
        hide_default_value = true
    )]
    pub from: String,
    /// List the sound-card devices (for audio:DEVICE) and exit.
    #[arg(long)]
    pub list_devices: bool,
    /// audio: capture rate in Hz (default 48000 if the device has it); must
    /// be the transmitter's.
    #[arg(long)]
    pub rate: Option<u32>,
    /// Recovered message: a WAV (audio) or a text file; `-` writes it to
    /// standard output (the report then goes to standard error).
    #[arg(long)]
    pub output: Option<PathBuf>,
    /// The model and key flags, shared with the transmitter (clap ignores
    /// a doc comment on a flattened field).
    #[command(flatten)]
    pub model: ModelArgs,
    /// Receiver coupling from e2 = y2 - x2. `auto` (default): a gain
    /// designed on the discrete receiver map at the stream's time step
    /// (pole placement, see --sigma). A number: the paper's controller
    /// u = beta e2, sampled and held over each sample (e.g. -10; it
    /// diverges once |beta| dt is large).
    #[arg(long, default_value = "auto", allow_hyphen_values = true)]
    pub beta: String,
    /// Decay rate (per time unit) the `auto` design places the receiver's
    /// error poles at. Default: the one the transmitter sized its lead-in
    /// for (in the stream header); another value, or a numeric --beta that
    /// differs from the header's design, gets a warning naming both.
    #[arg(long)]
    pub sigma: Option<f64>,
    /// The original message (WAV or text file), for metrics; for a
    /// payload, the original file (compared byte for byte).
    #[arg(long)]
    pub reference: Option<PathBuf>,
    /// Open a sealed payload with this age identity file (from
    /// `chaomask keygen`, or age-keygen's).
    #[arg(long, value_name = "FILE")]
    pub identity: Option<PathBuf>,
    /// Open a sealed payload with the passphrase in this file (the whole
    /// file, less one final line break).
    #[arg(long, value_name = "FILE", conflicts_with = "identity")]
    pub passphrase_file: Option<PathBuf>,
    /// Also write the recovered sealed file (the age ciphertext as it
    /// arrived), which the reference `age -d` opens; only when it decoded
    /// whole (and, with a key, authenticated).
    #[arg(long, value_name = "PATH")]
    pub keep_ciphertext: Option<PathBuf>,
    /// Band-limit the recovered audio to the message band LOW-HIGH Hz
    /// (linear-phase FIR, 511 taps; default band 100-4000).
    #[arg(long, value_name = "LOW-HIGH", num_args = 0..=1, default_missing_value = "100-4000")]
    pub postfilter: Option<String>,
    /// Write the metrics as JSON to this file.
    #[arg(long)]
    pub metrics_json: Option<PathBuf>,
    /// Replace existing output files.
    #[arg(long)]
    pub force: bool,
    /// Write the recovered message even when the reception failed (lost
    /// data, an integrity failure, no lock), as NAME.failed.EXT.
    #[arg(long)]
    pub keep_failed: bool,
    /// `--output -`: `output` is the spool that goes to stdout, whatever
    /// the stream carries (its name is not the user's).
    #[arg(skip)]
    pub output_is_stdout_spool: bool,
    /// Keep the receiver's per-sample trace in the report (the report
    /// command's pictures), not a flag.
    #[arg(skip)]
    pub record_trace: bool,
    /// Seed for the slave's initial state (printed).
    #[arg(long, default_value_t = 2)]
    pub seed: u64,
    /// |y2 - x2| below this counts as locked (default: by wire format:
    /// 1e-9 f64, 1e-5 f32, 8 PCM steps for pcm16).
    #[arg(long)]
    pub sync_threshold: Option<f64>,
    /// Allow binding a non-loopback address.
    #[arg(long)]
    pub allow_remote: bool,
    /// Seconds to wait for the sender (network endpoints).
    #[arg(long, default_value_t = 60.0)]
    pub accept_timeout_s: f64,
    /// UDP: accept only this stream id (16 hex digits, as chaomask-tx
    /// prints it). Default: the id derived from the key, which chaomask-tx
    /// sends under by default (a stranger without the key cannot forge it).
    #[arg(long)]
    pub stream_id: Option<String>,
    /// Seconds of silence mid-stream before giving up.
    #[arg(long, default_value_t = 10.0)]
    pub read_timeout_s: f64,
    /// Print the summary as JSON on stdout (one document; the listening
    /// line is on stderr).
    #[arg(long)]
    pub json: bool,
    // --quiet keeps the listening line on stderr: a parent waits for it.
    /// `-v`/`-q` (clap ignores a doc comment on a flattened field).
    #[command(flatten)]
    pub verbosity: chaomask_cli::Verbosity,
}

/// Receive one stream. Prints `chaomask-rx: listening on SCHEME://ADDR`
/// on standard error once a network endpoint is bound, so a parent
/// process can connect to an OS-chosen port; standard output carries the
/// report alone.
pub fn run(args: &RxArgs) -> Result<RxReport> {
    let r = run_checked(args);
    if let Err(e) = &r {
        emit_failure(args, e);
    }
    r
}

/// What `--json` and `--metrics-json` carry when a reception failed
/// before it had a report of its own: the same `status` and `exit_code`
/// keys as a report, and the error's line.
#[derive(serde::Serialize)]
struct FailureReport<'a> {
    status: &'static str,
    exit_code: i32,
    error: String,
    from: &'a str,
}

/// The failure's JSON where it was asked for. `--metrics-json` only for
/// failures of the reception itself (the flag and output checks had
/// passed, so its path is safe to write); `--json` always, on stdout (on
/// stderr when stdout carries the message). Best effort: the error line
/// on stderr is what counts.
fn emit_failure(args: &RxArgs, e: &RxError) {
    let exit_code = e.exit_code();
    let status = match e {
        RxError::Stopped(_) => "stopped",
        _ => e.outcome().map_or("error", Outcome::name),
    };
    let doc = FailureReport {
        status,
        exit_code,
        error: chaomask_cli::error_line(e),
        from: &args.from,
    };
    let Ok(json) = serde_json::to_string_pretty(&doc) else {
        return;
    };
    let during_reception = matches!(
        e,
        RxError::NoStream(_)
            | RxError::EmptyStream
            | RxError::Broken { .. }
            | RxError::Truncated { .. }
            | RxError::Protocol(_)
            | RxError::Stopped(_)
            | RxError::Endpoint { .. }
            | RxError::Channel(_)
    );
    // Never over a file this run reads or writes, whatever the error.
    let from_file = args.from.strip_prefix("file:").map(std::path::Path::new);
    let others = input_files(args, from_file)
        .into_iter()
        .map(|(_, p)| p)
        .chain([args.output.as_deref(), args.keep_ciphertext.as_deref()]);
    if let Some(path) = &args.metrics_json
        && during_reception
        && !others.flatten().any(|o| chaomask_cli::same_file(o, path))
    {
        let _ = chaomask_channel::atomic::write_atomic(path, json.as_bytes(), args.force);
    }
    if args.json {
        if args.output.as_deref() == Some(std::path::Path::new("-")) {
            eprintln!("{json}");
        } else {
            let _ = print_stdout(&(json + "\n"));
        }
    }
}

/// The files a reception reads, by flag (`from_file`: the transmission
/// file, when it comes from one).
fn input_files<'a>(
    args: &'a RxArgs,
    from_file: Option<&'a std::path::Path>,
) -> [(&'static str, Option<&'a std::path::Path>); 5] {
    [
        ("--from", from_file),
        ("--reference", args.reference.as_deref()),
        ("--key", args.model.key.as_deref()),
        ("--identity", args.identity.as_deref()),
        ("--passphrase-file", args.passphrase_file.as_deref()),
    ]
}

fn run_checked(args: &RxArgs) -> Result<RxReport> {
    if args.list_devices {
        audio::print_devices()?;
        return Ok(RxReport::default());
    }
    checks::check_outputs(args)?;
    // The report's file is made (as a part file beside it) before anything
    // is received, so a folder it cannot be written in fails the run
    // before an output is published.
    let metrics = args
        .metrics_json
        .as_deref()
        .map(|p| chaomask_channel::atomic::part_file(p, args.force).map(|f| (p, f)))
        .transpose()?;
    let report = if args.output.as_deref() == Some(std::path::Path::new("-")) {
        run_to_stdout(args)?
    } else {
        reception(args)?
    };
    emit(args, &report, metrics)?;
    Ok(report)
}

/// The report where it was asked for: `--metrics-json` (into its part
/// file), then stdout (or stderr when stdout carries the message).
fn emit(
    args: &RxArgs,
    report: &RxReport,
    metrics: Option<(&std::path::Path, tempfile::NamedTempFile)>,
) -> Result<()> {
    if let Some((path, mut part)) = metrics {
        let json = serde_json::to_vec_pretty(report).map_err(RxError::Report)?;
        let written = part
            .write_all(&json)
            .and_then(|()| part.as_file_mut().sync_all())
            .map_err(|source| chaomask_channel::ChannelError::File {
                path: path.to_path_buf(),
                source,
            })
            .and_then(|()| chaomask_channel::atomic::persist(part, path, args.force));
        if let Err(source) = written {
            return Err(match report.output.as_ref() {
                Some(output) => RxError::ReportAfterOutput {
                    output: output.into(),
                    report: path.to_path_buf(),
                    source,
                },
                None => source.into(),
            });
        }
    }
    if args.json || args.verbosity.normal() {
        let text = if args.json {
            serde_json::to_string_pretty(report).map_err(RxError::Report)? + "\n"
        } else {
            format_report(report)
        };
        if args.output.as_deref() == Some(std::path::Path::new("-")) {
            eprint!("{text}");
        } else if let Err(e) = print_stdout(&text) {
            return Err(match (&report.output, e) {
                (Some(output), RxError::Stdout(source)) => RxError::ReportNotPrinted {
                    output: output.into(),
                    source,
                },
                (_, e) => e,
            });
        }
    }
    Ok(())
}

/// One reception, from the flags to the report (printed by [`run`]).
fn reception(args: &RxArgs) -> Result<RxReport> {
    if args.list_devices {
        audio::print_devices()?;
        return Ok(RxReport::default());
    }
    let endpoint = Endpoint::parse(&args.from)?;
    checks::check_loopback(&endpoint, args.allow_remote)?;
    let fixed_beta: Option<f64> = match args.beta.as_str() {
        "auto" => None,
        b => Some(
            b.parse()
                .map_err(|_| RxError::usage(format!("--beta `{b}` is not a number or `auto`")))?,
        ),
    };
    if let Some(b) = fixed_beta
        && !b.is_finite()
    {
        return Err(RxError::usage(format!(
            "--beta = {b} is not a finite number"
        )));
    }
    if let Some(s) = args.sigma {
        if !(s.is_finite() && s > 0.0) {
            return Err(RxError::usage(format!(
                "--sigma = {} must be positive (per time unit)",
                chaomask_cli::show(s)
            )));
        }
        if let Some(b) = fixed_beta {
            return Err(RxError::usage(format!(
                "--sigma = {s} applies to the designed coupling (--beta auto), not to --beta {b}"
            )));
        }
    }
    // The channel's options, validated once, before anything is bound.
    let mut opts = RecvOptions {
        accept_timeout: Some(chaomask_cli::timeout(
            "--accept-timeout-s",
            args.accept_timeout_s,
        )?),
        read_timeout: Some(chaomask_cli::timeout(
            "--read-timeout-s",
            args.read_timeout_s,
        )?),
        udp_stream_id: args
            .stream_id
            .as_deref()
            .map(|s| chaomask_cli::stream_id("--stream-id", s))
            .transpose()?,
        ..RecvOptions::default()
    };
    if let Some(t) = args.sync_threshold
        && !(t.is_finite() && t > 0.0)
    {
        return Err(RxError::usage(format!(
            "--sync-threshold = {t} must be positive"
        )));
    }
    let kept = args
        .output
        .as_ref()
        .filter(|_| args.keep_failed)
        .map(|p| failed_name(p));
    for p in [
        &args.output,
        &args.metrics_json,
        &kept,
        &args.keep_ciphertext,
    ]
    .into_iter()
    .flatten()
    {
        if p.exists() && !args.force {
            return Err(RxError::Exists(p.clone()));
        }
    }
    let from_file = match &endpoint {
        Endpoint::File { path } => Some(path.as_path()),
        _ => None,
    };
    let outputs = [
        ("--output", args.output.as_deref()),
        ("--output (as .failed)", kept.as_deref()),
        ("--metrics-json", args.metrics_json.as_deref()),
        ("--keep-ciphertext", args.keep_ciphertext.as_deref()),
    ];
    chaomask_cli::refuse_shared_outputs(&outputs)?;
    chaomask_cli::refuse_overwriting_inputs(&outputs, &input_files(args, from_file))?;
    let model = args.model.resolve()?;
    // UDP: by default only the stream under the key's id.
    opts.udp_stream_id = opts.udp_stream_id.or(Some(model.stream_id()));
    // Read before anything is bound: a bad identity file is a flag error.
    let opener = match (&args.identity, &args.passphrase_file) {
        (Some(p), _) => {
            warn_if_shared(p);
            Some(payload::Opener::Identity(
                chaomask_seal::read_identity_file(p)?,
            ))
        }
        (None, Some(p)) => Some(payload::Opener::Passphrase(
            chaomask_seal::read_passphrase_file(p)?,
        )),
        (None, None) => None,
    };
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(RxError::Runtime)?;
    // The signal handlers go in (inside the runtime) before any work.
    let report = rt.block_on(async {
        let stop = os_shutdown();
        receive_until(
            args,
            &endpoint,
            &opts,
            model.params,
            model.describe(),
            opener,
            stop,
        )
        .await
    })?;
    Ok(report)
}

/// A warning on stderr when a secret file (an age identity) can be read
/// or written by others than its owner (`chaomask keygen` writes 0600).
fn warn_if_shared(path: &std::path::Path) {
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        if let Ok(m) = std::fs::metadata(path) {
            let mode = m.permissions().mode() & 0o777;
            if mode & 0o077 != 0 {
                eprintln!(
                    "warning: {} is a secret identity but has mode {mode:04o}: others on this machine can read it (chmod 600 it)",
                    path.display()
                );
            }
        }
    }
    #[cfg(not(unix))]
    let _ = path;
}

/// `--output -`: receive into a file in a private temporary folder, and
/// copy it to standard output only when the reception succeeded (a pipe
/// cannot take back a failed one, nor patch a WAV header's sizes).
fn run_to_stdout(args: &RxArgs) -> Result<RxReport> {
    let spool = tempfile::tempdir().map_err(RxError::Stdout)?;
    let file = spool.path().join("message");
    let mut a = args.clone();
    a.output = Some(file.clone());
    a.output_is_stdout_spool = true;
    a.keep_failed = false;
    let mut report = reception(&a)?;
    if report.output.is_some() {
        let mut f = std::fs::File::open(&file).map_err(RxError::Stdout)?;
        let mut out = std::io::stdout().lock();
        std::io::copy(&mut f, &mut out)
            .and_then(|_| out.flush())
            .map_err(RxError::Stdout)?;
        report.output = Some("-".into());
    }
    Ok(report)
}

/// The receiver's coupling from `--beta` / `--sigma` and the header's
/// design: by default exactly the coupling the transmitter sized its
/// lead-in for; any other choice is honoured, with the mismatch named.
pub fn coupling_for(
    beta_arg: &str,
    sigma: Option<f64>,
    design: LinkDesign,
    params: &Params,
    dt: f64,
) -> Result<(Coupling, Option<String>)> {
    let chosen = match (beta_arg, sigma) {
        ("auto", None) => design,
        ("auto", Some(sigma)) => LinkDesign::Injection { sigma },
        (b, _) => LinkDesign::Held {
            beta: b
                .parse()
                .map_err(|_| RxError::usage(format!("--beta `{b}` is not a number or `auto`")))?,
        },
    };
    let mismatch = (chosen != design).then(|| {
        format!(
            "the transmitter sized its lead-in for {design}; this receiver uses {chosen}, so it may not be locked when the message starts (the lock is reported)"
        )
    });
    let coupling = match chosen {
        LinkDesign::Injection { sigma } => {
            chaomask_core::link::design_coupling(params, dt, sigma)?.0
        }
        LinkDesign::Held { beta } => Coupling::Held { beta },
    };
    Ok((coupling, mismatch))
}

/// Samples that may go missing with nothing at all received: a burst of
/// lost datagrams at the start of a UDP stream (2^20, 22 s at 48 kHz).
pub const MISSING_BASE: u64 = 1 << 20;
/// Beyond [`MISSING_BASE`], samples that may go missing per sample
/// received.
pub const MISSING_PER_RECEIVED: u64 = 64;

/// The longest stretch of missing samples the receiver fills with
/// silence (and free-runs its slave over), given what has arrived: a
/// claim of a gap (a frame's start, an end frame's total) costs CPU and
/// disk in proportion to real data, never to the claim.
pub fn max_gap(received: u64) -> u64 {
    MISSING_BASE.saturating_add(received.saturating_mul(MISSING_PER_RECEIVED))
}

fn default_threshold(wire: &WireFormat) -> f64 {
    match *wire {
        WireFormat::F64 => 1e-9,
        WireFormat::F32 => 1e-5,
        WireFormat::Pcm16 { sync_scale, .. } => 8.0 * sync_scale / 32767.0,
    }
}

/// Receive until the stream ends or `shutdown` resolves (with the reason),
/// whichever comes first (the shutdown is passed in, as mini-redis passes
/// its own). On shutdown the reception is dropped where it stands: the
/// output's temporary file is removed with it, nothing is written, and
/// the result is an error naming the reason.
pub async fn receive_until(
    args: &RxArgs,
    endpoint: &Endpoint,
    opts: &RecvOptions,
    params: Params,
    model: String,
    opener: Option<payload::Opener>,
    shutdown: impl std::future::Future<Output = String>,
) -> Result<RxReport> {
    tokio::select! {
        r = reception::receive(args, endpoint, opts, params, model, opener) => r,
        why = shutdown => Err(RxError::Stopped(why)),
    }
}
