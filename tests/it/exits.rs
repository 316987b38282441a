//! One exit-code table for every transport: each fault class driven
//! through TCP, UDP and both kinds of transmission file (f32 and 16-bit),
//! with real processes, ends in the same exit code and status. The sound
//! card's cells are in `tests/audio.rs` (they need the loopback).
//!
//! | class | code | status |
//! |---|---|---|
//! | the command line did not parse | 2 | |
//! | nothing received | 3 | `nothing` |
//! | samples or the end lost | 4 | `incomplete` |
//! | altered or malformed (header, checksum, CRC, digest) | 5 | `integrity` |
//! | never locked | 6 | `not-locked` |
//! | diverged | 6 | `diverged` |
//! | a sealed payload not for this identity | 7 | `wrong-key` |

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Duration;

use chaomask_channel::transport::FileSender;
use chaomask_channel::{Crc, End, Frame, WireFormat};
use serde_json::Value;

use crate::common::*;
use crate::frames::*;

/// Where a reception comes from.
#[derive(Clone, Copy, Debug)]
enum Via {
    Tcp,
    Udp,
    /// A transmission file on the f32 wire.
    FileF32,
    /// A transmission file on the 16-bit wire (the file's default).
    FilePcm16,
}

const ALL: [Via; 4] = [Via::Tcp, Via::Udp, Via::FileF32, Via::FilePcm16];

/// A reception's exit code, JSON report and stderr.
struct Got {
    code: Option<i32>,
    json: Value,
    err: String,
}

impl Got {
    /// Asserts the exit code and the status the report gives.
    fn is(&self, via: Via, fault: &str, code: i32, status: Option<&str>) {
        assert_eq!(
            self.code,
            Some(code),
            "{via:?}, {fault}: exit code\n{}\n{}",
            self.err,
            self.json
        );
        if let Some(status) = status {
            assert_eq!(
                self.json["status"], status,
                "{via:?}, {fault}: {}",
                self.json
            );
            assert_eq!(
                self.json["exit_code"], code,
                "{via:?}, {fault}: {}",
                self.json
            );
        }
    }
}

fn rx_file(path: &Path, args: &[&str]) -> Got {
    let from = format!("file:{}", s(path));
    let mut a = vec!["rx", "--from", from.as_str(), "--json"];
    a.extend_from_slice(args);
    let o = run(&a);
    Got {
        code: o.status.code(),
        json: serde_json::from_slice(&o.stdout).unwrap_or(Value::Null),
        err: stderr(&o),
    }
}

/// `frames`, sent raw as a hostile peer would, through `via` (a file is
/// written with the project's own file writer, so its checksums hold).
fn crafted(via: Via, frames: &[Frame], dir: &Path) -> Got {
    let (code, json, err) = match via {
        Via::Tcp => {
            let rx = start_rx("tcp", &["--read-timeout-s", "5"]);
            {
                let addr = rx.addr.trim_start_matches("tcp://").to_string();
                let mut c = std::net::TcpStream::connect(&addr).unwrap();
                c.write_all(&raw(frames)).unwrap();
            }
            rx.finish()
        }
        Via::Udp => {
            let rx = start_rx_waiting("udp", 5, &["--read-timeout-s", "2"]);
            let to = rx.addr.trim_start_matches("udp://").to_string();
            let sock = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
            let id = default_key_id();
            for f in frames {
                // End frames go three times, as the transmitter sends them.
                let times = if matches!(f, Frame::End(_)) { 3 } else { 1 };
                for _ in 0..times {
                    sock.send_to(&datagram(id, f), &to).unwrap();
                }
                std::thread::sleep(Duration::from_millis(2));
            }
            rx.finish()
        }
        Via::FileF32 | Via::FilePcm16 => {
            let path = dir.join("crafted.wav");
            let _ = std::fs::remove_file(&path);
            let mut w = FileSender::create(&path, false).unwrap();
            for f in frames {
                let mut f = f.clone();
                if let (Frame::Header(h), Via::FilePcm16) = (&mut f, via) {
                    h.wire = WireFormat::Pcm16 {
                        sync_scale: 4.0,
                        masked_center: 0.0,
                        masked_scale: 4.0,
                    };
                }
                w.send(&f).unwrap();
            }
            w.finish().unwrap();
            return rx_file(&path, &[]);
        }
    };
    Got { code, json, err }
}

/// A real transmission of `tx_args` through `via`, received with
/// `rx_args`.
fn real(via: Via, tx_args: &[&str], rx_args: &[&str], dir: &Path) -> Got {
    let (scheme, format) = match via {
        Via::Tcp => ("tcp", None),
        Via::Udp => ("udp", None),
        Via::FileF32 => ("file", Some("f32")),
        Via::FilePcm16 => ("file", Some("pcm16")),
    };
    if let Some(format) = format {
        let t = dir.join(format!("real-{format}.wav"));
        let _ = std::fs::remove_file(&t);
        let mut a = tx_args.to_vec();
        a.extend(["--format", format]);
        tx_to_file(&t, &a);
        return rx_file(&t, rx_args);
    }
    let rx = start_rx(scheme, rx_args);
    let mut a = vec!["tx", "--to", rx.addr.as_str(), "--quiet"];
    a.extend_from_slice(tx_args);
    let tx = run(&a);
    assert!(tx.status.success(), "{via:?}: tx failed: {}", stderr(&tx));
    let (code, json, err) = rx.finish();
    Got { code, json, err }
}

/// A transmission file of `tx_args` on `format`, as bytes.
fn file_bytes(dir: &Path, format: &str, tx_args: &[&str]) -> Vec<u8> {
    let t = dir.join(format!("whole-{format}.wav"));
    let _ = std::fs::remove_file(&t);
    let mut a = tx_args.to_vec();
    a.extend(["--format", format]);
    tx_to_file(&t, &a);
    std::fs::read(&t).unwrap()
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

/// `n` samples of sync and masked values, with the stream CRC they make
/// under the header `claim(n - 100)`.
fn samples_and_crc(n: usize, value: f64) -> (Vec<Frame>, u32) {
    let mut frames = Vec::new();
    let mut crc = Crc::with_header(&claim(n as u64 - 100));
    for (seq, first) in (0..n).step_by(2048).enumerate() {
        let mut f = data(first as u64, 2048.min(n - first));
        if let Frame::Data(d) = &mut f {
            d.seq = seq as u64;
            for p in &mut d.pairs {
                p[0] = value;
            }
            crc.update(d.format, &d.pairs);
        }
        frames.push(f);
    }
    (frames, crc.value())
}

fn end_with(total: u64, frames: u64, crc32: u32) -> Frame {
    Frame::End(End {
        total_samples: total,
        total_frames: frames,
        crc32,
    })
}

#[test]
fn a_command_line_that_does_not_parse_exits_2_on_every_transport() {
    for from in [
        "tcp://127.0.0.1:0",
        "udp://127.0.0.1:0",
        "file:t.wav",
        "audio",
    ] {
        let o = run(&["rx", "--from", from, "--no-such-flag"]);
        assert_eq!(o.status.code(), Some(2), "{from}: {}", stderr(&o));
        assert!(
            stderr(&o).contains("--no-such-flag"),
            "{from}: {}",
            stderr(&o)
        );
    }
}

#[test]
fn nothing_received_exits_3_on_every_transport() {
    let dir = tempfile::tempdir().unwrap();
    for via in ALL {
        // A header and an end frame, no samples.
        crafted(via, &[Frame::Header(claim(4096 - 100)), end(0)], dir.path()).is(
            via,
            "no samples",
            3,
            Some("nothing"),
        );
    }
    // No sender at all, on the network.
    for scheme in ["tcp", "udp"] {
        let (code, json, err) = start_rx_waiting(scheme, 1, &[]).finish();
        Got { code, json, err }.is(Via::Tcp, scheme, 3, Some("nothing"));
    }
}

#[test]
fn lost_samples_exit_4_on_every_transport() {
    let dir = tempfile::tempdir().unwrap();
    let (frames, crc) = samples_and_crc(8192, 0.1);
    // The network: the stream cut after its first frame (TCP), a frame
    // lost in the middle (UDP).
    let h = Frame::Header(claim(8192 - 100));
    crafted(Via::Tcp, &[h.clone(), frames[0].clone()], dir.path()).is(
        Via::Tcp,
        "cut",
        4,
        Some("incomplete"),
    );
    let mut lossy = vec![h];
    lossy.extend([&frames[0], &frames[2], &frames[3]].map(Frame::clone));
    lossy.push(end_with(8192, 4, crc));
    crafted(Via::Udp, &lossy, dir.path()).is(Via::Udp, "a lost frame", 4, Some("incomplete"));
    // A file cut short, wherever the cut falls (in the preamble, the
    // header chunk, the samples, the checksum chunk: a cut in the header
    // chunk used to be integrity, 5); cut to nothing, nothing arrived.
    let speech = s(&sample("speech-16k-mono-s16.wav"));
    for (via, format) in [(Via::FileF32, "f32"), (Via::FilePcm16, "pcm16")] {
        let whole = file_bytes(dir.path(), format, &["--input", &speech]);
        let at = |tag: &[u8]| whole.windows(4).position(|w| w == tag).unwrap();
        for cut in [
            5,
            at(b"fmt ") + 4,
            at(b"cmsk"),
            at(b"cmsk") + 20,
            at(b"data") + 4,
            whole.len() / 2,
            at(b"csum"),
            at(b"csum") + 12,
            whole.len() - 1,
        ] {
            let f = write(dir.path(), "cut.wav", &whole[..cut]);
            rx_file(&f, &[]).is(via, &format!("cut at {cut}"), 4, Some("incomplete"));
        }
        let f = write(dir.path(), "empty.wav", &[]);
        rx_file(&f, &[]).is(via, "empty", 3, Some("nothing"));
    }
}

#[test]
fn altered_or_malformed_streams_exit_5_on_every_transport() {
    let dir = tempfile::tempdir().unwrap();
    // A header no sender would write (dt 1e12), under the stream's own id.
    let bad = Frame::Header(chaomask_channel::Header {
        dt: 1e12,
        ..claim(1000)
    });
    for via in [Via::Tcp, Via::Udp] {
        crafted(via, &[bad.clone(), end(0)], dir.path()).is(
            via,
            "malformed header",
            5,
            Some("integrity"),
        );
        // Samples whose stream CRC does not match the end frame's.
        let (frames, crc) = samples_and_crc(8192, 0.1);
        let mut stream = vec![Frame::Header(claim(8192 - 100))];
        stream.extend(frames);
        stream.push(end_with(8192, 4, crc ^ 1));
        crafted(via, &stream, dir.path()).is(via, "stream CRC", 5, Some("integrity"));
        // The header altered on the way (its message gain, as one flipped
        // bit does: 0.01 to 1.2e308) and every sample intact: the stream
        // CRC covers the header too, so this is integrity as well (it
        // used to be `ok`, with a silent output).
        let (frames, crc) = samples_and_crc(8192, 0.1);
        let mut stream = vec![Frame::Header(chaomask_channel::Header {
            msg_gain: 1.19e308,
            ..claim(8192 - 100)
        })];
        stream.extend(frames);
        stream.push(end_with(8192, 4, crc));
        let got = crafted(via, &stream, dir.path());
        got.is(via, "altered header", 5, Some("integrity"));
        assert_eq!(got.json["crc_ok"], false, "{via:?}: {}", got.json);
    }
    // Files: a flipped bit in the header chunk, in the checksum chunk, and
    // in a sample (the block checksums).
    let speech = s(&sample("speech-16k-mono-s16.wav"));
    for (via, format) in [(Via::FileF32, "f32"), (Via::FilePcm16, "pcm16")] {
        let whole = file_bytes(dir.path(), format, &["--input", &speech]);
        let at = |tag: &[u8]| whole.windows(4).position(|w| w == tag).unwrap();
        for (what, i) in [
            ("header chunk's size", at(b"cmsk") + 5),
            ("data chunk's size, made larger", at(b"data") + 7),
            ("header chunk", at(b"cmsk") + 20),
            ("checksum chunk", at(b"csum") + 12),
            ("a sample", at(b"data") + 8 + 40_000),
        ] {
            let mut b = whole.clone();
            b[i] ^= 0x01;
            let f = write(dir.path(), "altered.wav", &b);
            rx_file(&f, &[]).is(via, what, 5, Some("integrity"));
        }
    }
    // A digest: a sealed payload altered beyond what age accepts, on
    // every transport, is integrity too (the payload's own check).
    let (identity, recipient) = keygen(dir.path(), "k");
    let msg = s(&sample("message.txt"));
    for via in ALL {
        let got = real(
            via,
            &[
                "--seal",
                &recipient,
                "--input",
                &msg,
                "--impair",
                "awgn:masked=0dB",
                "--bits-per-symbol",
                "1",
            ],
            &["--identity", &s(&identity)],
            dir.path(),
        );
        got.is(via, "sealed payload under noise", 5, Some("integrity"));
    }
}

#[test]
fn a_receiver_that_never_locks_or_diverges_exits_6_on_every_transport() {
    let dir = tempfile::tempdir().unwrap();
    let key = write_wrong_key(dir.path(), 1.10);
    let speech = s(&sample("speech-16k-mono-s16.wav"));
    for via in ALL {
        // The key's UDP stream id differs with the key: name the sender's.
        let id = format!("{:016x}", default_key_id());
        let mut rx_args = vec!["--key", key.to_str().unwrap()];
        if matches!(via, Via::Udp) {
            rx_args.extend(["--stream-id", id.as_str()]);
        }
        real(via, &["--input", &speech], &rx_args, dir.path()).is(
            via,
            "wrong key",
            6,
            Some("not-locked"),
        );
    }
    // Non-finite sync samples: on the 16-bit file no sample can be one.
    let (frames, crc) = samples_and_crc(8192, f64::NAN);
    let mut stream = vec![Frame::Header(claim(8192 - 100))];
    stream.extend(frames);
    stream.push(end_with(8192, 4, crc));
    for via in [Via::Tcp, Via::Udp, Via::FileF32] {
        crafted(via, &stream, dir.path()).is(via, "NaN sync", 6, Some("diverged"));
    }
}

#[test]
fn a_sealed_payload_for_another_identity_exits_7_on_every_transport() {
    let dir = tempfile::tempdir().unwrap();
    let (_, recipient) = keygen(dir.path(), "a");
    let (other, _) = keygen(dir.path(), "b");
    let msg = s(&sample("message.txt"));
    for via in ALL {
        real(
            via,
            &["--seal", &recipient, "--input", &msg],
            &["--identity", &s(&other)],
            dir.path(),
        )
        .is(via, "another identity", 7, Some("wrong-key"));
    }
}
