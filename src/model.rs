//! Re-export of the shared command-line pieces from `chaomask-cli`.

pub use chaomask_cli::*;
