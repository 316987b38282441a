//! `chaomask report` (and `demo --report`, `attack --report DIR`): one
//! self-contained HTML page for a transmission file, with everything it
//! shows beside it: players for the original message, the masked channel,
//! the sync signal, the legitimate receiver's recovery and every key-free
//! eavesdropper's; a spectrogram of each; the chaos carrier's spectrum
//! against the message's; the original against the recovered waveform
//! with the error; the receiver's synchronisation error against time; the
//! metrics table (also `metrics.csv`, `metrics.json`); the settings and the
//! key's name (its values only with `--show-key`). No network is needed
//! to open it: every picture and sound is a file beside `index.html`.
//!
//! Layout: the command and its entry points are here; `receive.rs` runs
//! the receiver in-process, `pictures.rs` draws, `page.rs` (with the
//! template `index.html`) renders, `build.rs` puts it together.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::{Args, Parser};

use crate::attack::{self, AttackArgs, Attacked};
use crate::model::ModelArgs;
use crate::out::OutDir;

mod build;
mod page;
mod pictures;
mod receive;

#[derive(Args, Debug)]
pub struct ReportArgs {
    /// The transmission: file:PATH.wav (as written by `chaomask tx --to file:...`).
    #[arg(long)]
    pub from: String,
    /// The original message (WAV or text file): its player, the waveform
    /// comparison and every score.
    #[arg(long)]
    pub reference: Option<PathBuf>,
    /// The legitimate receiver's key (the eavesdroppers never see it).
    #[command(flatten)]
    pub model: ModelArgs,
    /// Seed for the receivers' initial state (as `rx --seed`).
    #[arg(long, default_value_t = 2)]
    pub seed: u64,
    /// Eavesdroppers: also run the multi-start key search with this many
    /// draws (as `attack --fit-starts`; 0: off).
    #[arg(long, default_value_t = 0)]
    pub fit_starts: usize,
    /// Output folder: index.html and, beside it, its PNGs, WAVs and CSVs.
    #[arg(long, default_value = "out/report")]
    pub out: PathBuf,
    /// Write into an output folder that holds other files.
    #[arg(long)]
    pub force: bool,
    /// Put the key's parameter values (and the receiver gain designed from
    /// them) in the page and metrics.json. Off by default: a report is
    /// meant to be shared.
    #[arg(long)]
    pub show_key: bool,
    #[command(flatten)]
    pub verbosity: chaomask_cli::Verbosity,
}

/// The attack's flags for a report, its defaults taken from `AttackArgs`
/// itself (one source for them), the rest from the report's flags.
fn attack_args(
    from: &str,
    reference: Option<&Path>,
    model: Option<&ModelArgs>,
    out: &Path,
) -> Result<AttackArgs> {
    #[derive(Parser)]
    struct Defaults {
        #[command(flatten)]
        a: AttackArgs,
    }
    let mut a = Defaults::try_parse_from(["report", "--from", from])
        .context("the eavesdroppers' settings")?
        .a;
    a.reference = reference.map(Path::to_path_buf);
    if let Some(m) = model {
        a.model = m.clone();
    }
    a.out = out.to_path_buf();
    Ok(a)
}

fn summary(w: &build::Written) {
    println!(
        "report: {} ({} files, {:.2} MB in all)",
        w.index.display(),
        w.files,
        w.bytes as f64 / 1e6
    );
}

pub fn run(r: &ReportArgs) -> Result<()> {
    let mut a = attack_args(&r.from, r.reference.as_deref(), Some(&r.model), &r.out)?;
    a.seed = r.seed;
    a.fit_starts = r.fit_starts;
    a.verbosity = r.verbosity;
    let attacked = attack::attack(&a, &r.out, r.force)?;
    let w = build::build(&build::Spec {
        args: &a,
        attacked: &attacked,
        out: &attacked.out,
        show_key: r.show_key,
    })?;
    if r.verbosity.normal() {
        summary(&w);
    }
    Ok(())
}

/// `attack --report DIR`: the page for the attacked file, the recovered
/// messages copied beside it. Returns the page's path.
pub(crate) fn for_attack(a: &AttackArgs, attacked: &Attacked, dir: &Path) -> Result<PathBuf> {
    let out = OutDir::open(dir, a.force)?;
    let w = build::build(&build::Spec {
        args: a,
        attacked,
        out: &out,
        show_key: a.show_key,
    })?;
    Ok(w.index)
}

/// `demo --report`: the page for the demo's 16-bit transmission file (the
/// default key, the bundled speech), in `dir`.
pub(crate) fn for_demo(
    transmission: &Path,
    speech: &Path,
    dir: &Path,
    force: bool,
    verbosity: chaomask_cli::Verbosity,
) -> Result<()> {
    let from = format!("file:{}", transmission.display());
    let mut a = attack_args(&from, Some(speech), None, dir)?;
    a.verbosity = verbosity;
    let attacked = attack::attack(&a, dir, force)?;
    let w = build::build(&build::Spec {
        args: &a,
        attacked: &attacked,
        out: &attacked.out,
        show_key: false,
    })?;
    if verbosity.normal() {
        summary(&w);
    }
    Ok(())
}
