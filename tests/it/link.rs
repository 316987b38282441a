//! Whole-program tests of the product's main job: tx and rx as two real
//! processes over TCP, UDP and the transmission file, with speech and
//! text, asserting the recovery metrics.

use crate::common::*;

#[test]
fn speech_over_tcp_f32_recovers_above_100_db_with_exact_length() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("rec.wav");
    let speech = sample("speech-16k-mono-s16.wav");
    let j = send(
        "tcp",
        &["--output", &s(&out), "--reference", &s(&speech)],
        &["--input", &s(&speech)],
    );
    let snr = num(&j, "signal_snr_db");
    assert!(snr >= 100.0, "SNR {snr} dB");
    assert!(num(&j, "correlation") > 0.999_999);
    assert_eq!(j["crc_ok"], serde_json::Value::Bool(true));
    assert_eq!(num(&j, "frames_lost"), 0.0);
    let st = num(&j, "sync_time_s");
    assert!(
        st > 0.0 && st < num(&j, "lead_in") / 16000.0,
        "sync time {st}"
    );
    // Same length, rate and depth as the original.
    let a = hound::WavReader::open(&speech).unwrap();
    let b = hound::WavReader::open(&out).unwrap();
    assert_eq!(a.spec(), b.spec());
    assert_eq!(a.duration(), b.duration());
}

#[test]
fn sixteen_bit_transmission_file_recovers_above_50_db() {
    let dir = tempfile::tempdir().unwrap();
    let tx_file = dir.path().join("transmission.wav");
    let speech = sample("speech-16k-mono-s16.wav");
    tx_to_file(&tx_file, &["--input", &s(&speech)]);
    // The transmission is an ordinary stereo 16-bit WAV.
    let w = hound::WavReader::open(&tx_file).unwrap();
    assert_eq!(w.spec().channels, 2);
    assert_eq!(w.spec().bits_per_sample, 16);
    let j = rx_from_file(&tx_file, &["--reference", &s(&speech)]);
    let snr = num(&j, "snr_db");
    assert!(snr >= 50.0, "SNR {snr} dB");
    // Refuses to overwrite the transmission without --force.
    let again = run(&[
        "tx",
        "--input",
        &s(&speech),
        "--to",
        &format!("file:{}", s(&tx_file)),
        "--quiet",
    ]);
    assert!(!again.status.success());
}

#[test]
fn f32_transmission_file_recovers_like_the_network() {
    let dir = tempfile::tempdir().unwrap();
    let tx_file = dir.path().join("t32.wav");
    let speech = sample("tone-chord-16k-mono-s16.wav");
    tx_to_file(&tx_file, &["--input", &s(&speech), "--format", "f32"]);
    let j = rx_from_file(&tx_file, &["--reference", &s(&speech)]);
    assert!(num(&j, "signal_snr_db") >= 100.0, "{j}");
}

#[test]
fn text_over_tcp_has_no_bit_errors() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("rec.txt");
    let text = sample("message.txt");
    let j = send(
        "tcp",
        &["--output", &s(&out), "--reference", &s(&text)],
        &["--text-file", &s(&text)],
    );
    assert_eq!(num(&j, "bit_errors"), 0.0);
    assert!(num(&j, "bits") > 8.0 * 3000.0, "{j}");
    assert_eq!(j["text_crc_ok"], serde_json::Value::Bool(true));
    assert_eq!(std::fs::read(&out).unwrap(), std::fs::read(&text).unwrap());
}

#[test]
fn a_wrong_key_does_much_worse_than_the_right_one() {
    let dir = tempfile::tempdir().unwrap();
    let key = write_wrong_key(dir.path(), 1.01);
    let speech = sample("speech-16k-mono-s16.wav");
    // Exit 6: never locked (wrong key?), and the output is not written.
    let out = dir.path().join("rec.wav");
    let j = send_expect(
        "tcp",
        &[
            "--key",
            &s(&key),
            "--reference",
            &s(&speech),
            "--output",
            &s(&out),
        ],
        &["--input", &s(&speech)],
        6,
    );
    assert_eq!(j["status"], "not-locked", "{j}");
    assert!(!out.exists() && j["output"].is_null(), "{j}");
    let wrong = num(&j, "snr_db");
    // Measured here: 35.1 dB, against 118.0 dB with the right key: at the
    // default -30 dB masking a 1 % key error still recovers the speech.
    assert!(wrong < 50.0, "wrong key still gives {wrong} dB");
}

#[test]
fn at_minus_80_db_on_an_f64_wire_a_one_percent_wrong_key_does_not_recover() {
    // The mismatch error is fixed by the key error (about -65 dB of x1's
    // fluctuation at c + 1 %), so a message 80 dB under it is buried, while
    // the right key's floor on an f64 wire is rounding (~-330 dB of x1).
    let dir = tempfile::tempdir().unwrap();
    let key = write_wrong_key(dir.path(), 1.01);
    let speech = sample("speech-16k-mono-s16.wav");
    let tx = [
        "--input",
        &s(&speech),
        "--level-db",
        "-80",
        "--format",
        "f64",
    ];
    let right = send("tcp", &["--reference", &s(&speech)], &tx);
    let wrong = send_expect(
        "tcp",
        &["--key", &s(&key), "--reference", &s(&speech)],
        &tx,
        6,
    );
    // Measured here: 245.0 dB against -14.9 dB (correlation 0.18).
    let (r, w) = (num(&right, "signal_snr_db"), num(&wrong, "signal_snr_db"));
    assert!(r >= 100.0, "right key {r} dB");
    assert!(w < 0.0, "a 1 % wrong key still gives {w} dB");
    // and in the 16-bit output: the original back, against noise
    assert_eq!(right["identical_to_reference"], true, "{right}");
    assert!(num(&wrong, "snr_db") < 0.0, "{wrong}");
    let c = num(&wrong, "correlation");
    assert!(c.abs() < 0.3, "correlation {c} with a wrong key");
    // and the wrong receiver never counts as locked
    assert!(wrong["sync_time_s"].is_null(), "{wrong}");
}

#[test]
fn udp_with_packet_loss_finishes_reports_loss_and_relocks() {
    let speech = sample("speech-16k-mono-s16.wav");
    // Exit 4: incomplete. The output is kept only under a name that says
    // so.
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("rec.wav");
    let j = send_expect(
        "udp",
        &[
            "--reference",
            &s(&speech),
            "--output",
            &s(&out),
            "--keep-failed",
        ],
        &[
            "--input",
            &s(&speech),
            "--impair",
            "loss:5%;reorder:2%;duplicate:2%",
            "--frame-pairs",
            "1024",
        ],
        4,
    );
    assert_eq!(j["status"], "incomplete", "{j}");
    assert!(!out.exists(), "{j}");
    assert!(dir.path().join("rec.failed.wav").exists(), "{j}");
    assert!(num(&j, "frames_lost") > 0.0, "{j}");
    assert!(num(&j, "samples_lost") >= 1024.0);
    assert!(
        num(&j, "duplicates") > 0.0 || num(&j, "reordered") > 0.0,
        "{j}"
    );
    // Everything that arrived is recovered: the segmental SNR over the
    // received speech stays high although lost stretches are silence.
    assert!(num(&j, "seg_snr_db") > 80.0, "{j}");
}

#[test]
fn nobody_listening_is_a_clear_error() {
    // Bind then drop to get a port nobody listens on.
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let o = run(&[
        "tx",
        "--text",
        "hi",
        "--to",
        &format!("tcp://127.0.0.1:{port}"),
    ]);
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(e.contains(&port.to_string()), "{e}");
    assert_eq!(e.trim().lines().count(), 1, "{e}");
}

#[test]
fn bad_message_files_fail_cleanly_and_leave_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let notwav = dir.path().join("not.wav");
    std::fs::write(&notwav, b"this is not a wav file at all").unwrap();
    let empty = dir.path().join("empty.wav");
    std::fs::write(&empty, b"").unwrap();
    let trunc = dir.path().join("trunc.wav");
    let full = std::fs::read(sample("tone-chord-16k-mono-s16.wav")).unwrap();
    std::fs::write(&trunc, &full[..5000]).unwrap();
    for bad in [&notwav, &empty, &trunc] {
        let out = dir.path().join("t.wav");
        let o = run(&[
            "tx",
            "--input",
            &s(bad),
            "--to",
            &format!("file:{}", s(&out)),
        ]);
        assert!(!o.status.success(), "{}", s(bad));
        assert!(stderr(&o).contains(&s(bad)), "{}", stderr(&o));
        assert!(!out.exists(), "half-written output left for {}", s(bad));
    }
    // Only temp-free: no stray files in the folder.
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names.len(), 3, "{names:?}");
}

#[test]
fn existing_output_is_not_overwritten_without_force() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("keep.wav");
    std::fs::write(&out, b"precious").unwrap();
    let o = run(&["rx", "--from", "tcp://127.0.0.1:0", "--output", &s(&out)]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("--force"), "{}", stderr(&o));
    assert_eq!(std::fs::read(&out).unwrap(), b"precious");
}

#[test]
fn rx_binds_loopback_unless_told_otherwise() {
    let o = run(&["rx", "--from", "tcp://0.0.0.0:0"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("loopback"), "{}", stderr(&o));
}

/// Feed `bytes` to a TCP receiver; its exit code and stderr.
fn raw_client(bytes: &[u8]) -> (Option<i32>, String) {
    use std::io::Write;
    let rx = start_rx("tcp", &["--read-timeout-s", "5"]);
    let addr = rx.addr.trim_start_matches("tcp://").to_string();
    {
        let mut c = std::net::TcpStream::connect(&addr).unwrap();
        c.write_all(bytes).unwrap();
    }
    let (code, _, err) = rx.finish();
    (code, err)
}

#[test]
fn rx_facing_garbage_wrong_version_or_a_cut_stream_errors_without_panic() {
    // Malformed input: exit 5 (integrity), one line, no panic.
    let (code, err) = raw_client(b"GET / HTTP/1.1\r\nHost: x\r\n\r\n");
    assert_eq!(code, Some(5), "{err}");
    assert!(err.contains("error") && !err.contains("panicked"), "{err}");
    let (code, err) = raw_client(b"CMSK\x07\x01\x10\x00\x00\x00");
    assert_eq!(code, Some(5), "{err}");
    assert!(err.contains('7') && err.contains("version"), "{err}");
    let (code, err) = raw_client(b"CMSK\x04\x02\xff\xff\xff\x7f");
    assert_eq!(code, Some(5), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    // A valid header, then the connection closes mid-stream: exit 4
    // (incomplete), as for a UDP stream that loses its end.
    let mut buf = bytes::BytesMut::new();
    chaomask_channel::Frame::Header(audio_header(1000, 0.01)).encode(&mut buf);
    let (code, err) = raw_client(&buf);
    assert_eq!(code, Some(4), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn receiver_post_filter_gains_on_a_noisy_masked_channel() {
    let dir = tempfile::tempdir().unwrap();
    let t = dir.path().join("noisy.wav");
    let speech = sample("speech-16k-mono-s16.wav");
    tx_to_file(
        &t,
        &[
            "--input",
            &s(&speech),
            "--format",
            "f32",
            "--impair",
            "awgn:masked=35dB",
        ],
    );
    let snr = |extra: &[&str]| {
        let r = s(&speech);
        let mut a = vec!["--reference", &r];
        a.extend_from_slice(extra);
        num(&rx_from_file(&t, &a), "snr_db")
    };
    let (plain, filtered) = (snr(&[]), snr(&["--postfilter"]));
    // 35 dB channel SNR at -30 dB masking: about 5 dB; the 100-4000 Hz
    // post-filter removes half the white noise band.
    assert!((plain - 5.0).abs() < 1.5, "plain {plain}");
    assert!(filtered > plain + 1.5, "post-filter {filtered} vs {plain}");
}

#[test]
fn text_over_udp_and_over_a_transmission_file_has_no_bit_errors() {
    let text = sample("message.txt");
    // 115 s of symbols at 100x real time (the default 20x would take 6 s);
    // the receiver's 4 MiB socket buffer absorbs the bursts, and the test
    // still demands that no frame is lost.
    let j = send(
        "udp",
        &["--reference", &s(&text)],
        &["--text-file", &s(&text), "--pace", "100"],
    );
    assert_eq!(num(&j, "bit_errors"), 0.0, "{j}");
    assert_eq!(num(&j, "frames_lost"), 0.0, "{j}");
    let dir = tempfile::tempdir().unwrap();
    let t = dir.path().join("text.wav");
    tx_to_file(&t, &["--text-file", &s(&text)]);
    let j = rx_from_file(&t, &["--reference", &s(&text)]);
    assert_eq!(num(&j, "bit_errors"), 0.0, "{j}");
    assert_eq!(j["text_crc_ok"], serde_json::Value::Bool(true));
}

#[test]
fn linz_sprott_text_over_a_transmission_file_has_no_bit_errors() {
    // Its x1 >= 0 mode's error map expands under every gain, so the lock
    // rests on the switching; the plan measures it from starts in the
    // key's own basin (link::lock_starts).
    let text = sample("message.txt");
    let dir = tempfile::tempdir().unwrap();
    let t = dir.path().join("ls.wav");
    let key = ["--preset", "linz-sprott"];
    tx_to_file(&t, &[&key[..], &["--text-file", &s(&text)]].concat());
    let j = rx_from_file(&t, &[&key[..], &["--reference", &s(&text)]].concat());
    assert_eq!(j["locked_at_message"], serde_json::Value::Bool(true), "{j}");
    assert_eq!(num(&j, "bit_errors"), 0.0, "{j}");
    assert!(num(&j, "bits") > 8.0 * 3000.0, "{j}");
    assert_eq!(j["text_crc_ok"], serde_json::Value::Bool(true), "{j}");
    let lead = num(&j, "lead_in");
    assert!(lead > 0.0 && lead < 400.0, "{j}");
    assert!(num(&j, "sync_time_s") < lead / 16000.0, "{j}");
}

#[test]
fn a_different_simulation_rate_resamples_both_ways() {
    // 16 kHz speech simulated at 48 kHz: the receiver writes 16 kHz again,
    // same length. The FFT resampler's round trip limits this speech to
    // about 49 dB (its energy near 8 kHz falls in the transition band).
    let dir = tempfile::tempdir().unwrap();
    let t = dir.path().join("t48.wav");
    let out = dir.path().join("r16.wav");
    let speech = sample("speech-16k-mono-s16.wav");
    tx_to_file(
        &t,
        &[
            "--input",
            &s(&speech),
            "--format",
            "f32",
            "--rate",
            "48000",
            "--carrier-hz",
            "3000",
        ],
    );
    let j = rx_from_file(&t, &["--reference", &s(&speech), "--output", &s(&out)]);
    assert_eq!(num(&j, "sample_rate"), 48000.0);
    assert!(num(&j, "snr_db") > 45.0, "{j}");
    let a = hound::WavReader::open(&speech).unwrap();
    let b = hound::WavReader::open(&out).unwrap();
    assert_eq!(a.spec(), b.spec());
    assert_eq!(a.duration(), b.duration());
}

/// The header carries the coupling the lead-in was sized for: rx uses it
/// by default, and a receiver that chooses another is told, naming both.
#[test]
fn the_receiver_follows_the_headers_design_and_names_a_mismatch() {
    let dir = tempfile::tempdir().unwrap();
    let t = dir.path().join("t.wav");
    let speech = sample("speech-16k-mono-s16.wav");
    tx_to_file(&t, &["--input", &s(&speech), "--format", "f32"]);
    let from = format!("file:{}", s(&t));
    let rx = |extra: &[&str]| {
        let mut a = vec![
            "rx",
            "--from",
            &from,
            "--json",
            "--reference",
            speech.to_str().unwrap(),
        ];
        a.extend_from_slice(extra);
        run(&a)
    };
    let o = rx(&[]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!stderr(&o).contains("sized its lead-in"), "{}", stderr(&o));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(num(&j, "signal_snr_db") > 100.0, "{j}");
    // A slower design (sigma = 1 no longer locks at all at this time
    // step: its switching map's exponent is +0.078).
    let o = rx(&["--sigma", "1.2"]);
    // Not locked when the message started: exit 6.
    assert_eq!(o.status.code(), Some(6), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(
        e.contains("sigma = 2") && e.contains("sigma = 1.2") && e.contains("may not be locked"),
        "{e}"
    );
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let notes = j["notes"].to_string();
    assert!(notes.contains("sized its lead-in"), "{notes}");
    // Measured: 45.9 dB, not locked when the message starts (the lead-in
    // was sized for sigma = 2).
    assert!(num(&j, "snr_db") < 100.0, "{j}");
    let o = rx(&["--sigma", "1.2", "--beta", "-10"]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("--sigma = 1.2 applies"),
        "{}",
        stderr(&o)
    );
}

/// `--impair quantize:16` on an f64 wire reproduces the 16-bit file wire
/// exactly: the same full scales (`chaomask_core::link::FullScale`), the
/// same grid, so the receiver sees the same numbers and writes the same
/// WAV to the last sample.
#[test]
fn quantize_16_reproduces_the_16_bit_file_wire_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let speech = sample("speech-16k-mono-s16.wav");
    let t = dir.path().join("t.wav");
    let (a, b) = (dir.path().join("a.wav"), dir.path().join("b.wav"));
    tx_to_file(&t, &["--input", &s(&speech)]);
    let ja = rx_from_file(&t, &["--reference", &s(&speech), "--output", &s(&a)]);
    // The f64 wire's default lock threshold (1e-9) is far below the 16-bit
    // grid: judge the lock as the 16-bit file's receiver did.
    let thr = num(&ja, "sync_threshold").to_string();
    let jb = send(
        "tcp",
        &[
            "--reference",
            &s(&speech),
            "--output",
            &s(&b),
            "--sync-threshold",
            &thr,
        ],
        &[
            "--input",
            &s(&speech),
            "--format",
            "f64",
            "--impair",
            "quantize:16",
        ],
    );
    assert_eq!(num(&ja, "snr_db"), num(&jb, "snr_db"), "{ja}\n{jb}");
    assert!(num(&ja, "snr_db") > 50.0, "{ja}");
    assert!(std::fs::read(&a).unwrap() == std::fs::read(&b).unwrap());
}

/// SIGTERM (or Ctrl-C) mid-stream stops the receiver cleanly: a non-zero
/// exit naming the signal, no output file and no temporary file left.
#[cfg(unix)]
#[test]
fn sigterm_mid_stream_stops_rx_and_leaves_no_file() {
    use std::io::Write;
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("rec.wav");
    let rx = start_rx("tcp", &["--output", &s(&out), "--read-timeout-s", "60"]);
    let addr = rx.addr.trim_start_matches("tcp://").to_string();
    let mut conn = std::net::TcpStream::connect(&addr).unwrap();
    let mut buf = bytes::BytesMut::new();
    chaomask_channel::Frame::Header(audio_header(100_000, 0.5)).encode(&mut buf);
    conn.write_all(&buf).unwrap();
    // Wait (bounded) until rx has opened its temporary output file.
    let part = || {
        std::fs::read_dir(dir.path())
            .unwrap()
            .filter_map(|e| e.ok())
            .any(|e| e.file_name().to_string_lossy().ends_with(".part"))
    };
    let t0 = std::time::Instant::now();
    while !part() && t0.elapsed() < std::time::Duration::from_secs(20) {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    assert!(part(), "rx never opened its output");
    let pid = rx.child.id().to_string();
    // The shell's own `kill` builtin: no procps needed.
    let k = std::process::Command::new("sh")
        .args(["-c", &format!("kill -TERM {pid}")])
        .status()
        .unwrap();
    assert!(k.success());
    let (code, _, err) = rx.finish();
    drop(conn);
    assert_eq!(code, Some(1), "rx after SIGTERM: {err}");
    assert!(err.contains("stopped by SIGTERM"), "{err}");
    let left: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name())
        .collect();
    assert!(left.is_empty(), "left behind: {left:?}");
}

/// A valid 16 kHz audio stream header (f32 wire, lead-in 100) announcing
/// `len` message samples at `dt` time units per sample.
fn audio_header(len: u64, dt: f64) -> chaomask_channel::Header {
    chaomask_channel::Header {
        sample_rate: 16000,
        kind: chaomask_channel::MessageKind::Audio,
        masked_state: 1,
        lead_in: 100,
        message_len: Some(len),
        dt,
        msg_gain: 0.1,
        wire: chaomask_channel::WireFormat::F32,
        orig_sample_rate: 16000,
        orig_bits: 16,
        orig_float: false,
        symbol_len: 0,
        text_amplitude: 0.0,
        orig_len: len,
        design: chaomask_channel::LinkDesign::Injection { sigma: 2.0 },
    }
}
