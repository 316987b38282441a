//! Study: does rounding x2 inside the loop (to what the wire carries) help?
use chaomask_core::Params;
use chaomask_core::link::*;
fn run(inloop: bool, wire: &str) -> f64 {
    let p = Params::PAPER;
    let h = 0.0096;
    let stats = AttractorStats::measure(&p, h, [0.1, 0.0, 0.0], 200.0, 2000.0).unwrap();
    let (ss, sc) = (1.3 * stats.max[1].abs().max(stats.min[1].abs()), 0.0);
    let (mc, ms) = (
        (stats.max[0] + stats.min[0]) / 2.0,
        1.3 * (stats.max[0] - stats.min[0]) / 2.0,
    );
    let q = match (inloop, wire) {
        (false, _) => Quant::None,
        (true, "f32") => Quant::F32,
        (true, _) => Quant::Pcm16 {
            scale: ss,
            center: sc,
        },
    };
    let mut tx = Transmitter {
        master: MasterMap::new(p, h, q, [0.3, 0.1, -0.2]),
        mask: MaskState::X1,
    };
    let mut rx = Receiver {
        slave: SlaveMap::new(p, -10.0, h, q, [-0.5, 0.4, 0.9]),
        mask: MaskState::X1,
    };
    let lead = 60_000;
    let n = lead + 160_000;
    let amp = 10f64.powf(-30.0 / 20.0) * stats.rms[0] * 2f64.sqrt();
    let msg: Vec<f64> = (0..n)
        .map(|i| {
            if i < lead {
                0.0
            } else {
                amp * (i as f64 * 0.05).sin() * (1.0 + 0.3 * (i as f64 * 0.0007).sin())
            }
        })
        .collect();
    let mut wirev = vec![[0.0; 2]; n];
    tx.process_into(&msg, &mut wirev);
    for w in wirev.iter_mut() {
        match wire {
            "f32" => {
                w[0] = w[0] as f32 as f64;
                w[1] = w[1] as f32 as f64;
            }
            "f64" => {}
            _ => {
                w[0] = pcm16_value(pcm16_quantize(w[0], ss, sc), ss, sc);
                w[1] = pcm16_value(pcm16_quantize(w[1], ms, mc), ms, mc);
            }
        }
    }
    let mut out = vec![0.0; n];
    let mut e2 = vec![0.0; n];
    rx.process_into(&wirev, &mut out, &mut e2);
    chaomask_core::metrics::snr_db(&msg[lead..], &out[lead..])
}
fn main() {
    for wire in ["f64", "f32", "pcm16"] {
        println!(
            "{wire}: no in-loop {:.1} dB, in-loop {:.1} dB",
            run(false, wire),
            run(true, wire)
        );
    }
}
