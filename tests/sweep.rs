//! Whole-program tests of `chaomask sweep`: the theory line, sharding and
//! merging, and bad grids.

mod common;

use common::*;

#[test]
fn masked_channel_noise_follows_the_theory_line() {
    let dir = tempfile::tempdir().unwrap();
    let o = run(&[
        "sweep",
        "--axis",
        "snr_masked=20:80:20",
        "--seeds",
        "2",
        "--duration-s",
        "2",
        "--json",
        "--out",
        &s(dir.path()),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let pts = j["points"].as_array().unwrap();
    assert_eq!(pts.len(), 4);
    for p in pts {
        let (m, t) = (
            p["snr_mean_db"].as_f64().unwrap(),
            p["theory_db"].as_f64().unwrap(),
        );
        assert!((m - t).abs() < 2.0, "measured {m} vs theory {t}");
    }
    for f in ["sweep.csv", "sweep-runs.csv", "sweep.svg", "sweep.png"] {
        assert!(dir.path().join(f).exists(), "{f}");
    }
}

#[test]
fn an_f64_wire_keeps_the_right_key_far_above_a_wrong_keys_residue() {
    let dir = tempfile::tempdir().unwrap();
    let o = run(&[
        "sweep",
        "--axis",
        "wire=f32,f64",
        "--axis",
        "mismatch=0,0.01",
        "--axis",
        "level_db=-80",
        "--seeds",
        "1",
        "--duration-s",
        "2",
        "--json",
        "--out",
        &s(dir.path()),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let pts = j["points"].as_array().unwrap();
    assert_eq!(pts.len(), 4);
    // last axis fastest: (f32, 0), (f32, 0.01), (f64, 0), (f64, 0.01)
    let snr: Vec<f64> = pts
        .iter()
        .map(|p| p["snr_mean_db"].as_f64().unwrap())
        .collect();
    // Measured here: 70.0, -14.3, 246.5, -14.3 dB.
    assert!(snr[0] > 60.0 && snr[0] < 80.0, "f32 right key {}", snr[0]);
    assert!(snr[2] > 200.0, "f64 right key {}", snr[2]);
    // the wrong key's residue is the key's, not the wire's
    assert!(snr[1] < 0.0 && snr[3] < 0.0, "{snr:?}");
    assert!((snr[1] - snr[3]).abs() < 0.5, "{snr:?}");
    let bad = run(&["sweep", "--axis", "wire=f16", "--out", &s(dir.path())]);
    assert!(!bad.status.success());
    assert!(
        stderr(&bad).contains("wire `f16` is not f32 or f64"),
        "{}",
        stderr(&bad)
    );
}

#[test]
fn merged_shards_equal_the_single_run() {
    let dir = tempfile::tempdir().unwrap();
    let args = [
        "--axis",
        "snr_both=10,40",
        "--axis",
        "mask=x1,x3",
        "--seeds",
        "2",
        "--duration-s",
        "1",
    ];
    let single = dir.path().join("single");
    let o = run(&[&["sweep"][..], &args, &["--out", &s(&single)]].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    let mut shards = Vec::new();
    for i in 0..3 {
        let d = dir.path().join(format!("shard{i}"));
        let sh = format!("{i}/3");
        let o = run(&[&["sweep"][..], &args, &["--shard", &sh, "--out", &s(&d)]].concat());
        assert!(o.status.success(), "{}", stderr(&o));
        shards.push(s(&d));
    }
    let merged = dir.path().join("merged");
    let mut a = vec!["sweep", "merge"];
    a.extend(shards.iter().map(String::as_str));
    let m = s(&merged);
    a.extend(["--out", &m]);
    let o = run(&a);
    assert!(o.status.success(), "{}", stderr(&o));
    for f in ["sweep-runs.csv", "sweep.csv"] {
        assert_eq!(
            std::fs::read(single.join(f)).unwrap(),
            std::fs::read(merged.join(f)).unwrap(),
            "{f} differs"
        );
    }
    // A missing shard is an error, not a silently smaller result.
    let o = run(&[
        "sweep",
        "merge",
        &shards[0],
        "--out",
        &s(&dir.path().join("m2")),
    ]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("missing"), "{}", stderr(&o));
}

#[test]
fn bad_grids_name_the_bad_part() {
    let dir = tempfile::tempdir().unwrap();
    let out = s(dir.path());
    for (arg, needle) in [
        ("snr=1", "snr"),
        ("bits=-3", "-3"),
        ("beta=0:10:-1", "step"),
        ("mask=x2", "x2"),
        ("level_db=", "no values"),
    ] {
        let o = run(&["sweep", "--axis", arg, "--out", &out, "--force"]);
        assert!(!o.status.success(), "{arg}");
        assert!(stderr(&o).contains(needle), "{arg}: {}", stderr(&o));
    }
    let o = run(&["sweep", "--out", &out, "--force"]);
    assert!(stderr(&o).contains("empty"), "{}", stderr(&o));
    let o = run(&[
        "sweep",
        "--axis",
        "snr_masked=10",
        "--impair",
        "loss:120%",
        "--out",
        &out,
        "--force",
    ]);
    assert!(stderr(&o).contains("120%"), "{}", stderr(&o));
    let o = run(&[
        "sweep",
        "--axis",
        "snr_masked=10",
        "--shard",
        "3/3",
        "--out",
        &out,
        "--force",
    ]);
    assert!(stderr(&o).contains("3/3"), "{}", stderr(&o));
}

/// The in-process lab is the real link: one sweep point, with its run
/// seed, equals `chaomask-tx --seed s` → f32 file → `chaomask-rx --seed
/// s+1` (the same link plan and seeded starts, `core::link::plan`), to
/// the ten digits the sweep writes.
#[test]
fn a_sweep_point_equals_the_real_processes() {
    let dir = tempfile::tempdir().unwrap();
    let o = run(&[
        "sweep",
        "--axis",
        "level_db=-30",
        "--seeds",
        "1",
        "--out",
        &s(dir.path()),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let runs = std::fs::read_to_string(dir.path().join("sweep-runs.csv")).unwrap();
    let row: Vec<String> = runs
        .lines()
        .filter(|l| !l.starts_with('#'))
        .nth(1)
        .expect("one run")
        .split(',')
        .map(str::to_string)
        .collect();
    let (seed, snr, seg): (u64, f64, f64) = (
        row[2].parse().unwrap(),
        row[3].parse().unwrap(),
        row[4].parse().unwrap(),
    );
    let t = dir.path().join("t.wav");
    let speech = sample("speech-16k-mono-s16.wav");
    tx_to_file(
        &t,
        &[
            "--input",
            &s(&speech),
            "--format",
            "f32",
            "--seed",
            &seed.to_string(),
        ],
    );
    let rx_seed = seed.wrapping_add(1).to_string();
    let j = rx_from_file(&t, &["--reference", &s(&speech), "--seed", &rx_seed]);
    let (p_snr, p_seg) = (num(&j, "snr_db"), num(&j, "seg_snr_db"));
    assert!(
        (p_snr - snr).abs() <= 1e-9 * snr.abs(),
        "{p_snr} vs sweep {snr}"
    );
    assert!(
        (p_seg - seg).abs() <= 1e-9 * seg.abs(),
        "{p_seg} vs sweep {seg}"
    );
}
