//! Sealing and opening through the public API: round trips, wrong keys,
//! altered and truncated files, and that a failed open leaves no file.

use crate::common;
use std::path::Path;

use chaomask_seal::{
    Key, SealError, SecretString, keygen, open, open_passphrase, open_to_file, open_with,
    seal_passphrase, seal_passphrase_with_work_factor, seal_to,
};

const SEED: u64 = 13;

fn sealed(len: usize) -> (chaomask_seal::Identity, Vec<u8>, Vec<u8>) {
    let plain = common::plaintext(len, SEED + len as u64);
    let (id, r) = keygen();
    let mut ct = Vec::new();
    assert_eq!(seal_to(&r, &plain[..], &mut ct).unwrap(), len as u64);
    (id, plain, ct)
}

/// The end of the age header: just past the `--- MAC` line.
fn header_len(ct: &[u8]) -> usize {
    let at = ct.windows(4).position(|w| w == b"\n---").unwrap() + 1;
    at + ct[at..].iter().position(|&b| b == b'\n').unwrap() + 1
}

fn only_file(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect()
}

#[test]
fn round_trips_across_chunk_boundaries() {
    println!("plaintext seed {SEED} + length");
    for len in [0, 1, 65_535, 65_536, 65_537, 3 * 65_536, 200_001] {
        let (id, plain, ct) = sealed(len);
        // age: header, 16-byte nonce, 16-byte tag per 64 KiB chunk.
        let chunks = len.div_ceil(65_536).max(1);
        assert_eq!(
            ct.len(),
            header_len(&ct) + 16 + len + 16 * chunks,
            "len {len}"
        );
        let mut out = Vec::new();
        assert_eq!(open_with(&id, &ct[..], &mut out).unwrap(), len as u64);
        assert_eq!(out, plain, "len {len}");
    }
}

#[test]
fn a_wrong_identity_is_told_and_gets_nothing() {
    let (_, _, ct) = sealed(1000);
    let (other, _) = keygen();
    let mut out = Vec::new();
    let e = open_with(&other, &ct[..], &mut out).unwrap_err();
    assert!(matches!(e, SealError::WrongIdentity), "{e}");
    assert!(out.is_empty());
    let dir = tempfile::tempdir().unwrap();
    let dest = dir.path().join("out.bin");
    let e = open_to_file(Key::Identity(&other), &ct[..], &dest, false).unwrap_err();
    assert!(matches!(e, SealError::WrongIdentity), "{e}");
    assert!(only_file(dir.path()).is_empty());
}

#[test]
fn every_flipped_byte_fails_and_leaves_no_file() {
    let (id, _, ct) = sealed(150_000);
    let header = header_len(&ct);
    let dir = tempfile::tempdir().unwrap();
    let dest = dir.path().join("out.bin");
    let mut positions: Vec<usize> = (0..ct.len()).step_by(499).collect();
    positions.extend([header - 2, header, header + 15, header + 16, ct.len() - 1]);
    for &at in &positions {
        let mut bad = ct.clone();
        bad[at] ^= 0x04;
        let e = open_to_file(Key::Identity(&id), &bad[..], &dest, false).unwrap_err();
        if at >= header {
            // Nonce and payload: the chunk tags catch it.
            assert!(
                matches!(e, SealError::AuthenticationFailed { .. }),
                "byte {at}: {e}"
            );
        } else {
            assert!(
                matches!(
                    e,
                    SealError::AuthenticationFailed { .. }
                        | SealError::WrongIdentity
                        | SealError::NotAgeFile { .. }
                ),
                "byte {at} (header): {e}"
            );
        }
        assert!(
            only_file(dir.path()).is_empty(),
            "byte {at}: a file was left"
        );
    }
}

#[test]
fn a_changed_payload_byte_is_an_authentication_failure_after_earlier_chunks() {
    // The streaming opener has written the first chunk when it meets the
    // altered second one: exactly why a consumer must not publish early.
    let (id, plain, ct) = sealed(3 * 65_536);
    let mut bad = ct.clone();
    let second_chunk = header_len(&ct) + 16 + 65_536 + 16 + 100;
    bad[second_chunk] ^= 1;
    let mut out = Vec::new();
    let e = open_with(&id, &bad[..], &mut out).unwrap_err();
    assert!(matches!(e, SealError::AuthenticationFailed { .. }), "{e}");
    assert_eq!(out, plain[..65_536]);
    let dir = tempfile::tempdir().unwrap();
    let dest = dir.path().join("out.bin");
    assert!(open_to_file(Key::Identity(&id), &bad[..], &dest, false).is_err());
    assert!(only_file(dir.path()).is_empty());
}

#[test]
fn every_truncation_fails_and_leaves_no_file() {
    let (id, _, ct) = sealed(2 * 65_536 + 10);
    let header = header_len(&ct);
    let dir = tempfile::tempdir().unwrap();
    let dest = dir.path().join("out.bin");
    let chunk_end = header + 16 + 65_536 + 16;
    for cut in [
        0,
        10,
        header - 1,
        header,
        header + 16,
        chunk_end,
        chunk_end + 1,
        ct.len() - 1,
    ] {
        let e = open_to_file(Key::Identity(&id), &ct[..cut], &dest, false).unwrap_err();
        if cut == 0 {
            assert!(matches!(e, SealError::NotAgeFile { .. }), "cut {cut}: {e}");
        } else {
            assert!(
                matches!(e, SealError::AuthenticationFailed { .. }),
                "cut {cut}: {e}"
            );
        }
        assert!(
            only_file(dir.path()).is_empty(),
            "cut {cut}: a file was left"
        );
    }
}

#[test]
fn open_to_file_publishes_whole_and_respects_force() {
    let (id, plain, ct) = sealed(100_000);
    let dir = tempfile::tempdir().unwrap();
    let dest = dir.path().join("out.bin");
    assert_eq!(
        open_to_file(Key::Identity(&id), &ct[..], &dest, false).unwrap(),
        100_000
    );
    assert_eq!(std::fs::read(&dest).unwrap(), plain);
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::metadata(&dest).unwrap().permissions().mode();
        assert_eq!(mode & 0o777, 0o600);
    }
    let e = open_to_file(Key::Identity(&id), &ct[..], &dest, false).unwrap_err();
    assert!(matches!(e, SealError::FileExists { .. }), "{e}");
    std::fs::write(&dest, b"old").unwrap();
    open_to_file(Key::Identity(&id), &ct[..], &dest, true).unwrap();
    assert_eq!(std::fs::read(&dest).unwrap(), plain);
    // A failed forced open leaves the old file as it was.
    let mut bad = ct.clone();
    *bad.last_mut().unwrap() ^= 1;
    std::fs::write(&dest, b"old").unwrap();
    assert!(open_to_file(Key::Identity(&id), &bad[..], &dest, true).is_err());
    assert_eq!(std::fs::read(&dest).unwrap(), b"old");
    assert_eq!(only_file(dir.path()), vec!["out.bin".to_string()]);
}

#[test]
fn not_an_age_file() {
    let (id, _) = keygen();
    for junk in [
        &b"hello world, this is not age"[..],
        b"\x00\x01",
        b"age-encryption.org/v9\n",
    ] {
        let e = open_with(&id, junk, Vec::new()).unwrap_err();
        assert!(
            matches!(
                e,
                SealError::NotAgeFile { .. } | SealError::AuthenticationFailed { .. }
            ),
            "{junk:?}: {e}"
        );
    }
    let e = open_with(&id, &b"PK\x03\x04 a zip file"[..], Vec::new()).unwrap_err();
    assert!(matches!(e, SealError::NotAgeFile { .. }), "{e}");
}

#[test]
fn passphrase_round_trip_and_wrong_passphrase() {
    let plain = common::plaintext(70_000, SEED);
    let pass = SecretString::from("correct horse battery staple".to_owned());
    let mut ct = Vec::new();
    seal_passphrase_with_work_factor(&pass, 10, &plain[..], &mut ct).unwrap();
    let mut out = Vec::new();
    open_passphrase(&pass, &ct[..], &mut out).unwrap();
    assert_eq!(out, plain);
    let wrong = SecretString::from("incorrect horse".to_owned());
    let mut out = Vec::new();
    let e = open_passphrase(&wrong, &ct[..], &mut out).unwrap_err();
    assert!(matches!(e, SealError::WrongPassphrase), "{e}");
    assert!(out.is_empty());
    // The other kind of key is named, not tried.
    let (id, r) = keygen();
    let e = open_with(&id, &ct[..], Vec::new()).unwrap_err();
    assert!(matches!(e, SealError::NeedsPassphrase), "{e}");
    let mut ct2 = Vec::new();
    seal_to(&r, &plain[..], &mut ct2).unwrap();
    let e = open(Key::Passphrase(&pass), &ct2[..], Vec::new()).unwrap_err();
    assert!(matches!(e, SealError::NeedsIdentity), "{e}");
    assert!(seal_passphrase_with_work_factor(&pass, 0, &plain[..], Vec::new()).is_err());
}

#[test]
fn the_default_passphrase_work_factor_opens_here() {
    let pass = SecretString::from("a passphrase".to_owned());
    let mut ct = Vec::new();
    seal_passphrase(&pass, &b"short"[..], &mut ct).unwrap();
    let mut out = Vec::new();
    open_passphrase(&pass, &ct[..], &mut out).unwrap();
    assert_eq!(out, b"short");
}
