//! `sideslip`: offline tools of the sideslip soft sensor. Arguments in, the library's
//! tools run, their reports printed, errors mapped to an exit code.

use std::process::ExitCode;

use clap::Parser;
use sideslip::cli::sideslip::Args;
use sideslip::cli::{error_text, is_broken_pipe};
use sideslip::tools::run;

fn main() -> ExitCode {
    match run(Args::parse().command) {
        Ok(summary) => {
            summary.print();
            ExitCode::SUCCESS
        }
        // A closed pipe (`| head`) is the reader's choice, not an error.
        Err(e) if is_broken_pipe(&e) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("sideslip: error: {}", error_text(&e));
            ExitCode::FAILURE
        }
    }
}
