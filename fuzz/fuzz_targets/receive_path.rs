//! The whole receiver over a transmission file of arbitrary bytes:
//! `chaomask_rx::run` with `--from file:IN --output OUT --quiet --force`.
//!
//! Checks only that it returns (`Ok` or `Err`) without panicking, and that
//! it leaves no `.part` temporary file behind in the folder.
#![no_main]

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use chaomask_rx::RxArgs;
use clap::Parser;
use libfuzzer_sys::fuzz_target;

struct Paths {
    input: PathBuf,
    output: PathBuf,
    args: RxArgs,
}

/// The input file, rewritten for every input, the output path, removed
/// after every run, and the receiver's flags: made once per process.
fn paths() -> &'static Paths {
    static PATHS: OnceLock<Paths> = OnceLock::new();
    PATHS.get_or_init(|| {
        let dir = chaomask_fuzz::scratch_dir();
        let input = dir.join("in.wav");
        let output = dir.join("out.wav");
        let from = format!("file:{}", input.display());
        let args = RxArgs::try_parse_from([
            "chaomask-rx".as_ref(),
            "--from".as_ref(),
            from.as_ref(),
            "--output".as_ref(),
            output.as_os_str(),
            "--quiet".as_ref(),
            "--force".as_ref(),
        ] as [&std::ffi::OsStr; 7])
        .expect("the receiver's flags parse");
        Paths {
            input,
            output,
            args,
        }
    })
}

fn leftovers(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .expect("list the folder")
        .map(|e| {
            e.expect("a folder entry")
                .file_name()
                .to_string_lossy()
                .into_owned()
        })
        .filter(|n| n.ends_with(".part"))
        .collect()
}

fuzz_target!(|data: &[u8]| {
    let p = paths();
    std::fs::write(&p.input, data).expect("write the input");
    let _ = chaomask_rx::run(&p.args);
    let left = leftovers(chaomask_fuzz::scratch_dir());
    assert!(left.is_empty(), "temporary files left behind: {left:?}");
    let _ = std::fs::remove_file(&p.output);
});
