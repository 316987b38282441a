#!/usr/bin/env bash
# Writes the seed corpora in fuzz/seeds/TARGET/ with the project's own
# binaries and sox: real transmission files (tx --to file:), real TCP frame
# streams (tx --to tcp:// captured on loopback) split into their frames,
# and small message WAVs. Run from the repository root after
# `cargo build --release --workspace`; needs sox and python3.
set -euo pipefail
cd "$(dirname "$0")/.."

tx=target/release/chaomask-tx
seeds=fuzz/seeds
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
rm -rf "$seeds"
mkdir -p "$seeds"/{frame_decode,header_validate,transmission_file,message_wav,receive_path}

# Message WAVs: every encoding the reader knows, mono and multichannel.
sox -n -r 8000 -b 16 "$seeds/message_wav/s16-mono.wav" synth 0.1 sine 440
sox -n -r 8000 -b 8 "$seeds/message_wav/u8-mono.wav" synth 0.05 sine 440
sox -n -r 8000 -b 24 -c 2 "$seeds/message_wav/s24-stereo.wav" synth 0.05 sine 440
sox -n -r 8000 -e float -b 32 "$seeds/message_wav/f32-mono.wav" synth 0.05 sine 440
sox -n -r 4000 -e signed -b 32 "$seeds/message_wav/s32-mono.wav" synth 0.05 sine 440
sox -n -r 8000 -b 16 -c 3 "$seeds/message_wav/s16-3ch-extensible.wav" synth 0.02 sine 440

# Transmission files: text and audio, pcm16 and f32, with and without a
# resampler between the message and simulation rates.
t=$seeds/transmission_file
$tx --quiet --force --text hi --to "file:$t/text-pcm16.wav" --rate 8000 --symbol-len 1 --lead-in-s 0.01
$tx --quiet --force --text hi --to "file:$t/text-f32.wav" --rate 8000 --symbol-len 4 --lead-in-s 0.01 --format f32
$tx --quiet --force --text hi --to "file:$t/text-default.wav" --rate 8000
$tx --quiet --force --input "$seeds/message_wav/u8-mono.wav" --to "file:$t/audio-pcm16.wav" --lead-in-s 0.01
$tx --quiet --force --input "$seeds/message_wav/u8-mono.wav" --to "file:$t/audio-f32.wav" --rate 8000 --lead-in-s 0.01 --format f32
$tx --quiet --force --input "$seeds/message_wav/s16-mono.wav" --to "file:$t/audio-resampled.wav" --rate 16000 --lead-in-s 0.005
cp "$t"/*.wav "$seeds/receive_path/"

# Frame streams as tx sends them over TCP, captured on loopback.
capture() { # OUT, then tx's flags
    local out=$1
    shift
    python3 - "$out" "$tmp/port" <<'PY' &
import socket, sys
s = socket.socket()
s.bind(("127.0.0.1", 0))
s.listen(1)
open(sys.argv[2], "w").write(str(s.getsockname()[1]))
c, _ = s.accept()
with open(sys.argv[1], "wb") as f:
    while b := c.recv(65536):
        f.write(b)
PY
    local py=$!
    while [ ! -s "$tmp/port" ]; do sleep 0.05; done
    $tx --quiet "$@" --to "tcp://127.0.0.1:$(cat "$tmp/port")"
    wait "$py"
    rm -f "$tmp/port"
}
f=$seeds/frame_decode
capture "$f/stream-text-f32" --text hi --rate 8000 --symbol-len 1 --lead-in-s 0.01
capture "$f/stream-text-f64" --text hi --rate 8000 --symbol-len 1 --lead-in-s 0.01 --format f64
capture "$f/stream-audio-f32" --input "$seeds/message_wav/u8-mono.wav" --rate 8000 --lead-in-s 0.01 --frame-pairs 200

# Each frame of those streams on its own, and the Pcm16 headers from the
# files' cmsk chunks.
python3 - "$f" "$t" "$seeds/header_validate" <<'PY'
import pathlib, struct, sys
frames, files, headers = map(pathlib.Path, sys.argv[1:])
for stream in sorted(frames.glob("stream-*")):
    b = stream.read_bytes()
    i = 0
    while i < len(b):
        (n,) = struct.unpack_from("<I", b, i + 6)
        kind = {1: "header", 2: "data", 3: "end"}[b[i + 5]]
        out = frames / f"{stream.name.removeprefix('stream-')}-{i:06d}-{kind}"
        out.write_bytes(b[i : i + 10 + n])
        i += 10 + n
for wav in sorted(files.glob("*.wav")):
    b = wav.read_bytes()
    at = b.index(b"cmsk")
    (n,) = struct.unpack_from("<I", b, at + 4)
    (frames / f"cmsk-{wav.stem}").write_bytes(b[at + 8 : at + 8 + n])
PY
# header_validate reads arbitrary field values, not frames: the fuzzer
# finds its way from a few bytes.
head -c 256 /dev/zero > "$seeds/header_validate/zeros"
ls -l "$seeds"/*
