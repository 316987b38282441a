//! Unit tests of the message audio: every format round trip, hand-made and
//! broken headers, the writer's file handling, and the resampler's length,
//! alignment and agreement with rubato.

use std::path::{Path, PathBuf};

use rubato::Resampler as _;
use rubato::audioadapter_buffers::direct::InterleavedSlice;

use super::resample::{aligned_fft, expected_len};
use super::*;
use crate::error::ChannelError;

use proptest::prelude::*;

const FORMATS: [(u16, bool); 5] = [
    (8, false),
    (16, false),
    (24, false),
    (32, false),
    (32, true),
];

/// A deterministic test signal in [-0.99, 0.99] with values off every grid.
fn signal(n: usize) -> Vec<f64> {
    (0..n)
        .map(|i| {
            let t = i as f64;
            0.6 * (t * 0.0173).sin() + 0.39 * (t * 0.731 + 0.2).sin()
        })
        .collect()
}

fn write_file(path: &Path, rate: u32, bits: u16, float: bool, x: &[f64]) -> u64 {
    let mut w = MessageWriter::create(path, rate, bits, float, false).unwrap();
    // Odd pieces, to exercise the streaming path.
    for piece in x.chunks(777) {
        w.write(piece).unwrap();
    }
    w.finish().unwrap()
}

fn read_all(path: &Path, piece: usize) -> (WavInfo, Vec<f64>) {
    let mut r = MessageReader::open(path).unwrap();
    let mut out = Vec::new();
    loop {
        let n = r.read_mono(&mut out, piece).unwrap();
        assert!(n <= piece);
        if n == 0 {
            break;
        }
    }
    assert_eq!(r.read_mono(&mut out, piece).unwrap(), 0, "stays at the end");
    (r.info(), out)
}

#[test]
fn message_round_trips_every_format_to_its_precision() {
    let dir = tempfile::tempdir().unwrap();
    let x = signal(20_001);
    for (bits, float) in FORMATS {
        let path = dir.path().join(format!("sig-{bits}-{float}.wav"));
        assert_eq!(write_file(&path, 22050, bits, float, &x), x.len() as u64);
        let (info, y) = read_all(&path, 1000);
        assert_eq!(
            info,
            WavInfo {
                sample_rate: 22050,
                channels: 1,
                bits,
                float,
                frames: x.len() as u64
            }
        );
        assert_eq!(y.len(), x.len());
        for (a, b) in x.iter().zip(&y) {
            if float {
                assert_eq!(*b, f64::from(*a as f32), "{bits}-bit float");
            } else {
                let half_lsb = 0.5 / f64::from(1u32 << (bits - 1));
                assert!((a - b).abs() <= half_lsb, "{bits}-bit: {a} -> {b}");
            }
        }
        // Codes on the grid come back exactly, the extremes included.
        let scale = f64::from(1u32 << if float { 23 } else { bits - 1 });
        let grid = [-1.0, -0.5, 0.0, 1.0 / scale, 0.25, 1.0 - 1.0 / scale];
        let path = dir.path().join(format!("grid-{bits}-{float}.wav"));
        write_file(&path, 8000, bits, float, &grid);
        assert_eq!(read_message(&path).unwrap().1, grid, "{bits}-bit grid");
    }
}

#[test]
fn message_writer_clamps_and_rounds() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("clamp-s16.wav");
    let x = [
        1.5,
        -2.0,
        1.0,
        f64::NAN,
        (3.0 + 0.4) / 32768.0,
        (3.0 + 0.6) / 32768.0,
    ];
    write_file(&path, 8000, 16, false, &x);
    let (_, y) = read_message(&path).unwrap();
    let want = [32767.0, -32768.0, 32767.0, 0.0, 3.0, 4.0].map(|v| v / 32768.0);
    assert_eq!(y, want);
    // Float keeps what is beyond full scale (legal in a float WAV); only
    // NaN is changed, and counted.
    let path = dir.path().join("clamp-f32.wav");
    let mut w = MessageWriter::create(&path, 8000, 32, true, false).unwrap();
    w.write(&[1.5, -2.0, f64::NAN]).unwrap();
    assert_eq!(w.clipped(), 1);
    w.finish().unwrap();
    assert_eq!(read_message(&path).unwrap().1, [1.5, -2.0, 0.0]);
    let path = dir.path().join("count-s16.wav");
    let mut w = MessageWriter::create(&path, 8000, 16, false, false).unwrap();
    w.write(&[1.5, 0.5, -1.0, -1.25]).unwrap();
    assert_eq!(w.clipped(), 2);
}

#[test]
fn a_float_message_that_is_not_finite_is_refused_naming_the_sample() {
    let dir = tempfile::tempdir().unwrap();
    for (bad, name) in [(f32::NAN, "NaN"), (f32::INFINITY, "inf")] {
        let path = dir.path().join(format!("{name}.wav"));
        let spec = hound::WavSpec {
            channels: 2,
            sample_rate: 8000,
            bits_per_sample: 32,
            sample_format: hound::SampleFormat::Float,
        };
        let mut h = hound::WavWriter::create(&path, spec).unwrap();
        for i in 0..100 {
            h.write_sample(if i == 77 { bad } else { 0.25 }).unwrap();
        }
        h.finalize().unwrap();
        let e = read_message(&path).unwrap_err().to_string();
        assert!(
            e.contains("sample 38 (channel 1)") && e.contains(name),
            "{e}"
        );
    }
}

#[test]
fn message_writer_output_is_read_by_hound() {
    let dir = tempfile::tempdir().unwrap();
    let x = signal(301); // odd, so 8-bit data needs a pad byte
    for (bits, float) in FORMATS {
        let path = dir.path().join(format!("hound-{bits}-{float}.wav"));
        write_file(&path, 44100, bits, float, &x);
        let mut h = hound::WavReader::open(&path).unwrap();
        let spec = h.spec();
        assert_eq!(
            (spec.channels, spec.sample_rate, spec.bits_per_sample),
            (1, 44100, bits)
        );
        assert_eq!(spec.sample_format == hound::SampleFormat::Float, float);
        assert_eq!(h.duration(), 301);
        let theirs: Vec<f64> = if float {
            h.samples::<f32>().map(|s| f64::from(s.unwrap())).collect()
        } else {
            let scale = f64::from(1u32 << (bits - 1));
            h.samples::<i32>()
                .map(|s| f64::from(s.unwrap()) / scale)
                .collect()
        };
        assert_eq!(
            theirs,
            read_message(&path).unwrap().1,
            "{bits}-bit float={float}"
        );
    }
}

#[test]
fn message_stereo_and_multichannel_are_downmixed_to_the_mean() {
    let dir = tempfile::tempdir().unwrap();
    // hound writes 16-bit stereo as plain PCM, 24-bit and 3+ channels as
    // WAVE_FORMAT_EXTENSIBLE: both header kinds get read.
    for (channels, bits) in [(2u16, 16u16), (2, 24), (3, 16), (4, 32)] {
        let path = dir.path().join(format!("mix-{channels}ch-s{bits}.wav"));
        let spec = hound::WavSpec {
            channels,
            sample_rate: 16000,
            bits_per_sample: bits,
            sample_format: hound::SampleFormat::Int,
        };
        let scale = f64::from(1u32 << (bits - 1));
        let mut w = hound::WavWriter::create(&path, spec).unwrap();
        let mut want = Vec::new();
        for i in 0..1000i32 {
            let mut sum = 0.0;
            for c in 0..i32::from(channels) {
                let code = (i * 37 + c * 1001) % 20000 - 10000;
                w.write_sample(code).unwrap();
                sum += f64::from(code) / scale;
            }
            want.push(sum / f64::from(channels));
        }
        w.finalize().unwrap();
        let (info, y) = read_all(&path, 333);
        assert_eq!(
            (info.channels, info.bits, info.float, info.frames),
            (channels, bits, false, 1000)
        );
        for (a, b) in want.iter().zip(&y) {
            assert!((a - b).abs() < 1e-15, "{channels}ch {bits}-bit: {a} vs {b}");
        }
    }
    // And float stereo.
    let path = dir.path().join("mix-2ch-f32.wav");
    let spec = hound::WavSpec {
        channels: 2,
        sample_rate: 48000,
        bits_per_sample: 32,
        sample_format: hound::SampleFormat::Float,
    };
    let mut w = hound::WavWriter::create(&path, spec).unwrap();
    for (l, r) in [(0.5f32, -0.25f32), (1.0, 1.0), (-0.75, 0.25)] {
        w.write_sample(l).unwrap();
        w.write_sample(r).unwrap();
    }
    w.finalize().unwrap();
    let (info, y) = read_message(&path).unwrap();
    assert!(info.float);
    assert_eq!(y, [0.125, 1.0, -0.25]);
}

/// A hand-made WAV: `fmt ` from the fields, extra chunks, then `data`
/// declaring `declared` bytes followed by `data`.
fn wav(fmt: &[u8], extra: &[(&[u8; 4], u32, &[u8])], declared: u32, data: &[u8]) -> Vec<u8> {
    let mut b = b"RIFF\0\0\0\0WAVE".to_vec();
    for (id, len, body) in extra {
        b.extend_from_slice(*id);
        b.extend_from_slice(&len.to_le_bytes());
        b.extend_from_slice(body);
    }
    b.extend_from_slice(b"fmt ");
    b.extend_from_slice(&(fmt.len() as u32).to_le_bytes());
    b.extend_from_slice(fmt);
    b.extend_from_slice(b"data");
    b.extend_from_slice(&declared.to_le_bytes());
    b.extend_from_slice(data);
    let riff = (b.len() - 8) as u32;
    b[4..8].copy_from_slice(&riff.to_le_bytes());
    b
}

fn fmt(tag: u16, channels: u16, rate: u32, bits: u16) -> Vec<u8> {
    let align = channels * bits.div_ceil(8);
    let mut f = Vec::new();
    f.extend_from_slice(&tag.to_le_bytes());
    f.extend_from_slice(&channels.to_le_bytes());
    f.extend_from_slice(&rate.to_le_bytes());
    f.extend_from_slice(&(rate * u32::from(align)).to_le_bytes());
    f.extend_from_slice(&align.to_le_bytes());
    f.extend_from_slice(&bits.to_le_bytes());
    f
}

fn open_bytes(
    name: &str,
    bytes: &[u8],
) -> (
    tempfile::TempDir,
    PathBuf,
    Result<MessageReader, ChannelError>,
) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join(name);
    std::fs::write(&path, bytes).unwrap();
    let r = MessageReader::open(&path);
    (dir, path, r)
}

/// Opens `bytes` expecting `BadMessage` whose text names the file and
/// contains every one of `needles`.
fn expect_bad(bytes: &[u8], needles: &[&str]) {
    let (_dir, path, r) = open_bytes("bad-input.wav", bytes);
    let err = r.expect_err("must be refused");
    assert!(matches!(err, ChannelError::BadMessage { .. }), "{err:?}");
    let text = err.to_string();
    assert!(text.contains(&path.display().to_string()), "{text}");
    for n in needles {
        assert!(text.contains(n), "{text:?} lacks {n:?}");
    }
}

#[test]
fn message_hand_made_header_is_read() {
    let data: Vec<u8> = [0i16, 16384, -32768]
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    // An unknown odd-sized chunk (with its pad byte) before fmt is skipped.
    let bytes = wav(
        &fmt(1, 1, 8000, 16),
        &[(b"LIST", 3, &[1, 2, 3, 0])],
        6,
        &data,
    );
    let (_d, _p, r) = open_bytes("ok.wav", &bytes);
    let mut r = r.unwrap();
    assert_eq!(r.info().frames, 3);
    let mut y = Vec::new();
    r.read_mono(&mut y, 10).unwrap();
    assert_eq!(y, [0.0, 0.5, -1.0]);
}

#[test]
fn message_bad_files_are_errors_not_panics() {
    let pcm = fmt(1, 1, 8000, 16);
    let data = [0u8; 200];
    expect_bad(b"", &["0 bytes", "too short"]);
    expect_bad(b"RIFF", &["4 bytes"]);
    expect_bad(
        b"hello, this is plainly not a wav file at all",
        &["not a WAV file", "hello"],
    );
    expect_bad(b"RIFX\0\0\0\0WAVEfmt ", &["RIFX"]);
    expect_bad(b"RIFF\0\0\0\0WAVE", &["no data chunk"]);
    // Empty: a data chunk of 0 frames (and of 1 byte: less than a frame).
    expect_bad(&wav(&pcm, &[], 0, &[]), &["0 frames"]);
    expect_bad(&wav(&pcm, &[], 1, &[7]), &["0 frames"]);
    // Absurd sizes are refused before anything is allocated.
    expect_bad(
        &wav(&pcm, &[(b"LIST", 0xFFFF_FFF0, &[])], 200, &data),
        &["LIST", "4294967280"],
    );
    let mut huge_fmt = b"RIFF\0\0\0\0WAVEfmt ".to_vec();
    huge_fmt.extend_from_slice(&0xFFFF_FFFFu32.to_le_bytes());
    huge_fmt.extend_from_slice(&[0; 64]);
    expect_bad(&huge_fmt, &["4294967295"]);
    let mut small_fmt = pcm.clone();
    small_fmt.truncate(14);
    expect_bad(
        &wav(&small_fmt, &[], 200, &data),
        &["fmt chunk of 14 bytes"],
    );
    expect_bad(
        &wav(&[0; 100], &[], 200, &data),
        &["fmt chunk of 100 bytes"],
    );
    // Unsupported formats, each named with its value.
    expect_bad(
        &wav(&fmt(3, 1, 8000, 64), &[], 200, &data),
        &["64-bit float"],
    );
    expect_bad(
        &wav(&fmt(6, 1, 8000, 8), &[], 200, &data),
        &["format tag 6", "A-law"],
    );
    expect_bad(
        &wav(&fmt(7, 1, 8000, 8), &[], 200, &data),
        &["format tag 7", "mu-law"],
    );
    expect_bad(
        &wav(&fmt(2, 1, 8000, 4), &[], 200, &data),
        &["format tag 2", "ADPCM"],
    );
    expect_bad(
        &wav(&fmt(1, 1, 8000, 12), &[], 200, &data),
        &["12-bit integer"],
    );
    expect_bad(&wav(&fmt(1, 0, 8000, 16), &[], 200, &data), &["0 channels"]);
    expect_bad(
        &wav(&fmt(1, 33, 8000, 16), &[], 200, &[0; 66]),
        &["33 channels"],
    );
    expect_bad(
        &wav(&fmt(1, 1, 0, 16), &[], 200, &data),
        &["sample rate 0 Hz"],
    );
    expect_bad(
        &wav(&fmt(1, 1, 2_000_000, 16), &[], 200, &data),
        &["2000000 Hz"],
    );
    let mut misaligned = pcm.clone();
    misaligned[12] = 3;
    expect_bad(&wav(&misaligned, &[], 200, &data), &["block align 3"]);
    // data before fmt.
    let mut no_fmt = b"RIFF\0\0\0\0WAVEdata".to_vec();
    no_fmt.extend_from_slice(&4u32.to_le_bytes());
    no_fmt.extend_from_slice(&[0; 4]);
    expect_bad(&no_fmt, &["before the fmt chunk"]);
    // Extensible with a 64-bit float sub-format.
    let mut ext = fmt(0xFFFE, 1, 8000, 64);
    ext.extend_from_slice(&22u16.to_le_bytes());
    ext.extend_from_slice(&64u16.to_le_bytes());
    ext.extend_from_slice(&4u32.to_le_bytes());
    ext.extend_from_slice(&3u16.to_le_bytes());
    ext.extend_from_slice(&SUBTYPE_TAIL);
    expect_bad(&wav(&ext, &[], 200, &data), &["64-bit float"]);
    // Extensible in a 16-byte fmt chunk (found by the message_wav fuzz
    // target: explaining hound's refusal read past the chunk).
    expect_bad(
        &wav(&fmt(0xFFFE, 1, 8000, 16), &[], 200, &data),
        &["WAVE_FORMAT_EXTENSIBLE fmt chunk of 16 bytes is too short"],
    );
}

#[test]
fn message_truncated_file_is_an_error() {
    let bytes = wav(&fmt(1, 2, 8000, 16), &[], 1000, &[0; 100]);
    let (_d, path, r) = open_bytes("truncated.wav", &bytes);
    match r {
        Err(ChannelError::TruncatedWav {
            path: p,
            declared: 1000,
            available: 100,
        }) => {
            assert_eq!(p, path);
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn message_every_truncation_of_a_valid_file_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    for (bits, float) in FORMATS {
        let path = dir.path().join("whole.wav");
        let mut w = MessageWriter::create(&path, 8000, bits, float, true).unwrap();
        w.write(&signal(5)).unwrap();
        w.finish().unwrap();
        let whole = std::fs::read(&path).unwrap();
        // Dropping only the pad byte (odd data) still leaves every frame.
        let pad = 5 * usize::from(bits / 8) % 2;
        for len in 0..whole.len() - pad {
            std::fs::write(&path, &whole[..len]).unwrap();
            assert!(
                MessageReader::open(&path).is_err(),
                "{bits}-bit cut at {len}"
            );
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]
    #[test]
    fn message_reader_never_panics(tail in proptest::collection::vec(any::<u8>(), 0..200),
                                   fmt_len in 0u32..80, tag in 0u16..8, bits in 0u16..70,
                                   channels in 0u16..40, declared in any::<u32>()) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("fuzz.wav");
        let mut b = b"RIFF\0\0\0\0WAVEfmt ".to_vec();
        b.extend_from_slice(&fmt_len.to_le_bytes());
        let mut f = fmt(tag, channels, 8000, bits);
        f.resize(fmt_len as usize, 0);
        b.extend_from_slice(&f);
        b.extend_from_slice(b"data");
        b.extend_from_slice(&declared.to_le_bytes());
        b.extend_from_slice(&tail);
        std::fs::write(&path, &b).unwrap();
        if let Ok(mut r) = MessageReader::open(&path) {
            let mut out = Vec::new();
            while r.read_mono(&mut out, 64).unwrap() > 0 {}
            prop_assert_eq!(out.len() as u64, r.info().frames);
            prop_assert!(out.iter().all(|v| (-1.0..=1.0).contains(v)));
        }
        std::fs::write(&path, &tail).unwrap();
        let _ = MessageReader::open(&path);
    }
}

#[test]
fn message_writer_refuses_to_overwrite_without_force() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("exists.wav");
    std::fs::write(&path, b"precious").unwrap();
    let err = MessageWriter::create(&path, 8000, 16, false, false).unwrap_err();
    assert!(
        matches!(&err, ChannelError::FileExists { path: p } if *p == path),
        "{err:?}"
    );
    assert_eq!(std::fs::read(&path).unwrap(), b"precious");
    // Created meanwhile: finish refuses too, leaving the other file alone.
    std::fs::remove_file(&path).unwrap();
    let mut w = MessageWriter::create(&path, 8000, 16, false, false).unwrap();
    w.write(&[0.5]).unwrap();
    std::fs::write(&path, b"precious").unwrap();
    assert!(matches!(w.finish(), Err(ChannelError::FileExists { .. })));
    assert_eq!(std::fs::read(&path).unwrap(), b"precious");
    // With force it is replaced.
    let mut w = MessageWriter::create(&path, 8000, 16, false, true).unwrap();
    w.write(&[0.5]).unwrap();
    assert_eq!(w.finish().unwrap(), 1);
    assert_eq!(read_message(&path).unwrap().1, [0.5]);
    // Only the destination is left: no temporary files.
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
}

#[test]
fn message_writer_dropped_unfinished_leaves_no_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("abandoned.wav");
    let mut w = MessageWriter::create(&path, 8000, 24, false, false).unwrap();
    w.write(&signal(10_000)).unwrap();
    drop(w);
    assert!(!path.exists());
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}

#[test]
fn message_writer_refuses_unsupported_formats() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("never.wav");
    for (bits, float, rate) in [
        (12, false, 8000),
        (64, true, 8000),
        (16, true, 8000),
        (16, false, 0),
    ] {
        let err = MessageWriter::create(&path, rate, bits, float, false).unwrap_err();
        assert!(matches!(err, ChannelError::BadMessage { .. }), "{err:?}");
    }
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}

fn sine(n: usize, f: f64, rate: f64, amp: f64) -> Vec<f64> {
    (0..n)
        .map(|i| amp * (std::f64::consts::TAU * f * i as f64 / rate).sin())
        .collect()
}

/// Error of `y` against `x` over `x`'s power, in dB.
fn error_db(x: &[f64], y: &[f64]) -> f64 {
    let e: f64 = x.iter().zip(y).map(|(a, b)| (a - b).powi(2)).sum();
    let p: f64 = x.iter().map(|a| a * a).sum();
    10.0 * (e / p).log10()
}

#[test]
fn message_resampler_round_trip_16k_48k_16k_is_below_minus_60_db() {
    let x = sine(16_000, 1000.0, 16_000.0, 0.5);
    let up = resample_all(&x, 16_000, 48_000).unwrap();
    assert_eq!(up.len(), 48_000);
    // Up-sampled against the analytic sine: the delay is trimmed exactly.
    let truth = sine(48_000, 1000.0, 48_000.0, 0.5);
    let edge = 480; // 10 ms, where the abrupt start and end ring
    let up_db = error_db(&truth[edge..48_000 - edge], &up[edge..48_000 - edge]);
    let back = resample_all(&up, 48_000, 16_000).unwrap();
    assert_eq!(back.len(), 16_000);
    let e = 160;
    let mid_db = error_db(&x[e..16_000 - e], &back[e..16_000 - e]);
    let all_db = error_db(&x, &back);
    println!(
        "16k->48k vs analytic: {up_db:.1} dB; 16k->48k->16k: {mid_db:.1} dB (10 ms edges excluded), {all_db:.1} dB (whole)"
    );
    assert!(up_db < -60.0, "{up_db} dB");
    assert!(mid_db < -60.0, "{mid_db} dB");
}

#[test]
fn message_resampler_aligns_44k1_to_48k() {
    let x = sine(44_100, 1000.0, 44_100.0, 0.5);
    let y = resample_all(&x, 44_100, 48_000).unwrap();
    assert_eq!(y.len(), 48_000);
    let truth = sine(48_000, 1000.0, 48_000.0, 0.5);
    let db = error_db(&truth[480..47_520], &y[480..47_520]);
    println!("44.1k->48k vs analytic: {db:.1} dB");
    assert!(db < -60.0, "{db} dB");
}

#[test]
fn message_resampler_output_length_is_exact() {
    let pairs = [
        (16_000, 48_000),
        (48_000, 16_000),
        (44_100, 48_000),
        (48_000, 44_100),
        (8_000, 11_025),
        (16_000, 1_000_000),
        (1_000_000, 16_000),
        (3, 2),
        (22_050, 22_050),
    ];
    for (from, to) in pairs {
        for n in [0usize, 1, 2, 7, 1023, 1024, 1025, 5000] {
            let x = signal(n);
            let y = resample_all(&x, from, to).unwrap();
            let want = (n as f64 * f64::from(to) / f64::from(from)).round() as usize;
            assert_eq!(y.len(), want, "{from}->{to}, n = {n}");
            assert!(y.iter().all(|v| v.is_finite()));
        }
    }
    assert_eq!(expected_len(1, 2, 1), 1, "a half rounds up");
    assert_eq!(
        expected_len(u64::from(u32::MAX), 1, MAX_SAMPLE_RATE),
        u64::from(u32::MAX) * 1_000_000
    );
}

#[test]
fn message_resampler_streaming_in_odd_chunks_equals_resample_all() {
    let x = signal(30_011);
    for (from, to) in [
        (16_000, 48_000),
        (48_000, 16_000),
        (44_100, 48_000),
        (16_000, 16_000),
    ] {
        let whole = resample_all(&x, from, to).unwrap();
        let mut r = Resampler::new(from, to).unwrap();
        for round in 0..2 {
            // The second round checks that finish left it ready for reuse.
            let mut out = Vec::new();
            let mut rest = &x[..];
            for size in [1usize, 7, 333, 1023, 0, 4099, 17].iter().cycle() {
                if rest.is_empty() {
                    break;
                }
                let (now, later) = rest.split_at((*size).min(rest.len()));
                r.process(now, &mut out).unwrap();
                rest = later;
            }
            r.finish(&mut out).unwrap();
            assert_eq!(out, whole, "{from}->{to}, round {round}");
        }
    }
}

#[test]
fn message_resampler_matches_rubato_process_all() {
    let x = signal(10_007);
    for (from, to) in [(16_000, 48_000), (48_000, 16_000), (44_100, 48_000)] {
        let ours = resample_all(&x, from, to).unwrap();
        // The same block choice as ours; rubato trims its own delay.
        let mut fft = aligned_fft(from, to).unwrap();
        let input = InterleavedSlice::new(&x[..], 1, x.len()).unwrap();
        let theirs = fft.process_all(&input, x.len(), None).unwrap().take_data();
        assert!(theirs.len() >= ours.len());
        let worst = ours
            .iter()
            .zip(&theirs)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(worst < 1e-12, "{from}->{to}: {worst}");
    }
}

#[test]
fn message_resampler_refuses_bad_rates() {
    for (from, to) in [
        (0, 16_000),
        (16_000, 0),
        (16_000, 1_000_001),
        (999_983, 1_000_000),
    ] {
        let err = Resampler::new(from, to).unwrap_err();
        assert!(matches!(err, ChannelError::Resample { .. }), "{err:?}");
        assert!(err.to_string().contains(&from.to_string()), "{err}");
    }
}

#[test]
fn message_resampler_has_no_fractional_lag() {
    // A 100 Hz sine's phase after resampling gives the residual lag to a
    // thousandth of a sample; rubato's own `output_delay` is half a
    // sample off for some of these block sizes.
    let pairs = [
        (44_100, 48_000),
        (48_000, 44_100),
        (16_000, 48_000),
        (48_000, 16_000),
        (8_000, 11_025),
        (11_025, 8_000),
        (22_050, 16_000),
        (3, 2),
    ];
    for (from, to) in pairs {
        let f = f64::from(from.min(to)) / 40.0;
        let x = sine(20_000, f, f64::from(from), 1.0);
        let y = resample_all(&x, from, to).unwrap();
        let w = std::f64::consts::TAU * f / f64::from(to);
        // Least squares y ~ a sin(wi) + b cos(wi) over the middle half.
        let (mut ss, mut sc, mut cc, mut ys, mut yc) = (0.0, 0.0, 0.0, 0.0, 0.0);
        let m = y.len();
        for (i, v) in y.iter().enumerate().take(3 * m / 4).skip(m / 4) {
            let (si, ci) = (w * i as f64).sin_cos();
            (ss, sc, cc) = (ss + si * si, sc + si * ci, cc + ci * ci);
            (ys, yc) = (ys + v * si, yc + v * ci);
        }
        let det = ss * cc - sc * sc;
        let (a, b) = ((ys * cc - yc * sc) / det, (yc * ss - ys * sc) / det);
        let lag = -b.atan2(a) / w;
        assert!(lag.abs() < 1e-3, "{from}->{to}: lag {lag} output samples");
    }
}

#[test]
fn message_resampler_takes_non_finite_and_huge_samples_without_panicking() {
    // Found by the receive_path fuzz target: NaN, infinite or huge
    // samples (a damaged f32 transmission file, a tiny msg_gain) made
    // rubato's inverse FFT fail and panic. They come out as silence or
    // clamped; the output keeps its length and stays finite.
    let bad = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, f64::MAX, -1e300];
    for (from, to) in [(8_000, 8_008), (48_000, 16_000), (16_000, 48_000)] {
        for &v in &bad {
            let mut x = signal(3000);
            x[1500] = v;
            let y = resample_all(&x, from, to).unwrap();
            assert_eq!(y.len() as u64, expected_len(3000, from, to), "{v}");
            assert!(y.iter().all(|s| s.is_finite()), "{from}->{to}, {v}");
        }
    }
    // Samples of any ordinary size pass as before.
    let x: Vec<f64> = signal(3000).iter().map(|v| v * 1e6).collect();
    let y = resample_all(&x, 16_000, 48_000).unwrap();
    let z: Vec<f64> = resample_all(&signal(3000), 16_000, 48_000)
        .unwrap()
        .iter()
        .map(|v| v * 1e6)
        .collect();
    assert!(
        y.iter()
            .zip(&z)
            .all(|(a, b)| (a - b).abs() <= 1e-6 * b.abs().max(1.0))
    );
}

/// Every sample of a hound reading to its end, normalised as the message
/// reader does (integers over 2^(bits-1)), with the spec; `None` when
/// hound refuses the file or fails before its end.
fn hound_reading(path: &Path) -> Option<(hound::WavSpec, Vec<f64>)> {
    let mut h = hound::WavReader::open(path).ok()?;
    let spec = h.spec();
    let samples = match spec.sample_format {
        hound::SampleFormat::Float => h
            .samples::<f32>()
            .map(|s| s.map(f64::from))
            .collect::<Result<Vec<_>, _>>(),
        hound::SampleFormat::Int => {
            let scale = f64::from(1u32 << (spec.bits_per_sample.clamp(1, 32) - 1));
            h.samples::<i32>()
                .map(|s| s.map(|v| f64::from(v) / scale))
                .collect::<Result<Vec<_>, _>>()
        }
    };
    Some((spec, samples.ok()?))
}

/// The mean of each frame of interleaved `samples`, as the reader
/// downmixes (mono as it is).
fn downmix(samples: &[f64], channels: usize) -> Vec<f64> {
    if channels == 1 {
        return samples.to_vec();
    }
    samples
        .chunks_exact(channels)
        .map(|f| f.iter().sum::<f64>() / channels as f64)
        .collect()
}

#[test]
fn message_reads_every_hound_test_sample_hound_reads() {
    // hound 3.5.1's own `testsamples/` (channel/tests/data/hound/README.md).
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/hound");
    let mut files: Vec<PathBuf> = [root.clone(), root.join("fuzz")]
        .iter()
        .flat_map(|d| std::fs::read_dir(d).unwrap())
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "wav"))
        .collect();
    files.sort();
    assert_eq!(files.len(), 22, "{files:?}");
    let mut read = Vec::new();
    for path in &files {
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        let ours = read_message(path);
        let Some((spec, samples)) = hound_reading(path) else {
            // Nothing hound refuses here is a message either.
            assert!(ours.is_err(), "{name}: hound refuses it, we read it");
            println!("{name}: refused by both: {}", ours.unwrap_err());
            continue;
        };
        let (info, y) = ours.unwrap_or_else(|e| panic!("{name}: hound reads it, we refuse: {e}"));
        let channels = usize::from(spec.channels);
        assert_eq!(
            info,
            WavInfo {
                sample_rate: spec.sample_rate,
                channels: spec.channels,
                bits: spec.bits_per_sample,
                float: spec.sample_format == hound::SampleFormat::Float,
                frames: (samples.len() / channels) as u64,
            },
            "{name}"
        );
        let want = downmix(&samples, channels);
        assert!(
            y.iter()
                .map(|v| v.to_bits())
                .eq(want.iter().map(|v| v.to_bits())),
            "{name}: {y:?} vs hound's {want:?}"
        );
        // From memory, the same.
        let bytes = std::fs::read(path).unwrap();
        let (info2, y2) = read_message_from(std::io::Cursor::new(bytes), path).unwrap();
        assert_eq!((info2, &y2), (info, &y), "{name} from memory");
        read.push(name);
    }
    println!("read: {read:?}");
    // All 16 outside `fuzz/` (both 24-bit-in-4-byte files among them); the
    // 6 in `fuzz/` are refused by both.
    assert_eq!(read.len(), 16, "{read:?}");
    assert!(
        read.iter()
            .any(|n| n.starts_with("pcmwaveformat-24bit-4byte"))
    );
    assert!(
        read.iter()
            .any(|n| n.starts_with("waveformatextensible-24bit-4byte"))
    );
}

/// issue 21: a legal WAVE_FORMAT_PCM file with 24-bit samples in 4-byte
/// containers (block align 8 for stereo, as `arecord -f S24_LE` writes)
/// was refused ("block align 8 bytes disagrees with 2 channels of 24
/// bit"); hound reads it, and so does the reader now.
#[test]
fn message_24_bit_samples_in_4_byte_containers_are_read() {
    let rate = 48_000u32;
    let mut f = fmt(1, 2, rate, 24);
    f[8..12].copy_from_slice(&(rate * 8).to_le_bytes());
    f[12..14].copy_from_slice(&8u16.to_le_bytes());
    // (left, right) codes; the container's top byte is the sign
    // extension, or garbage hound masks off.
    let frames: [(i32, i32); 4] = [(0x7F_FFFF, -0x80_0000), (0x40_0000, 0), (-1, 1), (5, -7)];
    let mut data = Vec::new();
    for (i, (l, r)) in frames.iter().enumerate() {
        let top = if i == 3 { 0xA5 } else { 0 };
        for v in [l, r] {
            let mut b = v.to_le_bytes();
            if top != 0 {
                b[3] = top;
            }
            data.extend_from_slice(&b);
        }
    }
    let bytes = wav(&f, &[], data.len() as u32, &data);
    let want: Vec<f64> = frames
        .iter()
        .map(|&(l, r)| (f64::from(l) / 8388608.0 + f64::from(r) / 8388608.0) / 2.0)
        .collect();
    let (_d, path, r) = open_bytes("s24-in-4.wav", &bytes);
    let mut r = r.unwrap();
    assert_eq!(
        r.info(),
        WavInfo {
            sample_rate: rate,
            channels: 2,
            bits: 24,
            float: false,
            frames: 4
        }
    );
    let mut y = Vec::new();
    assert_eq!(r.read_mono(&mut y, 10).unwrap(), 4);
    assert_eq!(y, want);
    // hound agrees.
    let (spec, samples) = hound_reading(&path).unwrap();
    assert_eq!((spec.bits_per_sample, spec.channels), (24, 2));
    assert_eq!(downmix(&samples, 2), want);
    // Neither 4-byte containers for 16 bits nor a 3-byte frame for stereo.
    let mut f16 = fmt(1, 2, rate, 16);
    f16[8..12].copy_from_slice(&(rate * 8).to_le_bytes());
    f16[12..14].copy_from_slice(&8u16.to_le_bytes());
    expect_bad(&wav(&f16, &[], 32, &[0; 32]), &["block align 8", "16 bits"]);
    let mut f24 = fmt(1, 2, rate, 24);
    f24[8..12].copy_from_slice(&(rate * 7).to_le_bytes());
    f24[12..14].copy_from_slice(&7u16.to_le_bytes());
    expect_bad(
        &wav(&f24, &[], 28, &[0; 28]),
        &["block align 7", "(6 bytes, or 8 in 4-byte containers)"],
    );
}

#[test]
fn message_reader_reads_from_memory() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("mem.wav");
    let x = signal(3000);
    write_file(&path, 16_000, 24, false, &x);
    let bytes = std::fs::read(&path).unwrap();
    let from_file = read_message(&path).unwrap();
    let name = Path::new("<memory>");
    assert_eq!(
        read_message_from(std::io::Cursor::new(&bytes[..]), name).unwrap(),
        from_file
    );
    // The WAV starts at the input's position: here after 5 other bytes.
    let mut shifted = b"junk!".to_vec();
    shifted.extend_from_slice(&bytes);
    let mut cur = std::io::Cursor::new(shifted);
    cur.set_position(5);
    let mut r = MessageReader::from_reader(cur, name).unwrap();
    let mut y = Vec::new();
    while r.read_mono(&mut y, 500).unwrap() > 0 {}
    assert_eq!((r.info(), y), from_file);
    // A cut copy in memory is truncated against its own length, and the
    // error names what the caller called it.
    let cut = &bytes[..bytes.len() - 10];
    match MessageReader::from_reader(std::io::Cursor::new(cut), name) {
        Err(ChannelError::TruncatedWav {
            path, available, ..
        }) => {
            assert_eq!(path, name);
            assert_eq!(available, 3000 * 3 - 10);
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn message_project_samples_read_as_hound_reads_them() {
    // samples/*.wav (16-bit mono): the reader gives exactly i16 / 32768,
    // as the hand-written reader before hound did.
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../samples");
    let mut n = 0;
    for e in std::fs::read_dir(&root).unwrap() {
        let path = e.unwrap().path();
        if path.extension().is_none_or(|e| e != "wav") {
            continue;
        }
        let (info, y) = read_message(&path).unwrap();
        let mut h = hound::WavReader::open(&path).unwrap();
        assert_eq!((info.bits, info.channels, info.float), (16, 1, false));
        let want: Vec<f64> = h
            .samples::<i16>()
            .map(|s| f64::from(s.unwrap()) / 32768.0)
            .collect();
        assert_eq!(y, want, "{}", path.display());
        n += 1;
    }
    assert!(n >= 3, "{n} sample files");
}
