//! The README as a test: its marked command blocks run as written, and its
//! key-file example is a key the programs take. A block is marked by a
//! line `<!-- readme-test ... -->` just before its fence; `readme-test:
//! key` marks the key file, any other marked block is shell commands.
//!
//! Commands run with bash (`set -euo pipefail`) in a fresh folder holding
//! a link to the repository's `samples/`, where `cargo run --release --
//! ARGS` is this build's `chaomask ARGS` (the same program; `cargo` itself
//! is not run inside the test suite). Anything else a block asks of cargo
//! fails the test, so a block cannot quietly stop being runnable.

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use crate::common::*;

/// A marked block: the marker's line number (1-based), its kind, its text.
struct Block {
    line: usize,
    kind: String,
    text: String,
}

fn marked_blocks() -> Vec<Block> {
    let readme = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("README.md"))
        .expect("README.md");
    let lines: Vec<&str> = readme.lines().collect();
    let mut out = Vec::new();
    let mut i = 0;
    while i < lines.len() {
        let Some(rest) = lines[i].trim().strip_prefix("<!-- readme-test") else {
            i += 1;
            continue;
        };
        let kind = if rest.trim_start_matches(':').trim().starts_with("key") {
            "key"
        } else {
            "sh"
        };
        let fence = lines.get(i + 1).copied().unwrap_or_default();
        assert!(
            fence.starts_with("```"),
            "README.md:{}: a readme-test marker must sit just above a fenced block",
            i + 1
        );
        let end = (i + 2..lines.len())
            .find(|&j| lines[j].starts_with("```"))
            .unwrap_or_else(|| panic!("README.md:{}: the block never ends", i + 2));
        out.push(Block {
            line: i + 1,
            kind: kind.into(),
            text: lines[i + 2..end].join("\n") + "\n",
        });
        i = end + 1;
    }
    out
}

/// `cargo run --release -- ARGS` as this build's binary, nothing else.
const PRELUDE: &str = r#"set -euo pipefail
cargo() {
    if [ "$#" -ge 3 ] && [ "$1 $2 $3" = "run --release --" ]; then
        shift 3
        "$CHAOMASK" "$@"
    else
        echo "README block asks for 'cargo $*', which this test does not run" >&2
        return 97
    fi
}
"#;

#[test]
fn the_readmes_marked_commands_run_as_written() {
    let blocks: Vec<Block> = marked_blocks()
        .into_iter()
        .filter(|b| b.kind == "sh")
        .collect();
    assert!(!blocks.is_empty(), "no marked command block in README.md");
    let samples = Path::new(env!("CARGO_MANIFEST_DIR")).join("samples");
    for b in &blocks {
        let dir = tempfile::tempdir().unwrap();
        std::os::unix::fs::symlink(&samples, dir.path().join("samples")).unwrap();
        let o = output(
            Command::new("bash")
                .arg("-c")
                .arg(format!("{PRELUDE}{}", b.text))
                .current_dir(dir.path())
                .env("CHAOMASK", exe()),
            Duration::from_secs(300),
        );
        assert!(
            o.status.success(),
            "README.md:{}: the block failed ({}):\n{}\n{}",
            b.line,
            o.status,
            b.text,
            stderr(&o)
        );
    }
}

#[test]
fn the_readme_key_file_is_the_default_preset_and_links() {
    let keys: Vec<Block> = marked_blocks()
        .into_iter()
        .filter(|b| b.kind == "key")
        .collect();
    assert_eq!(keys.len(), 1, "one key-file example in README.md");
    let key = chaomask_core::Key::from_toml_str(&keys[0].text)
        .unwrap_or_else(|e| panic!("README.md:{}: {e}", keys[0].line));
    assert_eq!(key.params, chaomask_core::Params::DEFAULT);
    assert_eq!(key.initial, None);
    // and the programs take it: a text through tx and rx with it
    let dir = tempfile::tempdir().unwrap();
    let k = dir.path().join("key.toml");
    std::fs::write(&k, &keys[0].text).unwrap();
    let t = dir.path().join("t.wav");
    let text = sample("message.txt");
    tx_to_file(&t, &["--key", &s(&k), "--text-file", &s(&text)]);
    let j = rx_from_file(&t, &["--key", &s(&k), "--reference", &s(&text)]);
    assert_eq!(j["bit_errors"], 0, "{j}");
    // with `initial` uncommented too
    let with_initial = keys[0].text.replace("# initial", "initial");
    let key = chaomask_core::Key::from_toml_str(&with_initial).unwrap();
    assert_eq!(key.initial, Some([0.1, 0.0, 0.0]));
}
