//! Frames as a hostile peer builds them: headers, data and end frames
//! encoded raw (bypassing the sender's validation), UDP datagrams under a
//! stream id.

use chaomask_channel::{Data, End, Frame, Header, LinkDesign, MessageKind, SampleKind, WireFormat};

/// A valid 16 kHz audio header announcing `len` message samples.
pub fn claim(len: u64) -> Header {
    Header {
        sample_rate: 16_000,
        kind: MessageKind::Audio,
        masked_state: 1,
        lead_in: 100,
        message_len: Some(len),
        dt: 0.3357,
        msg_gain: 0.01,
        wire: WireFormat::F32,
        orig_sample_rate: 16_000,
        orig_bits: 16,
        orig_float: false,
        symbol_len: 0,
        text_amplitude: 0.0,
        orig_len: len,
        design: LinkDesign::Injection { sigma: 2.0 },
    }
}

pub fn end(total: u64) -> Frame {
    Frame::End(End {
        total_samples: total,
        total_frames: 1,
        crc32: 0,
    })
}

pub fn data(first: u64, n: usize) -> Frame {
    Frame::Data(Data {
        seq: 0,
        first_sample: first,
        format: SampleKind::F32,
        pairs: vec![[0.1, 0.2]; n],
    })
}

/// A UDP datagram: the session envelope (stream `id`) and `frame` raw.
pub fn datagram(id: u64, frame: &Frame) -> Vec<u8> {
    let mut d = id.to_le_bytes().to_vec();
    d.extend(raw(std::slice::from_ref(frame)));
    d
}

/// The UDP stream id both ends default to for the default key.
pub fn default_key_id() -> u64 {
    chaomask_channel::transport::key_stream_id(&chaomask_core::Params::DEFAULT)
}

/// Frames encoded raw, bypassing validation (as a hostile peer would).
pub fn raw(frames: &[Frame]) -> Vec<u8> {
    let mut buf = bytes::BytesMut::new();
    for f in frames {
        f.encode(&mut buf);
    }
    buf.to_vec()
}
