//! What a reception came to, and the exit code that says so. The same on
//! every transport: a script can tell a good reception from a failed one
//! by the code alone.
//!
//! | code | status | meaning |
//! |---|---|---|
//! | 0 | `ok` | the message arrived whole, the receiver was locked when it started, and every check that the channel carries passed |
//! | 1 | (error) | the receiver could not run: a flag, a file, the key |
//! | 2 | (usage) | the command line did not parse (clap) |
//! | 3 | `nothing` | no stream arrived, or a stream with no samples |
//! | 4 | `incomplete` | samples or the end of the stream were lost |
//! | 5 | `integrity` | what arrived was altered or malformed: a stream CRC or a text CRC failed, a frame broke the protocol |
//! | 6 | `not-locked` | the receiver never locked before the message (wrong key?) |
//! | 6 | `diverged` | the receiver's state became non-finite or left any attractor (a sync signal of infinities, NaN or huge values) |
//! | 7 | `wrong-key` | a sealed payload is not for this `--identity` (or the passphrase is wrong) |
//!
//! A digital payload decides for itself once it arrived: decoded whole
//! (and, sealed, authenticated by age) it is `ok` even if samples were
//! lost or altered on the way, since the error correction repaired them
//! and the repair is reported; beyond repair it is `incomplete` when
//! samples were lost (the first cause) and `integrity` otherwise; refused
//! by age, `integrity` ("authentication failed").
//!
//! On any status but `ok` the recovered message is not written (it would
//! look like a success); `--keep-failed` writes it as `NAME.failed.EXT`.
//! The report (stdout, `--metrics-json`) is always written, with its
//! status.

use std::path::{Path, PathBuf};

use serde::Serialize;

/// The status of a reception that ran to its end.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Outcome {
    #[default]
    /// The message arrived whole, locked, every check passed (exit 0).
    Ok,
    /// No stream arrived, or one with no samples (exit 3).
    Nothing,
    /// Samples or the end of the stream were lost (exit 4).
    Incomplete,
    /// What arrived was altered or malformed (exit 5).
    Integrity,
    /// The receiver never locked before the message (exit 6).
    NotLocked,
    /// The receiver's state became non-finite or left any attractor (exit 6).
    Diverged,
    /// A sealed payload is not for this identity or passphrase (exit 7).
    WrongKey,
}

/// Exit code of a receiver that could not run (flags, files, key).
pub const EXIT_ERROR: i32 = 1;

impl Outcome {
    /// The exit code that says this status (see the module's table).
    pub fn code(self) -> i32 {
        match self {
            Outcome::Ok => 0,
            Outcome::Nothing => 3,
            Outcome::Incomplete => 4,
            Outcome::Integrity => 5,
            Outcome::NotLocked | Outcome::Diverged => 6,
            Outcome::WrongKey => 7,
        }
    }

    /// The status's name, as the report's `status` carries it.
    pub fn name(self) -> &'static str {
        match self {
            Outcome::Ok => "ok",
            Outcome::Nothing => "nothing",
            Outcome::Incomplete => "incomplete",
            Outcome::Integrity => "integrity",
            Outcome::NotLocked => "not-locked",
            Outcome::Diverged => "diverged",
            Outcome::WrongKey => "wrong-key",
        }
    }

    /// The status in words, for the human report.
    pub fn describe(self) -> &'static str {
        match self {
            Outcome::Ok => "ok",
            Outcome::Nothing => "nothing received",
            Outcome::Incomplete => "incomplete: samples were lost",
            Outcome::Integrity => "integrity failure: what arrived was altered",
            Outcome::NotLocked => "never locked before the message (wrong key?)",
            Outcome::Diverged => {
                "the receiver diverged (its state became non-finite or left the attractor)"
            }
            Outcome::WrongKey => "the sealed payload is not for this identity or passphrase",
        }
    }
}

/// What decides the outcome, gathered by the receive loop.
#[derive(Clone, Copy, Debug, Default)]
pub struct Evidence {
    /// Samples that carried data.
    pub received: u64,
    /// Samples missing (gaps, a lost tail, an end frame short of the plan).
    pub lost: u64,
    /// The stream CRC was checked and failed.
    pub crc_failed: bool,
    /// The text's own CRC failed (or it could not be decoded).
    pub text_failed: bool,
    /// Locked when the message started.
    pub locked: bool,
    /// The receiver's state became non-finite or left the attractor.
    pub diverged: bool,
    /// A payload's verdict (payloads only).
    pub payload: Option<crate::payload::Verdict>,
}

impl Evidence {
    /// The first failure in order of cause: no data, lost data, altered
    /// data, no lock, a text that does not check (a wrong key also fails
    /// the text CRC; the lock is the cause named).
    pub fn outcome(&self) -> Outcome {
        use crate::payload::Verdict;
        if self.received == 0 {
            return Outcome::Nothing;
        }
        match &self.payload {
            Some(Verdict::Ok) => return Outcome::Ok,
            Some(Verdict::WrongKey) => return Outcome::WrongKey,
            Some(Verdict::AuthenticationFailed) => return Outcome::Integrity,
            Some(Verdict::Unrepairable) | Some(Verdict::DigestMismatch) | None => {}
        }
        if self.lost > 0 {
            Outcome::Incomplete
        } else if self.crc_failed {
            Outcome::Integrity
        } else if self.diverged {
            Outcome::Diverged
        } else if !self.locked {
            Outcome::NotLocked
        } else if self.text_failed || self.payload.is_some() {
            Outcome::Integrity
        } else {
            Outcome::Ok
        }
    }
}

/// `rec.wav` -> `rec.failed.wav`, `out` -> `out.failed`: the name a failed
/// reception is kept under with `--keep-failed`.
pub fn failed_name(path: &Path) -> PathBuf {
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let name = match path.extension() {
        Some(ext) => format!("{stem}.failed.{}", ext.to_string_lossy()),
        None => format!("{stem}.failed"),
    };
    path.with_file_name(name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_the_serialized_statuses() {
        use Outcome::*;
        for o in [
            Ok, Nothing, Incomplete, Integrity, NotLocked, Diverged, WrongKey,
        ] {
            assert_eq!(serde_json::to_value(o).unwrap(), o.name());
        }
    }

    #[test]
    fn the_first_cause_decides_and_codes_are_distinct() {
        let good = Evidence {
            received: 10,
            locked: true,
            ..Evidence::default()
        };
        assert_eq!(good.outcome(), Outcome::Ok);
        let cases = [
            (
                Evidence {
                    received: 0,
                    ..good
                },
                Outcome::Nothing,
            ),
            (
                Evidence {
                    lost: 1,
                    crc_failed: true,
                    ..good
                },
                Outcome::Incomplete,
            ),
            (
                Evidence {
                    crc_failed: true,
                    locked: false,
                    ..good
                },
                Outcome::Integrity,
            ),
            (
                Evidence {
                    locked: false,
                    text_failed: true,
                    ..good
                },
                Outcome::NotLocked,
            ),
            (
                Evidence {
                    text_failed: true,
                    ..good
                },
                Outcome::Integrity,
            ),
        ];
        for (e, want) in cases {
            assert_eq!(e.outcome(), want, "{e:?}");
        }
        let mut codes: Vec<i32> = [
            Outcome::Ok,
            Outcome::Nothing,
            Outcome::Incomplete,
            Outcome::Integrity,
            Outcome::NotLocked,
            Outcome::WrongKey,
        ]
        .iter()
        .map(|o| o.code())
        .chain([EXIT_ERROR, 2])
        .collect();
        codes.sort();
        codes.dedup();
        assert_eq!(codes.len(), 8);
    }

    #[test]
    fn failed_names_keep_the_folder_and_the_extension() {
        assert_eq!(
            failed_name(Path::new("out/rec.wav")),
            Path::new("out/rec.failed.wav")
        );
        assert_eq!(failed_name(Path::new("msg")), Path::new("msg.failed"));
    }
}
