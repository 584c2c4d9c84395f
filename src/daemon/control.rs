//! How the daemon is told to stop or reload: a cancellation token and a reload channel,
//! fed by SIGTERM/SIGINT and SIGHUP in the service, or by a test directly.

use tokio::signal::unix::{SignalKind, signal};
use tokio::sync::{mpsc, watch};

use super::stats::Reloads;
use tokio_util::sync::CancellationToken;

/// The daemon's side.
#[derive(Debug)]
pub struct Control {
    /// Cancelled: stop.
    pub shutdown: CancellationToken,
    /// A message: reload the config from its file.
    pub reload: mpsc::Receiver<()>,
    /// The daemon publishes the reload counts here after each reload.
    pub reloads: watch::Sender<Reloads>,
}

/// The side that asks.
#[derive(Clone, Debug)]
pub struct Remote {
    /// Cancel to stop the daemon.
    pub shutdown: CancellationToken,
    reload: mpsc::Sender<()>,
    reloads: watch::Receiver<Reloads>,
}

impl Remote {
    /// Asks for a reload; requests made while one is pending merge into it.
    pub fn reload(&self) {
        let _ = self.reload.try_send(());
    }

    /// The reload counts, updated after each reload is applied or rejected.
    pub fn reloads(&self) -> watch::Receiver<Reloads> {
        self.reloads.clone()
    }
}

/// A connected pair.
pub fn channel() -> (Remote, Control) {
    let shutdown = CancellationToken::new();
    let (tx, rx) = mpsc::channel(1);
    let (reloads_tx, reloads_rx) = watch::channel(Reloads::default());
    (
        Remote {
            shutdown: shutdown.clone(),
            reload: tx,
            reloads: reloads_rx,
        },
        Control {
            shutdown,
            reload: rx,
            reloads: reloads_tx,
        },
    )
}

impl Control {
    /// A control fed by this process's signals: SIGTERM and SIGINT stop, SIGHUP reloads.
    /// Needs a running tokio runtime. The [`Remote`] is for watching reloads.
    pub fn from_signals() -> std::io::Result<(Remote, Control)> {
        let (remote, control) = channel();
        let watcher = remote.clone();
        let mut term = signal(SignalKind::terminate())?;
        let mut int = signal(SignalKind::interrupt())?;
        let mut hup = signal(SignalKind::hangup())?;
        tokio::spawn(async move {
            loop {
                tokio::select! {
                    _ = term.recv() => { remote.shutdown.cancel(); break; }
                    _ = int.recv() => { remote.shutdown.cancel(); break; }
                    _ = hup.recv() => remote.reload(),
                }
            }
        });
        Ok((watcher, control))
    }
}
