//! The RIFF/WAVE chunk walk shared by the message reader
//! ([`crate::message`]) and the file transport ([`crate::transport::file`]).
//!
//! [`Chunks`] checks the 12-byte `RIFF....WAVE` preamble, then yields one
//! chunk header at a time, skipping whatever of the previous chunk (and its
//! pad byte) the caller did not read. Every length is checked against the
//! file, or against a limit the caller gives, before anything is allocated
//! or read; what a chunk means, and which chunks a file needs, is the
//! caller's business.
//!
//! Like the callers, it answers `io::Result<Result<T, String>>`: the outer
//! error is a read failure, the inner one says why the file is unusable.

use std::fs::File;
use std::io::{self, BufReader, Read, Seek, SeekFrom};
use std::path::Path;

/// Chunks walked before `data`; real files have a handful.
pub(crate) const MAX_CHUNKS: usize = 1024;

/// Opens `path` for a walk: a buffered reader at its first byte, and the
/// file's length to check every size against. A FIFO (or any file that
/// is not a regular one) is first copied whole into an anonymous
/// temporary file, which the walk can seek in: at most a RIFF file's
/// largest size, 8 bytes over 4 GiB.
pub(crate) fn open(path: &Path) -> io::Result<(BufReader<File>, u64)> {
    let mut file = File::open(path)?;
    if !file.metadata()?.is_file() {
        const RIFF_MAX: u64 = u32::MAX as u64 + 8;
        let mut spool = tempfile::tempfile()?;
        let copied = io::copy(&mut (&mut file).take(RIFF_MAX + 1), &mut spool)?;
        if copied > RIFF_MAX {
            return Err(io::Error::new(
                io::ErrorKind::InvalidData,
                format!("more than {RIFF_MAX} bytes arrived, more than any WAV file holds"),
            ));
        }
        spool.rewind()?;
        file = spool;
    }
    let file_len = file.metadata()?.len();
    Ok((BufReader::with_capacity(64 * 1024, file), file_len))
}

/// One chunk's header.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Chunk {
    pub(crate) id: [u8; 4],
    /// The body length the header declares (without the pad byte).
    pub(crate) len: u32,
    /// Bytes in the file after the chunk header.
    pub(crate) available: u64,
}

impl Chunk {
    /// The id, escaped for an error message.
    fn name(&self) -> String {
        String::from_utf8_lossy(&self.id).escape_debug().to_string()
    }
}

/// A walk over the chunks of a WAV file whose first byte is at `r`'s
/// position. After [`Chunks::next_chunk`] yields a chunk, `r` stands at its
/// first body byte (for `data`, the first sample).
#[derive(Debug)]
pub(crate) struct Chunks<'r, R> {
    r: &'r mut R,
    file_len: u64,
    /// Offset of the byte `r` stands at.
    pos: u64,
    /// Offset of the next chunk header (after the last one's padded body).
    next: u64,
    /// Chunk headers yielded so far.
    seen: usize,
    /// The chunk last yielded, until its body is read.
    current: Option<Chunk>,
    /// The file's length as its RIFF header declares it (8 + the size
    /// field), once the preamble is read: a chunk running past the end of
    /// a file shorter than this is a truncated file, in a file of this
    /// length an altered size field.
    riff_declared: u64,
}

impl<'r, R: Read + Seek> Chunks<'r, R> {
    /// A walk over a file of `file_len` bytes; the preamble is read and
    /// checked by the first [`Chunks::next_chunk`].
    pub(crate) fn new(r: &'r mut R, file_len: u64) -> Chunks<'r, R> {
        Chunks {
            r,
            file_len,
            pos: 0,
            next: 0,
            seen: 0,
            current: None,
            riff_declared: 0,
        }
    }

    /// The file's length as its RIFF header declares it (0 before the
    /// preamble is read).
    pub(crate) fn riff_declared(&self) -> u64 {
        self.riff_declared
    }

    /// Why a chunk runs past the end of the file, from the RIFF header's
    /// own size: cut short (truncated), or a size field altered.
    fn overrun(&self) -> String {
        if self.riff_declared > self.file_len {
            format!(
                "the file is truncated: its RIFF header declares {} bytes, {} are present",
                self.riff_declared, self.file_len
            )
        } else {
            "a chunk size was altered (the RIFF header declares the file's own length)".into()
        }
    }

    /// The next chunk's header. Refuses a file that is not RIFF/WAVE, ends
    /// before a whole header, has more than [`MAX_CHUNKS`] chunks, or has a
    /// chunk other than `data` declaring more bytes than the file holds (a
    /// final odd chunk may lack its pad byte). A `data` chunk is yielded
    /// whatever its length: whether a short one will do is the caller's call.
    pub(crate) fn next_chunk(&mut self) -> io::Result<Result<Chunk, String>> {
        if self.pos == 0
            && let Err(why) = self.preamble()?
        {
            return Ok(Err(why));
        }
        if self.seen == MAX_CHUNKS {
            return Ok(Err(format!(
                "more than {MAX_CHUNKS} chunks before the data chunk"
            )));
        }
        let file_len = self.file_len;
        if self.next + 8 > file_len {
            if self.riff_declared > file_len {
                return Ok(Err(self.overrun()));
            }
            return Ok(Err(format!(
                "no data chunk before the end of the file at byte {file_len}"
            )));
        }
        // Within the file, checked just above.
        self.r
            .seek(SeekFrom::Current((self.next - self.pos) as i64))?;
        let mut h = [0u8; 8];
        self.r.read_exact(&mut h)?;
        self.pos = self.next + 8;
        self.seen += 1;
        let chunk = Chunk {
            id: [h[0], h[1], h[2], h[3]],
            len: u32::from_le_bytes([h[4], h[5], h[6], h[7]]),
            available: file_len - self.pos,
        };
        let (len, available) = (chunk.len, chunk.available);
        self.next = self.pos + u64::from(len) + u64::from(len % 2);
        if &chunk.id != b"data" && u64::from(len) > available {
            return Ok(Err(format!(
                "chunk \"{}\" declares {len} bytes but the file ends {available} bytes later: {}",
                chunk.name(),
                self.overrun()
            )));
        }
        self.current = Some(chunk);
        Ok(Ok(chunk))
    }

    /// The body of the chunk [`Chunks::next_chunk`] just yielded, if it
    /// declares at most `max` bytes; nothing is allocated or read otherwise.
    /// Not for `data`, whose length is not checked against the file. The pad
    /// byte is skipped by the next [`Chunks::next_chunk`].
    ///
    /// # Panics
    ///
    /// If no chunk was yielded since the last body was read.
    pub(crate) fn read_body(&mut self, max: usize) -> io::Result<Result<Vec<u8>, String>> {
        let chunk = self
            .current
            .take()
            .expect("read_body follows next_chunk, once per chunk");
        debug_assert!(&chunk.id != b"data", "data is the caller's to read");
        let len = chunk.len;
        if u64::from(len) > max as u64 {
            return Ok(Err(format!(
                "chunk \"{}\" of {len} bytes exceeds the {max}-byte limit",
                chunk.name()
            )));
        }
        // `len <= available` (next_chunk) and `len <= max`: bounded both ways.
        let mut body = vec![0u8; len as usize];
        self.r.read_exact(&mut body)?;
        self.pos += u64::from(len);
        Ok(Ok(body))
    }

    /// Reads and checks the 12-byte `RIFF....WAVE` preamble.
    fn preamble(&mut self) -> io::Result<Result<(), String>> {
        let file_len = self.file_len;
        if file_len < 12 {
            return Ok(Err(format!(
                "{file_len} bytes is too short for a WAV file (empty or truncated)"
            )));
        }
        let mut riff = [0u8; 12];
        self.r.read_exact(&mut riff)?;
        (self.pos, self.next) = (12, 12);
        self.riff_declared =
            8 + u64::from(u32::from_le_bytes([riff[4], riff[5], riff[6], riff[7]]));
        Ok(match (&riff[..4], &riff[8..]) {
            (b"RIFF", b"WAVE") => Ok(()),
            (b"RIFX", _) => Err("big-endian RIFX WAV is not supported".into()),
            (b"RF64", _) => {
                Err("RF64 (64-bit WAV) is not supported; messages must be under 4 GiB".into())
            }
            _ => Err(format!(
                "not a WAV file (starts with {:?}, expected \"RIFF....WAVE\")",
                String::from_utf8_lossy(&riff).escape_debug().to_string()
            )),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use std::io::Cursor;

    /// A WAV of `chunks` (id, declared length, body as written).
    fn file(chunks: &[(&[u8; 4], u32, &[u8])]) -> Vec<u8> {
        let mut b = b"RIFF\0\0\0\0WAVE".to_vec();
        for (id, len, body) in chunks {
            b.extend_from_slice(*id);
            b.extend_from_slice(&len.to_le_bytes());
            b.extend_from_slice(body);
        }
        b
    }

    /// Every chunk up to and including `data` (each other body read when
    /// `read`, skipped otherwise), or the first error.
    fn walk(bytes: &[u8], read: bool) -> Result<Vec<Chunk>, String> {
        let mut cur = Cursor::new(bytes);
        let mut chunks = Chunks::new(&mut cur, bytes.len() as u64);
        let mut out = Vec::new();
        loop {
            let chunk = chunks.next_chunk().unwrap()?;
            out.push(chunk);
            if &chunk.id == b"data" {
                return Ok(out);
            }
            if read {
                chunks.read_body(1 << 16).unwrap()?;
            }
        }
    }

    fn err(bytes: &[u8]) -> String {
        walk(bytes, true).unwrap_err()
    }

    #[test]
    fn riff_preamble_errors_say_what_the_file_is() {
        assert!(err(b"").contains("0 bytes is too short"));
        assert!(err(b"RIFF\0\0\0\0WAV").contains("11 bytes is too short"));
        assert!(err(b"RIFX\0\0\0\0WAVEfmt ").contains("big-endian RIFX"));
        assert!(err(b"RF64\0\0\0\0WAVEfmt ").contains("RF64 (64-bit WAV)"));
        let e = err(b"RIFF\0\0\0\0AVI LIST");
        assert!(e.contains("not a WAV file") && e.contains("AVI"), "{e}");
        assert!(err(b"RIFF\0\0\0\0WAVE").contains("no data chunk"));
    }

    #[test]
    fn riff_odd_chunks_are_padded_and_unknown_ones_skipped() {
        let bytes = file(&[
            (b"LIST", 3, &[1, 2, 3, 0xEE]),
            (b"fmt ", 5, &[4, 5, 6, 7, 8, 0xEE]),
            (b"junk", 0, &[]),
            (b"data", 4, &[9, 9, 9, 9]),
        ]);
        let walked = walk(&bytes, false).unwrap();
        let ids: Vec<_> = walked.iter().map(|c| (&c.id, c.len)).collect();
        assert_eq!(
            ids,
            [(b"LIST", 3), (b"fmt ", 5), (b"junk", 0), (b"data", 4)]
        );
        assert_eq!(walked[0].available, bytes.len() as u64 - 20);
        assert_eq!(walked[3].available, 4);

        // Reading some bodies and skipping others lands on the same chunks.
        let mut cur = Cursor::new(&bytes[..]);
        let mut chunks = Chunks::new(&mut cur, bytes.len() as u64);
        assert_eq!(&chunks.next_chunk().unwrap().unwrap().id, b"LIST");
        assert_eq!(&chunks.next_chunk().unwrap().unwrap().id, b"fmt ");
        assert_eq!(chunks.read_body(5).unwrap().unwrap(), [4, 5, 6, 7, 8]);
        assert_eq!(&chunks.next_chunk().unwrap().unwrap().id, b"junk");
        assert_eq!(chunks.read_body(0).unwrap().unwrap(), []);
        assert_eq!(&chunks.next_chunk().unwrap().unwrap().id, b"data");
        // The reader is left at the first data byte.
        assert_eq!(cur.position(), bytes.len() as u64 - 4);
    }

    #[test]
    fn riff_a_final_odd_chunk_may_lack_its_pad_byte() {
        let bytes = file(&[(b"fmt ", 3, &[1, 2, 3])]);
        let mut cur = Cursor::new(&bytes[..]);
        let mut chunks = Chunks::new(&mut cur, bytes.len() as u64);
        chunks.next_chunk().unwrap().unwrap();
        assert_eq!(chunks.read_body(64).unwrap().unwrap(), [1, 2, 3]);
        let e = chunks.next_chunk().unwrap().unwrap_err();
        assert!(e.contains("no data chunk"), "{e}");
    }

    #[test]
    fn riff_oversized_chunks_are_refused_before_reading() {
        // A chunk declaring more than the file holds.
        let e = err(&file(&[(b"LIST", 0xFFFF_FFF0, &[0; 8])]));
        assert!(
            e.contains("\"LIST\" declares 4294967280 bytes") && e.contains("8 bytes later"),
            "{e}"
        );
        // ... but a short data chunk is the caller's to judge.
        let walked = walk(&file(&[(b"data", 1000, &[0; 10])]), true).unwrap();
        assert_eq!((walked[0].len, walked[0].available), (1000, 10));

        // A body over the caller's limit is not read.
        let bytes = file(&[(b"cmsk", 100, &[7; 100]), (b"data", 0, &[])]);
        let mut cur = Cursor::new(&bytes[..]);
        let mut chunks = Chunks::new(&mut cur, bytes.len() as u64);
        chunks.next_chunk().unwrap().unwrap();
        let e = chunks.read_body(99).unwrap().unwrap_err();
        assert!(
            e.contains("\"cmsk\" of 100 bytes exceeds the 99-byte limit"),
            "{e}"
        );
        assert_eq!(cur.position(), 20);
    }

    #[test]
    fn riff_the_number_of_chunks_is_bounded() {
        let junk = (b"JUNK", 0, &[][..]);
        let data = (b"data", 2, &[0, 0][..]);
        let mut chunks = vec![junk; MAX_CHUNKS - 1];
        chunks.push(data);
        assert_eq!(walk(&file(&chunks), false).unwrap().len(), MAX_CHUNKS);
        chunks.insert(0, junk);
        let e = err(&file(&chunks));
        assert_eq!(
            e,
            format!("more than {MAX_CHUNKS} chunks before the data chunk")
        );
    }
}
