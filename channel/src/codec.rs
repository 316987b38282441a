//! `tokio_util::codec` adapter for [`Frame`]: a thin shim over the sans-IO
//! [`Frame::encode`] / [`Frame::decode`], used by the TCP transport.

use bytes::BytesMut;
use tokio_util::codec::{Decoder, Encoder};

use crate::error::ChannelError;
use crate::frame::Frame;

/// Frames over a byte stream. Decoding errors arrive as
/// [`ChannelError::Frame`]. Encoding validates first, so a frame the peer
/// would reject is refused locally with the same error.
#[derive(Debug, Default, Clone, Copy)]
pub struct FrameCodec;

impl Decoder for FrameCodec {
    type Item = Frame;
    type Error = ChannelError;

    fn decode(&mut self, src: &mut BytesMut) -> Result<Option<Frame>, ChannelError> {
        Ok(Frame::decode(src)?)
    }

    fn decode_eof(&mut self, src: &mut BytesMut) -> Result<Option<Frame>, ChannelError> {
        match Frame::decode(src)? {
            Some(frame) => Ok(Some(frame)),
            None if src.is_empty() => Ok(None),
            None => Err(ChannelError::Truncated { pending: src.len() }),
        }
    }
}

impl Encoder<&Frame> for FrameCodec {
    type Error = ChannelError;

    fn encode(&mut self, frame: &Frame, dst: &mut BytesMut) -> Result<(), ChannelError> {
        frame.validate()?;
        frame.encode(dst);
        Ok(())
    }
}

impl Encoder<Frame> for FrameCodec {
    type Error = ChannelError;

    fn encode(&mut self, frame: Frame, dst: &mut BytesMut) -> Result<(), ChannelError> {
        self.encode(&frame, dst)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::End;

    #[test]
    fn eof_mid_frame_is_truncation() {
        let mut buf = BytesMut::new();
        Frame::End(End {
            total_samples: 1,
            total_frames: 1,
            crc32: 0,
        })
        .encode(&mut buf);
        buf.truncate(buf.len() - 3);
        let err = FrameCodec.decode_eof(&mut buf).unwrap_err();
        assert!(
            matches!(err, ChannelError::Truncated { pending: 27 }),
            "{err}"
        );
    }

    #[test]
    fn codec_round_trips() {
        let f = Frame::End(End {
            total_samples: 5,
            total_frames: 1,
            crc32: 9,
        });
        let mut buf = BytesMut::new();
        FrameCodec.encode(&f, &mut buf).unwrap();
        assert_eq!(FrameCodec.decode(&mut buf).unwrap(), Some(f));
    }
}
