//! UDP transport: one frame per datagram.
//!
//! The sender re-chunks Data frames so each datagram stays under
//! [`UDP_MAX_DATAGRAM`] bytes and numbers the datagrams itself (`seq` from
//! 0, `first_sample` kept exact); Header and End go out
//! [`UDP_REPEAT`] times, and End's `total_frames` counts datagrams. The
//! receiver locks onto the first peer it hears, puts Data frames back in
//! order through a bounded reorder buffer, drops duplicates, and declares a
//! gap lost once the buffer is full or the sender falls silent for the idle
//! timeout, keeping score in [`UdpStats`].

use std::collections::{BTreeMap, VecDeque};
use std::io;
use std::net::SocketAddr;
use std::ops::Range;
use std::time::Duration;

use bytes::BytesMut;
use tokio::net::UdpSocket;

use crate::error::ChannelError;
use crate::frame::{Data, End, Frame, PREFIX_LEN, SampleKind};
use crate::transport::RecvOptions;

/// Upper bound on one datagram, well under the 65 507-byte UDP limit.
pub const UDP_MAX_DATAGRAM: usize = 60_000;
/// Header and End frames are sent this many times.
pub const UDP_REPEAT: usize = 3;
/// How many recently skipped gaps are remembered to tell late frames from duplicates.
const LOST_MEMORY: usize = 64;
/// A missing frame this many sequence numbers behind the newest one is
/// given up at once: reordering on real paths (and in the impairments,
/// at most 8) is far shallower, so waiting longer only stalls the stream.
pub const UDP_GAP_DEPTH: u64 = 32;
/// Once the End frame is in, a remaining gap is given up after this much
/// silence rather than the full idle timeout.
const AFTER_END_GRACE: Duration = Duration::from_millis(100);

/// Most pairs one datagram carries for `kind`: 7496 (F32) or 3748 (F64).
pub const fn udp_max_pairs(kind: SampleKind) -> usize {
    (UDP_MAX_DATAGRAM - PREFIX_LEN - 24) / (2 * kind.width())
}

/// Sends frames to one UDP peer.
#[derive(Debug)]
pub struct UdpSender {
    socket: UdpSocket,
    addr: String,
    buf: BytesMut,
    seq: u64,
    /// Seeded datagram loss, reordering and duplication (experiments only).
    impair: Option<crate::impair::PacketScheduler<bytes::Bytes>>,
    outgoing: Vec<bytes::Bytes>,
}

impl UdpSender {
    /// Binds an ephemeral local port of the right family and connects it to
    /// `addr`, so ICMP "port unreachable" surfaces as an error.
    pub async fn connect(addr: &str) -> Result<UdpSender, ChannelError> {
        let target = tokio::net::lookup_host(addr)
            .await
            .map_err(|source| ChannelError::Connect {
                addr: addr.to_string(),
                source,
            })?
            .next()
            .ok_or_else(|| ChannelError::Connect {
                addr: addr.to_string(),
                source: io::Error::new(io::ErrorKind::NotFound, "host has no address"),
            })?;
        let local = if target.is_ipv4() {
            "0.0.0.0:0"
        } else {
            "[::]:0"
        };
        let socket = UdpSocket::bind(local)
            .await
            .map_err(|source| ChannelError::Bind {
                addr: local.to_string(),
                source,
            })?;
        socket
            .connect(target)
            .await
            .map_err(|source| ChannelError::Connect {
                addr: addr.to_string(),
                source,
            })?;
        Ok(UdpSender {
            socket,
            addr: addr.to_string(),
            buf: BytesMut::with_capacity(UDP_MAX_DATAGRAM),
            seq: 0,
            impair: None,
            outgoing: Vec::new(),
        })
    }

    /// Apply seeded loss, reordering and duplication to Data datagrams from
    /// now on (Header and End datagrams, already sent three times, are
    /// left alone). For channel experiments.
    pub fn set_packet_impairments(
        &mut self,
        imp: crate::impair::PacketImpairments,
        seed: u64,
    ) -> Result<(), crate::impair::ImpairError> {
        self.impair = Some(crate::impair::PacketScheduler::new(imp, seed)?);
        Ok(())
    }

    /// Sends `frame`, splitting Data frames into datagram-sized pieces.
    pub async fn send(&mut self, frame: &Frame) -> Result<(), ChannelError> {
        frame.validate()?;
        match frame {
            Frame::Header(_) => self.send_repeated(frame).await,
            Frame::End(e) => {
                // Datagrams still held back by the impairments go first.
                if let Some(s) = self.impair.as_mut() {
                    let mut out = Vec::new();
                    s.flush(&mut out);
                    for d in out {
                        self.send_bytes(&d).await?;
                    }
                }
                let end = Frame::End(End {
                    total_frames: self.seq,
                    ..*e
                });
                self.send_repeated(&end).await
            }
            Frame::Data(d) => {
                let step = udp_max_pairs(d.format);
                for (i, chunk) in d.pairs.chunks(step).enumerate() {
                    let piece = Frame::Data(Data {
                        seq: self.seq,
                        first_sample: d.first_sample + (i * step) as u64,
                        format: d.format,
                        pairs: chunk.to_vec(),
                    });
                    self.seq += 1;
                    if self.impair.is_some() {
                        self.buf.clear();
                        piece.encode(&mut self.buf);
                        let dgram = self.buf.split().freeze();
                        let mut out = std::mem::take(&mut self.outgoing);
                        if let Some(s) = self.impair.as_mut() {
                            s.push(dgram, &mut out);
                        }
                        for d in out.drain(..) {
                            self.send_bytes(&d).await?;
                        }
                        self.outgoing = out;
                    } else {
                        self.send_one(&piece).await?;
                    }
                }
                Ok(())
            }
        }
    }

    /// Nothing is buffered; provided for symmetry with the other transports.
    pub async fn finish(self) -> Result<(), ChannelError> {
        Ok(())
    }

    async fn send_repeated(&mut self, frame: &Frame) -> Result<(), ChannelError> {
        for _ in 0..UDP_REPEAT {
            self.send_one(frame).await?;
        }
        Ok(())
    }

    async fn send_one(&mut self, frame: &Frame) -> Result<(), ChannelError> {
        self.buf.clear();
        frame.encode(&mut self.buf);
        let b = std::mem::take(&mut self.buf);
        let r = self.send_bytes(&b).await;
        self.buf = b;
        r
    }

    async fn send_bytes(&mut self, bytes: &[u8]) -> Result<(), ChannelError> {
        match self.socket.send(bytes).await {
            Ok(_) => Ok(()),
            Err(e) if e.kind() == io::ErrorKind::ConnectionRefused => {
                Err(ChannelError::ConnectionRefused {
                    addr: self.addr.clone(),
                })
            }
            Err(e) => Err(e.into()),
        }
    }
}

/// What the UDP receiver saw. Counts refer to Data datagrams.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct UdpStats {
    /// Distinct Data frames received and delivered.
    pub received: u64,
    /// Data frames received again (already delivered or already buffered).
    pub duplicates: u64,
    /// Data frames that arrived after a frame with a higher `seq`.
    pub reordered: u64,
    /// Data frames never delivered: gaps given up on, plus a missing tail.
    pub lost_frames: u64,
    /// Samples in those lost frames.
    pub lost_samples: u64,
    /// Data frames that arrived after their gap had been declared lost.
    pub late: u64,
    /// Datagrams ignored because they came from another peer.
    pub foreign: u64,
}

/// Receives one UDP stream and yields its frames in order.
#[derive(Debug)]
pub struct UdpReceiver {
    socket: UdpSocket,
    buf: Vec<u8>,
    peer: Option<SocketAddr>,
    accept_timeout: Option<Duration>,
    idle_timeout: Duration,
    window: usize,
    header_seen: bool,
    end: Option<End>,
    done: bool,
    next_seq: u64,
    next_sample: u64,
    max_seq: Option<u64>,
    pending: BTreeMap<u64, Data>,
    ready: VecDeque<Frame>,
    skipped: VecDeque<Range<u64>>,
    stats: UdpStats,
}

/// The receive buffer a receiver asks the kernel for: about 2 s of a
/// 48 kHz f32 stream, so that a scheduling hiccup of the receiver does not
/// drop datagrams. The kernel caps it at `net.core.rmem_max` (Linux: 4 MiB
/// on most machines; asking is best effort).
pub const RECV_BUFFER_BYTES: usize = 4 << 20;

/// Bind the first address `addr` resolves to, with a receive buffer of
/// `recv_buffer` bytes (best effort).
async fn bind_with_buffer(addr: &str, recv_buffer: usize) -> std::io::Result<UdpSocket> {
    use socket2::{Domain, Protocol, Socket, Type};
    let mut last = None;
    for a in tokio::net::lookup_host(addr).await? {
        let s = Socket::new(Domain::for_address(a), Type::DGRAM, Some(Protocol::UDP))?;
        // Best effort: a smaller buffer still works, with more loss.
        let _ = s.set_recv_buffer_size(recv_buffer);
        match s.bind(&a.into()) {
            Ok(()) => {
                s.set_nonblocking(true)?;
                return UdpSocket::from_std(s.into());
            }
            Err(e) => last = Some(e),
        }
    }
    Err(last.unwrap_or_else(|| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            format!("{addr} resolves to no address"),
        )
    }))
}

impl UdpReceiver {
    /// Binds `addr` and returns the address actually bound (port 0 works).
    /// As with TCP, prefer loopback unless network senders are intended.
    pub async fn bind(
        addr: &str,
        opts: &RecvOptions,
    ) -> Result<(UdpReceiver, SocketAddr), ChannelError> {
        let socket = bind_with_buffer(addr, RECV_BUFFER_BYTES)
            .await
            .map_err(|source| ChannelError::Bind {
                addr: addr.to_string(),
                source,
            })?;
        let local = socket.local_addr()?;
        Ok((
            UdpReceiver {
                socket,
                buf: vec![0; 65_536],
                peer: None,
                accept_timeout: opts.accept_timeout,
                idle_timeout: opts.udp_idle_timeout,
                window: opts.udp_reorder_window.max(1),
                header_seen: false,
                end: None,
                done: false,
                next_seq: 0,
                next_sample: 0,
                max_seq: None,
                pending: BTreeMap::new(),
                ready: VecDeque::new(),
                skipped: VecDeque::new(),
                stats: UdpStats::default(),
            },
            local,
        ))
    }

    /// Counters so far.
    pub fn stats(&self) -> UdpStats {
        self.stats
    }

    /// The peer this receiver locked onto.
    pub fn peer(&self) -> Option<SocketAddr> {
        self.peer
    }

    /// Next frame in order: the Header, Data frames by `seq` (gaps skipped,
    /// see `Data::first_sample`), then End; `Ok(None)` afterwards, or when
    /// the sender fell silent for the idle timeout without an End.
    pub async fn recv(&mut self) -> Result<Option<Frame>, ChannelError> {
        loop {
            if let Some(f) = self.ready.pop_front() {
                return Ok(Some(f));
            }
            if self.done {
                return Ok(None);
            }
            if self.header_seen {
                if let Some(d) = self.pending.remove(&self.next_seq) {
                    self.deliver(d);
                    continue;
                }
                match self.end {
                    Some(end) if self.next_seq >= end.total_frames => {
                        self.finish_with(end);
                        continue;
                    }
                    _ => {}
                }
            }
            let deep = self
                .max_seq
                .is_some_and(|m| m >= self.next_seq + UDP_GAP_DEPTH);
            if self.pending.len() >= self.window || (deep && !self.pending.is_empty()) {
                self.give_up_gap()?;
                continue;
            }
            let wait = if self.peer.is_none() {
                self.accept_timeout
            } else if self.end.is_some() {
                Some(self.idle_timeout.min(AFTER_END_GRACE))
            } else {
                Some(self.idle_timeout)
            };
            let got = match wait {
                None => Some(self.socket.recv_from(&mut self.buf).await),
                Some(t) => tokio::time::timeout(t, self.socket.recv_from(&mut self.buf))
                    .await
                    .ok(),
            };
            match got {
                None if self.peer.is_none() => {
                    return Err(ChannelError::Timeout {
                        during: "waiting for a UDP sender",
                        after: wait.unwrap_or_default(),
                    });
                }
                None => self.on_idle()?,
                Some(Err(e)) => return Err(e.into()),
                Some(Ok((n, from))) => self.on_datagram(n, from)?,
            }
        }
    }

    fn on_datagram(&mut self, n: usize, from: SocketAddr) -> Result<(), ChannelError> {
        match self.peer {
            None => self.peer = Some(from),
            Some(p) if p != from => {
                self.stats.foreign += 1;
                return Ok(());
            }
            Some(_) => {}
        }
        let mut bytes = BytesMut::from(&self.buf[..n]);
        let frame = match Frame::decode(&mut bytes)? {
            None => {
                return Err(ChannelError::BadDatagram {
                    from,
                    why: format!("{n} bytes hold only part of a frame"),
                });
            }
            Some(_) if !bytes.is_empty() => {
                return Err(ChannelError::BadDatagram {
                    from,
                    why: format!("{} stray bytes after the frame", bytes.len()),
                });
            }
            Some(f) => f,
        };
        match frame {
            Frame::Header(h) => {
                if !self.header_seen {
                    self.header_seen = true;
                    self.ready.push_back(Frame::Header(h));
                }
            }
            Frame::End(e) => {
                if self.end.is_none() {
                    self.end = Some(e);
                }
            }
            Frame::Data(d) => self.on_data(d),
        }
        Ok(())
    }

    fn on_data(&mut self, d: Data) {
        let seq = d.seq;
        if seq < self.next_seq {
            if self.skipped.iter().any(|r| r.contains(&seq)) {
                self.stats.late += 1;
            } else {
                self.stats.duplicates += 1;
            }
            return;
        }
        if self.pending.contains_key(&seq) {
            self.stats.duplicates += 1;
            return;
        }
        if self.max_seq.is_some_and(|m| m > seq) {
            self.stats.reordered += 1;
        }
        self.max_seq = Some(self.max_seq.map_or(seq, |m| m.max(seq)));
        self.pending.insert(seq, d);
    }

    fn deliver(&mut self, d: Data) {
        self.stats.received += 1;
        self.next_seq = d.seq + 1;
        self.next_sample = d.first_sample + d.pairs.len() as u64;
        self.ready.push_back(Frame::Data(d));
    }

    /// Skips to the oldest buffered frame, counting what was jumped over.
    fn give_up_gap(&mut self) -> Result<(), ChannelError> {
        if !self.header_seen {
            return Err(ChannelError::OutOfOrder {
                what: format!(
                    "{} data frames arrived but the Header frame never did",
                    self.pending.len()
                ),
            });
        }
        let Some((&seq, d)) = self.pending.iter().next() else {
            return Ok(());
        };
        self.record_loss(self.next_seq..seq, d.first_sample);
        self.next_seq = seq;
        Ok(())
    }

    fn record_loss(&mut self, frames: Range<u64>, resume_sample: u64) {
        if frames.is_empty() {
            return;
        }
        self.stats.lost_frames += frames.end - frames.start;
        self.stats.lost_samples += resume_sample.saturating_sub(self.next_sample);
        self.next_sample = self.next_sample.max(resume_sample);
        if self.skipped.len() == LOST_MEMORY {
            self.skipped.pop_front();
        }
        self.skipped.push_back(frames);
    }

    fn on_idle(&mut self) -> Result<(), ChannelError> {
        if !self.pending.is_empty() {
            return self.give_up_gap();
        }
        match self.end {
            Some(end) => self.finish_with(end),
            None => self.done = true,
        }
        Ok(())
    }

    fn finish_with(&mut self, end: End) {
        self.record_loss(self.next_seq..end.total_frames, end.total_samples);
        self.ready.push_back(Frame::End(end));
        self.done = true;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn the_receive_buffer_is_enlarged_up_to_the_kernels_cap() {
        let want = 1 << 20;
        let s = bind_with_buffer("127.0.0.1:0", want).await.unwrap();
        let got = socket2::SockRef::from(&s).recv_buffer_size().unwrap();
        // Linux reports twice what it grants, and grants at most rmem_max.
        let cap = std::fs::read_to_string("/proc/sys/net/core/rmem_max")
            .ok()
            .and_then(|t| t.trim().parse::<usize>().ok());
        if let Some(cap) = cap {
            assert!(
                got >= want.min(cap),
                "buffer {got} B, asked {want}, cap {cap}"
            );
        }
        assert!(bind_with_buffer("not an address", want).await.is_err());
    }
}
