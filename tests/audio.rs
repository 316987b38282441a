//! Whole-program tests through a real audio path: `chaomask rx --from
//! audio` and `chaomask tx --to audio` as two processes, the signals going
//! out of the default output device and back in through the default input.
//!
//! Needs the `audio` feature and a loopback: on a machine without a sound
//! card, the PulseAudio null sink that `.ci/audio-loopback.sh` brings up
//! (its monitor is the default capture source). All tests share that one
//! sink, so run them one at a time:
//!
//! ```text
//! . .ci/audio-loopback.sh && audio_loopback_up
//! cargo test -p chaomask --features audio --test audio -- --test-threads=1
//! audio_loopback_down
//! ```

#![cfg(feature = "audio")]

#[path = "it/common.rs"]
mod common;

use std::io::BufReader;
use std::process::{Command, Stdio};
use std::time::Duration;

use common::*;

fn require_loopback() {
    assert!(
        std::env::var_os("PULSE_SERVER").is_some(),
        "no audio loopback: run `. .ci/audio-loopback.sh && audio_loopback_up` first (see README, Audio channel)"
    );
}

/// rx from the sound card, then tx into it; returns the rx JSON report.
fn through_the_loopback(rx_args: &[&str], tx_args: &[&str]) -> serde_json::Value {
    through_the_loopback_expect(rx_args, tx_args, 0)
}

/// [`through_the_loopback`], asserting rx exits with `code` and its
/// report says so.
fn through_the_loopback_expect(rx_args: &[&str], tx_args: &[&str], code: i32) -> serde_json::Value {
    require_loopback();
    let mut rx = Command::new(exe())
        .args([
            "rx",
            "--from",
            "audio",
            "--json",
            "--accept-timeout-s",
            "30",
        ])
        .args(rx_args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn rx");
    let mut err = BufReader::new(rx.stderr.take().unwrap());
    let (place, before) = read_listening(&mut err);
    assert!(
        place.as_deref().is_some_and(|p| p.starts_with("audio:")),
        "rx did not say it listens on audio: {place:?} {before}"
    );
    // The rest of stderr (warnings, errors), read beside the run.
    let drain = std::thread::spawn(move || {
        let mut rest = String::new();
        let _ = std::io::Read::read_to_string(&mut err, &mut rest);
        rest
    });
    let mut a = vec!["tx", "--to", "audio", "--quiet"];
    a.extend_from_slice(tx_args);
    let tx = run(&a);
    assert!(tx.status.success(), "tx failed: {}", stderr(&tx));
    let out = wait(rx, Duration::from_secs(120));
    let rest = drain.join().unwrap_or_default();
    assert_eq!(out.status.code(), Some(code), "rx: {rest}");
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).expect("rx JSON");
    assert_eq!(j["exit_code"], code, "{j}");
    j
}

#[test]
fn speech_at_minus_30_db_comes_back_above_40_db() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("rec.wav");
    let speech = sample("speech-16k-mono-s16.wav");
    let j = through_the_loopback(
        &["--output", &s(&out), "--reference", &s(&speech)],
        &["--input", &s(&speech), "--level-db", "-30"],
    );
    let snr = num(&j, "snr_db");
    eprintln!("speech through the audio loopback: SNR {snr:.2} dB");
    assert!(snr >= 40.0, "SNR {snr} dB");
    assert_eq!(num(&j, "sample_rate"), 48_000.0);
    assert_eq!(j["locked_at_message"], serde_json::Value::Bool(true));
    // The recovered WAV has the original's rate, depth and length.
    let a = hound::WavReader::open(&speech).unwrap();
    let b = hound::WavReader::open(&out).unwrap();
    assert_eq!(a.spec(), b.spec());
    assert_eq!(a.duration(), b.duration());
}

#[test]
fn text_comes_back_with_zero_bit_errors() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("rec.txt");
    // A short text: at 64 samples a bit, samples/message.txt would take 38 s at 48 kHz.
    let text = dir.path().join("msg.txt");
    std::fs::write(
        &text,
        "Chaos on the wire: ünïcödé, digits 0123456789, and a newline.\n",
    )
    .unwrap();
    let j = through_the_loopback(
        &["--output", &s(&out), "--reference", &s(&text)],
        &["--text-file", &s(&text)],
    );
    assert_eq!(num(&j, "bit_errors"), 0.0, "{j}");
    assert!(num(&j, "bits") > 500.0);
    assert_eq!(j["text_crc_ok"], serde_json::Value::Bool(true));
    assert_eq!(std::fs::read(&out).unwrap(), std::fs::read(&text).unwrap());
}

/// The rx report's `.payload` fields this file checks, printed.
fn payload_summary(j: &serde_json::Value) -> String {
    let p = &j["payload"];
    format!(
        "bits per symbol {}, {} bits per sample, verdict {}, uncoded symbol error rate {}, noise floor {}, {} codewords (worst repaired {} bytes)",
        p["bits_per_symbol"],
        p["bits_per_sample"],
        p["verdict"],
        p["uncoded_symbol_error_rate"],
        p["noise_floor"],
        p["codewords"],
        p["worst_codeword"]
    )
}

/// The README's speech sample, sealed to a fresh identity and sent at
/// `--bits-per-symbol auto` (on the sound card: `AUDIO_AUTO_BITS`),
/// comes back byte for byte, authenticated, at 3 bits per sample or more
/// (payload bytes · 8 per sample, code and padding included).
#[test]
fn a_sealed_sample_comes_back_byte_identical_at_the_auto_rate() {
    let dir = tempfile::tempdir().unwrap();
    let (identity, recipient) = keygen(dir.path(), "key");
    let speech = sample("speech-16k-mono-s16.wav");
    let out = dir.path().join("speech.wav");
    let j = through_the_loopback(
        &[
            "--identity",
            &s(&identity),
            "--output",
            &s(&out),
            "--reference",
            &s(&speech),
        ],
        &[
            "--seal",
            &recipient,
            "--input",
            &s(&speech),
            "--bits-per-symbol",
            "auto",
        ],
    );
    eprintln!(
        "sealed speech through the audio loopback: {}",
        payload_summary(&j)
    );
    let p = &j["payload"];
    assert_eq!(p["verdict"], "ok", "{j}");
    assert_eq!(p["sealed"], true, "{j}");
    assert_eq!(p["authenticated"], true, "{j}");
    assert_eq!(j["identical_to_reference"], true, "{j}");
    assert_eq!(
        std::fs::read(&out).unwrap(),
        std::fs::read(&speech).unwrap()
    );
    assert!(num(p, "bits_per_symbol") >= 3.0, "{j}");
    assert!(num(p, "bits_per_sample") >= 3.0, "{j}");
}

/// Zero residual errors over 20 seeds (tx `--seed` S, rx `--seed`
/// S + 1000) at the auto rate: a short seeded random file, unsealed, each
/// run byte-identical with a clean verdict.
#[test]
fn a_short_file_has_zero_residual_errors_over_20_seeds() {
    use rand::{Rng, SeedableRng};
    let dir = tempfile::tempdir().unwrap();
    let file_seed = 13u64;
    let mut rng = rand::rngs::Xoshiro256PlusPlus::seed_from_u64(file_seed);
    let mut bytes = vec![0u8; 3000];
    rng.fill_bytes(&mut bytes);
    let input = dir.path().join("random.bin");
    std::fs::write(&input, &bytes).unwrap();
    eprintln!("random file: {} bytes from seed {file_seed}", bytes.len());
    for seed in 1..=20u64 {
        let out = dir.path().join(format!("out-{seed}.bin"));
        let (txs, rxs) = (seed.to_string(), (seed + 1000).to_string());
        let j = through_the_loopback(
            &[
                "--seed",
                &rxs,
                "--output",
                &s(&out),
                "--reference",
                &s(&input),
            ],
            &[
                "--as-bytes",
                "--input",
                &s(&input),
                "--bits-per-symbol",
                "auto",
                "--seed",
                &txs,
            ],
        );
        eprintln!("tx seed {txs}, rx seed {rxs}: {}", payload_summary(&j));
        assert_eq!(j["payload"]["verdict"], "ok", "seed {seed}: {j}");
        assert_eq!(j["identical_to_reference"], true, "seed {seed}: {j}");
        assert_eq!(std::fs::read(&out).unwrap(), bytes, "seed {seed}");
        assert!(num(&j["payload"], "bits_per_symbol") >= 3.0, "{j}");
    }
}

#[test]
fn a_silent_input_is_a_clear_error() {
    require_loopback();
    let o = run(&["rx", "--from", "audio", "--accept-timeout-s", "1.5"]);
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(
        e.contains("audio input is silent") && e.contains("dBFS"),
        "{e}"
    );
}

/// The sound card's cells of the exit-code table (`tests/it/exits.rs`
/// drives the others): nothing heard is 3, a wrong key 6, a sealed
/// payload for another identity 7, each with its status in the report.
#[test]
fn the_sound_card_exits_as_the_other_transports_do() {
    require_loopback();
    let o = run(&[
        "rx",
        "--from",
        "audio",
        "--json",
        "--accept-timeout-s",
        "1.5",
    ]);
    assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).expect("rx JSON");
    assert_eq!(j["status"], "nothing", "{j}");

    let dir = tempfile::tempdir().unwrap();
    let key = write_wrong_key(dir.path(), 1.10);
    let speech = s(&sample("speech-16k-mono-s16.wav"));
    let j = through_the_loopback_expect(&["--key", &s(&key)], &["--input", &speech], 6);
    assert_eq!(j["status"], "not-locked", "{j}");

    let (_, recipient) = keygen(dir.path(), "a");
    let (other, _) = keygen(dir.path(), "b");
    let msg = s(&sample("message.txt"));
    let j = through_the_loopback_expect(
        &["--identity", &s(&other)],
        &["--seal", &recipient, "--input", &msg],
        7,
    );
    assert_eq!(j["status"], "wrong-key", "{j}");
}

#[test]
fn list_devices_shows_the_default_devices() {
    require_loopback();
    for side in ["tx", "rx"] {
        let o = run(&[side, "--list-devices"]);
        assert!(o.status.success(), "{}", stderr(&o));
        let so = String::from_utf8_lossy(&o.stdout);
        assert!(so.contains("audio:") && so.contains("(default"), "{so}");
    }
}

#[test]
fn an_unknown_device_is_named_in_the_error() {
    require_loopback();
    let o = run(&[
        "rx",
        "--from",
        "audio:no-such-card",
        "--accept-timeout-s",
        "1",
    ]);
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(
        e.contains("no-such-card") && e.contains("--list-devices"),
        "{e}"
    );
}
