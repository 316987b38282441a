//! `chaomask attack` as a whole program: a real `tx` writes a transmission
//! file, then the eavesdropper (no key) attacks it and reports JSON.

use crate::common::{num, run, s, sample, stderr, tx_to_file};

fn attack(tx_args: &[&str], reference: &str) -> serde_json::Value {
    attack_with(tx_args, reference, &[])
}

fn attack_with(tx_args: &[&str], reference: &str, attack_args: &[&str]) -> serde_json::Value {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("t.wav");
    tx_to_file(&file, tx_args);
    let to = format!("file:{}", s(&file));
    let out = dir.path().join("out");
    let r = sample(reference);
    let (r, out) = (s(&r), s(&out));
    let mut args = vec![
        "attack",
        "--from",
        &to,
        "--reference",
        &r,
        "--out",
        &out,
        "--json",
    ];
    args.extend_from_slice(attack_args);
    let o = run(&args);
    assert!(o.status.success(), "attack failed: {}", stderr(&o));
    serde_json::from_slice(&o.stdout).expect("attack JSON")
}

fn row<'a>(v: &'a serde_json::Value, prefix: &str) -> &'a serde_json::Value {
    v["rows"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["attack"].as_str().unwrap().starts_with(prefix))
        .unwrap_or_else(|| panic!("no row {prefix} in {v}"))
}

#[test]
fn integration_attack_recovers_speech_masked_under_x1() {
    let v = attack(
        &[
            "--input",
            &s(&sample("speech-16k-mono-s16.wav")),
            "--mask",
            "x1",
            "--format",
            "f32",
        ],
        "speech-16k-mono-s16.wav",
    );
    assert_eq!(num(&v, "masked_state"), 1.0);
    assert!(num(row(&v, "legitimate"), "snr_db") > 100.0, "{v}");
    assert!(num(row(&v, "no attack"), "snr_db") < 0.0, "{v}");
    // The eavesdropper without the key, chaos peak at 1 kHz (16 samples per
    // chaos period): integrating the public x2 recovers the speech
    // (measured 12.4 dB, segmental 24.4 dB, correlation 0.972); the chaos
    // overlaps the speech band, so a high-pass does not (measured -24.6 dB).
    assert!(num(row(&v, "integration"), "snr_db") > 8.0, "{v}");
    assert!(num(row(&v, "integration"), "correlation") > 0.95, "{v}");
    assert!(num(row(&v, "spectral"), "snr_db") < 5.0, "{v}");
    assert!(
        row(&v, "integration")["output"]
            .as_str()
            .unwrap()
            .ends_with("integration.wav")
    );
}

#[test]
fn parameter_fit_recovers_the_key_at_a_lower_carrier() {
    // At 300 Hz (53 samples per chaos period) the fitted and polished key
    // receives as well as the real one (measured 120.97 dB against 120.98).
    let v = attack(
        &[
            "--input",
            &s(&sample("speech-16k-mono-s16.wav")),
            "--format",
            "f32",
            "--carrier-hz",
            "300",
        ],
        "speech-16k-mono-s16.wav",
    );
    assert!(
        num(row(&v, "parameter fit, polished"), "snr_db") > 100.0,
        "{v}"
    );
    assert!(num(&v["fit"], "max_abs_error_polished") < 1e-2, "{v}");
}

#[test]
fn multi_start_search_recovers_the_key_at_the_default_carrier() {
    // At the default 1 kHz carrier (16 samples per chaos period) the least
    // squares start is far off and its polish fails. Keys drawn from a box
    // of plausible circuit values (seed 1), in batches of 10, polished on
    // the receiver's own sync error, find the key: seed 1 stops after its
    // first batch (measured: largest parameter error 1.0e-7, sync error
    // 6.0e-8 rms, 120.02 dB against the real receiver's 120.03).
    let v = attack_with(
        &[
            "--input",
            &s(&sample("speech-16k-mono-s16.wav")),
            "--format",
            "f32",
        ],
        "speech-16k-mono-s16.wav",
        &["--fit-starts", "200", "--fit-seed", "1"],
    );
    let m = &v["multi_start"];
    assert_eq!(num(m, "seed"), 1.0, "{v}");
    assert_eq!(m["found"], serde_json::Value::Bool(true), "{v}");
    assert!(num(m, "starts") <= 200.0, "{v}");
    let (truth, got) = (&v["fit"]["legitimate"], &m["params"]);
    for k in ["a_neg", "u_neg", "a_pos", "u_pos", "b", "c"] {
        let err = (num(got, k) - num(truth, k)).abs();
        assert!(err < 1e-4, "{k}: error {err:e} in {v}");
    }
    let legit = num(row(&v, "legitimate"), "snr_db");
    let found = num(row(&v, "multi-start"), "snr_db");
    assert!(
        found > 100.0 && found > legit - 1.0,
        "{found} vs {legit}: {v}"
    );
    // (With the paper's periodic key this file defeated the polished fit;
    // with the chaotic default key the polish alone also finds the key,
    // measured 120.40 dB, so the search is checked on its own here.)
}

#[test]
fn differentiation_attack_and_text_bits_on_x3_masked_text() {
    let v = attack(
        &[
            "--text-file",
            &s(&sample("message.txt")),
            // Analog ±1 text symbols, the text mode this test is about
            // (without --symbol-len text goes as a digital payload).
            "--symbol-len",
            "64",
            "--mask",
            "x3",
            "--format",
            "f32",
        ],
        "message.txt",
    );
    assert_eq!(num(&v, "masked_state"), 3.0);
    let d = row(&v, "differentiation");
    assert_eq!(num(d, "bit_errors"), 0.0, "{v}");
    assert!(num(d, "bits") > 1000.0);
    assert!(num(row(&v, "legitimate"), "bit_errors") == 0.0, "{v}");
}

#[test]
fn attack_refuses_a_network_endpoint() {
    let o = run(&["attack", "--from", "tcp://127.0.0.1:9"]);
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(e.contains("transmission file"), "{e}");
}

/// A tx of `tx_args` to a file, then `attack --json` on it with
/// `attack_args`; (report, out folder, temp dir kept alive).
/// tx with `tx_args` into a 16-bit file, then `chaomask attack --json`
/// on it with `--reference REFERENCE --fit-starts 200 --fit-seed 1`.
fn attack_payload(
    tx_args: &[&str],
    reference: &std::path::Path,
) -> (serde_json::Value, std::path::PathBuf, tempfile::TempDir) {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("t.wav");
    tx_to_file(&file, tx_args);
    let to = format!("file:{}", s(&file));
    let out = dir.path().join("out");
    let (out_s, ref_s) = (s(&out), s(reference));
    let o = run(&[
        "attack",
        "--from",
        &to,
        "--out",
        &out_s,
        "--json",
        "--reference",
        &ref_s,
        "--fit-starts",
        "200",
        "--fit-seed",
        "1",
    ]);
    assert!(o.status.success(), "attack failed: {}", stderr(&o));
    (
        serde_json::from_slice(&o.stdout).expect("attack JSON"),
        out,
        dir,
    )
}

fn payload_row<'a>(v: &'a serde_json::Value, name: &str) -> &'a serde_json::Value {
    v["rows"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["name"] == name)
        .map(|r| &r["payload"])
        .unwrap_or_else(|| panic!("no row {name} in {v}"))
}

#[test]
fn key_search_reads_a_sealed_payload_and_gets_only_ciphertext() {
    // Seeds: key draws --fit-seed 1, receivers --seed 2 (the default);
    // age's file key and ephemeral share, and the random identity the
    // attack tries, come from the OS (its recipient is in the report).
    eprintln!("seeds: fit-seed 1, receiver seed 2; age randomness from the OS");
    let keys = tempfile::tempdir().unwrap();
    let k = keys.path().join("k");
    let o = run(&["keygen", "--out", &s(&k)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let recipient = std::fs::read_to_string(k.join("recipient.txt")).unwrap();
    let speech = sample("speech-16k-mono-s16.wav");
    let plain = std::fs::read(&speech).unwrap();
    assert!(plain.len() >= 100_000);
    let (v, out, _dir) = attack_payload(
        &["--input", &s(&speech), "--seal", recipient.trim()],
        &speech,
    );
    assert_eq!(v["kind"], "sealed", "{v}");
    let p = &v["payload"];
    eprintln!("payload report: {p:#}");
    // The search finds the chaos key and reads every symbol: the
    // ciphertext, decoded whole.
    assert_eq!(v["multi_start"]["found"], true, "{v}");
    let ms = payload_row(&v, "multi-start-key");
    assert_eq!(ms["decoded"], true, "{ms}");
    assert_eq!(payload_row(&v, "legitimate")["decoded"], true, "{v}");
    // Its wrong decisions (against the symbols sent) are the few the code
    // repaired (measured 1.6e-4, as the real receiver's).
    assert!(num(ms, "symbol_error_rate_vs_sent") < 1e-3, "{ms}");
    // (The rate is a count over the symbols decoded: equal up to its
    // rounding, e.g. 58 / 360884 * 360884 = 57.99999999999999.)
    assert_eq!(
        num(ms, "symbol_errors_vs_sent"),
        (num(ms, "uncoded_symbol_error_rate") * num(ms, "symbols_decoded")).round(),
        "{ms}"
    );
    // Without the key the plain attacks do not.
    assert_eq!(payload_row(&v, "no-attack")["decoded"], false, "{v}");
    assert_eq!(p["best_row_decoded"], true, "{p}");
    let got = std::fs::read(out.join("recovered.age")).unwrap();
    assert_eq!(got.len() as f64, num(p, "bytes"), "{p}");
    assert_eq!(got.len() as f64, num(p, "recovered_bytes"), "{p}");
    // It is the real age file: the identity opens it to the sample.
    let id = chaomask_seal::read_identity_file(&k.join("identity.txt")).unwrap();
    let mut opened = Vec::new();
    chaomask_seal::open_with(&id, &got[..], &mut opened).unwrap();
    assert_eq!(
        opened, plain,
        "the recovered age file does not open to the sample"
    );

    let sealed = &p["sealed"];
    // 315 218 plaintext bytes: measured 7.99944 bits/byte for the
    // ciphertext (uniform bytes of that length: 8 - 0.00058), the WAV's
    // own 6.7; correlation within a few 1/sqrt(n) = 0.0018 of 0.
    let h = num(sealed, "ciphertext_entropy_bits_per_byte");
    assert!(h > 7.9, "{sealed}");
    assert!(
        num(sealed, "plaintext_entropy_bits_per_byte") < h,
        "{sealed}"
    );
    let r = num(sealed, "correlation_with_plaintext");
    assert!(r.abs() < 0.01, "{sealed}");
    assert!(num(sealed, "correlation_sigma") < 0.002, "{sealed}");
    assert_eq!(sealed["open_failed"], true, "{sealed}");
    assert_eq!(sealed["wrong_identity"], true, "{sealed}");
    assert!(
        sealed["open_with_random_identity"]
            .as_str()
            .unwrap()
            .starts_with("wrong identity"),
        "{sealed}"
    );
    let st = sealed["stanzas"].as_array().unwrap();
    let x: Vec<_> = st.iter().filter(|s| s["kind"] == "X25519").collect();
    assert_eq!(x.len(), 1, "{sealed}");
    assert_eq!(x[0]["arg_bytes"], serde_json::json!([32]), "{sealed}");
    assert!(!String::from_utf8_lossy(&got).contains(recipient.trim()));
}

#[test]
fn key_search_reads_an_unsealed_payload_in_the_clear() {
    eprintln!("seeds: fit-seed 1, receiver seed 2");
    let speech = sample("speech-16k-mono-s16.wav");
    let (v, out, dir) = attack_payload(&["--input", &s(&speech), "--as-bytes"], &speech);
    assert_eq!(v["kind"], "payload-file", "{v}");
    let p = &v["payload"];
    eprintln!("payload report: {p:#}");
    let ms = payload_row(&v, "multi-start-key");
    assert_eq!(ms["decoded"], true, "{ms}");
    assert_eq!(num(ms, "byte_errors"), 0.0, "{ms}");
    assert_eq!(p["identical_to_reference"], true, "{p}");
    assert!(p["sealed"].is_null(), "{p}");
    let got = std::fs::read(out.join("recovered.bin")).unwrap();
    assert_eq!(got, std::fs::read(&speech).unwrap());
    assert_eq!(payload_row(&v, "no-attack")["decoded"], false, "{v}");

    // A reference longer than the payload is not the file sent.
    let to = format!("file:{}", s(&dir.path().join("t.wav")));
    let long = s(&sample("speech-long-16k-mono-s16.wav"));
    let o = run(&[
        "attack",
        "--from",
        &to,
        "--reference",
        &long,
        "--out",
        &s(&dir.path().join("o2")),
    ]);
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(e.contains("longer than the") && e.contains(&long), "{e}");
}
