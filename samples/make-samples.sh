#!/usr/bin/env bash
# Regenerates the WAV samples in this folder. Not run by CI.
#
# Needs espeak-ng and sox (Debian 12):
#   apt-get update && apt-get install -y --no-install-recommends espeak-ng sox
#
# Tested with eSpeak NG 1.51 and SoX 14.4.2. `sox -R` seeds the dither with a
# fixed number, so running this twice with the same tool versions gives
# byte-identical files. message.txt is written by hand; this script only
# checks that it is valid UTF-8.
set -euo pipefail

cd "$(dirname "$0")"

for tool in espeak-ng sox soxi iconv; do
    command -v "$tool" >/dev/null || { echo "missing: $tool" >&2; exit 1; }
done

tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

# Voice settings shared by both speech files: British English, 165 words per
# minute, amplitude 70 (espeak-ng's default of 100 peaks at 0 dBFS; 70 leaves
# headroom so nothing is clipped before sox normalises).
ESPEAK=(espeak-ng -v en-gb -s 165 -a 70)

SHORT="When two chaotic oscillators are coupled in just the right way, the receiver falls into step with the transmitter, and the hidden message appears as the small difference between them."

LONG="Chaotic systems are deterministic, yet they never repeat, and a tiny change in the starting point grows until two paths look unrelated. Even so, two chaotic oscillators can be made to synchronise. When the receiver is driven by a signal from the transmitter, its state is pulled onto the same trajectory, and the error between them dies away. The transmitter adds a faint message to its chaotic output. An eavesdropper hears only noise, but a synchronised receiver subtracts its own copy of the chaos, and the message is left behind."

# espeak-ng writes 22050 Hz mono 16-bit; resample to 16 kHz (very high
# quality), keep one channel, then peak-normalise to -1 dBFS.
"${ESPEAK[@]}" -w "$tmp/speech.wav" "$SHORT"
sox -R "$tmp/speech.wav" -b 16 -e signed-integer speech-16k-mono-s16.wav \
    rate -v 16k channels 1 norm -1

"${ESPEAK[@]}" -w "$tmp/speech-long.wav" "$LONG"
sox -R "$tmp/speech-long.wav" -b 16 -e signed-integer speech-long-16k-mono-s16.wav \
    rate -v 16k channels 1 norm -1

# A C-major arpeggio (C4 E4 G4 C5, plucked strings entering 0.25 s apart),
# synthesised at 48 kHz (sox's pluck needs 44.1-48 kHz), mixed to mono,
# faded out over the last second, resampled to 16 kHz and normalised.
sox -R -r 48000 -c 4 -n -b 16 -e signed-integer tone-chord-16k-mono-s16.wav \
    synth 3 pluck C4 pluck E4 pluck G4 pluck C5 delay 0 0.25 0.5 0.75 \
    remix - fade 0 3 1 rate 16k norm -1

iconv -f UTF-8 -t UTF-8 message.txt >/dev/null

for f in speech-16k-mono-s16.wav speech-long-16k-mono-s16.wav tone-chord-16k-mono-s16.wav; do
    echo "$f: $(soxi -r "$f") Hz, $(soxi -c "$f") ch, $(soxi -b "$f") bit, $(soxi -d "$f")"
done
echo "message.txt: $(wc -c <message.txt) bytes, valid UTF-8"
