//! `sideslipd`: the sideslip soft sensor as a service on a SocketCAN interface.

use std::process::ExitCode;

use clap::Parser;
use sideslip::cli::sideslipd::{
    Args, EX_CONFIG, Failure, config_ok, init_logging, report, serve_socketcan,
};
use sideslip::daemon::Loaded;

fn main() -> ExitCode {
    let args = Args::parse();
    if let Some(path) = args.check_config {
        return match Loaded::load(&path) {
            Ok(l) => {
                for w in &l.warnings {
                    eprintln!("sideslipd: warning: {w}");
                }
                println!("{}", config_ok(&path, &l));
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
    init_logging(&loaded.config.log_level);
    match serve_socketcan(loaded) {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure::Start(e)) => {
            eprintln!("sideslipd: error: {e}");
            ExitCode::FAILURE
        }
        Err(Failure::Serve(e)) => {
            eprintln!("sideslipd: error: {e}");
            ExitCode::from(EX_CONFIG)
        }
    }
}
