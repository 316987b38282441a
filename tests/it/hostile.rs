//! The receiver and the transmitter trust nothing they are told: hostile
//! or broken peers, absurd flags and stalled endpoints end in a clear
//! one-line error, in bounded time, with real processes.

use std::time::{Duration, Instant};

/// A bound that only a hang exceeds (these cases take well under a
/// second; a loaded machine must not fail them).
const HANG: Duration = Duration::from_secs(100);

use crate::common::*;

#[test]
fn a_stalled_receiver_stops_the_transmitter_at_the_send_timeout() {
    // A peer that accepts and never reads: once the socket buffers are
    // full, tx must give up after --send-timeout-s, naming how far it got.
    let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = l.local_addr().unwrap();
    let hold = std::thread::spawn(move || {
        let (sock, _) = l.accept().unwrap();
        // Long past any bound below: only tx's own timeout can end it.
        std::thread::sleep(Duration::from_secs(300));
        drop(sock);
    });
    // The analog text mode: 115 s of symbols, 15 MB of f32 pairs, far
    // more than the socket buffers hold.
    let text = sample("message.txt");
    let t0 = Instant::now();
    let o = run(&[
        "tx",
        "--text-file",
        &s(&text),
        "--symbol-len",
        "64",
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
    // Generous: a loaded machine is slow, but tx must not wait for the
    // socket to close (300 s).
    assert!(took < Duration::from_secs(100), "took {took:?}");
    drop(hold);
}

#[test]
fn absurd_timeouts_and_paces_are_refused_not_panicked_on() {
    let cases: [&[&str]; 6] = [
        &[
            "tx",
            "--text",
            "hi",
            "--to",
            "file:/nonexistent/t.wav",
            "--carrier-hz",
            "0.01",
        ],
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
        assert!(t0.elapsed() < HANG, "{args:?}");
        // The message names the flag (the carrier: by what it is).
        let flag = args[args.len() - 2];
        let named = e.contains(flag) || (flag == "--carrier-hz" && e.contains("carrier frequency"));
        assert!(named, "{args:?}: {e}");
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

use chaomask_channel::{Data, End, Frame, Header, MessageKind};

use crate::frames::*;

/// What a TCP receiver fed raw bytes came to: its exit code, stderr,
/// report, how long it took, and what it left in its folder.
type Fed = (
    Option<i32>,
    String,
    serde_json::Value,
    Duration,
    Vec<String>,
);

/// Feed `bytes` to a TCP receiver writing to DIR/out.wav.
fn feed(bytes: &[u8]) -> Fed {
    feed_as(bytes, "out.wav")
}

/// [`feed`], the output named DIR/`name`.
fn feed_as(bytes: &[u8], name: &str) -> Fed {
    use std::io::Write;
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join(name);
    let rx = start_rx("tcp", &["--read-timeout-s", "5", "--output", &s(&out)]);
    let t0 = Instant::now();
    {
        let addr = rx.addr.trim_start_matches("tcp://").to_string();
        let mut c = std::net::TcpStream::connect(&addr).unwrap();
        c.write_all(bytes).unwrap();
    }
    let (code, json, err) = rx.finish();
    let left = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    (code, err, json, t0.elapsed(), left)
}

#[test]
fn header_claims_cost_nothing_until_data_backs_them() {
    // 2^39 samples claimed, then an end frame and no data: it used to abort
    // on a 8.8 TB allocation, or write a 1 GB silent WAV and exit 0.
    let (code, err, j, took, left) =
        feed(&raw(&[Frame::Header(claim(1 << 39)), end(100 + (1 << 39))]));
    assert_eq!(code, Some(3), "{err}\n{j}");
    assert_eq!(j["status"], "nothing", "{j}");
    assert!(left.is_empty(), "left {left:?}");
    assert!(took < HANG, "{took:?}");
    // One real frame, then the same claim: incomplete, nothing written.
    let (code, err, j, took, left) = feed(&raw(&[
        Frame::Header(claim(1 << 39)),
        data(0, 4096),
        end(100 + (1 << 39)),
    ]));
    assert_eq!(code, Some(4), "{err}\n{j}");
    assert!(left.is_empty(), "left {left:?}");
    assert!(took < HANG, "{took:?}");
    let notes = j["notes"].to_string();
    assert!(notes.contains("nothing written"), "{notes}");
}

/// A TCP data frame sent twice used to switch the stream CRC off: with one
/// sample altered as well, rx said `ok` with `crc_ok: null` and wrote the
/// altered audio. The CRC covers the samples used, duplicates or not.
#[test]
fn a_duplicated_frame_does_not_switch_the_crc_off() {
    let (a, b) = (data(0, 4096), data(4096, 4096));
    let mut crc = chaomask_channel::Crc::with_header(&claim(8192 - 100));
    for f in [&a, &b] {
        if let Frame::Data(d) = f {
            crc.update(d.format, &d.pairs);
        }
    }
    let end = Frame::End(End {
        total_samples: 8192,
        total_frames: 2,
        crc32: crc.value(),
    });
    let mut altered = b.clone();
    if let Frame::Data(d) = &mut altered {
        d.pairs[17][1] = 0.2001;
    }
    let h = Frame::Header(claim(8192 - 100));
    let (code, err, j, _, left) = feed(&raw(&[
        h.clone(),
        a.clone(),
        a.clone(),
        altered,
        end.clone(),
    ]));
    assert_eq!(code, Some(5), "{err}\n{j}");
    assert_eq!(j["crc_ok"], false, "{j}");
    assert!(left.is_empty(), "left {left:?}");
    let notes = j["notes"].to_string();
    assert!(notes.contains("4096 samples arrived again"), "{notes}");
    // The same duplicate without the alteration: the CRC holds.
    let (_, err, j, _, _) = feed(&raw(&[h, a.clone(), a, b, end]));
    assert_eq!(j["crc_ok"], true, "{err}\n{j}");
}

/// `--json` and `--metrics-json` used to write nothing when the reception
/// failed before it had a report (no sender, a header refused, a
/// truncated stream): now one JSON document with `status`, `exit_code`
/// and the error, in both places, for each.
#[test]
fn every_failed_reception_still_writes_its_json() {
    let dir = tempfile::tempdir().unwrap();
    let m = dir.path().join("m.json");
    let read_m =
        || -> serde_json::Value { serde_json::from_slice(&std::fs::read(&m).unwrap()).unwrap() };
    // No sender within the accept timeout.
    let rx = start_rx_waiting("tcp", 1, &["--metrics-json", &s(&m)]);
    let (code, j, err) = rx.finish();
    assert_eq!(code, Some(3), "{err}");
    for doc in [&j, &read_m()] {
        assert_eq!(doc["status"], "nothing", "{doc}");
        assert_eq!(doc["exit_code"], 3, "{doc}");
        assert!(
            doc["error"].as_str().unwrap().contains("no stream arrived"),
            "{doc}"
        );
    }
    // A header refused, and a stream cut after its header.
    let bad = Header {
        dt: 1e12,
        ..claim(1000)
    };
    for (bytes, code, status) in [
        (raw(&[Frame::Header(bad), end(0)]), 5, "integrity"),
        (
            raw(&[Frame::Header(claim(1 << 20)), data(0, 4096)]),
            4,
            "incomplete",
        ),
    ] {
        let (got, err, j, _, _) = feed(&bytes);
        assert_eq!(got, Some(code), "{err}");
        assert_eq!(j["status"], status, "{j}");
        assert_eq!(j["exit_code"], code, "{j}");
    }
}

/// TCP delivers in order, so two data frames swapped are the sender's
/// fault, not a loss: an integrity failure that says the frames are out
/// of order (it used to read "samples were lost").
#[test]
fn swapped_tcp_frames_are_out_of_order_not_lost() {
    let (code, err, j, _, left) = feed(&raw(&[
        Frame::Header(claim(8192 - 100)),
        data(4096, 4096),
        data(0, 4096),
        end(8192),
    ]));
    assert_eq!(code, Some(5), "{err}\n{j}");
    assert_eq!(j["status"], "integrity", "{j}");
    assert!(!err.contains("lost"), "{err}");
    assert!(err.contains("out of order"), "{err}");
    assert!(left.is_empty(), "left {left:?}");
}

#[test]
fn a_frame_that_jumps_ahead_is_refused_not_free_run() {
    // first_sample 2^32 after 4096 received: minutes of CPU per frame before.
    let (code, err, _, took, left) = feed(&raw(&[
        Frame::Header(claim(1 << 36)),
        data(0, 4096),
        data(1 << 32, 16),
        end(100 + (1 << 36)),
    ]));
    assert_eq!(code, Some(5), "{err}");
    assert!(
        err.contains("frames out of order: a frame starts at sample 4294967296"),
        "{err}"
    );
    assert!(took < HANG, "{took:?}");
    assert!(left.is_empty(), "left {left:?}");
    // On UDP a gap is loss, up to what arrived bounds: this one is not.
    let rx = start_rx_waiting("udp", 5, &["--read-timeout-s", "2"]);
    let to = rx.addr.trim_start_matches("udp://").to_string();
    let sock = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let jump = match data(1 << 32, 16) {
        Frame::Data(d) => Frame::Data(Data { seq: 1, ..d }),
        f => f,
    };
    for f in [Frame::Header(claim(1 << 36)), data(0, 4096), jump] {
        sock.send_to(&datagram(default_key_id(), &f), &to).unwrap();
    }
    let (code, _, err) = rx.finish();
    assert_eq!(code, Some(5), "{err}");
    assert!(
        err.contains("frame claims to start at sample 4294967296"),
        "{err}"
    );
}

#[test]
fn headers_that_would_pin_the_cpu_or_the_memory_are_refused() {
    let text = Header {
        kind: MessageKind::Text,
        orig_sample_rate: 0,
        orig_bits: 0,
        symbol_len: u32::MAX,
        orig_len: 5,
        message_len: Some(15 * 8 * u32::MAX as u64),
        ..claim(0)
    };
    for (h, field) in [
        (
            Header {
                dt: 1e12,
                ..claim(1000)
            },
            "dt",
        ),
        (text, "symbol_len"),
    ] {
        let (code, err, _, took, left) = feed(&raw(&[Frame::Header(h), end(0)]));
        assert_eq!(code, Some(5), "{err}");
        assert!(err.contains(&format!("header field {field} =")), "{err}");
        assert!(took < HANG, "{field}: {took:?}");
        assert!(left.is_empty(), "left {left:?}");
    }
    // The largest legal text, declared and not sent: bounded, quick.
    let n = chaomask_core::text::MAX_TEXT_BYTES;
    let big = Header {
        kind: MessageKind::Text,
        orig_sample_rate: 0,
        orig_bits: 0,
        symbol_len: 1 << 16,
        orig_len: n as u64,
        message_len: Some(chaomask_core::text::symbols_len(n, 1 << 16) as u64),
        ..claim(0)
    };
    let (code, err, _, took, _) = feed_as(
        &raw(&[Frame::Header(big), data(0, 4096), end(0)]),
        "out.txt",
    );
    assert_eq!(code, Some(4), "{err}");
    assert!(took < HANG, "{took:?}");
}

/// A header whose original rate is 1/125 000 of its sample rate (each
/// inside its own limits) once built a resampler of about 2 GB before any
/// sample arrived (5 GB peak RSS from the header alone). The factor
/// between the rates is bounded (256), in the header's check and in the
/// resampler, so it is refused at once; and tx refuses to build it.
#[test]
fn a_header_whose_rates_differ_wildly_is_refused_before_anything_is_built() {
    let h = Header {
        sample_rate: 1_000_000,
        orig_sample_rate: 8,
        orig_len: 100,
        message_len: Some(12_500_000),
        ..claim(0)
    };
    let (code, err, _, _, left) = feed(&raw(&[Frame::Header(h), data(0, 4096), end(0)]));
    assert_eq!(code, Some(5), "{err}");
    assert!(err.contains("header field orig_sample_rate = 8"), "{err}");
    assert!(err.contains("256 times"), "{err}");
    assert!(left.is_empty(), "left {left:?}");
    let dir = tempfile::tempdir().unwrap();
    let wav = dir.path().join("8hz.wav");
    write_tone_wav(&wav, 8);
    let o = run(&[
        "tx",
        "--input",
        &s(&wav),
        "--rate",
        "1000000",
        "--to",
        &format!("file:{}", s(&dir.path().join("t.wav"))),
    ]);
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(
        e.contains("8 Hz -> 1000000 Hz") && e.contains("256 times"),
        "{e}"
    );
    assert!(!dir.path().join("t.wav").exists());
}

#[test]
fn an_altered_transmission_file_is_an_integrity_failure_naming_the_block() {
    let dir = tempfile::tempdir().unwrap();
    let speech = sample("speech-16k-mono-s16.wav");
    let t = dir.path().join("t.wav");
    tx_to_file(&t, &["--input", &s(&speech)]);
    let mut b = std::fs::read(&t).unwrap();
    let data = b.windows(4).position(|w| w == b"data").unwrap() + 8;
    // One flipped byte in the 10th block of 4096 pairs (4 bytes each).
    b[data + 4 * (9 * 4096 + 17)] ^= 0x01;
    std::fs::write(&t, &b).unwrap();
    let out = dir.path().join("rec.wav");
    let j = rx_from_file_expect(&t, &["--reference", &s(&speech), "--output", &s(&out)], 5);
    assert_eq!(j["status"], "integrity", "{j}");
    let notes = j["notes"].to_string();
    assert!(
        notes.contains("1 of 39 blocks") && notes.contains("36864..40960"),
        "{notes}"
    );
    assert!(!out.exists());
}

/// A checksum-valid f32 transmission file whose sync channel holds a NaN,
/// an infinity or 3e38 at one sample of the message: the receiver's state
/// goes non-finite (or far off any attractor). It used to report `ok`
/// (SNR 0.8 dB, silence after that point) and exit 0; now it is
/// `diverged`, exit 6, naming the sample, and nothing is written.
#[test]
fn a_sync_signal_that_drives_the_receiver_non_finite_is_diverged() {
    use chaomask_channel::transport::{FileReceiver, FileSender};
    let dir = tempfile::tempdir().unwrap();
    let speech = sample("speech-16k-mono-s16.wav");
    let t = dir.path().join("t.wav");
    tx_to_file(&t, &["--input", &s(&speech), "--format", "f32"]);
    let mut frames = Vec::new();
    let mut r = FileReceiver::open(&t).unwrap();
    while let Some(f) = r.recv().unwrap() {
        frames.push(f);
    }
    for (k, bad) in [f64::NAN, f64::INFINITY, 3e38].into_iter().enumerate() {
        let h = dir.path().join(format!("h{k}.wav"));
        let mut w = FileSender::create(&h, false).unwrap();
        for f in &frames {
            let mut f = f.clone();
            if let Frame::Data(d) = &mut f
                && d.first_sample <= 40_000
                && 40_000 < d.first_sample + d.pairs.len() as u64
            {
                d.pairs[(40_000 - d.first_sample) as usize][0] = bad;
            }
            w.send(&f).unwrap();
        }
        w.finish().unwrap();
        let out = dir.path().join(format!("rec{k}.wav"));
        let j = rx_from_file_expect(&h, &["--reference", &s(&speech), "--output", &s(&out)], 6);
        assert_eq!(j["status"], "diverged", "{bad}: {j}");
        let notes = j["notes"].to_string();
        assert!(notes.contains("diverged at sample 40000"), "{bad}: {notes}");
        assert!(!out.exists(), "{bad}");
    }
    // The report on the infinite one used to spin in its plot's tick
    // search for ever (killed after 233 s; `run` bounds a hang at 120 s).
    let page = dir.path().join("page");
    let o = run(&[
        "report",
        "--from",
        &format!("file:{}", s(&dir.path().join("h1.wav"))),
        "--reference",
        &s(&speech),
        "--out",
        &s(&page),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let html = std::fs::read_to_string(page.join("index.html")).unwrap();
    assert!(
        html.contains("diverged at sample 40000"),
        "no divergence note"
    );
}

/// `--output` and `--keep-ciphertext` naming one file (however spelled)
/// used to be accepted: with `--force` the ciphertext was silently
/// replaced by the plaintext. Now refused before anything is read, naming
/// both flags, and the file there is kept.
#[test]
fn two_outputs_naming_one_file_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let t = dir.path().join("t.wav");
    tx_to_file(&t, &["--input", &s(&sample("speech-16k-mono-s16.wav"))]);
    let o = dir.path().join("o.bin");
    std::fs::write(&o, b"keep me").unwrap();
    let spelled = format!("{}/./o.bin", s(dir.path()));
    for (a, b) in [(s(&o), s(&o)), (s(&o), spelled.clone()), (spelled, s(&o))] {
        let r = run(&[
            "rx",
            "--from",
            &format!("file:{}", s(&t)),
            "--output",
            &a,
            "--keep-ciphertext",
            &b,
            "--force",
        ]);
        assert_eq!(r.status.code(), Some(1), "{}", stderr(&r));
        let e = stderr(&r);
        assert!(
            e.contains("--keep-ciphertext") && e.contains("is also --output"),
            "{e}"
        );
        assert_eq!(e.trim().lines().count(), 1, "{e}");
        assert_eq!(std::fs::read(&o).unwrap(), b"keep me");
    }
    let r = run(&[
        "rx",
        "--from",
        &format!("file:{}", s(&t)),
        "--output",
        &s(&dir.path().join("m.wav")),
        "--metrics-json",
        &s(&dir.path().join("m.wav")),
    ]);
    assert_eq!(r.status.code(), Some(1), "{}", stderr(&r));
    assert!(stderr(&r).contains("--metrics-json"), "{}", stderr(&r));
}

/// A level the wire cannot carry used to transmit and decode to garbage
/// with exit 0 (`--level-db -100` on the 16-bit wire: `ok`, SNR -9.8 dB;
/// -150 dB on f32: 156 413 clipped samples, `ok`). tx now refuses a level
/// whose rounding alone leaves the recovery under 0 dB, and notes one
/// under 20 dB.
#[test]
fn a_level_under_the_wires_resolution_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let speech = sample("speech-16k-mono-s16.wav");
    let t = dir.path().join("t.wav");
    for (format, level) in [("pcm16", "-100"), ("f32", "-150")] {
        let o = run(&[
            "tx",
            "--input",
            &s(&speech),
            "--format",
            format,
            "--level-db",
            level,
            "--to",
            &format!("file:{}", s(&t)),
        ]);
        assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
        let e = stderr(&o);
        assert!(
            e.contains(&format!("--level-db {level}")) && e.contains(&format!("{format} wire")),
            "{e}"
        );
        assert!(!t.exists());
    }
    let o = run(&[
        "tx",
        "--input",
        &s(&speech),
        "--level-db",
        "-85",
        "--json",
        "--to",
        &format!("file:{}", s(&t)),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(
        j["notes"].to_string().contains("rounding alone limits"),
        "{j}"
    );
}

/// The same fault gives the same exit code on a file as on the network:
/// a transmission file cut short is incomplete (4, as a cut TCP stream),
/// a flipped bit in its header chunk or its checksum chunk is integrity
/// (5, as a malformed TCP header); they all exited 1 before.
#[test]
fn file_faults_exit_as_network_faults_do() {
    let dir = tempfile::tempdir().unwrap();
    let t = dir.path().join("t.wav");
    tx_to_file(&t, &["--input", &s(&sample("speech-16k-mono-s16.wav"))]);
    let whole = std::fs::read(&t).unwrap();
    let at = |tag: &[u8]| whole.windows(4).position(|w| w == tag).unwrap();
    let mut header = whole.clone();
    header[at(b"cmsk") + 20] ^= 0x01;
    let mut csum = whole.clone();
    csum[at(b"csum") + 12] ^= 0x01;
    for (name, bytes, code, status) in [
        (
            "truncated",
            whole[..whole.len() / 2].to_vec(),
            4,
            "incomplete",
        ),
        ("header", header, 5, "integrity"),
        ("checksum chunk", csum, 5, "integrity"),
    ] {
        let f = dir.path().join("f.wav");
        std::fs::write(&f, &bytes).unwrap();
        let j = rx_from_file_expect(&f, &["--output", &s(&dir.path().join("o.wav"))], code);
        assert_eq!(j["status"], status, "{name}: {j}");
        assert!(!dir.path().join("o.wav").exists(), "{name}");
    }
}

/// An identity file others can read is used, with a warning naming its
/// mode (it used to be taken silently); a secret pasted into `--seal` is
/// not echoed in the error.
#[cfg(unix)]
#[test]
fn secrets_are_not_shown_and_shared_identities_are_warned_of() {
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().unwrap();
    let keys = dir.path().join("keys");
    let o = run(&["keygen", "--out", &s(&keys)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let id = std::fs::read_dir(&keys)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| {
            std::fs::read_to_string(p)
                .unwrap_or_default()
                .contains("AGE-SECRET-KEY-1")
        })
        .expect("an identity file");
    std::fs::set_permissions(&id, std::fs::Permissions::from_mode(0o644)).unwrap();
    let t = dir.path().join("t.wav");
    tx_to_file(&t, &["--text", "hi"]);
    let o = run(&[
        "rx",
        "--from",
        &format!("file:{}", s(&t)),
        "--identity",
        &s(&id),
    ]);
    assert!(stderr(&o).contains("mode 0644"), "{}", stderr(&o));
    let secret = std::fs::read_to_string(&id)
        .unwrap()
        .lines()
        .find(|l| l.starts_with("AGE-SECRET-KEY-1"))
        .unwrap()
        .to_string();
    let o = run(&[
        "tx",
        "--text",
        "hi",
        "--seal",
        &secret,
        "--to",
        &format!("file:{}", s(&dir.path().join("u.wav"))),
    ]);
    assert!(!o.status.success());
    assert!(!stderr(&o).contains(&secret[16..]), "{}", stderr(&o));
    // --seal with --text used to send the text unsealed, silently: it is
    // sealed now, and opens with the identity.
    let rcpt = std::fs::read_to_string(keys.join("recipient.txt")).unwrap();
    let u = dir.path().join("u.wav");
    let o = run(&[
        "tx",
        "--text",
        "words in the clear?",
        "--seal",
        rcpt.trim(),
        "--to",
        &format!("file:{}", s(&u)),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    std::fs::set_permissions(&id, std::fs::Permissions::from_mode(0o600)).unwrap();
    let out = dir.path().join("u.txt");
    let j = rx_from_file(&u, &["--identity", &s(&id), "--output", &s(&out)]);
    assert_eq!(j["payload"]["sealed"], true, "{j}");
    assert_eq!(
        std::fs::read_to_string(&out).unwrap(),
        "words in the clear?"
    );
}

/// A `--postfilter` band above the stream's Nyquist frequency used to be
/// clamped silently; the report says so now.
#[test]
fn a_postfilter_beyond_nyquist_is_noted() {
    let dir = tempfile::tempdir().unwrap();
    let t = dir.path().join("t.wav");
    tx_to_file(&t, &["--input", &s(&sample("speech-16k-mono-s16.wav"))]);
    let j = rx_from_file(
        &t,
        &[
            "--postfilter",
            "100-12000",
            "--output",
            &s(&dir.path().join("o.wav")),
        ],
    );
    let notes = j["notes"].to_string();
    assert!(
        notes.contains("above this 16000 Hz stream's Nyquist"),
        "{notes}"
    );
}

/// `--bits-per-symbol 16` on the 16-bit file wire was accepted by tx
/// without a word and the payload then refused by rx: tx notes it now
/// when its own floor trial expects the codewords to fail.
#[test]
fn a_bits_per_symbol_the_link_cannot_carry_is_noted() {
    let dir = tempfile::tempdir().unwrap();
    let notes = |bits: &str| {
        let o = run(&[
            "tx",
            "--input",
            &s(&sample("message.txt")),
            "--as-bytes",
            "--bits-per-symbol",
            bits,
            "--json",
            "--force",
            "--to",
            &format!("file:{}", s(&dir.path().join("t.wav"))),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        j["notes"].to_string()
    };
    assert!(notes("16").contains("will likely refuse the payload"));
    assert!(!notes("8").contains("will likely refuse"));
}

#[test]
fn a_transmission_file_beyond_the_riff_limit_is_refused_before_writing() {
    let dir = tempfile::tempdir().unwrap();
    let t = dir.path().join("huge.wav");
    let t0 = Instant::now();
    // An hour of lead-in at 1 MHz: 14.4 GB of 16-bit pairs.
    let o = run(&[
        "tx",
        "--text",
        "hi",
        "--to",
        &format!("file:{}", s(&t)),
        "--rate",
        "1000000",
        "--lead-in-s",
        "3600",
    ]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("4 GiB"), "{}", stderr(&o));
    assert!(t0.elapsed() < Duration::from_secs(30));
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}

#[test]
fn an_output_that_is_also_an_input_is_refused_and_the_input_kept() {
    let dir = tempfile::tempdir().unwrap();
    let speech = sample("speech-16k-mono-s16.wav");
    let t = dir.path().join("t.wav");
    tx_to_file(&t, &["--input", &s(&speech)]);
    let before = std::fs::read(&t).unwrap();
    let from = format!("file:{}", s(&t));
    let o = run(&["rx", "--from", &from, "--output", &s(&t), "--force"]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("would overwrite its own input"),
        "{}",
        stderr(&o)
    );
    assert_eq!(std::fs::read(&t).unwrap(), before);
    // The same file under another name (a hard link) is the same file.
    let link = dir.path().join("link.wav");
    std::fs::hard_link(&t, &link).unwrap();
    let o = run(&["tx", "--input", &s(&link), "--to", &from, "--force"]);
    assert!(
        stderr(&o).contains("would overwrite its own input"),
        "{}",
        stderr(&o)
    );
    assert_eq!(std::fs::read(&t).unwrap(), before);
}

/// Send `sig` to a process once `ready` holds (bounded wait).
#[cfg(unix)]
fn signal_when(child: &std::process::Child, sig: &str, ready: impl Fn() -> bool) {
    let t0 = Instant::now();
    while !ready() {
        assert!(t0.elapsed() < Duration::from_secs(20), "never ready");
        std::thread::sleep(Duration::from_millis(20));
    }
    let k = std::process::Command::new("sh")
        .args(["-c", &format!("kill -{sig} {}", child.id())])
        .status()
        .unwrap();
    assert!(k.success());
}

/// Whether process `pid` holds a file in `dir` open (a deleted one too).
#[cfg(target_os = "linux")]
fn has_fd_in(pid: u32, dir: &std::path::Path) -> bool {
    let Ok(fds) = std::fs::read_dir(format!("/proc/{pid}/fd")) else {
        return false;
    };
    fds.flatten()
        .filter_map(|fd| std::fs::read_link(fd.path()).ok())
        .any(|target| target.starts_with(dir))
}

/// A hidden `.NAME.XXXX.part` temporary in `dir`.
fn has_part(dir: &std::path::Path) -> bool {
    std::fs::read_dir(dir)
        .unwrap()
        .any(|e| e.unwrap().file_name().to_string_lossy().ends_with(".part"))
}

#[cfg(unix)]
#[test]
fn signals_stop_tx_and_rx_and_leave_no_temporary_file() {
    use std::process::{Command, Stdio};
    let text = sample("message.txt");
    // QUIT, USR1 and USR2 end a process by default too: they used to
    // leave its temporary `.part` file behind.
    for sig in ["INT", "TERM", "HUP", "QUIT", "USR1", "USR2"] {
        // tx writing a transmission file in real time.
        let dir = tempfile::tempdir().unwrap();
        let t = dir.path().join("t.wav");
        let child = Command::new(exe())
            .args(["tx", "--text-file", &s(&text), "--symbol-len", "64"])
            .args(["--realtime", "--quiet"])
            .args(["--to", &format!("file:{}", s(&t))])
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        signal_when(&child, sig, || has_part(dir.path()));
        let o = wait(child, Duration::from_secs(20));
        assert!(!o.status.success(), "tx after SIG{sig}");
        assert!(
            stderr(&o).contains("stopped by"),
            "SIG{sig}: {}",
            stderr(&o)
        );
        assert_eq!(
            std::fs::read_dir(dir.path()).unwrap().count(),
            0,
            "tx SIG{sig}"
        );
        // rx writing its output, mid-stream.
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("rec.txt");
        let rx = start_rx("tcp", &["--output", &s(&out)]);
        let tx = Command::new(exe())
            .args(["tx", "--text-file", &s(&text), "--symbol-len", "64"])
            .args(["--realtime", "--quiet"])
            .args(["--to", &rx.addr])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        std::thread::sleep(Duration::from_millis(300));
        signal_when(&rx.child, sig, || true);
        let (code, _, err) = rx.finish();
        assert_eq!(code, Some(1), "rx SIG{sig}: {err}");
        assert!(err.contains(&format!("SIG{sig}")), "{err}");
        assert_eq!(
            std::fs::read_dir(dir.path()).unwrap().count(),
            0,
            "rx SIG{sig}"
        );
        let _ = wait(tx, Duration::from_secs(20));
    }
}

/// The file transport used to ignore SIGINT, SIGTERM and SIGHUP: a
/// transmitter writing a file and a receiver reading one ran to the end
/// (the work never gave the signal a turn), and a receiver on a FIFO with
/// no writer (its `open` blocks) ignored them for ten minutes. Now each
/// stops at once with "stopped by", exit 1, and leaves nothing behind.
#[cfg(unix)]
#[test]
fn the_file_transport_and_fifos_stop_on_signals() {
    use std::process::{Command, Stdio};
    let long = sample("speech-long-16k-mono-s16.wav");
    for sig in ["INT", "TERM", "HUP"] {
        let dir = tempfile::tempdir().unwrap();
        // tx writing a file as fast as it can: 31.8 s at 1 MHz, about 2 s
        // of work (more on a loaded machine), signalled once it started.
        let out = dir.path().join("t.wav");
        let child = Command::new(exe())
            .args(["tx", "--input", &s(&long), "--rate", "1000000", "--quiet"])
            .args(["--to", &format!("file:{}", s(&out))])
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        signal_when(&child, sig, || has_part(dir.path()));
        let o = wait(child, Duration::from_secs(60));
        assert_eq!(o.status.code(), Some(1), "tx SIG{sig}: {}", stderr(&o));
        assert!(stderr(&o).contains(&format!("SIG{sig}")), "{}", stderr(&o));
        assert_eq!(
            std::fs::read_dir(dir.path()).unwrap().count(),
            0,
            "tx SIG{sig}"
        );
        // rx on a FIFO with no writer: blocked in open.
        let fifo = dir.path().join("f.wav");
        assert!(
            Command::new("mkfifo")
                .arg(&fifo)
                .status()
                .unwrap()
                .success()
        );
        let rec = dir.path().join("rec.wav");
        let rx = |fifo: &std::path::Path| {
            Command::new(exe())
                .args(["rx", "--from", &format!("file:{}", s(fifo))])
                .args(["--output", &s(&rec)])
                .stdout(Stdio::null())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap()
        };
        let child = rx(&fifo);
        std::thread::sleep(Duration::from_millis(300));
        signal_when(&child, sig, || true);
        let o = wait(child, Duration::from_secs(20));
        assert_eq!(o.status.code(), Some(1), "rx SIG{sig}: {}", stderr(&o));
        assert!(stderr(&o).contains(&format!("SIG{sig}")), "{}", stderr(&o));
        assert!(!rec.exists(), "rx SIG{sig} left output");
    }
}

/// A FIFO used to be refused as a transmission file ("0 bytes is too
/// short") and as an `--as-bytes` input ("Illegal seek"), where a sealed
/// input from one worked. Both are read whole into an anonymous spool
/// first, and go through.
#[cfg(unix)]
#[test]
fn fifos_carry_transmission_files_and_payload_inputs() {
    use std::io::Write;
    let dir = tempfile::tempdir().unwrap();
    let mkfifo = |p: &std::path::Path| {
        let ok = std::process::Command::new("mkfifo")
            .arg(p)
            .status()
            .unwrap();
        assert!(ok.success());
    };
    let text = sample("message.txt");
    let bytes = std::fs::read(&text).unwrap();
    // tx reads --as-bytes from a FIFO.
    let fin = dir.path().join("in.fifo");
    mkfifo(&fin);
    let writer = {
        let (fin, bytes) = (fin.clone(), bytes.clone());
        std::thread::spawn(move || std::fs::File::create(fin).unwrap().write_all(&bytes))
    };
    let t = dir.path().join("t.wav");
    tx_to_file(&t, &["--input", &s(&fin), "--as-bytes"]);
    writer.join().unwrap().unwrap();
    // rx reads the transmission file from a FIFO.
    let ft = dir.path().join("t-fifo.wav");
    mkfifo(&ft);
    let writer = {
        let (ft, whole) = (ft.clone(), std::fs::read(&t).unwrap());
        std::thread::spawn(move || std::fs::File::create(ft).unwrap().write_all(&whole))
    };
    let out = dir.path().join("o.bin");
    let j = rx_from_file(&ft, &["--output", &s(&out)]);
    writer.join().unwrap().unwrap();
    assert_eq!(j["status"], "ok", "{j}");
    assert_eq!(std::fs::read(&out).unwrap(), bytes);
}

/// `tx --input -` killed while it still reads standard input used to leave
/// the whole input, byte for byte, in a temporary file (plaintext meant
/// for `--seal` on disk). The spool has no name now: nothing is left in
/// the temporary folder, whatever the signal; and the spooled input still
/// goes through.
#[cfg(unix)]
#[test]
fn a_transmitter_killed_while_spooling_stdin_leaves_nothing_on_disk() {
    use std::io::Write;
    use std::process::{Command, Stdio};
    let speech = std::fs::read(sample("speech-16k-mono-s16.wav")).unwrap();
    for sig in ["TERM", "INT", "KILL"] {
        let tmp = tempfile::tempdir().unwrap();
        let out = tempfile::tempdir().unwrap();
        let mut child = Command::new(exe())
            .args(["tx", "--input", "-", "--quiet"])
            .args(["--to", &format!("file:{}", s(&out.path().join("t.wav")))])
            .env("TMPDIR", tmp.path())
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let mut stdin = child.stdin.take().unwrap();
        stdin.write_all(&speech[..speech.len() / 2]).unwrap();
        stdin.flush().unwrap();
        // Signalled once the spool is open (an anonymous file in TMPDIR).
        let pid = child.id();
        signal_when(&child, sig, || has_fd_in(pid, tmp.path()));
        let o = wait(child, Duration::from_secs(20));
        drop(stdin);
        if sig == "KILL" {
            assert!(!o.status.success(), "SIG{sig}");
        } else {
            // Its handler was in place: a clean stop that names the signal.
            assert_eq!(o.status.code(), Some(1), "SIG{sig}: {}", stderr(&o));
            assert!(stderr(&o).contains(&format!("SIG{sig}")), "{}", stderr(&o));
        }
        let left: Vec<_> = std::fs::read_dir(tmp.path()).unwrap().collect();
        assert!(left.is_empty(), "SIG{sig} left {left:?}");
        assert_eq!(std::fs::read_dir(out.path()).unwrap().count(), 0);
    }
    // The same spool, read to its end, transmits.
    let out = tempfile::tempdir().unwrap();
    let t = out.path().join("t.wav");
    let mut child = Command::new(exe())
        .args(["tx", "--input", "-", "--quiet"])
        .args(["--to", &format!("file:{}", s(&t))])
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    child.stdin.take().unwrap().write_all(&speech).unwrap();
    let o = wait(child, Duration::from_secs(60));
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(t.exists());
}

/// One idle TCP connection used to spend the one-shot listener: the real
/// transmitter then got "connection refused". Connections that send
/// nothing, or close at once, no longer count: the real sender, connecting
/// while they are still open, is received.
#[test]
fn idle_tcp_connections_do_not_take_the_listener() {
    let speech = sample("speech-16k-mono-s16.wav");
    let rx = start_rx("tcp", &["--reference", &s(&speech)]);
    let addr = rx.addr.trim_start_matches("tcp://").to_string();
    let idle = std::net::TcpStream::connect(&addr).unwrap();
    drop(std::net::TcpStream::connect(&addr).unwrap());
    let idle2 = std::net::TcpStream::connect(&addr).unwrap();
    let o = run(&["tx", "--input", &s(&speech), "--to", &rx.addr, "--quiet"]);
    assert!(o.status.success(), "tx: {}", stderr(&o));
    let bound = rx.addr.clone();
    let (code, j, err) = rx.finish();
    assert_eq!(code, Some(0), "{err}");
    assert_eq!(j["status"], "ok", "{j}");
    // The report names the port actually bound, not the port 0 asked for.
    assert_eq!(j["from"], bound.as_str(), "{j}");
    drop((idle, idle2));
}

#[test]
fn a_udp_spoofer_sending_first_captures_nothing_and_strays_are_ignored() {
    let speech = sample("speech-16k-mono-s16.wav");
    let rx = start_rx("udp", &["--reference", &s(&speech)]);
    let to = rx.addr.trim_start_matches("udp://").to_string();
    // A spoofed header (another stream id) and a stray datagram first.
    let spoof = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    spoof
        .send_to(&datagram(666, &Frame::Header(claim(1000))), &to)
        .unwrap();
    spoof.send_to(b"hello", &to).unwrap();
    let tx = run(&["tx", "--to", &rx.addr, "--input", &s(&speech), "--quiet"]);
    assert!(tx.status.success(), "{}", stderr(&tx));
    let (code, j, err) = rx.finish();
    assert_eq!(code, Some(0), "{err}\n{j}");
    assert!(num(&j, "signal_snr_db") > 100.0, "{j}");
    assert!(num(&j, "ignored_datagrams") >= 2.0, "{j}");
}

/// Without `--stream-id`, a UDP stranger who sent a header and data first
/// used to capture the reception (the real stream was ignored). Both ends
/// now default to a stream id derived from the key: the stranger's stream
/// is ignored and the real one received; a transmitter under another key
/// is not taken either.
#[test]
fn a_udp_stranger_sending_a_whole_stream_first_captures_nothing() {
    let speech = sample("speech-16k-mono-s16.wav");
    let rx = start_rx("udp", &["--reference", &s(&speech)]);
    let to = rx.addr.trim_start_matches("udp://").to_string();
    let stranger = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    for f in [
        Frame::Header(claim(8192 - 100)),
        data(0, 2048),
        data(2048, 2048),
    ] {
        stranger.send_to(&datagram(0x5eed, &f), &to).unwrap();
    }
    let tx = run(&["tx", "--to", &rx.addr, "--input", &s(&speech), "--quiet"]);
    assert!(tx.status.success(), "{}", stderr(&tx));
    let (code, j, err) = rx.finish();
    assert_eq!(code, Some(0), "{err}\n{j}");
    assert!(num(&j, "signal_snr_db") > 100.0, "{j}");
    assert!(num(&j, "ignored_datagrams") >= 3.0, "{j}");
    // A sender under another key is another stream.
    let rx = start_rx_waiting("udp", 2, &[]);
    let tx = run(&[
        "tx",
        "--to",
        &rx.addr,
        "--text",
        "hi",
        "--preset",
        "paper",
        "--allow-non-chaotic",
        "--quiet",
    ]);
    assert!(tx.status.success(), "{}", stderr(&tx));
    let (code, _, err) = rx.finish();
    assert_eq!(code, Some(3), "{err}");
    assert!(err.contains("another stream"), "{err}");
}

/// An End frame claiming 2^63 frames, or a sequence number near 2^64,
/// used to be counted as that many lost frames (frames_lost 9.2e18 and
/// 18446744073709551609). No more frames are counted lost than samples.
#[test]
fn absurd_frame_counts_are_not_counted_as_lost_frames() {
    let id = default_key_id();
    let dgram = |f: Frame| datagram(id, &f);
    let with_seq = |seq: u64, first: u64| match data(first, 2048) {
        Frame::Data(d) => Frame::Data(Data { seq, ..d }),
        f => f,
    };
    for (frames, total_frames) in [
        (vec![with_seq(0, 0), with_seq(1, 2048)], 1u64 << 63),
        (
            vec![with_seq(0, 0), with_seq(u64::MAX - 6, 2048)],
            u64::MAX - 5,
        ),
    ] {
        let rx = start_rx_waiting("udp", 5, &["--read-timeout-s", "2"]);
        let to = rx.addr.trim_start_matches("udp://").to_string();
        let sock = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        sock.send_to(&dgram(Frame::Header(claim(4096 - 100))), &to)
            .unwrap();
        for f in frames {
            sock.send_to(&dgram(f), &to).unwrap();
        }
        let end = Frame::End(End {
            total_samples: 4096,
            total_frames,
            crc32: 0,
        });
        for _ in 0..3 {
            sock.send_to(&dgram(end.clone()), &to).unwrap();
        }
        let (_, j, err) = rx.finish();
        assert!(j["frames_lost"].is_number(), "{total_frames}: {err}\n{j}");
        let lost = num(&j, "frames_lost");
        assert!(
            lost <= 4096.0,
            "{total_frames}: frames_lost {lost}\n{err}\n{j}"
        );
    }
}

/// A malformed header under the stream's own id (derived from the key)
/// is the stream's integrity failure on UDP as on TCP (exit 5); it used to
/// be ignored and end as "nothing received" (exit 3). A stranger's
/// malformed datagram (another id) is still only ignored.
#[test]
fn a_malformed_header_under_the_streams_id_is_an_integrity_failure_on_udp() {
    let id = default_key_id();
    let bad = Frame::Header(Header {
        dt: 1e12,
        ..claim(1000)
    });
    for (sender_id, code) in [(id, 5), (id ^ 1, 3)] {
        let rx = start_rx_waiting("udp", 2, &[]);
        let to = rx.addr.trim_start_matches("udp://").to_string();
        let sock = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        sock.send_to(&datagram(sender_id, &bad), &to).unwrap();
        let (got, j, err) = rx.finish();
        assert_eq!(got, Some(code), "{err}");
        assert_eq!(j["exit_code"], code, "{j}");
        if code == 5 {
            assert!(err.contains("header field dt"), "{err}");
        }
    }
}

#[test]
fn a_receiver_given_a_stream_id_accepts_no_other() {
    let rx = start_rx_waiting("udp", 2, &["--stream-id", "00000000000000aa"]);
    let tx = run(&[
        "tx",
        "--to",
        &rx.addr,
        "--text",
        "hi",
        "--quiet",
        "--stream-id",
        "bb",
    ]);
    assert!(tx.status.success(), "{}", stderr(&tx));
    let (code, _, err) = rx.finish();
    assert_eq!(code, Some(3), "{err}");
    assert!(err.contains("another stream (id 00000000000000bb"), "{err}");
}

#[test]
fn a_float_message_beyond_full_scale_comes_back_unclipped() {
    // +6 dBFS float speech-like tones: legal in a float WAV. It used to be
    // clipped on reading, and scored against an equally clipped reference.
    let dir = tempfile::tempdir().unwrap();
    let msg = dir.path().join("hot.wav");
    let spec = hound::WavSpec {
        channels: 1,
        sample_rate: 16_000,
        bits_per_sample: 32,
        sample_format: hound::SampleFormat::Float,
    };
    let mut w = hound::WavWriter::create(&msg, spec).unwrap();
    for i in 0..32_000 {
        let t = i as f32 / 16_000.0;
        w.write_sample(2.0 * (std::f32::consts::TAU * 440.0 * t).sin())
            .unwrap();
    }
    w.finalize().unwrap();
    let t = dir.path().join("t.wav");
    tx_to_file(&t, &["--input", &s(&msg), "--format", "f32"]);
    let out = dir.path().join("rec.wav");
    let j = rx_from_file(&t, &["--reference", &s(&msg), "--output", &s(&out)]);
    assert!(num(&j, "signal_snr_db") > 100.0, "{j}");
    let peak = hound::WavReader::open(&out)
        .unwrap()
        .samples::<f32>()
        .map(|v| v.unwrap().abs())
        .fold(0.0f32, f32::max);
    assert!((peak - 2.0).abs() < 1e-3, "peak {peak}");
}

#[test]
fn a_streamed_wav_on_stdin_goes_through_and_the_message_comes_out_on_stdout() {
    use std::io::Write;
    use std::process::{Command, Stdio};
    let dir = tempfile::tempdir().unwrap();
    let speech = sample("speech-16k-mono-s16.wav");
    // As sox writes to a pipe: the data length is the 0x7FFFF000 marker.
    let mut wav = std::fs::read(&speech).unwrap();
    let data = wav.windows(4).position(|w| w == b"data").unwrap();
    wav[data + 4..data + 8].copy_from_slice(&0x7FFF_F000u32.to_le_bytes());
    wav[4..8].copy_from_slice(&0x7FFF_F024u32.to_le_bytes());
    let t = dir.path().join("t.wav");
    let mut tx = Command::new(exe())
        .args([
            "tx",
            "--input",
            "-",
            "--quiet",
            "--to",
            &format!("file:{}", s(&t)),
        ])
        .stdin(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    tx.stdin.take().unwrap().write_all(&wav).unwrap();
    let o = wait(tx, Duration::from_secs(60));
    assert!(o.status.success(), "{}", stderr(&o));
    // The recovered WAV on stdout, the report on stderr.
    let o = run(&["rx", "--from", &format!("file:{}", s(&t)), "--output", "-"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let out = dir.path().join("out.wav");
    std::fs::write(&out, &o.stdout).unwrap();
    let (a, b) = (
        hound::WavReader::open(&speech).unwrap(),
        hound::WavReader::open(&out).unwrap(),
    );
    assert_eq!((a.spec(), a.duration()), (b.spec(), b.duration()));
    assert!(stderr(&o).contains("status: ok"), "{}", stderr(&o));
    // A failed reception puts nothing on stdout.
    let key = dir.path().join("k.toml");
    std::fs::write(
        &key,
        "[params]\na_neg = -5.8\nu_neg = 0.7\nu_pos = -0.7\nb = -1.0\nc = -0.62\n",
    )
    .unwrap();
    let o = run(&[
        "rx",
        "--from",
        &format!("file:{}", s(&t)),
        "--output",
        "-",
        "--key",
        &s(&key),
    ]);
    assert_eq!(o.status.code(), Some(6), "{}", stderr(&o));
    assert!(o.stdout.is_empty());
}

#[test]
fn a_receiver_whose_stdout_is_closed_finishes_its_work() {
    // `chaomask-rx ... | head -c 0`, a reader that went away: rx used to
    // panic (exit 101) on the report, although the WAV was written.
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("rec.wav");
    let speech = sample("speech-16k-mono-s16.wav");
    let rx = start_rx("tcp", &["--output", &s(&out)]);
    // stderr stays open (held until the end); stdout is closed.
    let Listening {
        mut child,
        addr,
        stderr: _held,
        ..
    } = rx;
    drop(child.stdout.take());
    let tx = run(&["tx", "--to", &addr, "--input", &s(&speech), "--quiet"]);
    assert!(tx.status.success(), "{}", stderr(&tx));
    let o = wait(child, Duration::from_secs(60));
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(!stderr(&o).contains("panicked"), "{}", stderr(&o));
    assert!(out.exists());
}

#[test]
fn the_receivers_help_documents_its_exit_codes() {
    let o = run(&["rx", "--help"]);
    let h = String::from_utf8_lossy(&o.stdout);
    for line in [
        "Exit codes",
        "3  nothing received",
        "4  incomplete",
        "5  integrity",
        "6  not locked",
    ] {
        assert!(h.contains(line), "{line}: {h}");
    }
}

/// A `--metrics-json` that cannot be written used to fail the run, with
/// exit code 1, only after the recovered WAV was published. Its file is
/// now made before anything is received: the run fails first, and
/// nothing is written.
#[test]
fn a_report_that_cannot_be_written_fails_before_the_output_is_published() {
    let dir = tempfile::tempdir().unwrap();
    let t = dir.path().join("t.wav");
    tx_to_file(&t, &["--text", "hi"]);
    let out = dir.path().join("o.txt");
    let m = dir.path().join("no-such-folder").join("m.json");
    let from = format!("file:{}", s(&t));
    let o = run(&[
        "rx",
        "--from",
        &from,
        "--output",
        &s(&out),
        "--metrics-json",
        &s(&m),
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("m.json"), "{}", stderr(&o));
    assert!(!out.exists(), "the output was published");
    let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert_eq!(left.len(), 1, "{left:?}");
}

/// A header whose message gain is under one step of its wire (here 1e-9
/// on the f32 wire, whose step for a unit carrier is 1.2e-7) is received
/// with a note saying the message is below what the wire resolves; the
/// transmitter's own level (0.01) gets none.
#[test]
fn a_message_gain_under_the_wires_step_is_noted() {
    let (a, b) = (data(0, 4096), data(4096, 4096));
    let b = match b {
        Frame::Data(d) => Frame::Data(Data { seq: 1, ..d }),
        f => f,
    };
    for (gain, noted) in [(1e-9, true), (0.01, false)] {
        let h = Header {
            msg_gain: gain,
            ..claim(8192 - 100)
        };
        let mut crc = chaomask_channel::Crc::with_header(&h);
        for f in [&a, &b] {
            if let Frame::Data(d) = f {
                crc.update(d.format, &d.pairs);
            }
        }
        let end = Frame::End(End {
            total_samples: 8192,
            total_frames: 2,
            crc32: crc.value(),
        });
        let (_, err, j, _, _) = feed(&raw(&[Frame::Header(h), a.clone(), b.clone(), end.clone()]));
        let notes = j["notes"].to_string();
        assert_eq!(
            notes.contains("under one step of the f32 wire"),
            noted,
            "{gain}: {notes}\n{err}"
        );
    }
}

/// A stdout that fails (a full disk) after the work is done: tx used to
/// panic (exit 101) after writing its file, rx to exit 1 without saying
/// that its output was written. Both now exit 1 naming what was made.
#[cfg(target_os = "linux")]
#[test]
fn a_failing_stdout_is_an_error_that_names_what_was_made() {
    use std::process::{Command, Stdio};
    let dir = tempfile::tempdir().unwrap();
    let t = dir.path().join("t.wav");
    let full = || Stdio::from(std::fs::File::create("/dev/full").unwrap());
    let o = Command::new(exe())
        .args(["tx", "--text", "hi", "--to", &format!("file:{}", s(&t))])
        .stdout(full())
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("was made, but the report could not be printed"),
        "{}",
        stderr(&o)
    );
    assert!(t.exists());
    let out = dir.path().join("o.txt");
    let o = Command::new(exe())
        .args([
            "rx",
            "--from",
            &format!("file:{}", s(&t)),
            "--output",
            &s(&out),
        ])
        .stdout(full())
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(
        stderr(&o).contains(&format!(
            "{} was written, but the report could not be printed",
            s(&out)
        )),
        "{}",
        stderr(&o)
    );
    assert_eq!(std::fs::read_to_string(&out).unwrap(), "hi");
}

/// Standard input is named as such in errors, not by the spool's path
/// (it used to read "/proc/self/fd/9: not a usable message WAV file").
#[test]
fn standard_input_is_named_in_errors() {
    use std::io::Write;
    use std::process::{Command, Stdio};
    let dir = tempfile::tempdir().unwrap();
    let mut child = Command::new(exe())
        .args(["tx", "--input", "-", "--quiet"])
        .args(["--to", &format!("file:{}", s(&dir.path().join("t.wav")))])
        .stdin(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    child.stdin.take().unwrap().write_all(b"not a wav").unwrap();
    let o = wait(child, HANG);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(
        e.contains("standard input: not a usable message WAV file"),
        "{e}"
    );
    assert!(!e.contains("/proc/"), "{e}");
}

/// Flags checked evenly: the payload's flags given with an audio message
/// are refused (they were silently ignored), a huge value is shown in
/// exponent form (it was printed with 309 digits), and a missing output
/// folder is named (the error named tempfile's random part file).
#[test]
fn flags_are_checked_evenly_and_shown_plainly() {
    let dir = tempfile::tempdir().unwrap();
    let speech = s(&sample("speech-16k-mono-s16.wav"));
    let to = format!("file:{}", s(&dir.path().join("t.wav")));
    for (flag, value) in [
        ("--depth", "0"),
        ("--bits-per-symbol", "99"),
        ("--symbol-len", "0"),
    ] {
        let o = run(&["tx", "--input", &speech, "--to", &to, flag, value]);
        assert_eq!(o.status.code(), Some(1), "{flag}: {}", stderr(&o));
        assert!(
            stderr(&o).contains(&format!("{flag} is for a text or a file")),
            "{}",
            stderr(&o)
        );
    }
    let o = run(&["tx", "--input", &speech, "--to", &to, "--level-db", "1e308"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("--level-db = 1e308 is outside"),
        "{}",
        stderr(&o)
    );
    assert!(stderr(&o).len() < 200, "{}", stderr(&o));
    let missing = dir.path().join("no-such-folder").join("t.wav");
    let o = run(&[
        "tx",
        "--text",
        "hi",
        "--to",
        &format!("file:{}", s(&missing)),
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("no-such-folder does not exist"),
        "{}",
        stderr(&o)
    );
    assert!(!stderr(&o).contains(".part"), "{}", stderr(&o));
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}
