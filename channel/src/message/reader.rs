//! Reading a message WAV: [`MessageReader`] (streaming, downmixed to mono)
//! and [`read_message`] (a whole file), with the RIFF walk to the `data`
//! chunk and the `fmt ` chunk parsing that validate a file before anything
//! large is allocated.

use std::fs::File;
use std::io::{self, BufReader, Read, Seek};
use std::path::{Path, PathBuf};

use super::{
    Encoding, MAX_CHANNELS, MAX_MESSAGE_FRAMES, MAX_SAMPLE_RATE, SUBTYPE_TAIL, TAG_EXTENSIBLE,
    TAG_FLOAT, TAG_PCM, WavInfo,
};
use crate::error::ChannelError;
use crate::riff::{self, Chunks};

/// Frames decoded per underlying read, bounding the raw buffer to
/// `READ_CHUNK_FRAMES * 32 channels * 4 bytes` = 1 MiB.
const READ_CHUNK_FRAMES: usize = 8192;
/// Largest `fmt ` chunk accepted (WAVE_FORMAT_EXTENSIBLE is 40 bytes).
const MAX_FMT_LEN: u32 = 64;

/// Data-chunk lengths that mean "until the end of the file" (a WAV written
/// to a pipe).
pub const STREAMED_DATA_LEN: [u32; 3] = [0, 0x7FFF_F000, u32::MAX];

/// Streaming reader of a message WAV: PCM 8/16/24/32-bit integer or 32-bit
/// float, 1..=32 channels, any rate in 1..=1_000_000 Hz; downmixes to mono
/// (mean of channels) and normalises to [-1, 1] (i16 / 32768, etc.; float
/// samples are read as they are, beyond full scale too; a NaN or infinite
/// sample is an error naming it).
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
            if enc == Encoding::F32
                && let Some(i) = self
                    .raw
                    .chunks_exact(width)
                    .position(|b| !enc.decode(b).is_finite())
            {
                let frame = self.info.frames - self.frames_left + (i / channels) as u64;
                return Err(ChannelError::BadMessage {
                    path: self.path.clone(),
                    why: format!(
                        "sample {frame} (channel {}) is {}: not a usable message",
                        i % channels,
                        enc.decode(&self.raw[i * width..(i + 1) * width])
                    ),
                });
            }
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
                info.frames = len / u64::from(block_align);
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
