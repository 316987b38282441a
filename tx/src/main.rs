//! `chaomask-tx`: thin binary over [`chaomask_tx::run`].

use clap::Parser;

fn main() {
    let args = chaomask_tx::TxArgs::parse();
    if let Err(e) = chaomask_tx::run(&args) {
        eprintln!("chaomask-tx: error: {}", chaomask_cli::error_line(&e));
        std::process::exit(1);
    }
}
