//! Flag checks made before any work: nothing is bound, read or written
//! when one fails.

use std::net::IpAddr;
use std::path::Path;

use chaomask_channel::Endpoint;

use crate::{Result, RxArgs, RxError};

/// Refuse a non-loopback address unless `--allow-remote`.
pub(crate) fn check_loopback(ep: &Endpoint, allow_remote: bool) -> Result<()> {
    let addr = match ep {
        Endpoint::Tcp { addr } | Endpoint::Udp { addr } => addr,
        _ => return Ok(()),
    };
    let host = addr.rsplit_once(':').map(|(h, _)| h).unwrap_or(addr);
    let host = host.trim_start_matches('[').trim_end_matches(']');
    let loopback = host == "localhost"
        || host
            .parse::<IpAddr>()
            .map(|ip| ip.is_loopback())
            .unwrap_or(false);
    if !loopback && !allow_remote {
        return Err(RxError::usage(format!(
            "refusing to listen on {addr}: not a loopback address (pass --allow-remote to accept remote senders)"
        )));
    }
    Ok(())
}

/// Refuse output names whose extension the writers do not produce
/// (`-` is standard output). `--output` is checked against what the
/// stream carries once its header arrives ([`check_output_for`]).
pub(crate) fn check_outputs(args: &RxArgs) -> Result<()> {
    if let Some(p) = &args.metrics_json {
        chaomask_cli::output_extension("--metrics-json", p, &["json"])?;
    }
    Ok(())
}

/// `--output` against what the header says the stream carries, before
/// anything is written: audio is written as WAV, so its name ends in
/// `.wav`; a text is not a WAV; a file's bytes (`--as-bytes`, a sealed
/// payload) take any name, as the file they are.
pub(crate) fn check_output_for(kind: &chaomask_channel::MessageKind, output: &Path) -> Result<()> {
    use chaomask_channel::{MessageKind, PayloadContent};
    if output == Path::new("-") {
        return Ok(());
    }
    let is_wav = output
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("wav"));
    let text = matches!(kind, MessageKind::Text)
        || matches!(kind, MessageKind::Payload(i) if i.content == PayloadContent::Text);
    if matches!(kind, MessageKind::Audio) && !is_wav {
        return Err(RxError::usage(format!(
            "--output {}: the stream carries audio, written as a WAV file: name it .wav",
            output.display()
        )));
    }
    if text && is_wav {
        return Err(RxError::usage(format!(
            "--output {}: the stream carries a text, not audio: name it .txt (or anything but .wav)",
            output.display()
        )));
    }
    Ok(())
}
