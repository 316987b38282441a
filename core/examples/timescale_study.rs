//! Study: candidate definitions of the link's time scale and how they move
//! under a rounding-level change of the key and over starts.
//!
//! `cargo run --release -p chaomask-core --example timescale_study`
use chaomask_core::Params;
use chaomask_core::flow::{jerk_flow, settle_flow};
use chaomask_core::link::peak_frequency;

/// RMS frequency std(x3) / (2 pi std(x2)) and the section rate, from the
/// exact flow sampled every 0.05 over `t` time units.
fn stats(p: &Params, x0: [f64; 3], t: f64) -> (f64, f64) {
    let mut f = jerk_flow(p, x0, 0.05).unwrap();
    settle_flow(&mut f, 500.0).unwrap();
    let n = (t / 0.05) as usize;
    let (mut s2, mut ss2, mut s3, mut ss3) = (0.0, 0.0, 0.0, 0.0);
    let mut up = 0u64;
    for _ in 0..n {
        f.step(&mut |c| {
            if c.switch == 0 && c.upward {
                up += 1;
            }
        });
        let x = f.state();
        s2 += x[1];
        ss2 += x[1] * x[1];
        s3 += x[2];
        ss3 += x[2] * x[2];
    }
    let nf = n as f64;
    let v2 = ss2 / nf - (s2 / nf).powi(2);
    let v3 = ss3 / nf - (s3 / nf).powi(2);
    (
        (v3 / v2).sqrt() / (2.0 * std::f64::consts::PI),
        up as f64 / t,
    )
}

fn main() {
    let d = Params::DEFAULT;
    let keys = [
        ("default", d),
        (
            "c+1e-12",
            Params {
                c: d.c + 1e-12,
                ..d
            },
        ),
        (
            "c-1e-12",
            Params {
                c: d.c - 1e-12,
                ..d
            },
        ),
        (
            "c*(1+eps)",
            Params {
                c: d.c * (1.0 + f64::EPSILON),
                ..d
            },
        ),
    ];
    for (name, p) in keys {
        let pk = peak_frequency(&p, [0.1, 0.0, 0.0]).unwrap();
        print!("{name:10} peak {pk:.5}");
        for t in [2e4, 1e5, 1e6] {
            let (rms, sec) = stats(&p, [0.1, 0.0, 0.0], t);
            print!(" | T={t:.0e}: rms {rms:.6} sec {sec:.6}");
        }
        println!();
    }
    for t in [2e4, 1e5, 1e6] {
        let starts = chaomask_core::orbit::seeded_starts([0.1, 0.0, 0.0], 10, 5);
        let v: Vec<(f64, f64)> = starts.iter().map(|x| stats(&d, *x, t)).collect();
        let sd = |f: &dyn Fn(&(f64, f64)) -> f64| {
            let m = v.iter().map(f).sum::<f64>() / v.len() as f64;
            let s =
                (v.iter().map(|x| (f(x) - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt();
            (m, s / m)
        };
        let (mr, rr) = sd(&|x| x.0);
        let (ms, rs) = sd(&|x| x.1);
        println!("T={t:.0e}: rms mean {mr:.6} rel sd {rr:.2e}; sec mean {ms:.6} rel sd {rs:.2e}");
    }
    for (name, p) in [
        ("paper", Params::PAPER),
        ("linz", Params::preset("linz-sprott").unwrap()),
    ] {
        let pk = peak_frequency(&p, [0.1, 0.0, 0.0]).unwrap();
        let (rms, sec) = stats(&p, [0.1, 0.0, 0.0], 1e5);
        println!("{name}: peak {pk:.5} rms {rms:.6} sec {sec:.6}");
    }
}
