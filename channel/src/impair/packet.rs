//! Packet impairments: the rates ([`PacketImpairments`]), the seeded
//! per-datagram decision ([`PacketImpairer`], [`PacketFate`]) and the
//! [`PacketScheduler`] that applies it to a stream of datagrams.

use rand::RngExt;
use rand::rngs::Xoshiro256PlusPlus;

use super::{ImpairError, ImpairErrorKind as K, MAX_REORDER_DELAY, stream_rng};

/// What to do to datagrams, in percent of all datagrams (0..=100 each, at
/// most 100 together).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PacketImpairments {
    /// Percent dropped.
    pub loss: f64,
    /// Percent held back by 1..=[`MAX_REORDER_DELAY`] later datagrams.
    pub reorder: f64,
    /// Percent sent twice.
    pub duplicate: f64,
}

const PACKET_STREAM: u64 = u64::MAX;

impl PacketImpairments {
    /// No packet is ever lost, delayed or duplicated.
    pub fn is_none(&self) -> bool {
        self.loss == 0.0 && self.reorder == 0.0 && self.duplicate == 0.0
    }

    /// Check each rate is in 0..=100 and that they add up to at most 100.
    pub fn validate(&self) -> Result<(), ImpairError> {
        for (name, percent) in [
            ("loss", self.loss),
            ("reorder", self.reorder),
            ("duplicate", self.duplicate),
        ] {
            if !(0.0..=100.0).contains(&percent) {
                return Err(ImpairError::Part {
                    part: format!("{name}:{percent}%"),
                    kind: K::PercentOutOfRange { name, percent },
                });
            }
        }
        let total = self.loss + self.reorder + self.duplicate;
        if total > 100.0 {
            return Err(ImpairError::PacketTotal { total });
        }
        Ok(())
    }
}

/// What a sender should do with one datagram.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PacketFate {
    /// Send it now.
    Deliver,
    /// Do not send it (loss).
    Drop,
    /// Send it now, twice (duplication).
    DeliverTwice,
    /// Send it after the next `n` datagrams (1..=[`MAX_REORDER_DELAY`]).
    Delay(u32),
}

/// Seeded per-datagram decisions for [`PacketImpairments`].
#[derive(Debug, Clone)]
pub struct PacketImpairer {
    imp: PacketImpairments,
    rng: Xoshiro256PlusPlus,
}

impl PacketImpairer {
    /// The packet stream is derived from `seed` apart from the noise streams,
    /// so one seed can serve both [`Impairments`](super::Impairments) and this.
    pub fn new(imp: PacketImpairments, seed: u64) -> Result<Self, ImpairError> {
        imp.validate()?;
        Ok(PacketImpairer {
            imp,
            rng: stream_rng(seed, PACKET_STREAM),
        })
    }

    /// The fate of the next datagram. One uniform draw picks among drop
    /// (`loss`%), delay (`reorder`%), twice (`duplicate`%) and deliver.
    pub fn fate(&mut self) -> PacketFate {
        let p = &self.imp;
        if p.loss == 0.0 && p.reorder == 0.0 && p.duplicate == 0.0 {
            return PacketFate::Deliver;
        }
        let u = self.rng.random::<f64>() * 100.0;
        if u < p.loss {
            PacketFate::Drop
        } else if u < p.loss + p.reorder {
            PacketFate::Delay(self.rng.random_range(1..=MAX_REORDER_DELAY))
        } else if u < p.loss + p.reorder + p.duplicate {
            PacketFate::DeliverTwice
        } else {
            PacketFate::Deliver
        }
    }
}

/// Applies [`PacketImpairer`] fates to a sequence of datagrams: push each in
/// send order and send what comes out, in order.
#[derive(Debug, Clone)]
pub struct PacketScheduler<T> {
    fates: PacketImpairer,
    /// Held-back datagrams and how many more pushes until they go.
    held: Vec<(u32, T)>,
}

impl<T: Clone> PacketScheduler<T> {
    /// A scheduler drawing fates for `imp` from a PRNG seeded with `seed`.
    pub fn new(imp: PacketImpairments, seed: u64) -> Result<Self, ImpairError> {
        Ok(PacketScheduler {
            fates: PacketImpairer::new(imp, seed)?,
            held: Vec::new(),
        })
    }

    /// Decide `packet`'s fate and append to `out` what should be sent now:
    /// `packet` (none, once or twice), then any held-back datagrams whose
    /// delay has run out. Returns the fate.
    pub fn push(&mut self, packet: T, out: &mut Vec<T>) -> PacketFate {
        let fate = self.fates.fate();
        match fate {
            PacketFate::Drop => {}
            PacketFate::Deliver => out.push(packet.clone()),
            PacketFate::DeliverTwice => {
                out.push(packet.clone());
                out.push(packet.clone());
            }
            PacketFate::Delay(_) => {}
        }
        // Count this push against the ones held earlier, then hold this one.
        let mut i = 0;
        while i < self.held.len() {
            self.held[i].0 -= 1;
            if self.held[i].0 == 0 {
                out.push(self.held.remove(i).1);
            } else {
                i += 1;
            }
        }
        if let PacketFate::Delay(n) = fate {
            self.held.push((n, packet));
        }
        fate
    }

    /// Append every held-back datagram to `out` (at the end of a stream).
    pub fn flush(&mut self, out: &mut Vec<T>) {
        out.extend(self.held.drain(..).map(|(_, p)| p));
    }
}
