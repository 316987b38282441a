//! chaomask-cli: command-line pieces shared by the `chaomask`,
//! `chaomask-tx` and `chaomask-rx` binaries: where the oscillator's
//! parameters come from (`--preset`, `--key` or `--circuit`), resolved once
//! into a [`Model`], the key's orbit check before a transmission, and small
//! flag validators. The bounded read of the key file lives here, so that
//! `chaomask-core` stays pure (no I/O, no clap, no anyhow).
//!
//! # Layout
//! - here: the key ([`ModelArgs`] into [`Model`]), flag validators,
//!   [`error_line`] and [`VERSION`].
//! - [`mod@verbosity`]: `--quiet` / `--verbose`, flattened into every command.
//! - [`mod@progress`]: a bar on a terminal, a periodic log line otherwise.

#![warn(missing_docs)]

pub mod progress;
pub mod verbosity;

use std::io::Read;
use std::path::{Path, PathBuf};

use clap::Args;
use thiserror::Error;

use chaomask_core::orbit::{Classification, OrbitClass, SpectrumConfig, classify_flow};
use chaomask_core::{Circuit, CoreError, Key, Params};

/// What can go wrong resolving a key or validating a flag.
#[derive(Debug, Error)]
pub enum CliError {
    /// A parameter, preset, circuit or key value the core refuses.
    #[error(transparent)]
    Core(#[from] CoreError),
    /// A `--key` file that does not parse as a key, or whose values the
    /// core refuses.
    #[error("key file {}", path.display())]
    KeyFile {
        /// The key file.
        path: PathBuf,
        /// What the core refused.
        #[source]
        source: CoreError,
    },
    /// A file (or standard input, `-`) that could not be opened or read.
    #[error("cannot read {}", path.display())]
    Read {
        /// The file; `-` for standard input.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A text file that is not UTF-8.
    #[error("{} is not UTF-8 text", path.display())]
    NotText {
        /// The file; `-` for standard input.
        path: PathBuf,
    },
    /// A file (or standard input) longer than its bound.
    #[error("{} is larger than the {max} bytes accepted", path.display())]
    TooLarge {
        /// The file; `-` for standard input.
        path: PathBuf,
        /// The bound, in bytes.
        max: u64,
    },
    /// The key's orbit is not chaotic and the command transmits.
    #[error("{0}")]
    NotChaotic(String),
    /// The key's orbit leaves every bound.
    #[error("{0}")]
    Unbounded(String),
    /// A flag's value, named with the flag.
    #[error("{0}")]
    Flag(String),
}

pub use progress::Progress;
pub use verbosity::Verbosity;

/// `--version` of every binary: the crate version and the git revision
/// it was built from (`unknown` outside a git checkout).
pub const VERSION: &str = concat!(
    env!("CARGO_PKG_VERSION"),
    " (git ",
    env!("CHAOMASK_GIT_REV"),
    ")"
);

/// A result whose error is a [`CliError`] unless told otherwise.
pub type Result<T, E = CliError> = std::result::Result<T, E>;

/// An error and its causes on one line, `outer: inner: root`, skipping a
/// cause whose text the line already ends with (an error that prints its
/// source as well as returning it).
pub fn error_line(e: &dyn std::error::Error) -> String {
    let mut line = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        let text = c.to_string();
        if !line.ends_with(&text) {
            line.push_str(": ");
            line.push_str(&text);
        }
        cause = c.source();
    }
    line
}

/// Maximum size of a key file (bytes), checked before reading it.
pub const MAX_KEY_BYTES: u64 = 64 * 1024;

/// Where the oscillator's parameters come from: `--preset`, `--key` or
/// `--circuit`, flattened into every command that needs a key;
/// [`ModelArgs::resolve`] turns them into a [`Model`].
#[derive(Args, Debug, Clone)]
pub struct ModelArgs {
    /// Parameter preset: default (the paper's circuit with Rv = 80.6k:
    /// chaotic) | paper (the paper's values: a period-4 cycle) | linz-sprott.
    #[arg(long, default_value = "default")]
    pub preset: String,
    /// TOML key file with a params table (the shared secret); overrides --preset.
    #[arg(long, conflicts_with = "circuit")]
    pub key: Option<PathBuf>,
    /// Circuit component values, e.g. R=47k,C=0.1n,Rv=71.1k,R1=10k,R2=58k
    /// (missing ones keep the paper's); overrides --preset.
    #[arg(long)]
    pub circuit: Option<String>,
    /// Run even when the key's orbit is not chaotic (periodic,
    /// quasi-periodic, an equilibrium): the lab's comparisons with the
    /// paper's own values use it. Such a carrier hides nothing from a
    /// harmonic fit.
    #[arg(long)]
    pub allow_non_chaotic: bool,
}

/// The resolved key: the parameters and what came with them, from
/// [`ModelArgs::resolve`].
#[derive(Clone, Debug)]
pub struct Model {
    /// The oscillator's parameters.
    pub params: Params,
    /// Where they came from, for messages: `preset NAME`, `key file PATH`
    /// or `circuit SPEC`.
    pub source: String,
    /// Seconds per dimensionless time unit (RC); the paper's circuit unless
    /// `--circuit` says otherwise.
    pub rc: f64,
    /// The key file's initial state (x1, x2, x3), if it sets one.
    pub initial: Option<[f64; 3]>,
    /// The key file's frequency of x2 at the carrier (cycles per time
    /// unit), if it sets one; else the link uses x2's RMS frequency.
    pub carrier_nu: Option<f64>,
    /// The circuit the parameters came from (`--circuit`), if any.
    pub circuit: Option<Circuit>,
    /// `--allow-non-chaotic`: [`Model::check_chaotic`] then warns about a
    /// non-chaotic (but bounded) orbit instead of refusing it.
    pub allow_non_chaotic: bool,
}

impl ModelArgs {
    /// The model: from `--key` (the file read with a bound of
    /// [`MAX_KEY_BYTES`]) if given, else from `--circuit`, else from
    /// `--preset`. The time unit is the circuit's RC, or the paper's
    /// circuit's for a key file or a preset.
    pub fn resolve(&self) -> Result<Model> {
        if let Some(path) = &self.key {
            let text = read_bounded(path, MAX_KEY_BYTES)?;
            let key = Key::from_toml_str(&text).map_err(|source| CliError::KeyFile {
                path: path.clone(),
                source,
            })?;
            return Ok(Model {
                params: key.params,
                source: format!("key file {}", path.display()),
                rc: Circuit::PAPER.time_unit_s(),
                initial: key.initial,
                carrier_nu: key.carrier_nu,
                circuit: None,
                allow_non_chaotic: self.allow_non_chaotic,
            });
        }
        if let Some(s) = &self.circuit {
            let c = Circuit::parse(s)?;
            let p = c.params();
            return Ok(Model {
                params: p,
                source: format!("circuit {s}"),
                rc: c.time_unit_s(),
                initial: None,
                carrier_nu: None,
                circuit: Some(c),
                allow_non_chaotic: self.allow_non_chaotic,
            });
        }
        let p = Params::preset(&self.preset)?;
        Ok(Model {
            params: p,
            source: format!("preset {}", self.preset),
            rc: Circuit::PAPER.time_unit_s(),
            initial: None,
            carrier_nu: None,
            circuit: None,
            allow_non_chaotic: self.allow_non_chaotic,
        })
    }
}

impl Model {
    /// Where the key's orbit starts: the key file's `initial`, else
    /// [`BASE_STATE`](chaomask_core::link::plan::BASE_STATE), (0.1, 0, 0).
    /// Every lab command starts there; the link seeds around it.
    pub fn start_state(&self) -> [f64; 3] {
        self.initial
            .unwrap_or(chaomask_core::link::plan::BASE_STATE)
    }

    /// The UDP stream id tx and rx use when `--stream-id` is not given
    /// ([`chaomask_channel::transport::key_stream_id`]).
    pub fn stream_id(&self) -> u64 {
        chaomask_channel::transport::key_stream_id(&self.params)
    }

    /// The frequency of x2 the link places at its carrier (cycles per time
    /// unit): the key file's `carrier_nu`, else x2's RMS frequency
    /// ([`chaomask_core::link::rms_frequency`]).
    pub fn carrier_nu(&self) -> Result<f64> {
        match self.carrier_nu {
            Some(nu) => Ok(nu),
            None => Ok(chaomask_core::link::rms_frequency(&self.params)?),
        }
    }
}

/// Read a small text file, refusing anything larger than `max` bytes. The
/// bound is on the bytes actually read, not on the file's metadata (which
/// is 0 for a pipe or a device such as `/dev/zero`).
pub fn read_bounded(path: &Path, max: u64) -> Result<String> {
    let read_err = |source| CliError::Read {
        path: path.to_path_buf(),
        source,
    };
    // `-` is standard input.
    let file: Box<dyn Read> = if path == Path::new("-") {
        Box::new(std::io::stdin().lock())
    } else {
        Box::new(std::fs::File::open(path).map_err(read_err)?)
    };
    let mut bytes = Vec::new();
    file.take(max.saturating_add(1))
        .read_to_end(&mut bytes)
        .map_err(read_err)?;
    if bytes.len() as u64 > max {
        return Err(CliError::TooLarge {
            path: path.to_path_buf(),
            max,
        });
    }
    String::from_utf8(bytes).map_err(|_| CliError::NotText {
        path: path.to_path_buf(),
    })
}

impl Model {
    /// One line for the log: the source, the six parameters and the time
    /// unit RC in seconds.
    pub fn describe(&self) -> String {
        let p = &self.params;
        format!(
            "{}: a_neg={} u_neg={} a_pos={} u_pos={} b={} c={}; time unit RC = {}",
            self.source,
            p.a_neg,
            p.u_neg,
            p.a_pos,
            p.u_pos,
            p.b,
            p.c,
            fmt_seconds(self.rc)
        )
    }

    /// Classify the key's orbit (exact flow with saltation, from the key's
    /// initial state or (0.1, 0, 0); transient 500, record 1000 time
    /// units). Unbounded is always an error. Any other non-chaotic class is
    /// an error when `transmits` (unless `--allow-non-chaotic`), else a
    /// warning on stderr.
    pub fn check_chaotic(&self, transmits: bool) -> Result<Classification> {
        let x0 = self.start_state();
        let cfg = SpectrumConfig {
            duration: 1000.0,
            ..SpectrumConfig::default()
        };
        let c = classify_flow(&self.params, x0, &cfg)?;
        match c.class {
            OrbitClass::Chaotic => return Ok(c),
            OrbitClass::Unbounded => {
                return Err(CliError::Unbounded(format!(
                    "{} has no bounded attractor from {x0:?}: {} (use other parameters)",
                    self.source, c.why
                )));
            }
            _ => {}
        }
        let period = match &c.periodic {
            Some(o) => format!(
                ", period {:.4} RC = {}",
                o.period,
                fmt_seconds(o.period * self.rc)
            ),
            None => String::new(),
        };
        let msg = format!(
            "{} is not chaotic: {}{period}. A non-chaotic carrier is a line spectrum (or a constant), which a harmonic fit of the public sync signal removes without the key (see `chaomask orbit`)",
            self.source,
            c.summary()
        );
        if transmits && !self.allow_non_chaotic {
            return Err(CliError::NotChaotic(format!(
                "{msg}; use a chaotic key (the default preset is one) or pass --allow-non-chaotic"
            )));
        }
        eprintln!("warning: {msg}");
        Ok(c)
    }
}

/// Three decimals in the largest unit under the value: `4.700 us`,
/// `23.500 us`, `1.200 ms`, `3.000 s`.
pub fn fmt_seconds(s: f64) -> String {
    let a = s.abs();
    if !s.is_finite() {
        format!("{s}")
    } else if a >= 1.0 {
        format!("{s:.3} s")
    } else if a >= 1e-3 {
        format!("{:.3} ms", s * 1e3)
    } else if a >= 1e-6 {
        format!("{:.3} us", s * 1e6)
    } else {
        format!("{:.3} ns", s * 1e9)
    }
}

/// Parse `alpha=1,beta=-10,gamma=0` (any subset).
pub fn parse_gains(s: &str) -> Result<chaomask_core::Gains> {
    let mut g = chaomask_core::Gains::default();
    for part in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let Some((k, v)) = part.split_once('=') else {
            return Err(CliError::Flag(format!(
                "bad gains `{s}`: `{part}` is not NAME=VALUE (names: alpha, beta, gamma)"
            )));
        };
        let v: f64 = v
            .trim()
            .parse()
            .map_err(|_| CliError::Flag(format!("bad gains `{s}`: `{v}` is not a number")))?;
        if !v.is_finite() {
            return Err(CliError::Flag(format!(
                "bad gains `{s}`: {k} = {v} is not finite"
            )));
        }
        match k.trim() {
            "alpha" => g.alpha = v,
            "beta" => g.beta = v,
            "gamma" => g.gamma = v,
            other => {
                return Err(CliError::Flag(format!(
                    "bad gains `{s}`: unknown gain `{other}` (names: alpha, beta, gamma)"
                )));
            }
        }
    }
    Ok(g)
}

/// Whether `a` and `b` name one existing file (the same inode on Unix,
/// the same canonical path elsewhere): an output that is also an input
/// is refused before anything is read or written.
pub fn same_file(a: &Path, b: &Path) -> bool {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        match (std::fs::metadata(a), std::fs::metadata(b)) {
            (Ok(x), Ok(y)) => x.dev() == y.dev() && x.ino() == y.ino(),
            _ => false,
        }
    }
    #[cfg(not(unix))]
    {
        match (a.canonicalize(), b.canonicalize()) {
            (Ok(x), Ok(y)) => x == y,
            _ => false,
        }
    }
}

/// Where an output will be: its folder resolved (symbolic links and `..`
/// followed, when it exists) and its file name, so two spellings of one
/// path that does not exist yet compare equal.
fn output_place(p: &Path) -> PathBuf {
    let name = p.file_name().map(PathBuf::from).unwrap_or_default();
    let parent = match p.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let dir = parent
        .canonicalize()
        .or_else(|_| std::path::absolute(&parent))
        .unwrap_or(parent);
    dir.join(name)
}

/// Refuse two outputs that name one file (one would silently replace the
/// other, e.g. the decrypted message over the ciphertext kept beside it),
/// naming both flags.
pub fn refuse_shared_outputs(outputs: &[(&str, Option<&Path>)]) -> Result<()> {
    for (i, (aname, a)) in outputs.iter().enumerate() {
        for (bname, b) in &outputs[i + 1..] {
            if let (Some(a), Some(b)) = (a, b)
                && (same_file(a, b) || output_place(a) == output_place(b))
            {
                return Err(CliError::Flag(format!(
                    "{bname} {} is also {aname}: one output would replace the other",
                    b.display()
                )));
            }
        }
    }
    Ok(())
}

/// Refuse an output that is one of the inputs, naming both flags.
pub fn refuse_overwriting_inputs(
    outputs: &[(&str, Option<&Path>)],
    inputs: &[(&str, Option<&Path>)],
) -> Result<()> {
    for (oname, o) in outputs {
        for (iname, i) in inputs {
            if let (Some(o), Some(i)) = (o, i)
                && same_file(o, i)
            {
                return Err(CliError::Flag(format!(
                    "{oname} {} is also {iname}: the output would overwrite its own input",
                    o.display()
                )));
            }
        }
    }
    Ok(())
}

/// Refuse an output file whose extension the writer does not produce
/// (`--output x.mp3` would otherwise be a WAV under an `.mp3` name),
/// naming the flag, the value and the accepted extensions. `-` (standard
/// output) passes.
pub fn output_extension(flag: &str, path: &Path, accepted: &[&str]) -> Result<()> {
    if path == Path::new("-") {
        return Ok(());
    }
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    if ext.as_deref().is_some_and(|e| accepted.contains(&e)) {
        return Ok(());
    }
    let list = accepted
        .iter()
        .map(|e| format!(".{e}"))
        .collect::<Vec<_>>()
        .join(", ");
    let got = match &ext {
        Some(e) => format!("unknown extension `.{e}`"),
        None => "no extension".into(),
    };
    Err(CliError::Flag(format!(
        "{flag} {}: {got} (accepted: {list})",
        path.display()
    )))
}

/// A UDP stream id flag: 16 hex digits (as the transmitter prints it).
pub fn stream_id(name: &str, s: &str) -> Result<u64> {
    u64::from_str_radix(s.trim_start_matches("0x"), 16).map_err(|_| {
        CliError::Flag(format!(
            "{name} `{s}` is not a stream id (up to 16 hex digits, as chaomask-tx prints it)"
        ))
    })
}

/// Standard input copied to a temporary file, at most `max` bytes: a
/// message that must be read twice (scanned, then streamed) can come from
/// a pipe.
///
/// On Linux the file has no name from the start (`O_TMPFILE`, or created
/// and unlinked at once) and is read back through `/proc/self/fd/N`, so
/// nothing of the input is ever left on disk, whatever stops the process
/// (a signal while standard input is still being read, `kill -9`, a
/// crash): plaintext meant for `--seal` must not outlive the run.
/// Elsewhere it is a named temporary file removed when dropped.
pub fn spool_stdin(max: u64) -> Result<Spool> {
    let path = Path::new("-");
    let read_err = |source| CliError::Read {
        path: path.to_path_buf(),
        source,
    };
    let mut spool = Spool::new().map_err(read_err)?;
    let n = std::io::copy(
        &mut std::io::stdin().lock().take(max.saturating_add(1)),
        &mut spool.file,
    )
    .map_err(read_err)?;
    if n > max {
        return Err(CliError::TooLarge {
            path: path.to_path_buf(),
            max,
        });
    }
    Ok(spool)
}

/// A spooled standard input ([`spool_stdin`]): read it by [`Spool::path`].
#[derive(Debug)]
pub struct Spool {
    file: std::fs::File,
    path: PathBuf,
    /// The named file where no anonymous one can be read back by path.
    _named: Option<tempfile::TempPath>,
}

impl Spool {
    fn new() -> std::io::Result<Spool> {
        #[cfg(target_os = "linux")]
        {
            use std::os::fd::AsRawFd;
            let file = tempfile::tempfile()?;
            let path = PathBuf::from(format!("/proc/self/fd/{}", file.as_raw_fd()));
            if path.exists() {
                return Ok(Spool {
                    file,
                    path,
                    _named: None,
                });
            }
        }
        let (file, named) = tempfile::NamedTempFile::new()?.into_parts();
        Ok(Spool {
            file,
            path: named.to_path_buf(),
            _named: Some(named),
        })
    }

    /// Where the spooled bytes can be opened and read.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// Longest timeout a flag accepts (seconds): one week.
pub const MAX_TIMEOUT_S: f64 = 604_800.0;

/// A timeout flag: positive and at most [`MAX_TIMEOUT_S`], as a duration.
pub fn timeout(name: &str, v: f64) -> Result<std::time::Duration> {
    if !(v.is_finite() && v > 0.0 && v <= MAX_TIMEOUT_S) {
        return Err(CliError::Flag(format!(
            "{name} = {} must be positive and at most {MAX_TIMEOUT_S} s (one week)",
            show(v)
        )));
    }
    Ok(std::time::Duration::from_secs_f64(v))
}

/// Writes `text` to standard output and flushes it. A closed pipe
/// (`| head`) is not an error; any other failure (a full disk) is.
pub fn write_stdout(text: &str) -> std::io::Result<()> {
    use std::io::Write as _;
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(e),
        _ => Ok(()),
    }
}

/// A flag's value as an error shows it: as typed for everyday sizes, in
/// exponent form beyond them (`1e308`, not 309 digits).
pub fn show(v: f64) -> String {
    let a = v.abs();
    if v == 0.0 || (1e-4..1e15).contains(&a) || !v.is_finite() {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// A finite-number check for flags, naming the flag.
pub fn finite(name: &str, v: f64) -> Result<f64> {
    if !v.is_finite() {
        return Err(CliError::Flag(format!(
            "{name} = {} is not a finite number",
            show(v)
        )));
    }
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, Error)]
    #[error("opening x: {0}")]
    struct Repeats(#[source] std::io::Error);

    #[derive(Debug, Error)]
    #[error("opening y")]
    struct Wraps(#[source] std::io::Error);

    #[test]
    fn timeouts_are_positive_and_bounded() {
        assert_eq!(timeout("--t", 1.5).unwrap().as_millis(), 1500);
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY, 1e20] {
            let e = timeout("--t", bad).unwrap_err().to_string();
            assert!(e.contains("--t"), "{e}");
        }
    }

    #[test]
    fn huge_and_tiny_values_are_shown_in_exponent_form() {
        assert_eq!(show(1e308), "1e308");
        assert_eq!(show(-2.5e-9), "-2.5e-9");
        assert_eq!(show(-30.0), "-30");
        assert_eq!(show(0.5), "0.5");
        assert_eq!(show(f64::INFINITY), "inf");
        let e = timeout("--connect-timeout-s", 1e300)
            .unwrap_err()
            .to_string();
        assert!(e.contains("= 1e300 must"), "{e}");
    }

    #[test]
    fn output_extensions_outside_the_list_are_refused_with_the_value() {
        let ok = ["wav", "txt"];
        for p in ["rec.wav", "REC.WAV", "dir/m.txt", "-"] {
            output_extension("--output", Path::new(p), &ok).unwrap();
        }
        let e = output_extension("--output", Path::new("x.mp3"), &ok)
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "--output x.mp3: unknown extension `.mp3` (accepted: .wav, .txt)"
        );
        let e = output_extension("--metrics-json", Path::new("m"), &["json"])
            .unwrap_err()
            .to_string();
        assert_eq!(e, "--metrics-json m: no extension (accepted: .json)");
    }

    #[test]
    fn the_version_names_the_crate_version_and_a_revision() {
        assert!(VERSION.starts_with(env!("CARGO_PKG_VERSION")), "{VERSION}");
        assert!(VERSION.contains("(git "), "{VERSION}");
        assert!(!env!("CHAOMASK_GIT_REV").is_empty());
    }

    #[test]
    fn error_line_names_each_cause_once() {
        let io = || std::io::Error::other("refused");
        assert_eq!(error_line(&Repeats(io())), "opening x: refused");
        assert_eq!(error_line(&Wraps(io())), "opening y: refused");
    }

    #[test]
    fn read_bounded_stops_at_the_bound_whatever_the_metadata_says() {
        // /dev/zero reports length 0 and never ends.
        let e = read_bounded(Path::new("/dev/zero"), 1024).unwrap_err();
        assert!(matches!(e, CliError::TooLarge { max: 1024, .. }), "{e}");
        let dir = std::env::temp_dir().join(format!("cli-bounded-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("k.toml");
        std::fs::write(&f, "abc").unwrap();
        assert_eq!(read_bounded(&f, 3).unwrap(), "abc");
        assert!(matches!(
            read_bounded(&f, 2),
            Err(CliError::TooLarge { max: 2, .. })
        ));
        std::fs::write(&f, [0xff, 0xfe]).unwrap();
        assert!(matches!(read_bounded(&f, 8), Err(CliError::NotText { .. })));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
