//! [`AnalogEncoder`]: a transmission's device samples (silence, preamble,
//! header, guards, scaled payload, tail) as interleaved stereo `f32`.

use super::{
    AnalogScale, BIT_CHIPS, GUARD_CHIPS, Layout, PRE_CHIPS, PRE_LEVEL, encode_header, m_sequence,
};
use crate::error::ChannelError;
use crate::frame::Header;

/// Builds the device samples of a transmission (interleaved stereo f32).
#[derive(Debug, Clone)]
pub struct AnalogEncoder {
    fs: u32,
    layout: Layout,
    scale: Option<AnalogScale>,
    /// Payload samples that had to be clamped into [-1, 1].
    pub clipped: u64,
    /// Largest |device sample| of the payload.
    pub peak: f64,
}

impl AnalogEncoder {
    /// An encoder for a device at `fs` Hz.
    pub fn new(fs: u32) -> AnalogEncoder {
        AnalogEncoder {
            fs,
            layout: Layout::new(fs),
            scale: None,
            clipped: 0,
            peak: 0.0,
        }
    }

    /// Where each part of the transmission lies at this rate.
    pub fn layout(&self) -> Layout {
        self.layout
    }

    /// Silence, preamble, header and guards, appended to `out`. The
    /// header's rate must be the device rate.
    pub fn prelude(
        &mut self,
        h: &Header,
        scale: &AnalogScale,
        out: &mut Vec<f32>,
    ) -> Result<(), ChannelError> {
        if h.sample_rate != self.fs {
            return Err(ChannelError::BadAnalogHeader {
                why: format!(
                    "the stream runs at {} Hz but the device at {} Hz; run the simulation at the device rate",
                    h.sample_rate, self.fs
                ),
            });
        }
        let block = encode_header(h, scale)?;
        self.scale = Some(*scale);
        let l = self.layout;
        let seq = m_sequence();
        let zeros = |out: &mut Vec<f32>, n: usize| out.extend(std::iter::repeat_n(0.0f32, 2 * n));
        zeros(out, l.silence);
        for c in &seq {
            for _ in 0..l.chip {
                let v = (PRE_LEVEL * c) as f32;
                out.extend_from_slice(&[v, v]);
            }
        }
        zeros(out, GUARD_CHIPS * l.chip);
        for (i, bit) in bits(&block).enumerate() {
            let sign = if bit { 1.0 } else { -1.0 };
            for j in 0..BIT_CHIPS {
                let v = (PRE_LEVEL * sign * seq[(i * BIT_CHIPS + j) % PRE_CHIPS]) as f32;
                for _ in 0..l.chip {
                    out.extend_from_slice(&[v, v]);
                }
            }
        }
        zeros(out, GUARD_CHIPS * l.chip);
        Ok(())
    }

    /// Scaled payload pairs appended to `out`, clamped into [-1, 1].
    pub fn payload(&mut self, pairs: &[[f64; 2]], out: &mut Vec<f32>) -> Result<(), ChannelError> {
        let Some(scale) = self.scale else {
            return Err(ChannelError::OutOfOrder {
                what: "payload before the audio prelude (Header frame)".into(),
            });
        };
        for p in pairs {
            for v in scale.to_analog(*p) {
                let a = v.abs();
                self.peak = self.peak.max(a);
                if a > 1.0 {
                    self.clipped += 1;
                }
                out.push(v.clamp(-1.0, 1.0) as f32);
            }
        }
        Ok(())
    }

    /// The trailing silence.
    pub fn tail(&self, out: &mut Vec<f32>) {
        out.extend(std::iter::repeat_n(0.0f32, 2 * self.layout.silence));
    }
}

fn bits(bytes: &[u8]) -> impl Iterator<Item = bool> + '_ {
    bytes
        .iter()
        .flat_map(|b| (0..8).map(move |i| (b >> (7 - i)) & 1 == 1))
}
