//! One sending and one receiving interface over every transport.
//!
//! [`FrameSender`] and [`FrameReceiver`] are enums over the TCP, UDP and
//! WAV-file implementations, opened from an [`Endpoint`]. Each
//! implementation is also usable on its own (`tcp`, `udp`, `file`).
//!
//! Shutdown comes from outside: every wait is bounded by an option in
//! [`RecvOptions`], and dropping a pending `recv` future (e.g. in
//! `tokio::select!` against a shutdown signal) is always safe.

pub mod file;
pub mod tcp;
pub mod udp;

use std::net::SocketAddr;
use std::time::Duration;

use crate::endpoint::Endpoint;
use crate::error::ChannelError;
use crate::frame::Frame;

pub use file::{FileReceiver, FileSender};
pub use tcp::{TcpReceiver, TcpSender};
pub use udp::{UdpReceiver, UdpSender, UdpStats};

/// How to open a sender.
#[derive(Debug, Clone)]
pub struct SendOptions {
    /// Replace an existing output file (file transport).
    pub force: bool,
    /// Give up connecting after this long (TCP).
    pub connect_timeout: Duration,
}

impl Default for SendOptions {
    fn default() -> Self {
        SendOptions {
            force: false,
            connect_timeout: Duration::from_secs(5),
        }
    }
}

/// How to open a receiver.
#[derive(Debug, Clone)]
pub struct RecvOptions {
    /// How long to wait for the sender's connection or first datagram
    /// (`None`: forever).
    pub accept_timeout: Option<Duration>,
    /// TCP: the longest silence between frames before giving up with
    /// [`ChannelError::Timeout`] (`None`: forever).
    pub read_timeout: Option<Duration>,
    /// UDP: silence after which a gap is declared lost and, with nothing
    /// buffered, the stream is considered over (End lost).
    pub udp_idle_timeout: Duration,
    /// UDP: most out-of-order frames held while waiting for a gap to fill.
    pub udp_reorder_window: usize,
}

impl Default for RecvOptions {
    fn default() -> Self {
        RecvOptions {
            accept_timeout: None,
            read_timeout: Some(Duration::from_secs(10)),
            udp_idle_timeout: Duration::from_secs(2),
            udp_reorder_window: 256,
        }
    }
}

/// The sending side of any transport.
#[derive(Debug)]
pub enum FrameSender {
    Tcp(TcpSender),
    Udp(UdpSender),
    File(FileSender),
}

impl FrameSender {
    /// Connects (TCP), targets (UDP) or creates (file) `endpoint`.
    pub async fn open(endpoint: &Endpoint, opts: &SendOptions) -> Result<Self, ChannelError> {
        Ok(match endpoint {
            Endpoint::Tcp { addr } => {
                FrameSender::Tcp(TcpSender::connect(addr, opts.connect_timeout).await?)
            }
            Endpoint::Udp { addr } => FrameSender::Udp(UdpSender::connect(addr).await?),
            Endpoint::File { path } => FrameSender::File(FileSender::create(path, opts.force)?),
        })
    }

    /// Sends one frame. Frames are validated first (see [`Frame::validate`]).
    pub async fn send(&mut self, frame: &Frame) -> Result<(), ChannelError> {
        match self {
            FrameSender::Tcp(s) => s.send(frame).await,
            FrameSender::Udp(s) => s.send(frame).await,
            FrameSender::File(s) => s.send(frame),
        }
    }

    /// Flushes and closes; for files, renames the finished file into place.
    pub async fn finish(self) -> Result<(), ChannelError> {
        match self {
            FrameSender::Tcp(s) => s.finish().await,
            FrameSender::Udp(s) => s.finish().await,
            FrameSender::File(s) => s.finish(),
        }
    }
}

/// The receiving side of any transport.
#[derive(Debug)]
pub enum FrameReceiver {
    Tcp(TcpReceiver),
    Udp(UdpReceiver),
    File(FileReceiver),
}

impl FrameReceiver {
    /// Listens (TCP), binds (UDP) or opens (file) `endpoint`. Returns the
    /// bound socket address for network transports, so port 0 works.
    /// Callers should bind loopback unless remote senders are intended.
    pub async fn bind(
        endpoint: &Endpoint,
        opts: &RecvOptions,
    ) -> Result<(Self, Option<SocketAddr>), ChannelError> {
        Ok(match endpoint {
            Endpoint::Tcp { addr } => {
                let (r, a) = TcpReceiver::bind(addr, opts).await?;
                (FrameReceiver::Tcp(r), Some(a))
            }
            Endpoint::Udp { addr } => {
                let (r, a) = UdpReceiver::bind(addr, opts).await?;
                (FrameReceiver::Udp(r), Some(a))
            }
            Endpoint::File { path } => (FrameReceiver::File(FileReceiver::open(path)?), None),
        })
    }

    /// Next frame in order; `Ok(None)` once the stream is over.
    pub async fn recv(&mut self) -> Result<Option<Frame>, ChannelError> {
        match self {
            FrameReceiver::Tcp(r) => r.recv().await,
            FrameReceiver::Udp(r) => r.recv().await,
            FrameReceiver::File(r) => r.recv(),
        }
    }

    /// Loss and reordering counters, for the UDP transport.
    pub fn udp_stats(&self) -> Option<UdpStats> {
        match self {
            FrameReceiver::Udp(r) => Some(r.stats()),
            _ => None,
        }
    }
}
