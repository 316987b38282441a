use super::*;
use crate::stepper::Reference;
use crate::system::Gains;

#[test]
fn matches_the_bisection_reference_across_many_crossings() {
    let p = Params::PAPER;
    let x0 = [0.5, 0.2, -0.3];
    let mut r = Reference::new(&p);
    r.max_dt = 0.005;
    let mut xr = x0;
    r.advance(&mut xr, 30.0);
    assert!(r.crossings >= 6, "{} crossings", r.crossings);
    for h in [0.01, 0.05, 0.1] {
        let mut f = jerk_flow(&p, x0, h).unwrap();
        f.advance(30.0, None, &mut |_| {});
        assert_eq!(f.crossings(), r.crossings as u64, "h {h}");
        for i in 0..3 {
            assert!(
                (f.state()[i] - xr[i]).abs() < 1e-10,
                "h {h}: {i}: {} vs {}",
                f.state()[i],
                xr[i]
            );
        }
    }
}

#[test]
fn the_step_does_not_change_the_answer() {
    let p = Params::PAPER;
    let run = |h: f64| {
        let mut f = jerk_flow(&p, [0.1, 0.0, 0.0], h).unwrap();
        let mut ts = Vec::new();
        f.advance(200.0, None, &mut |c| ts.push(c.t));
        (f.state().to_vec(), ts)
    };
    let (a, ta) = run(0.01);
    let (b, tb) = run(0.2);
    assert_eq!(ta.len(), tb.len());
    for (x, y) in ta.iter().zip(&tb) {
        assert!((x - y).abs() < 1e-9, "{x} vs {y}");
    }
    for i in 0..3 {
        assert!((a[i] - b[i]).abs() < 1e-8, "{i}: {} vs {}", a[i], b[i]);
    }
}

/// A turning point that dips across the surface and back inside one
/// long step is still seen (two crossings).
#[test]
fn a_grazing_excursion_inside_one_step_is_located() {
    let p = Params::PAPER;
    // Start just below 0 moving up slowly with strong downward
    // curvature: x1 pokes above 0 for a short while.
    let x0 = [-1e-4, 0.02, -0.5];
    let mut f = jerk_flow(&p, x0, 0.4).unwrap();
    let mut seen = Vec::new();
    f.advance(0.4, None, &mut |c| seen.push((c.t, c.upward)));
    assert_eq!(seen.len(), 2, "{seen:?}");
    assert!(seen[0].1 && !seen[1].1);
    let mut r = Reference::new(&p);
    r.max_dt = 1e-4;
    let mut xr = x0;
    r.advance(&mut xr, 0.4);
    assert_eq!(r.crossings, 2);
    for i in 0..3 {
        assert!((f.state()[i] - xr[i]).abs() < 1e-10);
    }
}

/// The coupled flow's master half is the free flow, and the tangent
/// block of the free flow is the finite-difference derivative of the
/// flow map (saltation included).
#[test]
fn coupled_master_is_free_and_tangent_is_the_derivative() {
    let p = Params::PAPER;
    let x0 = [0.5, 0.2, -0.3];
    let mut free = jerk_flow(&p, x0, 0.05).unwrap();
    free.advance(40.0, None, &mut |_| {});
    let law = ControlLaw::Linear(Gains::beta(-10.0));
    let mut c = Flow::new(
        Pwa::coupled(&p, &p, law, true),
        &[x0[0], x0[1], x0[2], -0.4, 0.1, 0.6],
        0.05,
        Some(3),
    )
    .unwrap();
    c.advance(40.0, None, &mut |_| {});
    for i in 0..3 {
        assert!((c.state()[i] - free.state()[i]).abs() < 1e-10);
    }
    // Tangent against central differences of the flow map over 7 time
    // units (several crossings).
    let mut f = Flow::new(Pwa::jerk(&p), &x0, 0.05, Some(0)).unwrap();
    f.advance(7.0, None, &mut |_| {});
    assert!(f.crossings() >= 2);
    let t = *f.tangent();
    let eps = 1e-6;
    for j in 0..3 {
        let mut xp = x0;
        let mut xm = x0;
        xp[j] += eps;
        xm[j] -= eps;
        let mut fp = jerk_flow(&p, xp, 0.05).unwrap();
        let mut fm = jerk_flow(&p, xm, 0.05).unwrap();
        fp.advance(7.0, None, &mut |_| {});
        fm.advance(7.0, None, &mut |_| {});
        for i in 0..3 {
            let fd = (fp.state()[i] - fm.state()[i]) / (2.0 * eps);
            assert!(
                (fd - t[(i, j)]).abs() < 1e-5 * (1.0 + fd.abs()),
                "d x{i} / d x{j}: fd {fd} vs tangent {}",
                t[(i, j)]
            );
        }
    }
}

#[test]
fn too_long_a_step_is_refused() {
    let p = Params::PAPER;
    assert!(jerk_flow(&p, [0.1, 0.0, 0.0], 5.0).is_err());
    assert!(jerk_flow(&p, [f64::NAN, 0.0, 0.0], 0.1).is_err());
}
