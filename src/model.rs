//! Re-export of the shared command-line pieces from `chaomask-core`.

pub use chaomask_cli::*;
