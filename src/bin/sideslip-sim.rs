//! `sideslip-sim`: simulate a drive of the EV and write the CAN frames its sensors send
//! (candump log) and the truth (CSV).

use std::process::ExitCode;

use clap::Parser;
use sideslip::cli::error_text;
use sideslip::cli::sim::Args;
use sideslip::sim::command::run;

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "warn".into()),
        )
        .init();
    match run(Args::parse()) {
        Ok(summary) => {
            summary.print();
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("sideslip-sim: error: {}", error_text(&e));
            ExitCode::FAILURE
        }
    }
}
