//! TCP transport: the sender connects and streams frames through
//! [`FrameCodec`]; the receiver listens, takes the first connection that
//! opens with a frame, and reads frames until the End frame.
//!
//! A connection that sends no complete frame within [`FIRST_FRAME`] (or
//! closes without one) does not spend the listener: the receiver keeps
//! listening, up to [`MAX_PENDING`] connections at a time, within the
//! accept timeout. So an idle stranger cannot lock the real sender out.
//! A connection whose first bytes are not a valid frame is still the
//! stream's failure (integrity), as before.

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

/// How long a new connection has to deliver its first complete frame
/// before it is dropped and the receiver listens on (the read timeout
/// when that is shorter).
pub const FIRST_FRAME: Duration = Duration::from_secs(5);

/// Connections waiting for their first frame at once; more wait in the
/// listen backlog until one is decided.
pub const MAX_PENDING: usize = 16;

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
            let first = self
                .read_timeout
                .map_or(FIRST_FRAME, |t| t.min(FIRST_FRAME));
            let (framed, peer, frame) = with_timeout(
                self.accept_timeout,
                "waiting for a TCP sender",
                first_sender(&listener, first),
            )
            .await??;
            self.peer = Some(peer);
            self.framed = Some(framed);
            self.frames += 1;
            if matches!(frame, Frame::End(_)) {
                self.ended = true;
            }
            return Ok(Some(frame));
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

type Framed = FramedRead<TcpStream, FrameCodec>;

/// Accept connections until one delivers a first frame within `first`
/// (or sends bytes that are no frame: that error is returned); idle and
/// empty connections are dropped, at most [`MAX_PENDING`] wait at once.
async fn first_sender(
    listener: &TcpListener,
    first: Duration,
) -> Result<(Framed, SocketAddr, Frame), ChannelError> {
    use futures::stream::FuturesUnordered;
    let mut pending = FuturesUnordered::new();
    loop {
        tokio::select! {
            accepted = listener.accept(), if pending.len() < MAX_PENDING => {
                let (stream, peer) = accepted?;
                stream.set_nodelay(true)?;
                let mut framed = FramedRead::with_capacity(stream, FrameCodec, READ_CAPACITY);
                pending.push(async move {
                    let got = tokio::time::timeout(first, framed.next()).await;
                    (got, framed, peer)
                });
            }
            Some((got, framed, peer)) = pending.next(), if !pending.is_empty() => {
                match got {
                    Ok(Some(Ok(frame))) => return Ok((framed, peer, frame)),
                    Ok(Some(Err(e))) => return Err(e),
                    // Closed without a frame, or idle: listen on.
                    Ok(None) | Err(_) => {}
                }
            }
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
