//! WAV file transport: F32 round-trips bit-exactly, Pcm16 exactly to the
//! quantiser, other readers (hound) can open the files, and broken or
//! foreign files are refused with a clear error.

use crate::common;
use std::path::Path;

use chaomask_channel::transport::{FileReceiver, FileSender};
use chaomask_channel::{
    ChannelError, Crc, Endpoint, Frame, FrameReceiver, FrameSender, RecvOptions, SendOptions,
    WireFormat, pcm16_quantize, pcm16_value,
};

const PCM16: WireFormat = WireFormat::Pcm16 {
    sync_scale: 20.0,
    masked_center: 25.0,
    masked_scale: 30.0,
};

fn write(path: &Path, frames: &[Frame], force: bool) -> Result<(), ChannelError> {
    let mut tx = FileSender::create(path, force)?;
    for f in frames {
        tx.send(f)?;
    }
    tx.finish()
}

fn read(path: &Path) -> Result<Vec<Frame>, ChannelError> {
    let mut rx = FileReceiver::open(path)?;
    let mut got = Vec::new();
    for _ in 0..100_000 {
        match rx.recv()? {
            Some(f) => got.push(f),
            None => return Ok(got),
        }
    }
    panic!("reader never ended");
}

/// Checks framing and returns all pairs read back.
fn pairs_of(got: &[Frame], total: u64) -> Vec<[f64; 2]> {
    let mut all = Vec::new();
    let Some(Frame::Header(h)) = got.first() else {
        panic!("{:?}", got.first())
    };
    let mut crc = Crc::with_header(h);
    for (i, f) in got[1..got.len() - 1].iter().enumerate() {
        let Frame::Data(d) = f else { panic!("{f:?}") };
        assert_eq!(d.seq, i as u64);
        assert_eq!(d.first_sample, all.len() as u64);
        assert!(d.pairs.len() <= 4096);
        crc.update_frame(d);
        all.extend_from_slice(&d.pairs);
    }
    let Some(Frame::End(e)) = got.last() else {
        panic!()
    };
    assert_eq!(e.total_samples, total);
    assert_eq!(e.total_frames, got.len() as u64 - 2);
    assert_eq!(e.crc32, crc.value());
    all
}

#[test]
fn f32_round_trips_bit_exactly_and_hound_can_read_it() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("f32.wav");
    let total = 10_001;
    let frames = common::stream(WireFormat::F32, total, 3000);
    write(&path, &frames, false).unwrap();
    let got = read(&path).unwrap();
    assert_eq!(got[0], frames[0], "header comes back from the cmsk chunk");
    let all = pairs_of(&got, total);
    let Some(Frame::End(sent)) = frames.last() else {
        panic!()
    };
    let Some(Frame::End(back)) = got.last() else {
        panic!()
    };
    assert_eq!(back.crc32, sent.crc32);
    for (i, p) in all.iter().enumerate() {
        let want = common::pair(i as u64);
        assert_eq!(p[0].to_bits(), (want[0] as f32 as f64).to_bits());
        assert_eq!(p[1].to_bits(), (want[1] as f32 as f64).to_bits());
        // What the payload's floor trial assumes the wire does.
        assert_eq!(*p, WireFormat::F32.round_pair(want));
    }

    let mut r = hound::WavReader::open(&path).unwrap();
    let spec = r.spec();
    assert_eq!(spec.channels, 2);
    assert_eq!(spec.sample_rate, 44_100);
    assert_eq!(spec.sample_format, hound::SampleFormat::Float);
    let s: Vec<f32> = r.samples::<f32>().map(Result::unwrap).collect();
    assert_eq!(s.len() as u64, 2 * total);
    assert_eq!(s[2 * 77 + 1], common::pair(77)[1] as f32);
}

#[test]
fn pcm16_round_trips_exactly_to_the_quantiser() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("pcm.wav");
    let total = 9_000;
    let frames = common::stream(PCM16, total, 4096);
    let ep = Endpoint::parse(&format!("file:{}", path.display())).unwrap();
    let rt = tokio::runtime::Builder::new_current_thread()
        .build()
        .unwrap();
    let got = rt.block_on(async {
        let mut tx = FrameSender::open(&ep, &SendOptions::default()).await?;
        for f in &frames {
            tx.send(f).await?;
        }
        tx.finish().await?;
        let (mut rx, addr) = FrameReceiver::bind(&ep, &RecvOptions::default()).await?;
        assert!(addr.is_none());
        let mut got = Vec::new();
        while let Some(f) = rx.recv().await? {
            got.push(f);
        }
        Ok::<_, ChannelError>(got)
    });
    let got = got.unwrap();
    assert_eq!(got[0], frames[0]);
    let all = pairs_of(&got, total);
    let mut hound_codes = hound::WavReader::open(&path)
        .unwrap()
        .into_samples::<i16>()
        .map(Result::unwrap);
    for (i, p) in all.iter().enumerate() {
        let x = common::pair(i as u64);
        let qs = pcm16_quantize(x[0], 20.0, 0.0);
        let qm = pcm16_quantize(x[1], 30.0, 25.0);
        assert_eq!(p[0], pcm16_value(qs, 20.0, 0.0));
        assert_eq!(p[1], pcm16_value(qm, 30.0, 25.0));
        assert_eq!(*p, PCM16.round_pair(x));
        assert_eq!(hound_codes.next(), Some(qs));
        assert_eq!(hound_codes.next(), Some(qm));
    }
}

#[test]
fn existing_files_are_kept_unless_forced_and_nothing_half_written_remains() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("out.wav");
    std::fs::write(&path, b"precious").unwrap();
    let frames = common::stream(WireFormat::F32, 100, 50);
    let err = write(&path, &frames, false).unwrap_err();
    assert!(matches!(err, ChannelError::FileExists { .. }), "{err}");
    assert!(err.to_string().contains("use --force"), "{err}");
    assert_eq!(std::fs::read(&path).unwrap(), b"precious");

    // Created before the file appeared: the rename still refuses.
    let other = dir.path().join("race.wav");
    let mut tx = FileSender::create(&other, false).unwrap();
    for f in &frames {
        tx.send(f).unwrap();
    }
    std::fs::write(&other, b"appeared").unwrap();
    assert!(matches!(tx.finish(), Err(ChannelError::FileExists { .. })));
    assert_eq!(std::fs::read(&other).unwrap(), b"appeared");

    write(&path, &frames, true).unwrap();
    pairs_of(&read(&path).unwrap(), 100);

    // Abandoned without finish: the temporary file is removed.
    let abandoned = dir.path().join("abandoned.wav");
    let mut tx = FileSender::create(&abandoned, false).unwrap();
    tx.send(&frames[0]).unwrap();
    drop(tx);
    let mut names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    names.sort();
    assert_eq!(names, ["out.wav", "race.wav"]);
}

#[test]
fn f64_wire_and_misordered_frames_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let frames = common::stream(WireFormat::F64, 10, 10);
    let err = write(&dir.path().join("a.wav"), &frames, false).unwrap_err();
    assert!(matches!(err, ChannelError::Unsupported { .. }), "{err}");
    let frames = common::stream(WireFormat::F32, 10, 10);
    let err = write(&dir.path().join("b.wav"), &frames[1..], false).unwrap_err();
    assert!(matches!(err, ChannelError::OutOfOrder { .. }), "{err}");
}

fn good_file(dir: &Path) -> Vec<u8> {
    let path = dir.join("good.wav");
    write(&path, &common::stream(PCM16, 1000, 500), false).unwrap();
    std::fs::read(&path).unwrap()
}

fn open_bytes(dir: &Path, name: &str, bytes: &[u8]) -> ChannelError {
    let path = dir.join(name);
    std::fs::write(&path, bytes).unwrap();
    FileReceiver::open(&path).unwrap_err()
}

#[test]
fn broken_and_foreign_files_are_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let good = good_file(d);

    let err = open_bytes(d, "empty.wav", b"");
    assert!(matches!(err, ChannelError::EmptyFile { .. }), "{err}");
    let err = open_bytes(d, "text.wav", b"this is not a wav file at all, no");
    assert!(
        err.to_string().contains("not a WAV file")
            && err.to_string().contains("expected \"RIFF....WAVE\""),
        "{err}"
    );
    let err = open_bytes(d, "short.wav", &good[..20]);
    assert!(matches!(err, ChannelError::BadWav { .. }), "{err}");
    // The csum chunk (8 + 20 + 4 per 4096-pair block) follows the data:
    // cut into the data itself.
    let csum = 8 + 24;
    let err = open_bytes(d, "trunc.wav", &good[..good.len() - csum - 10]);
    assert!(
        matches!(
            err,
            ChannelError::TruncatedWav {
                declared: 4000,
                available: 3990,
                ..
            }
        ),
        "{err}"
    );

    // Wrong channel count and unsupported format: patch the fmt chunk.
    let mut mono = good.clone();
    mono[22] = 1;
    let err = open_bytes(d, "mono.wav", &mono);
    assert!(err.to_string().contains("1 channels"), "{err}");
    let mut bits = good.clone();
    bits[34] = 24;
    let err = open_bytes(d, "s24.wav", &bits);
    assert!(
        err.to_string().contains("unsupported sample format"),
        "{err}"
    );

    // An absurd cmsk length is refused before anything is allocated.
    let cmsk_at = good.windows(4).position(|w| w == b"cmsk").unwrap();
    let mut huge = good.clone();
    huge[cmsk_at + 4..cmsk_at + 8].copy_from_slice(&u32::MAX.to_le_bytes());
    let err = open_bytes(d, "huge.wav", &huge);
    assert!(err.to_string().contains("declares"), "{err}");
    // A corrupt header frame inside cmsk fails its checksum before a field
    // of it is read.
    let mut bad_ver = good.clone();
    bad_ver[cmsk_at + 8 + 4] = 9;
    let err = open_bytes(d, "ver.wav", &bad_ver);
    assert!(matches!(err, ChannelError::Checksum { .. }), "{err}");
    assert!(err.to_string().contains("header chunk (cmsk)"), "{err}");
    // A cut csum chunk: the RIFF header declares more than is there, so
    // the file was cut (not altered).
    let err = open_bytes(d, "cut.wav", &good[..good.len() - 3]);
    assert!(matches!(err, ChannelError::BadWav { .. }), "{err}");
    assert!(
        err.to_string().contains("truncated after its samples"),
        "{err}"
    );

    // A plain WAV from another program has no cmsk chunk.
    let plain = d.join("plain.wav");
    let spec = hound::WavSpec {
        channels: 2,
        sample_rate: 8000,
        bits_per_sample: 16,
        sample_format: hound::SampleFormat::Int,
    };
    let mut w = hound::WavWriter::create(&plain, spec).unwrap();
    for i in 0..100i16 {
        w.write_sample(i).unwrap();
    }
    w.finalize().unwrap();
    let err = FileReceiver::open(&plain).unwrap_err();
    assert!(err.to_string().contains("no cmsk chunk"), "{err}");

    let err = FileReceiver::open(&d.join("missing.wav")).unwrap_err();
    assert!(matches!(err, ChannelError::File { .. }), "{err}");
}

#[test]
fn every_flipped_bit_of_the_header_and_every_damaged_block_is_caught() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let good = good_file(d);
    let cmsk_at = good.windows(4).position(|w| w == b"cmsk").unwrap();
    let len = u32::from_le_bytes(good[cmsk_at + 4..cmsk_at + 8].try_into().unwrap()) as usize;
    // Each bit of the header frame: refused at open, none decoded.
    for bit in 0..len * 8 {
        let mut b = good.clone();
        b[cmsk_at + 8 + bit / 8] ^= 1 << (bit % 8);
        let err = open_bytes(d, "flip.wav", &b);
        assert!(
            matches!(err, ChannelError::Checksum { .. }),
            "bit {bit}: {err}"
        );
    }
    // One flipped data byte: every sample still read, the block named.
    let data_at = good.windows(4).position(|w| w == b"data").unwrap() + 8;
    let mut b = good.clone();
    b[data_at + 4 * 700] ^= 0x40;
    let path = d.join("data.wav");
    std::fs::write(&path, &b).unwrap();
    let mut r = FileReceiver::open(&path).unwrap();
    while r.recv().unwrap().is_some() {}
    let i = r.integrity();
    assert!(i.verified);
    assert_eq!(
        (i.blocks, i.bad_blocks, i.first_bad),
        (1, 1, Some((0, 1000)))
    );
    // The undamaged file verifies.
    let path = d.join("ok.wav");
    std::fs::write(&path, &good).unwrap();
    let mut r = FileReceiver::open(&path).unwrap();
    while r.recv().unwrap().is_some() {}
    assert_eq!(r.integrity().bad_blocks, 0);
    assert!(r.integrity().verified);
}
