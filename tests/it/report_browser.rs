//! Whole-program: `chaomask tx` writes a 16-bit transmission file,
//! `chaomask report` makes its page, and headless Chromium, driven
//! through chromedriver (WebDriver: JSON over HTTP on a loopback port the
//! OS chose), opens it from disk: every `<audio>` loads its metadata and
//! reports the duration of the WAV beside the page, every `<img>` decodes
//! with a non-zero size, and the browser's console has no errors. The
//! screenshot is kept in `target/tmp/report-browser/screenshot.png`; the
//! page's load time (navigation timing) and size are printed, not
//! asserted. Beside it: a text report (the text shown, the key only with
//! `--show-key`), refusals, and `demo --report`.
//!
//! Without `/usr/bin/chromedriver` the browser test says so loudly and
//! passes, unless `CHAOMASK_REQUIRE_BROWSER` is set (`.ci/run` sets it,
//! after installing Debian's chromium and chromium-driver): then it fails.

use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use crate::common::*;
use base64::Engine;
use serde_json::{Value, json};

const CHROMEDRIVER: &str = "/usr/bin/chromedriver";
const CHROMIUM: &str = "/usr/bin/chromium";

/// The default key's `c`, as `Model::describe` would print it.
fn key_c() -> String {
    chaomask_core::Params::DEFAULT.c.to_string()
}

fn report(dir: &Path, args: &[&str]) -> std::process::Output {
    let out = s(dir);
    let mut a = vec!["report", "--out", &out];
    a.extend_from_slice(args);
    let o = run(&a);
    assert!(o.status.success(), "report failed: {}", stderr(&o));
    o
}

/// chromedriver on a loopback port, stopped (by its own handle) on drop.
struct Driver {
    child: Child,
    port: u16,
}

impl Drop for Driver {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// One WebDriver request; the response's `value`. Bounded: a minute to
/// answer, at most 64 MiB of answer.
fn call(port: u16, method: &str, path: &str, body: Option<Value>) -> Result<Value, String> {
    let mut s = TcpStream::connect(("127.0.0.1", port)).map_err(|e| e.to_string())?;
    s.set_read_timeout(Some(Duration::from_secs(60))).ok();
    let body = body.map(|b| b.to_string()).unwrap_or_default();
    // One write: the whole request at once.
    let req = format!(
        "{method} {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
        body.len()
    );
    s.write_all(req.as_bytes()).map_err(|e| e.to_string())?;
    // Read the header, then exactly Content-Length bytes (chromedriver
    // may keep the connection open whatever `Connection: close` says).
    let mut resp = Vec::new();
    let mut chunk = [0u8; 1 << 16];
    let (head, payload) = loop {
        let n = s.read(&mut chunk).map_err(|e| e.to_string())?;
        resp.extend_from_slice(&chunk[..n]);
        if resp.len() > 64 << 20 {
            return Err("an answer over 64 MiB".into());
        }
        if let Some(at) = resp.windows(4).position(|w| w == b"\r\n\r\n") {
            let head = String::from_utf8_lossy(&resp[..at]).to_ascii_lowercase();
            let len = head
                .lines()
                .find_map(|l| l.strip_prefix("content-length:"))
                .and_then(|v| v.trim().parse::<usize>().ok());
            let body = &resp[at + 4..];
            match len {
                Some(len) if body.len() >= len => {
                    break (head, String::from_utf8_lossy(&body[..len]).into_owned());
                }
                None if n == 0 => break (head, String::from_utf8_lossy(body).into_owned()),
                _ => {}
            }
        }
        if n == 0 {
            return Err(format!(
                "the answer ended early: {:.200}",
                String::from_utf8_lossy(&resp)
            ));
        }
    };
    let v: Value = serde_json::from_str(&payload).map_err(|e| format!("{e}: {payload:.300}"))?;
    if !head.starts_with("http/1.1 200") {
        return Err(format!("{method} {path}: {head:.40} {v}"));
    }
    Ok(v["value"].clone())
}

fn start_driver() -> Driver {
    // A free loopback port: bind port 0, read it, close it.
    let port = TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .port();
    let child = Command::new(CHROMEDRIVER)
        .arg(format!("--port={port}"))
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start chromedriver");
    let d = Driver { child, port };
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        let last = call(port, "GET", "/status", None);
        if let Ok(v) = &last
            && v["ready"] == json!(true)
        {
            return d;
        }
        assert!(
            Instant::now() < deadline,
            "chromedriver did not come up on port {port}: {last:?}"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// Waits for every player's metadata and every picture, then reports them
/// and the navigation timing.
const CHECK_JS: &str = r#"
const done = arguments[arguments.length - 1];
const t0 = Date.now();
function check() {
  const audios = Array.from(document.querySelectorAll('audio'));
  const imgs = Array.from(document.images);
  const waiting = audios.some(a => a.readyState < 1 && !a.error) || imgs.some(i => !i.complete);
  if (waiting && Date.now() - t0 < 20000) { setTimeout(check, 50); return; }
  const nav = performance.getEntriesByType('navigation')[0];
  done({
    audio: audios.map(a => ({id: a.id, src: a.getAttribute('src'), ready: a.readyState,
      duration: a.duration, error: a.error ? a.error.code : null,
      data_duration: parseFloat(a.dataset.duration)})),
    img: imgs.map(i => ({src: i.getAttribute('src'), complete: i.complete,
      w: i.naturalWidth, h: i.naturalHeight})),
    load_ms: nav ? nav.loadEventEnd - nav.startTime : null,
    waited_ms: Date.now() - t0,
  });
}
check();
"#;

fn wav_seconds(p: &Path) -> f64 {
    let r = hound::WavReader::open(p).expect("a WAV beside the page");
    r.duration() as f64 / r.spec().sample_rate as f64
}

fn artefact_dir() -> PathBuf {
    Path::new(env!("CARGO_TARGET_TMPDIR")).join("report-browser")
}

#[test]
fn the_report_opens_in_a_real_browser_with_every_player_and_picture() {
    let tmp = tempfile::tempdir().unwrap();
    let t = tmp.path().join("t.wav");
    let speech = sample("speech-16k-mono-s16.wav");
    tx_to_file(&t, &["--input", &s(&speech)]);
    let dir = tmp.path().join("report");
    let from = format!("file:{}", s(&t));
    let o = report(&dir, &["--from", &from, "--reference", &s(&speech)]);
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(said.contains("index.html"), "{said}");

    // Readable without a browser: the metrics, and the traces as CSV.
    let m: Value =
        serde_json::from_slice(&std::fs::read(dir.join("metrics.json")).unwrap()).unwrap();
    assert_eq!(m["receiver"]["status"], "ok", "{m}");
    assert!(num(&m["receiver"], "snr_db") > 50.0, "{m}");
    // The report's trace is the receiver's own: the same largest error.
    assert_eq!(
        m["trace_residual_e2_max"], m["receiver"]["residual_e2_max"],
        "{m}"
    );
    let eaves = m["eavesdroppers"].as_array().unwrap();
    assert!(eaves.len() >= 5, "{m}");
    assert!(eaves.iter().all(|r| r["needs_key"] == json!(false)));
    for f in [
        "metrics.csv",
        "spectrum.csv",
        "sync-error.csv",
        "spectrum.png",
        "waveform.png",
    ] {
        assert!(dir.join(f).is_file(), "{f} missing");
    }
    let html = std::fs::read_to_string(dir.join("index.html")).unwrap();
    let json = std::fs::read_to_string(dir.join("metrics.json")).unwrap();
    assert!(!html.contains(&key_c()) && !json.contains(&key_c()));
    for remote in ["http://", "https://"] {
        assert!(!html.contains(remote), "{remote} in the page");
    }
    let size: u64 = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().metadata().unwrap().len())
        .sum();
    println!("report folder: {:.2} MB", size as f64 / 1e6);

    if !Path::new(CHROMEDRIVER).exists() || !Path::new(CHROMIUM).exists() {
        if std::env::var_os("CHAOMASK_REQUIRE_BROWSER").is_some() {
            panic!("CHAOMASK_REQUIRE_BROWSER is set but {CHROMEDRIVER} or {CHROMIUM} is missing");
        }
        eprintln!(
            "\n*** SKIPPED the browser half of this test: {CHROMEDRIVER} or {CHROMIUM} is missing \
             (apt-get install chromium chromium-driver; CI sets CHAOMASK_REQUIRE_BROWSER=1) ***\n"
        );
        return;
    }
    let d = start_driver();
    let profile = tempfile::tempdir().unwrap();
    let caps = json!({"capabilities": {"alwaysMatch": {
        "browserName": "chrome",
        "goog:chromeOptions": {
            "binary": CHROMIUM,
            "args": ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                "--no-first-run", "--disable-background-networking",
                "--disable-component-update", "--disable-sync",
                "--window-size=1100,1600",
                format!("--user-data-dir={}", s(profile.path()))],
        },
        "goog:loggingPrefs": {"browser": "ALL"},
    }}});
    let session = call(d.port, "POST", "/session", Some(caps)).expect("a browser session");
    let id = session["sessionId"].as_str().unwrap().to_string();
    let at = |p: &str| format!("/session/{id}{p}");
    let run_checks = || -> Result<(), String> {
        call(
            d.port,
            "POST",
            &at("/timeouts"),
            Some(json!({"script": 30000, "pageLoad": 30000})),
        )?;
        let url = format!(
            "file://{}",
            s(&dir.join("index.html").canonicalize().unwrap())
        );
        call(d.port, "POST", &at("/url"), Some(json!({ "url": url })))?;
        let r = call(
            d.port,
            "POST",
            &at("/execute/async"),
            Some(json!({"script": CHECK_JS, "args": []})),
        )?;
        let audio = r["audio"].as_array().unwrap();
        let ids: Vec<&str> = audio.iter().map(|a| a["id"].as_str().unwrap()).collect();
        for want in [
            "audio-original",
            "audio-masked",
            "audio-sync",
            "audio-recovered",
        ] {
            assert!(ids.contains(&want), "{want} not among {ids:?}");
        }
        assert!(audio.len() >= 4 + 5, "{ids:?}");
        for a in audio {
            let src = a["src"].as_str().unwrap();
            let want = wav_seconds(&dir.join(src));
            let got = a["duration"].as_f64().unwrap_or(f64::NAN);
            assert!(a["ready"].as_u64().unwrap() >= 1, "{src} did not load: {a}");
            // Within two samples of the slowest rate on the page (8 kHz).
            assert!(
                (got - want).abs() < 2.0 / 8000.0,
                "{src}: browser {got} s, WAV {want} s"
            );
            assert!(
                (a["data_duration"].as_f64().unwrap() - want).abs() < 1e-9,
                "{a}"
            );
        }
        let imgs = r["img"].as_array().unwrap();
        assert!(imgs.len() >= audio.len() + 3, "{imgs:?}");
        for i in imgs {
            assert!(
                i["complete"] == json!(true)
                    && i["w"].as_u64().unwrap() > 0
                    && i["h"].as_u64().unwrap() > 0,
                "picture did not decode: {i}"
            );
        }
        let log = call(
            d.port,
            "POST",
            &at("/se/log"),
            Some(json!({"type": "browser"})),
        )?;
        let severe: Vec<&Value> = log
            .as_array()
            .unwrap()
            .iter()
            .filter(|e| e["level"] == "SEVERE")
            .collect();
        assert!(severe.is_empty(), "console errors: {severe:?}");
        let shot = call(d.port, "GET", &at("/screenshot"), None)?;
        let png = base64::engine::general_purpose::STANDARD
            .decode(shot.as_str().unwrap())
            .map_err(|e| e.to_string())?;
        assert!(png.starts_with(b"\x89PNG"), "the screenshot is not a PNG");
        let keep = artefact_dir();
        std::fs::create_dir_all(&keep).unwrap();
        std::fs::write(keep.join("screenshot.png"), &png).unwrap();
        println!(
            "page load {} ms (navigation timing), all players ready after {} ms; {} players, {} pictures; {:.2} MB; screenshot {}",
            r["load_ms"],
            r["waited_ms"],
            audio.len(),
            imgs.len(),
            size as f64 / 1e6,
            s(&keep.join("screenshot.png"))
        );
        Ok(())
    };
    // End the browser session (and with it Chromium) also when a check fails.
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(run_checks));
    let _ = call(d.port, "DELETE", &format!("/session/{id}"), None);
    match result {
        Ok(r) => r.unwrap(),
        Err(p) => std::panic::resume_unwind(p),
    }
}

#[test]
fn a_text_report_shows_the_text_and_the_key_only_when_asked() {
    let tmp = tempfile::tempdir().unwrap();
    let t = tmp.path().join("t.wav");
    let text = tmp.path().join("m.txt");
    std::fs::write(&text, "a <b> & c: masked, not secret\n".repeat(4)).unwrap();
    // The analog text mode (a payload transmission's report is not built).
    tx_to_file(&t, &["--text-file", &s(&text), "--symbol-len", "64"]);
    let from = format!("file:{}", s(&t));
    let dir = tmp.path().join("r");
    report(&dir, &["--from", &from, "--reference", &s(&text)]);
    let html = std::fs::read_to_string(dir.join("index.html")).unwrap();
    assert!(html.contains("id=\"recovered-text\""));
    assert!(html.contains("a &lt;b&gt; &amp; c: masked, not secret"));
    assert!(!html.contains("audio-original") && !html.contains("audio-recovered"));
    assert!(html.contains("audio-masked") && html.contains("audio-sync"));
    assert!(!html.contains(&key_c()));
    let m: Value =
        serde_json::from_slice(&std::fs::read(dir.join("metrics.json")).unwrap()).unwrap();
    assert_eq!(m["receiver"]["bit_errors"], json!(0), "{m}");
    assert_eq!(m["receiver"]["status"], "ok", "{m}");

    // Asked for, the key's values are there (and the folder is reused).
    report(
        &dir,
        &["--from", &from, "--reference", &s(&text), "--show-key"],
    );
    let html = std::fs::read_to_string(dir.join("index.html")).unwrap();
    assert!(html.contains("id=\"key-values\"") && html.contains(&key_c()));
}

#[test]
fn a_report_refuses_a_folder_of_someone_elses_files_and_a_network_source() {
    let tmp = tempfile::tempdir().unwrap();
    let theirs = tmp.path().join("theirs");
    std::fs::create_dir(&theirs).unwrap();
    std::fs::write(theirs.join("notes.txt"), "mine").unwrap();
    let t = tmp.path().join("t.wav");
    tx_to_file(&t, &["--text-file", &s(&sample("message.txt"))]);
    let o = run(&[
        "report",
        "--from",
        &format!("file:{}", s(&t)),
        "--out",
        &s(&theirs),
    ]);
    assert_eq!(o.status.code(), Some(1));
    let e = stderr(&o);
    assert!(
        e.contains("refusing to write into") && e.lines().count() == 1,
        "{e}"
    );
    assert_eq!(std::fs::read_dir(&theirs).unwrap().count(), 1);
    let o = run(&[
        "report",
        "--from",
        "tcp://127.0.0.1:9",
        "--out",
        &s(&tmp.path().join("x")),
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("transmission file"), "{}", stderr(&o));
}

#[test]
fn demo_report_writes_the_page_for_its_transmission_file() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("demo");
    let o = run(&["demo", "--report", "--out", &s(&out)]);
    assert!(o.status.success(), "demo failed: {}", stderr(&o));
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(said.contains("report/index.html"), "{said}");
    let m: Value =
        serde_json::from_slice(&std::fs::read(out.join("report/metrics.json")).unwrap()).unwrap();
    let from = m["transmission"].as_str().unwrap();
    assert!(from.ends_with("transmission.wav"), "{from}");
    assert_eq!(m["receiver"]["status"], "ok", "{m}");
    // The demo's 16-bit transmission-file run.
    let wire = m["receiver"]["wire"].as_str().unwrap();
    assert_eq!(wire, "pcm16", "{wire}");
    assert!(out.join("report/recovered.wav").is_file());
}
