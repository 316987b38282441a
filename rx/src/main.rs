//! `chaomask-rx`: thin binary over [`chaomask_rx::run`].

use clap::Parser;

fn main() {
    let args = chaomask_rx::RxArgs::parse();
    match chaomask_rx::run(&args) {
        Ok(_) => {}
        Err(e) => {
            eprintln!("chaomask-rx: error: {}", chaomask_cli::error_line(&e));
            std::process::exit(1);
        }
    }
}
