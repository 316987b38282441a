//! One sending and one receiving interface over every transport.
//!
//! [`FrameSender`] and [`FrameReceiver`] are enums over the TCP, UDP and
//! WAV-file implementations, and the sound card (`audio`, with the `audio`
//! feature), opened from an [`Endpoint`]. Each implementation is also
//! usable on its own (`tcp`, `udp`, `file`, `audio`).
//!
//! Shutdown comes from outside: every wait is bounded by an option in
//! [`RecvOptions`], and dropping a pending `recv` future (e.g. in
//! `tokio::select!` against a shutdown signal) is always safe.

#[cfg(feature = "audio")]
pub mod audio;
pub mod checksum;
pub mod file;
pub mod tcp;
pub mod udp;

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use crate::analog::{AnalogScale, Levels};

use crate::endpoint::Endpoint;
use crate::error::ChannelError;
use crate::frame::Frame;

pub use checksum::FileIntegrity;
pub use file::{FileReceiver, FileSender, FileStream};
pub use tcp::{TcpReceiver, TcpSender};
pub use udp::{UdpReceiver, UdpSender, UdpStats, key_stream_id};

/// How to open a sender.
#[derive(Debug, Clone)]
pub struct SendOptions {
    /// Replace an existing output file (file transport).
    pub force: bool,
    /// Give up connecting after this long (TCP).
    pub connect_timeout: Duration,
    /// UDP: the stream id to send under (default: drawn at random).
    pub udp_stream_id: Option<u64>,
}

impl Default for SendOptions {
    fn default() -> Self {
        SendOptions {
            force: false,
            connect_timeout: Duration::from_secs(5),
            udp_stream_id: None,
        }
    }
}

/// Called with the levels of every 0.1 s block played or captured.
pub type MeterFn = Arc<dyn Fn(&Levels) + Send + Sync>;

/// Frames per device buffer: `BufferSize::Fixed(1024)` (the ALSA default
/// period of 512 underran about one run in 15 through PulseAudio).
pub const AUDIO_BUFFER_FRAMES: u32 = 1024;
/// The rate asked of a device when none is given.
pub const AUDIO_DEFAULT_RATE: u32 = 48_000;

/// How to open the sound card.
#[derive(Clone)]
pub struct AudioOptions {
    /// Device rate; `None`: [`AUDIO_DEFAULT_RATE`] if the device supports
    /// it, else the device's default.
    pub rate: Option<u32>,
    /// Frames per device buffer.
    pub buffer_frames: u32,
    /// Sender: how the two signals map into `[-1, 1]` (required to send).
    pub scale: Option<AnalogScale>,
    /// Level meter callback.
    pub meter: Option<MeterFn>,
}

impl Default for AudioOptions {
    fn default() -> Self {
        AudioOptions {
            rate: None,
            buffer_frames: AUDIO_BUFFER_FRAMES,
            scale: None,
            meter: None,
        }
    }
}

impl std::fmt::Debug for AudioOptions {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("AudioOptions")
            .field("rate", &self.rate)
            .field("buffer_frames", &self.buffer_frames)
            .field("scale", &self.scale)
            .field("meter", &self.meter.is_some())
            .finish()
    }
}

/// One sound-card device as cpal sees it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AudioDeviceInfo {
    /// Pass this as `audio:ID`.
    pub id: String,
    /// The device's name, as its host reports it.
    pub name: String,
    /// Default input config, e.g. `2 ch 48000 Hz F32`, if it can capture.
    pub input: Option<String>,
    /// Default output config, if it can play.
    pub output: Option<String>,
    /// It is its host's default input device.
    pub default_input: bool,
    /// It is its host's default output device.
    pub default_output: bool,
}

/// Every device of every available cpal host.
pub fn list_audio_devices() -> Result<Vec<AudioDeviceInfo>, ChannelError> {
    #[cfg(feature = "audio")]
    {
        audio::list_devices()
    }
    #[cfg(not(feature = "audio"))]
    {
        Err(ChannelError::AudioUnavailable)
    }
}

/// `--list-devices` as text: one `audio:ID` line per device (the id to
/// pass), its name when it differs, and its default input/output configs.
pub fn format_audio_devices(devs: &[AudioDeviceInfo]) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    if devs.is_empty() {
        s.push_str("no audio devices\n");
    }
    for d in devs {
        let mark = match (d.default_input, d.default_output) {
            (true, true) => " (default input and output)",
            (true, false) => " (default input)",
            (false, true) => " (default output)",
            _ => "",
        };
        let _ = writeln!(s, "audio:{}{mark}", d.id);
        if d.name != d.id {
            let _ = writeln!(s, "    {}", d.name);
        }
        if let Some(c) = &d.input {
            let _ = writeln!(s, "    input:  {c}");
        }
        if let Some(c) = &d.output {
            let _ = writeln!(s, "    output: {c}");
        }
    }
    s
}

/// A level meter on stderr, labelled `label`: a live line on a terminal,
/// one line a second (every tenth 0.1 s block) otherwise.
pub fn stderr_meter(label: &'static str) -> MeterFn {
    use std::io::{IsTerminal, Write};
    let tty = std::io::stderr().is_terminal();
    let n = std::sync::atomic::AtomicU64::new(0);
    Arc::new(move |l: &Levels| {
        let i = n.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let mut e = std::io::stderr().lock();
        if tty {
            let _ = write!(e, "\r  {label} {}", l.meter_line());
            let _ = e.flush();
        } else if i.is_multiple_of(10) {
            let _ = writeln!(e, "  {label} {}", l.meter_line());
        }
    })
}

/// The rate a device would run at for `want` (see [`AudioOptions::rate`]),
/// without opening a stream. `output`: playback, else capture.
pub fn negotiate_audio_rate(
    device: Option<&str>,
    output: bool,
    want: Option<u32>,
) -> Result<u32, ChannelError> {
    #[cfg(feature = "audio")]
    {
        audio::negotiate_rate(device, output, want)
    }
    #[cfg(not(feature = "audio"))]
    {
        let _ = (device, output, want);
        Err(ChannelError::AudioUnavailable)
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
    /// UDP: accept only this stream id (the transmitter prints its own);
    /// `None` binds to the first stream that sends a header and then data.
    pub udp_stream_id: Option<u64>,
}

impl Default for RecvOptions {
    fn default() -> Self {
        RecvOptions {
            accept_timeout: None,
            read_timeout: Some(Duration::from_secs(10)),
            udp_idle_timeout: Duration::from_secs(2),
            udp_reorder_window: 256,
            udp_stream_id: None,
        }
    }
}

/// The sending side of any transport.
#[derive(Debug)]
pub enum FrameSender {
    /// A TCP connection (`tcp://`).
    Tcp(TcpSender),
    /// UDP datagrams (`udp://`).
    Udp(UdpSender),
    /// A transmission WAV file (`file:`).
    File(FileSender),
    /// A sound card's output (`audio`).
    #[cfg(feature = "audio")]
    Audio(audio::AudioSender),
}

impl FrameSender {
    /// Connects (TCP), targets (UDP) or creates (file) `endpoint`.
    pub async fn open(endpoint: &Endpoint, opts: &SendOptions) -> Result<Self, ChannelError> {
        Self::open_with(endpoint, opts, &AudioOptions::default()).await
    }

    /// [`FrameSender::open`], with the sound card's options (an audio
    /// sender needs [`AudioOptions::scale`]).
    pub async fn open_with(
        endpoint: &Endpoint,
        opts: &SendOptions,
        audio: &AudioOptions,
    ) -> Result<Self, ChannelError> {
        #[cfg(not(feature = "audio"))]
        let _ = audio;
        Ok(match endpoint {
            Endpoint::Tcp { addr } => {
                FrameSender::Tcp(TcpSender::connect(addr, opts.connect_timeout).await?)
            }
            Endpoint::Udp { addr } => {
                FrameSender::Udp(UdpSender::connect(addr, opts.udp_stream_id).await?)
            }
            Endpoint::File { path } => FrameSender::File(FileSender::create(path, opts.force)?),
            #[cfg(feature = "audio")]
            Endpoint::Audio { device } => {
                FrameSender::Audio(audio::AudioSender::open(device.as_deref(), audio)?)
            }
            #[cfg(not(feature = "audio"))]
            Endpoint::Audio { .. } => return Err(ChannelError::AudioUnavailable),
        })
    }

    /// Sends one frame. Frames are validated first (see [`Frame::validate`]).
    /// The UDP stream id this sender uses (UDP only).
    pub fn udp_stream_id(&self) -> Option<u64> {
        match self {
            FrameSender::Udp(u) => Some(u.stream_id()),
            _ => None,
        }
    }

    /// Sends one frame.
    pub async fn send(&mut self, frame: &Frame) -> Result<(), ChannelError> {
        match self {
            FrameSender::Tcp(s) => s.send(frame).await,
            FrameSender::Udp(s) => s.send(frame).await,
            FrameSender::File(s) => {
                s.send(frame)?;
                // A file never makes the sender wait: give the runtime a
                // turn, so a shutdown signal raced against the stream is
                // seen (the network senders wait on their sockets).
                tokio::task::yield_now().await;
                Ok(())
            }
            #[cfg(feature = "audio")]
            FrameSender::Audio(s) => s.send(frame).await,
        }
    }

    /// Flushes and closes; for files, renames the finished file into place.
    pub async fn finish(self) -> Result<(), ChannelError> {
        match self {
            FrameSender::Tcp(s) => s.finish().await,
            FrameSender::Udp(s) => s.finish().await,
            FrameSender::File(s) => s.finish(),
            #[cfg(feature = "audio")]
            FrameSender::Audio(s) => s.finish().await,
        }
    }
}

/// The receiving side of any transport.
#[derive(Debug)]
pub enum FrameReceiver {
    /// A TCP listener's connection (`tcp://`).
    Tcp(TcpReceiver),
    /// A bound UDP socket (`udp://`).
    Udp(Box<UdpReceiver>),
    /// The file read on a thread of its own (see [`FileStream`]).
    File(FileStream),
    /// A sound card's input (`audio`).
    #[cfg(feature = "audio")]
    Audio(Box<audio::AudioReceiver>),
}

impl FrameReceiver {
    /// Listens (TCP), binds (UDP) or opens (file) `endpoint`. Returns the
    /// bound socket address for network transports, so port 0 works.
    /// Callers should bind loopback unless remote senders are intended.
    pub async fn bind(
        endpoint: &Endpoint,
        opts: &RecvOptions,
    ) -> Result<(Self, Option<SocketAddr>), ChannelError> {
        Self::bind_with(endpoint, opts, &AudioOptions::default()).await
    }

    /// [`FrameReceiver::bind`], with the sound card's options. For audio,
    /// `accept_timeout` bounds the search for the preamble and
    /// `read_timeout` a stall of the capture stream.
    pub async fn bind_with(
        endpoint: &Endpoint,
        opts: &RecvOptions,
        audio: &AudioOptions,
    ) -> Result<(Self, Option<SocketAddr>), ChannelError> {
        #[cfg(not(feature = "audio"))]
        let _ = audio;
        Ok(match endpoint {
            Endpoint::Tcp { addr } => {
                let (r, a) = TcpReceiver::bind(addr, opts).await?;
                (FrameReceiver::Tcp(r), Some(a))
            }
            Endpoint::Udp { addr } => {
                let (r, a) = UdpReceiver::bind(addr, opts).await?;
                (FrameReceiver::Udp(Box::new(r)), Some(a))
            }
            Endpoint::File { path } => (FrameReceiver::File(FileStream::open(path).await?), None),
            #[cfg(feature = "audio")]
            Endpoint::Audio { device } => (
                FrameReceiver::Audio(Box::new(audio::AudioReceiver::open(
                    device.as_deref(),
                    opts,
                    audio,
                )?)),
                None,
            ),
            #[cfg(not(feature = "audio"))]
            Endpoint::Audio { .. } => return Err(ChannelError::AudioUnavailable),
        })
    }

    /// Next frame in order; `Ok(None)` once the stream is over.
    pub async fn recv(&mut self) -> Result<Option<Frame>, ChannelError> {
        match self {
            FrameReceiver::Tcp(r) => r.recv().await,
            FrameReceiver::Udp(r) => r.recv().await,
            FrameReceiver::File(r) => r.recv().await,
            #[cfg(feature = "audio")]
            FrameReceiver::Audio(r) => r.recv().await,
        }
    }

    /// Whether the transport delivers frames exactly in the order sent
    /// (TCP, a file): there a frame that starts after the next sample is
    /// the sender's doing, never a loss. UDP loses and reorders; the sound
    /// card's capture may drop.
    pub fn in_order(&self) -> bool {
        matches!(self, FrameReceiver::Tcp(_) | FrameReceiver::File(_))
    }

    /// For the sound card: the capture device and rate in use.
    pub fn audio_device(&self) -> Option<(String, u32)> {
        match self {
            #[cfg(feature = "audio")]
            FrameReceiver::Audio(r) => Some((r.device_name().to_string(), r.sample_rate())),
            _ => None,
        }
    }

    /// What a transmission file's checksums found, for the file transport.
    pub fn file_integrity(&self) -> Option<FileIntegrity> {
        match self {
            FrameReceiver::File(r) => Some(r.integrity()),
            _ => None,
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
