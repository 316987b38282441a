//! Study: why the A1-only receiver design did not plan for Linz–Sprott,
//! and what no injection gain can fix. Per preset at the default 1 kHz
//! carrier on 16 kHz: the designed gain's per-mode error-map radii, its
//! lock from the eight fixed starts and from `lock_starts`, whether the
//! free oscillator escapes from the fixed starts; for Linz–Sprott also
//! det(I - M) per mode (affine in the gain, opposite in the two modes),
//! the smallest max radius over a grid of gains, how many fixed starts the
//! best gain of a grid locks from, and the run-off rate over seeded
//! (master, receiver) pairs.
//!
//! `cargo run --release -p chaomask-core --example ls_study`
use chaomask_core::Params;
use chaomask_core::link::*;
use nalgebra::Matrix3;

/// The eight fixed starts of the paper family's box.
fn fixed_starts() -> Vec<[f64; 3]> {
    (0..8)
        .map(|k| {
            let f = k as f64 / 7.0;
            [
                -1.0 + 6.0 * f,
                2.5 - 5.0 * f,
                -2.0 + 4.0 * ((3 * k) % 8) as f64 / 7.0,
            ]
        })
        .collect()
}

/// Samples until |y - x| < 1e-10 for 20 time units (None: not in 5000, or ran off).
fn lock_from(p: &Params, c: Coupling, dt: f64, x0: [f64; 3], y0: [f64; 3]) -> Option<u64> {
    let stay = (20.0 / dt).ceil() as u64;
    let mut m = MasterMap::new(*p, dt, Quant::None, x0);
    let mut s = SlaveMap::with_coupling(*p, c, dt, Quant::None, y0);
    let (mut since, mut at) = (0u64, 0u64);
    for n in 0..(5000.0 / dt).ceil() as u64 {
        coupled_step(&mut m, &mut s);
        let d = [0, 1, 2].map(|i| (m.x[i] - s.y[i]).abs());
        if !d.iter().all(|v| v.is_finite() && *v < 1e6) {
            return None;
        }
        if d.iter().all(|v| *v < 1e-10) {
            since += 1;
            if since == 1 {
                at = n + 1;
            }
            if since >= stay {
                return Some(at);
            }
        } else {
            since = 0;
        }
    }
    None
}

fn escapes(p: &Params, dt: f64, y0: [f64; 3]) -> bool {
    let mut m = MasterMap::new(*p, dt, Quant::None, y0);
    (0..(5000.0 / dt) as usize).any(|_| {
        m.step();
        m.x.iter().any(|v| v.is_nan() || v.abs() >= 1e6)
    })
}

/// Per-sample RK4 transition of the error in a mode of slope `s`.
fn transition(p: &Params, s: f64, dt: f64) -> Matrix3<f64> {
    let prop = Propagator::new(*p, dt);
    let a = Matrix3::new(0.0, 1.0, 0.0, 0.0, 0.0, 1.0, s, p.b, p.c) * prop.h();
    let i = Matrix3::identity();
    let t = i + a + a * a / 2.0 + a * a * a / 6.0 + a * a * a * a / 24.0;
    (0..prop.substeps()).fold(i, |f, _| t * f)
}

fn main() {
    for (name, p) in [
        ("default", Params::DEFAULT),
        ("paper", Params::PAPER),
        ("linz-sprott", Params::LINZ_SPROTT),
    ] {
        let nu = peak_frequency(&p, plan::BASE_STATE).unwrap();
        let dt = dt_for_carrier(nu, 1000.0, 16000.0).unwrap();
        let (c, cle) = design_coupling(&p, dt, DESIGN_SIGMA).unwrap();
        let sp = discrete_error_spectra(&p, c, dt);
        let mut x0 = [0.3, 0.1, -0.2];
        chaomask_core::lyapunov::settle(&p, &mut x0, dt.min(0.05), 100.0).unwrap();
        println!("== {name}: dt {dt:.6}, {c}, exponent {cle:.4}/unit");
        println!("   error-map radii A0 {:.5?}, A1 {:.5?}", sp[0], sp[1]);
        let fixed: Vec<String> = fixed_starts()
            .into_iter()
            .map(|y0| {
                let free = if escapes(&p, dt, y0) {
                    "free escapes"
                } else {
                    "free bounded"
                };
                match lock_from(&p, c, dt, x0, y0) {
                    Some(n) => format!("{n} ({free})"),
                    None => format!("runs off ({free})"),
                }
            })
            .collect();
        println!("   from the fixed starts: {fixed:?}");
        let own: Vec<Option<u64>> = lock_starts(&p, dt, x0)
            .into_iter()
            .map(|y0| lock_from(&p, c, dt, x0, y0))
            .collect();
        println!(
            "   from lock_starts: {own:?}; lock_samples {:?}",
            lock_samples(&p, c, dt).ok()
        );
        if name != "linz-sprott" {
            continue;
        }
        // det(I - (F - l C)) = det(I - F) + C adj(I - F) l, per mode.
        let f0 = transition(&p, p.a_pos, dt);
        let f1 = transition(&p, p.a_neg, dt);
        for (m, f) in [("A0", f0), ("A1", f1)] {
            let a = Matrix3::identity() - f;
            let adj = a.try_inverse().unwrap() * a.determinant();
            let r = adj.row(1);
            println!(
                "   {m}: det(I - M) = {:.6} + [{:.6}, {:.6}, {:.6}] . l",
                a.determinant(),
                r[0],
                r[1],
                r[2]
            );
        }
        let mut best = (f64::INFINITY, [0.0; 3]);
        for i in 0..=100 {
            for j in 0..=60 {
                for k in 0..=80 {
                    let l = [
                        -5.0 + 0.1 * i as f64,
                        -1.0 + 0.05 * j as f64,
                        -4.0 + 0.1 * k as f64,
                    ];
                    let sp = discrete_error_spectra(&p, Coupling::Injection { l }, dt);
                    let r = sp[0][0].max(sp[1][0]);
                    if r < best.0 {
                        best = (r, l);
                    }
                }
            }
        }
        println!(
            "   smallest max(rho_A0, rho_A1) over 494,101 gains: {:.5} at {:.2?}",
            best.0, best.1
        );
        let mut most = (0, [0.0; 3]);
        for i in 0..=16 {
            for j in 0..=30 {
                for k in 0..=24 {
                    let l = [
                        -4.0 + 0.5 * i as f64,
                        0.1 * j as f64,
                        -4.0 + 0.25 * k as f64,
                    ];
                    let g = Coupling::Injection { l };
                    let n = fixed_starts()
                        .into_iter()
                        .filter(|y0| lock_from(&p, g, dt, x0, *y0).is_some())
                        .count();
                    if n > most.0 {
                        most = (n, l);
                    }
                }
            }
        }
        println!(
            "   most fixed starts any of 13,175 gains locks from: {} ({:.2?})",
            most.0, most.1
        );
        let n = 512u64;
        let mut worst = 0;
        let off = (0..n)
            .filter(|&s| {
                let xm = plan::master_start(&p, plan::BASE_STATE, s).unwrap();
                match lock_from(&p, c, dt, xm, plan::receiver_start(s + 1)) {
                    Some(k) => {
                        worst = worst.max(k);
                        false
                    }
                    None => true,
                }
            })
            .count();
        println!(
            "   seeded (master s, receiver s + 1) pairs that do not lock: {off} of {n}; slowest lock {worst} samples"
        );
    }
}
