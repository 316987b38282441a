//! Helpers shared by the transport tests: a typical header and
//! deterministic test signals.

#![allow(dead_code)]

use chaomask_channel::{
    Crc, Data, End, Frame, Header, LinkDesign, MessageKind, SampleKind, WireFormat,
};

pub fn header(wire: WireFormat) -> Header {
    Header {
        sample_rate: 44_100,
        kind: MessageKind::Audio,
        masked_state: 1,
        lead_in: 500,
        message_len: Some(10_000),
        dt: 0.002,
        msg_gain: 0.1,
        wire,
        orig_sample_rate: 8_000,
        orig_bits: 16,
        orig_float: false,
        symbol_len: 0,
        text_amplitude: 0.0,
        // 1 814 samples at 8 kHz are 10 000 at 44.1 kHz (rounded).
        orig_len: 1_814,
        design: LinkDesign::Injection { sigma: 2.0 },
    }
}

/// A chaos-looking but deterministic pair for sample `i`.
pub fn pair(i: u64) -> [f64; 2] {
    let t = i as f64 * 0.013;
    [
        12.0 * (t * 1.7).sin() + 3.0 * (t * 0.31).cos(),
        25.0 + 20.0 * (t * 0.9).cos() * (t * 0.05).sin(),
    ]
}

/// Data frames of `per_frame` pairs covering `total` samples.
pub fn data_frames(total: u64, per_frame: usize, format: SampleKind) -> Vec<Data> {
    let mut out = Vec::new();
    let mut first = 0u64;
    let mut seq = 0u64;
    while first < total {
        let n = (total - first).min(per_frame as u64);
        out.push(Data {
            seq,
            first_sample: first,
            format,
            pairs: (first..first + n).map(pair).collect(),
        });
        first += n;
        seq += 1;
    }
    out
}

/// The whole stream: Header, the Data frames, and an End with their CRC.
pub fn stream(wire: WireFormat, total: u64, per_frame: usize) -> Vec<Frame> {
    let data = data_frames(total, per_frame, wire.sample_kind());
    let mut crc = Crc::with_header(&header(wire));
    for d in &data {
        crc.update_frame(d);
    }
    let mut frames = vec![Frame::Header(header(wire))];
    let n = data.len() as u64;
    frames.extend(data.into_iter().map(Frame::Data));
    frames.push(Frame::End(End {
        total_samples: total,
        total_frames: n,
        crc32: crc.value(),
    }));
    frames
}
