//! UDP transport on 127.0.0.1: a real sender round-trips, and hand-made
//! datagram sequences (dropped, reordered, duplicated) are put back in order
//! with the losses counted in `UdpStats`.

use crate::common;
use std::net::SocketAddr;
use std::time::Duration;

use bytes::BytesMut;
use chaomask_channel::transport::udp::udp_max_pairs;
use chaomask_channel::transport::{UdpReceiver, UdpSender};
use chaomask_channel::{
    ChannelError, Crc, Data, End, Frame, RecvOptions, SampleKind, UdpStats, WireFormat,
};
use tokio::net::UdpSocket;
use tokio::time::timeout;

const LIMIT: Duration = Duration::from_secs(20);

fn opts(idle_ms: u64, window: usize) -> RecvOptions {
    RecvOptions {
        accept_timeout: Some(Duration::from_secs(10)),
        read_timeout: None,
        udp_idle_timeout: Duration::from_millis(idle_ms),
        udp_reorder_window: window,
        udp_stream_id: None,
    }
}

async fn drain(rx: &mut UdpReceiver) -> Result<Vec<Frame>, ChannelError> {
    let mut got = Vec::new();
    for _ in 0..10_000 {
        match timeout(LIMIT, rx.recv()).await.expect("recv hung")? {
            Some(f) => got.push(f),
            None => return Ok(got),
        }
    }
    panic!("receiver never ended");
}

const PAIRS: usize = 100;

fn data(seq: u64) -> Frame {
    let first = seq * PAIRS as u64;
    Frame::Data(Data {
        seq,
        first_sample: first,
        format: SampleKind::F32,
        pairs: (first..first + PAIRS as u64).map(common::pair).collect(),
    })
}

fn end(frames: u64) -> Frame {
    Frame::End(End {
        total_samples: frames * PAIRS as u64,
        total_frames: frames,
        crc32: 0,
    })
}

fn header() -> Frame {
    Frame::Header(common::header(WireFormat::F32))
}

/// The stream id of the hand-made streams below.
const ID: u64 = 0x5eed_0000_0000_0001;

/// Sends each frame as one datagram (stream [`ID`]), exactly in the order
/// given.
async fn send_raw(to: SocketAddr, frames: &[Frame]) {
    let s = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    send_from(&s, to, ID, frames).await;
}

/// Sends each frame as one datagram of stream `id` from socket `s`.
async fn send_from(s: &UdpSocket, to: SocketAddr, id: u64, frames: &[Frame]) {
    let mut buf = BytesMut::new();
    for f in frames {
        buf.clear();
        buf.extend_from_slice(&id.to_le_bytes());
        f.encode(&mut buf);
        s.send_to(&buf, to).await.unwrap();
    }
}

fn seqs(frames: &[Frame]) -> Vec<u64> {
    frames
        .iter()
        .filter_map(|f| match f {
            Frame::Data(d) => Some(d.seq),
            _ => None,
        })
        .collect()
}

#[tokio::test]
async fn a_stream_round_trips_and_big_frames_are_split() {
    let (mut rx, addr) = UdpReceiver::bind("127.0.0.1:0", &opts(2000, 256))
        .await
        .unwrap();
    // F64 frames of 4096 pairs are bigger than a datagram: each becomes two.
    let frames = common::stream(WireFormat::F64, 5 * 4096 + 17, 4096);
    let to_send = frames.clone();
    let sender = tokio::spawn(async move {
        let mut tx = UdpSender::connect(&addr.to_string(), None).await?;
        for f in &to_send {
            tx.send(f).await?;
            // Give the receiver a moment so loopback buffers never overflow.
            tokio::time::sleep(Duration::from_millis(2)).await;
        }
        tx.finish().await
    });
    let got = drain(&mut rx).await.unwrap();
    sender.await.unwrap().unwrap();
    let datagrams = 5 * 4096usize.div_ceil(udp_max_pairs(SampleKind::F64)) as u64 + 1;
    assert_eq!(
        rx.stats(),
        UdpStats {
            received: datagrams,
            ..UdpStats::default()
        }
    );
    assert_eq!(got.first(), frames.first());
    let Some(Frame::Header(h)) = got.first() else {
        panic!("no Header first")
    };
    let mut crc = Crc::with_header(h);
    let mut next = 0u64;
    for f in &got[1..got.len() - 1] {
        let Frame::Data(d) = f else { panic!("{f:?}") };
        assert_eq!(d.first_sample, next);
        for (k, p) in d.pairs.iter().enumerate() {
            assert_eq!(*p, common::pair(next + k as u64));
        }
        next += d.pairs.len() as u64;
        crc.update_frame(d);
    }
    let Some(Frame::End(e)) = got.last() else {
        panic!()
    };
    let Some(Frame::End(sent)) = frames.last() else {
        panic!()
    };
    assert_eq!(e.total_frames, datagrams);
    assert_eq!(e.total_samples, next);
    assert_eq!(e.crc32, crc.value());
    assert_eq!(e.crc32, sent.crc32, "chunking does not change the CRC");
}

#[tokio::test]
async fn reordered_and_duplicated_datagrams_come_out_in_order() {
    let (mut rx, addr) = UdpReceiver::bind("127.0.0.1:0", &opts(2000, 256))
        .await
        .unwrap();
    send_raw(
        addr,
        &[
            header(),
            header(),
            data(0),
            data(2),
            data(1),
            data(1),
            data(0),
            data(4),
            data(3),
            end(5),
            end(5),
        ],
    )
    .await;
    let got = drain(&mut rx).await.unwrap();
    assert!(matches!(got[0], Frame::Header(_)));
    assert_eq!(seqs(&got), vec![0, 1, 2, 3, 4]);
    assert!(matches!(got.last(), Some(Frame::End(_))));
    assert_eq!(got.len(), 7);
    assert_eq!(
        rx.stats(),
        UdpStats {
            received: 5,
            duplicates: 2,
            reordered: 2,
            ..UdpStats::default()
        }
    );
}

#[tokio::test]
async fn a_gap_that_never_fills_is_counted_lost_after_the_idle_timeout() {
    let (mut rx, addr) = UdpReceiver::bind("127.0.0.1:0", &opts(200, 256))
        .await
        .unwrap();
    send_raw(
        addr,
        &[header(), data(0), data(1), data(3), data(4), end(5)],
    )
    .await;
    let got = drain(&mut rx).await.unwrap();
    assert_eq!(seqs(&got), vec![0, 1, 3, 4]);
    assert!(matches!(got.last(), Some(Frame::End(_))));
    let s = rx.stats();
    assert_eq!((s.received, s.lost_frames, s.lost_samples), (4, 1, 100));
}

#[tokio::test]
async fn a_full_reorder_buffer_gives_up_on_the_gap_and_late_frames_are_dropped() {
    let (mut rx, addr) = UdpReceiver::bind("127.0.0.1:0", &opts(300, 4))
        .await
        .unwrap();
    let mut frames = vec![header(), data(0)];
    frames.extend((3..=8).map(data));
    frames.push(data(1)); // too late: the gap 1..3 was given up
    frames.push(data(2));
    frames.push(end(9));
    send_raw(addr, &frames).await;
    let got = drain(&mut rx).await.unwrap();
    assert_eq!(seqs(&got), vec![0, 3, 4, 5, 6, 7, 8]);
    let s = rx.stats();
    assert_eq!(
        (
            s.received,
            s.lost_frames,
            s.lost_samples,
            s.late,
            s.duplicates
        ),
        (7, 2, 200, 2, 0)
    );
}

#[tokio::test]
async fn a_lost_tail_is_counted_from_the_end_frame() {
    let (mut rx, addr) = UdpReceiver::bind("127.0.0.1:0", &opts(200, 256))
        .await
        .unwrap();
    send_raw(addr, &[header(), data(0), data(1), end(4)]).await;
    let got = drain(&mut rx).await.unwrap();
    assert_eq!(seqs(&got), vec![0, 1]);
    let s = rx.stats();
    assert_eq!((s.lost_frames, s.lost_samples), (2, 200));
}

#[tokio::test]
async fn a_lost_end_frame_ends_the_stream_after_the_idle_timeout() {
    let (mut rx, addr) = UdpReceiver::bind("127.0.0.1:0", &opts(200, 256))
        .await
        .unwrap();
    send_raw(addr, &[header(), data(0), data(1)]).await;
    let got = drain(&mut rx).await.unwrap();
    assert_eq!(seqs(&got), vec![0, 1]);
    assert!(!got.iter().any(|f| matches!(f, Frame::End(_))));
}

#[tokio::test]
async fn garbage_wrong_versions_and_partial_datagrams_are_ignored_and_counted() {
    let s = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let mut wrong_version = BytesMut::new();
    wrong_version.extend_from_slice(&ID.to_le_bytes());
    header().encode(&mut wrong_version);
    wrong_version[8 + 4] = chaomask_channel::VERSION + 1;
    let mut short = BytesMut::new();
    short.extend_from_slice(&ID.to_le_bytes());
    header().encode(&mut short);
    // Strays before, between and after a real stream: none is fatal.
    let (mut rx, addr) = UdpReceiver::bind("127.0.0.1:0", &opts(200, 256))
        .await
        .unwrap();
    s.send_to(b"hello", addr).await.unwrap();
    s.send_to(&wrong_version, addr).await.unwrap();
    send_from(&s, addr, ID, &[header(), data(0)]).await;
    s.send_to(&short[..20], addr).await.unwrap();
    send_from(&s, addr, ID, &[data(1), end(2)]).await;
    let got = drain(&mut rx).await.unwrap();
    assert_eq!(seqs(&got), vec![0, 1]);
    assert_eq!(rx.stats().strays, 3, "{:?}", rx.stats());
    // Only strays: the error says why they were ignored.
    let (mut rx, addr) = UdpReceiver::bind(
        "127.0.0.1:0",
        &RecvOptions {
            accept_timeout: Some(Duration::from_millis(300)),
            ..opts(200, 256)
        },
    )
    .await
    .unwrap();
    s.send_to(&wrong_version, addr).await.unwrap();
    let err = timeout(LIMIT, rx.recv()).await.unwrap().unwrap_err();
    assert!(
        matches!(err, ChannelError::NoUdpStream { ignored: 1, .. }),
        "{err}"
    );
    assert!(
        err.to_string()
            .contains(&format!("version {}", chaomask_channel::VERSION + 1)),
        "{err}"
    );
}

#[tokio::test]
async fn a_spoofed_header_sent_first_does_not_capture_the_receiver() {
    let (mut rx, addr) = UdpReceiver::bind("127.0.0.1:0", &opts(200, 256))
        .await
        .unwrap();
    let spoofer = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let real = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    send_from(&spoofer, addr, 666, &[header()]).await;
    send_from(&real, addr, ID, &[header(), data(0)]).await;
    // Once bound, the spoofer's data (and a second stream id from the real
    // peer) are foreign.
    send_from(&spoofer, addr, 666, &[data(1)]).await;
    send_from(&real, addr, 777, &[data(1)]).await;
    send_from(&real, addr, ID, &[data(1), end(2)]).await;
    let got = drain(&mut rx).await.unwrap();
    assert_eq!(seqs(&got), vec![0, 1]);
    assert_eq!(rx.peer(), Some(real.local_addr().unwrap()));
    assert_eq!(rx.stats().foreign, 3, "{:?}", rx.stats());
    // With the stream id given, another id is never a candidate.
    let (mut rx, addr) = UdpReceiver::bind(
        "127.0.0.1:0",
        &RecvOptions {
            udp_stream_id: Some(ID),
            ..opts(200, 256)
        },
    )
    .await
    .unwrap();
    send_from(&spoofer, addr, 666, &[header(), data(0), end(1)]).await;
    send_from(&real, addr, ID, &[header(), data(0), data(1), end(2)]).await;
    let got = drain(&mut rx).await.unwrap();
    assert_eq!(seqs(&got), vec![0, 1]);
    assert_eq!(rx.stats().foreign, 3);
}
