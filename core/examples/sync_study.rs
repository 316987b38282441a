//! Study: the conditional exponent on the synchronised state by three
//! methods (QR on the error tangent, two trajectories, Floquet on the
//! paper's cycle), at a few gains.
//!
//! `cargo run --release -p chaomask-core --example sync_study`
use chaomask_core::Params;
use chaomask_core::orbit::*;
use chaomask_core::system::{ControlLaw, Gains};

fn main() {
    let cfg = SpectrumConfig {
        h: 0.05,
        transient: 500.0,
        duration: 2000.0,
        renorm: 1.0,
        ..SpectrumConfig::default()
    };
    let paper = Params::PAPER;
    let c = classify_flow(&paper, [0.1, 0.0, 0.0], &cfg).unwrap();
    println!("paper: {}", c.summary());
    let orbit = c.periodic.clone().unwrap();
    for beta in [
        0.0, -0.25, -0.5, -0.75, -1.0, -1.2, -1.25, -1.28, -1.3, -1.35, -2.0, -5.0, -10.0,
    ] {
        let law = ControlLaw::Linear(Gains::beta(beta));
        let t0 = std::time::Instant::now();
        let qr = conditional_spectrum(&paper, law, [0.1, 0.0, 0.0], &cfg).unwrap();
        let t1 = t0.elapsed();
        let tt = conditional_two_trajectory(&paper, law, [0.1, 0.0, 0.0], &cfg, 1e-8).unwrap();
        let fl = conditional_floquet(&paper, law, &orbit, 0.05).unwrap();
        println!(
            "paper beta {beta:6.2}: QR {:+.5} (sum {:+.5}) two-traj {:+.5} Floquet {:+.5}  [{:?}]",
            qr[0],
            qr.iter().sum::<f64>(),
            tt,
            fl.exponents[0],
            t1
        );
    }
    let d = Params::DEFAULT;
    for beta in [
        -1.0, -1.5, -2.0, -2.1, -2.15, -2.2, -2.25, -2.3, -2.5, -3.0, -10.0,
    ] {
        let law = ControlLaw::Linear(Gains::beta(beta));
        let qr = conditional_spectrum(&d, law, [0.1, 0.0, 0.0], &cfg).unwrap();
        let tt = conditional_two_trajectory(&d, law, [0.1, 0.0, 0.0], &cfg, 1e-8).unwrap();
        println!(
            "default beta {beta:6.2}: QR {:+.5} two-traj {:+.5}",
            qr[0], tt
        );
    }
}
