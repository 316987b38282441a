//! One run: the link plan per carrier, and one transmitter → channel →
//! receiver pass in-process.

use anyhow::Result;
use chaomask_channel::{ImpairContext, ImpairSpec, Impairments};
use chaomask_core::filter::Fir;
use chaomask_core::link::plan::BASE_STATE;
use chaomask_core::link::{
    Coupling, Design, LinkPlan, MasterMap, Quant, Receiver, SlaveMap, Transmitter, master_start,
    receiver_start,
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

pub(super) fn scale(p: &Params, carrier: f64, fs: f64, nu: f64) -> Result<Scale> {
    let design = Design::Injection {
        sigma: chaomask_core::link::DESIGN_SIGMA,
    };
    Ok(LinkPlan::with_peak(
        p, fs, carrier, nu, design, BASE_STATE, None,
    )?)
}

pub(super) struct RunResult {
    pub(super) snr: f64,
    pub(super) seg: f64,
    pub(super) corr: f64,
    pub(super) snr_pf: f64,
}

#[allow(clippy::too_many_arguments)]
pub(super) fn run_one(
    key: &Params,
    sc: &Scale,
    pt: &Point,
    msg: &[f64],
    msg_rms: f64,
    fs: f64,
    extra: Option<&ImpairSpec>,
    pf: Option<&Fir>,
    seed: u64,
) -> Result<RunResult> {
    // The same seeded starts as `chaomask-tx --seed s` and
    // `chaomask-rx --seed s+1` (core::link::plan).
    let x0 = master_start(key, BASE_STATE, seed)?;
    let y0 = receiver_start(seed.wrapping_add(1));
    let k = pt.mask.index();
    let gain = sc.gain(pt.mask, pt.level_db, msg_rms);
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
        slave: SlaveMap::with_coupling(
            rx_key,
            pt.beta
                .map(|beta| Coupling::Held { beta })
                .unwrap_or(sc.coupling),
            sc.dt,
            Quant::None,
            y0,
        ),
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
    while at < total {
        let n = BLOCK.min(total - at);
        for (i, v) in m[..n].iter_mut().enumerate() {
            let j = at + i;
            *v = if j >= lead { msg[j - lead] * gain } else { 0.0 };
        }
        tx.process_into(&m[..n], &mut pairs[..n]);
        if !pt.wire_f64 {
            // the network transports' default f32 wire
            for p in pairs[..n].iter_mut() {
                *p = [p[0] as f32 as f64, p[1] as f32 as f64];
            }
        }
        if let Some(i) = imp.as_mut() {
            i.process(&mut pairs[..n]);
        }
        rx.process_into(&pairs[..n], &mut out[..n], &mut e2[..n]);
        for (i, v) in out[..n].iter().enumerate() {
            if at + i >= lead {
                rec.push(v / gain);
            }
        }
        at += n;
    }
    let snr_pf = match pf {
        Some(f) => snr_db(msg, &f.apply(&rec)),
        None => f64::NAN,
    };
    Ok(RunResult {
        snr: snr_db(msg, &rec),
        seg: seg_snr_db(msg, &rec),
        corr: metrics::correlation(msg, &rec),
        snr_pf,
    })
}
