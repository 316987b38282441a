//! Reading a message WAV: [`MessageReader`] (streaming, downmixed to mono)
//! and [`read_message`] / [`read_message_from`] (a whole file).
//!
//! hound (the crate the design names) parses the `fmt ` chunk and decodes
//! the samples. Around it, the project's bounds: the RIFF walk to the
//! `data` chunk ([`crate::riff::Chunks`]) checks every chunk size against
//! the input's real length before anything is allocated or read, the
//! format is held to [`MAX_CHANNELS`], [`MAX_SAMPLE_RATE`] and the sample
//! layouts the writer can write back, and the data length (hound's `len()`
//! comes from it) is checked against the input and [`MAX_MESSAGE_FRAMES`].
//! hound then reads a header rebuilt from the checked `fmt ` body and the
//! checked length, followed by the input from its first sample: a streamed
//! WAV's length marker, odd chunks' pad bytes and a trailing partial frame
//! never reach it.

use std::fmt;
use std::fs::File;
use std::io::{self, BufReader, Chain, Cursor, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use super::{MAX_CHANNELS, MAX_MESSAGE_FRAMES, MAX_SAMPLE_RATE, SUBTYPE_TAIL, WavInfo};
use super::{TAG_EXTENSIBLE, TAG_FLOAT, TAG_PCM};
use crate::error::ChannelError;
use crate::riff::Chunks;

/// Frames decoded per batch, bounding the sample buffer to
/// `READ_CHUNK_FRAMES * 32 channels` values.
const READ_CHUNK_FRAMES: usize = 8192;
/// Largest `fmt ` chunk accepted (WAVE_FORMAT_EXTENSIBLE is 40 bytes).
const MAX_FMT_LEN: u32 = 64;

/// Data-chunk lengths that mean "until the end of the file" (a WAV written
/// to a pipe).
pub const STREAMED_DATA_LEN: [u32; 3] = [0, 0x7FFF_F000, u32::MAX];

/// What hound reads from: the rebuilt header, then the input.
type Decoded<R> = hound::WavReader<Chain<Cursor<Vec<u8>>, Input<R>>>;

/// Streaming reader of a message WAV from a file ([`MessageReader::open`])
/// or any `Read + Seek` ([`MessageReader::from_reader`]): PCM 8/16/24/32-bit
/// integer (24-bit in 3- or 4-byte containers) or 32-bit float, plain or
/// `WAVE_FORMAT_EXTENSIBLE`, 1..=32 channels, any rate in 1..=1_000_000 Hz;
/// downmixes to mono (mean of channels) and normalises to [-1, 1] (i16 /
/// 32768, etc.; float samples are read as they are, beyond full scale too;
/// a NaN or infinite sample is an error naming it).
pub struct MessageReader<R = BufReader<File>> {
    name: PathBuf,
    wav: Decoded<R>,
    info: WavInfo,
    block_align: u16,
    frames_left: u64,
    samples: Vec<f64>,
}

impl<R> fmt::Debug for MessageReader<R> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("MessageReader")
            .field("name", &self.name)
            .field("info", &self.info)
            .field("frames_left", &self.frames_left)
            .finish_non_exhaustive()
    }
}

impl MessageReader<BufReader<File>> {
    /// Opens a file: [`MessageReader::from_reader`] on it, buffered.
    pub fn open(path: &Path) -> Result<MessageReader<BufReader<File>>, ChannelError> {
        let file = File::open(path).map_err(|source| ChannelError::File {
            path: path.to_path_buf(),
            source,
        })?;
        MessageReader::from_reader(BufReader::with_capacity(64 * 1024, file), path)
    }
}

impl<R: Read + Seek> MessageReader<R> {
    /// Reads the header of the WAV that starts at `input`'s position and
    /// ends at its end; `name` (a path, or e.g. `<stdin>`) is what errors
    /// call it.
    ///
    /// Validates before allocating anything sized from the header: not a
    /// WAV / not RIFF, truncated (data chunk declares more than the input
    /// holds), empty (0 frames), absurd header sizes, unsupported format
    /// (e.g. 64-bit float, A-law, 12-bit) — each a `ChannelError` naming
    /// `name` and the value. Frames above [`MAX_MESSAGE_FRAMES`] (2^32)
    /// rejected.
    pub fn from_reader(
        mut input: R,
        name: impl Into<PathBuf>,
    ) -> Result<MessageReader<R>, ChannelError> {
        let name = name.into();
        let found = input_len(&mut input).and_then(|len| walk(&mut input, len));
        let layout = match found {
            Ok(Ok(layout)) => layout,
            Ok(Err(Problem::Bad(why))) => return Err(ChannelError::BadMessage { path: name, why }),
            Ok(Err(Problem::Truncated {
                declared,
                available,
            })) => {
                return Err(ChannelError::TruncatedWav {
                    path: name,
                    declared,
                    available,
                });
            }
            Err(source) => return Err(ChannelError::File { path: name, source }),
        };
        let Layout {
            fmt,
            info,
            data_len,
        } = layout;
        // `input` stands at the first sample.
        let header = Cursor::new(rebuilt_header(&fmt.body, data_len));
        let wav = match hound::WavReader::new(header.chain(Input(input))) {
            Ok(wav) => wav,
            Err(e) => {
                return Err(ChannelError::BadMessage {
                    path: name,
                    why: format!("the WAV decoder refuses the checked header: {e}"),
                });
            }
        };
        let samples = info.frames * u64::from(info.channels);
        if u64::from(wav.len()) != samples {
            return Err(ChannelError::BadMessage {
                path: name,
                why: format!(
                    "the WAV decoder reads {} samples where the header gives {samples}",
                    wav.len()
                ),
            });
        }
        Ok(MessageReader {
            name,
            wav,
            info,
            block_align: fmt.block_align,
            frames_left: info.frames,
            samples: Vec::new(),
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
        let mut done = 0usize;
        while done < max_frames && self.frames_left > 0 {
            let n = (max_frames - done)
                .min(READ_CHUNK_FRAMES)
                .min(usize::try_from(self.frames_left).unwrap_or(usize::MAX));
            let first_frame = self.info.frames - self.frames_left;
            self.decode(n * channels)
                .map_err(|e| self.read_error(e, first_frame))?;
            if self.info.float
                && let Some(i) = self.samples.iter().position(|v| !v.is_finite())
            {
                let frame = first_frame + (i / channels) as u64;
                return Err(ChannelError::BadMessage {
                    path: self.name.clone(),
                    why: format!(
                        "sample {frame} (channel {}) is {}: not a usable message",
                        i % channels,
                        self.samples[i]
                    ),
                });
            }
            out.reserve(n);
            if channels == 1 {
                out.extend_from_slice(&self.samples);
            } else {
                let k = channels as f64;
                out.extend(
                    self.samples
                        .chunks_exact(channels)
                        .map(|frame| frame.iter().sum::<f64>() / k),
                );
            }
            self.frames_left -= n as u64;
            done += n;
        }
        Ok(done)
    }

    /// Replaces `self.samples` with the next `count` samples (interleaved),
    /// normalised as `Encoding::decode` does it.
    fn decode(&mut self, count: usize) -> Result<(), hound::Error> {
        self.samples.clear();
        self.samples.reserve(count);
        if self.info.float {
            for s in self.wav.samples::<f32>().take(count) {
                self.samples.push(f64::from(s?));
            }
        } else {
            let scale = f64::from(1u32 << (self.info.bits - 1));
            for s in self.wav.samples::<i32>().take(count) {
                self.samples.push(f64::from(s?) / scale);
            }
        }
        if self.samples.len() < count {
            // `from_reader` checked hound's length against the header's.
            return Err(hound::Error::IoError(io::ErrorKind::UnexpectedEof.into()));
        }
        Ok(())
    }

    fn read_error(&self, e: hound::Error, first_frame: u64) -> ChannelError {
        let frame_bytes = u64::from(self.block_align);
        match e {
            // The input shrank after `from_reader` checked its length.
            hound::Error::IoError(e) if e.kind() == io::ErrorKind::UnexpectedEof => {
                ChannelError::TruncatedWav {
                    path: self.name.clone(),
                    declared: self.info.frames * frame_bytes,
                    available: first_frame * frame_bytes,
                }
            }
            hound::Error::IoError(source) => ChannelError::File {
                path: self.name.clone(),
                source,
            },
            e => ChannelError::BadMessage {
                path: self.name.clone(),
                why: format!("decoding from frame {first_frame}: {e}"),
            },
        }
    }
}

/// Whole file at once (convenience; bounded by [`MAX_MESSAGE_FRAMES`] and
/// the file's size).
pub fn read_message(path: &Path) -> Result<(WavInfo, Vec<f64>), ChannelError> {
    read_all(MessageReader::open(path)?)
}

/// [`read_message`] from any `Read + Seek` (e.g. a `Cursor` over bytes in
/// memory); `name` is what errors call it.
pub fn read_message_from<R: Read + Seek>(
    input: R,
    name: impl Into<PathBuf>,
) -> Result<(WavInfo, Vec<f64>), ChannelError> {
    read_all(MessageReader::from_reader(input, name)?)
}

fn read_all<R: Read + Seek>(mut r: MessageReader<R>) -> Result<(WavInfo, Vec<f64>), ChannelError> {
    let info = r.info();
    // `from_reader` proved the frames are in the input, so this is bounded
    // by its size.
    let frames = usize::try_from(info.frames).map_err(|_| ChannelError::BadMessage {
        path: r.name.clone(),
        why: format!(
            "{} frames do not fit in memory on this platform",
            info.frames
        ),
    })?;
    let mut out = Vec::with_capacity(frames);
    while r.read_mono(&mut out, READ_CHUNK_FRAMES * 16)? > 0 {}
    Ok((info, out))
}

/// The input, whose end before the checked length (a file that shrank
/// while read) is an `UnexpectedEof` error rather than hound's
/// "Failed to read enough bytes".
struct Input<R>(R);

impl<R: Read> Read for Input<R> {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        loop {
            match self.0.read(buf) {
                Ok(0) if !buf.is_empty() => return Err(io::ErrorKind::UnexpectedEof.into()),
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                r => return r,
            }
        }
    }
}

/// Bytes from `r`'s position to its end; `r` is left where it was.
fn input_len<R: Seek>(r: &mut R) -> io::Result<u64> {
    let start = r.stream_position()?;
    let end = r.seek(SeekFrom::End(0))?;
    r.seek(SeekFrom::Start(start))?;
    Ok(end.saturating_sub(start))
}

enum Problem {
    Bad(String),
    Truncated { declared: u64, available: u64 },
}

/// A `fmt ` chunk hound reads and the project accepts.
struct Fmt {
    body: Vec<u8>,
    /// Without frames.
    info: WavInfo,
    block_align: u16,
}

struct Layout {
    fmt: Fmt,
    info: WavInfo,
    /// Whole frames, within the input.
    data_len: u32,
}

fn bad<T>(why: String) -> io::Result<Result<T, Problem>> {
    Ok(Err(Problem::Bad(why)))
}

/// Walks the chunks up to `data`, checking the `fmt ` chunk on the way, and
/// leaves `r` at the first sample. The outer `io::Result` is for read
/// failures; the inner error says why the input is unusable.
fn walk<R: Read + Seek>(r: &mut R, input_len: u64) -> io::Result<Result<Layout, Problem>> {
    let mut chunks = Chunks::new(r, input_len);
    let mut fmt: Option<Fmt> = None;
    loop {
        let chunk = match chunks.next_chunk()? {
            Ok(chunk) => chunk,
            Err(why) => return bad(why),
        };
        let len = chunk.len;
        match &chunk.id {
            b"data" => {
                let Some(fmt) = fmt else {
                    return bad("data chunk before the fmt chunk".into());
                };
                // A streamed WAV (sox or ffmpeg writing to a pipe) cannot
                // patch its sizes and writes a marker instead: 0xFFFFFFFF
                // (ffmpeg), 0x7FFFF000 (sox) or 0. It means "to the end of
                // the file", whose length is known here. Any other length
                // beyond the file is a truncated file.
                let streamed = STREAMED_DATA_LEN.contains(&len) && chunk.available > 0;
                let len = if streamed {
                    chunk.available
                } else {
                    u64::from(len)
                };
                if len > chunk.available {
                    return Ok(Err(Problem::Truncated {
                        declared: len,
                        available: chunk.available,
                    }));
                }
                // A trailing partial frame is ignored, as players do.
                let align = u64::from(fmt.block_align);
                let mut info = fmt.info;
                info.frames = len / align;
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
                let Ok(data_len) = u32::try_from(info.frames * align) else {
                    return bad(format!(
                        "{len} bytes of streamed audio exceed the 4 GiB a WAV data chunk holds"
                    ));
                };
                return Ok(Ok(Layout {
                    fmt,
                    info,
                    data_len,
                }));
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
                match check_fmt(body) {
                    Ok(f) => fmt = Some(f),
                    Err(why) => return bad(why),
                }
            }
            _ => {}
        }
    }
}

/// A RIFF/WAVE header of the `fmt ` chunk `fmt` (as it was in the file, no
/// pad byte: hound expects none) and a `data` chunk of `data_len` bytes.
fn rebuilt_header(fmt: &[u8], data_len: u32) -> Vec<u8> {
    let fmt_len = fmt.len() as u32; // at most MAX_FMT_LEN
    let riff_len = (4 + 8 + fmt_len + 8).saturating_add(data_len);
    let mut h = Vec::with_capacity(28 + fmt.len());
    h.extend_from_slice(b"RIFF");
    h.extend_from_slice(&riff_len.to_le_bytes());
    h.extend_from_slice(b"WAVEfmt ");
    h.extend_from_slice(&fmt_len.to_le_bytes());
    h.extend_from_slice(fmt);
    h.extend_from_slice(b"data");
    h.extend_from_slice(&data_len.to_le_bytes());
    h
}

/// The `fmt ` body (16..=64 bytes) as hound reads it, held to the
/// project's limits and the sample layouts `Encoding`
/// knows. Every refusal names the value.
fn check_fmt(body: Vec<u8>) -> Result<Fmt, String> {
    let spec = match hound::WavReader::new(Cursor::new(rebuilt_header(&body, 0))) {
        Ok(wav) => wav.spec(),
        Err(e) => return Err(explain_refusal(&body, &e)),
    };
    let u16_at = |i: usize| u16::from_le_bytes([body[i], body[i + 1]]);
    let (channels, sample_rate) = (spec.channels, spec.sample_rate);
    let (bits, container_bits) = (spec.bits_per_sample, u16_at(14));
    let block_align = u16_at(12);
    let float = spec.sample_format == hound::SampleFormat::Float;
    supported(bits, float)?;
    if bits > container_bits {
        return Err(format!(
            "{bits} valid bits in a {container_bits}-bit container"
        ));
    }
    limits(channels, sample_rate)?;
    aligned(block_align, channels, bits)?;
    let info = WavInfo {
        sample_rate,
        channels,
        bits,
        float,
        frames: 0,
    };
    Ok(Fmt {
        body,
        info,
        block_align,
    })
}

/// Whether `Encoding` has `bits`/`float`.
fn supported(bits: u16, float: bool) -> Result<(), String> {
    match (float, bits) {
        (false, 8 | 16 | 24 | 32) | (true, 32) => Ok(()),
        (false, _) => Err(format!(
            "{bits}-bit integer PCM is not supported (use 8, 16, 24 or 32 bits, e.g. `sox in.wav -b 16 out.wav`)"
        )),
        (true, _) => Err(format!(
            "{bits}-bit float is not supported (use 32-bit float or 16-bit PCM, e.g. `sox in.wav -b 16 out.wav`)"
        )),
    }
}

fn limits(channels: u16, sample_rate: u32) -> Result<(), String> {
    if channels == 0 || channels > MAX_CHANNELS {
        return Err(format!("{channels} channels (expected 1..={MAX_CHANNELS})"));
    }
    if sample_rate == 0 || sample_rate > MAX_SAMPLE_RATE {
        return Err(format!(
            "sample rate {sample_rate} Hz (expected 1..={MAX_SAMPLE_RATE})"
        ));
    }
    Ok(())
}

/// A frame is `channels` samples of `bits / 8` bytes, or of 4 bytes for
/// 24 bits (24-bit samples in 4-byte containers, as `arecord -f S24_LE`
/// writes them).
fn aligned(block_align: u16, channels: u16, bits: u16) -> Result<(), String> {
    let want = u32::from(channels) * u32::from(bits / 8);
    let padded = u32::from(channels) * 4;
    if u32::from(block_align) == want || (bits == 24 && u32::from(block_align) == padded) {
        return Ok(());
    }
    let or = if bits == 24 {
        format!(", or {padded} in 4-byte containers")
    } else {
        String::new()
    };
    Err(format!(
        "block align {block_align} bytes disagrees with {channels} channels of {bits} bits ({want} bytes{or})"
    ))
}

/// Why hound refuses a `fmt ` body, naming the value where the fields say
/// it; hound's own reason otherwise.
fn explain_refusal(b: &[u8], e: &hound::Error) -> String {
    let u16_at = |i: usize| u16::from_le_bytes([b[i], b[i + 1]]);
    let u32_at = |i: usize| u32::from_le_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
    let mut tag = u16_at(0);
    let channels = u16_at(2);
    let sample_rate = u32_at(4);
    let byte_rate = u32_at(8);
    let block_align = u16_at(12);
    let mut bits = u16_at(14);
    let named = (|| {
        if tag == TAG_EXTENSIBLE {
            if b.len() < 40 {
                return Err(format!(
                    "WAVE_FORMAT_EXTENSIBLE fmt chunk of {} bytes is too short (needs 40)",
                    b.len()
                ));
            }
            if u16_at(16) != 22 {
                return Err(format!(
                    "WAVE_FORMAT_EXTENSIBLE extension of {} bytes (needs 22)",
                    u16_at(16)
                ));
            }
            if b[26..40] != SUBTYPE_TAIL {
                return Err("WAVE_FORMAT_EXTENSIBLE with a non-standard sub-format GUID".into());
            }
            tag = u16_at(24);
            bits = match u16_at(18) {
                0 => bits,
                valid => valid,
            };
        }
        match tag {
            TAG_PCM => supported(bits, false)?,
            TAG_FLOAT => supported(bits, true)?,
            _ => {
                return Err(format!(
                    "format tag {tag} ({}) is not supported; convert to PCM or 32-bit float, e.g. `sox in.wav -e signed -b 16 out.wav`",
                    tag_name(tag)
                ));
            }
        }
        limits(channels, sample_rate)?;
        aligned(block_align, channels, bits)?;
        let want = u64::from(block_align) * u64::from(sample_rate);
        if u64::from(byte_rate) != want {
            return Err(format!(
                "byte rate {byte_rate} disagrees with {block_align}-byte frames at {sample_rate} Hz ({want})"
            ));
        }
        Ok(())
    })();
    match named {
        Err(why) => why,
        Ok(()) => format!("fmt chunk of {} bytes refused: {e}", b.len()),
    }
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
