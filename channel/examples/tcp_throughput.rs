//! Measures TCP loopback throughput of the channel: one sender streams F32
//! Data frames of 4096 pairs to a receiver on 127.0.0.1, and the receiver
//! reports sample pairs per second.
//!
//! ```text
//! cargo run --release -p chaomask-channel --example tcp_throughput [PAIRS]
//! ```

use std::time::Instant;

use chaomask_channel::transport::{TcpReceiver, TcpSender};
use chaomask_channel::{
    Crc, Data, End, Frame, Header, MessageKind, RecvOptions, SampleKind, WireFormat,
};

const PER_FRAME: usize = 4096;

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() -> Result<(), Box<dyn std::error::Error>> {
    let total: u64 = match std::env::args().nth(1) {
        Some(s) => s.parse()?,
        None => 100_000_000,
    };
    let (mut rx, addr) = TcpReceiver::bind("127.0.0.1:0", &RecvOptions::default()).await?;
    let sender = tokio::spawn(async move {
        let mut tx =
            TcpSender::connect(&addr.to_string(), std::time::Duration::from_secs(5)).await?;
        tx.send(&Frame::Header(Header {
            sample_rate: 1_000_000,
            kind: MessageKind::Audio,
            masked_state: 1,
            lead_in: 0,
            message_len: Some(total),
            dt: 1e-3,
            msg_gain: 1.0,
            wire: WireFormat::F32,
            orig_sample_rate: 1_000_000,
            orig_bits: 16,
            orig_float: false,
            symbol_len: 0,
            text_amplitude: 0.0,
            orig_len: total,
            design: chaomask_channel::LinkDesign::Injection { sigma: 2.0 },
        }))
        .await?;
        // One frame, refilled in place: no per-sample or per-frame allocation.
        let mut frame = Frame::Data(Data {
            seq: 0,
            first_sample: 0,
            format: SampleKind::F32,
            pairs: Vec::with_capacity(PER_FRAME),
        });
        let mut crc = Crc::new();
        let mut sent = 0u64;
        let mut seq = 0u64;
        while sent < total {
            let n = (total - sent).min(PER_FRAME as u64) as usize;
            if let Frame::Data(d) = &mut frame {
                d.seq = seq;
                d.first_sample = sent;
                d.pairs.clear();
                d.pairs.extend((0..n).map(|k| {
                    let t = (sent + k as u64) as f64;
                    [t * 1e-3, -t * 1e-3]
                }));
                crc.update_frame(d);
            }
            tx.send(&frame).await?;
            sent += n as u64;
            seq += 1;
        }
        tx.send(&Frame::End(End {
            total_samples: total,
            total_frames: seq,
            crc32: crc.value(),
        }))
        .await?;
        tx.finish().await
    });

    let mut got = 0u64;
    let mut start = None;
    let mut crc = Crc::new();
    while let Some(f) = rx.recv().await? {
        match f {
            Frame::Header(_) => start = Some(Instant::now()),
            Frame::Data(d) => {
                got += d.pairs.len() as u64;
                crc.update_frame(&d);
            }
            Frame::End(e) => {
                assert_eq!(e.total_samples, got);
                assert_eq!(e.crc32, crc.value(), "CRC mismatch");
            }
        }
    }
    let secs = start.expect("header").elapsed().as_secs_f64();
    sender.await??;
    println!(
        "{got} pairs in {secs:.3} s = {:.1} M pairs/s ({:.0} MB/s of f32 pairs), CRC checked on both ends",
        got as f64 / secs / 1e6,
        got as f64 * 8.0 / secs / 1e6
    );
    Ok(())
}
