//! Seal and open throughput on a large file, streamed from disk to disk:
//! `cargo run --release -p chaomask-seal --example throughput -- DIR [MB]`
//! writes DIR/plain.bin (MB MiB, default 100, seeded), seals it to a new
//! recipient, opens it with `open_to_file`, compares, and prints the
//! rates. Run it under `/usr/bin/time -f %M` for the peak RSS.

use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

use chaomask_seal::{Key, keygen, open_to_file, seal_to};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{Rng, SeedableRng};

const SEED: u64 = 100;
const MIB: usize = 1 << 20;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let dir = PathBuf::from(args.next().ok_or("usage: throughput DIR [MB]")?);
    let mb: usize = args.next().map(|s| s.parse()).transpose()?.unwrap_or(100);
    let plain = dir.join("plain.bin");
    let sealed = dir.join("plain.bin.age");
    let opened = dir.join("opened.bin");
    for p in [&sealed, &opened] {
        let _ = std::fs::remove_file(p);
    }
    {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(SEED);
        let mut w = BufWriter::new(File::create(&plain)?);
        let mut buf = vec![0u8; MIB];
        for _ in 0..mb {
            rng.fill_bytes(&mut buf);
            w.write_all(&buf)?;
        }
        w.flush()?;
    }
    let (id, r) = keygen();
    let t = Instant::now();
    let out = BufWriter::with_capacity(MIB, File::create(&sealed)?);
    let n = seal_to(&r, BufReader::with_capacity(MIB, File::open(&plain)?), out)?;
    let seal_s = t.elapsed().as_secs_f64();
    let t = Instant::now();
    open_to_file(Key::Identity(&id), File::open(&sealed)?, &opened, false)?;
    let open_s = t.elapsed().as_secs_f64();
    let same = same_bytes(&plain, &opened)?;
    let mbytes = n as f64 / 1e6;
    println!(
        "seed {SEED}: {n} bytes; seal {seal_s:.3} s ({:.0} MB/s), open {open_s:.3} s ({:.0} MB/s), identical: {same}",
        mbytes / seal_s,
        mbytes / open_s
    );
    for p in [&plain, &sealed, &opened] {
        std::fs::remove_file(p)?;
    }
    if !same {
        return Err("the opened file differs".into());
    }
    Ok(())
}

fn same_bytes(a: &Path, b: &Path) -> std::io::Result<bool> {
    let (mut a, mut b) = (
        BufReader::new(File::open(a)?),
        BufReader::new(File::open(b)?),
    );
    let (mut x, mut y) = (vec![0u8; MIB], vec![0u8; MIB]);
    loop {
        let n = read_full(&mut a, &mut x)?;
        let m = read_full(&mut b, &mut y)?;
        if n != m || x[..n] != y[..m] {
            return Ok(false);
        }
        if n == 0 {
            return Ok(true);
        }
    }
}

fn read_full(r: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut got = 0;
    while got < buf.len() {
        match r.read(&mut buf[got..])? {
            0 => break,
            n => got += n,
        }
    }
    Ok(got)
}
