//! One run: the link plan per carrier, and one transmitter → channel →
//! receiver pass in-process.

use anyhow::Result;
use chaomask_channel::{ImpairContext, ImpairSpec, Impairments, WireFormat};
use chaomask_core::filter::Fir;
use chaomask_core::link::{
    Coupling, Design, LinkPlan, MasterMap, Quant, Receiver, SlaveMap, Transmitter, receiver_start,
};
use chaomask_core::metrics::{seg_snr_db, snr_db};
use chaomask_core::{Params, metrics};

use super::grid::Point;

/// splitmix64: a run's seed from the base seed, point and replicate.
pub(super) fn run_seed(base: u64, point: usize, rep: u32) -> u64 {
    let mut z = base ^ (point as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ ((rep as u64) << 48);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// What depends only on the key and the time scale: computed once.
/// Everything a carrier's runs share: the link plan (core).
pub(super) type Scale = LinkPlan;

/// The plan for one carrier: the key's parameters, and its initial state
/// when the key file gives one (as `chaomask-tx` plans it).
pub(super) fn scale(
    p: &Params,
    initial: Option<[f64; 3]>,
    carrier: f64,
    fs: f64,
    nu: f64,
) -> Result<Scale> {
    let design = Design::Injection {
        sigma: chaomask_core::link::DESIGN_SIGMA,
    };
    Ok(LinkPlan::with_nu(
        p, fs, carrier, nu, design, initial, None,
    )?)
}

/// What became of a run's receiver, as the CSV and the table label it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum RunStatus {
    /// Locked when the message started.
    Ok,
    /// Finite, but its sync error at the message start was above the
    /// lock threshold: a wrong key, a coupling too weak, a channel that
    /// changes the sync signal (its scores are still what it recovered).
    NotLocked,
    /// The receiver ran off: a non-finite state or an error beyond
    /// [`DIVERGED_E2`] times the sync signal's RMS. Its scores are not
    /// measurements and are left out of the point's mean.
    Diverged,
}

/// A sync error this many times the sync signal's RMS is a receiver that
/// ran off, not one that is merely unlocked (the attractor spans a few).
pub(super) const DIVERGED_E2: f64 = 1e3;

/// The wire's lock threshold on |e2| (as `chaomask-rx` judges it: 1e-5
/// on an f32 wire, 1e-9 on f64) or, when the channel itself moves the
/// sync signal more, 8 times the RMS of what it changed during the lead-in.
pub(super) const LOCK_NOISE_FACTOR: f64 = 8.0;

impl RunStatus {
    pub(super) fn as_str(self) -> &'static str {
        match self {
            RunStatus::Ok => "ok",
            RunStatus::NotLocked => "not-locked",
            RunStatus::Diverged => "diverged",
        }
    }

    pub(super) fn parse(s: &str) -> Option<RunStatus> {
        [RunStatus::Ok, RunStatus::NotLocked, RunStatus::Diverged]
            .into_iter()
            .find(|r| r.as_str() == s)
    }
}

pub(super) struct RunResult {
    pub(super) snr: f64,
    pub(super) seg: f64,
    pub(super) corr: f64,
    pub(super) snr_pf: f64,
    pub(super) status: RunStatus,
}

#[allow(clippy::too_many_arguments)]
pub(super) fn run_one(
    key: &Params,
    sc: &Scale,
    coupling: Coupling,
    pt: &Point,
    msg: &[f64],
    msg_rms: f64,
    fs: f64,
    extra: Option<&ImpairSpec>,
    pf: Option<&Fir>,
    seed: u64,
) -> Result<RunResult> {
    let gain = sc.gain(pt.mask, pt.level_db, msg_rms);
    let (rec, status) = transmit(key, sc, coupling, pt, msg, gain, fs, extra, seed)?;
    let snr_pf = match pf {
        Some(f) => snr_db(msg, &f.apply(&rec)),
        None => f64::NAN,
    };
    Ok(RunResult {
        status,
        snr: snr_db(msg, &rec),
        seg: seg_snr_db(msg, &rec),
        corr: metrics::correlation(msg, &rec),
        snr_pf,
    })
}

/// One transmitter → channel → receiver pass of `msg` sent at `gain`
/// (the level rule's, `Scale::gain`): what the receiver recovered,
/// divided by `gain` (the message's own units), and its status.
#[allow(clippy::too_many_arguments)]
pub(super) fn transmit(
    key: &Params,
    sc: &Scale,
    coupling: Coupling,
    pt: &Point,
    msg: &[f64],
    gain: f64,
    fs: f64,
    extra: Option<&ImpairSpec>,
    seed: u64,
) -> Result<(Vec<f64>, RunStatus)> {
    // The same seeded starts as `chaomask-tx --seed s` and
    // `chaomask-rx --seed s+1` (core::link::plan).
    let x0 = sc.master_start(seed)?;
    let y0 = receiver_start(seed.wrapping_add(1));
    let k = pt.mask.index();
    let mut tx = Transmitter {
        master: MasterMap::new(*key, sc.dt, Quant::None, x0),
        mask: pt.mask,
    };
    let rx_key = if pt.mismatch != 0.0 {
        key.perturbed(&pt.mismatch_param, pt.mismatch)?
    } else {
        *key
    };
    let mut rx = Receiver {
        slave: SlaveMap::with_coupling(rx_key, coupling, sc.dt, Quant::None, y0),
        mask: pt.mask,
    };
    let mut spec = String::new();
    if pt.snr_masked.is_finite() || pt.snr_sync.is_finite() {
        spec.push_str(&format!(
            "awgn:sync={}dB,masked={}dB",
            pt.snr_sync, pt.snr_masked
        ));
    }
    if let Some(b) = pt.bits {
        if !spec.is_empty() {
            spec.push(';');
        }
        spec.push_str(&format!("quantize:{b}"));
    }
    let mut spec: ImpairSpec = if spec.is_empty() {
        ImpairSpec::default()
    } else {
        spec.parse()?
    };
    if let Some(e) = extra {
        spec.samples.extend(e.samples.iter().cloned());
    }
    let s = &sc.stats;
    let msg_peak = gain * msg.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let f = chaomask_core::link::FullScale::of(s, pt.mask, msg_peak);
    let ctx = ImpairContext {
        sample_rate: fs,
        sync_rms: s.std[1],
        masked_rms: s.std[k],
        sync_full_scale: f.sync,
        masked_center: f.masked_center,
        masked_full_scale: f.masked,
    };
    let mut imp = if spec.samples.is_empty() {
        None
    } else {
        Some(Impairments::new(&spec, &ctx, seed ^ 0xA5A5)?)
    };
    let lead = sc.lead_in as usize;
    let total = lead + msg.len();
    const BLOCK: usize = 4096;
    let mut m = vec![0.0; BLOCK];
    let mut pairs = vec![[0.0; 2]; BLOCK];
    let mut out = vec![0.0; BLOCK];
    let mut e2 = vec![0.0; BLOCK];
    let mut rec = Vec::with_capacity(msg.len());
    let mut at = 0;
    // What the channel did to the sync signal during the lead-in (its
    // sum of squares), the sync error at the lead-in's last sample, and
    // the largest sync error (a receiver that ran off).
    let (mut moved2, mut e2_at_message, mut e2_max) = (0.0f64, f64::NAN, 0.0f64);
    let mut clean_sync = vec![0.0; BLOCK];
    while at < total {
        let n = BLOCK.min(total - at);
        for (i, v) in m[..n].iter_mut().enumerate() {
            let j = at + i;
            *v = if j >= lead { msg[j - lead] * gain } else { 0.0 };
        }
        tx.process_into(&m[..n], &mut pairs[..n]);
        for (c, p) in clean_sync[..n].iter_mut().zip(&pairs[..n]) {
            *c = p[0];
        }
        if !pt.wire_f64 {
            // the network transports' default f32 wire
            for p in pairs[..n].iter_mut() {
                *p = WireFormat::F32.round_pair(*p);
            }
        }
        if let Some(i) = imp.as_mut() {
            i.process(&mut pairs[..n]);
        }
        rx.process_into(&pairs[..n], &mut out[..n], &mut e2[..n]);
        for i in 0..n {
            let e = e2[i];
            // NaN too: a receiver whose state went non-finite.
            if e.is_nan() || e > e2_max {
                e2_max = if e.is_nan() { f64::INFINITY } else { e };
            }
            if at + i < lead {
                let d = pairs[i][0] - clean_sync[i];
                moved2 += d * d;
                if at + i + 1 == lead {
                    // the last lead-in sample, as chaomask-rx judges
                    e2_at_message = e;
                }
            }
        }
        for (i, v) in out[..n].iter().enumerate() {
            if at + i >= lead {
                rec.push(v / gain);
            }
        }
        at += n;
    }
    let wire_thr: f64 = if pt.wire_f64 { 1e-9 } else { 1e-5 };
    let thr = wire_thr.max(LOCK_NOISE_FACTOR * (moved2 / lead.max(1) as f64).sqrt());
    // e2_max is infinite, never NaN, for a state gone non-finite; a NaN
    // e2_at_message (no lead-in) is not a lock.
    let ran_off = e2_max > DIVERGED_E2 * s.std[1] || rec.iter().any(|v| !v.is_finite());
    let locked = e2_at_message < thr;
    let status = if ran_off {
        RunStatus::Diverged
    } else if !locked {
        RunStatus::NotLocked
    } else {
        RunStatus::Ok
    };
    Ok((rec, status))
}
