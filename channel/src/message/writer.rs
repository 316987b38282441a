//! Writing a message WAV: [`MessageWriter`] streams mono samples to a
//! temporary file beside the destination and renames it into place on
//! [`MessageWriter::finish`]; `header_bytes` lays out the RIFF header it
//! patches.

use std::io::{self, BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use tempfile::NamedTempFile;

use super::{
    Encoding, MAX_SAMPLE_RATE, SUBTYPE_TAIL, SampleFormat, TAG_EXTENSIBLE, TAG_FLOAT, TAG_PCM,
};
use crate::error::ChannelError;

/// Samples encoded per underlying write.
const WRITE_CHUNK_FRAMES: usize = 16384;

/// Streaming mono WAV writer: writes to a temporary file in the
/// destination's directory and renames into place on `finish`; refuses an
/// existing destination unless `force`; dropping it without `finish` leaves
/// no file. `bits`/`float` as in [`WavInfo`](super::WavInfo) (8/16/24/32
/// int, 32 float); integer formats clamp to [-1, 1] and round, float keeps
/// values beyond full scale; NaN is written as 0. [`MessageWriter::clipped`]
/// counts the samples that had to be changed.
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
    clipped: u64,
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
            clipped: 0,
        })
    }

    /// The format it writes (see [`SampleFormat::as_written`]).
    pub fn format(&self) -> SampleFormat {
        SampleFormat(self.encoding)
    }

    /// Samples clipped to full scale (or NaN written as 0) so far.
    pub fn clipped(&self) -> u64 {
        self.clipped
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
                self.clipped += u64::from(self.encoding.encode(x, &mut self.scratch));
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
        let path = self.path.clone();
        self.finish_as(&path)
    }

    /// [`MessageWriter::finish`] under another name in the same folder
    /// (for example `NAME.failed.wav` for a reception kept although it
    /// failed). Dropping the writer instead leaves nothing behind.
    pub fn finish_as(self, path: &Path) -> Result<u64, ChannelError> {
        let MessageWriter {
            path: _,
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
            path: path.to_path_buf(),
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
        crate::atomic::persist(tmp, path, force)?;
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

#[cfg(test)]
mod tests {
    use super::super::MessageReader;
    use super::*;

    /// What [`SampleFormat::as_written`] says a file holds is what a reader
    /// reads back from the writer's file, bit for bit, in every format,
    /// beyond full scale and for NaN too; and it counts the same clips.
    #[test]
    fn as_written_is_what_the_file_holds() {
        let mut x: Vec<f64> = (0..3000)
            .map(|i| 1.3 * (i as f64 * 0.0371).sin() + 1e-7 * (i as f64).cos())
            .collect();
        x.extend([f64::NAN, 1.0, -1.0, 0.5 / 32768.0, 1e40]);
        let dir = tempfile::tempdir().unwrap();
        for (bits, float) in [
            (8, false),
            (16, false),
            (24, false),
            (32, false),
            (32, true),
        ] {
            let path = dir.path().join(format!("m-{bits}-{float}.wav"));
            let mut w = MessageWriter::create(&path, 8000, bits, float, false).unwrap();
            let f = w.format();
            assert_eq!(Some(f), SampleFormat::new(bits, float));
            for piece in x.chunks(1001) {
                w.write(piece).unwrap();
            }
            let clipped = w.clipped();
            w.finish().unwrap();
            let mut want = Vec::new();
            assert_eq!(f.as_written(&x, &mut want), clipped, "{bits} {float}");
            let mut r = MessageReader::open(&path).unwrap();
            let mut got = Vec::new();
            while r.read_mono(&mut got, 700).unwrap() > 0 {}
            assert_eq!(got.len(), want.len());
            for (i, (g, w)) in got.iter().zip(&want).enumerate() {
                assert_eq!(g.to_bits(), w.to_bits(), "{bits}-bit {float}, sample {i}");
            }
            // and it is not the identity: the format changed something
            assert!(got.iter().zip(&x).any(|(g, x)| g != x));
        }
        assert_eq!(
            SampleFormat::new(16, false).unwrap().describe(),
            "16-bit integer PCM"
        );
        assert_eq!(
            SampleFormat::new(32, true).unwrap().describe(),
            "32-bit float"
        );
        assert_eq!(SampleFormat::new(12, false), None);
    }
}
