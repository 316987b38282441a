//! Helpers for whole-program tests: run the real `chaomask` binary's `tx`
//! and `rx` as two processes on loopback ports chosen by the OS, with
//! bounded waits.

#![allow(dead_code)]

use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

pub fn exe() -> &'static str {
    env!("CARGO_BIN_EXE_chaomask")
}

pub fn sample(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("samples")
        .join(name)
}

pub fn s(p: &Path) -> String {
    p.display().to_string()
}

/// Run `chaomask ARGS` to completion (bounded).
pub fn run(args: &[&str]) -> Output {
    let mut cmd = Command::new(exe());
    cmd.args(args);
    output(&mut cmd, Duration::from_secs(120))
}

/// Run `cmd` with no stdin and its output captured, to completion or for
/// at most `limit`.
pub fn output(cmd: &mut Command, limit: Duration) -> Output {
    let child = cmd
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn");
    wait(child, limit)
}

pub fn wait(mut child: Child, limit: Duration) -> Output {
    let deadline = Instant::now() + limit;
    let mut so = child.stdout.take();
    let mut se = child.stderr.take();
    let t1 = std::thread::spawn(move || {
        let mut v = Vec::new();
        if let Some(s) = so.as_mut() {
            let _ = s.read_to_end(&mut v);
        }
        v
    });
    let t2 = std::thread::spawn(move || {
        let mut v = Vec::new();
        if let Some(s) = se.as_mut() {
            let _ = s.read_to_end(&mut v);
        }
        v
    });
    let status = loop {
        if let Some(st) = child.try_wait().expect("try_wait") {
            break st;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            panic!("process did not finish within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    Output {
        status,
        stdout: t1.join().unwrap(),
        stderr: t2.join().unwrap(),
    }
}

/// A receiver listening on an OS-chosen loopback port. Its stdout is
/// untouched (the report alone); its stderr has been read up to the
/// listening line, what came before is in `before`.
pub struct Listening {
    pub child: Child,
    pub addr: String,
    pub stderr: BufReader<std::process::ChildStderr>,
    pub before: String,
}

/// Read `stderr` up to the line `chaomask-rx: listening on WHERE`;
/// returns WHERE and the lines before it (`None` if stderr ended first).
pub fn read_listening<R: BufRead>(stderr: &mut R) -> (Option<String>, String) {
    let mut before = String::new();
    // Bounded: rx prints a few lines at most before it listens.
    for _ in 0..1000 {
        let mut line = String::new();
        if stderr.read_line(&mut line).expect("rx stderr") == 0 {
            break;
        }
        if let Some(addr) = line.trim().strip_prefix("chaomask-rx: listening on ") {
            return (Some(addr.to_string()), before);
        }
        before.push_str(&line);
    }
    (None, before)
}

pub fn start_rx(scheme: &str, args: &[&str]) -> Listening {
    start_rx_waiting(scheme, 30, args)
}

/// [`start_rx`] waiting at most `accept_s` seconds for a sender.
pub fn start_rx_waiting(scheme: &str, accept_s: u32, args: &[&str]) -> Listening {
    let mut child = Command::new(exe())
        .arg("rx")
        .args([
            "--from",
            &format!("{scheme}://127.0.0.1:0"),
            "--json",
            "--accept-timeout-s",
            &accept_s.to_string(),
        ])
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn rx");
    let mut stderr = BufReader::new(child.stderr.take().unwrap());
    let (addr, before) = read_listening(&mut stderr);
    let addr = addr.unwrap_or_else(|| panic!("rx did not say where it listens: {before}"));
    Listening {
        child,
        addr,
        stderr,
        before,
    }
}

impl Listening {
    /// Wait for the receiver; returns (exit code, JSON report or Null,
    /// stderr).
    pub fn finish(mut self) -> (Option<i32>, serde_json::Value, String) {
        let mut err = self.before;
        err.push_str(&String::from_utf8_lossy(self.stderr.buffer()));
        self.child.stderr = Some(self.stderr.into_inner());
        let out = wait(self.child, Duration::from_secs(120));
        // stdout is exactly one JSON document (the listening line is on
        // stderr): anything else is no report.
        let json = serde_json::from_slice(&out.stdout).unwrap_or(serde_json::Value::Null);
        err.push_str(&String::from_utf8_lossy(&out.stderr));
        (out.status.code(), json, err)
    }
}

/// tx to a listening rx; returns the rx report (asserting both succeeded).
pub fn send(scheme: &str, rx_args: &[&str], tx_args: &[&str]) -> serde_json::Value {
    send_expect(scheme, rx_args, tx_args, 0)
}

/// tx to a listening rx; returns the rx report, asserting tx succeeded and
/// rx exited with `code` (see `chaomask_rx::outcome`) with a report whose
/// status says the same.
pub fn send_expect(
    scheme: &str,
    rx_args: &[&str],
    tx_args: &[&str],
    code: i32,
) -> serde_json::Value {
    let rx = start_rx(scheme, rx_args);
    let mut a = vec!["tx", "--to", rx.addr.as_str(), "--quiet"];
    a.extend_from_slice(tx_args);
    let tx = run(&a);
    assert!(
        tx.status.success(),
        "tx failed: {}",
        String::from_utf8_lossy(&tx.stderr)
    );
    let (got, json, err) = rx.finish();
    assert_eq!(got, Some(code), "rx exit code: {err}\n{json}");
    assert_eq!(json["exit_code"], code, "{json}");
    json
}

pub fn num(v: &serde_json::Value, k: &str) -> f64 {
    v.get(k)
        .and_then(|x| x.as_f64())
        .unwrap_or_else(|| panic!("no number `{k}` in {v}"))
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// `chaomask tx --to file:PATH --quiet ARGS`, asserting it succeeds.
pub fn tx_to_file(path: &Path, args: &[&str]) {
    let to = format!("file:{}", s(path));
    let mut a = vec!["tx", "--to", &to, "--quiet"];
    a.extend_from_slice(args);
    let o = run(&a);
    assert!(o.status.success(), "tx failed: {}", stderr(&o));
}

/// `chaomask rx --from file:PATH --json ARGS`, asserting it succeeds; its
/// JSON report.
pub fn rx_from_file(path: &Path, args: &[&str]) -> serde_json::Value {
    rx_from_file_expect(path, args, 0)
}

/// [`rx_from_file`], asserting the exit code `code`.
pub fn rx_from_file_expect(path: &Path, args: &[&str], code: i32) -> serde_json::Value {
    let from = format!("file:{}", s(path));
    let mut a = vec!["rx", "--from", &from, "--json"];
    a.extend_from_slice(args);
    let o = run(&a);
    assert_eq!(o.status.code(), Some(code), "rx: {}", stderr(&o));
    serde_json::from_slice(&o.stdout).expect("rx JSON")
}

/// A key file `dir/wrong.toml`: the default preset (what tx uses) with
/// `c` scaled by `factor` (1.01 is +1 %).
pub fn write_wrong_key(dir: &Path, factor: f64) -> PathBuf {
    let key = dir.join("wrong.toml");
    let mut p = chaomask_core::Params::DEFAULT;
    p.c *= factor;
    let k = chaomask_core::Key {
        params: p,
        initial: None,
        carrier_nu: None,
    };
    std::fs::write(&key, k.to_toml_string()).unwrap();
    key
}

/// `chaomask keygen --out DIR/NAME`: (identity file, recipient).
pub fn keygen(dir: &Path, name: &str) -> (PathBuf, String) {
    let out = dir.join(name);
    let o = run(&["keygen", "--out", &s(&out), "--quiet"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r = String::from_utf8(o.stdout).unwrap().trim().to_string();
    assert!(r.starts_with("age1"), "{r}");
    (out.join("identity.txt"), r)
}
