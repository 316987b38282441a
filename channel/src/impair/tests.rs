//! Unit tests of the impairments: spec parsing and printing, each stage's
//! documented behaviour, seeding and block independence, packet fates.

use super::*;
use rand::RngExt;
use rand_distr::StandardNormal;
use std::f64::consts::PI;

fn ctx() -> ImpairContext {
    ImpairContext {
        sample_rate: 48_000.0,
        sync_rms: 1.0,
        masked_rms: 1.0,
        sync_full_scale: 4.0,
        masked_center: 0.5,
        masked_full_scale: 3.0,
    }
}

fn spec(s: &str) -> ImpairSpec {
    s.parse().unwrap_or_else(|e| panic!("{s:?}: {e}"))
}

fn kind(s: &str) -> ImpairErrorKind {
    match s.parse::<ImpairSpec>() {
        Err(ImpairError::Part { kind, .. }) => kind,
        other => panic!("{s:?}: expected a part error, got {other:?}"),
    }
}

/// A broadband, seeded test signal: two sines plus noise on each signal.
fn signal(n: usize) -> Vec<[f64; 2]> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(99);
    (0..n)
        .map(|i| {
            let t = i as f64;
            let a: f64 = rng.sample(StandardNormal);
            let b: f64 = rng.sample(StandardNormal);
            [
                (0.01 * t).sin() + 0.3 * (0.7 * t).cos() + 0.2 * a,
                0.5 + 2.0 * (0.003 * t).sin() + 0.4 * b,
            ]
        })
        .collect()
}

fn sine(n: usize, cycles_per_sample: f64) -> Vec<f64> {
    (0..n)
        .map(|i| (2.0 * PI * cycles_per_sample * i as f64).sin())
        .collect()
}

fn mean_square(x: impl Iterator<Item = f64>) -> f64 {
    let (mut s, mut n) = (0.0, 0usize);
    for v in x {
        s += v * v;
        n += 1;
    }
    s / n as f64
}

#[test]
fn parses_the_full_example() {
    let s = spec(
        "awgn:sync=40dB,masked=40dB;quantize:12;gain:0.98;dc:0.01;delay:3.5;lowpass:4000Hz;loss:2%;reorder:1%;duplicate:0.5%",
    );
    use SampleImpairment::*;
    assert_eq!(
        s.samples,
        vec![
            Awgn(PerSignal::both(40.0)),
            Quantize(PerSignal::both(Some(12))),
            Gain(PerSignal::both(0.98)),
            Dc(PerSignal::both(0.01)),
            Delay(PerSignal::both(3.5)),
            Lowpass(PerSignal::both(Some(4000.0))),
        ]
    );
    assert_eq!(
        s.packet,
        PacketImpairments {
            loss: 2.0,
            reorder: 1.0,
            duplicate: 0.5
        }
    );
}

#[test]
fn parses_per_signal_forms_and_defaults() {
    use SampleImpairment::*;
    let s = |t| spec(t).samples[0];
    assert_eq!(s("awgn:both=30dB"), Awgn(PerSignal::both(30.0)));
    assert_eq!(s("awgn:30"), Awgn(PerSignal::both(30.0)));
    assert_eq!(
        s("awgn:masked=25db"),
        Awgn(PerSignal {
            sync: f64::INFINITY,
            masked: 25.0
        })
    );
    assert_eq!(s("awgn:sync=inf"), Awgn(PerSignal::both(f64::INFINITY)));
    assert_eq!(
        s(" awgn : sync = 40 dB , masked = -3 "),
        Awgn(PerSignal {
            sync: 40.0,
            masked: -3.0
        })
    );
    assert_eq!(
        s("gain:sync=2"),
        Gain(PerSignal {
            sync: 2.0,
            masked: 1.0
        })
    );
    assert_eq!(
        s("dc:masked=-0.25"),
        Dc(PerSignal {
            sync: 0.0,
            masked: -0.25
        })
    );
    assert_eq!(
        s("delay:masked=0.5"),
        Delay(PerSignal {
            sync: 0.0,
            masked: 0.5
        })
    );
    assert_eq!(
        s("quantize:sync=8"),
        Quantize(PerSignal {
            sync: Some(8),
            masked: None
        })
    );
    assert_eq!(
        s("lowpass:sync=1000,masked=2e3hz"),
        Lowpass(PerSignal {
            sync: Some(1000.0),
            masked: Some(2000.0)
        })
    );
    assert!(spec("none").is_empty());
    assert!(spec("  ").is_empty());
    assert_eq!(spec("loss:0%;reorder:100%").packet.reorder, 100.0);
}

#[test]
fn rejects_each_bad_case_naming_the_part() {
    let e = "gain:1;loss:120%".parse::<ImpairSpec>().unwrap_err();
    assert_eq!(
        e.to_string(),
        r#"bad impairment "loss:120%": loss must be between 0% and 100%, got 120%"#
    );
    assert!(matches!(kind("jitter:3"), K::UnknownName { name } if name == "jitter"));
    assert!(matches!(kind("gain:abc"), K::BadNumber { text, .. } if text == "abc"));
    assert!(matches!(kind("gain:nan"), K::BadNumber { .. }));
    assert!(matches!(kind("dc:inf"), K::BadNumber { .. }));
    assert!(matches!(kind("awgn:-inf"), K::BadNumber { .. }));
    // Noise a million times the signal is the floor: -1000 dB used to be
    // taken, and the receiver scored pure clipping as `ok`.
    let e = "awgn:masked=-1000dB".parse::<ImpairSpec>().unwrap_err();
    assert!(
        e.to_string().contains("-1000dB") && e.to_string().contains("-60dB"),
        "{e}"
    );
    "awgn:masked=-60dB".parse::<ImpairSpec>().unwrap();
    assert!(matches!(kind("awgn:30dBm"), K::BadNumber { .. }));
    assert!(matches!(kind("quantize:-3"), K::NegativeBits { bits: -3 }));
    assert!(matches!(kind("quantize:33"), K::TooManyBits { bits: 33 }));
    assert!(matches!(kind("quantize:1"), K::TooFewBits { bits: 1 }));
    assert!(matches!(kind("quantize:12.5"), K::BadNumber { .. }));
    assert!(matches!(
        kind("loss:120%"),
        K::PercentOutOfRange { name: "loss", .. }
    ));
    assert!(matches!(kind("reorder:-1%"), K::PercentOutOfRange { .. }));
    assert!(matches!(kind("loss:2"), K::MissingPercent { name: "loss" }));
    assert!(matches!(kind("loss:sync=2%"), K::PerSignalPacket { .. }));
    assert!(matches!(
        kind("loss:1%;loss:2%"),
        K::Repeated { name: "loss" }
    ));
    assert!(matches!(kind("gain:0"), K::NonPositiveGain { .. }));
    assert!(matches!(kind("gain:-0.5"), K::NonPositiveGain { .. }));
    assert!(matches!(kind("delay:-1"), K::NegativeDelay { .. }));
    assert!(matches!(kind("delay:1e9"), K::DelayTooLong { .. }));
    assert!(matches!(kind("lowpass:0Hz"), K::NonPositiveCutoff { .. }));
    assert!(matches!(kind("awgn"), K::MissingValue { .. }));
    assert!(matches!(kind("awgn:"), K::MissingValue { .. }));
    assert!(matches!(kind("awgn:sync="), K::MissingValue { .. }));
    assert!(matches!(kind("awgn:left=3"), K::UnknownKey { key } if key == "left"));
    assert!(matches!(kind("awgn:sync=3,30"), K::ExpectedKeyValue { .. }));
    assert!(matches!(
        kind("awgn:sync=40,sync=30"),
        K::DuplicateKey { key: "sync" }
    ));
    assert!(matches!(
        kind("gain:both=2,masked=1"),
        K::DuplicateKey { key: "masked" }
    ));
    for bad in ["gain:1;;dc:0", ";gain:1", "gain:1;"] {
        assert!(
            matches!(
                bad.parse::<ImpairSpec>(),
                Err(ImpairError::EmptyPart { .. })
            ),
            "{bad}"
        );
    }
    assert!(matches!(
        "loss:60%;duplicate:50%".parse::<ImpairSpec>(),
        Err(ImpairError::PacketTotal { .. })
    ));
    assert!(matches!(
        "gain:1;".repeat(1000).parse::<ImpairSpec>(),
        Err(ImpairError::TooLong { .. })
    ));
    assert!(matches!(
        vec!["gain:1"; MAX_STAGES + 1]
            .join(";")
            .parse::<ImpairSpec>(),
        Err(ImpairError::TooManyStages { .. })
    ));
    // Cutoff against the sample rate is checked when building.
    let e = Impairments::from_spec("lowpass:24000Hz", &ctx(), 1).unwrap_err();
    assert_eq!(
        e.to_string(),
        r#"bad impairment "lowpass:24000Hz": cutoff 24000 Hz must be below half the sample rate (24000 Hz); lower it or drop the lowpass"#
    );
    let bad_ctx = ImpairContext {
        masked_full_scale: 0.0,
        ..ctx()
    };
    assert!(matches!(
        Impairments::from_spec("quantize:masked=8", &bad_ctx, 1),
        Err(ImpairError::Part {
            kind: K::BadContext {
                field: "masked_full_scale",
                ..
            },
            ..
        })
    ));
    // ...but only for the signals the spec touches.
    assert!(Impairments::from_spec("quantize:sync=8", &bad_ctx, 1).is_ok());
}

#[test]
fn display_round_trips() {
    for s in [
        "none",
        "awgn:sync=40dB,masked=40dB;quantize:12;gain:0.98;dc:0.01;delay:3.5;lowpass:4000Hz;loss:2%;reorder:1%;duplicate:0.5%",
        "awgn:both=30dB",
        "awgn:masked=25",
        "awgn:sync=inf,masked=-3.25dB",
        "quantize:sync=8,masked=16;quantize:masked=off",
        "gain:sync=0.5;dc:masked=-1e-3;delay:sync=2.75,masked=0",
        "lowpass:sync=1234.5Hz;lowpass:off;quantize:off",
        "dc:0.1;gain:3;dc:-0.1",
        "duplicate:0.125%",
        "loss:0%",
    ] {
        let a = spec(s);
        let shown = a.to_string();
        assert_eq!(spec(&shown), a, "{s:?} -> {shown:?}");
        assert_eq!(spec(&shown).to_string(), shown, "canonical form is stable");
    }
    assert_eq!(spec("awgn:both=30dB").to_string(), "awgn:30dB");
    assert_eq!(spec("awgn:masked=25").to_string(), "awgn:masked=25dB");
    assert_eq!(spec("loss:0%").to_string(), "none");
}

#[test]
fn awgn_hits_the_requested_snr() {
    let n = 1_000_000;
    let x: Vec<[f64; 2]> = sine(n, 0.0123)
        .into_iter()
        .map(|s| [s, 3.0 + 2.0 * s])
        .collect();
    let rms = |k: usize| mean_square(x.iter().map(|p| p[k])).sqrt();
    let c = ImpairContext {
        sync_rms: rms(0),
        masked_rms: rms(1),
        ..ctx()
    };
    for (sync_db, masked_db) in [(40.0, 25.0), (10.0, 0.0), (-5.0, 60.0)] {
        let mut chain =
            Impairments::from_spec(&format!("awgn:sync={sync_db},masked={masked_db}"), &c, 5)
                .unwrap();
        let y = chain.apply(&x);
        for (k, want) in [(0, sync_db), (1, masked_db)] {
            let noise = mean_square(x.iter().zip(&y).map(|(a, b)| b[k] - a[k]));
            let snr = 10.0 * (rms(k).powi(2) / noise).log10();
            eprintln!("awgn signal {k}: asked {want} dB, measured {snr:.4} dB");
            assert!((snr - want).abs() < 0.2, "signal {k}: {snr} vs {want}");
        }
    }
    // A gain before the noise scales the reference with it.
    let mut chain = Impairments::from_spec("gain:0.1;awgn:20dB", &c, 5).unwrap();
    let y = chain.apply(&x);
    let noise = mean_square(x.iter().zip(&y).map(|(a, b)| b[0] - 0.1 * a[0]));
    let snr = 10.0 * ((0.1 * rms(0)).powi(2) / noise).log10();
    assert!((snr - 20.0).abs() < 0.2, "{snr}");
    // inf means no noise at all.
    let mut chain = Impairments::from_spec("awgn:sync=inf,masked=10", &c, 5).unwrap();
    let y = chain.apply(&x);
    assert!(x.iter().zip(&y).all(|(a, b)| a[0] == b[0]));
}

#[test]
fn noise_is_seeded_and_streams_are_separate() {
    let x = signal(10_000);
    let run = |spec: &str, seed| {
        Impairments::from_spec(spec, &ctx(), seed)
            .unwrap()
            .apply(&x)
    };
    let a = run("awgn:sync=20,masked=30", 1);
    assert_eq!(a, run("awgn:sync=20,masked=30", 1));
    let b = run("awgn:sync=20,masked=30", 2);
    assert!(a.iter().zip(&b).all(|(p, q)| p[0] != q[0] && p[1] != q[1]));
    // Only the masked SNR changes: the sync noise is the same.
    let c = run("awgn:sync=20,masked=10", 1);
    assert!(a.iter().zip(&c).all(|(p, q)| p[0] == q[0] && p[1] != q[1]));
    let d = run("awgn:sync=20", 1);
    assert!(a.iter().zip(&d).all(|(p, q)| p[0] == q[0]));
    // Another stage in front does not move the noise either.
    let e = run("dc:0;awgn:sync=20,masked=30", 1);
    assert_eq!(a, e);
    // Two AWGN stages draw different noise.
    let f = run("awgn:sync=20;awgn:sync=20", 1);
    let n1: Vec<f64> = a.iter().zip(&x).map(|(p, q)| p[0] - q[0]).collect();
    let n2: Vec<f64> = f.iter().zip(&a).map(|(p, q)| p[0] - q[0]).collect();
    assert!(n1.iter().zip(&n2).filter(|(u, v)| u == v).count() < 10);
}

#[test]
fn blocks_of_any_size_give_the_same_output() {
    let x = signal(20_000);
    for s in [
        "awgn:sync=20,masked=10",
        "quantize:sync=6,masked=9",
        "gain:sync=0.9,masked=1.1",
        "dc:0.01",
        "delay:sync=3,masked=17",
        "delay:0.3",
        "delay:sync=5.7,masked=1.25",
        "lowpass:sync=4000,masked=300",
        "awgn:sync=40dB,masked=40dB;quantize:12;gain:0.98;dc:0.01;delay:3.5;lowpass:4000Hz;loss:2%",
    ] {
        let whole = Impairments::from_spec(s, &ctx(), 11).unwrap().apply(&x);
        for sizes in [&[1usize][..], &[7], &[64], &[1000, 1, 3, 4096, 17]] {
            let mut chain = Impairments::from_spec(s, &ctx(), 11).unwrap();
            let mut y = x.clone();
            let mut rest = &mut y[..];
            for &n in sizes.iter().cycle() {
                if rest.is_empty() {
                    break;
                }
                let (block, tail) = rest.split_at_mut(n.min(rest.len()));
                chain.process(block);
                rest = tail;
            }
            assert_eq!(y, whole, "{s:?} in blocks of {sizes:?}");
        }
    }
}

#[test]
fn quantize_error_is_within_half_a_step_and_clamps() {
    let c = ctx();
    for bits in [2u32, 3, 8, 12, 16, 24, 32] {
        let mut chain = Impairments::from_spec(&format!("quantize:{bits}"), &c, 0).unwrap();
        let m = ((1u64 << (bits - 1)) - 1) as f64;
        let step = [c.sync_full_scale / m, c.masked_full_scale / m];
        let x: Vec<[f64; 2]> = (0..20_001)
            .map(|i| {
                let u = i as f64 / 10_000.0 - 1.0; // -1..=1
                [
                    u * c.sync_full_scale,
                    c.masked_center + u * c.masked_full_scale,
                ]
            })
            .collect();
        let y = chain.apply(&x);
        for (a, b) in x.iter().zip(&y) {
            for k in 0..2 {
                let err = (a[k] - b[k]).abs();
                assert!(
                    err <= step[k] / 2.0 * (1.0 + 1e-9),
                    "{bits} bits: {a:?} -> {b:?}"
                );
            }
        }
        // Zero is a level (mid-tread); out-of-range inputs clamp to full scale.
        let y = chain.apply(&[[0.0, c.masked_center], [1e9, -1e9], [f64::NAN, 0.0]]);
        assert_eq!(y[0], [0.0, c.masked_center]);
        assert_eq!(
            y[1],
            [c.sync_full_scale, c.masked_center - c.masked_full_scale]
        );
        assert_eq!(y[2][0], 0.0);
    }
    // 16 bits is the WAV transport's PCM16, bit for bit.
    let mut chain = Impairments::from_spec("quantize:16", &c, 0).unwrap();
    for p in signal(5000) {
        let y = chain.apply(&[p]);
        let want = [
            crate::pcm16_value(
                crate::pcm16_quantize(p[0], c.sync_full_scale, 0.0),
                c.sync_full_scale,
                0.0,
            ),
            crate::pcm16_value(
                crate::pcm16_quantize(p[1], c.masked_full_scale, c.masked_center),
                c.masked_full_scale,
                c.masked_center,
            ),
        ];
        assert_eq!(y[0], want);
    }
}

#[test]
fn gain_and_dc() {
    let x = signal(100);
    let y = Impairments::from_spec("gain:sync=2,masked=0.5;dc:masked=1", &ctx(), 0)
        .unwrap()
        .apply(&x);
    for (a, b) in x.iter().zip(&y) {
        assert_eq!(*b, [2.0 * a[0], 0.5 * a[1] + 1.0]);
    }
}

#[test]
fn integer_delay_is_exact() {
    let x = signal(1000);
    for d in [1usize, 3, 64, 999, 1500] {
        let y = Impairments::from_spec(&format!("delay:{d}"), &ctx(), 0)
            .unwrap()
            .apply(&x);
        for (n, p) in y.iter().enumerate() {
            let want = if n < d { [0.0; 2] } else { x[n - d] };
            assert_eq!(*p, want, "delay {d}, sample {n}");
        }
    }
    // One signal relative to the other.
    let y = Impairments::from_spec("delay:masked=2", &ctx(), 0)
        .unwrap()
        .apply(&x);
    assert!((2..1000).all(|n| y[n] == [x[n][0], x[n - 2][1]]));
}

/// Worst error of a delayed sine against the exact one, over the
/// fractional parts 0.05..0.95 with the window off-centre (S < 2) and
/// centred (S ≥ 2).
fn fractional_delay_error(cycles_per_sample: f64) -> f64 {
    let n = 4000;
    let w = 2.0 * PI * cycles_per_sample;
    let mut worst = 0.0f64;
    for whole in [0.0, 1.0, 2.0, 7.0] {
        for i in 1..20 {
            let s = whole + i as f64 * 0.05;
            let x: Vec<[f64; 2]> = (0..n)
                .map(|k| {
                    let v = (w * k as f64).sin();
                    [v, v]
                })
                .collect();
            let y = Impairments::from_spec(&format!("delay:{s}"), &ctx(), 0)
                .unwrap()
                .apply(&x);
            for (k, p) in y.iter().enumerate().skip(20) {
                worst = worst.max((p[0] - (w * (k as f64 - s)).sin()).abs());
            }
        }
    }
    worst
}

#[test]
fn fractional_delay_matches_a_sine_within_the_documented_error() {
    for (f, bound) in [(1.0 / 50.0, 2e-7), (1.0 / 20.0, 5e-5), (1.0 / 10.0, 2e-3)] {
        let err = fractional_delay_error(f);
        eprintln!("fractional delay, sine at fs*{f}: worst error {err:.3e}");
        assert!(err < bound, "f = {f} fs: {err} ≥ {bound}");
    }
}

/// Peak of `|H(e^jw)|` of the fractional-delay FIR, over a fine grid.
fn fir_peak_gain(samples: f64) -> f64 {
    let line = DelayLine::new(samples);
    (0..=1000)
        .map(|i| {
            let w = PI * i as f64 / 1000.0;
            let (mut re, mut im) = (0.0, 0.0);
            for (k, h) in line.taps[..line.ntaps].iter().enumerate() {
                re += h * (w * k as f64).cos();
                im -= h * (w * k as f64).sin();
            }
            re.hypot(im)
        })
        .fold(0.0, f64::max)
}

#[test]
fn fractional_delay_gain_is_as_documented() {
    let peak = |range: std::ops::Range<u32>| {
        range
            .map(|i| fir_peak_gain(i as f64 / 100.0))
            .fold(0.0, f64::max)
    };
    let centred = peak(201..900);
    let one_to_two = peak(101..200);
    let below_one = peak(1..100);
    eprintln!("fractional delay peak gain: S>=2 {centred}, 1<=S<2 {one_to_two}, S<1 {below_one}");
    assert!(centred <= 1.0 + 1e-12);
    assert!(one_to_two <= 1.1);
    assert!(below_one <= 2.51);
}

#[test]
fn lowpass_follows_the_butterworth_response() {
    let fs = 48_000.0;
    let fc = 4000.0;
    let mut worst = 0.0f64;
    // Tones with a whole number of periods in the measured window.
    for tone in [400.0, 2000.0, 4000.0, 8000.0, 12_000.0] {
        let n = 48_000;
        let x: Vec<[f64; 2]> = sine(n, tone / fs).into_iter().map(|v| [v, v]).collect();
        let y = Impairments::from_spec("lowpass:4000Hz", &ctx(), 0)
            .unwrap()
            .apply(&x);
        let settled = 24_000;
        let gain_db = 10.0
            * (mean_square(y[settled..].iter().map(|p| p[0]))
                / mean_square(x[settled..].iter().map(|p| p[0])))
            .log10();
        let ratio = (PI * tone / fs).tan() / (PI * fc / fs).tan();
        let want_db = -10.0 * (1.0 + ratio.powi(8)).log10();
        eprintln!("lowpass 4 kHz: {tone} Hz -> {gain_db:.4} dB (analytic {want_db:.4} dB)");
        worst = worst.max((gain_db - want_db).abs());
        assert_eq!(
            y.iter().map(|p| p[0]).collect::<Vec<_>>(),
            y.iter().map(|p| p[1]).collect::<Vec<_>>()
        );
        if tone == 400.0 {
            assert!(gain_db.abs() < 0.01, "passband: {gain_db} dB");
        }
        if tone == 12_000.0 {
            assert!(gain_db < -45.0, "stopband: {gain_db} dB");
        }
    }
    assert!(worst < 0.01, "{worst} dB off the analytic response");
}

#[test]
fn packet_fates_hit_the_requested_rates() {
    let n = 100_000;
    for (l, r, d) in [
        (2.0, 1.0, 0.5),
        (30.0, 20.0, 10.0),
        (0.0, 0.0, 0.0),
        (100.0, 0.0, 0.0),
    ] {
        let imp = PacketImpairments {
            loss: l,
            reorder: r,
            duplicate: d,
        };
        let mut fates = PacketImpairer::new(imp, 3).unwrap();
        let mut counts = [0usize; 3];
        for _ in 0..n {
            match fates.fate() {
                PacketFate::Drop => counts[0] += 1,
                PacketFate::Delay(k) => {
                    assert!((1..=MAX_REORDER_DELAY).contains(&k));
                    counts[1] += 1
                }
                PacketFate::DeliverTwice => counts[2] += 1,
                PacketFate::Deliver => {}
            }
        }
        for (got, want) in counts.iter().zip([l, r, d]) {
            let p = want / 100.0;
            let rate = *got as f64 / n as f64;
            // Five binomial standard deviations (and a floor for p = 0, 1).
            let tol = 5.0 * (p * (1.0 - p) / n as f64).sqrt() + 1e-9;
            eprintln!("packet rate: asked {want}%, measured {:.3}%", 100.0 * rate);
            assert!((rate - p).abs() <= tol, "{rate} vs {p}");
        }
    }
    let imp = spec("loss:2%").packet;
    let a: Vec<_> = {
        let mut f = PacketImpairer::new(imp, 1).unwrap();
        (0..1000).map(|_| f.fate()).collect()
    };
    let b: Vec<_> = {
        let mut f = PacketImpairer::new(imp, 2).unwrap();
        (0..1000).map(|_| f.fate()).collect()
    };
    assert_ne!(a, b);
    assert!(PacketImpairer::new(PacketImpairments { loss: 101.0, ..imp }, 1).is_err());
}

#[test]
fn scheduler_delivers_every_surviving_packet_in_its_window() {
    let imp = spec("loss:5%;reorder:10%;duplicate:5%").packet;
    let mut sched = PacketScheduler::new(imp, 9).unwrap();
    let mut out = Vec::new();
    let mut fates = Vec::new();
    for i in 0..10_000u32 {
        fates.push(sched.push(i, &mut out));
    }
    sched.flush(&mut out);
    let mut seen = vec![0u32; fates.len()];
    let mut position = vec![0usize; fates.len()];
    for (k, &p) in out.iter().enumerate() {
        seen[p as usize] += 1;
        position[p as usize] = k;
    }
    let mut moved = 0;
    for (i, fate) in fates.iter().enumerate() {
        let want = match fate {
            PacketFate::Drop => 0,
            PacketFate::DeliverTwice => 2,
            _ => 1,
        };
        assert_eq!(seen[i], want, "packet {i}: {fate:?}");
        if matches!(fate, PacketFate::Delay(_)) {
            moved += 1;
            // Delayed packets come after at least the next one pushed.
            let next_on_time = fates
                .get(i + 1)
                .is_some_and(|f| matches!(f, PacketFate::Deliver | PacketFate::DeliverTwice));
            if next_on_time {
                assert!(position[i] > position[i + 1], "packet {i}");
            }
        }
    }
    assert!(moved > 800);
}
