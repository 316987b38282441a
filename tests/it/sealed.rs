//! Whole-program tests of sealed transmissions (issue 13): a file sealed
//! with age to a `chaomask keygen` recipient, carried as a digital payload
//! under the chaos, arrives byte for byte over every wire; and every way
//! it can go wrong is refused with nothing written.

use std::path::Path;
use std::process::Command;

use crate::common::*;

/// Seeded pseudo-random bytes (splitmix64).
fn random_bytes(len: usize, seed: u64) -> Vec<u8> {
    let mut x = seed;
    let mut v = Vec::with_capacity(len + 8);
    while v.len() < len {
        x = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = x;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        v.extend_from_slice(&(z ^ (z >> 31)).to_le_bytes());
    }
    v.truncate(len);
    v
}

fn args(v: &[String]) -> Vec<&str> {
    v.iter().map(String::as_str).collect()
}

/// rx's flags to open a sealed payload with `id`, write `out` and
/// compare it with `reference`.
fn open_args(id: &Path, out: &Path, reference: &Path) -> Vec<String> {
    [
        "--identity",
        &s(id),
        "--output",
        &s(out),
        "--reference",
        &s(reference),
    ]
    .map(String::from)
    .to_vec()
}

fn same_bytes(a: &Path, b: &Path) -> bool {
    std::fs::read(a).unwrap() == std::fs::read(b).unwrap()
}

fn payload(json: &serde_json::Value) -> &serde_json::Value {
    &json["payload"]
}

/// The rx report's payload says decoded whole and authenticated.
fn assert_opened(json: &serde_json::Value) {
    let p = payload(json);
    assert_eq!(p["verdict"], "ok", "{json}");
    assert_eq!(p["authenticated"], true, "{json}");
    assert_eq!(json["identical_to_reference"], true, "{json}");
    assert_eq!(json["bit_errors"], 0, "{json}");
}

/// Every sample in `samples/` (the three WAVs and the text), sealed, over
/// TCP, UDP and both transmission files.
#[test]
fn the_sealed_samples_arrive_byte_identical_over_tcp_udp_and_both_files() {
    let dir = tempfile::tempdir().unwrap();
    let (id, rcpt) = keygen(dir.path(), "k");
    for name in [
        "speech-16k-mono-s16.wav",
        "speech-long-16k-mono-s16.wav",
        "tone-chord-16k-mono-s16.wav",
        "message.txt",
    ] {
        let input = sample(name);
        for scheme in ["tcp", "udp"] {
            let out = dir.path().join(format!("{scheme}-{name}"));
            let json = send(
                scheme,
                &args(&open_args(&id, &out, &input)),
                // UDP at its default pace (20x real time): without loss.
                &["--input", &s(&input), "--seal", &rcpt],
            );
            assert_opened(&json);
            assert!(same_bytes(&input, &out), "{name} {scheme}: output differs");
            // The issue's rate target on the f32 wire: at least 12 bits a sample.
            let bps = payload(&json)["bits_per_sample"].as_f64().unwrap();
            assert!(
                bps >= 12.0,
                "{name} {scheme}: {bps} bits per sample: {json}"
            );
            assert_eq!(payload(&json)["symbols_corrected"], 0, "{json}");
        }
        for (format, min_rate) in [("pcm16", 5.0), ("f32", 12.0)] {
            let t = dir.path().join(format!("t-{format}.wav"));
            tx_to_file(
                &t,
                &["--input", &s(&input), "--seal", &rcpt, "--format", format],
            );
            let out = dir.path().join(format!("{format}-{name}"));
            let json = rx_from_file(&t, &args(&open_args(&id, &out, &input)));
            assert_opened(&json);
            assert!(same_bytes(&input, &out), "{name} {format}: output differs");
            let bps = payload(&json)["bits_per_sample"].as_f64().unwrap();
            assert!(
                bps >= min_rate,
                "{name} {format}: {bps} bits per sample: {json}"
            );
            std::fs::remove_file(&t).unwrap();
        }
    }
}

#[test]
fn ten_megabytes_of_random_bytes_arrive_byte_identical_over_every_wire() {
    let dir = tempfile::tempdir().unwrap();
    let (id, rcpt) = keygen(dir.path(), "k");
    let input = dir.path().join("random.bin");
    let seed = 20261217;
    std::fs::write(&input, random_bytes(10_000_000, seed)).unwrap();
    eprintln!("10 MB of random bytes, splitmix64 seed {seed}");
    // UDP at its default pace (20x real time, 18 s here): without loss.
    for scheme in ["tcp", "udp"] {
        let out = dir.path().join(format!("{scheme}.bin"));
        let json = send(
            scheme,
            &["--identity", &s(&id), "--output", &s(&out)],
            &["--input", &s(&input), "--seal", &rcpt],
        );
        assert_eq!(payload(&json)["verdict"], "ok", "{scheme}: {json}");
        assert!(same_bytes(&input, &out), "{scheme}: output differs");
        std::fs::remove_file(&out).unwrap();
    }
    for format in ["pcm16", "f32"] {
        let t = dir.path().join(format!("t-{format}.wav"));
        tx_to_file(
            &t,
            &["--input", &s(&input), "--seal", &rcpt, "--format", format],
        );
        let out = dir.path().join(format!("{format}.bin"));
        let json = rx_from_file(&t, &["--identity", &s(&id), "--output", &s(&out)]);
        assert_eq!(payload(&json)["verdict"], "ok", "{format}: {json}");
        assert!(same_bytes(&input, &out), "{format} file: output differs");
        std::fs::remove_file(&t).unwrap();
        std::fs::remove_file(&out).unwrap();
    }
}

#[test]
fn a_passphrase_sealed_file_and_a_text_arrive_whole() {
    let dir = tempfile::tempdir().unwrap();
    let pass = dir.path().join("pass.txt");
    std::fs::write(&pass, "correct horse battery staple\n").unwrap();
    let input = sample("tone-chord-16k-mono-s16.wav");
    let t = dir.path().join("t.wav");
    tx_to_file(
        &t,
        &["--input", &s(&input), "--seal-passphrase-file", &s(&pass)],
    );
    let out = dir.path().join("out.wav");
    let json = rx_from_file(
        &t,
        &[
            "--passphrase-file",
            &s(&pass),
            "--output",
            &s(&out),
            "--reference",
            &s(&input),
        ],
    );
    assert_opened(&json);
    // Another passphrase: exit 7, nothing written.
    let wrong = dir.path().join("wrong.txt");
    std::fs::write(&wrong, "incorrect horse\n").unwrap();
    let out2 = dir.path().join("out2.wav");
    let json = rx_from_file_expect(
        &t,
        &["--passphrase-file", &s(&wrong), "--output", &s(&out2)],
        7,
    );
    assert_eq!(json["status"], "wrong-key", "{json}");
    assert!(!out2.exists());
    // A text goes as a payload too (no 64 samples a bit any more), unsealed.
    let text = sample("message.txt");
    let t = dir.path().join("text.wav");
    tx_to_file(&t, &["--text-file", &s(&text)]);
    let out = dir.path().join("text.txt");
    let json = rx_from_file(&t, &["--output", &s(&out), "--reference", &s(&text)]);
    assert_eq!(json["kind"], "payload-text", "{json}");
    assert_eq!(json["bit_errors"], 0, "{json}");
    assert!(same_bytes(&text, &out));
    let bps = payload(&json)["bits_per_sample"].as_f64().unwrap();
    assert!(bps > 1.0, "a text payload at {bps} bits a sample: {json}");
}

/// Nothing but the report: no output, no ciphertext, no temporaries.
fn assert_nothing_written(dir: &Path, names: &[&str]) {
    for n in names {
        assert!(!dir.join(n).exists(), "{n} was written");
    }
    let parts: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".part"))
        .collect();
    assert!(parts.is_empty(), "temporaries left: {parts:?}");
}

/// The byte offset of a WAV's `data` chunk's samples.
fn data_offset(bytes: &[u8]) -> usize {
    let mut at = 12;
    while at + 8 <= bytes.len() {
        let size = u32::from_le_bytes(bytes[at + 4..at + 8].try_into().unwrap()) as usize;
        if &bytes[at..at + 4] == b"data" {
            return at + 8;
        }
        at += 8 + size + (size & 1);
    }
    panic!("no data chunk");
}

#[test]
fn a_wrong_identity_damage_beyond_repair_and_truncation_are_refused_with_nothing_written() {
    let dir = tempfile::tempdir().unwrap();
    let (id, rcpt) = keygen(dir.path(), "k");
    let (other, _) = keygen(dir.path(), "other");
    let input = sample("speech-16k-mono-s16.wav");
    let t = dir.path().join("t.wav");
    tx_to_file(&t, &["--input", &s(&input), "--seal", &rcpt]);
    let out = dir.path().join("out.wav");
    let ct = dir.path().join("ct.age");
    let opts = |idf: &Path| {
        vec![
            "--identity".to_string(),
            s(idf),
            "--output".into(),
            s(&out),
            "--keep-ciphertext".into(),
            s(&ct),
        ]
    };

    // Wrong identity: exit 7, a clear message, nothing written.
    let v = opts(&other);
    let json = rx_from_file_expect(&t, &args(&v), 7);
    assert_eq!(payload(&json)["verdict"], "wrong-key", "{json}");
    assert!(
        json["notes"].to_string().contains("wrong identity"),
        "{json}"
    );
    assert_nothing_written(dir.path(), &["out.wav", "ct.age"]);

    // One byte of the transmission altered: within the code's reach, so
    // repaired, counted, and the file still arrives whole.
    let good = std::fs::read(&t).unwrap();
    let data = data_offset(&good);
    let mut one = good.clone();
    one[data + 4 * 20_000 + 3] ^= 0x40;
    let t1 = dir.path().join("one.wav");
    std::fs::write(&t1, &one).unwrap();
    let v = opts(&id);
    let json = rx_from_file(&t1, &args(&v));
    assert_eq!(payload(&json)["verdict"], "ok", "{json}");
    assert!(
        payload(&json)["bytes_corrected"].as_u64().unwrap() >= 1,
        "{json}"
    );
    assert!(same_bytes(&input, &out));
    std::fs::remove_file(&out).unwrap();
    std::fs::remove_file(&ct).unwrap();

    // A run of samples beyond what the interleaved code repairs:
    // "authentication failed", exit 5, nothing written.
    let mut burst = good.clone();
    let from = data + 4 * 30_000;
    for (i, b) in burst[from..from + 4 * 40_000].iter_mut().enumerate() {
        *b ^= (i as u8).wrapping_mul(37) | 1;
    }
    let tb = dir.path().join("burst.wav");
    std::fs::write(&tb, &burst).unwrap();
    let json = rx_from_file_expect(&tb, &args(&v), 5);
    assert_eq!(json["status"], "integrity", "{json}");
    assert!(
        json["notes"].to_string().contains("authentication failed"),
        "{json}"
    );
    assert_nothing_written(dir.path(), &["out.wav", "ct.age"]);

    // The transmission cut short: refused, nothing written.
    let tt = dir.path().join("cut.wav");
    std::fs::write(&tt, &good[..good.len() * 2 / 3]).unwrap();
    let from = format!("file:{}", s(&tt));
    let mut a = vec!["rx", "--from", &from, "--json"];
    a.extend(args(&v));
    let o = run(&a);
    assert_ne!(o.status.code(), Some(0), "a cut transmission was accepted");
    assert_nothing_written(dir.path(), &["out.wav", "ct.age"]);
}

#[test]
fn an_altered_or_cut_age_file_sent_as_is_fails_authentication() {
    // The chaos layer and the code carry whatever they are given: an age
    // file altered before it was sent (here by one bit) decodes perfectly,
    // and age's authentication is what refuses it.
    let dir = tempfile::tempdir().unwrap();
    let (id, rcpt) = keygen(dir.path(), "k");
    let input = sample("tone-chord-16k-mono-s16.wav");
    let t = dir.path().join("t.wav");
    tx_to_file(&t, &["--input", &s(&input), "--seal", &rcpt]);
    let ct = dir.path().join("ct.age");
    rx_from_file(&t, &["--identity", &s(&id), "--keep-ciphertext", &s(&ct)]);
    let sealed = std::fs::read(&ct).unwrap();
    let mut flipped = sealed.clone();
    let at = sealed.len() - 1000;
    flipped[at] ^= 1;
    let cut = sealed[..sealed.len() - 5000].to_vec();
    for (name, bytes) in [("flipped", flipped), ("cut", cut)] {
        let f = dir.path().join(format!("{name}.age"));
        std::fs::write(&f, bytes).unwrap();
        let tn = dir.path().join(format!("{name}.wav"));
        tx_to_file(&tn, &["--input", &s(&f), "--sealed-input"]);
        let out = dir.path().join(format!("{name}-out.wav"));
        let json = rx_from_file_expect(&tn, &["--identity", &s(&id), "--output", &s(&out)], 5);
        assert_eq!(
            payload(&json)["verdict"],
            "authentication-failed",
            "{name}: {json}"
        );
        assert!(
            json["notes"].to_string().contains("authentication failed"),
            "{name}: {json}"
        );
        assert!(!out.exists(), "{name}: plaintext written");
        assert_nothing_written(dir.path(), &[]);
    }
}

/// The reference `age` command opens what `--keep-ciphertext` kept (the
/// check runs in CI, where CHAOMASK_REQUIRE_AGE=1).
#[test]
fn the_kept_ciphertext_opens_with_the_reference_age_command() {
    let found = Command::new("age")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    if !found {
        assert_ne!(
            std::env::var("CHAOMASK_REQUIRE_AGE").as_deref(),
            Ok("1"),
            "CHAOMASK_REQUIRE_AGE=1 but `age` is not on PATH (apt-get install age)"
        );
        eprintln!(
            "\n*** SKIPPED: `age` is not on PATH: the interoperability test did not run ***\n"
        );
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let (id, rcpt) = keygen(dir.path(), "k");
    let input = sample("speech-16k-mono-s16.wav");
    let ct = dir.path().join("ct.age");
    let json = send(
        "tcp",
        &["--identity", &s(&id), "--keep-ciphertext", &s(&ct)],
        &["--input", &s(&input), "--seal", &rcpt],
    );
    assert_eq!(payload(&json)["ciphertext"], s(&ct), "{json}");
    let plain = dir.path().join("plain.wav");
    let o = output(
        Command::new("age").args(["-d", "-i", &s(&id), "-o", &s(&plain), &s(&ct)]),
        std::time::Duration::from_secs(60),
    );
    assert!(o.status.success(), "age -d: {}", stderr(&o));
    assert!(same_bytes(&input, &plain));
    // And the other way: a file sealed by the reference command, sent as
    // it is, opens at the receiver.
    let by_age = dir.path().join("by-age.age");
    let o = output(
        Command::new("age").args(["-r", &rcpt, "-o", &s(&by_age), &s(&input)]),
        std::time::Duration::from_secs(60),
    );
    assert!(o.status.success(), "age -r: {}", stderr(&o));
    let t = dir.path().join("t.wav");
    tx_to_file(&t, &["--input", &s(&by_age), "--sealed-input"]);
    let out = dir.path().join("out.wav");
    let json = rx_from_file(&t, &args(&open_args(&id, &out, &input)));
    assert_opened(&json);
}

/// The issue's rate targets with zero residual errors over 20 seeds on
/// each wire: at least 12 bits a sample on the f32 file, 5 on the 16-bit
/// file (a short random file, unsealed, so the seeds are the link's; the
/// transmitter's `--seed` moves the master's start, the receiver's its
/// slave's).
#[test]
fn twenty_seeds_each_have_zero_residual_errors_at_the_rate_targets() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("r.bin");
    std::fs::write(&input, random_bytes(30_000, 7)).unwrap();
    for (format, min_rate) in [("f32", 12.0), ("pcm16", 5.0)] {
        let mut worst = 0u64;
        for seed in 1..=20u32 {
            let t = dir.path().join(format!("{format}-{seed}.wav"));
            let tx_seed = seed.to_string();
            let rx_seed = (1000 + seed).to_string();
            tx_to_file(
                &t,
                &[
                    "--input",
                    &s(&input),
                    "--as-bytes",
                    "--format",
                    format,
                    "--seed",
                    &tx_seed,
                ],
            );
            let json = rx_from_file(&t, &["--reference", &s(&input), "--seed", &rx_seed]);
            let p = payload(&json);
            assert_eq!(p["verdict"], "ok", "{format} seed {seed}: {json}");
            assert_eq!(json["bit_errors"], 0, "{format} seed {seed}: {json}");
            let bps = p["bits_per_sample"].as_f64().unwrap();
            assert!(bps >= min_rate, "{format} seed {seed}: {bps}: {json}");
            worst = worst.max(p["worst_codeword"].as_u64().unwrap());
            std::fs::remove_file(&t).unwrap();
        }
        eprintln!(
            "{format}: 20 seeds, zero residual errors; most bytes repaired in one codeword {worst} (of 16)"
        );
    }
}

/// A wrong chaos key on an unsealed payload: its receiver diverges or
/// runs sign-flipped, and its decisions (all zeros, or a constant
/// pattern) are valid RS codewords; the SHA-256 that closes every payload
/// is what refuses them. Not locked (exit 6), nothing written.
#[test]
fn a_wrong_key_on_an_unsealed_payload_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let input = sample("speech-16k-mono-s16.wav");
    let t = dir.path().join("t.wav");
    tx_to_file(&t, &["--input", &s(&input), "--as-bytes"]);
    let out = dir.path().join("out.bin");
    let json = rx_from_file_expect(&t, &["--preset", "linz-sprott", "--output", &s(&out)], 6);
    let p = payload(&json);
    assert!(
        p["verdict"] == "digest-mismatch" || p["verdict"] == "unrepairable",
        "{json}"
    );
    assert_nothing_written(dir.path(), &["out.bin"]);
}

/// `--sealed-input` refuses what is not a binary age v1 file before it
/// sends anything, and the named file is in the one-line error.
#[test]
fn sealed_input_refuses_what_is_not_an_age_file() {
    let dir = tempfile::tempdir().unwrap();
    let cases: [(&str, &[u8]); 4] = [
        ("empty", b""),
        ("no-newline", b"age-encryption.org/v1"),
        ("armored", b"-----BEGIN AGE ENCRYPTED FILE-----\nYWdl\n"),
        ("other-version", b"age-encryption.org/v2\n-> X25519 abc\n"),
    ];
    for (name, bytes) in cases {
        let input = dir.path().join(name);
        std::fs::write(&input, bytes).unwrap();
        let t = dir.path().join(format!("{name}.wav"));
        let to = format!("file:{}", s(&t));
        let o = run(&["tx", "--to", &to, "--input", &s(&input), "--sealed-input"]);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "{name}: {e}");
        assert!(
            e.contains("is not an age file") && e.contains(&s(&input)),
            "{name}: {e}"
        );
        assert_eq!(e.trim().lines().count(), 1, "{name}: {e}");
        assert!(!t.exists(), "{name}: a transmission file was written");
    }
}
