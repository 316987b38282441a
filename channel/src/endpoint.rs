//! [`Endpoint`]: where frames go or come from, parsed from a user's string
//! (`tcp://HOST:PORT`, `udp://HOST:PORT`, `file:PATH.wav`, `audio[:DEVICE]`).
//!
//! The enum is `#[non_exhaustive]`. `audio` parses in every build; opening
//! it needs the `audio` feature (see `transport::audio`).

use std::fmt;
use std::path::PathBuf;
use std::str::FromStr;

use crate::error::ChannelError;

/// A transport and its address.
#[derive(Debug, Clone, PartialEq, Eq)]
#[non_exhaustive]
pub enum Endpoint {
    /// `tcp://HOST:PORT`. The sender connects; the receiver listens.
    Tcp {
        /// `HOST:PORT`.
        addr: String,
    },
    /// `udp://HOST:PORT`. The sender sends datagrams there; the receiver binds it.
    Udp {
        /// `HOST:PORT`.
        addr: String,
    },
    /// `file:PATH.wav`: a stereo WAV file (left = sync, right = masked).
    File {
        /// The WAV file's path.
        path: PathBuf,
    },
    /// `audio` or `audio:DEVICE`: the sound card's default (or named)
    /// output for a sender, input for a receiver (left = sync, right =
    /// masked). DEVICE is a cpal device id such as `alsa:pulse` (see
    /// `--list-devices`) or a part of a device's name.
    Audio {
        /// The device id or name part; `None` for the default device.
        device: Option<String>,
    },
}

impl Endpoint {
    /// Parses `tcp://HOST:PORT`, `udp://HOST:PORT` or `file:PATH.wav`.
    ///
    /// ```
    /// use chaomask_channel::Endpoint;
    /// let e = Endpoint::parse("tcp://127.0.0.1:9000").unwrap();
    /// assert_eq!(e.to_string(), "tcp://127.0.0.1:9000");
    /// assert!(Endpoint::parse("tcp://127.0.0.1").is_err());
    /// ```
    pub fn parse(input: &str) -> Result<Endpoint, ChannelError> {
        let bad = |why: &str| ChannelError::BadEndpoint {
            input: input.to_string(),
            why: why.to_string(),
        };
        if let Some(rest) = input.strip_prefix("tcp://") {
            Ok(Endpoint::Tcp {
                addr: host_port(rest).map_err(bad)?,
            })
        } else if let Some(rest) = input.strip_prefix("udp://") {
            Ok(Endpoint::Udp {
                addr: host_port(rest).map_err(bad)?,
            })
        } else if let Some(rest) = input.strip_prefix("file:") {
            let rest = rest.strip_prefix("//").unwrap_or(rest);
            if rest.is_empty() {
                return Err(bad("the file path is empty"));
            }
            let path = PathBuf::from(rest);
            let is_wav = path
                .extension()
                .is_some_and(|e| e.eq_ignore_ascii_case("wav"));
            if !is_wav {
                return Err(bad("the file name must end in .wav"));
            }
            Ok(Endpoint::File { path })
        } else if input == "audio" {
            Ok(Endpoint::Audio { device: None })
        } else if let Some(dev) = input.strip_prefix("audio:") {
            if dev.is_empty() {
                return Err(bad(
                    "the device name after audio: is empty (use plain `audio` for the default)",
                ));
            }
            Ok(Endpoint::Audio {
                device: Some(dev.to_string()),
            })
        } else {
            Err(bad("unknown scheme"))
        }
    }

    /// Short transport name for messages: `tcp`, `udp`, `file` or `audio`.
    pub fn scheme(&self) -> &'static str {
        match self {
            Endpoint::Tcp { .. } => "tcp",
            Endpoint::Udp { .. } => "udp",
            Endpoint::File { .. } => "file",
            Endpoint::Audio { .. } => "audio",
        }
    }
}

fn host_port(s: &str) -> Result<String, &'static str> {
    let (host, port) = s.rsplit_once(':').ok_or("missing :PORT after the host")?;
    if host.is_empty() || host == "[]" {
        return Err("the host is empty");
    }
    if host.contains('/') || port.contains('/') {
        return Err("unexpected '/' (no path is allowed after HOST:PORT)");
    }
    if host.contains(':') && !(host.starts_with('[') && host.ends_with(']')) {
        return Err("IPv6 hosts must be in brackets, e.g. [::1]:9000");
    }
    port.parse::<u16>()
        .map_err(|_| "the port must be a number 0..=65535")?;
    Ok(s.to_string())
}

impl FromStr for Endpoint {
    type Err = ChannelError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Endpoint::parse(s)
    }
}

impl fmt::Display for Endpoint {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Endpoint::Tcp { addr } => write!(f, "tcp://{addr}"),
            Endpoint::Udp { addr } => write!(f, "udp://{addr}"),
            Endpoint::File { path } => write!(f, "file:{}", path.display()),
            Endpoint::Audio { device: None } => write!(f, "audio"),
            Endpoint::Audio { device: Some(d) } => write!(f, "audio:{d}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_three_schemes() {
        assert_eq!(
            Endpoint::parse("tcp://127.0.0.1:9000").unwrap(),
            Endpoint::Tcp {
                addr: "127.0.0.1:9000".into()
            }
        );
        assert_eq!(
            Endpoint::parse("udp://[::1]:0").unwrap(),
            Endpoint::Udp {
                addr: "[::1]:0".into()
            }
        );
        assert_eq!(
            Endpoint::parse("file:out/x.WAV").unwrap(),
            Endpoint::File {
                path: "out/x.WAV".into()
            }
        );
        assert_eq!(
            Endpoint::parse("udp://localhost:7").unwrap().to_string(),
            "udp://localhost:7"
        );
    }

    #[test]
    fn parses_audio_with_and_without_a_device() {
        assert_eq!(
            Endpoint::parse("audio").unwrap(),
            Endpoint::Audio { device: None }
        );
        let e = Endpoint::parse("audio:alsa:hw:0,0").unwrap();
        assert_eq!(
            e,
            Endpoint::Audio {
                device: Some("alsa:hw:0,0".into())
            }
        );
        assert_eq!(e.to_string(), "audio:alsa:hw:0,0");
        assert_eq!(e.scheme(), "audio");
        assert!(Endpoint::parse("audio:").is_err());
        assert!(Endpoint::parse("audiox").is_err());
    }

    #[test]
    fn errors_name_the_bad_string() {
        for bad in [
            "tcp://127.0.0.1",
            "tcp://:9000",
            "udp://host:99999",
            "file:",
            "file:x.mp3",
            "http://x:1",
            "127.0.0.1:9000",
            "tcp://::1:9000",
        ] {
            let err = Endpoint::parse(bad).unwrap_err().to_string();
            assert!(err.contains(&format!("{bad:?}")), "{err}");
        }
    }
}
