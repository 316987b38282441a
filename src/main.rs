//! `chaomask`: the lab CLI. Controller design, the synchronisation lab,
//! the two-process demo, sweeps and attacks. Thin: parse flags, call the
//! libraries, map errors to one line on stderr and a non-zero exit.

mod attack;
mod chaos;
#[cfg(test)]
mod cli_tests;
mod demo;
mod design_cmd;
mod keygen;
mod lab;
mod model;
mod out;
mod plot;
mod report;
mod scan;
mod shell;
mod sweep;

use clap::{Parser, Subcommand};

#[derive(Parser, Debug)]
#[command(
    name = "chaomask",
    version = chaomask_cli::VERSION,
    about = "Chaotic masking lab (Mistry, Dash & Tallur jerk oscillators)"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand, Debug)]
enum Cmd {
    /// Mode matrices, eigenvalues, Routh–Hurwitz gain intervals and root loci.
    Design(design_cmd::DesignArgs),
    /// Simulate the master (phase portrait) or master + slave (sync).
    #[command(subcommand)]
    Simulate(lab::SimulateCmd),
    /// Classify a key's orbit: equilibrium, periodic (period, Floquet
    /// multipliers), quasi-periodic, chaotic (spectrum, Kaplan–Yorke),
    /// unbounded or undetermined, from seeded starts, each followed until
    /// it decides (up to 200 000 time units); also the transmitter's map.
    Orbit(chaos::OrbitArgs),
    /// Bifurcation diagram: Poincaré points and the largest exponent
    /// against one parameter (CSV, SVG, PNG).
    Bifurcation(chaos::BifurcationArgs),
    /// Heat map of the largest Lyapunov exponent over two parameters.
    LyapunovMap(chaos::LyapunovMapArgs),
    /// Conditional Lyapunov exponent against a controller gain: every
    /// synchronisation window and the threshold, over several starts.
    Scan(scan::ScanArgs),
    /// Receiver and transmitter as two processes over loopback: speech, a
    /// 16-bit transmission file, text, and a wrong key.
    Demo(demo::DemoArgs),
    /// Channel-noise, gain, level and key-mismatch experiments over a grid.
    Sweep(sweep::SweepArgs),
    /// An eavesdropper without the key: integration, differentiation,
    /// spectral and parameter-fit attacks on a transmission file.
    Attack(attack::AttackArgs),
    /// One self-contained HTML page for a transmission file: players,
    /// spectrograms, the carrier's spectrum, waveforms, sync error, metrics.
    Report(report::ReportArgs),
    /// The transmitter (same flags as `chaomask-tx`).
    Tx(chaomask_tx::TxArgs),
    /// The receiver (same flags as `chaomask-rx`).
    Rx(chaomask_rx::RxArgs),
    /// Shell completions for chaomask, chaomask-tx or chaomask-rx (on
    /// standard output), e.g. `chaomask completions bash --bin chaomask-rx`.
    Completions(shell::CompletionsArgs),
    /// Man pages of all three binaries, from their flag definitions.
    Man(shell::ManArgs),
    /// A receiver identity for sealed transmissions (age X25519, mode
    /// 0600) and its public recipient `age1…`, for `tx --seal` and
    /// `rx --identity`.
    Keygen(keygen::KeygenArgs),
}

fn main() {
    let cli = Cli::parse();
    // The receiver's exit code says what the reception came to.
    if let Cmd::Rx(a) = &cli.cmd {
        match chaomask_rx::run(a) {
            Ok(r) => std::process::exit(r.exit_code),
            Err(e) => {
                eprintln!("error: {}", chaomask_cli::error_line(&e));
                std::process::exit(e.exit_code());
            }
        }
    }
    let r = match &cli.cmd {
        Cmd::Design(a) => design_cmd::run(a),
        Cmd::Simulate(lab::SimulateCmd::Phase(a)) => lab::phase(a),
        Cmd::Simulate(lab::SimulateCmd::Sync(a)) => lab::sync(a),
        Cmd::Orbit(a) => chaos::orbit(a),
        Cmd::Bifurcation(a) => chaos::bifurcation(a),
        Cmd::LyapunovMap(a) => chaos::lyapunov_map(a),
        Cmd::Scan(a) => scan::scan(a),
        Cmd::Demo(a) => demo::run(a),
        Cmd::Sweep(a) => sweep::run(a),
        Cmd::Attack(a) => attack::run(a),
        Cmd::Report(a) => report::run(a),
        Cmd::Tx(a) => chaomask_tx::run(a).map(|_| ()).map_err(Into::into),
        Cmd::Completions(a) => shell::completions(a),
        Cmd::Man(a) => shell::man(a),
        Cmd::Keygen(a) => keygen::run(a),
        Cmd::Rx(_) => unreachable!("handled above"),
    };
    if let Err(e) = r {
        eprintln!("error: {}", chaomask_cli::error_line(e.as_ref()));
        std::process::exit(1);
    }
}
