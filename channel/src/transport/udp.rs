//! UDP transport: one frame per datagram, in a session envelope.
//!
//! Every datagram is `[stream id: u64 LE][one encoded frame]`. The sender
//! picks the stream id at random (or is given one) and re-chunks Data
//! frames so each datagram stays under [`UDP_MAX_DATAGRAM`] bytes, numbering
//! the datagrams itself (`seq` from 0, `first_sample` kept exact); Header
//! and End go out [`UDP_REPEAT`] times, and End's `total_frames` counts
//! datagrams.
//!
//! The receiver binds to one stream: a (source address, stream id) whose
//! Header arrived *and* that then sends data (or its End). A header alone
//! binds nothing, so one spoofed header datagram sent first no longer
//! captures a reception; with [`RecvOptions::udp_stream_id`] only that id
//! is accepted at all. Once bound, datagrams from another source or with
//! another id, and datagrams that are not one well-formed frame, are
//! ignored and counted ([`UdpStats::foreign`], [`UdpStats::strays`]), never
//! fatal. It puts Data frames back in order through a bounded reorder
//! buffer, drops duplicates, and declares a gap lost once the buffer is
//! full or the sender falls silent for the idle timeout, keeping score in
//! [`UdpStats`].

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
/// Bytes of the session envelope before each frame: the stream id.
pub const UDP_ENVELOPE: usize = 8;
/// Most streams a receiver keeps as candidates (a header seen, no data
/// yet) before it binds to one.
pub const UDP_MAX_CANDIDATES: usize = 8;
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
    (UDP_MAX_DATAGRAM - UDP_ENVELOPE - PREFIX_LEN - 24) / (2 * kind.width())
}

/// Sends frames to one UDP peer.
#[derive(Debug)]
pub struct UdpSender {
    socket: UdpSocket,
    addr: String,
    buf: BytesMut,
    seq: u64,
    stream_id: u64,
    /// Seeded datagram loss, reordering and duplication (experiments only).
    impair: Option<crate::impair::PacketScheduler<bytes::Bytes>>,
    outgoing: Vec<bytes::Bytes>,
}

impl UdpSender {
    /// Binds an ephemeral local port of the right family and connects it to
    /// `addr`, so ICMP "port unreachable" surfaces as an error. The stream
    /// id is `stream_id`, or drawn from the operating system's random
    /// source (deliberately not seeded: it must not be guessable).
    pub async fn connect(addr: &str, stream_id: Option<u64>) -> Result<UdpSender, ChannelError> {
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
            stream_id: stream_id.unwrap_or_else(rand::random),
            impair: None,
            outgoing: Vec::new(),
        })
    }

    /// This stream's id (in every datagram's envelope).
    pub fn stream_id(&self) -> u64 {
        self.stream_id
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
                        self.buf.extend_from_slice(&self.stream_id.to_le_bytes());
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
        for i in 0..UDP_REPEAT {
            match self.send_one(frame).await {
                // A receiver that took the first copy of the End may have
                // finished and closed its port: the ICMP "unreachable" a
                // later copy draws is not a failure.
                Err(ChannelError::ConnectionRefused { .. }) if i > 0 => return Ok(()),
                r => r?,
            }
        }
        Ok(())
    }

    async fn send_one(&mut self, frame: &Frame) -> Result<(), ChannelError> {
        self.buf.clear();
        self.buf.extend_from_slice(&self.stream_id.to_le_bytes());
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
    /// Datagrams ignored because they came from another peer or carried
    /// another stream id.
    pub foreign: u64,
    /// Datagrams ignored because they were not one well-formed frame.
    pub strays: u64,
}

/// Receives one UDP stream and yields its frames in order.
#[derive(Debug)]
pub struct UdpReceiver {
    socket: UdpSocket,
    buf: Vec<u8>,
    peer: Option<SocketAddr>,
    /// The bound stream's id (with `peer`), or the only one accepted.
    stream_id: Option<u64>,
    /// Streams whose Header arrived, not yet bound (at most
    /// [`UDP_MAX_CANDIDATES`]).
    candidates: VecDeque<(SocketAddr, u64, crate::frame::Header)>,
    /// Why the last datagram was ignored (for the error when no stream
    /// ever arrives).
    last_ignored: Option<String>,
    /// A datagram under the one accepted stream id that was no valid
    /// frame, before any stream was bound: from its sender, and why.
    own_malformed: Option<(SocketAddr, String)>,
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

/// A datagram's stream id and its one frame; `Err` says why it is not.
fn parse_datagram(b: &[u8]) -> Result<(u64, Frame), String> {
    if b.len() < UDP_ENVELOPE {
        return Err("shorter than the session envelope".into());
    }
    let id = u64::from_le_bytes(b[..UDP_ENVELOPE].try_into().expect("8 bytes"));
    let mut bytes = BytesMut::from(&b[UDP_ENVELOPE..]);
    match Frame::decode(&mut bytes) {
        Ok(Some(f)) if bytes.is_empty() => Ok((id, f)),
        Ok(Some(_)) => Err(format!("{} stray bytes after the frame", bytes.len())),
        Ok(None) => Err("only part of a frame".into()),
        Err(e) => Err(e.to_string()),
    }
}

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
                stream_id: opts.udp_stream_id,
                candidates: VecDeque::new(),
                last_ignored: None,
                own_malformed: None,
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
                .is_some_and(|m| m >= self.next_seq.saturating_add(UDP_GAP_DEPTH));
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
                    let after = wait.unwrap_or_default();
                    if let Some((from, why)) = self.own_malformed.take() {
                        return Err(ChannelError::BadDatagram {
                            from,
                            why: format!(
                                "{why} (under this stream's id, and no valid stream followed within {after:?})"
                            ),
                        });
                    }
                    return Err(match self.last_ignored.take() {
                        Some(last) => ChannelError::NoUdpStream {
                            after,
                            ignored: self.stats.strays + self.stats.foreign,
                            last,
                        },
                        None => ChannelError::Timeout {
                            during: "waiting for a UDP sender",
                            after,
                        },
                    });
                }
                None => self.on_idle()?,
                Some(Err(e)) => return Err(e.into()),
                Some(Ok((n, from))) => self.on_datagram(n, from)?,
            }
        }
    }

    fn on_datagram(&mut self, n: usize, from: SocketAddr) -> Result<(), ChannelError> {
        // The envelope and exactly one well-formed frame, or a stray.
        let (id, frame) = match parse_datagram(&self.buf[..n]) {
            Ok(p) => p,
            Err(why) => {
                // Under the id this receiver insists on (derived from the
                // key, or given): its own sender's, malformed, e.g. another
                // wire version. Kept, to fail the stream as integrity if
                // nothing valid follows.
                if self.peer.is_none()
                    && n >= UDP_ENVELOPE
                    && self
                        .stream_id
                        .is_some_and(|want| want.to_le_bytes()[..] == self.buf[..UDP_ENVELOPE])
                {
                    self.own_malformed = Some((from, why.clone()));
                }
                self.stats.strays += 1;
                self.last_ignored =
                    Some(format!("it was not a frame ({n} bytes from {from}: {why})"));
                return Ok(());
            }
        };
        if self.stream_id.is_some_and(|want| want != id) || self.peer.is_some_and(|p| p != from) {
            self.stats.foreign += 1;
            self.last_ignored = Some(format!(
                "it belonged to another stream (id {id:016x} from {from})"
            ));
            return Ok(());
        }
        if self.peer.is_none() && !self.bind_stream(from, id, &frame) {
            return Ok(());
        }
        match frame {
            Frame::Header(_) => {}
            Frame::End(e) => {
                if self.end.is_none() {
                    self.end = Some(e);
                }
            }
            Frame::Data(d) => self.on_data(d),
        }
        Ok(())
    }

    /// Before the receiver is bound: a Header makes (`from`, `id`) a
    /// candidate; Data or End from a candidate binds to it (its Header is
    /// delivered first). Returns whether the frame belongs to the bound
    /// stream.
    fn bind_stream(&mut self, from: SocketAddr, id: u64, frame: &Frame) -> bool {
        let known = self
            .candidates
            .iter()
            .position(|(a, i, _)| *a == from && *i == id);
        match (frame, known) {
            (Frame::Header(h), None) => {
                if self.candidates.len() == UDP_MAX_CANDIDATES {
                    self.candidates.pop_front();
                }
                self.candidates.push_back((from, id, h.clone()));
                self.last_ignored = Some(format!(
                    "stream {id:016x} from {from} sent a header but no data after it"
                ));
                false
            }
            (Frame::Header(_), Some(_)) => false,
            (_, Some(k)) => {
                let (_, _, h) = self.candidates.remove(k).expect("index from position");
                self.stats.foreign += self.candidates.len() as u64;
                self.candidates.clear();
                self.peer = Some(from);
                self.stream_id = Some(id);
                self.header_seen = true;
                self.ready.push_back(Frame::Header(h));
                true
            }
            // Data before any Header of its stream: nothing to bind to.
            (_, None) => {
                self.stats.foreign += 1;
                self.last_ignored = Some(format!(
                    "stream {id:016x} from {from} sent data before any header"
                ));
                false
            }
        }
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
        self.next_seq = d.seq.saturating_add(1);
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
        // A frame carries at least one sample: no more frames were lost
        // than samples (a sequence number or an End's frame count that
        // jumps far ahead, as a hostile peer may send, counts no further).
        let samples = resume_sample.saturating_sub(self.next_sample);
        self.stats.lost_frames += (frames.end - frames.start).min(samples);
        self.stats.lost_samples += samples;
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

/// The UDP stream id both ends use by default: the first 8 bytes of
/// SHA-256 over a fixed label and the key's parameters (their bits, in
/// order). A stranger who does not know the key cannot send under it, so
/// without `--stream-id` a receiver binds only to a sender with its key,
/// not to the first header that arrives. It is a fingerprint of the key:
/// an observer of the traffic can tell transmissions under one key apart
/// from others (and could replay them, as any observer can).
pub fn key_stream_id(p: &chaomask_core::Params) -> u64 {
    use sha2::Digest;
    let mut h = sha2::Sha256::new();
    h.update(b"chaomask udp stream id v1");
    for v in [p.a_neg, p.u_neg, p.a_pos, p.u_pos, p.b, p.c] {
        h.update(v.to_bits().to_le_bytes());
    }
    let d = h.finalize();
    let mut b = [0u8; 8];
    b.copy_from_slice(&d[..8]);
    u64::from_le_bytes(b)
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
