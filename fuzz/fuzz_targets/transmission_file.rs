//! The transmission-file reader (`FileReceiver`) on arbitrary bytes.
//!
//! The input is written to a file, opened, and read with `recv` until it
//! ends or fails, then `integrity()` is asked. Checks: nothing panics; the
//! stream is a Header, then Data frames numbered from 0 whose samples follow
//! each other (at most `FILE_FRAME_PAIRS` each), then one End whose totals
//! and CRC are those of the Data frames, then `None`; the samples read are
//! bounded by the file's size; what `integrity()` says adds up.
#![no_main]

use chaomask_channel::transport::FileReceiver;
use chaomask_channel::transport::file::FILE_FRAME_PAIRS;
use chaomask_channel::{Crc, Frame};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let path = &chaomask_fuzz::scratch_dir().join("in.wav");
    std::fs::write(path, data).expect("write the input");
    let Ok(mut rx) = FileReceiver::open(path) else {
        return;
    };
    // Each pair takes at least 4 bytes of the file.
    let max_pairs = data.len() as u64 / 4;
    let max_frames = max_pairs.div_ceil(FILE_FRAME_PAIRS as u64) + 2;
    let mut crc = Crc::new();
    let (mut samples, mut seq, mut frames) = (0u64, 0u64, 0u64);
    let mut ended = false;
    loop {
        let frame = match rx.recv() {
            Ok(Some(f)) => f,
            Ok(None) => break,
            Err(_) => break,
        };
        frames += 1;
        assert!(frames <= max_frames, "more frames than the file can hold");
        assert!(!ended, "a frame after the End frame: {frame:?}");
        match frame {
            Frame::Header(h) => {
                assert_eq!(frames, 1, "a Header after the first frame");
                h.validate().expect("the reader yields a valid header");
                crc = Crc::with_header(&h);
            }
            Frame::Data(d) => {
                assert!(frames > 1, "Data before the Header");
                assert_eq!(d.seq, seq, "Data frames numbered in order");
                assert_eq!(d.first_sample, samples, "Data frames follow each other");
                assert!(!d.pairs.is_empty() && d.pairs.len() <= FILE_FRAME_PAIRS);
                crc.update_frame(&d);
                seq += 1;
                samples += d.pairs.len() as u64;
                assert!(samples <= max_pairs, "more samples than the file holds");
            }
            Frame::End(e) => {
                assert!(frames > 1, "End before the Header");
                assert_eq!(e.total_samples, samples, "End counts the samples");
                assert_eq!(e.total_frames, seq, "End counts the Data frames");
                assert_eq!(e.crc32, crc.value(), "End's CRC covers the header and the samples read");
                ended = true;
            }
        }
    }
    let i = rx.integrity();
    assert!(i.bad_blocks <= i.blocks, "{i:?}");
    assert!(i.blocks <= seq, "more blocks checked than read: {i:?}");
    if !i.verified {
        assert_eq!((i.blocks, i.bad_blocks), (0, 0), "{i:?}");
    }
    assert_eq!(i.first_bad.is_some(), i.bad_blocks > 0, "{i:?}");
    if let Some((from, to)) = i.first_bad {
        assert!(from < to && to <= samples, "{i:?} after {samples} samples");
    }
});
