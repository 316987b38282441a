//! Whole-program tests of the lab CLI: design, simulate, scan, and the
//! one-line errors for bad input.

mod common;

use common::*;

fn json(o: &std::process::Output) -> serde_json::Value {
    assert!(o.status.success(), "{}", stderr(o));
    serde_json::from_slice(&o.stdout).unwrap()
}

#[test]
fn design_reports_the_exact_beta_interval_and_writes_the_loci() {
    let dir = tempfile::tempdir().unwrap();
    let o = run(&["design", "--json", "--out", &s(dir.path())]);
    let j = json(&o);
    let beta = &j["single_gain"][1];
    assert_eq!(beta["gain"], "beta");
    let hi = beta["a1"]["interval"]["hi"].as_f64().unwrap();
    assert!((hi - (1.0 - 5.8 / 0.66)).abs() < 1e-9, "{hi}");
    assert!(
        beta["a0"]["empty_because"]
            .as_str()
            .unwrap()
            .contains("imaginary axis")
    );
    assert_eq!(j["modes"][0]["verdict"], "marginal");
    assert_eq!(j["modes"][1]["verdict"], "hurwitz");
    for f in [
        "root-locus.csv",
        "root-locus-a0.svg",
        "root-locus-a0.png",
        "root-locus-a1.svg",
        "root-locus-a1.png",
    ] {
        assert!(dir.path().join(f).metadata().unwrap().len() > 100, "{f}");
    }
}

#[test]
fn simulate_sync_synchronises_for_the_paper_design_and_not_without_control() {
    let dir = tempfile::tempdir().unwrap();
    let j = json(&run(&[
        "simulate",
        "sync",
        "--beta",
        "-10",
        "--seed",
        "3",
        "--json",
        "--out",
        &s(dir.path()),
    ]));
    assert!(j["sync_time_rc"].as_f64().unwrap() > 1.0);
    assert!(j["final_error"].as_f64().unwrap() < 1e-9);
    let tau = j["tau_rc"].as_f64().unwrap();
    assert!(tau > 2.0 && tau < 30.0, "{tau}");
    assert_eq!(j["seed"], 3);
    let j = json(&run(&[
        "simulate",
        "sync",
        "--beta",
        "0",
        "--json",
        "--out",
        &s(dir.path()),
        "--force",
    ]));
    assert!(j["sync_time_rc"].is_null());
}

#[test]
fn scan_finds_a_threshold_well_below_the_papers_bound() {
    let dir = tempfile::tempdir().unwrap();
    let j = json(&run(&[
        "scan",
        "--from",
        "0",
        "--to",
        "-12",
        "--steps",
        "13",
        "--duration",
        "400",
        "--json",
        "--out",
        &s(dir.path()),
    ]));
    let thr = j["threshold"].as_f64().unwrap();
    assert!(thr < 0.0 && thr > -8.0, "threshold {thr}");
    assert!(j["master_lyapunov"].as_f64().unwrap() > 0.05);
}

#[test]
fn bad_input_gives_one_line_errors_naming_the_value() {
    let dir = tempfile::tempdir().unwrap();
    let cases: Vec<(Vec<String>, &str)> = vec![
        (
            vec!["design".into(), "--preset".into(), "lorenz".into()],
            "lorenz",
        ),
        (
            vec!["design".into(), "--circuit".into(), "R=47k,Q=1".into()],
            "Q",
        ),
        (
            vec!["design".into(), "--circuit".into(), "R=abc".into()],
            "abc",
        ),
        (
            vec![
                "simulate".into(),
                "sync".into(),
                "--beta".into(),
                "nan".into(),
            ],
            "NaN",
        ),
        (
            vec!["scan".into(), "--gain".into(), "delta".into()],
            "delta",
        ),
    ];
    for (args, needle) in cases {
        let mut a: Vec<&str> = args.iter().map(String::as_str).collect();
        let out = s(dir.path());
        a.extend(["--out", &out, "--force"]);
        let o = run(&a);
        assert!(!o.status.success(), "{args:?}");
        let e = stderr(&o);
        assert!(e.contains(needle), "{args:?}: {e}");
        assert_eq!(e.trim().lines().count(), 1, "{args:?}: {e}");
    }
    // A malformed key file and a non-chaotic key.
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "[params]\na_neg = \"x\"\n").unwrap();
    let o = run(&[
        "simulate",
        "sync",
        "--key",
        &s(&bad),
        "--out",
        &s(dir.path()),
        "--force",
    ]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("bad.toml"), "{}", stderr(&o));
    let calm = dir.path().join("calm.toml");
    std::fs::write(
        &calm,
        "[params]\na_neg = -1.0\nu_neg = 0.7\nu_pos = -0.7\nb = -1.0\nc = -0.66\n",
    )
    .unwrap();
    let o = run(&[
        "simulate",
        "sync",
        "--key",
        &s(&calm),
        "--out",
        &s(dir.path()),
        "--force",
    ]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("not chaotic"), "{}", stderr(&o));
}

#[test]
fn design_on_the_discrete_map_shows_the_held_paper_gain_diverging() {
    let dir = tempfile::tempdir().unwrap();
    let j = json(&run(&[
        "design",
        "--dt",
        "0.406",
        "--json",
        "--out",
        &s(dir.path()),
    ]));
    let d = &j["discrete"];
    // Held u = -10 e2 over a 0.406 sample: an A1 eigenvalue outside the unit circle.
    assert!(d["held_spectra"][1][0].as_f64().unwrap() > 1.0, "{d}");
    assert!(d["held_cle"].as_f64().unwrap() > 0.0, "{d}");
    // The designed gain contracts in A1 and locks; A0 keeps its unit eigenvalue.
    assert!(d["designed_spectra"][1][0].as_f64().unwrap() < 0.9, "{d}");
    assert!(
        (d["designed_spectra"][0][0].as_f64().unwrap() - 1.0).abs() < 1e-6,
        "{d}"
    );
    assert!(d["designed_cle"].as_f64().unwrap() < -0.1, "{d}");
    assert!(d["lock_samples"].as_u64().unwrap() < 2000, "{d}");
}
