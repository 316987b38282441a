//! The operating system asking a process to stop: Ctrl-C (SIGINT),
//! SIGTERM or SIGHUP (a closed terminal). The transmitter and the receiver
//! race their work against [`os_shutdown`] and drop it where it stands, so
//! a temporary output file is removed and nothing half-written remains.

/// Resolves with the signal's name when the process is asked to stop.
pub async fn os_shutdown() -> String {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{SignalKind, signal};
        let term = signal(SignalKind::terminate());
        let hup = signal(SignalKind::hangup());
        match (term, hup) {
            (Ok(mut term), Ok(mut hup)) => tokio::select! {
                _ = tokio::signal::ctrl_c() => "Ctrl-C (SIGINT)".to_string(),
                _ = term.recv() => "SIGTERM".to_string(),
                _ = hup.recv() => "SIGHUP".to_string(),
            },
            _ => {
                let _ = tokio::signal::ctrl_c().await;
                "Ctrl-C (SIGINT)".to_string()
            }
        }
    }
    #[cfg(not(unix))]
    {
        let _ = tokio::signal::ctrl_c().await;
        "Ctrl-C".to_string()
    }
}
