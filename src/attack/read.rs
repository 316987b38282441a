//! Reading a transmission file: the header and the public samples, bounded
//! in memory.

use std::path::Path;

use anyhow::{Result, bail};
use chaomask_channel::transport::FileReceiver;
use chaomask_channel::{Frame, Header};
use chaomask_core::eavesdrop::Recording;
use chaomask_core::link::MaskState;

/// Most samples a transmission may hold (about 17 min at 16 kHz); the
/// attacks keep several full-length f64 signals in memory.
pub const MAX_SAMPLES: u64 = 1 << 24;

/// What the eavesdropper has: the header (for the message's format) and
/// the public samples with the header's numbers ([`Recording`], which the
/// attacks take).
pub struct Transmission {
    pub header: Header,
    pub rec: Recording,
}

impl std::ops::Deref for Transmission {
    type Target = Recording;
    fn deref(&self) -> &Recording {
        &self.rec
    }
}

/// Reads a whole transmission file into memory (bounded by [`MAX_SAMPLES`]).
pub fn read_transmission(path: &Path) -> Result<Transmission> {
    // Its errors name the file.
    let mut rx = FileReceiver::open(path)?;
    let header = match rx.recv()? {
        Some(Frame::Header(h)) => h,
        _ => bail!("{} does not start with a stream header", path.display()),
    };
    let planned = header
        .lead_in
        .saturating_add(header.message_len.unwrap_or(0));
    if planned > MAX_SAMPLES {
        bail!(
            "{} plans {planned} samples; the attack holds at most {MAX_SAMPLES} in memory (cut the message shorter)",
            path.display()
        );
    }
    // Sized by what arrives, not by the header's claim.
    let mut sync = Vec::with_capacity(planned.min(1 << 16) as usize);
    let mut masked = Vec::with_capacity(planned.min(1 << 16) as usize);
    while let Some(f) = rx.recv()? {
        match f {
            Frame::Header(_) => bail!("{}: a second header mid-stream", path.display()),
            Frame::End(_) => break,
            Frame::Data(d) => {
                if sync.len() as u64 + d.pairs.len() as u64 > MAX_SAMPLES {
                    bail!(
                        "{} holds more than {MAX_SAMPLES} samples, the most the attack keeps in memory",
                        path.display()
                    );
                }
                for p in &d.pairs {
                    sync.push(p[0]);
                    masked.push(p[1]);
                }
            }
        }
    }
    if sync.len() < 64 {
        bail!(
            "{} holds only {} samples; the attacks need at least 64",
            path.display(),
            sync.len()
        );
    }
    let mask = MaskState::from_number(header.masked_state).ok_or_else(|| {
        anyhow::anyhow!(
            "header names masked state {} (expected 1 or 3)",
            header.masked_state
        )
    })?;
    let rec = Recording {
        dt: header.dt,
        sample_rate: header.sample_rate as f64,
        lead_in: header.lead_in,
        message_len: header.message_len.unwrap_or(0),
        msg_gain: header.msg_gain,
        mask,
        sync,
        masked,
    };
    Ok(Transmission { header, rec })
}
