//! The receiver and the transmitter trust nothing they are told: hostile
//! or broken peers, absurd flags and stalled endpoints end in a clear
//! one-line error, in bounded time, with real processes.

mod common;

use std::time::{Duration, Instant};

use common::*;

#[test]
fn a_stalled_receiver_stops_the_transmitter_at_the_send_timeout() {
    // A peer that accepts and never reads: once the socket buffers are
    // full, tx must give up after --send-timeout-s, naming how far it got.
    let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = l.local_addr().unwrap();
    let hold = std::thread::spawn(move || {
        let (sock, _) = l.accept().unwrap();
        std::thread::sleep(Duration::from_secs(20));
        drop(sock);
    });
    let text = sample("message.txt");
    let t0 = Instant::now();
    let o = run(&[
        "tx",
        "--text-file",
        &s(&text),
        "--to",
        &format!("tcp://{addr}"),
        "--send-timeout-s",
        "1",
    ]);
    let took = t0.elapsed();
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(e.contains("took no data for 1 s"), "{e}");
    assert!(e.contains(&addr.to_string()) && e.contains(" of "), "{e}");
    assert!(took < Duration::from_secs(15), "took {took:?}");
    drop(hold);
}

#[test]
fn absurd_timeouts_and_paces_are_refused_not_panicked_on() {
    let cases: [&[&str]; 5] = [
        &[
            "tx",
            "--text",
            "hi",
            "--to",
            "tcp://127.0.0.1:9",
            "--connect-timeout-s",
            "1e20",
        ],
        &[
            "tx",
            "--text",
            "hi",
            "--to",
            "tcp://127.0.0.1:9",
            "--send-timeout-s",
            "0",
        ],
        &[
            "tx",
            "--text",
            "hi",
            "--to",
            "tcp://127.0.0.1:9",
            "--pace",
            "1e-9",
        ],
        &[
            "rx",
            "--from",
            "tcp://127.0.0.1:0",
            "--accept-timeout-s",
            "1e20",
        ],
        &[
            "rx",
            "--from",
            "tcp://127.0.0.1:0",
            "--read-timeout-s",
            "inf",
        ],
    ];
    for args in cases {
        let t0 = Instant::now();
        let o = run(args);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {e}");
        assert!(!e.contains("panicked"), "{args:?}: {e}");
        assert_eq!(e.trim().lines().count(), 1, "{args:?}: {e}");
        assert!(t0.elapsed() < Duration::from_secs(10), "{args:?}");
        let flag = args
            .iter()
            .find(|a| a.starts_with("--") && a.contains("-s") || **a == "--pace");
        assert!(e.contains(flag.unwrap()), "{args:?}: {e}");
    }
}

#[test]
fn a_key_file_with_a_typo_is_refused_naming_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let key = dir.path().join("k.toml");
    std::fs::write(
        &key,
        "[params]\na_neg = -5.8\nu_neg = 0.7\na_pso = 0.0\nu_pos = -0.7\nb = -1.0\nc = -0.58313\n",
    )
    .unwrap();
    let o = run(&[
        "tx",
        "--text",
        "hi",
        "--key",
        &s(&key),
        "--to",
        "file:/nonexistent/x.wav",
    ]);
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(e.contains("a_pso") && e.contains("k.toml"), "{e}");
}

/// A 3-second telephone-band test message (two tones and a sweep).
fn write_tone_wav(path: &std::path::Path, rate: u32) {
    let spec = hound::WavSpec {
        channels: 1,
        sample_rate: rate,
        bits_per_sample: 16,
        sample_format: hound::SampleFormat::Int,
    };
    let mut w = hound::WavWriter::create(path, spec).unwrap();
    for i in 0..3 * rate {
        let t = i as f64 / rate as f64;
        let tau = std::f64::consts::TAU;
        let v = 0.3 * (tau * 440.0 * t).sin()
            + 0.2 * (tau * 1250.0 * t).sin()
            + 0.2 * (tau * (300.0 + 400.0 * t) * t).sin();
        w.write_sample((v * 32767.0) as i16).unwrap();
    }
    w.finalize().unwrap();
}

#[test]
fn telephone_rates_transmit_with_default_flags() {
    // 1 kHz at 8 kHz is a time step the receiver cannot lock at; the
    // default carrier follows the rate (fs/16 below 16 kHz).
    let dir = tempfile::tempdir().unwrap();
    for rate in [8000, 11_025] {
        let msg = dir.path().join(format!("tel-{rate}.wav"));
        write_tone_wav(&msg, rate);
        let t = dir.path().join(format!("t-{rate}.wav"));
        tx_to_file(&t, &["--input", &s(&msg)]);
        let j = rx_from_file(&t, &["--reference", &s(&msg)]);
        assert!(num(&j, "snr_db") > 50.0, "{rate} Hz: {j}");
        assert_eq!(j["locked_at_message"], true, "{rate} Hz: {j}");
    }
}
