//! TCP transport over 127.0.0.1 with OS-chosen ports: a full stream
//! round-trips, and refusals, garbage, wrong versions, truncation and
//! silent peers all end in a clear error.

use crate::common;
use std::time::Duration;

use chaomask_channel::transport::{TcpReceiver, TcpSender};
use chaomask_channel::{
    ChannelError, Crc, Endpoint, Frame, FrameError, FrameReceiver, FrameSender, RecvOptions,
    SendOptions, WireFormat,
};
use tokio::io::AsyncWriteExt;
use tokio::net::TcpStream;
use tokio::time::timeout;

const LIMIT: Duration = Duration::from_secs(20);

fn opts() -> RecvOptions {
    RecvOptions {
        accept_timeout: Some(Duration::from_secs(10)),
        read_timeout: Some(Duration::from_secs(10)),
        ..RecvOptions::default()
    }
}

async fn receive_all(rx: &mut FrameReceiver) -> Result<Vec<Frame>, ChannelError> {
    let mut got = Vec::new();
    // Bounded: a stream here never has more than a few hundred frames.
    for _ in 0..10_000 {
        match rx.recv().await? {
            Some(f) => got.push(f),
            None => return Ok(got),
        }
    }
    panic!("receiver never ended");
}

#[tokio::test]
async fn a_stream_round_trips_exactly() {
    for wire in [WireFormat::F32, WireFormat::F64] {
        let frames = common::stream(wire, 100_003, 4096);
        let ep = Endpoint::parse("tcp://127.0.0.1:0").unwrap();
        let (mut rx, addr) = FrameReceiver::bind(&ep, &opts()).await.unwrap();
        let addr = addr.unwrap();
        let to_send = frames.clone();
        let sender = tokio::spawn(async move {
            let ep = Endpoint::parse(&format!("tcp://{addr}")).unwrap();
            let mut tx = FrameSender::open(&ep, &SendOptions::default()).await?;
            for f in &to_send {
                tx.send(f).await?;
            }
            tx.finish().await
        });
        let got = timeout(LIMIT, receive_all(&mut rx)).await.unwrap().unwrap();
        sender.await.unwrap().unwrap();
        assert_eq!(got.len(), frames.len());
        let Some(Frame::Header(h)) = got.first() else {
            panic!("no Header first")
        };
        let mut crc = Crc::with_header(h);
        for (g, f) in got.iter().zip(&frames) {
            match (g, f) {
                (Frame::Data(g), Frame::Data(f)) => {
                    assert_eq!(g.first_sample, f.first_sample);
                    for (a, b) in g.pairs.iter().zip(&f.pairs) {
                        assert_eq!(a[0], f.format.round(b[0]));
                        assert_eq!(a[1], f.format.round(b[1]));
                    }
                    crc.update_frame(g);
                }
                _ => assert_eq!(g, f),
            }
        }
        let Some(Frame::End(end)) = got.last() else {
            panic!("no End")
        };
        assert_eq!(end.crc32, crc.value());
        assert!(rx.recv().await.unwrap().is_none(), "stays ended");
    }
}

#[tokio::test]
async fn nobody_listening_is_a_clear_error() {
    let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = l.local_addr().unwrap();
    drop(l);
    let err = TcpSender::connect(&addr.to_string(), Duration::from_secs(5))
        .await
        .unwrap_err();
    assert_eq!(
        err.to_string(),
        format!("nobody is listening at {addr} (connection refused)")
    );
}

/// Starts a receiver and a raw client that writes `bytes` then closes.
async fn feed_raw(bytes: Vec<u8>, close: bool) -> (TcpReceiver, tokio::task::JoinHandle<()>) {
    let (rx, addr) = TcpReceiver::bind(
        "127.0.0.1:0",
        &RecvOptions {
            read_timeout: Some(Duration::from_millis(300)),
            ..opts()
        },
    )
    .await
    .unwrap();
    let client = tokio::spawn(async move {
        let mut s = TcpStream::connect(addr).await.unwrap();
        s.write_all(&bytes).await.unwrap();
        if close {
            s.shutdown().await.unwrap();
        } else {
            tokio::time::sleep(Duration::from_secs(2)).await;
        }
    });
    (rx, client)
}

fn encoded(frames: &[Frame]) -> Vec<u8> {
    let mut buf = bytes::BytesMut::new();
    for f in frames {
        f.encode(&mut buf);
    }
    buf.to_vec()
}

#[tokio::test]
async fn garbage_is_rejected() {
    let (mut rx, client) = feed_raw(b"GET / HTTP/1.1\r\n\r\n".to_vec(), true).await;
    let err = timeout(LIMIT, rx.recv()).await.unwrap().unwrap_err();
    assert!(
        matches!(err, ChannelError::Frame(FrameError::BadMagic { .. })),
        "{err}"
    );
    client.await.unwrap();
}

#[tokio::test]
async fn wrong_version_is_rejected_with_both_versions() {
    let mut bytes = encoded(&common::stream(WireFormat::F32, 10, 10)[..1]);
    bytes[4] = 7;
    let (mut rx, client) = feed_raw(bytes, true).await;
    let err = timeout(LIMIT, rx.recv()).await.unwrap().unwrap_err();
    assert!(
        err.to_string().contains(&format!(
            "peer speaks wire version 7, this build speaks {}",
            chaomask_channel::VERSION
        )),
        "{err}"
    );
    client.await.unwrap();
}

#[tokio::test]
async fn oversized_frame_is_rejected_before_it_arrives() {
    let mut bytes = b"CMSK\x04\x02".to_vec();
    bytes.extend_from_slice(&(64u32 << 20).to_le_bytes());
    let (mut rx, client) = feed_raw(bytes, false).await;
    let err = timeout(LIMIT, rx.recv()).await.unwrap().unwrap_err();
    assert!(
        matches!(
            err,
            ChannelError::Frame(FrameError::FrameTooLarge { len, .. }) if len == 64 << 20
        ),
        "{err}"
    );
    client.abort();
}

#[tokio::test]
async fn closing_mid_frame_or_before_end_is_an_error() {
    let frames = common::stream(WireFormat::F32, 5000, 4096);
    let mut bytes = encoded(&frames[..2]);
    bytes.truncate(bytes.len() - 100);
    let (mut rx, client) = feed_raw(bytes, true).await;
    assert!(matches!(rx.recv().await.unwrap(), Some(Frame::Header(_))));
    let err = timeout(LIMIT, rx.recv()).await.unwrap().unwrap_err();
    assert!(matches!(err, ChannelError::Truncated { .. }), "{err}");
    client.await.unwrap();

    let (mut rx, client) = feed_raw(encoded(&frames[..2]), true).await;
    rx.recv().await.unwrap();
    rx.recv().await.unwrap();
    let err = timeout(LIMIT, rx.recv()).await.unwrap().unwrap_err();
    assert!(
        matches!(err, ChannelError::ClosedMidStream { frames: 2 }),
        "{err}"
    );
    client.await.unwrap();
}

#[tokio::test]
async fn a_silent_peer_times_out() {
    let frames = common::stream(WireFormat::F32, 10, 10);
    let (mut rx, client) = feed_raw(encoded(&frames[..1]), false).await;
    rx.recv().await.unwrap();
    let err = timeout(LIMIT, rx.recv()).await.unwrap().unwrap_err();
    assert!(matches!(err, ChannelError::Timeout { .. }), "{err}");
    client.abort();
}

#[tokio::test]
async fn nobody_connecting_times_out() {
    let (mut rx, _) = TcpReceiver::bind(
        "127.0.0.1:0",
        &RecvOptions {
            accept_timeout: Some(Duration::from_millis(100)),
            ..opts()
        },
    )
    .await
    .unwrap();
    let err = timeout(LIMIT, rx.recv()).await.unwrap().unwrap_err();
    assert!(
        err.to_string().contains("waiting for a TCP sender"),
        "{err}"
    );
}
