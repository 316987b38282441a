//! The operating system asking a process to stop: Ctrl-C (SIGINT),
//! SIGTERM, SIGHUP (a closed terminal), and SIGQUIT, SIGUSR1 and SIGUSR2,
//! whose default action would also end the process and leave its
//! temporary files behind. The transmitter and the receiver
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
            signal(SignalKind::quit()),
            signal(SignalKind::user_defined1()),
            signal(SignalKind::user_defined2()),
        );
        async move {
            match handlers {
                (
                    Ok(mut int),
                    Ok(mut term),
                    Ok(mut hup),
                    Ok(mut quit),
                    Ok(mut usr1),
                    Ok(mut usr2),
                ) => {
                    tokio::select! {
                        _ = int.recv() => "Ctrl-C (SIGINT)".to_string(),
                        _ = term.recv() => "SIGTERM".to_string(),
                        _ = hup.recv() => "SIGHUP".to_string(),
                        _ = quit.recv() => "SIGQUIT".to_string(),
                        _ = usr1.recv() => "SIGUSR1".to_string(),
                        _ = usr2.recv() => "SIGUSR2".to_string(),
                    }
                }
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
