//! `chaomask attack` as a whole program: a real `tx` writes a transmission
//! file, then the eavesdropper (no key) attacks it and reports JSON.

mod common;

use common::{num, run, s, sample, stderr};

fn attack(tx_args: &[&str], reference: &str) -> serde_json::Value {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("t.wav");
    let to = format!("file:{}", s(&file));
    let mut a = vec!["tx", "--to", to.as_str(), "--quiet"];
    a.extend_from_slice(tx_args);
    let tx = run(&a);
    assert!(tx.status.success(), "tx failed: {}", stderr(&tx));
    let out = dir.path().join("out");
    let r = sample(reference);
    let o = run(&[
        "attack",
        "--from",
        &to,
        "--reference",
        &s(&r),
        "--out",
        &s(&out),
        "--json",
    ]);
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
    // The eavesdropper without the key: well above 10 dB (measured 111).
    assert!(num(row(&v, "integration"), "snr_db") > 60.0, "{v}");
    assert!(num(row(&v, "spectral"), "snr_db") > 5.0, "{v}");
    assert!(
        num(row(&v, "parameter fit, polished"), "snr_db") > 50.0,
        "{v}"
    );
    let fit = &v["fit"];
    assert!(num(fit, "max_abs_error_polished") < 1e-2, "{fit}");
    assert!(
        row(&v, "integration")["output"]
            .as_str()
            .unwrap()
            .ends_with("integration.wav")
    );
}

#[test]
fn differentiation_attack_and_text_bits_on_x3_masked_text() {
    let v = attack(
        &[
            "--text-file",
            &s(&sample("message.txt")),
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
