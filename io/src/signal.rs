//! Shutdown on SIGINT or SIGTERM.

use std::future::Future;

/// Resolves on SIGINT or SIGTERM (Ctrl-C elsewhere). The handlers are installed when this
/// is called, not when the future is first polled, so a signal during start-up is never
/// lost.
pub fn shutdown_signal() -> impl Future<Output = ()> {
    #[cfg(unix)]
    let streams = {
        use tokio::signal::unix::{signal, SignalKind};
        (
            signal(SignalKind::interrupt()),
            signal(SignalKind::terminate()),
        )
    };
    async move {
        #[cfg(unix)]
        if let (Ok(mut int), Ok(mut term)) = streams {
            tokio::select! {
                _ = int.recv() => {}
                _ = term.recv() => {}
            }
            return;
        }
        let _ = tokio::signal::ctrl_c().await;
    }
}
