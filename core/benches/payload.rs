//! Throughput of the payload codec (bytes of payload per second): the
//! encoder (RS, interleaving, Gray PAM levels) and the decoder on clean
//! levels and on levels with seeded Gaussian noise at a raw bit error
//! rate of 1e-3 (so it repairs a byte or two in most codewords).

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;

use chaomask_core::payload::theory::sigma_for_bit_error_rate;
use chaomask_core::payload::{DEFAULT_DEPTH, PayloadDecoder, PayloadEncoder, PayloadParams};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{Rng, RngExt, SeedableRng};
use rand_distr::StandardNormal;

const LEN: usize = 1 << 20;
const SEED: u64 = 99;

fn bench(c: &mut Criterion) {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(SEED);
    let mut data = vec![0u8; LEN];
    rng.fill_bytes(&mut data);
    let mut g = c.benchmark_group("payload");
    g.throughput(Throughput::Bytes(LEN as u64));
    g.sample_size(10);
    for bits in [4u8, 12, 16] {
        let p = PayloadParams::new(bits, DEFAULT_DEPTH).unwrap();
        let mut clean = Vec::new();
        let mut enc = PayloadEncoder::new(p);
        enc.push(&data, &mut clean);
        enc.finish(&mut clean);
        g.bench_function(format!("encode_k{bits}"), |b| {
            let mut out = Vec::with_capacity(clean.len());
            b.iter(|| {
                out.clear();
                let mut enc = PayloadEncoder::new(p);
                enc.push(black_box(&data), &mut out);
                enc.finish(&mut out)
            })
        });
        let sigma = sigma_for_bit_error_rate(bits, 1e-3);
        let noisy: Vec<f64> = clean
            .iter()
            .map(|v| v + sigma * rng.sample::<f64, _>(StandardNormal))
            .collect();
        for (name, levels) in [("clean", &clean), ("ber1e-3", &noisy)] {
            g.bench_function(format!("decode_k{bits}_{name}"), |b| {
                let mut out = Vec::with_capacity(LEN);
                b.iter(|| {
                    out.clear();
                    let mut dec = PayloadDecoder::new(p, LEN as u64);
                    dec.push(black_box(levels), &mut out).unwrap();
                    dec.finish().unwrap()
                })
            });
        }
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
