//! Benchmarks of the hot loops: the coupled master+slave RK4 step at the
//! sample clock (the link maps) and the continuous-coupling 6-state step.

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;

use chaomask_core::Params;
use chaomask_core::link::{MasterMap, Quant, SlaveMap, coupled_step};
use chaomask_core::stepper::rk4_step;
use chaomask_core::system::{ControlLaw, Coupled, Gains};

const BLOCK: u64 = 10_000;

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("coupled");
    g.throughput(criterion::Throughput::Elements(BLOCK));
    g.bench_function("link_master_slave_f32", |b| {
        let mut m = MasterMap::new(Params::PAPER, 0.0096, Quant::F32, [0.3, 0.1, -0.2]);
        let mut s = SlaveMap::new(Params::PAPER, -10.0, 0.0096, Quant::F32, [-0.5, 0.4, 0.9]);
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
