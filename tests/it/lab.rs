//! Whole-program tests of the lab CLI: design, simulate, scan, and the
//! one-line errors for bad input.

use crate::common::*;

fn json(o: &std::process::Output) -> serde_json::Value {
    assert!(o.status.success(), "{}", stderr(o));
    serde_json::from_slice(&o.stdout).unwrap()
}

#[test]
fn design_reports_the_exact_beta_interval_and_writes_the_loci() {
    let dir = tempfile::tempdir().unwrap();
    let o = run(&[
        "design",
        "--preset",
        "paper",
        "--json",
        "--out",
        &s(dir.path()),
    ]);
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

fn scan_json(dir: &std::path::Path, extra: &[&str]) -> serde_json::Value {
    let mut a = vec!["scan", "--json", "--force", "--out"];
    let out = s(dir);
    a.push(&out);
    a.extend_from_slice(extra);
    json(&run(&a))
}

/// The paper's values under u = beta e2: no synchronisation from 0 to
/// about -1.28 (the exact Floquet exponent of the error monodromy is
/// positive there), one window from there to the end of the range; the
/// Floquet column agrees with the QR median.
#[test]
fn scan_of_the_papers_values_has_one_window_from_about_minus_1_28() {
    let dir = tempfile::tempdir().unwrap();
    let j = scan_json(dir.path(), &["--preset", "paper", "--starts", "4"]);
    let thr = j["threshold"].as_f64().unwrap();
    assert!((-1.38..=-1.18).contains(&thr), "threshold {thr}");
    let w = j["windows"].as_array().unwrap();
    assert_eq!(w.len(), 1, "{w:?}");
    assert_eq!(w[0][1].as_f64().unwrap(), -20.0);
    for p in j["points"].as_array().unwrap() {
        let (g, cle) = (p["gain"].as_f64().unwrap(), p["cle"].as_f64().unwrap());
        let fl = p["floquet"]
            .as_f64()
            .expect("the paper's master is periodic");
        assert!(
            (cle - fl).abs() < 3e-3,
            "beta {g}: QR {cle} vs Floquet {fl}"
        );
        if (-1.18..=-0.1).contains(&g) {
            assert!(fl > 0.0 && cle > 0.0, "beta {g}: {cle} / {fl}");
        }
    }
}

/// The default key's threshold does not depend on the grid: 41 and 401
/// points agree to 0.02, both near -2.2 (slaves a millionth off the
/// master drift away at -2 and lock at -2.3).
#[test]
fn scan_threshold_of_the_default_key_does_not_depend_on_the_grid() {
    let dir = tempfile::tempdir().unwrap();
    let coarse = scan_json(dir.path(), &["--starts", "4"]);
    let fine = scan_json(dir.path(), &["--starts", "4", "--steps", "401"]);
    let (a, b) = (
        coarse["threshold"].as_f64().unwrap(),
        fine["threshold"].as_f64().unwrap(),
    );
    assert!((-2.35..=-2.05).contains(&a), "41 points: {a}");
    assert!((-2.35..=-2.05).contains(&b), "401 points: {b}");
    assert!((a - b).abs() <= 0.02, "{a} vs {b}");
    assert!(coarse["master_lyapunov"].as_f64().unwrap() > 0.05);
    let q = coarse["threshold_over_starts"]["quartiles"]
        .as_array()
        .unwrap();
    assert!(q[0].as_f64().unwrap() <= q[2].as_f64().unwrap());
}

/// The decay time constant at beta = -10 on the default key as a
/// distribution over 20 seeds (a single seed sits anywhere in it), and the
/// paper's values tested directly: 20 slaves a millionth off the master
/// never lock at -1.2 and all lock at -1.35.
#[test]
fn simulate_sync_over_seeds_gives_tau_and_lock_counts() {
    let dir = tempfile::tempdir().unwrap();
    let out = s(dir.path());
    let sync = |extra: &[&str]| {
        let mut a = vec![
            "simulate", "sync", "--json", "--force", "--out", &out, "--seeds", "20",
        ];
        a.extend_from_slice(extra);
        json(&run(&a))
    };
    let j = sync(&["--beta", "-10"]);
    let over = &j["over_seeds"];
    assert_eq!(over["locked"], 20);
    let tau = over["tau_rc"].as_array().unwrap();
    let (q1, med, q3) = (
        tau[0].as_f64().unwrap(),
        tau[1].as_f64().unwrap(),
        tau[2].as_f64().unwrap(),
    );
    assert!(q1 <= med && med <= q3, "{tau:?}");
    assert!((6.5..8.5).contains(&med), "median tau {med}");
    let near = ["--preset", "paper", "--near", "1e-6", "--duration", "1500"];
    let mut a = near.to_vec();
    a.extend(["--beta", "-1.2"]);
    assert_eq!(sync(&a)["over_seeds"]["locked"], 0);
    let mut a = near.to_vec();
    a.extend(["--beta", "-1.35"]);
    assert_eq!(sync(&a)["over_seeds"]["locked"], 20);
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
    // The lab may study a non-chaotic key (with a warning) ...
    let o = run(&[
        "simulate",
        "sync",
        "--key",
        &s(&calm),
        "--out",
        &s(dir.path()),
        "--force",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("not chaotic"), "{}", stderr(&o));
    // ... but a transmission with it is refused, naming the class, and
    // leaves no file behind.
    let t = dir.path().join("t.wav");
    let msg = sample("speech-16k-mono-s16.wav");
    let tx = |extra: &[&str]| {
        let mut a = vec!["tx", "--input", msg.to_str().unwrap()];
        let to = format!("file:{}", s(&t));
        a.extend_from_slice(&["--to", &to]);
        a.extend_from_slice(extra);
        run(&a)
    };
    let o = tx(&["--key", &s(&calm)]);
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(
        e.contains("not chaotic") && e.contains("--allow-non-chaotic"),
        "{e}"
    );
    assert!(!t.exists());
    // The paper's own values: periodic, period-4, refused with the period.
    let o = tx(&["--preset", "paper"]);
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(
        e.contains("periodic (period-4") && e.contains("122."),
        "{e}"
    );
    assert!(!t.exists());
    // Allowed on request.
    let o = tx(&["--preset", "paper", "--allow-non-chaotic"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(t.exists());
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

#[test]
fn orbit_classifies_the_paper_as_period_4_and_the_default_as_chaotic() {
    let o = run(&["orbit", "--preset", "paper", "--starts", "4", "--json"]);
    let j = json(&o);
    assert_eq!(j["class"], "periodic", "{j}");
    assert_eq!(j["period_k"], 4);
    let t = j["period_rc"].as_f64().unwrap();
    assert!((t - 25.9605).abs() < 1e-3, "{t}");
    let l = j["lyapunov"].as_array().unwrap();
    assert_eq!(l.len(), 3);
    assert!(l[0].as_f64().unwrap().abs() < 0.005, "{l:?}");
    let f = j["floquet"].as_array().unwrap();
    assert!((f[0]["abs"].as_f64().unwrap() - 1.0).abs() < 1e-6, "{f:?}");
    assert!(
        (f[1]["re"].as_f64().unwrap() + 0.5926).abs() < 1e-3,
        "{f:?}"
    );
    let o = run(&["orbit", "--starts", "4", "--json", "--rate", "16000"]);
    let j = json(&o);
    assert_eq!(j["class"], "chaotic", "{j}");
    assert!(j["floquet"].is_null() && j["period_rc"].is_null());
    assert!(j["largest_exponent_min"].as_f64().unwrap() > 0.05, "{j}");
    assert_eq!(j["map"]["class"], "chaotic", "{j}");
}

#[test]
fn bifurcation_and_lyapunov_map_write_csv_and_pictures() {
    let dir = tempfile::tempdir().unwrap();
    let b = dir.path().join("b");
    let o = run(&[
        "bifurcation",
        "--preset",
        "paper",
        "--param",
        "c:-0.67:-0.62",
        "--steps",
        "12",
        "--duration",
        "300",
        "--out",
        &s(&b),
        "--json",
    ]);
    let j = json(&o);
    // The paper's c = -0.66 end is periodic, c = -0.63 chaotic.
    assert!(j["periodic"].as_u64().unwrap() >= 2, "{j}");
    assert!(j["chaotic"].as_u64().unwrap() >= 2, "{j}");
    for f in [
        "bifurcation-points.csv",
        "bifurcation-lyapunov.csv",
        "bifurcation.png",
        "bifurcation.svg",
        "bifurcation-lyapunov.png",
    ] {
        assert!(b.join(f).metadata().unwrap().len() > 100, "{f}");
    }
    let m = dir.path().join("m");
    let o = run(&[
        "lyapunov-map",
        "--x",
        "R2:55k:61k",
        "--y",
        "Rv:70k:84k",
        "--size",
        "5",
        "--duration",
        "200",
        "--out",
        &s(&m),
        "--json",
    ]);
    let j = json(&o);
    assert_eq!(j["size"], 5);
    let csv = std::fs::read_to_string(m.join("lyapunov-map.csv")).unwrap();
    assert_eq!(csv.lines().filter(|l| !l.starts_with('#')).count(), 26);
    assert!(m.join("lyapunov-map.png").metadata().unwrap().len() > 1000);
    let o = run(&["bifurcation", "--param", "q:0:1"]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("unknown parameter `q`"),
        "{}",
        stderr(&o)
    );
}
