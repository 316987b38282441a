//! Flag checks made before any work: nothing is bound, read or written
//! when one fails.

use std::net::IpAddr;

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
/// (`-` is standard output).
pub(crate) fn check_outputs(args: &RxArgs) -> Result<()> {
    // A sealed payload can be any file: with a key to open one, any name.
    let sealed = args.identity.is_some() || args.passphrase_file.is_some();
    if let Some(p) = args.output.as_ref().filter(|_| !sealed) {
        chaomask_cli::output_extension("--output", p, &["wav", "txt", "bin"])?;
    }
    if let Some(p) = &args.metrics_json {
        chaomask_cli::output_extension("--metrics-json", p, &["json"])?;
    }
    Ok(())
}
