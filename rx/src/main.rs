//! `chaomask-rx`: thin binary over [`chaomask_rx::run`]. The exit code
//! says what the reception came to (see [`chaomask_rx::outcome`]).

use clap::Parser;

fn main() {
    let args = chaomask_rx::RxArgs::parse();
    match chaomask_rx::run(&args) {
        Ok(r) => std::process::exit(r.exit_code),
        Err(e) => {
            eprintln!("chaomask-rx: error: {}", chaomask_cli::error_line(&e));
            std::process::exit(e.exit_code());
        }
    }
}
