//! Interoperability with the reference `age` command (Debian package
//! `age`): it opens what we seal, and we open what it seals, byte for
//! byte. Without the binary the tests skip loudly, unless
//! `CHAOMASK_REQUIRE_AGE=1` (CI sets it), when a missing binary fails.

use crate::common;
use std::io::Write;
use std::path::PathBuf;
use std::process::Command;

use chaomask_seal::{Key, keygen, open_to_file, read_identity_file, seal_to, write_identity_file};

const SEED: u64 = 4242;

/// `name` on PATH, or `None` after saying loudly that the test skips.
fn tool(name: &str) -> Option<PathBuf> {
    let found = std::env::var_os("PATH").and_then(|paths| {
        std::env::split_paths(&paths)
            .map(|d| d.join(name))
            .find(|p| p.is_file())
    });
    if found.is_none() {
        if std::env::var("CHAOMASK_REQUIRE_AGE").as_deref() == Ok("1") {
            panic!("CHAOMASK_REQUIRE_AGE=1 but `{name}` is not on PATH (apt-get install age)");
        }
        // Straight to stderr: the test harness would hide an eprintln!
        // of a passing test.
        let _ = writeln!(
            std::io::stderr(),
            "\n*** SKIPPED: `{name}` is not on PATH: the age interoperability test did not run (apt-get install age; CI sets CHAOMASK_REQUIRE_AGE=1) ***\n"
        );
    }
    found
}

/// Runs `cmd`, which must succeed; its stdout.
fn run(cmd: &mut Command) -> Vec<u8> {
    let out = cmd.output().expect("the age command runs");
    assert!(
        out.status.success(),
        "{cmd:?} failed ({}): {}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    out.stdout
}

#[test]
fn the_age_command_opens_what_we_seal() {
    let Some(age) = tool("age") else { return };
    println!("plaintext seed {SEED}");
    let dir = tempfile::tempdir().unwrap();
    let (id, r) = keygen();
    let id_path = dir.path().join("identity.txt");
    write_identity_file(&id_path, &id).unwrap();
    for len in [0usize, 5, 65_536, 300_000] {
        let plain = common::plaintext(len, SEED + len as u64);
        let ct_path = dir.path().join(format!("sealed-{len}.age"));
        let ct = std::fs::File::create(&ct_path).unwrap();
        seal_to(&r, &plain[..], ct).unwrap();
        // Its plaintext on stdout (with `-o`, age 1.1 creates no file at
        // all for an empty plaintext).
        let opened = run(Command::new(&age)
            .arg("-d")
            .arg("-i")
            .arg(&id_path)
            .arg(&ct_path));
        assert_eq!(opened, plain, "len {len}");
    }
}

#[test]
fn we_open_what_the_age_command_seals() {
    let Some(age) = tool("age") else { return };
    println!("plaintext seed {SEED}");
    let dir = tempfile::tempdir().unwrap();
    let (id, r) = keygen();
    let plain = common::plaintext(200_000, SEED);
    let input = dir.path().join("plain.bin");
    std::fs::write(&input, &plain).unwrap();
    let ct_path = dir.path().join("sealed.age");
    run(Command::new(&age)
        .arg("-r")
        .arg(r.to_string())
        .arg("-o")
        .arg(&ct_path)
        .arg(&input));
    let out = dir.path().join("opened.bin");
    let ct = std::fs::File::open(&ct_path).unwrap();
    open_to_file(Key::Identity(&id), ct, &out, false).unwrap();
    assert_eq!(std::fs::read(&out).unwrap(), plain);
}

#[test]
fn we_read_identities_that_age_keygen_writes() {
    let (Some(age), Some(keygen_bin)) = (tool("age"), tool("age-keygen")) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let key = dir.path().join("key.txt");
    run(Command::new(&keygen_bin).arg("-o").arg(&key));
    let id = read_identity_file(&key).unwrap();
    // Its public key line names our recipient for it.
    let text = std::fs::read_to_string(&key).unwrap();
    assert!(
        text.contains(&format!("public key: {}", id.recipient())),
        "{text}"
    );
    let ct_path = dir.path().join("sealed.age");
    let input = dir.path().join("plain.txt");
    std::fs::write(&input, b"from age-keygen's key").unwrap();
    run(Command::new(&age)
        .arg("-e")
        .arg("-i")
        .arg(&key)
        .arg("-o")
        .arg(&ct_path)
        .arg(&input));
    let out = dir.path().join("opened.txt");
    open_to_file(
        Key::Identity(&id),
        std::fs::File::open(&ct_path).unwrap(),
        &out,
        false,
    )
    .unwrap();
    assert_eq!(std::fs::read(&out).unwrap(), b"from age-keygen's key");
}
