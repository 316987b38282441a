//! `chaomask completions SHELL` and `chaomask man`: shell completions and
//! man pages generated from the clap definitions of all three binaries
//! (`chaomask`, `chaomask-tx`, `chaomask-rx`), so they never drift from
//! the flags.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use chaomask_cli::Verbosity;
use clap::{Args, CommandFactory, ValueEnum};

/// The binaries whose command lines can be described.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Bin {
    #[value(name = "chaomask")]
    Chaomask,
    #[value(name = "chaomask-tx")]
    Tx,
    #[value(name = "chaomask-rx")]
    Rx,
}

impl Bin {
    fn command(self) -> clap::Command {
        match self {
            Bin::Chaomask => crate::Cli::command(),
            Bin::Tx => chaomask_tx::TxArgs::command(),
            Bin::Rx => chaomask_rx::RxArgs::command(),
        }
    }

    fn name(self) -> &'static str {
        match self {
            Bin::Chaomask => "chaomask",
            Bin::Tx => "chaomask-tx",
            Bin::Rx => "chaomask-rx",
        }
    }
}

#[derive(Args, Debug)]
pub struct CompletionsArgs {
    /// The shell: bash | zsh | fish | elvish | powershell.
    pub shell: clap_complete::Shell,
    /// The binary to complete.
    #[arg(long, value_enum, default_value = "chaomask")]
    pub bin: Bin,
    #[command(flatten)]
    pub verbosity: Verbosity,
}

#[derive(Args, Debug)]
pub struct ManArgs {
    /// Write every page (chaomask.1, one per subcommand such as
    /// chaomask-attack.1, chaomask-tx.1, chaomask-rx.1) into this folder
    /// (created); without it, the page of --bin goes to standard output.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The binary whose page goes to standard output (without --out).
    #[arg(long, value_enum, default_value = "chaomask")]
    pub bin: Bin,
    /// Replace pages that already exist in --out.
    #[arg(long)]
    pub force: bool,
    #[command(flatten)]
    pub verbosity: Verbosity,
}

/// The completion script for `a.bin` in `a.shell`, on standard output.
pub fn completions(a: &CompletionsArgs) -> Result<()> {
    let mut cmd = a.bin.command();
    let mut out = std::io::stdout().lock();
    clap_complete::generate(a.shell, &mut cmd, a.bin.name(), &mut out);
    Ok(())
}

/// Render one man page.
fn render(cmd: clap::Command) -> Result<(String, Vec<u8>)> {
    let man = clap_mangen::Man::new(cmd);
    let mut page = Vec::new();
    man.render(&mut page).context("rendering a man page")?;
    Ok((man.get_filename(), page))
}

/// Every page: the lab and each of its subcommands (recursively), and the
/// two stand-alone binaries. The lab's own `tx` and `rx` subcommands take
/// the same flags as `chaomask-tx` and `chaomask-rx` and would be pages of
/// the same names: those two come from the binaries.
pub fn pages() -> Result<Vec<(String, Vec<u8>)>> {
    fn walk(cmd: &clap::Command, top: bool, out: &mut Vec<(String, Vec<u8>)>) -> Result<()> {
        for sub in cmd.get_subcommands().filter(|s| !s.is_hide_set()) {
            if top && matches!(sub.get_name(), "tx" | "rx") {
                continue;
            }
            walk(sub, false, out)?;
        }
        out.push(render(cmd.clone())?);
        Ok(())
    }
    let mut lab = Bin::Chaomask.command().disable_help_subcommand(true);
    lab.build();
    let mut out = Vec::new();
    walk(&lab, true, &mut out)?;
    out.push(render(Bin::Tx.command())?);
    out.push(render(Bin::Rx.command())?);
    Ok(out)
}

pub fn man(a: &ManArgs) -> Result<()> {
    let Some(dir) = &a.out else {
        let (_, page) = render(a.bin.command())?;
        use std::io::Write;
        std::io::stdout()
            .lock()
            .write_all(&page)
            .context("writing the man page to standard output")?;
        return Ok(());
    };
    let pages = pages()?;
    // Every refusal before the first write: nothing half-installed.
    if dir.exists() && !dir.is_dir() {
        bail!("--out {} exists and is not a folder", dir.display());
    }
    if !a.force {
        let taken: Vec<&str> = pages
            .iter()
            .filter(|(name, _)| dir.join(name).exists())
            .map(|(name, _)| name.as_str())
            .collect();
        if !taken.is_empty() {
            bail!(
                "--out {} already holds {} (pass --force to replace them)",
                dir.display(),
                taken.join(", ")
            );
        }
    }
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    for (name, page) in &pages {
        let path: &Path = &dir.join(name);
        chaomask_channel::atomic::write_atomic(path, page, a.force)?;
    }
    if a.verbosity.normal() {
        println!("{} man pages in {}", pages.len(), dir.display());
    }
    Ok(())
}
