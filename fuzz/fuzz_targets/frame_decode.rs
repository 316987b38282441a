//! `Frame::decode` and the `FrameCodec` on arbitrary bytes.
//!
//! Checks, for every input:
//! - decoding all of it at once (`Frame::decode` until `None` or an error)
//!   and feeding it to the tokio-util codec in pieces (sizes taken from the
//!   input itself, then `decode_eof`) give the same frames and the same
//!   kind of error;
//! - every decoded frame passes `Frame::validate`, is exactly the bytes it
//!   consumed long (`encoded_len`), and encodes to bytes that decode to the
//!   same frame (compared as bytes, so NaN samples compare too);
//! - the decoder's buffer never grows beyond `PREFIX_LEN +
//!   MAX_FRAME_BYTES` plus the bytes actually given to it: a length claim
//!   reserves at most one frame.
#![no_main]

use bytes::BytesMut;
use chaomask_channel::frame::{MAX_FRAME_BYTES, PREFIX_LEN};
use chaomask_channel::{ChannelError, Frame, FrameCodec, FrameError};
use libfuzzer_sys::fuzz_target;
use tokio_util::codec::Decoder;

fuzz_target!(|data: &[u8]| {
    let (whole, whole_err) = decode_all(data);
    let (pieces, pieces_err) = decode_in_pieces(data);
    assert_eq!(
        encode_all(&whole),
        encode_all(&pieces),
        "the codec fed in pieces decodes other frames than Frame::decode on the whole input"
    );
    // The same kind of error: its details may differ, since the pieces
    // are judged as their bytes arrive (a bad magic after two bytes says
    // what those two were).
    assert_eq!(
        whole_err.as_ref().map(std::mem::discriminant),
        pieces_err.as_ref().map(std::mem::discriminant),
        "the codec fed in pieces fails otherwise than Frame::decode on the whole input: {whole_err:?} vs {pieces_err:?}"
    );
});

/// The bound the decoder's buffer must stay within, given `fed` bytes.
fn capacity_bound(fed: usize) -> usize {
    PREFIX_LEN + MAX_FRAME_BYTES + fed
}

fn encode(f: &Frame) -> Vec<u8> {
    let mut b = BytesMut::new();
    f.encode(&mut b);
    b.to_vec()
}

fn encode_all(frames: &[Frame]) -> Vec<Vec<u8>> {
    frames.iter().map(encode).collect()
}

/// A decoded frame is valid, as long as what it consumed, and survives a
/// second trip through the encoder and the decoder unchanged.
fn check_frame(f: &Frame, consumed: usize) {
    f.validate()
        .unwrap_or_else(|e| panic!("decode accepted a frame validate rejects: {e}: {f:?}"));
    assert_eq!(f.encoded_len(), consumed, "encoded_len of {f:?}");
    let bytes = encode(f);
    assert_eq!(bytes.len(), consumed, "re-encoded length of {f:?}");
    let mut again = BytesMut::from(&bytes[..]);
    let back = Frame::decode(&mut again)
        .unwrap_or_else(|e| panic!("a re-encoded frame fails to decode: {e}: {f:?}"))
        .expect("a whole re-encoded frame decodes");
    assert!(again.is_empty(), "re-encoded frame left bytes behind");
    assert_eq!(encode(&back), bytes, "round trip changed {f:?}");
}

/// `Frame::decode` over the whole input until it stops.
fn decode_all(data: &[u8]) -> (Vec<Frame>, Option<FrameError>) {
    let mut buf = BytesMut::from(data);
    let mut frames = Vec::new();
    loop {
        let before = buf.len();
        match Frame::decode(&mut buf) {
            Ok(Some(f)) => {
                check_frame(&f, before - buf.len());
                frames.push(f);
            }
            Ok(None) => {
                assert_eq!(buf.len(), before, "Ok(None) consumed bytes");
                // What is left is the start of a frame, shorter than one.
                assert!(buf.len() < PREFIX_LEN + MAX_FRAME_BYTES);
                return (frames, None);
            }
            Err(e) => return (frames, Some(e)),
        }
        assert!(
            buf.capacity() <= capacity_bound(data.len()),
            "buffer capacity {} for {} input bytes",
            buf.capacity(),
            data.len()
        );
    }
}

/// The codec fed the input in pieces whose sizes the input's own bytes
/// give (1..=256, cycling), then `decode_eof` at the end. An error ends it.
fn decode_in_pieces(data: &[u8]) -> (Vec<Frame>, Option<FrameError>) {
    let mut codec = FrameCodec;
    let mut buf = BytesMut::new();
    let mut frames = Vec::new();
    let mut fed = 0usize;
    let mut sizes = data.iter().cycle().map(|&b| usize::from(b) + 1);
    let frame_err = |e: ChannelError| match e {
        ChannelError::Frame(e) => e,
        other => panic!("the codec decoder failed with a non-frame error: {other}"),
    };
    while fed < data.len() {
        let n = sizes
            .next()
            .expect("cycle over a non-empty input")
            .min(data.len() - fed);
        buf.extend_from_slice(&data[fed..fed + n]);
        fed += n;
        loop {
            match codec.decode(&mut buf) {
                Ok(Some(f)) => frames.push(f),
                Ok(None) => break,
                Err(e) => return (frames, Some(frame_err(e))),
            }
        }
        assert!(
            buf.capacity() <= capacity_bound(fed),
            "codec buffer capacity {} after {fed} bytes fed",
            buf.capacity()
        );
    }
    loop {
        match codec.decode_eof(&mut buf) {
            Ok(Some(f)) => frames.push(f),
            Ok(None) => return (frames, None),
            // A truncated tail: `Frame::decode` on the whole input says
            // `Ok(None)` for it, so both mean "ended inside a frame".
            Err(ChannelError::Truncated { pending }) => {
                assert_eq!(pending, buf.len());
                assert!(pending > 0);
                return (frames, None);
            }
            Err(e) => return (frames, Some(frame_err(e))),
        }
    }
}
