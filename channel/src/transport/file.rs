//! WAV file transport: a stereo WAV (left = sync, right = masked) with the
//! stream's Header frame in a chunk of its own.
//!
//! # File layout
//!
//! ```text
//! RIFF <size> WAVE
//!   fmt  16 bytes (PCM, 16-bit)   or 18 bytes (IEEE float, 32-bit, cbSize 0)
//!   fact 4 bytes: frames per channel            (float files only)
//!   cmsk the encoded Header frame (CMSK prefix + payload), padded to even
//!   data interleaved little-endian samples: sync, masked, sync, masked, ...
//!   csum CRC-32 of the cmsk chunk and of every 4096-pair data block
//!        (see [`super::checksum`])
//! ```
//!
//! `WireFormat::Pcm16` writes 16-bit PCM codes from
//! [`pcm16_quantize`] (sync around 0, masked around `masked_center`) with the header's
//! scales; `WireFormat::F32` writes 32-bit float. `F64` has no widely
//! readable WAV form and is refused. The sample rate in `fmt ` is
//! `Header::sample_rate`. Readers that don't know `cmsk` (hound, sox) skip
//! it, as RIFF requires.
//!
//! The writer streams to a temporary file in the target directory and
//! renames it into place on `finish`, so no half-written output remains; it
//! refuses to replace an existing file unless forced. The reader validates
//! every size against the file length before allocating, checks the header
//! chunk against its checksum before trusting a field of it, yields the
//! Header, Data frames of at most [`FILE_FRAME_PAIRS`] pairs (each checked
//! against its block's checksum: [`FileReceiver::integrity`] says what
//! failed, to the sample), and a synthesised End whose CRC covers exactly
//! the values it yielded. The writer knows the file's size from the header
//! and refuses one beyond the 4 GiB RIFF limit before writing a sample.
//!
//! File I/O here is blocking std I/O in bounded chunks; a caller that
//! cares can run it under `spawn_blocking`.

use std::fs::File;
use std::io::{self, BufReader, BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use bytes::BytesMut;
use tempfile::NamedTempFile;

use crate::error::ChannelError;
use crate::frame::{
    Crc, Data, End, Frame, Header, MAX_FRAME_BYTES, PREFIX_LEN, SampleKind, WireFormat,
    pcm16_quantize, pcm16_value,
};
use crate::riff::{self, Chunks};
use crate::transport::checksum::{self, BlockCrcs, CSUM_CHUNK, CSUM_FIXED, FileIntegrity};

/// Pairs per Data frame yielded by the reader.
pub const FILE_FRAME_PAIRS: usize = 4096;
/// Name of the chunk holding the Header frame.
pub const CMSK_CHUNK: [u8; 4] = *b"cmsk";

const FMT_PCM: u16 = 1;
const FMT_FLOAT: u16 = 3;

/// Writes one stream to a WAV file.
#[derive(Debug)]
pub struct FileSender {
    path: PathBuf,
    force: bool,
    out: Option<BufWriter<NamedTempFile>>,
    wire: Option<WireFormat>,
    riff_len_at: u64,
    fact_at: Option<u64>,
    data_len_at: u64,
    data_bytes: u64,
    bytes_per_pair: u64,
    scratch: Vec<u8>,
    header_crc: u32,
    blocks: Option<BlockCrcs>,
}

/// Bytes of the `csum` chunk (header included) for `pairs` sample pairs.
fn csum_chunk_bytes(pairs: u64) -> u64 {
    8 + CSUM_FIXED as u64 + 4 * pairs.div_ceil(FILE_FRAME_PAIRS as u64)
}

impl FileSender {
    /// Prepares to write `path`. Fails now if the file exists and `force`
    /// is false (checked again, race-free, on `finish`).
    pub fn create(path: &Path, force: bool) -> Result<FileSender, ChannelError> {
        let tmp = crate::atomic::part_file(path, force)?;
        Ok(FileSender {
            path: path.to_path_buf(),
            force,
            out: Some(BufWriter::with_capacity(256 * 1024, tmp)),
            wire: None,
            riff_len_at: 4,
            fact_at: None,
            data_len_at: 0,
            data_bytes: 0,
            bytes_per_pair: 0,
            scratch: Vec::new(),
            header_crc: 0,
            blocks: None,
        })
    }

    /// The RIFF size field's value for a file of `pairs` pairs, which must
    /// fit in a u32.
    fn riff_size(&self, pairs: u64) -> u64 {
        self.data_len_at + 4 + pairs * self.bytes_per_pair + csum_chunk_bytes(pairs) - 8
    }

    /// Writes the Header (first, exactly once) or Data; End is accepted and
    /// ignored, since the reader recomputes totals from the file itself.
    pub fn send(&mut self, frame: &Frame) -> Result<(), ChannelError> {
        frame.validate()?;
        let res = match frame {
            Frame::Header(h) => self.write_header(h),
            Frame::Data(d) => self.write_data(d),
            Frame::End(_) => Ok(Ok(())),
        };
        res.unwrap_or_else(|e| Err(self.file_err(e)))
    }

    /// Patches the RIFF sizes and renames the file into place.
    pub fn finish(mut self) -> Result<(), ChannelError> {
        if self.wire.is_none() {
            return Err(ChannelError::OutOfOrder {
                what: "finish called before any Header frame was sent".into(),
            });
        }
        let out = self.out.take().expect("open until finish");
        let tmp = self.patch(out).map_err(|e| self.file_err(e))?;
        crate::atomic::persist(tmp, &self.path, self.force)
    }

    fn file_err(&self, source: io::Error) -> ChannelError {
        ChannelError::File {
            path: self.path.clone(),
            source,
        }
    }

    fn write_header(&mut self, h: &Header) -> io::Result<Result<(), ChannelError>> {
        if self.wire.is_some() {
            return Ok(Err(ChannelError::OutOfOrder {
                what: "a second Header frame for the same WAV file".into(),
            }));
        }
        let (tag, bits) = match h.wire {
            WireFormat::Pcm16 { .. } => (FMT_PCM, 16u16),
            WireFormat::F32 => (FMT_FLOAT, 32),
            WireFormat::F64 => {
                return Ok(Err(ChannelError::Unsupported {
                    transport: "a WAV file",
                    what: "the F64 wire format (use F32 or Pcm16 for files, F64 over TCP/UDP)"
                        .into(),
                }));
            }
        };
        let mut cmsk = BytesMut::new();
        Frame::Header(h.clone()).encode(&mut cmsk);
        let block = 2 * (bits / 8);
        let out = self.out.as_mut().expect("open");
        let mut pos = 0u64;
        let mut put = |out: &mut BufWriter<NamedTempFile>, b: &[u8]| -> io::Result<u64> {
            out.write_all(b)?;
            let at = pos;
            pos += b.len() as u64;
            Ok(at)
        };
        put(out, b"RIFF")?;
        self.riff_len_at = put(out, &0u32.to_le_bytes())?;
        put(out, b"WAVE")?;
        put(out, b"fmt ")?;
        let fmt_len: u32 = if tag == FMT_FLOAT { 18 } else { 16 };
        put(out, &fmt_len.to_le_bytes())?;
        put(out, &tag.to_le_bytes())?;
        put(out, &2u16.to_le_bytes())?;
        put(out, &h.sample_rate.to_le_bytes())?;
        put(out, &(h.sample_rate * block as u32).to_le_bytes())?;
        put(out, &block.to_le_bytes())?;
        put(out, &bits.to_le_bytes())?;
        if tag == FMT_FLOAT {
            put(out, &0u16.to_le_bytes())?;
            put(out, b"fact")?;
            put(out, &4u32.to_le_bytes())?;
            self.fact_at = Some(put(out, &0u32.to_le_bytes())?);
        }
        put(out, &CMSK_CHUNK)?;
        put(out, &(cmsk.len() as u32).to_le_bytes())?;
        put(out, &cmsk)?;
        if cmsk.len() % 2 == 1 {
            put(out, &[0])?;
        }
        put(out, b"data")?;
        self.data_len_at = put(out, &0u32.to_le_bytes())?;
        self.bytes_per_pair = u64::from(block);
        self.wire = Some(h.wire);
        self.header_crc = crc32fast::hash(&cmsk);
        self.blocks = Some(BlockCrcs::new(FILE_FRAME_PAIRS * usize::from(block)));
        // The header says how long the stream is: refuse a file beyond the
        // RIFF limit now, not after 4 GB are written.
        if let Some(n) = h.message_len {
            let pairs = h.lead_in.saturating_add(n);
            if self.riff_size(pairs) > u64::from(u32::MAX) {
                return Ok(Err(ChannelError::WavTooLarge {
                    path: self.path.clone(),
                    bytes: pairs.saturating_mul(self.bytes_per_pair),
                }));
            }
        }
        Ok(Ok(()))
    }

    fn write_data(&mut self, d: &Data) -> io::Result<Result<(), ChannelError>> {
        let Some(wire) = self.wire else {
            return Ok(Err(ChannelError::OutOfOrder {
                what: "a Data frame before the Header frame".into(),
            }));
        };
        let add = d.pairs.len() as u64 * self.bytes_per_pair;
        // The RIFF size field must hold everything after its own 8 bytes.
        let pairs = (self.data_bytes + add) / self.bytes_per_pair;
        if self.riff_size(pairs) > u64::from(u32::MAX) {
            return Ok(Err(ChannelError::WavTooLarge {
                path: self.path.clone(),
                bytes: self.data_bytes + add,
            }));
        }
        self.scratch.clear();
        match wire {
            WireFormat::F32 => {
                for p in &d.pairs {
                    self.scratch.extend_from_slice(&(p[0] as f32).to_le_bytes());
                    self.scratch.extend_from_slice(&(p[1] as f32).to_le_bytes());
                }
            }
            WireFormat::Pcm16 {
                sync_scale,
                masked_center,
                masked_scale,
            } => {
                for p in &d.pairs {
                    let s = pcm16_quantize(p[0], sync_scale, 0.0);
                    let m = pcm16_quantize(p[1], masked_scale, masked_center);
                    self.scratch.extend_from_slice(&s.to_le_bytes());
                    self.scratch.extend_from_slice(&m.to_le_bytes());
                }
            }
            WireFormat::F64 => unreachable!("refused in write_header"),
        }
        self.out.as_mut().expect("open").write_all(&self.scratch)?;
        if let Some(b) = self.blocks.as_mut() {
            b.update(&self.scratch);
        }
        self.data_bytes += add;
        Ok(Ok(()))
    }

    fn patch(&mut self, mut out: BufWriter<NamedTempFile>) -> io::Result<NamedTempFile> {
        // The checksums after the data (whose length is a multiple of 4,
        // so no pad byte comes between).
        let crcs = self
            .blocks
            .take()
            .map(BlockCrcs::finish)
            .unwrap_or_default();
        let body = checksum::encode(self.header_crc, FILE_FRAME_PAIRS as u32, &crcs);
        out.write_all(&CSUM_CHUNK)?;
        out.write_all(&(body.len() as u32).to_le_bytes())?;
        out.write_all(&body)?;
        let mut tmp = out.into_inner().map_err(|e| e.into_error())?;
        let f = tmp.as_file_mut();
        let end = self.data_len_at + 4 + self.data_bytes + 8 + body.len() as u64;
        let riff = (end - 8) as u32;
        let mut at = |pos: u64, v: u32| -> io::Result<()> {
            f.seek(SeekFrom::Start(pos))?;
            f.write_all(&v.to_le_bytes())
        };
        at(self.riff_len_at, riff)?;
        at(self.data_len_at, self.data_bytes as u32)?;
        if let Some(fact) = self.fact_at {
            at(fact, (self.data_bytes / self.bytes_per_pair) as u32)?;
        }
        f.sync_all()?;
        Ok(tmp)
    }
}

/// Reads a stream back from a WAV file written by [`FileSender`].
#[derive(Debug)]
pub struct FileReceiver {
    path: PathBuf,
    input: BufReader<File>,
    pending_header: Option<Header>,
    wire: WireFormat,
    pairs_left: u64,
    next_sample: u64,
    seq: u64,
    crc: Crc,
    done: bool,
    raw: Vec<u8>,
    /// The per-block checksums, when the file has them.
    table: Option<checksum::Table>,
    integrity: FileIntegrity,
}

impl FileReceiver {
    /// Opens `path` and validates its RIFF structure and `cmsk` header.
    pub fn open(path: &Path) -> Result<FileReceiver, ChannelError> {
        let file_err = |source| ChannelError::File {
            path: path.to_path_buf(),
            source,
        };
        let (mut input, file_len) = riff::open(path).map_err(file_err)?;
        if file_len == 0 {
            return Err(ChannelError::EmptyFile {
                path: path.to_path_buf(),
            });
        }
        let layout = match parse_until_data(&mut input, file_len) {
            Ok(Ok(l)) => l,
            Ok(Err(why)) => {
                return Err(ChannelError::BadWav {
                    path: path.to_path_buf(),
                    why,
                });
            }
            Err(e) if e.kind() == io::ErrorKind::UnexpectedEof => {
                return Err(ChannelError::BadWav {
                    path: path.to_path_buf(),
                    why: "file ends inside the WAV header (truncated)".into(),
                });
            }
            Err(e) => return Err(file_err(e)),
        };
        // The RIFF header's own size tells a file cut short (it declares
        // more than is present: incomplete) from a size field altered in
        // a whole file (integrity).
        let cut = layout.riff_declared > file_len;
        let available = file_len - layout.data_start;
        if u64::from(layout.data_len) > available {
            return Err(if cut {
                ChannelError::TruncatedWav {
                    path: path.to_path_buf(),
                    declared: layout.data_len.into(),
                    available,
                }
            } else {
                ChannelError::BadWav {
                    path: path.to_path_buf(),
                    why: format!(
                        "the data chunk declares {} bytes, more than the {available} the file holds, whose RIFF header declares its own length: a chunk size was altered",
                        layout.data_len
                    ),
                }
            });
        }
        if cut {
            // Cut after the samples: in or before the checksum chunk.
            return Err(ChannelError::BadWav {
                path: path.to_path_buf(),
                why: format!(
                    "the file is truncated after its samples: its RIFF header declares {} bytes, {file_len} are present",
                    layout.riff_declared
                ),
            });
        }
        let bad_wav = |why: String| ChannelError::BadWav {
            path: path.to_path_buf(),
            why,
        };
        // The frame size from fmt (checked against the header below): 4 or
        // 8 bytes per stereo pair.
        let block = usize::from(layout.fmt.channels) * usize::from(layout.fmt.bits / 8);
        if !matches!(block, 4 | 8) {
            return Err(bad_wav(format!(
                "unsupported sample format ({} channels of {} bits); a chaomask file is stereo 16-bit PCM or 32-bit float",
                layout.fmt.channels, layout.fmt.bits
            )));
        }
        if !(layout.data_len as usize).is_multiple_of(block) {
            return Err(ChannelError::BadWav {
                path: path.to_path_buf(),
                why: format!(
                    "data chunk of {} bytes is not a whole number of {block}-byte frames",
                    layout.data_len
                ),
            });
        }
        let pairs = u64::from(layout.data_len) / block as u64;
        let checksum_err = |what: String| ChannelError::Checksum {
            path: path.to_path_buf(),
            what,
        };
        let table = read_csum(&mut input, &layout, file_len, pairs)
            .map_err(file_err)?
            .map_err(checksum_err)?;
        if let Some(t) = &table {
            if t.header_crc != crc32fast::hash(&layout.cmsk) {
                return Err(checksum_err(
                    "the header chunk (cmsk) fails its checksum: the file was altered".into(),
                ));
            }
            let blocks = pairs.div_ceil(FILE_FRAME_PAIRS as u64);
            if t.block_pairs as usize != FILE_FRAME_PAIRS || t.crcs.len() as u64 != blocks {
                return Err(checksum_err(format!(
                    "the csum chunk lists {} blocks of {} pairs; the data holds {blocks} blocks of {FILE_FRAME_PAIRS}",
                    t.crcs.len(),
                    t.block_pairs
                )));
            }
        }
        // Only now is a field of the header trusted.
        let header = decode_cmsk(&layout.cmsk).map_err(bad_wav)?;
        check_fmt(&layout.fmt, &header).map_err(bad_wav)?;
        let wire = header.wire;
        input
            .seek(SeekFrom::Start(layout.data_start))
            .map_err(file_err)?;
        Ok(FileReceiver {
            path: path.to_path_buf(),
            input,
            crc: Crc::with_header(&header),
            pending_header: Some(header),
            wire,
            pairs_left: pairs,
            next_sample: 0,
            seq: 0,
            done: false,
            raw: Vec::with_capacity(FILE_FRAME_PAIRS * block),
            integrity: FileIntegrity {
                verified: table.is_some(),
                ..FileIntegrity::default()
            },
            table,
        })
    }

    /// What the checksums found so far.
    pub fn integrity(&self) -> FileIntegrity {
        self.integrity
    }

    /// Header, then Data frames of ≤ [`FILE_FRAME_PAIRS`] pairs, then an End
    /// computed from what was read; `Ok(None)` afterwards.
    pub fn recv(&mut self) -> Result<Option<Frame>, ChannelError> {
        if let Some(h) = self.pending_header.take() {
            return Ok(Some(Frame::Header(h)));
        }
        if self.done {
            return Ok(None);
        }
        if self.pairs_left == 0 {
            self.done = true;
            return Ok(Some(Frame::End(End {
                total_samples: self.next_sample,
                total_frames: self.seq,
                crc32: self.crc.value(),
            })));
        }
        let n = self.pairs_left.min(FILE_FRAME_PAIRS as u64) as usize;
        let block = bytes_per_pair(self.wire);
        self.raw.resize(n * block, 0);
        if let Err(source) = self.input.read_exact(&mut self.raw) {
            return Err(if source.kind() == io::ErrorKind::UnexpectedEof {
                ChannelError::BadWav {
                    path: self.path.clone(),
                    why: "file shrank while being read".into(),
                }
            } else {
                ChannelError::File {
                    path: self.path.clone(),
                    source,
                }
            });
        }
        if let Some(t) = &self.table {
            let i = &mut self.integrity;
            i.blocks += 1;
            if crc32fast::hash(&self.raw) != t.crcs[self.seq as usize] {
                i.bad_blocks += 1;
                i.first_bad
                    .get_or_insert((self.next_sample, self.next_sample + n as u64));
            }
        }
        let (format, pairs): (SampleKind, Vec<[f64; 2]>) = match self.wire {
            WireFormat::F32 => (
                SampleKind::F32,
                self.raw
                    .chunks_exact(8)
                    .map(|c| {
                        [
                            f32::from_le_bytes([c[0], c[1], c[2], c[3]]) as f64,
                            f32::from_le_bytes([c[4], c[5], c[6], c[7]]) as f64,
                        ]
                    })
                    .collect(),
            ),
            WireFormat::Pcm16 {
                sync_scale,
                masked_center,
                masked_scale,
            } => (
                SampleKind::F64,
                self.raw
                    .chunks_exact(4)
                    .map(|c| {
                        [
                            pcm16_value(i16::from_le_bytes([c[0], c[1]]), sync_scale, 0.0),
                            pcm16_value(
                                i16::from_le_bytes([c[2], c[3]]),
                                masked_scale,
                                masked_center,
                            ),
                        ]
                    })
                    .collect(),
            ),
            WireFormat::F64 => unreachable!("rejected by check_fmt"),
        };
        self.crc.update(format, &pairs);
        let data = Data {
            seq: self.seq,
            first_sample: self.next_sample,
            format,
            pairs,
        };
        self.seq += 1;
        self.next_sample += n as u64;
        self.pairs_left -= n as u64;
        Ok(Some(Frame::Data(data)))
    }
}

fn bytes_per_pair(wire: WireFormat) -> usize {
    match wire {
        WireFormat::Pcm16 { .. } => 4,
        WireFormat::F32 | WireFormat::F64 => 8,
    }
}

struct Layout {
    /// The cmsk chunk's body: the encoded Header, decoded only once its
    /// checksum passed.
    cmsk: Vec<u8>,
    fmt: Fmt,
    data_start: u64,
    data_len: u32,
    /// The file's length as its RIFF header declares it.
    riff_declared: u64,
}

/// The Header frame a cmsk chunk holds.
fn decode_cmsk(b: &[u8]) -> Result<Header, String> {
    let mut bytes = BytesMut::from(b);
    match Frame::decode(&mut bytes) {
        Ok(Some(Frame::Header(h))) if bytes.is_empty() => Ok(h),
        Ok(Some(_)) => Err("cmsk chunk does not hold exactly one Header frame".into()),
        Ok(None) => Err("cmsk chunk holds a truncated frame".into()),
        Err(e) => Err(format!("cmsk chunk: {e}")),
    }
}

/// The `csum` chunk right after the data chunk, if there is one. The
/// outer `io::Result` is for read failures, the inner `Err` says why the
/// chunk is unusable.
fn read_csum<R: Read + Seek>(
    r: &mut R,
    layout: &Layout,
    file_len: u64,
    pairs: u64,
) -> io::Result<Result<Option<checksum::Table>, String>> {
    let at = layout.data_start + u64::from(layout.data_len) + u64::from(layout.data_len % 2);
    if at + 8 > file_len {
        return Ok(Ok(None));
    }
    r.seek(SeekFrom::Start(at))?;
    let mut h = [0u8; 8];
    r.read_exact(&mut h)?;
    if h[..4] != CSUM_CHUNK {
        return Ok(Ok(None));
    }
    let len = u64::from(u32::from_le_bytes([h[4], h[5], h[6], h[7]]));
    // Bounded by what the data implies, and by the file, before allocating.
    let want = CSUM_FIXED as u64 + 4 * pairs.div_ceil(FILE_FRAME_PAIRS as u64);
    if len == want && at + 8 + len > file_len {
        return Ok(Err(format!(
            "the file is truncated inside its csum chunk ({len} bytes declared, {} left in the file)",
            file_len.saturating_sub(at + 8)
        )));
    }
    if len != want || at + 8 + len > file_len {
        return Ok(Err(format!(
            "the csum chunk declares {len} bytes; {want} expected for {pairs} pairs, {} left in the file",
            file_len.saturating_sub(at + 8)
        )));
    }
    let mut body = vec![0u8; len as usize];
    r.read_exact(&mut body)?;
    Ok(checksum::decode(&body).map(Some))
}

struct Fmt {
    tag: u16,
    channels: u16,
    sample_rate: u32,
    bits: u16,
}

/// Walks the chunks up to `data`. The outer `io::Result` is for read
/// failures; the inner `Err(String)` says why the file is unusable.
fn parse_until_data<R: Read + Seek>(
    r: &mut R,
    file_len: u64,
) -> io::Result<Result<Layout, String>> {
    let mut chunks = Chunks::new(r, file_len);
    let mut fmt: Option<Fmt> = None;
    let mut cmsk: Option<Vec<u8>> = None;
    loop {
        let chunk = match chunks.next_chunk()? {
            Ok(chunk) => chunk,
            Err(why) => return Ok(Err(why)),
        };
        let len = chunk.len;
        match &chunk.id {
            b"data" => {
                let Some(fmt) = fmt else {
                    return Ok(Err("data chunk before the fmt chunk".into()));
                };
                let Some(cmsk) = cmsk else {
                    return Ok(Err(
                        "no cmsk chunk before the data chunk: not written by chaomask".into(),
                    ));
                };
                return Ok(Ok(Layout {
                    cmsk,
                    fmt,
                    data_start: file_len - chunk.available,
                    data_len: len,
                    riff_declared: chunks.riff_declared(),
                }));
            }
            b"fmt " => {
                if !(16..=64).contains(&len) {
                    return Ok(Err(format!("fmt chunk of {len} bytes (expected 16..=64)")));
                }
                let b = match chunks.read_body(64)? {
                    Ok(b) => b,
                    Err(why) => return Ok(Err(why)),
                };
                fmt = Some(Fmt {
                    tag: u16::from_le_bytes([b[0], b[1]]),
                    channels: u16::from_le_bytes([b[2], b[3]]),
                    sample_rate: u32::from_le_bytes([b[4], b[5], b[6], b[7]]),
                    bits: u16::from_le_bytes([b[14], b[15]]),
                });
            }
            b"cmsk" => {
                let max = PREFIX_LEN + MAX_FRAME_BYTES;
                if len as usize > max {
                    return Ok(Err(format!(
                        "cmsk chunk of {len} bytes exceeds the {max}-byte frame limit"
                    )));
                }
                let b = match chunks.read_body(max)? {
                    Ok(b) => b,
                    Err(why) => return Ok(Err(why)),
                };
                cmsk = Some(b);
            }
            _ => {}
        }
    }
}

fn check_fmt(fmt: &Fmt, h: &Header) -> Result<(), String> {
    if fmt.channels != 2 {
        return Err(format!(
            "{} channels; a chaomask file is stereo (left sync, right masked)",
            fmt.channels
        ));
    }
    let want = match h.wire {
        WireFormat::Pcm16 { .. } => (FMT_PCM, 16),
        WireFormat::F32 => (FMT_FLOAT, 32),
        WireFormat::F64 => {
            return Err("header declares the F64 wire, which files don't carry".into());
        }
    };
    if (fmt.tag, fmt.bits) != want {
        return Err(format!(
            "unsupported sample format (format tag {}, {} bits); the header's {:?} wire needs tag {}, {} bits",
            fmt.tag, fmt.bits, h.wire, want.0, want.1
        ));
    }
    if fmt.sample_rate != h.sample_rate {
        return Err(format!(
            "fmt sample rate {} Hz disagrees with the cmsk header's {} Hz",
            fmt.sample_rate, h.sample_rate
        ));
    }
    Ok(())
}

/// A [`FileReceiver`] on a thread of its own, handing its frames over a
/// small bounded channel: the async receive loop then waits on a channel,
/// not on a blocking `open` or `read`, so a shutdown signal raced against
/// it is seen at once, also for a FIFO with no writer yet (whose `open`
/// blocks) or a slow one. At most four frames wait in the channel.
#[derive(Debug)]
pub struct FileStream {
    frames: tokio::sync::mpsc::Receiver<Result<Option<Frame>, ChannelError>>,
    integrity: std::sync::Arc<std::sync::Mutex<FileIntegrity>>,
}

impl FileStream {
    /// Opens `path` on the reader thread ([`FileReceiver::open`]); its
    /// error, if any, is returned here.
    pub async fn open(path: &Path) -> Result<FileStream, ChannelError> {
        use std::sync::{Arc, Mutex};
        let (opened_tx, opened_rx) = tokio::sync::oneshot::channel();
        let (tx, rx) = tokio::sync::mpsc::channel(4);
        let integrity = Arc::new(Mutex::new(FileIntegrity::default()));
        let shared = Arc::clone(&integrity);
        let owned = path.to_path_buf();
        let set = move |i: FileIntegrity| match shared.lock() {
            Ok(mut g) => *g = i,
            Err(p) => *p.into_inner() = i,
        };
        std::thread::Builder::new()
            .name("chaomask-file-reader".into())
            .spawn(move || {
                let mut r = match FileReceiver::open(&owned) {
                    Ok(r) => r,
                    Err(e) => {
                        let _ = opened_tx.send(Err(e));
                        return;
                    }
                };
                set(r.integrity());
                if opened_tx.send(Ok(())).is_err() {
                    return;
                }
                loop {
                    let next = r.recv();
                    set(r.integrity());
                    let last = !matches!(next, Ok(Some(_)));
                    if tx.blocking_send(next).is_err() || last {
                        return;
                    }
                }
            })
            .map_err(|source| ChannelError::File {
                path: path.to_path_buf(),
                source,
            })?;
        match opened_rx.await {
            Ok(r) => r?,
            Err(_) => {
                return Err(ChannelError::File {
                    path: path.to_path_buf(),
                    source: io::Error::other("the file reader thread stopped"),
                });
            }
        }
        Ok(FileStream {
            frames: rx,
            integrity,
        })
    }

    /// The next frame, as [`FileReceiver::recv`].
    pub async fn recv(&mut self) -> Result<Option<Frame>, ChannelError> {
        match self.frames.recv().await {
            Some(r) => r,
            None => Ok(None),
        }
    }

    /// What the checksums found so far.
    pub fn integrity(&self) -> FileIntegrity {
        match self.integrity.lock() {
            Ok(g) => *g,
            Err(p) => *p.into_inner(),
        }
    }
}
