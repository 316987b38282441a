//! The message: reading the audio a transmitter hides, writing the audio a
//! receiver recovers, and changing its sample rate to the simulation's.
//!
//! - [`MessageReader`] streams a WAV file (or any `Read + Seek`: bytes in
//!   memory) of any common PCM layout (8/16/24/32-bit integer, 24-bit in 3-
//!   or 4-byte containers, or 32-bit float, plain or
//!   `WAVE_FORMAT_EXTENSIBLE`, 1..=32 channels) as mono `f64` in `[-1, 1]`.
//!   hound parses the format and decodes the samples; every size in the
//!   header is checked against the input's length, and the format against
//!   the limits below, before anything is allocated or read.
//!   [`read_message`] ([`read_message_from`]) reads a whole file (input).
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
//! The code: `message/mod.rs` holds the limits, [`WavInfo`] and the sample
//! encodings shared by `reader.rs` ([`MessageReader`], [`read_message`], the
//! RIFF walk and the checks around hound) and `writer.rs` ([`MessageWriter`] and the header it
//! writes); `resample.rs` holds [`Resampler`] and [`resample_all`]; `tests.rs`
//! the unit tests.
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

mod reader;
mod resample;
#[cfg(test)]
mod tests;
mod writer;

pub use reader::{MessageReader, read_message, read_message_from};
pub use resample::{Resampler, resample_all};
pub use writer::MessageWriter;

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
/// Largest factor between the two rates the [`Resampler`] converts (up or
/// down): its buffers hold about 1024 input frames' worth of output, so
/// this bounds them at about 2 MB of samples (8 kHz speech at a 1 MHz
/// simulation rate is 125 times: a header claiming it would otherwise
/// make the receiver allocate gigabytes before any sample arrives).
pub const MAX_RESAMPLE_FACTOR: u32 = 256;

/// Whether `from_hz -> to_hz` is within [`MAX_RESAMPLE_FACTOR`] (both
/// positive).
pub fn resample_factor_ok(from_hz: u32, to_hz: u32) -> bool {
    let (lo, hi) = (from_hz.min(to_hz) as u64, from_hz.max(to_hz) as u64);
    lo > 0 && hi <= lo * MAX_RESAMPLE_FACTOR as u64
}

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

/// The sample format of a message WAV (what [`MessageWriter`] writes),
/// and the values a reader gets back from it: a receiver scores exactly
/// what it wrote by passing its samples through
/// [`SampleFormat::as_written`], which runs the writer's own encoder and
/// the reader's decoder.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SampleFormat(Encoding);

impl SampleFormat {
    /// `bits`/`float` as in [`WavInfo`]; `None` for a format the writer
    /// cannot write.
    pub fn new(bits: u16, float: bool) -> Option<SampleFormat> {
        Encoding::from_bits(bits, float).map(SampleFormat)
    }

    /// Appends to `out` the values a reader of the written file gets for
    /// `x` (clamped and rounded to an integer code, or rounded to f32;
    /// NaN as 0); returns how many had to be clipped (or were NaN), as
    /// [`MessageWriter::clipped`] counts them.
    pub fn as_written(self, x: &[f64], out: &mut Vec<f64>) -> u64 {
        let w = self.0.width();
        let mut bytes = Vec::with_capacity(w);
        let mut clipped = 0;
        out.reserve(x.len());
        for &v in x {
            bytes.clear();
            clipped += u64::from(self.0.encode(v, &mut bytes));
            out.push(self.0.decode(&bytes));
        }
        clipped
    }

    /// In words: `16-bit integer PCM`, `32-bit float`.
    pub fn describe(self) -> String {
        match self.0 {
            Encoding::F32 => "32-bit float".into(),
            e => format!("{}-bit integer PCM", e.width() * 8),
        }
    }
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

    /// One little-endian sample (`b.len() == width`): integers to
    /// `[-1, 1)`, floats as they are (a float WAV may legally exceed full
    /// scale; a non-finite one is the reader's to refuse).
    #[inline]
    fn decode(self, b: &[u8]) -> f64 {
        match self {
            Encoding::U8 => (f64::from(b[0]) - 128.0) / 128.0,
            Encoding::I16 => f64::from(i16::from_le_bytes([b[0], b[1]])) / 32768.0,
            Encoding::I24 => f64::from(i32::from_le_bytes([0, b[0], b[1], b[2]]) >> 8) / 8388608.0,
            Encoding::I32 => f64::from(i32::from_le_bytes([b[0], b[1], b[2], b[3]])) / 2147483648.0,
            Encoding::F32 => f64::from(f32::from_le_bytes([b[0], b[1], b[2], b[3]])),
        }
    }

    /// Appends one sample: for integer formats clamped to `[-1, 1]` and
    /// rounded to the nearest code, for float as it is (beyond full scale
    /// too, as a float WAV may be); NaN is written as 0. Returns whether
    /// the sample had to be clipped (or was NaN).
    #[inline]
    fn encode(self, x: f64, out: &mut Vec<u8>) -> bool {
        if self == Encoding::F32 {
            let finite = x.is_finite() && (x as f32).is_finite();
            let v = if finite {
                x as f32
            } else if x.is_nan() {
                0.0
            } else {
                x.signum() as f32 * f32::MAX
            };
            out.extend_from_slice(&v.to_le_bytes());
            return !finite;
        }
        let clipped = !(-1.0..=1.0).contains(&x);
        let x = if x.is_nan() { 0.0 } else { x.clamp(-1.0, 1.0) };
        // `x * 2^(bits-1)` rounds into [-2^(bits-1), 2^(bits-1)]; only +1.0
        // lands one past the top code, hence the upper clamp.
        let q = |scale: f64| (x * scale).round().min(scale - 1.0);
        match self {
            Encoding::U8 => out.push((q(128.0) as i16 + 128) as u8),
            Encoding::I16 => out.extend_from_slice(&(q(32768.0) as i16).to_le_bytes()),
            Encoding::I24 => out.extend_from_slice(&(q(8388608.0) as i32).to_le_bytes()[..3]),
            Encoding::I32 => out.extend_from_slice(&(q(2147483648.0) as i32).to_le_bytes()),
            Encoding::F32 => unreachable!("written above"),
        }
        clipped
    }
}
