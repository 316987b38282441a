use super::*;
use crate::params::Params;
use crate::stepper::rk4_step;
use crate::system::Jerk;

const H: f64 = 0.0096;

#[test]
fn synchronised_state_is_an_exact_fixed_point() {
    for q in [
        Quant::None,
        Quant::F32,
        Quant::Pcm16 {
            scale: 6.0,
            center: 0.0,
        },
    ] {
        let x0 = [0.3, 0.1, -0.2];
        let mut m = MasterMap::new(Params::PAPER, H, q, x0);
        let mut s = SlaveMap::new(Params::PAPER, -10.0, H, q, m.x);
        for _ in 0..100_000 {
            coupled_step(&mut m, &mut s);
            assert_eq!(m.x, s.y, "{q:?}");
        }
    }
}

#[test]
fn slave_locks_from_a_different_state_and_message_comes_back() {
    // f64 wire: exact after the lead-in. In-loop f32 rounding of x2 leaves
    // a dead zone: once |e2| is below the f32 quantum the control is 0 and
    // e1, e3 drift until e2 shows again, so the floor is ~1e-7, not 0.
    for (q, tol) in [(Quant::None, 1e-9), (Quant::F32, 2e-6)] {
        check_lock(q, tol);
    }
}

fn check_lock(q: Quant, tol: f64) {
    let p = Params::PAPER;
    let mut tx = Transmitter {
        master: MasterMap::new(p, H, q, [0.3, 0.1, -0.2]),
        mask: MaskState::X1,
    };
    let mut rx = Receiver {
        slave: SlaveMap::new(p, -10.0, H, q, [-0.5, 0.4, 0.9]),
        mask: MaskState::X1,
    };
    let n = 120_000;
    let msg: Vec<f64> = (0..n)
        .map(|i| {
            if i < 80_000 {
                0.0
            } else {
                0.05 * (i as f64 * 0.01).sin()
            }
        })
        .collect();
    let mut wire = vec![[0.0; 2]; n];
    tx.process_into(&msg, &mut wire);
    let mut out = vec![0.0; n];
    let mut e2 = vec![0.0; n];
    rx.process_into(&wire, &mut out, &mut e2);
    let err: f64 = (80_000..n)
        .map(|i| (out[i] - msg[i]).abs())
        .fold(0.0, f64::max);
    assert!(err < tol, "{q:?}: max error {err:e}");
}

#[test]
fn a_one_percent_wrong_key_loses_most_of_the_snr() {
    let p = Params::PAPER;
    let q = p.perturbed("c", 0.01).unwrap();
    let mut tx = Transmitter {
        master: MasterMap::new(p, H, Quant::None, [0.3, 0.1, -0.2]),
        mask: MaskState::X1,
    };
    let mut rx = Receiver {
        slave: SlaveMap::new(q, -10.0, H, Quant::None, [-0.5, 0.4, 0.9]),
        mask: MaskState::X1,
    };
    let n = 100_000;
    let msg: Vec<f64> = (0..n).map(|i| 0.05 * (i as f64 * 0.01).sin()).collect();
    let mut wire = vec![[0.0; 2]; n];
    tx.process_into(&msg, &mut wire);
    let mut out = vec![0.0; n];
    let mut e2 = vec![0.0; n];
    rx.process_into(&wire, &mut out, &mut e2);
    let (mut se, mut ss) = (0.0, 0.0);
    for i in 50_000..n {
        se += (out[i] - msg[i]).powi(2);
        ss += msg[i] * msg[i];
    }
    let snr = 10.0 * (ss / se).log10();
    assert!(snr < 40.0, "wrong key still gives {snr:.1} dB");
}

#[test]
fn propagator_is_rk4_away_from_the_switch_and_continuous_across_it() {
    let p = Params::PAPER;
    let prop = Propagator::new(p, H);
    let mut a = [0.3, 0.1, -0.2];
    let (mut fast, mut events) = (0, 0);
    for _ in 0..50_000 {
        let before = a;
        let mut b = a;
        rk4_step(&Jerk { p, u: 0.0 }, &mut b, H);
        prop.step(&mut a, 0.0);
        let d = (0..3).map(|i| (a[i] - b[i]).abs()).fold(0.0, f64::max);
        if before[0].abs() > 0.1 {
            // plain RK4 inside a mode
            assert!(d < 1e-12, "step from {before:?}: {d:e}");
            fast += 1;
        } else if before[0].abs() < 0.01 {
            events += 1;
            // near the switch: close to the exact flow
            let mut r = crate::stepper::Reference::new(&p);
            let mut e = before;
            r.advance(&mut e, H);
            let de = (0..3).map(|i| (a[i] - e[i]).abs()).fold(0.0, f64::max);
            assert!(de < 1e-9, "from {before:?}: {de:e} off the exact flow");
        }
    }
    assert!(fast > 10_000 && events > 10, "{fast} {events}");
    // The whole-sample shortcut is the substep loop to rounding.
    let prop = Propagator::new(p, 0.406);
    assert!(prop.substeps() > 1);
    let mut a = [0.3, 0.1, -0.2];
    for _ in 0..20_000 {
        let mut b = a;
        for _ in 0..prop.substeps() {
            prop.substep(&mut b, 0.1, 0.0, &mut |_, _, _| {});
        }
        prop.step(&mut a, 0.1);
        let d = (0..3).map(|i| (a[i] - b[i]).abs()).fold(0.0, f64::max);
        assert!(d < 1e-12, "{d:e}");
        a = b;
    }
    // Continuity: states 1e-9 apart straddling x1 = 0 map 1e-9-ish apart.
    let prop = Propagator::new(p, 0.406);
    for k in 0..200 {
        let x2 = -1.5 + 3.0 * k as f64 / 199.0;
        for x1 in [-0.05, -0.01, -1e-6, 0.0, 1e-6, 0.01, 0.05] {
            let mut a = [x1, x2, 0.3];
            let mut b = [x1 + 1e-9, x2, 0.3];
            prop.step(&mut a, 0.0);
            prop.step(&mut b, 0.0);
            let d = (0..3).map(|i| (a[i] - b[i]).abs()).fold(0.0, f64::max);
            assert!(d < 1e-6, "from x1 = {x1}, x2 = {x2}: 1e-9 became {d:e}");
        }
    }
}

#[test]
fn pcm16_grid_round_trips() {
    for v in [-3.0, -0.1234, 0.0, 2.5, 5.9] {
        let q = pcm16_quantize(v, 6.0, 0.0);
        let back = pcm16_value(q, 6.0, 0.0);
        assert!((back - v).abs() <= 6.0 / 32767.0 / 2.0 + 1e-15);
        assert_eq!(pcm16_quantize(back, 6.0, 0.0), q);
    }
    assert_eq!(pcm16_quantize(1e9, 6.0, 0.0), 32767);
}

/// The link's time scale is x2's RMS frequency sqrt(-b) / (2 pi), an
/// identity on bounded orbits: checked against std(x3) / std(x2) / (2 pi)
/// measured on the exact flow (a chaotic key, the periodic paper point,
/// Linz-Sprott, and one with b = -1.3). The preset and its circuit
/// spelling, and c moved by 1e-12, give the same dt (the spectral peak's
/// argmax gave 0.3357 and 0.5035).
#[test]
fn the_time_scale_is_x2s_rms_frequency_and_does_not_jump() {
    let b13 = Params {
        b: -1.3,
        ..Params::DEFAULT
    };
    for p in [Params::DEFAULT, Params::PAPER, Params::LINZ_SPROTT, b13] {
        let mut f = crate::flow::jerk_flow(&p, [0.1, 0.0, 0.0], 0.05).unwrap();
        crate::flow::settle_flow(&mut f, 500.0).unwrap();
        let (mut m, n) = ([0.0; 4], 1_000_000);
        for _ in 0..n {
            f.step(&mut |_| {});
            let x = f.state();
            m[0] += x[1];
            m[1] += x[1] * x[1];
            m[2] += x[2];
            m[3] += x[2] * x[2];
        }
        let nf = n as f64;
        let v2 = m[1] / nf - (m[0] / nf).powi(2);
        let v3 = m[3] / nf - (m[2] / nf).powi(2);
        let measured = (v3 / v2).sqrt() / (2.0 * std::f64::consts::PI);
        let exact = rms_frequency(&p).unwrap();
        assert!(
            (measured / exact - 1.0).abs() < 1e-4,
            "b = {}: measured {measured} vs sqrt(-b)/2pi {exact}",
            p.b
        );
    }
    let circuit = crate::Circuit::parse("Rv=80.6k").unwrap().params();
    let nudged = Params {
        c: Params::DEFAULT.c + 1e-12,
        ..Params::DEFAULT
    };
    let dt = |p: &Params| dt_for_carrier(rms_frequency(p).unwrap(), 1000.0, 16000.0).unwrap();
    let d0 = dt(&Params::DEFAULT);
    for p in [circuit, nudged] {
        assert!((dt(&p) / d0 - 1.0).abs() < 1e-3, "{} vs {d0}", dt(&p));
    }
    assert!((d0 - std::f64::consts::PI / 8.0).abs() < 1e-12, "{d0}");
    let bad = Params {
        b: 0.5,
        ..Params::DEFAULT
    };
    assert!(rms_frequency(&bad).unwrap_err().to_string().contains("0.5"));
}

#[test]
fn paper_peak_frequency_matches_the_notes() {
    let f = peak_frequency(&Params::PAPER, [0.1, 0.0, 0.0]).unwrap();
    assert!((f - 0.154).abs() < 0.02, "peak {f}");
}

#[test]
fn discrete_design_locks_globally_where_the_held_paper_gain_diverges() {
    let p = Params::PAPER;
    for dt in [dt_for_carrier(0.154, 1000.0, 16000.0).unwrap(), 0.1, 0.0096] {
        let paper = link_conditional_lyapunov(&p, -10.0, dt, [0.1, 0.0, 0.0], 400.0).unwrap();
        if dt > 0.4 {
            assert!(paper > 0.0, "held beta = -10 at dt {dt}: {paper}");
        }
        let (c, cle) = design_coupling(&p, dt, DESIGN_SIGMA).unwrap();
        assert!(cle < -0.05, "dt {dt}: {c} gives {cle}");
        // From far-away receiver states, not only near the lock.
        for k in 0..6 {
            let y0 = [
                -1.0 + 0.4 * k as f64,
                0.9 - 0.3 * k as f64,
                0.5 - 0.2 * k as f64,
            ];
            let mut m = MasterMap::new(p, dt, Quant::None, [0.3, 0.1, -0.2]);
            let mut s = SlaveMap::with_coupling(p, c, dt, Quant::None, y0);
            let n = (300.0 / dt) as usize;
            for _ in 0..n {
                coupled_step(&mut m, &mut s);
            }
            let e = (0..3).map(|i| (m.x[i] - s.y[i]).abs()).fold(0.0, f64::max);
            assert!(
                e < 1e-12,
                "dt {dt}, start {y0:?}: |e| = {e:e} after 300 time units"
            );
        }
    }
}

#[test]
fn carrier_bounds() {
    assert!(dt_for_carrier(0.154, 9000.0, 16000.0).is_err());
    assert!(dt_for_carrier(0.154, -1.0, 16000.0).is_err());
    // 1 kHz peak at 16 kHz: 0.154 cycles per time unit, so 154 time
    // units per second, 0.406 per sample.
    let dt = dt_for_carrier(0.154, 1000.0, 16000.0).unwrap();
    assert!((dt - 1000.0 / (0.154 * 16000.0)).abs() < 1e-12);
    assert!((0.154 * dt * 16000.0 - 1000.0).abs() < 1e-9);
}

#[test]
fn a_receiver_that_runs_off_to_nan_does_not_count_as_locked() {
    // Folding |y - x| over the states with f64::max drops a NaN, so a
    // receiver gone to NaN read as a zero error: locked at once.
    let p = Params::PAPER;
    let dt = dt_for_carrier(0.154, 1000.0, 16000.0).unwrap();
    let (c, _) = design_coupling(&p, dt, DESIGN_SIGMA).unwrap();
    let x0 = master_start(&p, plan::BASE_STATE, 1).unwrap();
    let lock = |y0| design::lock_from(&p, c, dt, x0, y0);
    assert_eq!(lock([f64::NAN; 3]), None);
    assert_eq!(lock([0.0, f64::NAN, 0.0]), None);
    assert!(lock(receiver_start(2)).is_some());
}

/// Linz–Sprott at the default 1 kHz carrier on a 16 kHz clock.
fn linz_sprott_plan() -> LinkPlan {
    let design = Design::Injection {
        sigma: DESIGN_SIGMA,
    };
    LinkPlan::new(&Params::LINZ_SPROTT, 16000.0, 1000.0, design, None, None).unwrap()
}

#[test]
fn linz_sprott_plan_locks_within_its_lead_in() {
    let p = Params::LINZ_SPROTT;
    let plan = linz_sprott_plan();
    let lock = lock_samples(&p, plan.coupling, plan.dt).unwrap();
    assert!(plan.cle < -0.5, "{}", plan.cle);
    assert!(
        plan.lead_in >= lock + lock / 2,
        "{} vs {lock}",
        plan.lead_in
    );
    assert!(plan.lead_in < 400, "{}", plan.lead_in);
    // The transmitter's and receiver's default seeds (1 and 2): the whole
    // error is at the floor before the message starts.
    let x0 = master_start(&p, plan::BASE_STATE, 1).unwrap();
    let mut m = MasterMap::new(p, plan.dt, Quant::None, x0);
    let mut s = SlaveMap::with_coupling(p, plan.coupling, plan.dt, Quant::None, receiver_start(2));
    for _ in 0..plan.lead_in {
        coupled_step(&mut m, &mut s);
    }
    let e = (0..3).map(|i| (m.x[i] - s.y[i]).abs()).fold(0.0, f64::max);
    assert!(e < 1e-10, "|e| = {e:e} after the lead-in");
    // A gain that sends this receiver to infinity and on to NaN (it used
    // to pass the check as locked).
    let c = Coupling::Injection {
        l: [0.0, 2.9, -0.5],
    };
    let e = lock_samples(&p, c, plan.dt).unwrap_err().to_string();
    assert!(e.contains("does not lock"), "{e}");
}

#[test]
fn lock_starts_keep_the_fixed_box_unless_the_key_escapes_from_it() {
    for p in [Params::DEFAULT, Params::PAPER, Params::LINZ_SPROTT] {
        let nu = rms_frequency(&p).unwrap();
        let dt = dt_for_carrier(nu, 1000.0, 16000.0).unwrap();
        let mut x0 = [0.3, 0.1, -0.2];
        crate::lyapunov::settle(&p, &mut x0, 0.05, 100.0).unwrap();
        let starts = lock_starts(&p, dt, x0);
        let fixed: Vec<bool> = (0..8)
            .map(|k| {
                let f = k as f64 / 7.0;
                starts[k]
                    == [
                        -1.0 + 6.0 * f,
                        2.5 - 5.0 * f,
                        -2.0 + 4.0 * ((3 * k) % 8) as f64 / 7.0,
                    ]
            })
            .collect();
        if p == Params::LINZ_SPROTT {
            // Its free oscillator stays bounded from only two of the
            // points; the others move into its attractor's box.
            assert_eq!(fixed.iter().filter(|f| **f).count(), 2, "{starts:?}");
            assert!(
                (0..8).all(|k| fixed[k] || (-3.0..1.5).contains(&starts[k][0])),
                "{starts:?}"
            );
        } else {
            assert!(fixed.iter().all(|f| *f), "{starts:?}");
        }
    }
}

#[test]
fn no_injection_gain_contracts_both_linz_sprott_modes() {
    // The slopes are -1 and +1: det(I - (F_m - l C)) is affine in l with
    // (nearly) opposite coefficients in the two modes, so one mode keeps a
    // real eigenvalue at or above 1 whatever l is (design_coupling's doc).
    let p = Params::LINZ_SPROTT;
    let dt = linz_sprott_plan().dt;
    let mut best = f64::INFINITY;
    for i in 0..=40 {
        for j in 0..=30 {
            for k in 0..=40 {
                let l = [
                    -5.0 + 0.25 * i as f64,
                    -1.0 + 0.1 * j as f64,
                    -4.0 + 0.2 * k as f64,
                ];
                let sp = discrete_error_spectra(&p, Coupling::Injection { l }, dt);
                best = best.min(sp[0][0].max(sp[1][0]));
            }
        }
    }
    assert!(best > 0.999, "a gain contracts both modes: {best}");
}

#[test]
#[should_panic(expected = "3 message samples, 2 output pairs")]
fn the_transmitter_refuses_mismatched_buffers() {
    let p = Params::DEFAULT;
    let mut tx = Transmitter {
        master: MasterMap::new(p, 0.39, Quant::None, [0.1, 0.0, 0.0]),
        mask: MaskState::X1,
    };
    let mut out = [[0.0; 2]; 2];
    tx.process_into(&[0.0; 3], &mut out);
}

#[test]
#[should_panic(expected = "2 input pairs, 2 outputs, 1 errors")]
fn the_receiver_refuses_mismatched_buffers() {
    let p = Params::DEFAULT;
    let mut rx = Receiver {
        slave: SlaveMap::new(p, -10.0, 0.39, Quant::None, [0.0; 3]),
        mask: MaskState::X1,
    };
    let (mut out, mut e2) = ([0.0; 2], [0.0; 1]);
    rx.process_into(&[[0.0; 2]; 2], &mut out, &mut e2);
}
