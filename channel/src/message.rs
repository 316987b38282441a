//! The message: reading the audio a transmitter hides, writing the audio a
//! receiver recovers, and changing its sample rate to the simulation's.
//!
//! - [`MessageReader`] streams a WAV file of any common PCM layout (8/16/24/32-bit
//!   integer or 32-bit float, plain or `WAVE_FORMAT_EXTENSIBLE`, 1..=32 channels)
//!   as mono `f64` in `[-1, 1]`. Every size in the header is checked against the
//!   file length before anything is allocated or read. [`read_message`] reads a
//!   whole file.
//! - [`MessageWriter`] streams mono samples to a temporary file beside the
//!   destination and renames it into place on [`MessageWriter::finish`], so an
//!   interrupted run leaves nothing behind and an existing file is only
//!   replaced when asked to.
//! - [`Resampler`] is a streaming fixed-ratio converter (rubato's FFT
//!   resampler) whose output is delay-compensated and exactly
//!   `round(n_in * to / from)` samples long; [`resample_all`] wraps it.
//!
//! File I/O is blocking std I/O in bounded chunks.
//!
//! ```
//! use chaomask_channel::message::{MessageReader, MessageWriter, resample_all};
//!
//! let dir = tempfile::tempdir().unwrap();
//! let path = dir.path().join("tone-8k-mono-s16.wav");
//! let tone: Vec<f64> = (0..800).map(|n| 0.5 * (n as f64 * 0.3).sin()).collect();
//!
//! let mut w = MessageWriter::create(&path, 8000, 16, false, false).unwrap();
//! w.write(&tone).unwrap();
//! assert_eq!(w.finish().unwrap(), 800);
//!
//! let mut r = MessageReader::open(&path).unwrap();
//! assert_eq!((r.info().sample_rate, r.info().frames), (8000, 800));
//! let mut back = Vec::new();
//! while r.read_mono(&mut back, 256).unwrap() > 0 {}
//! assert!(back.iter().zip(&tone).all(|(b, t)| (b - t).abs() <= 0.5 / 32768.0));
//!
//! // Up to a 48 kHz simulation rate: exactly six times as many samples.
//! assert_eq!(resample_all(&back, 8000, 48000).unwrap().len(), 4800);
//! ```

use std::fs::File;
use std::io::{self, BufReader, BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use rubato::audioadapter_buffers::direct::InterleavedSlice;
use rubato::{Fft, FixedSync, Indexing, Resampler as _};
use tempfile::NamedTempFile;

use crate::error::ChannelError;
use crate::riff::{self, Chunks};

/// Most frames a message may have (per channel).
pub const MAX_MESSAGE_FRAMES: u64 = 1 << 32;
/// Highest sample rate accepted for a message or by the [`Resampler`], in Hz.
pub const MAX_SAMPLE_RATE: u32 = 1_000_000;
/// Most channels a message WAV may have.
pub const MAX_CHANNELS: u16 = 32;
/// Largest term of the reduced ratio `from/to` the [`Resampler`] accepts: the
/// FFT block is a multiple of it, so e.g. 44101 -> 48000 Hz (coprime) needs
/// blocks of 44101 and 48000 frames. Above this the memory and delay grow
/// without bound for no audible gain.
pub const MAX_RESAMPLE_TERM: u32 = 1 << 17;

/// Frames decoded per underlying read, bounding the raw buffer to
/// `READ_CHUNK_FRAMES * 32 channels * 4 bytes` = 1 MiB.
const READ_CHUNK_FRAMES: usize = 8192;
/// Samples encoded per underlying write.
const WRITE_CHUNK_FRAMES: usize = 16384;
/// Input frames the [`Resampler`] hands rubato at a time (at least).
const CHUNK_FRAMES: usize = 1024;
/// Largest `fmt ` chunk accepted (WAVE_FORMAT_EXTENSIBLE is 40 bytes).
const MAX_FMT_LEN: u32 = 64;

const TAG_PCM: u16 = 1;
const TAG_FLOAT: u16 = 3;
const TAG_EXTENSIBLE: u16 = 0xFFFE;
/// The KSDATAFORMAT_SUBTYPE GUID after its leading format tag.
const SUBTYPE_TAIL: [u8; 14] = [
    0x00, 0x00, 0x00, 0x00, 0x10, 0x00, 0x80, 0x00, 0x00, 0xAA, 0x00, 0x38, 0x9B, 0x71,
];

/// Facts about a message WAV.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WavInfo {
    /// Frames per second, in 1..=[`MAX_SAMPLE_RATE`].
    pub sample_rate: u32,
    /// Channels in the file (the reader downmixes them to one).
    pub channels: u16,
    /// Bits per sample: 8, 16, 24 or 32.
    pub bits: u16,
    /// IEEE float samples (only with 32 bits) rather than integer PCM.
    pub float: bool,
    /// Frames (samples per channel) in the data chunk.
    pub frames: u64,
}

/// The sample encodings this module reads and writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Encoding {
    U8,
    I16,
    I24,
    I32,
    F32,
}

impl Encoding {
    fn from_bits(bits: u16, float: bool) -> Option<Encoding> {
        match (bits, float) {
            (8, false) => Some(Encoding::U8),
            (16, false) => Some(Encoding::I16),
            (24, false) => Some(Encoding::I24),
            (32, false) => Some(Encoding::I32),
            (32, true) => Some(Encoding::F32),
            _ => None,
        }
    }

    fn width(self) -> usize {
        match self {
            Encoding::U8 => 1,
            Encoding::I16 => 2,
            Encoding::I24 => 3,
            Encoding::I32 | Encoding::F32 => 4,
        }
    }

    /// One little-endian sample (`b.len() == width`) to `[-1, 1]`.
    #[inline]
    fn decode(self, b: &[u8]) -> f64 {
        match self {
            Encoding::U8 => (f64::from(b[0]) - 128.0) / 128.0,
            Encoding::I16 => f64::from(i16::from_le_bytes([b[0], b[1]])) / 32768.0,
            Encoding::I24 => f64::from(i32::from_le_bytes([0, b[0], b[1], b[2]]) >> 8) / 8388608.0,
            Encoding::I32 => f64::from(i32::from_le_bytes([b[0], b[1], b[2], b[3]])) / 2147483648.0,
            Encoding::F32 => {
                let v = f64::from(f32::from_le_bytes([b[0], b[1], b[2], b[3]]));
                if v.is_nan() { 0.0 } else { v.clamp(-1.0, 1.0) }
            }
        }
    }

    /// Appends one sample, clamped to `[-1, 1]` (NaN as 0) and rounded to
    /// the nearest code for integer formats.
    #[inline]
    fn encode(self, x: f64, out: &mut Vec<u8>) {
        let x = if x.is_nan() { 0.0 } else { x.clamp(-1.0, 1.0) };
        // `x * 2^(bits-1)` rounds into [-2^(bits-1), 2^(bits-1)]; only +1.0
        // lands one past the top code, hence the upper clamp.
        let q = |scale: f64| (x * scale).round().min(scale - 1.0);
        match self {
            Encoding::U8 => out.push((q(128.0) as i16 + 128) as u8),
            Encoding::I16 => out.extend_from_slice(&(q(32768.0) as i16).to_le_bytes()),
            Encoding::I24 => out.extend_from_slice(&(q(8388608.0) as i32).to_le_bytes()[..3]),
            Encoding::I32 => out.extend_from_slice(&(q(2147483648.0) as i32).to_le_bytes()),
            Encoding::F32 => out.extend_from_slice(&(x as f32).to_le_bytes()),
        }
    }
}

// ---------------------------------------------------------------- reading

/// Streaming reader of a message WAV: PCM 8/16/24/32-bit integer or 32-bit
/// float, 1..=32 channels, any rate in 1..=1_000_000 Hz; downmixes to mono
/// (mean of channels) and normalises to [-1, 1] (i16 / 32768, etc.; float
/// samples are clamped to [-1, 1], NaN read as 0).
#[derive(Debug)]
pub struct MessageReader {
    path: PathBuf,
    input: BufReader<File>,
    info: WavInfo,
    encoding: Encoding,
    frames_left: u64,
    raw: Vec<u8>,
}

impl MessageReader {
    /// Validates before allocating anything large: not a WAV / not RIFF,
    /// truncated (data chunk declares more than the file holds), empty (0
    /// frames), absurd header sizes, unsupported format (e.g. 64-bit float,
    /// A-law, 12-bit) — each a `ChannelError` naming the file and the value.
    /// Frames above [`MAX_MESSAGE_FRAMES`] (2^32) rejected.
    pub fn open(path: &Path) -> Result<MessageReader, ChannelError> {
        let file_err = |source| ChannelError::File {
            path: path.to_path_buf(),
            source,
        };
        let (mut input, file_len) = riff::open(path).map_err(file_err)?;
        let layout = match parse_until_data(&mut input, file_len) {
            Ok(Ok(layout)) => layout,
            Ok(Err(Problem::Bad(why))) => {
                return Err(ChannelError::BadMessage {
                    path: path.to_path_buf(),
                    why,
                });
            }
            Ok(Err(Problem::Truncated {
                declared,
                available,
            })) => {
                return Err(ChannelError::TruncatedWav {
                    path: path.to_path_buf(),
                    declared,
                    available,
                });
            }
            Err(e) => return Err(file_err(e)),
        };
        Ok(MessageReader {
            path: path.to_path_buf(),
            input,
            info: layout.info,
            encoding: layout.encoding,
            frames_left: layout.info.frames,
            raw: Vec::new(),
        })
    }

    /// The file's format and length.
    pub fn info(&self) -> WavInfo {
        self.info
    }

    /// Appends up to `max_frames` mono samples to `out`; returns how many (0
    /// at the end).
    pub fn read_mono(
        &mut self,
        out: &mut Vec<f64>,
        max_frames: usize,
    ) -> Result<usize, ChannelError> {
        let channels = usize::from(self.info.channels);
        let width = self.encoding.width();
        let frame_bytes = channels * width;
        let mut done = 0usize;
        while done < max_frames && self.frames_left > 0 {
            let n = (max_frames - done)
                .min(READ_CHUNK_FRAMES)
                .min(usize::try_from(self.frames_left).unwrap_or(usize::MAX));
            self.raw.resize(n * frame_bytes, 0);
            if let Err(e) = self.input.read_exact(&mut self.raw) {
                return Err(if e.kind() == io::ErrorKind::UnexpectedEof {
                    // The file shrank after `open` checked its length.
                    let declared = self.info.frames * frame_bytes as u64;
                    let read = (self.info.frames - self.frames_left) * frame_bytes as u64;
                    ChannelError::TruncatedWav {
                        path: self.path.clone(),
                        declared,
                        available: read,
                    }
                } else {
                    ChannelError::File {
                        path: self.path.clone(),
                        source: e,
                    }
                });
            }
            out.reserve(n);
            let enc = self.encoding;
            if channels == 1 {
                out.extend(self.raw.chunks_exact(width).map(|b| enc.decode(b)));
            } else {
                let k = channels as f64;
                out.extend(self.raw.chunks_exact(frame_bytes).map(|frame| {
                    frame
                        .chunks_exact(width)
                        .map(|b| enc.decode(b))
                        .sum::<f64>()
                        / k
                }));
            }
            self.frames_left -= n as u64;
            done += n;
        }
        Ok(done)
    }
}

/// Whole file at once (convenience; bounded by [`MAX_MESSAGE_FRAMES`]).
pub fn read_message(path: &Path) -> Result<(WavInfo, Vec<f64>), ChannelError> {
    let mut r = MessageReader::open(path)?;
    let info = r.info();
    // `open` proved the frames are in the file, so this is bounded by its size.
    let frames = usize::try_from(info.frames).map_err(|_| ChannelError::BadMessage {
        path: path.to_path_buf(),
        why: format!(
            "{} frames do not fit in memory on this platform",
            info.frames
        ),
    })?;
    let mut out = Vec::with_capacity(frames);
    while r.read_mono(&mut out, READ_CHUNK_FRAMES * 16)? > 0 {}
    Ok((info, out))
}

enum Problem {
    Bad(String),
    Truncated { declared: u64, available: u64 },
}

struct Layout {
    info: WavInfo,
    encoding: Encoding,
}

fn bad<T>(why: String) -> io::Result<Result<T, Problem>> {
    Ok(Err(Problem::Bad(why)))
}

/// Walks the chunks up to `data`, leaving `r` at its first sample. The outer
/// `io::Result` is for read failures; the inner error says why the file is
/// unusable.
fn parse_until_data<R: Read + Seek>(
    r: &mut R,
    file_len: u64,
) -> io::Result<Result<Layout, Problem>> {
    let mut chunks = Chunks::new(r, file_len);
    let mut fmt: Option<(WavInfo, Encoding, u16)> = None;
    loop {
        let chunk = match chunks.next_chunk()? {
            Ok(chunk) => chunk,
            Err(why) => return bad(why),
        };
        let len = chunk.len;
        match &chunk.id {
            b"data" => {
                let Some((mut info, encoding, block_align)) = fmt else {
                    return bad("data chunk before the fmt chunk".into());
                };
                if u64::from(len) > chunk.available {
                    return Ok(Err(Problem::Truncated {
                        declared: len.into(),
                        available: chunk.available,
                    }));
                }
                // A trailing partial frame is ignored, as players do.
                info.frames = u64::from(len) / u64::from(block_align);
                if info.frames == 0 {
                    return bad(format!(
                        "no audio: the data chunk holds 0 frames ({len} bytes)"
                    ));
                }
                if info.frames > MAX_MESSAGE_FRAMES {
                    return bad(format!(
                        "{} frames exceed the limit of {MAX_MESSAGE_FRAMES}",
                        info.frames
                    ));
                }
                return Ok(Ok(Layout { info, encoding }));
            }
            b"fmt " => {
                if !(16..=MAX_FMT_LEN).contains(&len) {
                    return bad(format!(
                        "fmt chunk of {len} bytes (expected 16..={MAX_FMT_LEN})"
                    ));
                }
                let body = match chunks.read_body(MAX_FMT_LEN as usize)? {
                    Ok(body) => body,
                    Err(why) => return bad(why),
                };
                match parse_fmt(&body) {
                    Ok(f) => fmt = Some(f),
                    Err(why) => return bad(why),
                }
            }
            _ => {}
        }
    }
}

/// The `fmt ` chunk to (info without frames, encoding, block align).
fn parse_fmt(b: &[u8]) -> Result<(WavInfo, Encoding, u16), String> {
    let u16_at = |i: usize| u16::from_le_bytes([b[i], b[i + 1]]);
    let u32_at = |i: usize| u32::from_le_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
    let mut tag = u16_at(0);
    let channels = u16_at(2);
    let sample_rate = u32_at(4);
    let block_align = u16_at(12);
    let bits = u16_at(14);
    if tag == TAG_EXTENSIBLE {
        if b.len() < 40 || u16_at(16) < 22 {
            return Err(format!(
                "WAVE_FORMAT_EXTENSIBLE fmt chunk of {} bytes is too short (needs 40)",
                b.len()
            ));
        }
        let valid_bits = u16_at(18);
        if valid_bits > bits {
            return Err(format!("{valid_bits} valid bits in a {bits}-bit container"));
        }
        if b[26..40] != SUBTYPE_TAIL {
            return Err("WAVE_FORMAT_EXTENSIBLE with a non-standard sub-format GUID".into());
        }
        tag = u16_at(24);
    }
    let encoding = match (tag, bits) {
        (TAG_PCM, 8 | 16 | 24 | 32) => Encoding::from_bits(bits, false),
        (TAG_FLOAT, 32) => Encoding::from_bits(bits, true),
        (TAG_PCM, _) => {
            return Err(format!(
                "{bits}-bit integer PCM is not supported (use 8, 16, 24 or 32 bits, e.g. `sox in.wav -b 16 out.wav`)"
            ));
        }
        (TAG_FLOAT, _) => {
            return Err(format!(
                "{bits}-bit float is not supported (use 32-bit float or 16-bit PCM, e.g. `sox in.wav -b 16 out.wav`)"
            ));
        }
        _ => {
            return Err(format!(
                "format tag {tag} ({}) is not supported; convert to PCM or 32-bit float, e.g. `sox in.wav -e signed -b 16 out.wav`",
                tag_name(tag)
            ));
        }
    }
    .expect("the arms above only pass supported sizes");
    if channels == 0 || channels > MAX_CHANNELS {
        return Err(format!("{channels} channels (expected 1..={MAX_CHANNELS})"));
    }
    if sample_rate == 0 || sample_rate > MAX_SAMPLE_RATE {
        return Err(format!(
            "sample rate {sample_rate} Hz (expected 1..={MAX_SAMPLE_RATE})"
        ));
    }
    let want_align = channels * bits / 8;
    if block_align != want_align {
        return Err(format!(
            "block align {block_align} bytes disagrees with {channels} channels of {bits} bits ({want_align} bytes)"
        ));
    }
    let info = WavInfo {
        sample_rate,
        channels,
        bits,
        float: encoding == Encoding::F32,
        frames: 0,
    };
    Ok((info, encoding, block_align))
}

fn tag_name(tag: u16) -> &'static str {
    match tag {
        0x0002 => "Microsoft ADPCM",
        0x0006 => "A-law",
        0x0007 => "mu-law",
        0x0011 => "IMA ADPCM",
        0x0031 => "GSM 6.10",
        0x0055 => "MP3",
        0xFFFE => "WAVE_FORMAT_EXTENSIBLE",
        _ => "unknown",
    }
}

// ---------------------------------------------------------------- writing

/// Streaming mono WAV writer: writes to a temporary file in the
/// destination's directory and renames into place on `finish`; refuses an
/// existing destination unless `force`; dropping it without `finish` leaves
/// no file. `bits`/`float` as in [`WavInfo`] (8/16/24/32 int, 32 float);
/// values are clamped to [-1, 1] (NaN written as 0) and rounded for integer
/// formats.
///
/// Up to 16 bits the header is the plain PCM `fmt `; deeper formats use
/// `WAVE_FORMAT_EXTENSIBLE` (as Microsoft asks, and as hound does), and float
/// files carry a `fact` chunk.
#[derive(Debug)]
pub struct MessageWriter {
    path: PathBuf,
    force: bool,
    out: BufWriter<NamedTempFile>,
    encoding: Encoding,
    frames: u64,
    header_len: u64,
    data_len_at: u64,
    fact_at: Option<u64>,
    scratch: Vec<u8>,
}

impl MessageWriter {
    /// Prepares to write `path`. Fails now if the file exists and `force` is
    /// false (checked again, race-free, on `finish`).
    pub fn create(
        path: &Path,
        sample_rate: u32,
        bits: u16,
        float: bool,
        force: bool,
    ) -> Result<MessageWriter, ChannelError> {
        let Some(encoding) = Encoding::from_bits(bits, float) else {
            let kind = if float { "float" } else { "integer" };
            return Err(ChannelError::BadMessage {
                path: path.to_path_buf(),
                why: format!(
                    "cannot write {bits}-bit {kind} samples; choose 8, 16, 24 or 32-bit integer or 32-bit float"
                ),
            });
        };
        if sample_rate == 0 || sample_rate > MAX_SAMPLE_RATE {
            return Err(ChannelError::BadMessage {
                path: path.to_path_buf(),
                why: format!("sample rate {sample_rate} Hz (expected 1..={MAX_SAMPLE_RATE})"),
            });
        }
        let file_err = |source| ChannelError::File {
            path: path.to_path_buf(),
            source,
        };
        let tmp = crate::atomic::part_file(path, force)?;
        let (header, data_len_at, fact_at) = header_bytes(encoding, sample_rate);
        let mut out = BufWriter::with_capacity(256 * 1024, tmp);
        out.write_all(&header).map_err(file_err)?;
        Ok(MessageWriter {
            path: path.to_path_buf(),
            force,
            out,
            encoding,
            frames: 0,
            header_len: header.len() as u64,
            data_len_at,
            fact_at,
            scratch: Vec::new(),
        })
    }

    /// Appends mono samples.
    pub fn write(&mut self, samples: &[f64]) -> Result<(), ChannelError> {
        let width = self.encoding.width() as u64;
        let frames = self.frames + samples.len() as u64;
        // RIFF sizes are u32: the whole file, less 8, plus a pad byte.
        let bytes = self.header_len + frames * width + (frames * width) % 2;
        if bytes - 8 > u64::from(u32::MAX) {
            return Err(ChannelError::WavTooLarge {
                path: self.path.clone(),
                bytes,
            });
        }
        for chunk in samples.chunks(WRITE_CHUNK_FRAMES) {
            self.scratch.clear();
            for &x in chunk {
                self.encoding.encode(x, &mut self.scratch);
            }
            self.out
                .write_all(&self.scratch)
                .map_err(|source| ChannelError::File {
                    path: self.path.clone(),
                    source,
                })?;
        }
        self.frames = frames;
        Ok(())
    }

    /// Patches the RIFF sizes, renames the file into place and returns the
    /// frames written.
    pub fn finish(self) -> Result<u64, ChannelError> {
        let MessageWriter {
            path,
            force,
            out,
            encoding,
            frames,
            header_len,
            data_len_at,
            fact_at,
            ..
        } = self;
        let file_err = |source| ChannelError::File {
            path: path.clone(),
            source,
        };
        let data_bytes = frames * encoding.width() as u64;
        let patch = || -> io::Result<NamedTempFile> {
            let mut out = out;
            if data_bytes % 2 == 1 {
                out.write_all(&[0])?;
            }
            let mut tmp = out.into_inner().map_err(|e| e.into_error())?;
            let f = tmp.as_file_mut();
            let mut at = |pos: u64, v: u32| -> io::Result<()> {
                f.seek(SeekFrom::Start(pos))?;
                f.write_all(&v.to_le_bytes())
            };
            // `write` kept all of these within u32.
            at(4, (header_len - 8 + data_bytes + data_bytes % 2) as u32)?;
            at(data_len_at, data_bytes as u32)?;
            if let Some(fact) = fact_at {
                at(fact, frames as u32)?;
            }
            f.sync_all()?;
            Ok(tmp)
        };
        let tmp = patch().map_err(file_err)?;
        crate::atomic::persist(tmp, &path, force)?;
        Ok(frames)
    }
}

/// The header up to the data chunk's length field included, with zero
/// sizes; returns it, the offset of the data length and of the fact count.
fn header_bytes(encoding: Encoding, sample_rate: u32) -> (Vec<u8>, u64, Option<u64>) {
    let width = encoding.width() as u16;
    let bits = width * 8;
    let float = encoding == Encoding::F32;
    let extensible = bits > 16;
    let mut h = Vec::with_capacity(80);
    h.extend_from_slice(b"RIFF\0\0\0\0WAVE");
    h.extend_from_slice(b"fmt ");
    h.extend_from_slice(&(if extensible { 40u32 } else { 16 }).to_le_bytes());
    let tag = match (extensible, float) {
        (true, _) => TAG_EXTENSIBLE,
        (false, true) => TAG_FLOAT,
        (false, false) => TAG_PCM,
    };
    h.extend_from_slice(&tag.to_le_bytes());
    h.extend_from_slice(&1u16.to_le_bytes()); // mono
    h.extend_from_slice(&sample_rate.to_le_bytes());
    h.extend_from_slice(&(sample_rate * u32::from(width)).to_le_bytes());
    h.extend_from_slice(&width.to_le_bytes()); // block align
    h.extend_from_slice(&bits.to_le_bytes());
    if extensible {
        h.extend_from_slice(&22u16.to_le_bytes()); // cbSize
        h.extend_from_slice(&bits.to_le_bytes()); // valid bits
        h.extend_from_slice(&4u32.to_le_bytes()); // SPEAKER_FRONT_CENTER
        h.extend_from_slice(&(if float { TAG_FLOAT } else { TAG_PCM }).to_le_bytes());
        h.extend_from_slice(&SUBTYPE_TAIL);
    }
    let fact_at = float.then(|| {
        h.extend_from_slice(b"fact");
        h.extend_from_slice(&4u32.to_le_bytes());
        h.extend_from_slice(&[0; 4]);
        h.len() as u64 - 4
    });
    h.extend_from_slice(b"data\0\0\0\0");
    let data_len_at = h.len() as u64 - 4;
    (h, data_len_at, fact_at)
}

// ---------------------------------------------------------------- resampling

/// Streaming fixed-ratio resampler (rubato), mono f64, for simulation-rate
/// changes. Output is aligned (the resampler's delay is trimmed) and, after
/// `finish`, has exactly round(n_in * to / from) samples in total.
///
/// It is rubato's synchronous FFT resampler (exact rational ratio,
/// BlackmanHarris2 anti-aliasing window) fed in fixed chunks of about 1024
/// input frames, so the output does not depend on how the input is split
/// across `process` calls. Equal rates pass samples through untouched.
/// After `finish` it is ready for a new stream.
#[derive(Debug)]
pub struct Resampler {
    from_hz: u32,
    to_hz: u32,
    /// `None` when the rates are equal.
    fft: Option<Box<Fft<f64>>>,
    chunk_in: usize,
    /// Input not yet handed to rubato (less than `chunk_in` between calls).
    pending: Vec<f64>,
    /// One chunk of rubato output.
    scratch: Vec<f64>,
    /// Output frames still to drop at the start (the resampler's delay).
    to_trim: usize,
    n_in: u64,
    n_out: u64,
}

impl Resampler {
    /// A resampler from `from_hz` to `to_hz`, both in 1..=[`MAX_SAMPLE_RATE`],
    /// whose reduced ratio has terms of at most [`MAX_RESAMPLE_TERM`].
    pub fn new(from_hz: u32, to_hz: u32) -> Result<Resampler, ChannelError> {
        let err = |why: String| resample_error(from_hz, to_hz, why);
        for hz in [from_hz, to_hz] {
            if hz == 0 || hz > MAX_SAMPLE_RATE {
                return Err(err(format!("{hz} Hz is outside 1..={MAX_SAMPLE_RATE} Hz")));
            }
        }
        let g = gcd(from_hz, to_hz);
        let (a, b) = (from_hz / g, to_hz / g);
        if a.max(b) > MAX_RESAMPLE_TERM {
            return Err(err(format!(
                "the reduced ratio {a}:{b} needs FFT blocks of {} frames (limit {MAX_RESAMPLE_TERM}); \
                 choose rates with a larger common divisor",
                a.max(b)
            )));
        }
        let mut r = Resampler {
            from_hz,
            to_hz,
            fft: None,
            chunk_in: 0,
            pending: Vec::new(),
            scratch: Vec::new(),
            to_trim: 0,
            n_in: 0,
            n_out: 0,
        };
        if from_hz != to_hz {
            let fft = aligned_fft(from_hz, to_hz).map_err(err)?;
            r.chunk_in = fft.input_frames_next();
            r.scratch = vec![0.0; fft.output_frames_max()];
            r.pending.reserve(r.chunk_in);
            r.to_trim = fft.output_delay();
            r.fft = Some(Box::new(fft));
        }
        Ok(r)
    }

    /// Resamples `input`, appending what is ready to `out`.
    pub fn process(&mut self, input: &[f64], out: &mut Vec<f64>) -> Result<(), ChannelError> {
        self.n_in += input.len() as u64;
        let Some(fft) = self.fft.as_deref_mut() else {
            out.extend_from_slice(input);
            self.n_out += input.len() as u64;
            return Ok(());
        };
        self.pending.extend_from_slice(input);
        let mut off = 0;
        while self.pending.len() - off >= self.chunk_in {
            let n = step(fft, &self.pending, off, None, &mut self.scratch)
                .map_err(|why| resample_error(self.from_hz, self.to_hz, why))?;
            emit(
                &self.scratch[..n],
                &mut self.to_trim,
                &mut self.n_out,
                u64::MAX,
                out,
            );
            off += self.chunk_in;
        }
        self.pending.drain(..off);
        Ok(())
    }

    /// Flushes the tail, so that the stream's output totals exactly
    /// `round(n_in * to / from)` samples, and resets for a new stream.
    pub fn finish(&mut self, out: &mut Vec<f64>) -> Result<(), ChannelError> {
        let target = expected_len(self.n_in, self.from_hz, self.to_hz);
        if let Some(fft) = self.fft.as_deref_mut() {
            // The last partial chunk (rubato pads it with silence), then
            // silence until the delayed tail is out.
            let mut partial = self.pending.len();
            while self.n_out < target {
                let n = step(fft, &self.pending, 0, Some(partial), &mut self.scratch)
                    .map_err(|why| resample_error(self.from_hz, self.to_hz, why))?;
                emit(
                    &self.scratch[..n],
                    &mut self.to_trim,
                    &mut self.n_out,
                    target,
                    out,
                );
                self.pending.clear();
                partial = 0;
            }
            fft.reset();
            self.to_trim = fft.output_delay();
        }
        debug_assert_eq!(self.n_out, target);
        self.pending.clear();
        self.n_in = 0;
        self.n_out = 0;
        Ok(())
    }
}

/// rubato's FFT resampler for `from_hz -> to_hz` (unequal, validated), with
/// a block whose delay is a whole number of output frames.
///
/// The block is a whole number of `from/gcd`-frame units and the true delay
/// is floor(block / 2) input frames, which equals the integer
/// `output_delay()` = block_out / 2 output frames only when the block holds
/// an even number of units (44.1 -> 48 kHz with rubato's default 7 units of
/// 147 frames comes out 0.54 output frames early). So ask for an even count,
/// of about [`CHUNK_FRAMES`] input frames in all.
fn aligned_fft(from_hz: u32, to_hz: u32) -> Result<Fft<f64>, String> {
    let unit = (from_hz / gcd(from_hz, to_hz)) as usize;
    let block = 2 * CHUNK_FRAMES.div_ceil(2 * unit) * unit;
    let fft = Fft::<f64>::new(from_hz as usize, to_hz as usize, block, 1, FixedSync::Both)
        .map_err(|e| e.to_string())?;
    if fft.fft_size_in() != block {
        return Err(format!(
            "rubato chose an FFT block of {} frames instead of {block}",
            fft.fft_size_in()
        ));
    }
    Ok(fft)
}

fn resample_error(from_hz: u32, to_hz: u32, why: String) -> ChannelError {
    ChannelError::Resample {
        from_hz,
        to_hz,
        why,
    }
}

/// Resamples a whole signal (see [`Resampler`]).
pub fn resample_all(x: &[f64], from_hz: u32, to_hz: u32) -> Result<Vec<f64>, ChannelError> {
    let mut r = Resampler::new(from_hz, to_hz)?;
    let mut out = Vec::with_capacity(
        usize::try_from(expected_len(x.len() as u64, from_hz, to_hz)).unwrap_or(0),
    );
    r.process(x, &mut out)?;
    r.finish(&mut out)?;
    Ok(out)
}

/// `round(n * to / from)`, halves up, without overflow.
fn expected_len(n: u64, from_hz: u32, to_hz: u32) -> u64 {
    let (n, from, to) = (u128::from(n), u128::from(from_hz), u128::from(to_hz));
    ((2 * n * to + from) / (2 * from)) as u64
}

/// One rubato chunk from `input[off..]` (or `partial` frames of it, padded
/// with silence) into `scratch`; returns the output frames.
fn step(
    fft: &mut Fft<f64>,
    input: &[f64],
    off: usize,
    partial: Option<usize>,
    scratch: &mut [f64],
) -> Result<usize, String> {
    let frames_in = input.len();
    let frames_out = scratch.len();
    let buf_in = InterleavedSlice::new(input, 1, frames_in).map_err(|e| e.to_string())?;
    let mut buf_out =
        InterleavedSlice::new_mut(scratch, 1, frames_out).map_err(|e| e.to_string())?;
    let mut idx = Indexing::new().input_offset(off);
    if let Some(p) = partial {
        idx = idx.partial_len(p);
    }
    let (_, n) = fft
        .process_into_buffer(&buf_in, &mut buf_out, Some(&idx))
        .map_err(|e| e.to_string())?;
    Ok(n)
}

/// Appends `chunk` to `out` after dropping the first `to_trim` frames, up to
/// a total of `limit` emitted frames.
fn emit(chunk: &[f64], to_trim: &mut usize, n_out: &mut u64, limit: u64, out: &mut Vec<f64>) {
    let skip = (*to_trim).min(chunk.len());
    *to_trim -= skip;
    let room = usize::try_from(limit - *n_out).unwrap_or(usize::MAX);
    let take = (chunk.len() - skip).min(room);
    out.extend_from_slice(&chunk[skip..skip + take]);
    *n_out += take as u64;
}

fn gcd(mut a: u32, mut b: u32) -> u32 {
    while b != 0 {
        (a, b) = (b, a % b);
    }
    a
}

#[cfg(test)]
mod tests {
    use super::*;

    use proptest::prelude::*;

    const FORMATS: [(u16, bool); 5] = [
        (8, false),
        (16, false),
        (24, false),
        (32, false),
        (32, true),
    ];

    /// A deterministic test signal in [-0.99, 0.99] with values off every grid.
    fn signal(n: usize) -> Vec<f64> {
        (0..n)
            .map(|i| {
                let t = i as f64;
                0.6 * (t * 0.0173).sin() + 0.39 * (t * 0.731 + 0.2).sin()
            })
            .collect()
    }

    fn write_file(path: &Path, rate: u32, bits: u16, float: bool, x: &[f64]) -> u64 {
        let mut w = MessageWriter::create(path, rate, bits, float, false).unwrap();
        // Odd pieces, to exercise the streaming path.
        for piece in x.chunks(777) {
            w.write(piece).unwrap();
        }
        w.finish().unwrap()
    }

    fn read_all(path: &Path, piece: usize) -> (WavInfo, Vec<f64>) {
        let mut r = MessageReader::open(path).unwrap();
        let mut out = Vec::new();
        loop {
            let n = r.read_mono(&mut out, piece).unwrap();
            assert!(n <= piece);
            if n == 0 {
                break;
            }
        }
        assert_eq!(r.read_mono(&mut out, piece).unwrap(), 0, "stays at the end");
        (r.info(), out)
    }

    #[test]
    fn message_round_trips_every_format_to_its_precision() {
        let dir = tempfile::tempdir().unwrap();
        let x = signal(20_001);
        for (bits, float) in FORMATS {
            let path = dir.path().join(format!("sig-{bits}-{float}.wav"));
            assert_eq!(write_file(&path, 22050, bits, float, &x), x.len() as u64);
            let (info, y) = read_all(&path, 1000);
            assert_eq!(
                info,
                WavInfo {
                    sample_rate: 22050,
                    channels: 1,
                    bits,
                    float,
                    frames: x.len() as u64
                }
            );
            assert_eq!(y.len(), x.len());
            for (a, b) in x.iter().zip(&y) {
                if float {
                    assert_eq!(*b, f64::from(*a as f32), "{bits}-bit float");
                } else {
                    let half_lsb = 0.5 / f64::from(1u32 << (bits - 1));
                    assert!((a - b).abs() <= half_lsb, "{bits}-bit: {a} -> {b}");
                }
            }
            // Codes on the grid come back exactly, the extremes included.
            let scale = f64::from(1u32 << if float { 23 } else { bits - 1 });
            let grid = [-1.0, -0.5, 0.0, 1.0 / scale, 0.25, 1.0 - 1.0 / scale];
            let path = dir.path().join(format!("grid-{bits}-{float}.wav"));
            write_file(&path, 8000, bits, float, &grid);
            assert_eq!(read_message(&path).unwrap().1, grid, "{bits}-bit grid");
        }
    }

    #[test]
    fn message_writer_clamps_and_rounds() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("clamp-s16.wav");
        let x = [
            1.5,
            -2.0,
            1.0,
            f64::NAN,
            (3.0 + 0.4) / 32768.0,
            (3.0 + 0.6) / 32768.0,
        ];
        write_file(&path, 8000, 16, false, &x);
        let (_, y) = read_message(&path).unwrap();
        let want = [32767.0, -32768.0, 32767.0, 0.0, 3.0, 4.0].map(|v| v / 32768.0);
        assert_eq!(y, want);
        let path = dir.path().join("clamp-f32.wav");
        write_file(&path, 8000, 32, true, &[1.5, -2.0, f64::NAN]);
        assert_eq!(read_message(&path).unwrap().1, [1.0, -1.0, 0.0]);
    }

    #[test]
    fn message_writer_output_is_read_by_hound() {
        let dir = tempfile::tempdir().unwrap();
        let x = signal(301); // odd, so 8-bit data needs a pad byte
        for (bits, float) in FORMATS {
            let path = dir.path().join(format!("hound-{bits}-{float}.wav"));
            write_file(&path, 44100, bits, float, &x);
            let mut h = hound::WavReader::open(&path).unwrap();
            let spec = h.spec();
            assert_eq!(
                (spec.channels, spec.sample_rate, spec.bits_per_sample),
                (1, 44100, bits)
            );
            assert_eq!(spec.sample_format == hound::SampleFormat::Float, float);
            assert_eq!(h.duration(), 301);
            let theirs: Vec<f64> = if float {
                h.samples::<f32>().map(|s| f64::from(s.unwrap())).collect()
            } else {
                let scale = f64::from(1u32 << (bits - 1));
                h.samples::<i32>()
                    .map(|s| f64::from(s.unwrap()) / scale)
                    .collect()
            };
            assert_eq!(
                theirs,
                read_message(&path).unwrap().1,
                "{bits}-bit float={float}"
            );
        }
    }

    #[test]
    fn message_stereo_and_multichannel_are_downmixed_to_the_mean() {
        let dir = tempfile::tempdir().unwrap();
        // hound writes 16-bit stereo as plain PCM, 24-bit and 3+ channels as
        // WAVE_FORMAT_EXTENSIBLE: both header kinds get read.
        for (channels, bits) in [(2u16, 16u16), (2, 24), (3, 16), (4, 32)] {
            let path = dir.path().join(format!("mix-{channels}ch-s{bits}.wav"));
            let spec = hound::WavSpec {
                channels,
                sample_rate: 16000,
                bits_per_sample: bits,
                sample_format: hound::SampleFormat::Int,
            };
            let scale = f64::from(1u32 << (bits - 1));
            let mut w = hound::WavWriter::create(&path, spec).unwrap();
            let mut want = Vec::new();
            for i in 0..1000i32 {
                let mut sum = 0.0;
                for c in 0..i32::from(channels) {
                    let code = (i * 37 + c * 1001) % 20000 - 10000;
                    w.write_sample(code).unwrap();
                    sum += f64::from(code) / scale;
                }
                want.push(sum / f64::from(channels));
            }
            w.finalize().unwrap();
            let (info, y) = read_all(&path, 333);
            assert_eq!(
                (info.channels, info.bits, info.float, info.frames),
                (channels, bits, false, 1000)
            );
            for (a, b) in want.iter().zip(&y) {
                assert!((a - b).abs() < 1e-15, "{channels}ch {bits}-bit: {a} vs {b}");
            }
        }
        // And float stereo.
        let path = dir.path().join("mix-2ch-f32.wav");
        let spec = hound::WavSpec {
            channels: 2,
            sample_rate: 48000,
            bits_per_sample: 32,
            sample_format: hound::SampleFormat::Float,
        };
        let mut w = hound::WavWriter::create(&path, spec).unwrap();
        for (l, r) in [(0.5f32, -0.25f32), (1.0, 1.0), (-0.75, 0.25)] {
            w.write_sample(l).unwrap();
            w.write_sample(r).unwrap();
        }
        w.finalize().unwrap();
        let (info, y) = read_message(&path).unwrap();
        assert!(info.float);
        assert_eq!(y, [0.125, 1.0, -0.25]);
    }

    /// A hand-made WAV: `fmt ` from the fields, extra chunks, then `data`
    /// declaring `declared` bytes followed by `data`.
    fn wav(fmt: &[u8], extra: &[(&[u8; 4], u32, &[u8])], declared: u32, data: &[u8]) -> Vec<u8> {
        let mut b = b"RIFF\0\0\0\0WAVE".to_vec();
        for (id, len, body) in extra {
            b.extend_from_slice(*id);
            b.extend_from_slice(&len.to_le_bytes());
            b.extend_from_slice(body);
        }
        b.extend_from_slice(b"fmt ");
        b.extend_from_slice(&(fmt.len() as u32).to_le_bytes());
        b.extend_from_slice(fmt);
        b.extend_from_slice(b"data");
        b.extend_from_slice(&declared.to_le_bytes());
        b.extend_from_slice(data);
        let riff = (b.len() - 8) as u32;
        b[4..8].copy_from_slice(&riff.to_le_bytes());
        b
    }

    fn fmt(tag: u16, channels: u16, rate: u32, bits: u16) -> Vec<u8> {
        let align = channels * bits.div_ceil(8);
        let mut f = Vec::new();
        f.extend_from_slice(&tag.to_le_bytes());
        f.extend_from_slice(&channels.to_le_bytes());
        f.extend_from_slice(&rate.to_le_bytes());
        f.extend_from_slice(&(rate * u32::from(align)).to_le_bytes());
        f.extend_from_slice(&align.to_le_bytes());
        f.extend_from_slice(&bits.to_le_bytes());
        f
    }

    fn open_bytes(
        name: &str,
        bytes: &[u8],
    ) -> (
        tempfile::TempDir,
        PathBuf,
        Result<MessageReader, ChannelError>,
    ) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(name);
        std::fs::write(&path, bytes).unwrap();
        let r = MessageReader::open(&path);
        (dir, path, r)
    }

    /// Opens `bytes` expecting `BadMessage` whose text names the file and
    /// contains every one of `needles`.
    fn expect_bad(bytes: &[u8], needles: &[&str]) {
        let (_dir, path, r) = open_bytes("bad-input.wav", bytes);
        let err = r.expect_err("must be refused");
        assert!(matches!(err, ChannelError::BadMessage { .. }), "{err:?}");
        let text = err.to_string();
        assert!(text.contains(&path.display().to_string()), "{text}");
        for n in needles {
            assert!(text.contains(n), "{text:?} lacks {n:?}");
        }
    }

    #[test]
    fn message_hand_made_header_is_read() {
        let data: Vec<u8> = [0i16, 16384, -32768]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        // An unknown odd-sized chunk (with its pad byte) before fmt is skipped.
        let bytes = wav(
            &fmt(1, 1, 8000, 16),
            &[(b"LIST", 3, &[1, 2, 3, 0])],
            6,
            &data,
        );
        let (_d, _p, r) = open_bytes("ok.wav", &bytes);
        let mut r = r.unwrap();
        assert_eq!(r.info().frames, 3);
        let mut y = Vec::new();
        r.read_mono(&mut y, 10).unwrap();
        assert_eq!(y, [0.0, 0.5, -1.0]);
    }

    #[test]
    fn message_bad_files_are_errors_not_panics() {
        let pcm = fmt(1, 1, 8000, 16);
        let data = [0u8; 200];
        expect_bad(b"", &["0 bytes", "too short"]);
        expect_bad(b"RIFF", &["4 bytes"]);
        expect_bad(
            b"hello, this is plainly not a wav file at all",
            &["not a WAV file", "hello"],
        );
        expect_bad(b"RIFX\0\0\0\0WAVEfmt ", &["RIFX"]);
        expect_bad(b"RIFF\0\0\0\0WAVE", &["no data chunk"]);
        // Empty: a data chunk of 0 frames (and of 1 byte: less than a frame).
        expect_bad(&wav(&pcm, &[], 0, &[]), &["0 frames"]);
        expect_bad(&wav(&pcm, &[], 1, &[7]), &["0 frames"]);
        // Absurd sizes are refused before anything is allocated.
        expect_bad(
            &wav(&pcm, &[(b"LIST", 0xFFFF_FFF0, &[])], 200, &data),
            &["LIST", "4294967280"],
        );
        let mut huge_fmt = b"RIFF\0\0\0\0WAVEfmt ".to_vec();
        huge_fmt.extend_from_slice(&0xFFFF_FFFFu32.to_le_bytes());
        huge_fmt.extend_from_slice(&[0; 64]);
        expect_bad(&huge_fmt, &["4294967295"]);
        let mut small_fmt = pcm.clone();
        small_fmt.truncate(14);
        expect_bad(
            &wav(&small_fmt, &[], 200, &data),
            &["fmt chunk of 14 bytes"],
        );
        expect_bad(
            &wav(&[0; 100], &[], 200, &data),
            &["fmt chunk of 100 bytes"],
        );
        // Unsupported formats, each named with its value.
        expect_bad(
            &wav(&fmt(3, 1, 8000, 64), &[], 200, &data),
            &["64-bit float"],
        );
        expect_bad(
            &wav(&fmt(6, 1, 8000, 8), &[], 200, &data),
            &["format tag 6", "A-law"],
        );
        expect_bad(
            &wav(&fmt(7, 1, 8000, 8), &[], 200, &data),
            &["format tag 7", "mu-law"],
        );
        expect_bad(
            &wav(&fmt(2, 1, 8000, 4), &[], 200, &data),
            &["format tag 2", "ADPCM"],
        );
        expect_bad(
            &wav(&fmt(1, 1, 8000, 12), &[], 200, &data),
            &["12-bit integer"],
        );
        expect_bad(&wav(&fmt(1, 0, 8000, 16), &[], 200, &data), &["0 channels"]);
        expect_bad(
            &wav(&fmt(1, 33, 8000, 16), &[], 200, &[0; 66]),
            &["33 channels"],
        );
        expect_bad(
            &wav(&fmt(1, 1, 0, 16), &[], 200, &data),
            &["sample rate 0 Hz"],
        );
        expect_bad(
            &wav(&fmt(1, 1, 2_000_000, 16), &[], 200, &data),
            &["2000000 Hz"],
        );
        let mut misaligned = pcm.clone();
        misaligned[12] = 3;
        expect_bad(&wav(&misaligned, &[], 200, &data), &["block align 3"]);
        // data before fmt.
        let mut no_fmt = b"RIFF\0\0\0\0WAVEdata".to_vec();
        no_fmt.extend_from_slice(&4u32.to_le_bytes());
        no_fmt.extend_from_slice(&[0; 4]);
        expect_bad(&no_fmt, &["before the fmt chunk"]);
        // Extensible with a 64-bit float sub-format.
        let mut ext = fmt(0xFFFE, 1, 8000, 64);
        ext.extend_from_slice(&22u16.to_le_bytes());
        ext.extend_from_slice(&64u16.to_le_bytes());
        ext.extend_from_slice(&4u32.to_le_bytes());
        ext.extend_from_slice(&3u16.to_le_bytes());
        ext.extend_from_slice(&SUBTYPE_TAIL);
        expect_bad(&wav(&ext, &[], 200, &data), &["64-bit float"]);
    }

    #[test]
    fn message_truncated_file_is_an_error() {
        let bytes = wav(&fmt(1, 2, 8000, 16), &[], 1000, &[0; 100]);
        let (_d, path, r) = open_bytes("truncated.wav", &bytes);
        match r {
            Err(ChannelError::TruncatedWav {
                path: p,
                declared: 1000,
                available: 100,
            }) => {
                assert_eq!(p, path);
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn message_every_truncation_of_a_valid_file_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        for (bits, float) in FORMATS {
            let path = dir.path().join("whole.wav");
            let mut w = MessageWriter::create(&path, 8000, bits, float, true).unwrap();
            w.write(&signal(5)).unwrap();
            w.finish().unwrap();
            let whole = std::fs::read(&path).unwrap();
            // Dropping only the pad byte (odd data) still leaves every frame.
            let pad = 5 * usize::from(bits / 8) % 2;
            for len in 0..whole.len() - pad {
                std::fs::write(&path, &whole[..len]).unwrap();
                assert!(
                    MessageReader::open(&path).is_err(),
                    "{bits}-bit cut at {len}"
                );
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]
        #[test]
        fn message_reader_never_panics(tail in proptest::collection::vec(any::<u8>(), 0..200),
                                       fmt_len in 0u32..80, tag in 0u16..8, bits in 0u16..70,
                                       channels in 0u16..40, declared in any::<u32>()) {
            let dir = tempfile::tempdir().unwrap();
            let path = dir.path().join("fuzz.wav");
            let mut b = b"RIFF\0\0\0\0WAVEfmt ".to_vec();
            b.extend_from_slice(&fmt_len.to_le_bytes());
            let mut f = fmt(tag, channels, 8000, bits);
            f.resize(fmt_len as usize, 0);
            b.extend_from_slice(&f);
            b.extend_from_slice(b"data");
            b.extend_from_slice(&declared.to_le_bytes());
            b.extend_from_slice(&tail);
            std::fs::write(&path, &b).unwrap();
            if let Ok(mut r) = MessageReader::open(&path) {
                let mut out = Vec::new();
                while r.read_mono(&mut out, 64).unwrap() > 0 {}
                prop_assert_eq!(out.len() as u64, r.info().frames);
                prop_assert!(out.iter().all(|v| (-1.0..=1.0).contains(v)));
            }
            std::fs::write(&path, &tail).unwrap();
            let _ = MessageReader::open(&path);
        }
    }

    #[test]
    fn message_writer_refuses_to_overwrite_without_force() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("exists.wav");
        std::fs::write(&path, b"precious").unwrap();
        let err = MessageWriter::create(&path, 8000, 16, false, false).unwrap_err();
        assert!(
            matches!(&err, ChannelError::FileExists { path: p } if *p == path),
            "{err:?}"
        );
        assert_eq!(std::fs::read(&path).unwrap(), b"precious");
        // Created meanwhile: finish refuses too, leaving the other file alone.
        std::fs::remove_file(&path).unwrap();
        let mut w = MessageWriter::create(&path, 8000, 16, false, false).unwrap();
        w.write(&[0.5]).unwrap();
        std::fs::write(&path, b"precious").unwrap();
        assert!(matches!(w.finish(), Err(ChannelError::FileExists { .. })));
        assert_eq!(std::fs::read(&path).unwrap(), b"precious");
        // With force it is replaced.
        let mut w = MessageWriter::create(&path, 8000, 16, false, true).unwrap();
        w.write(&[0.5]).unwrap();
        assert_eq!(w.finish().unwrap(), 1);
        assert_eq!(read_message(&path).unwrap().1, [0.5]);
        // Only the destination is left: no temporary files.
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn message_writer_dropped_unfinished_leaves_no_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("abandoned.wav");
        let mut w = MessageWriter::create(&path, 8000, 24, false, false).unwrap();
        w.write(&signal(10_000)).unwrap();
        drop(w);
        assert!(!path.exists());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    }

    #[test]
    fn message_writer_refuses_unsupported_formats() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("never.wav");
        for (bits, float, rate) in [
            (12, false, 8000),
            (64, true, 8000),
            (16, true, 8000),
            (16, false, 0),
        ] {
            let err = MessageWriter::create(&path, rate, bits, float, false).unwrap_err();
            assert!(matches!(err, ChannelError::BadMessage { .. }), "{err:?}");
        }
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    }

    fn sine(n: usize, f: f64, rate: f64, amp: f64) -> Vec<f64> {
        (0..n)
            .map(|i| amp * (std::f64::consts::TAU * f * i as f64 / rate).sin())
            .collect()
    }

    /// Error of `y` against `x` over `x`'s power, in dB.
    fn error_db(x: &[f64], y: &[f64]) -> f64 {
        let e: f64 = x.iter().zip(y).map(|(a, b)| (a - b).powi(2)).sum();
        let p: f64 = x.iter().map(|a| a * a).sum();
        10.0 * (e / p).log10()
    }

    #[test]
    fn message_resampler_round_trip_16k_48k_16k_is_below_minus_60_db() {
        let x = sine(16_000, 1000.0, 16_000.0, 0.5);
        let up = resample_all(&x, 16_000, 48_000).unwrap();
        assert_eq!(up.len(), 48_000);
        // Up-sampled against the analytic sine: the delay is trimmed exactly.
        let truth = sine(48_000, 1000.0, 48_000.0, 0.5);
        let edge = 480; // 10 ms, where the abrupt start and end ring
        let up_db = error_db(&truth[edge..48_000 - edge], &up[edge..48_000 - edge]);
        let back = resample_all(&up, 48_000, 16_000).unwrap();
        assert_eq!(back.len(), 16_000);
        let e = 160;
        let mid_db = error_db(&x[e..16_000 - e], &back[e..16_000 - e]);
        let all_db = error_db(&x, &back);
        println!(
            "16k->48k vs analytic: {up_db:.1} dB; 16k->48k->16k: {mid_db:.1} dB (10 ms edges excluded), {all_db:.1} dB (whole)"
        );
        assert!(up_db < -60.0, "{up_db} dB");
        assert!(mid_db < -60.0, "{mid_db} dB");
    }

    #[test]
    fn message_resampler_aligns_44k1_to_48k() {
        let x = sine(44_100, 1000.0, 44_100.0, 0.5);
        let y = resample_all(&x, 44_100, 48_000).unwrap();
        assert_eq!(y.len(), 48_000);
        let truth = sine(48_000, 1000.0, 48_000.0, 0.5);
        let db = error_db(&truth[480..47_520], &y[480..47_520]);
        println!("44.1k->48k vs analytic: {db:.1} dB");
        assert!(db < -60.0, "{db} dB");
    }

    #[test]
    fn message_resampler_output_length_is_exact() {
        let pairs = [
            (16_000, 48_000),
            (48_000, 16_000),
            (44_100, 48_000),
            (48_000, 44_100),
            (8_000, 11_025),
            (16_000, 1_000_000),
            (1_000_000, 16_000),
            (3, 2),
            (22_050, 22_050),
        ];
        for (from, to) in pairs {
            for n in [0usize, 1, 2, 7, 1023, 1024, 1025, 5000] {
                let x = signal(n);
                let y = resample_all(&x, from, to).unwrap();
                let want = (n as f64 * f64::from(to) / f64::from(from)).round() as usize;
                assert_eq!(y.len(), want, "{from}->{to}, n = {n}");
                assert!(y.iter().all(|v| v.is_finite()));
            }
        }
        assert_eq!(expected_len(1, 2, 1), 1, "a half rounds up");
        assert_eq!(
            expected_len(u64::from(u32::MAX), 1, MAX_SAMPLE_RATE),
            u64::from(u32::MAX) * 1_000_000
        );
    }

    #[test]
    fn message_resampler_streaming_in_odd_chunks_equals_resample_all() {
        let x = signal(30_011);
        for (from, to) in [
            (16_000, 48_000),
            (48_000, 16_000),
            (44_100, 48_000),
            (16_000, 16_000),
        ] {
            let whole = resample_all(&x, from, to).unwrap();
            let mut r = Resampler::new(from, to).unwrap();
            for round in 0..2 {
                // The second round checks that finish left it ready for reuse.
                let mut out = Vec::new();
                let mut rest = &x[..];
                for size in [1usize, 7, 333, 1023, 0, 4099, 17].iter().cycle() {
                    if rest.is_empty() {
                        break;
                    }
                    let (now, later) = rest.split_at((*size).min(rest.len()));
                    r.process(now, &mut out).unwrap();
                    rest = later;
                }
                r.finish(&mut out).unwrap();
                assert_eq!(out, whole, "{from}->{to}, round {round}");
            }
        }
    }

    #[test]
    fn message_resampler_matches_rubato_process_all() {
        let x = signal(10_007);
        for (from, to) in [(16_000, 48_000), (48_000, 16_000), (44_100, 48_000)] {
            let ours = resample_all(&x, from, to).unwrap();
            // The same block choice as ours; rubato trims its own delay.
            let mut fft = aligned_fft(from, to).unwrap();
            let input = InterleavedSlice::new(&x[..], 1, x.len()).unwrap();
            let theirs = fft.process_all(&input, x.len(), None).unwrap().take_data();
            assert!(theirs.len() >= ours.len());
            let worst = ours
                .iter()
                .zip(&theirs)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(worst < 1e-12, "{from}->{to}: {worst}");
        }
    }

    #[test]
    fn message_resampler_refuses_bad_rates() {
        for (from, to) in [
            (0, 16_000),
            (16_000, 0),
            (16_000, 1_000_001),
            (999_983, 1_000_000),
        ] {
            let err = Resampler::new(from, to).unwrap_err();
            assert!(matches!(err, ChannelError::Resample { .. }), "{err:?}");
            assert!(err.to_string().contains(&from.to_string()), "{err}");
        }
    }

    #[test]
    fn message_resampler_has_no_fractional_lag() {
        // A 100 Hz sine's phase after resampling gives the residual lag to a
        // thousandth of a sample; rubato's own `output_delay` is half a
        // sample off for some of these block sizes.
        let pairs = [
            (44_100, 48_000),
            (48_000, 44_100),
            (16_000, 48_000),
            (48_000, 16_000),
            (8_000, 11_025),
            (11_025, 8_000),
            (22_050, 16_000),
            (3, 2),
        ];
        for (from, to) in pairs {
            let f = f64::from(from.min(to)) / 40.0;
            let x = sine(20_000, f, f64::from(from), 1.0);
            let y = resample_all(&x, from, to).unwrap();
            let w = std::f64::consts::TAU * f / f64::from(to);
            // Least squares y ~ a sin(wi) + b cos(wi) over the middle half.
            let (mut ss, mut sc, mut cc, mut ys, mut yc) = (0.0, 0.0, 0.0, 0.0, 0.0);
            let m = y.len();
            for (i, v) in y.iter().enumerate().take(3 * m / 4).skip(m / 4) {
                let (si, ci) = (w * i as f64).sin_cos();
                (ss, sc, cc) = (ss + si * si, sc + si * ci, cc + ci * ci);
                (ys, yc) = (ys + v * si, yc + v * ci);
            }
            let det = ss * cc - sc * sc;
            let (a, b) = ((ys * cc - yc * sc) / det, (yc * ss - ys * sc) / det);
            let lag = -b.atan2(a) / w;
            assert!(lag.abs() < 1e-3, "{from}->{to}: lag {lag} output samples");
        }
    }
}
