//! Sound-card transport (feature `audio`): the stream as two analog
//! channels of a cpal device, left = sync, right = masked, interleaved f32.
//!
//! All the signal work (preamble, in-band header, scale, gain and DC
//! recovery) is in [`crate::analog`], which needs no device. This module
//! only moves samples: a bounded tokio channel of interleaved buffers feeds
//! the output callback (so `send` waits at real time, like a socket), and
//! the input callback hands each captured buffer to the receiver.
//!
//! Buffers are `BufferSize::Fixed(1024)` frames: the ALSA default period
//! (512) underran about one run in 15 through PulseAudio, and the
//! PulseAudio host's default asks for 2 s callbacks. The rate is
//! [`AUDIO_DEFAULT_RATE`] when the device has it (see
//! [`negotiate_rate`]); the transmitter runs its simulation at that rate,
//! so the chaos itself is never resampled, only the message.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use cpal::traits::{DeviceTrait, HostTrait, StreamTrait};
use cpal::{BufferSize, SampleFormat, StreamConfig};

use crate::analog::{AnalogDecoder, AnalogEncoder, LevelMeter};
use crate::error::ChannelError;
use crate::frame::{Frame, WireFormat};
use crate::transport::{AUDIO_DEFAULT_RATE, AudioDeviceInfo, AudioOptions, MeterFn, RecvOptions};

/// How long after starting a stream to check it did not fail at once.
const START_CHECK: Duration = Duration::from_millis(150);
/// Attempts to start a stream.
const START_ATTEMPTS: u32 = 12;
/// The wait before attempt `n + 1` is `n` times this (6.6 s in all).
const START_BACKOFF: Duration = Duration::from_millis(100);
/// Device buffers' worth of samples in the ring between `send` and the
/// output callback (about 0.3 s).
const OUT_QUEUE: usize = 16;
/// Device buffers' worth of samples in the ring between the input
/// callback and `recv` (about 20 s).
const IN_QUEUE: usize = 1024;
/// How often the async side looks at a ring that was full (send) or
/// empty (recv). The callbacks never wait, lock or allocate: they copy
/// into or out of a preallocated lock-free ring (rtrb), and the level
/// meter runs on the async side.
const RING_POLL: Duration = Duration::from_millis(5);
/// Samples `recv` takes out of the capture ring at a time.
const RECV_SCRATCH: usize = 16_384;

/// A level meter on the async side (off the audio callback).
type Meter = Box<dyn FnMut(&[f32]) + Send>;

fn audio_err(what: impl std::fmt::Display) -> ChannelError {
    ChannelError::Audio {
        what: what.to_string(),
    }
}

fn describe(d: &cpal::Device) -> (String, String) {
    let id = d.id().map(|i| i.to_string()).unwrap_or_else(|_| "?".into());
    let name = d
        .description()
        .map(|x| x.name().to_string())
        .unwrap_or_else(|_| id.clone());
    (id, name)
}

fn fmt_config(c: &cpal::SupportedStreamConfig) -> String {
    format!(
        "{} ch {} Hz {:?}",
        c.channels(),
        c.sample_rate(),
        c.sample_format()
    )
}

/// Every device of every available cpal host.
pub fn list_devices() -> Result<Vec<AudioDeviceInfo>, ChannelError> {
    let mut out = Vec::new();
    for host_id in cpal::available_hosts() {
        let host = cpal::host_from_id(host_id).map_err(audio_err)?;
        let def_in = host.default_input_device().map(|d| describe(&d).0);
        let def_out = host.default_output_device().map(|d| describe(&d).0);
        for d in host.devices().map_err(audio_err)? {
            let (id, name) = describe(&d);
            out.push(AudioDeviceInfo {
                input: d.default_input_config().ok().map(|c| fmt_config(&c)),
                output: d.default_output_config().ok().map(|c| fmt_config(&c)),
                default_input: def_in.as_deref() == Some(id.as_str()),
                default_output: def_out.as_deref() == Some(id.as_str()),
                id,
                name,
            });
        }
    }
    Ok(out)
}

/// The default device, or the one whose id is `name` (`alsa:pulse`), or
/// whose id or name contains it.
fn find_device(name: Option<&str>, output: bool) -> Result<cpal::Device, ChannelError> {
    let dir = if output { "output" } else { "input" };
    let host = cpal::default_host();
    let Some(want) = name else {
        let d = if output {
            host.default_output_device()
        } else {
            host.default_input_device()
        };
        return d.ok_or_else(|| {
            audio_err(format!(
                "no default {dir} device (see --list-devices; with PulseAudio, is PULSE_SERVER set?)"
            ))
        });
    };
    if let Ok(id) = want.parse::<cpal::DeviceId>()
        && let Some(d) = host.device_by_id(&id)
    {
        return Ok(d);
    }
    let low = want.to_lowercase();
    let mut found = Vec::new();
    for d in host.devices().map_err(audio_err)? {
        let (id, n) = describe(&d);
        let usable = if output {
            d.supports_output()
        } else {
            d.supports_input()
        };
        if usable
            && (id == want || id.to_lowercase().contains(&low) || n.to_lowercase().contains(&low))
        {
            found.push((id, d));
        }
    }
    match found.len() {
        1 => Ok(found.pop().expect("one").1),
        0 => Err(audio_err(format!(
            "no {dir} device matches {want:?} (see --list-devices)"
        ))),
        _ => {
            if let Some(i) = found.iter().position(|(id, _)| id.ends_with(want)) {
                return Ok(found.swap_remove(i).1);
            }
            Err(audio_err(format!(
                "{want:?} matches several {dir} devices: {}; give the full id",
                found
                    .iter()
                    .map(|(id, _)| id.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            )))
        }
    }
}

/// A stereo f32 config at `want` (or the default rate) the device supports.
fn pick_config(
    d: &cpal::Device,
    output: bool,
    want: Option<u32>,
    buffer_frames: u32,
) -> Result<StreamConfig, ChannelError> {
    let ranges: Vec<cpal::SupportedStreamConfigRange> = if output {
        d.supported_output_configs().map_err(audio_err)?.collect()
    } else {
        d.supported_input_configs().map_err(audio_err)?.collect()
    };
    let stereo_f32 = |r: &&cpal::SupportedStreamConfigRange| {
        r.channels() == 2 && r.sample_format() == SampleFormat::F32
    };
    let has = |rate: u32| {
        ranges
            .iter()
            .filter(stereo_f32)
            .any(|r| r.contains_rate(rate))
    };
    let rate = match want {
        Some(r) if has(r) => r,
        None if has(AUDIO_DEFAULT_RATE) => AUDIO_DEFAULT_RATE,
        None => {
            let def = if output {
                d.default_output_config()
            } else {
                d.default_input_config()
            }
            .map_err(audio_err)?;
            if has(def.sample_rate()) {
                def.sample_rate()
            } else {
                0
            }
        }
        Some(_) => 0,
    };
    if rate == 0 {
        let offers: Vec<String> = ranges
            .iter()
            .map(|r| {
                format!(
                    "{} ch {:?} {}-{} Hz",
                    r.channels(),
                    r.sample_format(),
                    r.min_sample_rate(),
                    r.max_sample_rate()
                )
            })
            .collect();
        return Err(audio_err(format!(
            "{} cannot {} 2-channel f32{} (it offers: {}); try audio:pulse or audio:default",
            describe(d).0,
            if output { "play" } else { "capture" },
            want.map(|r| format!(" at {r} Hz")).unwrap_or_default(),
            offers.join("; ")
        )));
    }
    Ok(StreamConfig {
        channels: 2,
        sample_rate: rate,
        buffer_size: BufferSize::Fixed(buffer_frames),
    })
}

/// The rate a device would run at for `want` (see [`AudioOptions::rate`]).
pub fn negotiate_rate(
    device: Option<&str>,
    output: bool,
    want: Option<u32>,
) -> Result<u32, ChannelError> {
    let d = find_device(device, output)?;
    Ok(pick_config(&d, output, want, crate::transport::AUDIO_BUFFER_FRAMES)?.sample_rate)
}

#[derive(Default)]
struct Shared {
    error: Mutex<Option<String>>,
    /// The stream carries the transmission: from the sender's first real
    /// buffer, or once the receiver has found the preamble. Before that an
    /// xrun loses nothing (ALSA's pulse plugin reports one now and then at
    /// start-up) and is ignored; afterwards it would shift the samples.
    live: AtomicBool,
    xruns_ignored: AtomicU64,
    drained: AtomicBool,
    tail_queued: AtomicBool,
    underruns: AtomicU64,
    overruns: AtomicU64,
}

impl Shared {
    fn set_error(&self, e: cpal::Error) {
        if e.kind() == cpal::ErrorKind::Xrun && !self.live.load(Ordering::Acquire) {
            self.xruns_ignored.fetch_add(1, Ordering::Relaxed);
            return;
        }
        let mut g = self.error.lock().unwrap_or_else(|p| p.into_inner());
        if g.is_none() {
            *g = Some(e.to_string());
        }
    }
    fn error(&self) -> Option<ChannelError> {
        let g = self.error.lock().unwrap_or_else(|p| p.into_inner());
        g.as_ref().map(|e| audio_err(format!("stream failed: {e}")))
    }
}

/// A started stream, its queue end and its shared state.
type Started<Q> = (cpal::Stream, Q, Arc<Shared>);

/// Starts a stream with `start`, and starts it again (up to
/// [`START_ATTEMPTS`] times, waiting [`START_BACKOFF`] times the attempt
/// number in between) if it reports an error within [`START_CHECK`].
///
/// Through ALSA's pulse plugin a fresh stream fails with EIO
/// (`snd_pcm_avail_delay`) within a few milliseconds of starting, before
/// anything was played or captured: 42 of 400 starts on the CI loopback
/// (PulseAudio 16, 200 transmissions). The failures come in runs (four in
/// a row when retried 150 ms apart, which failed a CI run; at most five
/// with this backoff), so the retries back off.
fn start_checked<Q>(
    mut start: impl FnMut() -> Result<Started<Q>, ChannelError>,
) -> Result<Started<Q>, ChannelError> {
    let mut attempt = 0;
    loop {
        attempt += 1;
        let (stream, q, shared) = start()?;
        std::thread::sleep(START_CHECK);
        match shared.error() {
            None => return Ok((stream, q, shared)),
            Some(ChannelError::Audio { what }) if attempt >= START_ATTEMPTS => {
                return Err(audio_err(format!(
                    "{what} (each of {attempt} starts, over {:.1} s)",
                    (START_CHECK * attempt + START_BACKOFF * (attempt * (attempt - 1) / 2))
                        .as_secs_f64()
                )));
            }
            Some(e) if attempt >= START_ATTEMPTS => return Err(e),
            Some(_) => {
                drop(stream);
                std::thread::sleep(START_BACKOFF * attempt);
            }
        }
    }
}

fn metered(meter: Option<MeterFn>, fs: u32) -> Meter {
    let mut lm = LevelMeter::new(fs);
    Box::new(move |data: &[f32]| {
        if let Some(m) = &meter {
            lm.push(data, |l| m(&l));
        }
    })
}

/// Plays one stream out of a sound card.
pub struct AudioSender {
    stream: cpal::Stream,
    tx: Option<rtrb::Producer<f32>>,
    shared: Arc<Shared>,
    meter: Meter,
    encoder: AnalogEncoder,
    scale: Option<crate::analog::AnalogScale>,
    name: String,
    rate: u32,
    chunk: usize,
    buf: Vec<f32>,
    queued_frames: u64,
    started: Option<Instant>,
    got_header: bool,
}

impl std::fmt::Debug for AudioSender {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("AudioSender")
            .field("device", &self.name)
            .field("rate", &self.rate)
            .finish()
    }
}

impl AudioSender {
    /// Opens the output device and starts its stream (playing silence).
    pub fn open(device: Option<&str>, opts: &AudioOptions) -> Result<AudioSender, ChannelError> {
        let scale = opts.scale.ok_or_else(|| {
            audio_err("the audio sender needs the signal scale (AudioOptions::scale)")
        })?;
        let d = find_device(device, true)?;
        let name = describe(&d).0;
        let config = pick_config(&d, true, opts.rate, opts.buffer_frames)?;
        let rate = config.sample_rate;
        let (stream, tx, shared) = start_checked(|| Self::start(&d, &name, config, opts))?;
        Ok(AudioSender {
            stream,
            tx: Some(tx),
            shared,
            meter: metered(opts.meter.clone(), rate),
            encoder: AnalogEncoder::new(rate),
            scale: Some(scale),
            name,
            rate,
            chunk: 2 * opts.buffer_frames as usize,
            buf: Vec::new(),
            queued_frames: 0,
            started: None,
            got_header: false,
        })
    }

    #[allow(clippy::type_complexity)]
    fn start(
        d: &cpal::Device,
        name: &str,
        config: StreamConfig,
        opts: &AudioOptions,
    ) -> Result<Started<rtrb::Producer<f32>>, ChannelError> {
        let (tx, mut rx) =
            rtrb::RingBuffer::<f32>::new(OUT_QUEUE * 2 * (opts.buffer_frames as usize).max(256));
        let shared = Arc::new(Shared::default());
        let (sh, sh_err) = (shared.clone(), shared.clone());
        let mut started = false;
        let stream = d
            .build_output_stream(
                config,
                move |data: &mut [f32], _: &cpal::OutputCallbackInfo| {
                    let (played, rest) = rx.pop_partial_slice(data);
                    if !played.is_empty() && !started {
                        started = true;
                        sh.live.store(true, Ordering::Release);
                    }
                    if !rest.is_empty() {
                        if rx.is_abandoned() {
                            sh.drained.store(true, Ordering::Release);
                        } else if started && !sh.tail_queued.load(Ordering::Relaxed) {
                            sh.underruns.fetch_add(1, Ordering::Relaxed);
                        }
                        rest.fill(0.0);
                    }
                },
                move |e| sh_err.set_error(e),
                None,
            )
            .map_err(|e| audio_err(format!("opening {name} for playback: {e}")))?;
        stream
            .play()
            .map_err(|e| audio_err(format!("starting playback on {name}: {e}")))?;
        Ok((stream, tx, shared))
    }

    /// The output device in use.
    pub fn device_name(&self) -> &str {
        &self.name
    }

    /// The device rate; the stream's Header must carry it.
    pub fn sample_rate(&self) -> u32 {
        self.rate
    }

    /// Payload samples clamped into [-1, 1] so far, and the payload peak.
    pub fn clipping(&self) -> (u64, f64) {
        (self.encoder.clipped, self.encoder.peak)
    }

    /// Header: preamble and in-band header; Data: scaled samples; End: the
    /// trailing silence. Waits while the device's queue is full.
    pub async fn send(&mut self, frame: &Frame) -> Result<(), ChannelError> {
        frame.validate()?;
        self.buf.clear();
        match frame {
            Frame::Header(h) => {
                if self.got_header {
                    return Err(ChannelError::OutOfOrder {
                        what: "a second Header frame on the audio output".into(),
                    });
                }
                if h.wire == WireFormat::F64 {
                    return Err(ChannelError::Unsupported {
                        transport: "a sound card",
                        what: "the F64 wire format (the card carries f32)".into(),
                    });
                }
                let scale = self.scale.expect("set at open");
                self.encoder.prelude(h, &scale, &mut self.buf)?;
                self.got_header = true;
                self.started = Some(Instant::now());
            }
            Frame::Data(d) => {
                if !self.got_header {
                    return Err(ChannelError::OutOfOrder {
                        what: "a Data frame before the Header frame".into(),
                    });
                }
                self.encoder.payload(&d.pairs, &mut self.buf)?;
            }
            Frame::End(_) => {
                self.encoder.tail(&mut self.buf);
            }
        }
        let is_end = matches!(frame, Frame::End(_));
        self.push_buf().await?;
        if is_end {
            self.shared.tail_queued.store(true, Ordering::Relaxed);
        }
        Ok(())
    }

    async fn push_buf(&mut self) -> Result<(), ChannelError> {
        let tx = self.tx.as_mut().ok_or_else(|| ChannelError::OutOfOrder {
            what: "send after finish".into(),
        })?;
        let mut left: &[f32] = &self.buf;
        while !left.is_empty() {
            if let Some(e) = self.shared.error() {
                return Err(e);
            }
            let (queued, _) = tx.push_partial_slice(&left[..left.len().min(self.chunk)]);
            if queued.is_empty() {
                if tx.is_abandoned() {
                    return Err(audio_err("the output stream stopped"));
                }
                // The ring is full: the device plays it down.
                tokio::time::sleep(RING_POLL).await;
                continue;
            }
            (self.meter)(queued);
            left = &left[queued.len()..];
        }
        self.queued_frames += (self.buf.len() / 2) as u64;
        Ok(())
    }

    /// Waits until everything queued has been played, then stops.
    pub async fn finish(mut self) -> Result<(), ChannelError> {
        if !self.shared.tail_queued.load(Ordering::Relaxed) {
            self.buf.clear();
            self.encoder.tail(&mut self.buf);
            self.push_buf().await?;
            self.shared.tail_queued.store(true, Ordering::Relaxed);
        }
        self.tx = None;
        let secs = self.queued_frames as f64 / self.rate as f64;
        let played = self
            .started
            .map(|t| t.elapsed().as_secs_f64())
            .unwrap_or(0.0);
        let limit = Duration::from_secs_f64((secs - played).max(0.0) + 5.0);
        let t0 = Instant::now();
        while !self.shared.drained.load(Ordering::Acquire) {
            if let Some(e) = self.shared.error() {
                return Err(e);
            }
            if t0.elapsed() > limit {
                return Err(ChannelError::Timeout {
                    during: "waiting for the sound card to play the stream",
                    after: limit,
                });
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        // The device still holds its last buffer or two.
        tokio::time::sleep(Duration::from_millis(100)).await;
        drop(self.stream);
        let u = self.shared.underruns.load(Ordering::Relaxed);
        if u > 0 {
            return Err(audio_err(format!(
                "the output ran dry {u} times mid-stream (the receiver saw gaps): the machine was too busy to keep up"
            )));
        }
        Ok(())
    }
}

/// Captures one stream from a sound card.
pub struct AudioReceiver {
    _stream: cpal::Stream,
    rx: rtrb::Consumer<f32>,
    shared: Arc<Shared>,
    meter: Meter,
    scratch: Vec<f32>,
    last_data: Instant,
    decoder: AnalogDecoder,
    name: String,
    rate: u32,
    accept_timeout: Option<Duration>,
    read_timeout: Option<Duration>,
    opened: Instant,
}

impl std::fmt::Debug for AudioReceiver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("AudioReceiver")
            .field("device", &self.name)
            .field("rate", &self.rate)
            .finish()
    }
}

impl AudioReceiver {
    /// Opens the input device and starts capturing.
    pub fn open(
        device: Option<&str>,
        recv: &RecvOptions,
        opts: &AudioOptions,
    ) -> Result<AudioReceiver, ChannelError> {
        let d = find_device(device, false)?;
        let name = describe(&d).0;
        let config = pick_config(&d, false, opts.rate, opts.buffer_frames)?;
        let rate = config.sample_rate;
        let (stream, rx, shared) = start_checked(|| Self::start(&d, &name, config, opts))?;
        Ok(AudioReceiver {
            _stream: stream,
            rx,
            shared,
            meter: metered(opts.meter.clone(), rate),
            scratch: vec![0.0; RECV_SCRATCH],
            last_data: Instant::now(),
            decoder: AnalogDecoder::new(rate),
            name,
            rate,
            accept_timeout: recv.accept_timeout,
            read_timeout: recv.read_timeout,
            opened: Instant::now(),
        })
    }

    #[allow(clippy::type_complexity)]
    fn start(
        d: &cpal::Device,
        name: &str,
        config: StreamConfig,
        opts: &AudioOptions,
    ) -> Result<Started<rtrb::Consumer<f32>>, ChannelError> {
        let (mut tx, rx) =
            rtrb::RingBuffer::<f32>::new(IN_QUEUE * 2 * (opts.buffer_frames as usize).max(256));
        let shared = Arc::new(Shared::default());
        let (sh, sh_err) = (shared.clone(), shared.clone());
        let stream = d
            .build_input_stream(
                config,
                move |data: &[f32], _: &cpal::InputCallbackInfo| {
                    if tx.push_entire_slice(data).is_err() {
                        sh.overruns.fetch_add(1, Ordering::Relaxed);
                    }
                },
                move |e| sh_err.set_error(e),
                None,
            )
            .map_err(|e| audio_err(format!("opening {name} for capture: {e}")))?;
        stream
            .play()
            .map_err(|e| audio_err(format!("starting capture on {name}: {e}")))?;
        Ok((stream, rx, shared))
    }

    /// The capture device in use.
    pub fn device_name(&self) -> &str {
        &self.name
    }

    /// The capture rate.
    pub fn sample_rate(&self) -> u32 {
        self.rate
    }

    /// The decoder (gain/DC fits, header), for reports.
    pub fn decoder(&self) -> &AnalogDecoder {
        &self.decoder
    }

    /// Header, Data frames, a synthesised End; `Ok(None)` afterwards.
    pub async fn recv(&mut self) -> Result<Option<Frame>, ChannelError> {
        loop {
            if let Some(f) = self.decoder.next_frame() {
                return Ok(Some(f));
            }
            if self.decoder.is_done() {
                return Ok(None);
            }
            if let Some(e) = self.shared.error() {
                return Err(e);
            }
            let o = self.shared.overruns.load(Ordering::Relaxed);
            if o > 0 {
                return Err(audio_err(format!(
                    "capture overran {o} times (samples were dropped): the receiver could not keep up"
                )));
            }
            let wait = if self.decoder.found() {
                self.read_timeout.unwrap_or(Duration::from_secs(3600))
            } else {
                let waited = self.opened.elapsed();
                if let Some(limit) = self.accept_timeout
                    && waited >= limit
                {
                    return Err(self.decoder.not_found(waited));
                }
                Duration::from_millis(200)
            };
            let ready = self.rx.slots().min(self.scratch.len());
            if ready > 0 {
                let (got, _) = self.rx.pop_partial_slice(&mut self.scratch[..ready]);
                let n = got.len();
                (self.meter)(&self.scratch[..n]);
                self.decoder.push(&self.scratch[..n])?;
                self.last_data = Instant::now();
                if self.decoder.found() {
                    self.shared.live.store(true, Ordering::Release);
                }
                continue;
            }
            if self.rx.is_abandoned() {
                return Err(audio_err("the capture stream stopped"));
            }
            if self.decoder.found() && self.last_data.elapsed() >= wait {
                return Err(ChannelError::Timeout {
                    during: "capturing audio (the device delivered nothing)",
                    after: wait,
                });
            }
            tokio::time::sleep(RING_POLL).await;
        }
    }
}
