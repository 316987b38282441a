//! The attack on a digital payload (issue 13): every estimate goes
//! through the payload decoder the header describes, so each row says
//! whether the attack reads the symbols whole. What the best key-free row
//! recovered is written out (public bytes: the age file itself when
//! sealed) and, sealed, examined for what it gives the eavesdropper: its
//! byte entropy, its correlation with the plaintext, what its age header
//! shows, and that opening it without the identity fails.

use std::fs::File;
use std::io::Read;
use std::path::Path;

use anyhow::{Context, Result, bail};
use chaomask_channel::{PayloadContent, PayloadDigest, PayloadInfo};
use chaomask_core::payload::{PayloadDecoder, PayloadEncoder, PayloadParams};
use chaomask_seal::SealError;

/// The payload part of one row. JSON keys are stable.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct PayloadRow {
    /// Every codeword decoded: the bytes are the payload sent.
    pub decoded: bool,
    /// Why not, when not (the decoder's error).
    pub why: Option<String>,
    /// Bytes recovered: the superblocks before the first codeword beyond
    /// repair (all of them when decoded).
    pub bytes_recovered: u64,
    /// Symbols in the superblocks that decoded.
    pub symbols_decoded: u64,
    /// Wrong PAM decisions the code repaired, of `symbols_decoded`
    /// (the decoder's count: exact over what decoded, `None` when
    /// nothing did).
    pub uncoded_symbol_error_rate: Option<f64>,
    /// Bytes the code repaired.
    pub bytes_corrected: u64,
    /// Estimate samples that are not finite (a receiver that diverged);
    /// they decide as the lowest level.
    pub non_finite_samples: u64,
    /// Every recovered byte has one value: what a stuck receiver gives,
    /// since a constant level stream decodes as a valid codeword (the
    /// RS code checks nothing more), so such bytes are not the payload.
    pub constant_bytes: bool,
    /// Wrong PAM decisions against the symbols sent, over the whole
    /// message, when the legitimate receiver decoded whole (its bytes
    /// re-encoded are the symbols sent; for scale, no attack uses them).
    pub symbol_errors_vs_sent: Option<u64>,
    pub symbol_error_rate_vs_sent: Option<f64>,
    /// Unsealed content with --reference: bytes that differ from the
    /// reference's (missing and extra bytes count as wrong), over the
    /// longer of the two.
    pub byte_errors: Option<u64>,
    pub identical_to_reference: Option<bool>,
}

/// A decoded estimate.
pub(super) struct Decoded {
    pub(super) bytes: Vec<u8>,
    pub(super) row: PayloadRow,
    /// The PAM labels decided from the estimate (for the symbol errors
    /// against the sent symbols).
    pub(super) labels: Vec<u16>,
}

/// Decodes `est` (message samples in level units: already divided by the
/// header's gain) as the payload `info` describes.
pub(super) fn decode(info: &PayloadInfo, est: &[f64]) -> Result<Decoded> {
    let params = params(info)?;
    let pam = params.pam();
    let mut dec = PayloadDecoder::new(params, info.coded_len());
    let take = (est.len() as u64).min(dec.expected_symbols()) as usize;
    let est = &est[..take];
    let mut bytes = Vec::new();
    let mut why = None;
    if let Err(e) = dec.push(est, &mut bytes) {
        why = Some(e.to_string());
    }
    let stats = dec.stats();
    if why.is_none()
        && let Err(e) = dec.finish()
    {
        why = Some(e.to_string());
    }
    // What decoded is whole superblocks from the start (or everything).
    let symbols_decoded = params.symbol_count(bytes.len() as u64);
    // The payload's bytes, then the SHA-256 that closes them.
    if bytes.len() as u64 > info.len {
        let trailer = bytes.split_off(info.len as usize);
        if why.is_none() && trailer[..] != PayloadDigest::of(&bytes)[..] {
            why = Some(
                "every codeword decoded, but the bytes' SHA-256 is not the one sent (not what was sent)"
                    .into(),
            );
        }
    }
    let recovered = bytes.len() as u64;
    let labels = est.iter().map(|&x| pam.decide(x) as u16).collect();
    Ok(Decoded {
        row: PayloadRow {
            decoded: why.is_none(),
            why,
            bytes_recovered: recovered,
            symbols_decoded,
            uncoded_symbol_error_rate: (symbols_decoded > 0)
                .then(|| stats.symbols_corrected as f64 / symbols_decoded as f64),
            bytes_corrected: stats.bytes_corrected,
            non_finite_samples: est.iter().filter(|v| !v.is_finite()).count() as u64,
            constant_bytes: bytes.len() > 1 && bytes.iter().all(|&b| b == bytes[0]),
            ..PayloadRow::default()
        },
        bytes,
        labels,
    })
}

fn params(info: &PayloadInfo) -> Result<PayloadParams> {
    Ok(PayloadParams::new(info.bits_per_symbol, info.depth)?)
}

/// The labels of the symbols `bytes` are sent as.
pub(super) fn sent_labels(info: &PayloadInfo, bytes: &[u8]) -> Result<Vec<u16>> {
    let params = params(info)?;
    let pam = params.pam();
    let mut enc = PayloadEncoder::new(params);
    let mut levels = Vec::new();
    enc.push(bytes, &mut levels);
    enc.push(&PayloadDigest::of(bytes), &mut levels);
    enc.finish(&mut levels);
    Ok(levels.iter().map(|&x| pam.decide(x) as u16).collect())
}

/// Decisions in `got` that differ from `sent` (missing ones count).
pub(super) fn symbol_errors(sent: &[u16], got: &[u16]) -> u64 {
    let n = sent.len().min(got.len());
    let wrong = sent[..n]
        .iter()
        .zip(&got[..n])
        .filter(|(a, b)| a != b)
        .count();
    (wrong + sent.len().max(got.len()) - n) as u64
}

/// Bytes that differ between `a` and `b`, counting the longer one's tail.
pub(super) fn byte_errors(a: &[u8], b: &[u8]) -> u64 {
    let n = a.len().min(b.len());
    let wrong = a[..n].iter().zip(&b[..n]).filter(|(x, y)| x != y).count();
    (wrong + a.len().max(b.len()) - n) as u64
}

/// The reference for a payload: the original file's bytes, read bounded.
/// The payload carries `info.len` bytes, and a sealed file's plaintext is
/// shorter than its age file, so a longer reference is not what was sent.
pub(super) fn read_reference(path: &Path, info: &PayloadInfo) -> Result<Vec<u8>> {
    let f = File::open(path).with_context(|| format!("reading reference {}", path.display()))?;
    let mut bytes = Vec::new();
    f.take(info.len.saturating_add(1))
        .read_to_end(&mut bytes)
        .with_context(|| format!("reading reference {}", path.display()))?;
    if bytes.len() as u64 > info.len {
        bail!(
            "reference {} is longer than the {} bytes the payload carries: it is not the file sent",
            path.display(),
            info.len
        );
    }
    Ok(bytes)
}

/// The file name the recovered bytes are written under.
pub(super) fn recovered_name(content: PayloadContent) -> &'static str {
    match content {
        PayloadContent::Age => "recovered.age",
        PayloadContent::Text => "recovered.txt",
        PayloadContent::File => "recovered.bin",
    }
}

/// The payload part of the report. JSON keys are stable.
#[derive(Debug, Clone, serde::Serialize)]
pub struct PayloadReport {
    /// `sealed`, `payload-file` or `payload-text` (as the header says).
    pub content: String,
    pub bits_per_symbol: u8,
    pub depth: u16,
    /// Bytes the payload carries (the age file's when sealed).
    pub bytes: u64,
    /// The row whose recovered bytes were written: the key-free row that
    /// decoded whole, else the one that recovered the most (`None` when
    /// no key-free row recovered a byte).
    pub best_row: Option<String>,
    pub best_row_decoded: bool,
    /// Where its bytes were written.
    pub recovered: Option<String>,
    pub recovered_bytes: u64,
    /// Unsealed content: the best row against the reference.
    pub byte_errors: Option<u64>,
    pub identical_to_reference: Option<bool>,
    /// Sealed content: what the recovered age file gives.
    pub sealed: Option<SealedReport>,
}

/// What the eavesdropper learns from a recovered age file.
#[derive(Debug, Clone, serde::Serialize)]
pub struct SealedReport {
    /// Shannon entropy of the recovered bytes' histogram, bits per byte.
    pub ciphertext_entropy_bits_per_byte: f64,
    /// The expected shortfall of that estimate below 8 for uniformly
    /// random bytes of this length (Miller–Madow: 255 / (2 n ln 2)).
    pub uniform_entropy_bias_bits: f64,
    /// The reference plaintext's entropy (with --reference).
    pub plaintext_entropy_bits_per_byte: Option<f64>,
    /// Pearson correlation of ciphertext and plaintext bytes, aligned
    /// from the start, over `correlation_bytes` (with --reference).
    pub correlation_with_plaintext: Option<f64>,
    pub correlation_bytes: Option<u64>,
    /// 1/√n: the standard deviation of that correlation between
    /// independent byte streams of this length.
    pub correlation_sigma: Option<f64>,
    /// The age header's recipient stanzas.
    pub stanzas: Vec<Stanza>,
    /// What the header shows, in words.
    pub header_reveals: String,
    /// The recipient of the fresh random identity tried (its secret is
    /// from the operating system's random source and never kept).
    pub random_identity_recipient: String,
    /// The error opening with it gave.
    pub open_with_random_identity: String,
    /// That error is "wrong identity" (an X25519 file) or "needs a
    /// passphrase" (an scrypt file): either way, nothing opened.
    pub open_failed: bool,
    pub wrong_identity: bool,
    pub note: String,
}

/// One recipient stanza of an age header: `-> TYPE ARGS…` and a body.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Stanza {
    pub kind: String,
    /// Bytes of each argument (base64-decoded length).
    pub arg_bytes: Vec<usize>,
    /// Bytes of the body (the wrapped file key).
    pub body_bytes: usize,
    /// scrypt: the work factor log2 N the header states.
    pub scrypt_log_n: Option<u8>,
}

/// Most header bytes parsed (age headers are a few hundred bytes).
const MAX_HEADER: usize = 64 * 1024;

/// Decoded length of unpadded base64 text.
fn b64_len(s: &str) -> usize {
    s.trim_end_matches('=').len() * 3 / 4
}

/// The recipient stanzas of the age file starting `bytes`.
pub(super) fn stanzas(bytes: &[u8]) -> Result<Vec<Stanza>> {
    let head = &bytes[..bytes.len().min(MAX_HEADER)];
    let mut lines = head.split(|&b| b == b'\n');
    let first = lines.next().unwrap_or_default();
    if first != chaomask_seal::V1_HEADER_LINE.as_bytes() {
        bail!("the recovered bytes do not start with an age v1 header line");
    }
    let mut out: Vec<Stanza> = Vec::new();
    let mut in_body = false;
    for line in lines {
        let line = std::str::from_utf8(line).context("the recovered age header is not text")?;
        if line.starts_with("---") {
            return Ok(out);
        }
        if let Some(rest) = line.strip_prefix("-> ") {
            let mut words = rest.split(' ');
            let kind = words.next().unwrap_or_default().to_string();
            let args: Vec<&str> = words.collect();
            let scrypt_log_n = if kind == "scrypt" {
                args.get(1).and_then(|n| n.parse().ok())
            } else {
                None
            };
            out.push(Stanza {
                kind,
                arg_bytes: match scrypt_log_n {
                    // The second argument is the work factor, in decimal.
                    Some(_) => args.iter().take(1).map(|a| b64_len(a)).collect(),
                    None => args.iter().map(|a| b64_len(a)).collect(),
                },
                body_bytes: 0,
                scrypt_log_n,
            });
            in_body = true;
        } else if in_body && let Some(s) = out.last_mut() {
            s.body_bytes += b64_len(line);
            // A body line shorter than 64 columns ends the body.
            in_body = line.len() == 64;
        } else {
            bail!("the recovered age header has a line outside any stanza");
        }
    }
    bail!("the recovered age header has no end (no --- line in its first {MAX_HEADER} bytes)")
}

/// Shannon entropy of the bytes' histogram, bits per byte.
pub(super) fn entropy(bytes: &[u8]) -> f64 {
    let mut count = [0u64; 256];
    for &b in bytes {
        count[b as usize] += 1;
    }
    let n = bytes.len() as f64;
    count
        .iter()
        .filter(|&&c| c > 0)
        .map(|&c| {
            let p = c as f64 / n;
            -p * p.log2()
        })
        .sum()
}

/// Pearson correlation of two byte streams over their common length
/// (NaN when one is constant or empty).
pub(super) fn byte_correlation(a: &[u8], b: &[u8]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let nf = n as f64;
    let ma = a.iter().map(|&x| x as f64).sum::<f64>() / nf;
    let mb = b.iter().map(|&x| x as f64).sum::<f64>() / nf;
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (&x, &y) in a.iter().zip(b) {
        let (dx, dy) = (x as f64 - ma, y as f64 - mb);
        sab += dx * dy;
        saa += dx * dx;
        sbb += dy * dy;
    }
    sab / (saa * sbb).sqrt()
}

/// What the recovered age file `ct` gives the eavesdropper, with the
/// plaintext `plain` for the scores when given.
pub(super) fn examine_sealed(ct: &[u8], plain: Option<&[u8]>) -> SealedReport {
    let n = ct.len().max(1) as f64;
    let (header_reveals, stanzas) = match stanzas(ct) {
        Ok(s) => {
            let words = s
                .iter()
                .map(|s| match (s.kind.as_str(), s.scrypt_log_n) {
                    ("X25519", _) => format!(
                        "X25519 (a {}-byte ephemeral share, fresh for every file, and a {}-byte wrapped file key: no recipient identifier; age has none)",
                        s.arg_bytes.first().copied().unwrap_or(0),
                        s.body_bytes
                    ),
                    ("scrypt", Some(log_n)) => format!(
                        "scrypt (a {}-byte salt, work factor 2^{log_n}, a {}-byte wrapped file key)",
                        s.arg_bytes.first().copied().unwrap_or(0),
                        s.body_bytes
                    ),
                    (k, _) if k.ends_with("-grease") => format!(
                        "{k:?} (random grease age adds so that parsers tolerate unknown stanzas: {} random bytes, no information)",
                        s.body_bytes
                    ),
                    (k, _) => format!("{k:?} (not a recipient type this build knows)"),
                })
                .collect::<Vec<_>>()
                .join("; ");
            (format!("{} recipient stanza(s): {words}", s.len()), s)
        }
        Err(e) => (format!("no age header read: {e:#}"), Vec::new()),
    };
    let (id, recipient) = chaomask_seal::keygen();
    let (open_with_random_identity, wrong_identity, open_failed) =
        match chaomask_seal::open_with(&id, ct, std::io::sink()) {
            Ok(n) => (
                format!("opened ({n} bytes): the file is not sealed"),
                false,
                false,
            ),
            Err(e) => (e.to_string(), matches!(e, SealError::WrongIdentity), true),
        };
    let scrypt = stanzas.iter().any(|s| s.kind == "scrypt");
    let note = if scrypt {
        "sealed with a passphrase: its strength is the passphrase's against scrypt's work factor; not brute-forced here".to_string()
    } else {
        "sealed to an X25519 recipient: without the identity the file key is out of reach (not brute-forced here)".to_string()
    };
    SealedReport {
        ciphertext_entropy_bits_per_byte: entropy(ct),
        uniform_entropy_bias_bits: 255.0 / (2.0 * n * std::f64::consts::LN_2),
        plaintext_entropy_bits_per_byte: plain.map(entropy),
        correlation_with_plaintext: plain
            .map(|p| byte_correlation(ct, p))
            .filter(|r| !r.is_nan()),
        correlation_bytes: plain.map(|p| p.len().min(ct.len()) as u64),
        correlation_sigma: plain
            .map(|p| p.len().min(ct.len()))
            .filter(|&m| m > 0)
            .map(|m| 1.0 / (m as f64).sqrt()),
        stanzas,
        header_reveals,
        random_identity_recipient: recipient.to_string(),
        open_with_random_identity,
        open_failed,
        wrong_identity,
        note,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use chaomask_core::metrics::bit_errors;

    fn sealed(plain: &[u8]) -> (Vec<u8>, chaomask_seal::Recipient) {
        let (_, r) = chaomask_seal::keygen();
        let mut ct = Vec::new();
        chaomask_seal::seal_to(&r, plain, &mut ct).unwrap();
        (ct, r)
    }

    #[test]
    fn an_x25519_header_shows_one_stanza_with_a_fresh_share() {
        let (a, r) = sealed(b"hello");
        let mut b = Vec::new();
        chaomask_seal::seal_to(&r, &b"hello"[..], &mut b).unwrap();
        let (sa, sb) = (stanzas(&a).unwrap(), stanzas(&b).unwrap());
        let x: Vec<&Stanza> = sa.iter().filter(|s| s.kind == "X25519").collect();
        assert_eq!(x.len(), 1, "{sa:?}");
        assert_eq!(x[0].arg_bytes, vec![32]);
        assert_eq!(x[0].body_bytes, 32);
        // The same recipient, two files: the stanzas' argument lines differ
        // (an ephemeral share, not a key id).
        let line = |ct: &[u8]| {
            String::from_utf8_lossy(ct)
                .lines()
                .find(|l| l.starts_with("-> X25519 "))
                .unwrap()
                .to_string()
        };
        assert_ne!(line(&a), line(&b));
        assert_eq!(sb.len(), sa.len());
    }

    #[test]
    fn a_scrypt_header_states_its_work_factor() {
        let pass = chaomask_seal::SecretString::from("correct horse".to_string());
        let mut ct = Vec::new();
        chaomask_seal::seal_passphrase_with_work_factor(&pass, 4, &b"x"[..], &mut ct).unwrap();
        let s = stanzas(&ct).unwrap();
        assert_eq!(s.len(), 1, "{s:?}");
        assert_eq!(s[0].kind, "scrypt");
        assert_eq!(s[0].scrypt_log_n, Some(4));
        assert_eq!(s[0].arg_bytes, vec![16]);
        let r = examine_sealed(&ct, None);
        assert!(r.open_failed && !r.wrong_identity, "{r:?}");
        assert!(r.note.contains("passphrase"));
    }

    #[test]
    fn random_identity_fails_with_wrong_identity() {
        let (ct, _) = sealed(&[7u8; 1000]);
        let r = examine_sealed(&ct, Some(&[7u8; 1000]));
        assert!(r.wrong_identity && r.open_failed, "{r:?}");
        // A constant plaintext has no correlation to speak of.
        assert_eq!(r.correlation_with_plaintext, None);
        assert_eq!(r.plaintext_entropy_bits_per_byte, Some(0.0));
    }

    #[test]
    fn not_an_age_header_is_refused() {
        assert!(stanzas(b"hello\n").is_err());
        assert!(stanzas(b"age-encryption.org/v1\n-> X25519 abc\n").is_err());
    }

    #[test]
    fn entropy_and_correlation_of_known_bytes() {
        let all: Vec<u8> = (0..=255).collect();
        assert!((entropy(&all) - 8.0).abs() < 1e-12);
        assert_eq!(entropy(&[3; 10]), 0.0);
        assert!((byte_correlation(&all, &all) - 1.0).abs() < 1e-12);
        let rev: Vec<u8> = all.iter().rev().copied().collect();
        assert!((byte_correlation(&all, &rev) + 1.0).abs() < 1e-12);
    }

    #[test]
    fn decode_of_clean_levels_is_whole_and_of_noise_is_not() {
        let info = PayloadInfo {
            bits_per_symbol: 4,
            depth: 8,
            len: 5000,
            content: PayloadContent::File,
        };
        let bytes: Vec<u8> = (0..5000u32).map(|i| (i * 7 % 251) as u8).collect();
        let p = params(&info).unwrap();
        let mut enc = PayloadEncoder::new(p);
        let mut lv = Vec::new();
        enc.push(&bytes, &mut lv);
        enc.push(&PayloadDigest::of(&bytes), &mut lv);
        enc.finish(&mut lv);
        let d = decode(&info, &lv).unwrap();
        assert!(d.row.decoded, "{:?}", d.row);
        assert_eq!(d.bytes, bytes);
        assert_eq!(d.row.uncoded_symbol_error_rate, Some(0.0));
        let sent = sent_labels(&info, &bytes).unwrap();
        assert_eq!(symbol_errors(&sent, &d.labels), 0);
        // Levels flipped in sign: every decision wrong (index i -> M-1-i
        // flips the Gray label's top bit), so every byte is XORed with
        // 0x88; a constant vector is a codeword of this RS code, so the
        // full-length codewords "decode" with nothing repaired, to wrong
        // bytes. Only the shortened tail (its implicit zeros are not
        // XORed) fails; were it whole, the SHA-256 trailer would refuse it.
        let neg: Vec<f64> = lv.iter().map(|v| -v).collect();
        let d = decode(&info, &neg).unwrap();
        assert!(!d.row.decoded);
        assert!(d.row.why.as_deref().unwrap().contains("beyond repair"));
        let full = 2 * p.superblock_data();
        assert_eq!(d.row.bytes_recovered, full as u64);
        assert!(d.bytes.iter().zip(&bytes).all(|(a, b)| a ^ b == 0x88));
        assert_eq!(d.row.uncoded_symbol_error_rate, Some(0.0));
        assert_eq!(symbol_errors(&sent, &d.labels), sent.len() as u64);
        // Garbage levels (a fixed pseudo-random sequence) decode nothing.
        let junk: Vec<f64> = (0..lv.len())
            .map(|i| (i as f64 * 0.618_034).fract() * 2.0 - 1.0)
            .collect();
        let d = decode(&info, &junk).unwrap();
        assert!(!d.row.decoded);
        assert_eq!(d.row.bytes_recovered, 0);
        assert_eq!(d.row.uncoded_symbol_error_rate, None);
        // A diverged receiver (NaN: the lowest level, label 0) gives zero
        // bytes, and the all-zero word is a codeword: every codeword
        // "decodes", and the SHA-256 trailer refuses the result.
        let d = decode(&info, &vec![f64::NAN; lv.len()]).unwrap();
        assert!(!d.row.decoded && d.row.constant_bytes, "{:?}", d.row);
        assert!(
            d.row.why.as_deref().unwrap().contains("SHA-256"),
            "{:?}",
            d.row
        );
        assert_eq!(d.row.non_finite_samples, lv.len() as u64);
        assert!(d.bytes.iter().all(|&b| b == 0));
        // Short: incomplete.
        let d = decode(&info, &lv[..lv.len() - 1]).unwrap();
        assert!(!d.row.decoded);
        assert!(
            d.row.why.as_deref().unwrap().contains("incomplete"),
            "{:?}",
            d.row
        );
    }

    #[test]
    fn errors_count_missing_bytes() {
        assert_eq!(byte_errors(b"abc", b"abd"), 1);
        assert_eq!(byte_errors(b"abc", b"ab"), 1);
        assert_eq!(bit_errors(b"\x00", b"\x03\x00"), 10);
        assert_eq!(symbol_errors(&[1, 2, 3], &[1, 2]), 1);
    }
}
