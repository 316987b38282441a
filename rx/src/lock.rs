//! Lock tracking over the stream: the sync time within the lead-in, the
//! re-lock after gaps, the residual error over the message; and whether
//! the stream CRC could be checked.

/// Whether the stream CRC can be checked, and its result.
#[derive(Default)]
pub(crate) struct Crc32Note {
    /// Samples were skipped or overlapped, so the CRC cannot match.
    pub(crate) broken: bool,
    pub(crate) ok: Option<bool>,
}

/// A sync error beyond this (or not a number) means the receiver has left
/// any attractor of the family (they span a few units): it diverged.
pub(crate) const DIVERGED_E2: f64 = 1e6;

/// Tracks locking: sync time in the lead-in, resync after gaps, residual,
/// and the first sample where the receiver diverged.
#[derive(Default)]
pub(crate) struct LockTracker {
    pub(crate) thr: f64,
    pub(crate) lead_in: u64,
    pub(crate) last_unlocked_lead: Option<u64>,
    pub(crate) locked_at_message: Option<bool>,
    pub(crate) e2_sum2: f64,
    pub(crate) e2_n: u64,
    pub(crate) e2_max: f64,
    pub(crate) gap_start: Option<u64>,
    pub(crate) resyncs: Vec<u64>,
    /// The first sample whose |e2| was not finite or beyond
    /// [`DIVERGED_E2`].
    pub(crate) diverged_at: Option<u64>,
}

impl LockTracker {
    pub(crate) fn push(&mut self, first: u64, e2: &[f64]) {
        if self.diverged_at.is_none()
            && let Some(i) = e2.iter().position(|&e| e.is_nan() || e.abs() > DIVERGED_E2)
        {
            self.diverged_at = Some(first + i as u64);
        }
        // The lead-in part (lock time), then the message part (residual),
        // as two plain loops: this runs for every sample.
        let n_lead = (self.lead_in.saturating_sub(first) as usize).min(e2.len());
        for (i, &e) in e2[..n_lead].iter().enumerate() {
            if e >= self.thr {
                self.last_unlocked_lead = Some(first + i as u64);
            }
        }
        if n_lead > 0 && first + n_lead as u64 == self.lead_in {
            self.locked_at_message = Some(e2[n_lead - 1] < self.thr);
        }
        let (mut s2, mut mx) = (0.0f64, self.e2_max);
        for &e in &e2[n_lead..] {
            s2 += e * e;
            mx = mx.max(e);
        }
        self.e2_sum2 += s2;
        self.e2_n += (e2.len() - n_lead) as u64;
        self.e2_max = mx;
        if let Some(g) = self.gap_start
            && let Some(i) = e2.iter().position(|&e| e < self.thr)
        {
            self.resyncs.push(first + i as u64 - g);
            self.gap_start = None;
        }
    }
    pub(crate) fn gap(&mut self, resume_at: u64) {
        if self.gap_start.is_none() {
            self.gap_start = Some(resume_at);
        }
    }
}
