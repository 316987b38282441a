//! Whole-program tests of what the receiver's scores are of: the file it
//! wrote (after its format's rounding, mono), said so in the report; an
//! output equal to the original sample for sample reported as such; a
//! stereo reference's downmix reported.

use std::path::Path;

use crate::common::*;

/// A WAV's samples as hound reads them, scaled to [-1, 1), mono mean.
fn read_wav(path: &Path) -> (hound::WavSpec, Vec<f64>) {
    let r = hound::WavReader::open(path).unwrap();
    let spec = r.spec();
    let scale = f64::from(1u32 << (spec.bits_per_sample - 1));
    let v: Vec<f64> = r
        .into_samples::<i32>()
        .map(|s| f64::from(s.unwrap()) / scale)
        .collect();
    let ch = usize::from(spec.channels);
    let mono = v
        .chunks(ch)
        .map(|f| f.iter().sum::<f64>() / ch as f64)
        .collect();
    (spec, mono)
}

fn snr(reference: &[f64], got: &[f64]) -> f64 {
    let s: f64 = reference.iter().map(|r| r * r).sum();
    let e: f64 = reference
        .iter()
        .zip(got)
        .map(|(r, g)| (r - g) * (r - g))
        .sum();
    10.0 * (s / e).log10()
}

/// Through a 16-bit transmission file the recovery is not exact: rx's
/// SNR is the one of the WAV it wrote (computed here from the file with
/// hound), not of the signal before the 16-bit rounding, which it
/// reports beside it.
#[test]
fn the_score_is_the_written_files() {
    let dir = tempfile::tempdir().unwrap();
    let t = dir.path().join("t.wav");
    let rec = dir.path().join("rec.wav");
    let speech = sample("speech-16k-mono-s16.wav");
    tx_to_file(&t, &["--input", &s(&speech)]);
    let j = rx_from_file(&t, &["--output", &s(&rec), "--reference", &s(&speech)]);
    let (spec, got) = read_wav(&rec);
    let (_, want) = read_wav(&speech);
    assert_eq!((spec.channels, spec.bits_per_sample), (1, 16));
    assert_eq!(got.len(), want.len());
    let file_snr = snr(&want, &got);
    let rx_snr = num(&j, "snr_db");
    assert!(
        (rx_snr - file_snr).abs() < 1e-9 * file_snr.abs(),
        "rx says {rx_snr} dB, the file it wrote scores {file_snr} dB"
    );
    let signal = num(&j, "signal_snr_db");
    assert_ne!(signal, rx_snr, "the 16-bit rounding changed nothing?");
    assert!(j["scored"].as_str().unwrap().contains("16-bit"), "{j}");
    assert_eq!(j["identical_to_reference"], false, "{j}");
    assert_eq!(j["downmixed"], false, "{j}");
}

/// Over an f32 wire the recovered speech rounds back to the original's
/// 16-bit codes: the output is the original, which rx says instead of an
/// infinite (or absurd) SNR.
#[test]
fn an_output_equal_to_the_original_is_reported_as_identical() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("rec.wav");
    let speech = sample("speech-16k-mono-s16.wav");
    let j = send(
        "tcp",
        &["--output", &s(&rec), "--reference", &s(&speech)],
        &["--input", &s(&speech)],
    );
    let (_, got) = read_wav(&rec);
    let (_, want) = read_wav(&speech);
    assert_eq!(
        got, want,
        "the output is not the original sample for sample"
    );
    assert_eq!(j["identical_to_reference"], true, "{j}");
    assert!(j["snr_db"].is_null() && j["seg_snr_db"].is_null(), "{j}");
    // the signal before rounding is not exact, and says how close it was
    assert!(num(&j, "signal_snr_db") > 100.0, "{j}");
    let notes = j["notes"].to_string();
    assert!(
        notes.contains("equals the reference sample for sample"),
        "{notes}"
    );
    // and the human report says so in words
    let t = dir.path().join("t.wav");
    tx_to_file(&t, &["--input", &s(&speech), "--format", "f32"]);
    let from = format!("file:{}", s(&t));
    let o = run(&["rx", "--from", &from, "--reference", &s(&speech)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("identical to the reference, sample for sample"),
        "{text}"
    );
    assert!(!text.contains("inf dB"), "{text}");
}

/// The transmitter sends one channel: a stereo message is downmixed, and
/// the receiver says its reference was scored through its downmix.
#[test]
fn a_stereo_reference_is_scored_through_its_downmix_and_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let stereo = dir.path().join("speech-16k-stereo-s16.wav");
    let speech = sample("speech-16k-mono-s16.wav");
    let r = hound::WavReader::open(&speech).unwrap();
    let mut spec = r.spec();
    spec.channels = 2;
    let mut w = hound::WavWriter::create(&stereo, spec).unwrap();
    for x in r.into_samples::<i16>() {
        let x = x.unwrap();
        // the right channel half the left: the downmix is 0.75 x
        w.write_sample(x).unwrap();
        w.write_sample(x / 2).unwrap();
    }
    w.finalize().unwrap();
    let t = dir.path().join("t.wav");
    let to = format!("file:{}", s(&t));
    let o = run(&["tx", "--input", &s(&stereo), "--to", &to]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("downmixed 2 channels to mono"),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    let j = rx_from_file(&t, &["--reference", &s(&stereo)]);
    assert_eq!(j["reference_channels"], 2, "{j}");
    assert_eq!(j["downmixed"], true, "{j}");
    assert!(j["notes"].to_string().contains("downmix"), "{j}");
    assert!(num(&j, "snr_db") > 40.0, "{j}");
}

/// `demo --carrier-hz F` runs every transmission at that carrier, and
/// its table says "identical" for an output equal to the original.
#[test]
fn the_demo_takes_a_carrier_and_shows_identical_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let o = run(&[
        "demo",
        "--carrier-hz",
        "500",
        "--out",
        &s(&dir.path().join("demo")),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("chaos peak at 500 Hz"), "{out}");
    assert!(
        out.contains("-> 500 Hz)"),
        "the transmitter's own line: {out}"
    );
    let row = out
        .lines()
        .find(|l| l.starts_with("speech, TCP loopback, f32 wire"))
        .unwrap_or_else(|| panic!("{out}"));
    assert!(row.contains("identical"), "{row}");
    assert!(!row.contains("inf"), "{row}");
    let bad = run(&["demo", "--carrier-hz=-5", "--out", &s(dir.path())]);
    assert!(!bad.status.success());
    assert!(
        stderr(&bad).contains("--carrier-hz = -5"),
        "{}",
        stderr(&bad)
    );
}

/// A wrong key's residue at -80 dB, once the gain is undone, is far beyond
/// full scale: the 16-bit output clips it, the score counts it clipped,
/// and rx says so although nothing is written.
#[test]
fn clipping_in_an_output_not_written_is_noted_and_scored() {
    let dir = tempfile::tempdir().unwrap();
    let k = dir.path().join("wrong-key.toml");
    let wrong = chaomask_core::Key {
        params: chaomask_core::Params::DEFAULT.perturbed("c", 0.01).unwrap(),
        initial: None,
        carrier_nu: None,
    };
    std::fs::write(&k, wrong.to_toml_string()).unwrap();
    let speech = sample("speech-16k-mono-s16.wav");
    let j = send_expect(
        "tcp",
        &["--key", &s(&k), "--reference", &s(&speech)],
        &[
            "--input",
            &s(&speech),
            "--level-db",
            "-80",
            "--format",
            "f64",
        ],
        6,
    );
    let notes = j["notes"].to_string();
    assert!(notes.contains("would be clipped"), "{notes}");
    // clipping a residue far beyond the speech brings the output nearer it
    assert!(num(&j, "snr_db") > num(&j, "signal_snr_db"), "{j}");
}
