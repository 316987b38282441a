//! Sans-IO framing of a stream on an analog stereo path (a sound card and
//! a cable, or an audio server's loopback). No cpal here: this module is
//! compiled and tested in every build; `transport::audio` (feature
//! `audio`) only moves its samples to and from a device.
//!
//! A sound card carries two channels of samples in `[-1, 1]` and nothing
//! else: no frames, no start marker, and whatever gain, DC offset and
//! latency the path has. So a transmission is laid out in the signal itself
//! (all lengths in samples at the device rate `fs`; `chip = fs / 12000`):
//!
//! ```text
//! silence   0.3 s of zeros (the output stream settles)
//! preamble  PRE_CHIPS chips of a length-1023 m-sequence, ±PRE_LEVEL, both channels
//! guard     64 chips of zeros
//! header    HEADER_BYTES · 8 bits, BIT_CHIPS chips each (the m-sequence, ±), both channels
//! guard     64 chips of zeros
//! payload   lead_in + message_len pairs: left = sync / sync_scale,
//!           right = (masked − masked_center) / masked_scale
//! tail      0.3 s of zeros (covers the write-to-read latency)
//! ```
//!
//! The receiver finds the preamble by normalised cross-correlation
//! (insensitive to gain, DC and polarity), estimates each channel's gain and
//! DC from it by least squares, reads the header (the stream's
//! [`Header`](crate::frame::Header) frame, which holds no key material, and
//! the [`AnalogScale`], with a CRC), then undoes gain, DC and scale on every
//! payload sample. The payload is centred on zero, so an AC-coupled input
//! only loses the chaos's slowest wander, not a large DC step.
//!
//! [`LevelMeter`] measures peak and RMS per channel in 0.1 s blocks; the
//! decoder refuses input that clips ([`ChannelError::InputClipping`]) or
//! that goes silent mid-stream ([`ChannelError::InputSilent`]).
//!
//! # Source layout
//!
//! `analog/mod.rs` holds the constants, the [`AnalogScale`] and the
//! signal [`Layout`] with its m-sequence; `header.rs` the in-band header
//! block ([`encode_header`], [`decode_header`]); `meter.rs` [`Levels`] and
//! [`LevelMeter`]; `encoder.rs` the [`AnalogEncoder`]; `decoder.rs` the
//! [`AnalogDecoder`] (preamble search, gain/DC fit, header and payload);
//! `tests.rs` the unit tests.

use crate::error::ChannelError;

mod decoder;
mod encoder;
mod header;
mod meter;
#[cfg(test)]
mod tests;

pub use decoder::{AnalogDecoder, ChannelFit, Lock};
pub use encoder::AnalogEncoder;
pub use header::{decode_header, encode_header};
pub use meter::{LevelMeter, Levels};

/// Chips in the preamble (one period of the m-sequence).
pub const PRE_CHIPS: usize = 1023;
/// Amplitude of the preamble and header chips.
pub const PRE_LEVEL: f64 = 0.5;
/// Chips per header bit.
pub const BIT_CHIPS: usize = 8;
/// Size of the in-band header block (bytes, fixed).
pub const HEADER_BYTES: usize = 160;
/// Chips of silence after the preamble and after the header.
pub const GUARD_CHIPS: usize = 64;
/// Seconds of silence before the preamble and after the payload.
pub const SILENCE_S: f64 = 0.3;
/// A sample at or above this magnitude counts as clipped.
pub const CLIP_LEVEL: f32 = 0.999;
/// Normalised correlation above which the preamble counts as found.
pub const DETECT_RHO: f64 = 0.6;
/// Payload pairs per Data frame yielded by the decoder.
pub const DECODE_FRAME_PAIRS: usize = 4096;
/// Peak below which a payload window counts as silent (−100 dBFS).
pub const SILENT_PEAK: f64 = 1e-5;

/// How the two signals are mapped into the `[-1, 1]` of a sound card.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AnalogScale {
    /// Left = sync / sync_scale.
    pub sync_scale: f64,
    /// Right = (masked − masked_center) / masked_scale.
    pub masked_center: f64,
    /// Masked distance from `masked_center` that maps to full scale (±1).
    pub masked_scale: f64,
}

impl AnalogScale {
    /// Checks the scales are usable (finite, positive).
    pub fn validate(&self) -> Result<(), ChannelError> {
        let ok = self.sync_scale.is_finite()
            && self.sync_scale > 0.0
            && self.masked_scale.is_finite()
            && self.masked_scale > 0.0
            && self.masked_center.is_finite();
        if ok {
            Ok(())
        } else {
            Err(ChannelError::BadAnalogHeader {
                why: format!("unusable signal scale {self:?} (scales must be finite and > 0)"),
            })
        }
    }

    /// Device samples for one `[sync, masked]` pair.
    #[inline]
    pub fn to_analog(&self, p: [f64; 2]) -> [f64; 2] {
        [
            p[0] / self.sync_scale,
            (p[1] - self.masked_center) / self.masked_scale,
        ]
    }

    /// The `[sync, masked]` pair a (gain- and DC-corrected) device pair stands for.
    #[inline]
    pub fn from_analog(&self, a: [f64; 2]) -> [f64; 2] {
        [
            a[0] * self.sync_scale,
            a[1] * self.masked_scale + self.masked_center,
        ]
    }
}

/// Samples per chip at `fs`.
pub fn chip_len(fs: u32) -> usize {
    (fs as usize / 12_000).max(1)
}

/// The ±1 chips of the length-1023 m-sequence (x^10 + x^7 + 1, seed all ones).
pub fn m_sequence() -> Vec<f64> {
    let mut reg: u16 = 0x3ff;
    (0..PRE_CHIPS)
        .map(|_| {
            let out = reg & 1;
            let fb = (reg ^ (reg >> 3)) & 1;
            reg = (reg >> 1) | (fb << 9);
            if out == 1 { 1.0 } else { -1.0 }
        })
        .collect()
}

/// Where each part of a transmission lies, relative to the preamble's first sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layout {
    /// Samples per chip.
    pub chip: usize,
    /// Samples of silence before the preamble.
    pub silence: usize,
    /// Length of the preamble, in samples.
    pub preamble: usize,
    /// Offset of the in-band header, in samples.
    pub header_at: usize,
    /// Length of the in-band header, in samples.
    pub header_len: usize,
    /// Offset of the first payload sample, in samples.
    pub payload_at: usize,
}

impl Layout {
    /// The layout at a device rate of `fs` Hz.
    pub fn new(fs: u32) -> Layout {
        let chip = chip_len(fs);
        let preamble = PRE_CHIPS * chip;
        let header_at = preamble + GUARD_CHIPS * chip;
        let header_len = HEADER_BYTES * 8 * BIT_CHIPS * chip;
        Layout {
            chip,
            silence: (SILENCE_S * fs as f64).round() as usize,
            preamble,
            header_at,
            header_len,
            payload_at: header_at + header_len + GUARD_CHIPS * chip,
        }
    }
}
