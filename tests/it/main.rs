//! The whole-program tests, one test binary: each module runs the real
//! `chaomask` binary (its `tx`, `rx`, lab commands) as separate processes
//! on loopback ports the OS chooses, or on files in a temporary folder.
//! One binary links the dependency graph once; pick a module with
//! `cargo test -p chaomask --test it hostile::`.

mod common;
mod frames;

mod attack;
mod exits;
mod hostile;
mod keygen;
mod lab;
mod link;
mod readme;
mod report_browser;
mod scores;
mod scripting;
mod sealed;
mod sweep;
