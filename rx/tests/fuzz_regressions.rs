//! Inputs the fuzz targets (`fuzz/`, see README "Fuzzing") found to break
//! the receiver, kept so they stay fixed: every file in
//! `tests/fuzz-regressions/receive_path/` goes through `chaomask_rx::run`
//! as the receive_path target runs it (`--from file:IN --output OUT
//! --quiet --force`), which must return, Ok or Err, without panicking and
//! leave no `.part` temporary behind.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};

use chaomask_rx::RxArgs;
use clap::Parser;

fn inputs() -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fuzz-regressions/receive_path");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    files
}

#[test]
fn receive_path_regressions_return_without_panicking() {
    let files = inputs();
    assert!(!files.is_empty(), "no regression inputs found");
    let mut failed = Vec::new();
    for file in &files {
        let dir = tempfile::tempdir().unwrap();
        // The endpoint wants a .wav name, as the fuzz target's file has.
        let input = dir.path().join("in.wav");
        std::fs::copy(file, &input).unwrap();
        let output = dir.path().join("out.wav");
        let from = format!("file:{}", input.display());
        let args = RxArgs::try_parse_from([
            "chaomask-rx",
            "--from",
            &from,
            "--output",
            output.to_str().unwrap(),
            "--quiet",
            "--force",
        ])
        .unwrap();
        let name = file.file_name().unwrap().to_string_lossy().into_owned();
        match catch_unwind(AssertUnwindSafe(|| chaomask_rx::run(&args))) {
            Ok(result) => eprintln!("{name}: {:?}", result.map(|r| r.status)),
            Err(_) => failed.push(format!("{name}: panicked")),
        }
        let left: Vec<String> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.ends_with(".part"))
            .collect();
        if !left.is_empty() {
            failed.push(format!("{name}: left {left:?} behind"));
        }
    }
    assert!(failed.is_empty(), "{failed:#?}");
}
