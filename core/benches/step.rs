//! Benchmarks of the hot loops: the coupled master+slave RK4 step at the
//! sample clock (the link maps) and the continuous-coupling 6-state step.

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;

use chaomask_core::Params;
use chaomask_core::link::{
    DESIGN_SIGMA, MasterMap, Quant, SlaveMap, coupled_step, design_coupling,
};
use chaomask_core::stepper::rk4_step;
use chaomask_core::system::{ControlLaw, Coupled, Gains};

const BLOCK: u64 = 10_000;

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("coupled");
    g.throughput(criterion::Throughput::Elements(BLOCK));
    // One RK4 step per sample (dt = 0.1 time units, a 246 Hz chaos peak at
    // 16 kHz): the coupled master + slave RK4 step itself.
    g.bench_function("link_rk4_step_dt0.1", |b| {
        let dt = 0.1;
        let c = design_coupling(&Params::PAPER, dt, DESIGN_SIGMA).unwrap().0;
        let mut m = MasterMap::new(Params::PAPER, dt, Quant::None, [0.3, 0.1, -0.2]);
        let mut s = SlaveMap::with_coupling(Params::PAPER, c, dt, Quant::None, [-0.5, 0.4, 0.9]);
        b.iter(|| {
            for _ in 0..BLOCK {
                coupled_step(black_box(&mut m), black_box(&mut s));
            }
        })
    });
    // The default time scale: 1 kHz chaos peak at 16 kHz, dt = 0.406, two
    // RK4 substeps per sample; this is one coupled *sample*.
    g.bench_function("link_sample_dt0.406", |b| {
        let dt = 0.406;
        let c = design_coupling(&Params::PAPER, dt, DESIGN_SIGMA).unwrap().0;
        let mut m = MasterMap::new(Params::PAPER, dt, Quant::None, [0.3, 0.1, -0.2]);
        let mut s = SlaveMap::with_coupling(Params::PAPER, c, dt, Quant::None, [-0.5, 0.4, 0.9]);
        b.iter(|| {
            for _ in 0..BLOCK {
                coupled_step(black_box(&mut m), black_box(&mut s));
            }
        })
    });
    g.bench_function("continuous_6state", |b| {
        let sys = Coupled {
            master: Params::PAPER,
            slave: Params::PAPER,
            law: ControlLaw::Linear(Gains::beta(-10.0)),
            on: true,
        };
        let mut x = [0.3, 0.1, -0.2, -0.5, 0.4, 0.9];
        b.iter(|| {
            for _ in 0..BLOCK {
                rk4_step(black_box(&sys), black_box(&mut x), 0.0096);
            }
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
