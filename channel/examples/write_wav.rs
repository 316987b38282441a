//! Writes a short chaomask WAV file (F32 or Pcm16), e.g. to check that
//! other tools open it:
//!
//! ```text
//! cargo run -p chaomask-channel --example write_wav -- out.wav [pcm16]
//! soxi out.wav
//! ```

use chaomask_channel::transport::FileSender;
use chaomask_channel::{Crc, Data, End, Frame, Header, MessageKind, SampleKind, WireFormat};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let path = args.next().ok_or("usage: write_wav OUT.wav [pcm16]")?;
    let wire = match args.next().as_deref() {
        Some("pcm16") => WireFormat::Pcm16 {
            sync_scale: 1.0,
            masked_center: 0.0,
            masked_scale: 1.0,
        },
        _ => WireFormat::F32,
    };
    let mut tx = FileSender::create(path.as_ref(), true)?;
    tx.send(&Frame::Header(Header {
        sample_rate: 8000,
        kind: MessageKind::Audio,
        masked_state: 1,
        lead_in: 0,
        message_len: None,
        dt: 1e-3,
        msg_gain: 1.0,
        wire,
        orig_sample_rate: 8000,
        orig_bits: 16,
        orig_float: false,
        symbol_len: 0,
        text_amplitude: 0.0,
        orig_len: 0,
        design: chaomask_channel::LinkDesign::Injection { sigma: 2.0 },
    }))?;
    let pairs: Vec<[f64; 2]> = (0..8000)
        .map(|i| {
            let t = i as f64 / 8000.0;
            [
                0.5 * (440.0 * std::f64::consts::TAU * t).sin(),
                0.5 * (660.0 * std::f64::consts::TAU * t).sin(),
            ]
        })
        .collect();
    let mut crc = Crc::new();
    crc.update(wire.sample_kind(), &pairs);
    tx.send(&Frame::Data(Data {
        seq: 0,
        first_sample: 0,
        format: SampleKind::F64,
        pairs,
    }))?;
    tx.send(&Frame::End(End {
        total_samples: 8000,
        total_frames: 1,
        crc32: crc.value(),
    }))?;
    tx.finish()?;
    Ok(())
}
