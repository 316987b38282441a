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

/// The conditional exponent on the synchronised state of the paper's
/// values, three ways: the Floquet exponent of the slave's error monodromy
/// over one period of the master's cycle (exact), the QR spectrum of the
/// error tangent along the master's flow, and two trajectories on the
/// coupled flow. With `u = beta e2` it is positive from 0 to about -1.28
/// (nothing locks there, whatever the root locus says) and negative beyond.
#[test]
fn conditional_exponent_on_the_paper_cycle_three_ways() {
    let p = Params::PAPER;
    let cfg = SpectrumConfig::default();
    let c = classify_flow(&p, X0, &cfg).unwrap();
    let o = c.periodic.expect("the paper's point is periodic");
    for beta in [-0.5, -0.75, -1.0, -1.18, -1.38, -2.0, -10.0] {
        let law = ControlLaw::Linear(Gains::beta(beta));
        let fl = conditional_floquet(&p, law, &o, 0.05).unwrap();
        let qr = conditional_spectrum(&p, law, X0, &cfg).unwrap();
        let tt = conditional_two_trajectory(&p, law, X0, &cfg, 1e-8).unwrap();
        // det S = 1 and the trace of every error matrix is c: the spectrum
        // sums to c, the multipliers multiply to exp(c T).
        assert!(
            (qr.iter().sum::<f64>() - p.c).abs() < 1e-9,
            "{beta}: {qr:?}"
        );
        let prod: f64 = fl.multipliers.iter().map(|m| m.abs).product();
        assert!((prod.ln() - p.c * fl.period).abs() < 1e-6, "{beta}: {prod}");
        assert!((fl.period - o.period).abs() < 1e-9);
        assert!(
            (qr[0] - fl.exponents[0]).abs() < 2e-3,
            "{beta}: QR {} vs Floquet {}",
            qr[0],
            fl.exponents[0]
        );
        assert!(
            (tt - qr[0]).abs() < 1e-3,
            "{beta}: two trajectories {tt} vs QR {}",
            qr[0]
        );
        if beta > -1.2 {
            assert!(fl.exponents[0] > 0.005, "{beta}: {:?}", fl.exponents);
        } else if beta < -1.35 {
            assert!(fl.exponents[0] < -0.005, "{beta}: {:?}", fl.exponents);
        }
    }
}

/// A coupled slave started on the master drifts off an unstable
/// synchronised state by rounding; the error tangent does not, so its
/// exponent stays that of the synchronised state. On the default key at
/// beta = -1.5 the two QR estimates differ; the two-trajectory estimate
/// (renormalised, so it stays near the synchronised state) sides with the
/// error tangent, over 20 starts.
#[test]
fn conditional_exponent_agrees_with_two_trajectories_on_a_chaotic_master() {
    let p = Params::DEFAULT;
    let cfg = SpectrumConfig::default();
    let starts = seeded_starts(X0, 20, 3);
    for beta in [-1.5, -3.0, -10.0] {
        let law = ControlLaw::Linear(Gains::beta(beta));
        let (mut qr, mut tt) = (Vec::new(), Vec::new());
        for x0 in &starts {
            qr.push(conditional_spectrum(&p, law, *x0, &cfg).unwrap()[0]);
            tt.push(conditional_two_trajectory(&p, law, *x0, &cfg, 1e-8).unwrap());
        }
        let (q, t) = (
            crate::windows::quartiles(&qr).unwrap(),
            crate::windows::quartiles(&tt).unwrap(),
        );
        assert!(
            (q[1] - t[1]).abs() < 0.01,
            "{beta}: median QR {q:?} vs two trajectories {t:?}"
        );
        assert_eq!(q[1] > 0.0, t[1] > 0.0, "{beta}: {q:?} {t:?}");
    }
}

/// A slowly attracting cycle (a = -5.8, c = -0.70: period-4, T = 26.1813,
/// non-trivial multiplier 0.9915) is followed until its section points
/// have converged, with the default settings, from every start: periodic,
/// never quasi-periodic by a fixed record.
#[test]
fn a_slow_cycle_is_followed_until_it_has_converged() {
    let p = Params {
        c: -0.70,
        ..Params::PAPER
    };
    let cfg = SpectrumConfig::default();
    for x0 in seeded_starts(X0, 6, 1) {
        let c = classify_flow(&p, x0, &cfg).unwrap();
        assert_eq!(c.class, OrbitClass::Periodic, "{x0:?}: {}", c.why);
        let o = c.periodic.unwrap();
        assert_eq!(o.k, 4);
        assert!((o.period - 26.18).abs() < 0.02, "period {}", o.period);
        assert!((o.floquet[1].abs - 0.9915).abs() < 1e-3, "{:?}", o.floquet);
        // It took longer than the minimum record, within the cap.
        assert!(c.duration > cfg.duration && c.duration <= cfg.max_duration);
    }
    // Closer to the cycle's bifurcation the multiplier is 0.9952: still
    // periodic with the default settings.
    let slower = Params {
        c: -0.70004,
        ..Params::PAPER
    };
    let c = classify_flow(&slower, X0, &cfg).unwrap();
    assert_eq!(c.class, OrbitClass::Periodic, "{}", c.why);
    let mu = c.periodic.unwrap().floquet[1].abs;
    assert!(mu > 0.995 && mu < 0.996, "{mu}");
}

/// Chaos is decided with confidence from the blocks, and the block
/// statistics are reported; the cap ends an undecided record.
#[test]
fn chaos_is_decided_with_a_stated_confidence() {
    let c = classify_flow(&Params::DEFAULT, X0, &SpectrumConfig::default()).unwrap();
    assert_eq!(c.class, OrbitClass::Chaotic, "{}", c.why);
    let (l, se) = (c.lyapunov.unwrap(), c.lyapunov_stderr.unwrap());
    assert!(
        l[0] - CHAOS_SIGMAS * se[0] > CHAOS_MIN_EXPONENT,
        "{l:?} ± {se:?}"
    );
    assert!(c.blocks >= CONFIDENCE_BLOCKS);
    // The same slow cycle with the cap at the minimum record: not
    // converged, not chaotic, not a torus (the second exponent is
    // negative): undetermined, not quasi-periodic.
    let p = Params {
        c: -0.70,
        ..Params::PAPER
    };
    let short = SpectrumConfig {
        max_duration: 2000.0,
        ..SpectrumConfig::default()
    };
    let c = classify_flow(&p, X0, &short).unwrap();
    assert_eq!(c.class, OrbitClass::Undetermined, "{}", c.why);
}
