//! `chaomask demo`: the product's main job end to end. Starts the receiver
//! and the transmitter as two real processes (this same binary, `rx` and
//! `tx` subcommands) over loopback TCP on an OS-chosen port, with the
//! bundled speech sample; then the same over a 16-bit transmission file,
//! a text message, a receiver holding a slightly wrong key, and the same two
//! receivers with the message 80 dB under the chaos on an f64 wire.

use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use chaomask_core::{Key, Params};
use clap::Args;

use crate::out::OutDir;

#[derive(Args, Debug)]
pub struct DemoArgs {
    /// Speech sample to send (default: the bundled espeak-ng recording).
    #[arg(long)]
    pub input: Option<PathBuf>,
    /// Text sample to send.
    #[arg(long)]
    pub text_file: Option<PathBuf>,
    /// Output folder for the recovered messages and reports.
    #[arg(long, default_value = "out/demo")]
    pub out: PathBuf,
    /// Write into an output folder that holds other files.
    #[arg(long)]
    pub force: bool,
    /// Longest a single transmission may take (seconds).
    #[arg(long, default_value_t = 120.0)]
    pub timeout_s: f64,
    /// Also write the HTML report of the 16-bit transmission-file run into
    /// OUT/report/ (see `chaomask report`).
    #[arg(long)]
    pub report: bool,
    #[command(flatten)]
    pub verbosity: chaomask_cli::Verbosity,
    /// Put the chaos's spectral peak at F Hz in every transmission (as
    /// `tx --carrier-hz`; default: tx's own, 1000 Hz at 16 kHz).
    #[arg(long, value_name = "F")]
    pub carrier_hz: Option<f64>,
}

pub fn sample(name: &str) -> PathBuf {
    let here = Path::new("samples").join(name);
    if here.exists() {
        return here;
    }
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("samples")
        .join(name)
}

struct Run {
    rx_json: serde_json::Value,
    tx_text: String,
}

fn wait_bounded(
    mut child: Child,
    what: &str,
    deadline: Instant,
) -> Result<(std::process::ExitStatus, String, String)> {
    let mut stdout = child.stdout.take().map(BufReader::new);
    let mut stderr = child.stderr.take();
    let out_t = std::thread::spawn(move || {
        let mut s = String::new();
        if let Some(o) = stdout.as_mut() {
            let _ = o.read_to_string(&mut s);
        }
        s
    });
    let err_t = std::thread::spawn(move || {
        let mut s = String::new();
        if let Some(e) = stderr.as_mut() {
            let _ = e.read_to_string(&mut s);
        }
        s
    });
    let status = loop {
        if let Some(st) = child.try_wait()? {
            break st;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            bail!("{what} did not finish in time and was stopped");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    Ok((
        status,
        out_t.join().unwrap_or_default(),
        err_t.join().unwrap_or_default(),
    ))
}

/// Start `chaomask ROLE ARGS` with piped output.
fn spawn(exe: &Path, role: &str, args: &[String], extra: &[&str]) -> Result<Child> {
    Command::new(exe)
        .arg(role)
        .args(args)
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .with_context(|| format!("starting the {role} process"))
}

/// Wait for a process; its stdout on success, its stderr as the error.
fn finish(child: Child, what: &str, deadline: Instant) -> Result<String> {
    let (st, out, err) = wait_bounded(child, what, deadline)?;
    if !st.success() {
        bail!("{what} failed: {}", err.trim());
    }
    Ok(out)
}

/// Wait for the receiver: its JSON report, also when its exit code says
/// the reception failed (3-6, with a report: a wrong key is a row of the
/// demo); its stderr as the error when it could not run.
fn finish_rx(child: Child, deadline: Instant) -> Result<String> {
    let what = "the receiver";
    let (st, out, err) = wait_bounded(child, what, deadline)?;
    match st.code() {
        Some(0 | 3..=6) if !out.trim().is_empty() => Ok(out),
        _ => bail!("{what} failed: {}", err.trim()),
    }
}

/// Start rx on `from` (tcp://127.0.0.1:0 or a file), then tx to where rx
/// listens (or, for a file, tx first), and collect both reports.
fn transmit(
    exe: &Path,
    rx_args: &[String],
    tx_args: &[String],
    from: &str,
    timeout: Duration,
) -> Result<Run> {
    let deadline = Instant::now() + timeout;
    let is_net = from.starts_with("tcp://") || from.starts_with("udp://");
    let (tx_text, rx_out) = if !is_net {
        // File channel: tx writes the transmission, then rx reads it.
        let tx = spawn(exe, "tx", tx_args, &["--to", from])?;
        let tx_text = finish(tx, "the transmitter", deadline)?;
        let rx = spawn(exe, "rx", rx_args, &["--from", from, "--json"])?;
        (tx_text, finish_rx(rx, deadline)?)
    } else {
        let mut rx = spawn(
            exe,
            "rx",
            rx_args,
            &["--from", from, "--json", "--accept-timeout-s", "30"],
        )?;
        // A stderr line says where it listens (stdout is the report).
        let mut err = BufReader::new(rx.stderr.take().expect("piped"));
        let mut before = String::new();
        let mut addr = None;
        // Bounded: a few lines at most come before it.
        for _ in 0..1000 {
            let mut line = String::new();
            if err.read_line(&mut line)? == 0 {
                break;
            }
            if let Some(a) = line.trim().strip_prefix("chaomask-rx: listening on ") {
                addr = Some(a.to_string());
                break;
            }
            before.push_str(&line);
        }
        let Some(addr) = addr else {
            let _ = rx.kill();
            let _ = err.read_to_string(&mut before);
            bail!("the receiver did not start: {}", before.trim());
        };
        let tx = spawn(exe, "tx", tx_args, &["--to", &addr])?;
        let tx_text = match finish(tx, "the transmitter", deadline) {
            Ok(t) => t,
            Err(e) => {
                let _ = rx.kill();
                return Err(e);
            }
        };
        rx.stderr = Some(err.into_inner());
        (tx_text, finish_rx(rx, deadline)?)
    };
    Ok(Run {
        rx_json: serde_json::from_str(&rx_out).context("reading the receiver's JSON report")?,
        tx_text,
    })
}

fn f(v: &serde_json::Value, k: &str) -> String {
    match v.get(k) {
        Some(serde_json::Value::Number(n)) => {
            let x = n.as_f64().unwrap_or(f64::NAN);
            if x.fract() == 0.0 && x.abs() < 1e15 {
                format!("{x}")
            } else {
                format!("{x:.2}")
            }
        }
        Some(serde_json::Value::Bool(b)) => b.to_string(),
        Some(serde_json::Value::Null) | None => "-".into(),
        Some(other) => other.to_string(),
    }
}

fn f4(v: &serde_json::Value, k: &str) -> String {
    v.get(k)
        .and_then(|x| x.as_f64())
        .map(|x| format!("{x:.4}"))
        .unwrap_or_else(|| "-".into())
}

pub fn run(a: &DemoArgs) -> Result<()> {
    let exe = std::env::current_exe().context("finding this program")?;
    let speech = a
        .input
        .clone()
        .unwrap_or_else(|| sample("speech-16k-mono-s16.wav"));
    let text = a.text_file.clone().unwrap_or_else(|| sample("message.txt"));
    for p in [&speech, &text] {
        if !p.exists() {
            bail!(
                "sample {} not found (run from the repository, or pass --input/--text-file)",
                p.display()
            );
        }
    }
    if !(a.timeout_s.is_finite() && a.timeout_s > 0.0) {
        bail!("--timeout-s = {} must be positive", a.timeout_s);
    }
    let timeout = Duration::from_secs_f64(a.timeout_s);
    if let Some(c) = a.carrier_hz
        && !(c.is_finite() && c > 0.0)
    {
        bail!("--carrier-hz = {c} must be a positive frequency in Hz");
    }
    let out = OutDir::open(&a.out, a.force)?;
    let s = |p: &Path| p.display().to_string();
    let rec = out.file("recovered-tcp.wav");
    let rec_file = out.file("recovered-file.wav");
    let rec_text = out.file("recovered.txt");
    let rec_sealed = out.file("recovered-sealed.wav");
    // A receiver identity for the sealed row, made for this run only.
    let keys = tempfile::tempdir().context("a temporary folder for the demo's identity")?;
    let identity = keys.path().join("identity.txt");
    let (id, recipient) = chaomask_seal::keygen();
    chaomask_seal::write_identity_file(&identity, &id)?;
    let recipient = recipient.to_string();
    let tx_file = out.file("transmission.wav");
    let wrong_key = out.file("wrong-key.toml");
    // tx and rx run the default preset; the wrong key is it with c + 1 %.
    let wrong = Params::DEFAULT.perturbed("c", 0.01)?;
    out.write(
        "wrong-key.toml",
        Key {
            params: wrong,
            initial: None,
            carrier_nu: None,
        }
        .to_toml_string()
        .as_bytes(),
    )?;
    if tx_file.exists() {
        std::fs::remove_file(&tx_file).ok();
    }

    if a.verbosity.normal() {
        println!(
            "chaomask demo: transmitter and receiver as two processes (this binary), output in {}",
            out.path.display()
        );
    }
    let carrier = a.carrier_hz.map(|c| c.to_string());
    if a.verbosity.normal() {
        println!(
            "message: {} (masked under x1 at -30 dB, chaos peak at {})",
            speech.display(),
            carrier
                .as_ref()
                .map_or("tx's default, 1 kHz".to_string(), |c| format!("{c} Hz"))
        );
    }
    let tcp = "tcp://127.0.0.1:0".to_string();
    let file = format!("file:{}", s(&tx_file));
    let v = |a: &[&str]| a.iter().map(|x| x.to_string()).collect::<Vec<String>>();
    let low_level =
        |input: &str| ["--input", input, "--level-db", "-80", "--format", "f64"].map(String::from);
    // (row, receiver flags, transmitter flags, channel)
    let runs: Vec<(&str, Vec<String>, Vec<String>, &str)> = vec![
        (
            "speech, TCP loopback, f32 wire",
            v(&[
                "--output",
                &s(&rec),
                "--reference",
                &s(&speech),
                "--force",
                "--metrics-json",
                &s(&out.file("metrics-tcp.json")),
            ]),
            v(&["--input", &s(&speech)]),
            &tcp,
        ),
        (
            "speech, 16-bit transmission WAV",
            v(&[
                "--output",
                &s(&rec_file),
                "--reference",
                &s(&speech),
                "--force",
            ]),
            v(&["--input", &s(&speech)]),
            &file,
        ),
        (
            "text, TCP loopback",
            v(&[
                "--output",
                &s(&rec_text),
                "--reference",
                &s(&text),
                "--force",
            ]),
            v(&["--text-file", &s(&text)]),
            &tcp,
        ),
        (
            "speech sealed with age, TCP, as a payload",
            v(&[
                "--identity",
                &s(&identity),
                "--output",
                &s(&rec_sealed),
                "--reference",
                &s(&speech),
                "--force",
            ]),
            v(&["--input", &s(&speech), "--seal", &recipient]),
            &tcp,
        ),
        (
            "speech, receiver key with c off by +1%",
            v(&["--key", &s(&wrong_key), "--reference", &s(&speech)]),
            v(&["--input", &s(&speech)]),
            &tcp,
        ),
        // The key error's residue is fixed (-65.6 dB of x1 at c + 1 %): a
        // message far below it is lost to a wrong key, and an f64 wire keeps
        // the right key's floor far below the message.
        (
            "speech at -80 dB, f64 wire, right key",
            v(&["--reference", &s(&speech)]),
            low_level(&s(&speech)).to_vec(),
            &tcp,
        ),
        (
            "speech at -80 dB, f64 wire, c off by +1%",
            v(&["--key", &s(&wrong_key), "--reference", &s(&speech)]),
            low_level(&s(&speech)).to_vec(),
            &tcp,
        ),
    ];
    let mut rows = Vec::new();
    for (i, (name, rx_args, tx_args, channel)) in runs.iter().enumerate() {
        let mut tx_args = tx_args.clone();
        if let Some(c) = &carrier {
            tx_args.extend(["--carrier-hz".to_string(), c.clone()]);
        }
        let r = transmit(&exe, rx_args, &tx_args, channel, timeout)?;
        if i == 0 && a.verbosity.normal() {
            print!("{}", r.tx_text);
        }
        a.verbosity.detail(format_args!(
            "chaomask demo: {name}: rx {}",
            r.rx_json["status"].as_str().unwrap_or("-")
        ));
        rows.push((*name, r.rx_json));
    }
    if a.verbosity.quiet {
        if a.report {
            crate::report::for_demo(&tx_file, &speech, &out.file("report"), a.force, a.verbosity)?;
        }
        return Ok(());
    }

    println!();
    println!(
        "{:<42} {:>9} {:>9} {:>9} {:>9} {:>12} {:>8}  rx status (exit)",
        "run", "SNR dB", "segSNR", "corr", "sync s", "bit errors", "x rt"
    );
    for (name, j) in &rows {
        let be = match (j.get("bit_errors"), j.get("bits")) {
            (Some(serde_json::Value::Number(e)), Some(serde_json::Value::Number(b))) => {
                format!("{e}/{b}")
            }
            _ => "-".into(),
        };
        // The output equal to the original sample for sample has no SNR.
        let identical = j["identical_to_reference"] == true;
        let score = |k| {
            if identical {
                "identical".into()
            } else {
                f(j, k)
            }
        };
        println!(
            "{:<42} {:>9} {:>9} {:>9} {:>9} {:>12} {:>8}  {} ({})",
            name,
            score("snr_db"),
            score("seg_snr_db"),
            f(j, "correlation"),
            f4(j, "sync_time_s"),
            be,
            f(j, "realtime_factor"),
            j["status"].as_str().unwrap_or("-"),
            f(j, "exit_code")
        );
    }
    println!();
    println!(
        "files: {}, {}, {}, {}, {}",
        s(&rec),
        s(&rec_file),
        s(&rec_text),
        s(&rec_sealed),
        s(&tx_file)
    );
    if a.report {
        crate::report::for_demo(&tx_file, &speech, &out.file("report"), a.force, a.verbosity)?;
    }
    println!(
        "chaotic masking is not encryption (see `chaomask attack` and the README's Security section); the sealed row is: age (X25519, ChaCha20-Poly1305) under the chaos."
    );
    Ok(())
}
