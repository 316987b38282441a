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
    assert!(out.status.success(), "rx failed: {rest}");
    serde_json::from_slice(&out.stdout).expect("rx JSON")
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
