//! The operating system asking a process to stop: Ctrl-C (SIGINT),
//! SIGTERM or SIGHUP (a closed terminal). The transmitter and the receiver
//! race their work against [`os_shutdown`] and drop it where it stands, so
//! a temporary output file is removed and nothing half-written remains.

use std::future::Future;

/// Resolves with the signal's name when the process is asked to stop.
/// The handlers are installed when this is *called* (inside a tokio
/// runtime), not when the future is first polled: call it before starting
/// the work it guards, so that no signal falls between the two.
pub fn os_shutdown() -> impl Future<Output = String> {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{SignalKind, signal};
        let handlers = (
            signal(SignalKind::interrupt()),
            signal(SignalKind::terminate()),
            signal(SignalKind::hangup()),
        );
        async move {
            match handlers {
                (Ok(mut int), Ok(mut term), Ok(mut hup)) => tokio::select! {
                    _ = int.recv() => "Ctrl-C (SIGINT)".to_string(),
                    _ = term.recv() => "SIGTERM".to_string(),
                    _ = hup.recv() => "SIGHUP".to_string(),
                },
                _ => {
                    let _ = tokio::signal::ctrl_c().await;
                    "Ctrl-C (SIGINT)".to_string()
                }
            }
        }
    }
    #[cfg(not(unix))]
    {
        async {
            let _ = tokio::signal::ctrl_c().await;
            "Ctrl-C".to_string()
        }
    }
}
