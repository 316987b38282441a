//! The command line as scripts see it: `--json` on stdout is one JSON
//! document on every transport (the listening line is on stderr),
//! `--quiet` keeps the output asked for, an output name the writer does
//! not produce is refused before any work, and the version, completions
//! and man page come from the clap definitions.

use crate::common::*;

/// rx on `scheme` with `--json` (its listening line read from stderr),
/// tx into it with `--json`; rx's report, parsed from the whole of its
/// stdout as one JSON document.
fn rx_json_over(scheme: &str, tx_extra: &[&str]) -> serde_json::Value {
    let speech = sample("speech-16k-mono-s16.wav");
    let rx = start_rx(scheme, &["--reference", &s(&speech)]);
    let speech_s = s(&speech);
    let mut tx_args = vec!["tx", "--to", &rx.addr, "--input", &speech_s, "--json"];
    tx_args.extend_from_slice(tx_extra);
    let tx = run(&tx_args);
    assert!(tx.status.success(), "tx: {}", stderr(&tx));
    let t: serde_json::Value =
        serde_json::from_slice(&tx.stdout).expect("tx stdout is one JSON document");
    assert_eq!(t["to"], rx.addr.as_str(), "{t}");
    let (code, j, err) = rx.finish();
    assert_eq!(code, Some(0), "rx: {err}");
    // `finish` parses all of stdout: anything beside the report is Null.
    assert!(j.is_object(), "rx stdout is not one JSON document: {err}");
    j
}

/// The target, `chaomask-rx --json … | jq .snr_db` prints a
/// number: with noise on the masked signal the output differs from the
/// original, and `snr_db` scores it.
#[test]
fn rx_json_stdout_is_one_document_over_tcp() {
    let j = rx_json_over("tcp", &["--impair", "awgn:masked=60dB"]);
    assert_eq!(j["identical_to_reference"], false, "{j}");
    let snr = j["snr_db"].as_f64().expect("snr_db is a number");
    assert!(snr > 10.0 && snr < 60.0, "{j}");
}

/// A clean f32 wire gives the original back sample for sample: `snr_db`
/// is null (no finite figure), the report says identical, and the score
/// before the output's rounding is still a number.
#[test]
fn rx_json_stdout_is_one_document_over_udp() {
    let j = rx_json_over("udp", &[]);
    assert_eq!(j["identical_to_reference"], true, "{j}");
    assert!(j["snr_db"].is_null(), "{j}");
    assert!(j["signal_snr_db"].as_f64().unwrap() > 100.0, "{j}");
}

#[test]
fn rx_and_tx_json_stdout_is_one_document_through_a_file() {
    let dir = tempfile::tempdir().unwrap();
    let t = dir.path().join("t.wav");
    let speech = sample("speech-16k-mono-s16.wav");
    let to = format!("file:{}", s(&t));
    let o = run(&["tx", "--to", &to, "--input", &s(&speech), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).expect("tx JSON");
    assert!(j["total_samples"].is_number(), "{j}");
    let j = rx_from_file(&t, &["--reference", &s(&speech)]);
    assert!(j["snr_db"].is_number(), "{j}");
}

#[test]
fn quiet_keeps_the_json_asked_for_and_drops_the_summary() {
    let dir = tempfile::tempdir().unwrap();
    let t = dir.path().join("t.wav");
    let to = format!("file:{}", s(&t));
    let o = run(&["tx", "--to", &to, "--text", "hi", "--quiet"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(o.stdout.is_empty() && o.stderr.is_empty(), "{o:?}");
    let from = format!("file:{}", s(&t));
    let o = run(&["rx", "--from", &from, "--json", "--quiet"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).expect("rx JSON");
    assert_eq!(j["status"], "ok", "{j}");
    let o = run(&["rx", "--from", &from, "--quiet"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(
        o.stdout.is_empty(),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    // --verbose says more than the default.
    let plain = run(&["rx", "--from", &from]);
    let loud = run(&["rx", "--from", &from, "--verbose"]);
    assert!(loud.status.success(), "{}", stderr(&loud));
    assert!(
        loud.stderr.len() > plain.stderr.len(),
        "{} vs {}",
        stderr(&loud),
        stderr(&plain)
    );
}

#[test]
fn an_output_the_writer_does_not_produce_is_refused_before_any_work() {
    let dir = tempfile::tempdir().unwrap();
    let mp3 = dir.path().join("x.mp3");
    // Over TCP: refused before binding (no listening line, no file).
    let o = run(&[
        "rx",
        "--from",
        "tcp://127.0.0.1:0",
        "--output",
        &s(&mp3),
        "--accept-timeout-s",
        "1",
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let e = stderr(&o);
    assert_eq!(e.lines().count(), 1, "{e}");
    assert!(
        e.contains("x.mp3") && e.contains(".mp3") && e.contains(".wav") && e.contains(".txt"),
        "{e}"
    );
    assert!(!e.contains("listening"), "{e}");
    assert!(!mp3.exists());
    let m = dir.path().join("m.csv");
    let o = run(&[
        "rx",
        "--from",
        "tcp://127.0.0.1:0",
        "--metrics-json",
        &s(&m),
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("m.csv") && stderr(&o).contains(".json"));
    // A transmission file must be a .wav (the endpoint says so).
    let o = run(&["tx", "--to", &format!("file:{}", s(&mp3)), "--text", "hi"]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains(".wav"), "{}", stderr(&o));
    assert!(!mp3.exists());
}

#[test]
fn the_version_names_the_git_revision() {
    let o = run(&["--version"]);
    let v = String::from_utf8_lossy(&o.stdout);
    assert!(
        v.starts_with(&format!("chaomask {} (git ", env!("CARGO_PKG_VERSION"))),
        "{v}"
    );
}

#[test]
fn completions_and_man_pages_come_from_the_flag_definitions() {
    for (bin, flag) in [
        ("chaomask", "--fit-starts"),
        ("chaomask-tx", "--level-db"),
        ("chaomask-rx", "--metrics-json"),
    ] {
        let o = run(&["completions", "bash", "--bin", bin]);
        assert!(o.status.success(), "{}", stderr(&o));
        let c = String::from_utf8_lossy(&o.stdout);
        assert!(c.contains(flag) && c.contains(bin), "{bin}: {flag} missing");
    }
    let dir = tempfile::tempdir().unwrap();
    let o = run(&["man", "--out", &s(dir.path())]);
    assert!(o.status.success(), "{}", stderr(&o));
    for (page, flag) in [
        ("chaomask.1", "lyapunov\\-map"),
        ("chaomask-attack.1", "fit\\-starts"),
        ("chaomask-tx.1", "level\\-db"),
        ("chaomask-rx.1", "metrics\\-json"),
    ] {
        let text = std::fs::read_to_string(dir.path().join(page))
            .unwrap_or_else(|e| panic!("{page}: {e}"));
        assert!(
            text.contains(".TH") && text.contains(flag),
            "{page}: {flag}"
        );
    }
    // A second run refuses to overwrite, --force replaces.
    let o = run(&["man", "--out", &s(dir.path())]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let o = run(&["man", "--out", &s(dir.path()), "--force"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = run(&["completions", "tcsh"]);
    assert!(!o.status.success());
}
