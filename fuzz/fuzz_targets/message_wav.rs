//! The message WAV reader (`MessageReader`, what tx reads its audio with)
//! on arbitrary bytes.
//!
//! The input is read from memory (`MessageReader::from_reader` on a
//! `Cursor`; no file is written) with `read_mono` in pieces of varying
//! size until it returns 0 or fails. Checks: nothing
//! panics; `read_mono` appends exactly what it says, never more than asked;
//! every sample is finite, and integer formats stay in [-1, 1] (a float
//! WAV may exceed full scale, a non-finite sample is an error); a reading
//! that ends without an
//! error has read exactly `info().frames`, a count the file's size bounds;
//! and `read_message_from` on the same bytes gives the same samples.
#![no_main]

use std::io::Cursor;
use std::path::Path;

use chaomask_channel::message::{MessageReader, read_message_from};
use libfuzzer_sys::fuzz_target;

/// Piece sizes asked of `read_mono`, cycling.
const PIECES: [usize; 6] = [1, 7, 4096, 3, 100_000, 8193];

fuzz_target!(|data: &[u8]| {
    let name = Path::new("<fuzz input>");
    let Ok(mut r) = MessageReader::from_reader(Cursor::new(data), name) else {
        assert!(
            read_message_from(Cursor::new(data), name).is_err(),
            "read_message_from opens what from_reader refuses"
        );
        return;
    };
    let info = r.info();
    assert!(info.frames > 0, "open accepted an empty message: {info:?}");
    // 24-bit samples may sit in 4-byte containers: the frame is at least
    // this long.
    let frame_bytes = u64::from(info.channels) * u64::from(info.bits / 8);
    assert!(
        info.frames * frame_bytes <= data.len() as u64,
        "{info:?} claims more frames than a {}-byte file holds",
        data.len()
    );
    let mut out = Vec::new();
    let mut failed = false;
    for &max in PIECES.iter().cycle() {
        let before = out.len();
        match r.read_mono(&mut out, max) {
            Ok(0) => break,
            Ok(n) => {
                assert!(n <= max, "read {n} frames, asked for {max}");
                assert_eq!(out.len() - before, n, "appended other than it said");
            }
            Err(_) => {
                failed = true;
                break;
            }
        }
        assert!(out.len() as u64 <= info.frames, "read past {info:?}");
    }
    if let Some(x) = out.iter().find(|x| !x.is_finite()) {
        panic!("sample {x} is not finite");
    }
    if !info.float
        && let Some(x) = out.iter().find(|x| !(-1.0..=1.0).contains(*x))
    {
        panic!("integer sample {x} outside [-1, 1]");
    }
    if !failed {
        assert_eq!(out.len() as u64, info.frames, "stopped short of {info:?}");
        let (whole_info, whole) =
            read_message_from(Cursor::new(data), name).expect("read_message_from of a readable input");
        assert_eq!(whole_info, info);
        assert!(
            whole
                .iter()
                .map(|x| x.to_bits())
                .eq(out.iter().map(|x| x.to_bits())),
            "read_message_from and read_mono in pieces give other samples"
        );
    }
});
