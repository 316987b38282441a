//! The README and the book (`docs/src/**/*.md`) as tests: their marked
//! command blocks run as written, the outputs they show are what the
//! commands print, their key-file example is a key the programs take, and
//! their links lead somewhere.
//!
//! A block is marked by a line just before its fence:
//!
//! - `<!-- readme-test: key -->`: the key file;
//! - `<!-- readme-test: output=NAME -->`: shell commands whose standard
//!   output must be the block marked `<!-- readme-output: NAME -->`, once
//!   the fields that vary from run to run are masked ([`mask`]);
//! - any other `<!-- readme-test ... -->`: shell commands;
//! - `<!-- readme-output: demo -->`: the table `chaomask demo` prints,
//!   compared by [`the_demo_table_shown_is_what_the_demo_prints`].
//!
//! Commands run with bash (`set -euo pipefail`) in a fresh folder holding
//! a link to the repository's `samples/`, where `cargo run --release --
//! ARGS` is this build's `chaomask ARGS` (the same program; `cargo` itself
//! is not run inside the test suite). Anything else a block asks of cargo
//! fails the test, so a block cannot quietly stop being runnable.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use crate::common::*;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// README.md and every chapter of the book, in a fixed order.
fn doc_files() -> Vec<PathBuf> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(dir).expect("docs/src") {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(&p, out);
            } else if p.extension().is_some_and(|x| x == "md") {
                out.push(p);
            }
        }
    }
    let mut book = Vec::new();
    walk(&root().join("docs/src"), &mut book);
    book.sort();
    assert!(book.len() > 5, "the book's chapters: {book:?}");
    let mut all = vec![root().join("README.md")];
    all.extend(book);
    all
}

fn rel(p: &Path) -> String {
    p.strip_prefix(root()).unwrap_or(p).display().to_string()
}

#[derive(Debug, PartialEq)]
enum Kind {
    Key,
    /// Shell commands; with `Some(NAME)`, their stdout is output NAME.
    Sh(Option<String>),
    /// A shown output, by name.
    Output(String),
}

/// A marked block: where its marker is (`FILE:LINE`), its kind, its text.
struct Block {
    at: String,
    kind: Kind,
    text: String,
}

fn marked_blocks() -> Vec<Block> {
    let mut out = Vec::new();
    for file in doc_files() {
        let doc = std::fs::read_to_string(&file).unwrap();
        let lines: Vec<&str> = doc.lines().collect();
        let mut i = 0;
        while i < lines.len() {
            let l = lines[i].trim();
            let kind = if let Some(rest) = l.strip_prefix("<!-- readme-test") {
                let rest = rest.trim_start_matches(':').trim();
                if rest.starts_with("key") {
                    Kind::Key
                } else if let Some(name) = rest.strip_prefix("output=") {
                    Kind::Sh(Some(marker_name(name)))
                } else {
                    Kind::Sh(None)
                }
            } else if let Some(rest) = l.strip_prefix("<!-- readme-output:") {
                Kind::Output(marker_name(rest))
            } else {
                i += 1;
                continue;
            };
            let at = format!("{}:{}", rel(&file), i + 1);
            let fence = lines.get(i + 1).copied().unwrap_or_default();
            assert!(
                fence.starts_with("```"),
                "{at}: a readme-test marker must sit just above a fenced block"
            );
            let end = (i + 2..lines.len())
                .find(|&j| lines[j].starts_with("```"))
                .unwrap_or_else(|| panic!("{at}: the block never ends"));
            out.push(Block {
                at,
                kind,
                text: lines[i + 2..end].join("\n") + "\n",
            });
            i = end + 1;
        }
    }
    out
}

fn marker_name(s: &str) -> String {
    s.trim().trim_end_matches("-->").trim().to_string()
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

/// Replace each number `(before, after)` brackets on a line with `#`:
/// a number right after `before` (when `after` is empty) or right before
/// `after` (when `before` is empty). A number is a run of digits and dots.
const VARYING: &[(&str, &str)] = &[
    // the port the OS chose
    ("127.0.0.1:", ""),
    // age's random padding: the sealed file's length, and so the samples
    ("", " bytes (sealed)"),
    ("received ", ""),
    (" samples in ", ""),
    ("", " bits per sample"),
    ("noise floor ", ""),
    // times
    ("", " s wall"),
    ("", "x real time"),
    (" threads in ", ""),
    // the machine's cores
    (" on ", " threads"),
];

/// `text` with the fields that vary from run to run masked: the numbers
/// of [`VARYING`], and a fresh age recipient (a line `age1...`).
fn mask(text: &str) -> String {
    let num = |c: char| c.is_ascii_digit() || c == '.';
    let mut out = String::new();
    for line in text.lines() {
        if line.trim().starts_with("age1") {
            out.push_str("age1#\n");
            continue;
        }
        let mut l: Vec<char> = line.chars().collect();
        for &(before, after) in VARYING {
            let s: String = l.iter().collect();
            let mut spans = Vec::new();
            if after.is_empty() || !before.is_empty() {
                for (i, _) in s.match_indices(before) {
                    let start = s[..i + before.len()].chars().count();
                    let mut end = start;
                    while end < l.len() && num(l[end]) {
                        end += 1;
                    }
                    if after.is_empty() || l[end..].iter().collect::<String>().starts_with(after) {
                        spans.push((start, end));
                    }
                }
            } else {
                for (i, _) in s.match_indices(after) {
                    let end = s[..i].chars().count();
                    let mut start = end;
                    while start > 0 && num(l[start - 1]) {
                        start -= 1;
                    }
                    spans.push((start, end));
                }
            }
            for (a, b) in spans.into_iter().rev() {
                if b > a {
                    l.splice(a..b, ['#']);
                }
            }
        }
        out.extend(l);
        out.push('\n');
    }
    out
}

#[test]
fn masking_hides_what_varies_and_nothing_else() {
    assert_eq!(
        mask(
            "age1abc\nchaomask-rx <- tcp://127.0.0.1:42285\n  payload: 315597 bytes (sealed), 16 bits\n  0.041 s wall from the header to the end, 276.3x real time\n18 runs of 9.85 s on 2 threads in 1.34 s\n  received 180858 samples in 45 frames\n  depth 64, 13.990 bits per sample\n"
        ),
        "age1#\nchaomask-rx <- tcp://127.0.0.1:#\n  payload: # bytes (sealed), 16 bits\n  # s wall from the header to the end, #x real time\n18 runs of 9.85 s on # threads in # s\n  received # samples in # frames\n  depth 64, # bits per sample\n"
    );
}

/// Line-by-line comparison with a readable failure.
fn assert_same(at: &str, shown: &str, got: &str) {
    let (a, b) = (mask(shown), mask(got));
    if a != b {
        let diff: Vec<String> = a
            .lines()
            .map(Some)
            .chain(std::iter::repeat(None))
            .zip(b.lines().map(Some).chain(std::iter::repeat(None)))
            .take_while(|(x, y)| x.is_some() || y.is_some())
            .filter(|(x, y)| x != y)
            .map(|(x, y)| {
                format!(
                    "shown: {}\n  got: {}",
                    x.unwrap_or("<none>"),
                    y.unwrap_or("<none>")
                )
            })
            .collect();
        panic!(
            "{at}: the output shown is not what the commands print (masked):\n{}\n--- printed ---\n{got}",
            diff.join("\n")
        );
    }
}

#[test]
fn the_marked_commands_of_the_readme_and_the_book_run_as_written() {
    let all = marked_blocks();
    let blocks: Vec<&Block> = all
        .iter()
        .filter(|b| matches!(b.kind, Kind::Sh(_)))
        .collect();
    assert!(
        blocks.len() >= 4,
        "the README's three jobs and the book's sweep block are marked"
    );
    assert!(
        blocks.iter().any(|b| b.at.starts_with("docs/src/")),
        "the book's marked blocks are found"
    );
    let samples = root().join("samples");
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
            "{}: the block failed ({}):\n{}\n{}",
            b.at,
            o.status,
            b.text,
            stderr(&o)
        );
        if let Kind::Sh(Some(name)) = &b.kind {
            let shown: Vec<&Block> = all
                .iter()
                .filter(|x| x.kind == Kind::Output(name.clone()))
                .collect();
            assert!(!shown.is_empty(), "{}: no readme-output: {name}", b.at);
            let got = String::from_utf8_lossy(&o.stdout);
            for s in shown {
                assert_same(&s.at, &s.text, &got);
            }
        }
    }
    // every shown output but the demo's belongs to a block that runs
    for o in &all {
        if let Kind::Output(name) = &o.kind {
            assert!(
                name == "demo"
                    || blocks
                        .iter()
                        .any(|b| b.kind == Kind::Sh(Some(name.clone()))),
                "{}: readme-output: {name} has no readme-test: output={name}",
                o.at
            );
        }
    }
}

/// The demo's table: a header and one row per run, as it prints them.
/// Each row is (name, the columns after it split at whitespace).
fn demo_rows(table: &str) -> Vec<(String, Vec<String>)> {
    table
        .lines()
        .skip_while(|l| !l.starts_with("run "))
        .take_while(|l| !l.trim().is_empty())
        .map(|l| {
            let (name, rest) = l.split_at(l.len().min(42));
            (
                name.trim().to_string(),
                rest.split_whitespace().map(String::from).collect(),
            )
        })
        .collect()
}

/// The demo's table shown in the README and the book is what `chaomask
/// demo` prints (the README's command, with its output folder in a
/// temporary one): every row, every column but the real-time factor
/// (`x rt`, which varies from run to run). The seeds are fixed, so the
/// scores, sync times and bit counts are compared as printed.
#[test]
fn the_demo_table_shown_is_what_the_demo_prints() {
    let shown: Vec<Block> = marked_blocks()
        .into_iter()
        .filter(|b| b.kind == Kind::Output("demo".into()))
        .collect();
    assert!(
        shown.iter().any(|b| b.at.starts_with("README.md:")),
        "the README shows the demo's table"
    );
    let dir = tempfile::tempdir().unwrap();
    let mut cmd = Command::new(exe());
    cmd.args(["demo", "--out", &s(&dir.path().join("demo"))])
        .current_dir(root());
    let o = output(&mut cmd, Duration::from_secs(300));
    assert!(o.status.success(), "demo: {}", stderr(&o));
    let printed = String::from_utf8_lossy(&o.stdout);
    let got = demo_rows(&printed);
    assert_eq!(got.len(), 8, "a header and seven runs:\n{printed}");
    // a row's columns: SNR, segSNR, corr, sync s, bit errors, x rt, status, (exit)
    assert!(got[0].1.join(" ").contains("errors x rt rx"), "{printed}");
    let xrt = 5;
    for b in &shown {
        let want = demo_rows(&b.text);
        assert_eq!(
            want.len(),
            got.len(),
            "{}: the table shows {} lines, the demo prints {}:\n{printed}",
            b.at,
            want.len(),
            got.len()
        );
        for (i, (w, g)) in want.iter().zip(&got).enumerate() {
            assert_eq!(w.0, g.0, "{}: row {i}'s run:\n{printed}", b.at);
            let cols = |r: &Vec<String>| -> Vec<String> {
                r.iter()
                    .enumerate()
                    .filter(|&(j, _)| i == 0 || j != xrt)
                    .map(|(_, c)| c.clone())
                    .collect()
            };
            assert_eq!(
                cols(&w.1),
                cols(&g.1),
                "{}: row `{}` (every column but `x rt`):\n{printed}",
                b.at,
                w.0
            );
        }
    }
}

#[test]
fn the_books_key_file_is_the_default_preset_and_links() {
    let keys: Vec<Block> = marked_blocks()
        .into_iter()
        .filter(|b| b.kind == Kind::Key)
        .collect();
    assert_eq!(
        keys.len(),
        1,
        "one key-file example in the README and the book"
    );
    let key = chaomask_core::Key::from_toml_str(&keys[0].text)
        .unwrap_or_else(|e| panic!("{}: {e}", keys[0].at));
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

/// Markdown text outside fenced blocks and inline code.
fn prose(doc: &str) -> String {
    let mut out = String::new();
    let mut fence = false;
    for l in doc.lines() {
        if l.trim_start().starts_with("```") {
            fence = !fence;
            out.push('\n');
            continue;
        }
        if !fence {
            let mut code = false;
            for c in l.chars() {
                if c == '`' {
                    code = !code;
                } else if !code {
                    out.push(c);
                }
            }
        }
        out.push('\n');
    }
    out
}

/// A heading's anchor as mdBook (and GitHub) make it: lower case, spaces
/// to `-`, punctuation other than `-` and `_` dropped.
fn anchor(heading: &str) -> String {
    heading
        .chars()
        .filter_map(|c| {
            if c.is_alphanumeric() || c == '-' || c == '_' {
                Some(c.to_lowercase().next().unwrap())
            } else if c.is_whitespace() {
                Some('-')
            } else {
                None
            }
        })
        .collect()
}

fn anchors(doc: &str) -> Vec<String> {
    let mut fence = false;
    let mut out = Vec::new();
    for l in doc.lines() {
        if l.trim_start().starts_with("```") {
            fence = !fence;
        } else if !fence && l.starts_with('#') {
            out.push(anchor(l.trim_start_matches('#').trim()));
        }
    }
    out
}

/// Every relative link and picture of the README and the book names a
/// file that exists, and every `#anchor` a heading of its target.
#[test]
fn every_link_in_the_readme_and_the_book_resolves() {
    let mut checked = 0;
    for file in doc_files() {
        let doc = std::fs::read_to_string(&file).unwrap();
        let text = prose(&doc);
        for (i, _) in text.match_indices("](") {
            let rest = &text[i + 2..];
            let Some(end) = rest.find(')') else { continue };
            let target = &rest[..end];
            if target.contains("://") || target.starts_with("mailto:") || target.is_empty() {
                continue;
            }
            let (path, frag) = target.split_once('#').unwrap_or((target, ""));
            let dest = if path.is_empty() {
                file.clone()
            } else {
                file.parent().unwrap().join(path)
            };
            assert!(
                dest.exists(),
                "{}: the link `{target}` names no file ({})",
                rel(&file),
                dest.display()
            );
            if !frag.is_empty() {
                let there = std::fs::read_to_string(&dest).unwrap();
                assert!(
                    anchors(&there).iter().any(|a| a == frag),
                    "{}: the link `{target}` names no heading of {}",
                    rel(&file),
                    rel(&dest)
                );
            }
            checked += 1;
        }
    }
    assert!(checked > 50, "{checked} links");
}

/// The README is a guide (the depth is in the book), and neither names
/// issue numbers.
#[test]
fn the_readme_is_a_guide_and_the_docs_name_no_issues() {
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    let n = readme.lines().count();
    assert!(
        n < 300,
        "README.md has {n} lines; the depth goes to docs/src/"
    );
    for file in doc_files() {
        let doc = prose(&std::fs::read_to_string(&file).unwrap()).to_lowercase();
        for (i, _) in doc.match_indices("issue ").chain(doc.match_indices('#')) {
            let after = doc[i..]
                .trim_start_matches("issue ")
                .trim_start_matches('#');
            assert!(
                !after.starts_with(|c: char| c.is_ascii_digit()),
                "{}: names an issue: {}",
                rel(&file),
                &doc[i..(i + 12).min(doc.len())]
            );
        }
    }
}
