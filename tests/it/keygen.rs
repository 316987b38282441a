//! `chaomask keygen`: a receiver identity (mode 0600, never replaced)
//! and its public recipient, usable by the reference `age` command.

use std::io::Write;
use std::os::unix::fs::PermissionsExt;
use std::process::{Command, Stdio};

use crate::common::*;

#[test]
fn keygen_writes_a_private_identity_and_prints_its_recipient() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("keys");
    let o = run(&["keygen", "--out", &s(&out)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let printed = String::from_utf8(o.stdout).unwrap();
    let recipient = printed.trim();
    assert!(recipient.starts_with("age1"), "{printed}");
    let id = out.join("identity.txt");
    let mode = std::fs::metadata(&id).unwrap().permissions().mode() & 0o777;
    assert_eq!(mode, 0o600, "identity mode {mode:o}");
    let text = std::fs::read_to_string(&id).unwrap();
    assert!(text.contains("AGE-SECRET-KEY-1"), "no secret line");
    assert!(
        text.contains(recipient),
        "the identity file names its recipient"
    );
    let public = std::fs::read_to_string(out.join("recipient.txt")).unwrap();
    assert_eq!(public.trim(), recipient);

    // A second keygen into the same folder is refused and changes nothing.
    let again = run(&["keygen", "--out", &s(&out), "--json"]);
    assert_eq!(again.status.code(), Some(1));
    assert!(
        stderr(&again).contains("already exists"),
        "{}",
        stderr(&again)
    );
    assert!(again.stdout.is_empty());
    assert_eq!(std::fs::read_to_string(&id).unwrap(), text);

    // --json: one document naming both.
    let other = dir.path().join("other");
    let j = run(&["keygen", "--out", &s(&other), "--json"]);
    assert!(j.status.success(), "{}", stderr(&j));
    let v: serde_json::Value = serde_json::from_slice(&j.stdout).expect("keygen JSON");
    assert!(v["recipient"].as_str().unwrap().starts_with("age1"), "{v}");
    assert_ne!(
        v["recipient"].as_str().unwrap(),
        recipient,
        "two keygens, one key"
    );
}

/// The reference `age` seals to the printed recipient and opens with the
/// identity file as written (CI installs `age` and sets
/// CHAOMASK_REQUIRE_AGE=1, so there a missing binary fails).
#[test]
fn the_reference_age_command_uses_the_generated_key() {
    let found = Command::new("age")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    if !found {
        if std::env::var("CHAOMASK_REQUIRE_AGE").as_deref() == Ok("1") {
            panic!("CHAOMASK_REQUIRE_AGE=1 but `age` is not on PATH (apt-get install age)");
        }
        let _ = writeln!(
            std::io::stderr(),
            "\n*** SKIPPED: `age` is not on PATH: keygen's interoperability test did not run ***\n"
        );
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("keys");
    let o = run(&["keygen", "--out", &s(&out), "--quiet"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let recipient = String::from_utf8(o.stdout).unwrap().trim().to_string();
    let plain = b"a message for the holder of the identity\n";
    let mut seal = Command::new("age")
        .args(["-r", &recipient])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    seal.stdin.take().unwrap().write_all(plain).unwrap();
    let sealed = seal.wait_with_output().unwrap();
    assert!(sealed.status.success());
    let ct = dir.path().join("m.age");
    std::fs::write(&ct, &sealed.stdout).unwrap();
    let opened = Command::new("age")
        .args(["-d", "-i", &s(&out.join("identity.txt")), &s(&ct)])
        .output()
        .unwrap();
    assert!(
        opened.status.success(),
        "{}",
        String::from_utf8_lossy(&opened.stderr)
    );
    assert_eq!(opened.stdout, plain);
}
