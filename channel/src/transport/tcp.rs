//! TCP transport: the sender connects and streams frames through
//! [`FrameCodec`]; the receiver listens, accepts exactly one connection and
//! reads frames until the End frame.

use std::io;
use std::net::SocketAddr;
use std::time::Duration;

use futures::{SinkExt, StreamExt};
use tokio::net::{TcpListener, TcpStream};
use tokio_util::codec::{FramedRead, FramedWrite};

use crate::codec::FrameCodec;
use crate::error::ChannelError;
use crate::frame::Frame;
use crate::transport::RecvOptions;

/// Read buffer size: several maximal Data frames, so the decoder rarely
/// waits on a partial frame.
const READ_CAPACITY: usize = 256 * 1024;

/// Sending half of a TCP stream.
#[derive(Debug)]
pub struct TcpSender {
    framed: FramedWrite<TcpStream, FrameCodec>,
}

impl TcpSender {
    /// Connects to `addr` (`HOST:PORT`), giving up after `timeout`.
    pub async fn connect(addr: &str, timeout: Duration) -> Result<TcpSender, ChannelError> {
        let stream = match tokio::time::timeout(timeout, TcpStream::connect(addr)).await {
            Err(_) => {
                return Err(ChannelError::Timeout {
                    during: "connecting over TCP",
                    after: timeout,
                });
            }
            Ok(Err(e)) if e.kind() == io::ErrorKind::ConnectionRefused => {
                return Err(ChannelError::ConnectionRefused {
                    addr: addr.to_string(),
                });
            }
            Ok(Err(source)) => {
                return Err(ChannelError::Connect {
                    addr: addr.to_string(),
                    source,
                });
            }
            Ok(Ok(s)) => s,
        };
        // Frames are already large; don't let Nagle hold back Header/End.
        stream.set_nodelay(true)?;
        Ok(TcpSender {
            framed: FramedWrite::new(stream, FrameCodec),
        })
    }

    /// Sends one frame and flushes it (a 4096-pair frame is one write).
    pub async fn send(&mut self, frame: &Frame) -> Result<(), ChannelError> {
        self.framed.send(frame).await
    }

    /// Flushes and closes the write side, so the receiver sees a clean EOF.
    pub async fn finish(mut self) -> Result<(), ChannelError> {
        SinkExt::<&Frame>::close(&mut self.framed).await
    }
}

/// Receiving half: a listener that accepts one sender.
#[derive(Debug)]
pub struct TcpReceiver {
    listener: Option<TcpListener>,
    framed: Option<FramedRead<TcpStream, FrameCodec>>,
    accept_timeout: Option<Duration>,
    read_timeout: Option<Duration>,
    frames: u64,
    ended: bool,
    peer: Option<SocketAddr>,
}

impl TcpReceiver {
    /// Listens on `addr` and returns the address actually bound (so port 0
    /// works). Callers should prefer a loopback address unless they mean to
    /// accept senders from the network: nothing here authenticates the peer.
    pub async fn bind(
        addr: &str,
        opts: &RecvOptions,
    ) -> Result<(TcpReceiver, SocketAddr), ChannelError> {
        let listener = TcpListener::bind(addr)
            .await
            .map_err(|source| ChannelError::Bind {
                addr: addr.to_string(),
                source,
            })?;
        let local = listener.local_addr()?;
        Ok((
            TcpReceiver {
                listener: Some(listener),
                framed: None,
                accept_timeout: opts.accept_timeout,
                read_timeout: opts.read_timeout,
                frames: 0,
                ended: false,
                peer: None,
            },
            local,
        ))
    }

    /// The connected sender, once accepted.
    pub fn peer(&self) -> Option<SocketAddr> {
        self.peer
    }

    /// Next frame; `Ok(None)` after the End frame. The first call waits for
    /// the sender to connect. A connection that closes before End is
    /// [`ChannelError::ClosedMidStream`].
    pub async fn recv(&mut self) -> Result<Option<Frame>, ChannelError> {
        if self.ended {
            return Ok(None);
        }
        if self.framed.is_none() {
            let listener = self.listener.take().expect("listener until accepted");
            let (stream, peer) = with_timeout(
                self.accept_timeout,
                "waiting for a TCP sender",
                listener.accept(),
            )
            .await??;
            stream.set_nodelay(true)?;
            self.peer = Some(peer);
            self.framed = Some(FramedRead::with_capacity(stream, FrameCodec, READ_CAPACITY));
        }
        let framed = self.framed.as_mut().expect("connected");
        match with_timeout(
            self.read_timeout,
            "reading from the TCP sender",
            framed.next(),
        )
        .await?
        {
            Some(Ok(frame)) => {
                self.frames += 1;
                if matches!(frame, Frame::End(_)) {
                    self.ended = true;
                }
                Ok(Some(frame))
            }
            Some(Err(e)) => Err(e),
            None => Err(ChannelError::ClosedMidStream {
                frames: self.frames,
            }),
        }
    }
}

async fn with_timeout<F: std::future::Future>(
    limit: Option<Duration>,
    during: &'static str,
    fut: F,
) -> Result<F::Output, ChannelError> {
    match limit {
        None => Ok(fut.await),
        Some(after) => tokio::time::timeout(after, fut)
            .await
            .map_err(|_| ChannelError::Timeout { during, after }),
    }
}
