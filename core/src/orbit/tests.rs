use super::*;
use crate::params::Params;
use crate::system::{ControlLaw, Gains};

const X0: [f64; 3] = [0.1, 0.0, 0.0];

#[test]
fn paper_point_is_a_stable_period_4_cycle_by_three_estimators() {
    let p = Params::PAPER;
    let cfg = SpectrumConfig::default();
    let c = classify_flow(&p, X0, &cfg).unwrap();
    assert_eq!(c.class, OrbitClass::Periodic, "{}", c.why);
    let o = c.periodic.as_ref().unwrap();
    assert_eq!(o.k, 4);
    // The independent check's period: 4.72 + 7.15 + 5.89 + 8.20.
    assert!((o.period - 25.96).abs() < 0.02, "period {}", o.period);
    let l = c.lyapunov.unwrap();
    assert!(l[0].abs() < 0.005, "largest exponent {}", l[0]);
    assert!((l.iter().sum::<f64>() - p.c).abs() < 1e-3, "sum {l:?}");
    // One multiplier is 1 (along the flow), the others inside the
    // unit circle; their product is exp(c T) (det S = 1).
    assert!((o.floquet[0].abs - 1.0).abs() < 1e-6, "{:?}", o.floquet);
    assert!(o.floquet[1].abs < 1.0);
    let prod: f64 = o.floquet.iter().map(|m| m.abs).product();
    assert!(
        (prod.ln() - p.c * o.period).abs() < 1e-4,
        "{prod} vs {}",
        (p.c * o.period).exp()
    );
    // QR spectrum against ln|mu| / T.
    for i in 0..3 {
        assert!(
            (l[i] - o.floquet_exponents[i]).abs() < 0.005,
            "{i}: QR {} vs Floquet {}",
            l[i],
            o.floquet_exponents[i]
        );
    }
    // Two-trajectory estimate on the exact flow.
    let tt = two_trajectory_exponent(&p, X0, &cfg, 1e-8).unwrap();
    assert!(tt.abs() < 0.005, "two-trajectory {tt}");
}

#[test]
fn a_chaotic_point_agrees_across_estimators_and_sums_to_the_trace() {
    // c = -0.63: broadband section (science notes).
    let p = Params {
        c: -0.63,
        ..Params::PAPER
    };
    let cfg = SpectrumConfig {
        duration: 4000.0,
        ..SpectrumConfig::default()
    };
    let c = classify_flow(&p, X0, &cfg).unwrap();
    assert_eq!(c.class, OrbitClass::Chaotic, "{}", c.why);
    let l = c.lyapunov.unwrap();
    assert!((l.iter().sum::<f64>() - p.c).abs() < 1e-3, "sum {l:?}");
    assert!(l[1].abs() < 0.01, "the flow direction's exponent {}", l[1]);
    let tt = two_trajectory_exponent(&p, X0, &cfg, 1e-8).unwrap();
    assert!(
        (tt - l[0]).abs() < 0.15 * l[0],
        "two-trajectory {tt} vs QR {}",
        l[0]
    );
    let ky = c.kaplan_yorke.unwrap();
    assert!((2.0..3.0).contains(&ky), "KY {ky}");
}

#[test]
fn conditional_spectrum_locks_for_strong_gain_and_not_without() {
    let p = Params::PAPER;
    let cfg = SpectrumConfig {
        duration: 1000.0,
        ..SpectrumConfig::default()
    };
    let with = conditional_spectrum(&p, ControlLaw::Linear(Gains::beta(-10.0)), X0, &cfg).unwrap();
    assert!(with[0] < -0.01, "{with:?}");
    let without = conditional_spectrum(&p, ControlLaw::Linear(Gains::default()), X0, &cfg).unwrap();
    // Uncoupled, the slave's spectrum is the master's: about 0 on the cycle.
    assert!(without[0].abs() < 0.01, "{without:?}");
    // The trace of the slave block with u = beta e2 is still c.
    assert!((with.iter().sum::<f64>() - p.c).abs() < 1e-3, "{with:?}");
}

#[test]
fn unbounded_and_equilibrium_are_told_apart() {
    let q = Params {
        c: 0.5,
        ..Params::PAPER
    };
    let c = classify_flow(&q, X0, &SpectrumConfig::default()).unwrap();
    assert_eq!(c.class, OrbitClass::Unbounded, "{}", c.why);
    // A stable equilibrium in the x >= 0 mode: f = -0.3 x + 0.15
    // there (s^3 + 0.66 s^2 + s + 0.3 is Hurwitz), at x1 = 0.5.
    let e = Params {
        a_pos: -0.3,
        u_pos: 0.15,
        ..Params::PAPER
    };
    let c = classify_flow(&e, [0.6, 0.0, 0.0], &SpectrumConfig::default()).unwrap();
    assert_eq!(c.class, OrbitClass::Equilibrium, "{}", c.why);
    assert!((c.end[0] - 0.5).abs() < 1e-6);
}

#[test]
fn period_detection() {
    let cyc = [[1.0, 0.0], [2.0, 0.5], [3.0, -1.0]];
    let pts: Vec<[f64; 2]> = (0..60).map(|i| cyc[i % 3]).collect();
    assert_eq!(detect_period(&pts, 1e-9), Some(3));
    let noisy: Vec<[f64; 2]> = (0..60).map(|i| [(i as f64 * 1.7).sin(), 0.0]).collect();
    assert_eq!(detect_period(&noisy, 1e-3), None);
}
