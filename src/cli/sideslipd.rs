//! `sideslipd`'s command line, and the daemon's start on SocketCAN: its log lines set
//! up, a runtime, the signal handlers, then [`serve`].

use std::path::{Path, PathBuf};

use clap::Parser;

use crate::bus::SocketCan;
use crate::daemon::config::DEFAULT_PATH;
use crate::daemon::{Control, Loaded, serve};

/// sysexits.h EX_CONFIG: systemd shows it, and Restart=on-failure with
/// RestartPreventExitStatus=78 does not loop on a broken config (or an interface that
/// can never work).
pub const EX_CONFIG: u8 = 78;

/// What `--help` and sideslipd(8) say beyond the options: the service's contract.
const LONG_ABOUT: &str = "\
The sideslip soft sensor: estimates the body sideslip angle from a car's CAN frames \
(wheel speeds, IMU, steering, motor torques) on a SocketCAN interface and publishes it \
with its sigma, VALID and STATUS as the SIDESLIP frame (and GRIP, where configured).

Signals: SIGHUP reloads the configuration (a bad one is rejected and the running one \
kept); SIGTERM and SIGINT stop. Under systemd (Type=notify) it reports READY, RELOADING \
and STOPPING and feeds the watchdog.

Exit status: 0 stopped by a signal; 78 (EX_CONFIG) the configuration or the interface \
cannot work; 1 any other error.

Files: /etc/sideslip/sideslipd.toml (the configuration), /usr/share/sideslip/ (DBC \
files, models, car profiles), /usr/share/doc/sideslip/sideslipd.md (the service's \
guide).";

/// `sideslipd`'s arguments.
#[derive(Parser, Debug)]
#[command(
    version,
    about = "The sideslip soft sensor: estimates body sideslip from CAN frames and publishes it",
    long_about = LONG_ABOUT
)]
pub struct Args {
    /// Configuration file.
    #[arg(long, default_value = DEFAULT_PATH)]
    pub config: PathBuf,
    /// Check this configuration (files, signal map, model) and exit: 0 clean, 78 not.
    #[arg(long, value_name = "FILE")]
    pub check_config: Option<PathBuf>,
}

/// The line `--check-config` prints for a configuration without problems.
pub fn config_ok(path: &Path, loaded: &Loaded) -> String {
    format!(
        "{}: ok (interface {}, model {} with inputs {})",
        path.display(),
        loaded.config.interface,
        loaded.config.model.display(),
        loaded.model.input_names().join(",")
    )
}

/// A refused configuration's problems, one line each on standard error.
pub fn report(problems: &[String]) {
    for p in problems {
        eprintln!("sideslipd: config error: {p}");
    }
}

/// Log lines on standard error at `RUST_LOG`'s level, else `level` (the config's);
/// under systemd without timestamps, as journald stamps each line itself.
pub fn init_logging(level: &str) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(level));
    let journald = std::env::var_os("JOURNAL_STREAM").is_some();
    let fmt = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(false)
        .with_target(false);
    if journald {
        fmt.without_time().init();
    } else {
        fmt.init();
    }
}

/// Why the daemon stopped with an error.
#[derive(Debug)]
pub enum Failure {
    /// It could not start (the runtime, the signal handlers): a fault of this machine.
    Start(String),
    /// The interface cannot work (not CAN, say): a fault of the configuration.
    Serve(String),
}

/// Serves `loaded` on SocketCAN until SIGTERM/SIGINT.
pub fn serve_socketcan(loaded: Loaded) -> Result<(), Failure> {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|e| Failure::Start(format!("cannot start the runtime: {e}")))?;
    rt.block_on(async move {
        let (_, control) = Control::from_signals()
            .map_err(|e| Failure::Start(format!("cannot install signal handlers: {e}")))?;
        serve(loaded, SocketCan, control)
            .await
            .map(drop)
            .map_err(|e| Failure::Serve(e.to_string()))
    })
}
