//! One parameter point classified on the exact flow: its class, period,
//! largest exponent and last section points ([`Column`]), as a bifurcation
//! column or a lyapunov-map cell.

use chaomask_core::Params;
use chaomask_core::orbit::{OrbitClass, SpectrumConfig};

pub(super) struct Column {
    pub(super) value: f64,
    pub(super) class: OrbitClass,
    pub(super) period_k: Option<usize>,
    pub(super) lambda1: f64,
    pub(super) points: Vec<[f64; 2]>,
}

/// Classify one parameter point, keeping the last `keep` section points.
pub(super) fn column(p: &Params, value: f64, cfg: &SpectrumConfig, keep: usize) -> Column {
    use chaomask_core::flow::{Flow, Pwa, settle_flow};
    let fail = |class| Column {
        value,
        class,
        period_k: None,
        lambda1: f64::NAN,
        points: Vec::new(),
    };
    if p.validate().is_err() {
        return fail(OrbitClass::Unbounded);
    }
    let Ok(mut f) = Flow::new(
        Pwa::jerk(p),
        &chaomask_core::link::plan::BASE_STATE,
        cfg.h,
        Some(0),
    ) else {
        return fail(OrbitClass::Unbounded);
    };
    if settle_flow(&mut f, cfg.transient).is_err() {
        return fail(OrbitClass::Unbounded);
    }
    let mut pts = Vec::new();
    let Ok(l) = chaomask_core::orbit::flow_spectrum(&mut f, cfg.duration, cfg.renorm, &mut |c| {
        if c.switch == 0 && c.upward {
            pts.push([c.z[1], c.z[2]]);
        }
    }) else {
        return fail(OrbitClass::Unbounded);
    };
    let scale = chaomask_core::orbit::section_scale(&pts);
    let k =
        chaomask_core::orbit::detect_period(&pts, chaomask_core::orbit::FLOW_PERIOD_TOL * scale);
    let class = if pts.len() < 2 {
        OrbitClass::Equilibrium
    } else if k.is_some() {
        OrbitClass::Periodic
    } else if l[0] > chaomask_core::orbit::CHAOS_MIN_EXPONENT {
        OrbitClass::Chaotic
    } else {
        // A fixed record is no evidence of a torus: a slow cycle looks the
        // same (`chaomask orbit` follows such a point until it decides).
        OrbitClass::Undetermined
    };
    let from = pts.len().saturating_sub(keep);
    Column {
        value,
        class,
        period_k: k,
        lambda1: l[0],
        points: pts[from..].to_vec(),
    }
}
