//! [`Crc`]: the running CRC-32 over a stream's header and pairs that
//! `End::crc32` carries.

use super::{Data, Frame, Header, SampleKind};

/// Running CRC-32 over a stream's header and pairs, so `End::crc32` can be
/// checked.
///
/// Start it from the stream's header ([`Crc::with_header`]: the header
/// frame's bytes as [`Frame::encode`] writes them, so that a header
/// altered in transit fails the check too; wire version 4), then feed it
/// every Data frame in sequence order. Each value is first rounded
/// to the frame's [`SampleKind`] (exactly what the receiver decodes), then
/// hashed as its `f64` little-endian bytes, `sync` before `masked`. Because
/// it hashes values rather than frames, how the stream is chunked does not
/// matter.
#[derive(Debug, Clone, Default)]
pub struct Crc {
    hasher: crc32fast::Hasher,
}

impl Crc {
    /// A CRC over nothing yet (the transports' tests feed samples alone).
    pub fn new() -> Self {
        Self::default()
    }

    /// A stream's CRC, started from its header.
    pub fn with_header(header: &Header) -> Self {
        let mut buf = bytes::BytesMut::new();
        Frame::Header(header.clone()).encode(&mut buf);
        let mut crc = Self::default();
        crc.hasher.update(&buf);
        crc
    }

    /// Feeds `pairs` as they look after travelling as `kind`.
    pub fn update(&mut self, kind: SampleKind, pairs: &[[f64; 2]]) {
        let mut buf = [0u8; 4096];
        for chunk in pairs.chunks(buf.len() / 16) {
            for (out, p) in buf.chunks_exact_mut(16).zip(chunk) {
                out[..8].copy_from_slice(&kind.round(p[0]).to_le_bytes());
                out[8..].copy_from_slice(&kind.round(p[1]).to_le_bytes());
            }
            self.hasher.update(&buf[..chunk.len() * 16]);
        }
    }

    /// Feeds one Data frame.
    pub fn update_frame(&mut self, data: &Data) {
        self.update(data.format, &data.pairs);
    }

    /// The CRC of everything fed so far.
    pub fn value(&self) -> u32 {
        self.hasher.clone().finalize()
    }
}
