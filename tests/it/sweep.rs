//! Whole-program tests of `chaomask sweep`: the theory line, sharding and
//! merging (empty shards, strangers, the cluster scripts), run statuses,
//! the sigma axis, default folders, and bad grids.

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use crate::common::*;

/// `chaomask ARGS` run in the folder `cwd`.
fn run_in(cwd: &Path, args: &[&str]) -> std::process::Output {
    output(
        Command::new(exe()).args(args).current_dir(cwd),
        Duration::from_secs(120),
    )
}

/// The data rows of a CSV (comment lines and the header skipped), split.
fn rows(path: &Path) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(path).unwrap();
    text.lines()
        .filter(|l| !l.starts_with('#'))
        .skip(1)
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect()
}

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
    // 4 points in 6 shards: two are empty, as a fixed array size makes them.
    let mut shards = Vec::new();
    for i in 0..6 {
        let d = dir.path().join(format!("shard{i}"));
        let sh = format!("{i}/6");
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
    for i in [4, 5] {
        let runs =
            std::fs::read_to_string(dir.path().join(format!("shard{i}/sweep-runs.csv"))).unwrap();
        assert_eq!(
            rows(&dir.path().join(format!("shard{i}/sweep-runs.csv"))).len(),
            0
        );
        // an empty shard's header is the others': no NaN where a number belongs
        assert!(!runs.contains("NaN"), "{runs}");
        assert!(runs.contains("chaos peak 0.1"), "{runs}");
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
    // The sweep scores the recovered signal; rx scores that too, beside
    // the score of its (16-bit) output.
    let (p_snr, p_seg) = (num(&j, "signal_snr_db"), num(&j, "signal_seg_snr_db"));
    assert!(
        (p_snr - snr).abs() <= 1e-9 * snr.abs(),
        "{p_snr} vs sweep {snr}"
    );
    assert!(
        (p_seg - seg).abs() <= 1e-9 * seg.abs(),
        "{p_seg} vs sweep {seg}"
    );
}

/// Shards of another sweep, the same shard twice, or shards of another
/// split are refused, naming what differs.
#[test]
fn shards_that_do_not_belong_together_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let shard = |name: &str, sh: &str, seed: &str| {
        let d = dir.path().join(name);
        let o = run(&[
            "sweep",
            "--axis",
            "snr_both=20,40,60",
            "--seeds",
            "1",
            "--duration-s",
            "0.3",
            "--seed",
            seed,
            "--shard",
            sh,
            "--out",
            &s(&d),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        s(&d)
    };
    let a0 = shard("a0", "0/2", "1");
    let a1 = shard("a1", "1/2", "1");
    let b1 = shard("b1", "1/2", "7");
    let c1 = shard("c1", "1/3", "1");
    let out = s(&dir.path().join("m"));
    let merge = |inputs: &[&str]| {
        let mut a = vec!["sweep", "merge"];
        a.extend(inputs);
        a.extend(["--out", &out, "--force"]);
        run(&a)
    };
    let o = merge(&[&a0, &b1]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("different sweep") && stderr(&o).contains("base seed 7"),
        "{}",
        stderr(&o)
    );
    let o = merge(&[&a0, &a1, &a1]);
    assert!(stderr(&o).contains("both shard 1/2"), "{}", stderr(&o));
    let o = merge(&[&a0, &c1]);
    assert!(stderr(&o).contains("different splits"), "{}", stderr(&o));
    let o = merge(&[&a0, &a1]);
    assert!(o.status.success(), "{}", stderr(&o));
}

/// The cluster recipe as written: scripts/sweep-array.sbatch run as N
/// array tasks at once (more than the grid's points), merged, equals the
/// single run (scripts/test-shards.sh).
#[test]
fn the_cluster_recipe_merges_to_the_single_run() {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/test-shards.sh");
    let o = output(
        Command::new("bash")
            .arg(&script)
            .arg("6")
            .env("CHAOMASK", exe()),
        Duration::from_secs(120),
    );
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{out}{}", stderr(&o));
    assert!(
        out.contains("6 shards (2 empty) merged equal the single run"),
        "{out}"
    );
}

/// A receiver that runs off is labelled `diverged` in both CSVs and the
/// table, with empty cells where its numbers would be; a wrong key is
/// `not-locked` with its (poor) numbers kept.
#[test]
fn runs_are_labelled_ok_not_locked_or_diverged() {
    let dir = tempfile::tempdir().unwrap();
    let o = run(&[
        "sweep",
        "--axis",
        "beta=-1000",
        "--seeds",
        "2",
        "--duration-s",
        "0.3",
        "--out",
        &s(&dir.path().join("b")),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let table = String::from_utf8_lossy(&o.stdout);
    assert!(table.contains("diverged"), "{table}");
    assert!(!table.contains("NaN"), "{table}");
    let runs = rows(&dir.path().join("b/sweep-runs.csv"));
    assert_eq!(runs.len(), 2);
    for r in &runs {
        assert_eq!(r[7], "diverged", "{r:?}");
    }
    let pts = std::fs::read_to_string(dir.path().join("b/sweep.csv")).unwrap();
    assert!(!pts.contains("NaN"), "{pts}");
    assert!(pts.lines().any(|l| l.contains(",diverged,0,2,")), "{pts}");

    let o = run(&[
        "sweep",
        "--axis",
        "mismatch=0,0.01",
        "--axis",
        "snr_masked=inf,40",
        "--seeds",
        "1",
        "--duration-s",
        "0.3",
        "--out",
        &s(&dir.path().join("m")),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let runs = rows(&dir.path().join("m/sweep-runs.csv"));
    let status: Vec<&str> = runs.iter().map(|r| r[7].as_str()).collect();
    // noise on the masked signal does not move the sync: still locked
    assert_eq!(status, ["ok", "ok", "not-locked", "not-locked"], "{runs:?}");
    let wrong: f64 = runs[2][3].parse().unwrap();
    assert!(wrong.is_finite() && wrong < 60.0, "{runs:?}");
}

/// A `sigma` axis sets the receiver's design only: sigma 2 is the default
/// receiver, run for run; another sigma is another receiver; beta and
/// sigma together are refused.
#[test]
fn the_sigma_axis_designs_the_receiver() {
    let dir = tempfile::tempdir().unwrap();
    let go = |axis: &str, name: &str| {
        let o = run(&[
            "sweep",
            "--axis",
            axis,
            "--seeds",
            "1",
            "--duration-s",
            "0.5",
            "--json",
            "--out",
            &s(&dir.path().join(name)),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        rows(&dir.path().join(name).join("sweep-runs.csv"))
    };
    let sig = go("sigma=2,8", "s");
    let base = go("level_db=-30", "d");
    assert_eq!(sig[0][2], base[0][2], "the same run seed");
    assert_eq!(sig[0][3], base[0][3], "sigma 2 is the default receiver");
    assert_ne!(sig[1][3], base[0][3], "sigma 8 is another receiver");
    assert_eq!(sig[1][7], "ok");
    let o = run(&[
        "sweep",
        "--axis",
        "sigma=2",
        "--axis",
        "beta=-1",
        "--out",
        &s(&dir.path().join("x")),
    ]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("exclude each other"), "{}", stderr(&o));
    let o = run(&[
        "sweep",
        "--axis",
        "sigma=0",
        "--out",
        &s(&dir.path().join("x")),
    ]);
    assert!(
        stderr(&o).contains("sigma 0 must be positive"),
        "{}",
        stderr(&o)
    );
}

/// Without --out every sweep writes to its own folder, named by its axes
/// and its settings, printed; a shard to a subfolder of it, and a merge
/// of those shards where the single run writes.
#[test]
fn every_sweep_gets_its_own_folder() {
    let dir = tempfile::tempdir().unwrap();
    let speech = s(&sample("speech-16k-mono-s16.wav"));
    let go = |extra: &[&str]| {
        let mut a = vec![
            "sweep",
            "--axis",
            "snr_masked=20,40",
            "--seeds",
            "1",
            "--duration-s",
            "0.3",
            "--input",
            &speech,
        ];
        a.extend(extra);
        let o = run_in(dir.path(), &a);
        assert!(o.status.success(), "{}", stderr(&o));
        let out = String::from_utf8_lossy(&o.stdout).into_owned();
        out.lines()
            .find_map(|l| l.strip_prefix("files: "))
            .unwrap_or_else(|| panic!("no files line: {out}"))
            .to_string()
    };
    let a = go(&[]);
    assert!(a.starts_with("out/sweep/snr_masked-"), "{a}");
    assert!(dir.path().join(&a).join("sweep.csv").exists());
    assert_eq!(go(&[]), a, "the same sweep, the same folder");
    let b = go(&["--seed", "9"]);
    assert_ne!(a, b, "another seed, another folder");
    let sh0 = go(&["--shard", "0/2"]);
    let sh1 = go(&["--shard", "1/2"]);
    assert_eq!(sh0, format!("{a}/shard-0-of-2"));
    let single = std::fs::read(dir.path().join(&a).join("sweep-runs.csv")).unwrap();
    let o = run_in(dir.path(), &["sweep", "merge", &sh0, &sh1]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains(&a));
    assert_eq!(
        std::fs::read(dir.path().join(&a).join("sweep-runs.csv")).unwrap(),
        single
    );
}

/// A payload sweep's points from `--json`, with the column they came
/// from as a number (`None` for an empty cell).
fn payload_points(args: &[&str], dir: &Path) -> Vec<serde_json::Value> {
    let o = run(&[&["sweep"][..], args, &["--json", "--out", &s(dir)]].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    j["points"].as_array().unwrap().clone()
}

fn count(p: &serde_json::Value, k: &str) -> u64 {
    p[k].as_u64().unwrap_or_else(|| panic!("{k} in {p}"))
}

/// Issue 13's target: the uncoded bit error rate within a factor of 2 of
/// the Gray M-PAM theory (at the noise the channel SNR implies) wherever
/// the theory is between 1e-1 and 1e-5; the code repairing everything at
/// a raw rate of about 1e-3 and failing at 1e-1; no code leaving exactly
/// the uncoded errors.
#[test]
fn payload_bit_error_rates_follow_the_pam_theory() {
    let dir = tempfile::tempdir().unwrap();
    let pts = payload_points(
        &[
            "--axis",
            "bits_per_symbol=1,4",
            "--axis",
            "coding=on,off",
            "--axis",
            "snr_masked=32,36,40,42,50,54,58",
            "--replicates",
            "2",
            "--payload-bytes",
            "65536",
            "--seed",
            "13",
        ],
        dir.path(),
    );
    assert_eq!(pts.len(), 28);
    let mut compared = 0;
    for p in &pts {
        assert_eq!(p["status"], "ok", "{p}");
        let theory = p["theory_ber_nominal"].as_f64().unwrap();
        let ber = p["ber"].as_f64().unwrap();
        // the masked channel's noise is all there is (the f32 wire's is
        // 30 dB or more under it here)
        let (sg, nominal) = (
            p["sigma"].as_f64().unwrap(),
            p["sigma_nominal"].as_f64().unwrap(),
        );
        assert!(
            (sg / nominal - 1.0).abs() < 0.01,
            "sigma {sg} vs {nominal}: {p}"
        );
        if (1e-5..=1e-1).contains(&theory) {
            assert!(
                ber > theory / 2.0 && ber < theory * 2.0,
                "measured BER {ber:e} vs theory {theory:e}: {p}"
            );
            compared += 1;
        }
        let coded = p["coding"].as_bool().unwrap();
        if !coded {
            // 65536 bytes fill whole symbols at 1 and 4 bits: no pad bits
            assert_eq!(
                count(p, "residual_bit_errors"),
                count(p, "bit_errors"),
                "{p}"
            );
            assert_eq!(count(p, "data_bits"), count(p, "coded_bits"), "{p}");
        } else if theory < 2e-3 {
            assert_eq!(count(p, "residual_bit_errors"), 0, "{p}");
            assert_eq!(count(p, "codewords_failed"), 0, "{p}");
            assert!(theory < 1e-4 || count(p, "bit_errors") > 100, "{p}");
        } else if theory > 0.05 {
            assert!(count(p, "codewords_failed") > 0, "{p}");
        }
    }
    // k = 1 at 32..42 dB and k = 4 at 50..58 dB (theory 1e-1 to 3e-5)
    assert!(
        compared >= 12,
        "only {compared} points between 1e-1 and 1e-5"
    );
    for f in ["sweep.csv", "sweep-runs.csv", "sweep.svg", "sweep.png"] {
        assert!(dir.path().join(f).exists(), "{f}");
    }
    let runs = std::fs::read_to_string(dir.path().join("sweep-runs.csv")).unwrap();
    assert!(runs.contains("sigma_nominal = Pam::rms"), "{runs}");
    assert!(
        runs.lines()
            .any(|l| l.starts_with("point,rep,seed,payload_seed,"))
    );
}

/// A sharded payload sweep merges into exactly the single run; bad
/// payload flags name the value.
#[test]
fn payload_shards_merge_to_the_single_run() {
    let dir = tempfile::tempdir().unwrap();
    let args = [
        "--axis",
        "bits_per_symbol=2,3",
        "--axis",
        "coding=on,off",
        "--axis",
        "snr_masked=40,46",
        "--replicates",
        "2",
        "--payload-bytes",
        "3000",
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
    assert_eq!(rows(&single.join("sweep-runs.csv")).len(), 16);
    let out = s(&dir.path().join("bad"));
    for (extra, needle) in [
        (&["--axis", "bits_per_symbol=0"][..], "bits per symbol 0"),
        (&["--axis", "bits_per_symbol=17"][..], "bits per symbol 17"),
        (
            &["--axis", "bits_per_symbol=2", "--axis", "coding=maybe"][..],
            "coding `maybe` is not on or off",
        ),
        (&["--axis", "coding=on"][..], "bits_per_symbol axis"),
        (
            &["--axis", "bits_per_symbol=2", "--payload-bytes", "0"][..],
            "--payload-bytes = 0",
        ),
        (
            &["--axis", "snr_masked=40", "--payload-bytes", "100"][..],
            "--payload-bytes = 100 needs",
        ),
    ] {
        let o = run(&[&["sweep"][..], extra, &["--out", &out, "--force"]].concat());
        assert!(!o.status.success(), "{extra:?}");
        assert!(stderr(&o).contains(needle), "{extra:?}: {}", stderr(&o));
    }
}
