//! `--quiet` / `--verbose`, the same two flags on every command.

use clap::Args;

/// How much a command says on its own (the output asked for, such as
/// `--json` or a message on standard output, is printed either way).
#[derive(Args, Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Verbosity {
    /// Print nothing but errors, warnings about the key and the output
    /// asked for (--json, files, a message on standard output): no
    /// summary, no progress.
    #[arg(long, short = 'q', conflicts_with = "verbose")]
    pub quiet: bool,
    /// Also print the details behind the result (the plan, the design,
    /// the settings) on standard error.
    #[arg(long, short = 'v')]
    pub verbose: bool,
}

impl Verbosity {
    /// Whether the usual human summary and warnings are printed.
    pub fn normal(&self) -> bool {
        !self.quiet
    }

    /// A detail line on standard error, with `--verbose` only.
    pub fn detail(&self, line: impl std::fmt::Display) {
        if self.verbose {
            eprintln!("{line}");
        }
    }
}
