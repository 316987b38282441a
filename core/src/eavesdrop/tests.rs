use super::search::max_abs_error;
use super::*;
use crate::link::MasterMap;

#[test]
fn quadrature_integrates_cosine_to_fourth_order() {
    let h = 0.01;
    let x: Vec<f64> = (0..4000).map(|n| (2.0 * n as f64 * h).cos()).collect();
    let i = integrate(&x, h);
    let worst = i
        .iter()
        .enumerate()
        .map(|(n, v)| (v - (2.0 * n as f64 * h).sin() / 2.0).abs())
        .fold(0.0, f64::max);
    // 11/720 h^5 |x''''| per step, 4000 steps: about 2e-9.
    assert!(worst < 5e-9, "worst error {worst:e}");
}

#[test]
fn five_point_difference_matches_the_derivative() {
    let h = 0.01;
    let x: Vec<f64> = (0..2000).map(|n| (2.0 * n as f64 * h).sin()).collect();
    let d = differentiate(&x, h);
    let worst = (2..x.len() - 2)
        .map(|n| (d[n] - 2.0 * (2.0 * n as f64 * h).cos()).abs())
        .fold(0.0, f64::max);
    // h^4/30 |x^(5)| = 1.07e-8 for sin(2t) at h = 0.01.
    assert!(worst < 1.2e-8, "worst interior error {worst:e}");
    // ends are second order
    assert!((d[0] - 2.0).abs() < 1e-3 && (d[1] - 2.0).abs() < 1e-3);
}

#[test]
fn fft_matches_a_direct_dft() {
    let x: Vec<f64> = (0..32).map(|n| ((n * n) as f64 * 0.37).sin()).collect();
    let (mut re, mut im) = (x.clone(), vec![0.0; 32]);
    fft(&mut re, &mut im);
    for k in 0..32 {
        let (mut a, mut b) = (0.0, 0.0);
        for (n, v) in x.iter().enumerate() {
            let w = -2.0 * std::f64::consts::PI * (k * n) as f64 / 32.0;
            a += v * w.cos();
            b += v * w.sin();
        }
        assert!((re[k] - a).abs() < 1e-9 && (im[k] - b).abs() < 1e-9);
    }
}

fn clean_sync(p: Params, h: f64, n: usize) -> Vec<f64> {
    let mut m = MasterMap::new(p, h, Quant::None, [0.1, 0.0, 0.0]);
    for _ in 0..(200.0 / h) as usize {
        m.step();
    }
    (0..n)
        .map(|_| {
            let v = m.x[1];
            m.step();
            v
        })
        .collect()
}

#[test]
fn fit_recovers_the_papers_parameters_from_a_clean_sync_signal() {
    let h = 0.0096;
    let truth = Params::PAPER;
    let x2 = clean_sync(truth, h, 40_000);
    let fit = fit_params(&x2, h, 40_000).unwrap();
    let err = max_abs_error(&fit.params, &truth);
    assert!(err < 2e-2, "fitted {:?}, error {err:e}", fit.params);
    let y0 = [0.3, -0.2, 0.1];
    let (pol, e) = polish(
        &x2,
        h,
        fit.params,
        Coupling::Held { beta: -10.0 },
        y0,
        30_000,
    );
    let perr = max_abs_error(&pol, &truth);
    assert!(
        perr < 1e-3 && perr < err,
        "polished {pol:?}, error {perr:e}, sync error {e:e}"
    );
    assert!(e < 1e-6, "sync error {e:e}");
}

#[test]
fn predicted_chaos_band_edge_lies_above_the_peak_for_a_pure_chaos_mask() {
    // Pure chaos plus a 3 kHz-ish tone: the edge falls between them.
    let h = 0.0096;
    let x2 = clean_sync(Params::PAPER, h, 1 << 15);
    let x1 = integrate(&x2, h);
    let s: Vec<f64> = x1
        .iter()
        .enumerate()
        .map(|(n, v)| v + 0.01 * (2.0 * std::f64::consts::PI * 0.2 * n as f64).sin())
        .collect();
    let edge = chaos_band_edge(&x2, &s, MaskState::X1, h, 10.0);
    assert!(edge > 1e-3 && edge < 0.2, "edge {edge}");
}
