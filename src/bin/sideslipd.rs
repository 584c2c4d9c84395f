//! `sideslipd`: the sideslip soft sensor as a service on a SocketCAN interface.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use sideslip::bus::SocketCan;
use sideslip::daemon::config::DEFAULT_PATH;
use sideslip::daemon::{Control, Loaded, serve};

/// sysexits.h EX_CONFIG: systemd shows it, and Restart=on-failure with
/// RestartPreventExitStatus=78 does not loop on a broken config (or an interface that
/// can never work).
const EX_CONFIG: u8 = 78;

#[derive(Parser, Debug)]
#[command(
    version,
    about = "The sideslip soft sensor: estimates body sideslip from CAN frames and publishes it"
)]
struct Args {
    /// Configuration file.
    #[arg(long, default_value = DEFAULT_PATH)]
    config: PathBuf,
    /// Check this configuration (files, signal map, model) and exit: 0 clean, 78 not.
    #[arg(long, value_name = "FILE")]
    check_config: Option<PathBuf>,
}

fn report(problems: &[String]) {
    for p in problems {
        eprintln!("sideslipd: config error: {p}");
    }
}

fn main() -> ExitCode {
    let args = Args::parse();
    if let Some(path) = args.check_config {
        return match Loaded::load(&path) {
            Ok(l) => {
                println!(
                    "{}: ok (interface {}, model {} with inputs {})",
                    path.display(),
                    l.config.interface,
                    l.config.model.display(),
                    l.model.input_names().join(",")
                );
                ExitCode::SUCCESS
            }
            Err(problems) => {
                report(&problems);
                ExitCode::from(EX_CONFIG)
            }
        };
    }
    let loaded = match Loaded::load(&args.config) {
        Ok(l) => l,
        Err(problems) => {
            report(&problems);
            return ExitCode::from(EX_CONFIG);
        }
    };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(&loaded.config.log_level));
    // Under systemd, journald stamps each line itself.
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
    let rt = match tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
    {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("sideslipd: error: cannot start the runtime: {e}");
            return ExitCode::FAILURE;
        }
    };
    rt.block_on(async move {
        let control = match Control::from_signals() {
            Ok((_, c)) => c,
            Err(e) => {
                eprintln!("sideslipd: error: cannot install signal handlers: {e}");
                return ExitCode::FAILURE;
            }
        };
        match serve(loaded, SocketCan, control).await {
            Ok(_) => ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("sideslipd: error: {e}");
                ExitCode::from(EX_CONFIG)
            }
        }
    })
}
