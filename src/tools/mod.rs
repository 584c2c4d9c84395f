//! The offline tools behind the `sideslip` binary: each takes its options and returns a
//! report (printable), so the binary only parses arguments and maps errors.
//!
//! [`run`] runs a parsed subcommand ([`crate::cli::sideslip`]): each tool's `run` loads
//! what its arguments name (car profiles, models, logs), picks the writers, and says
//! what it did in a [`Summary`].

pub mod calibrate;
pub mod capture;
pub mod convert;
pub mod decode;
pub mod eval;
pub mod identify;
pub mod replay;
pub mod train;

use crate::cli::Summary;
use crate::cli::sideslip::Command;

/// Runs `command`: what it prints when done.
pub fn run(command: Command) -> anyhow::Result<Summary> {
    match command {
        Command::Calibrate(a) => calibrate::run(&a),
        Command::Capture(a) => capture::run(&a),
        Command::Convert(a) => convert::run(&a),
        Command::Decode(a) => decode::run(&a),
        Command::Dataset(a) => train::run_dataset(&a),
        Command::Train(a) => train::run_train(&a),
        Command::Eval(a) => eval::run(&a),
        Command::Replay(a) => replay::run(&a),
        Command::Identify(a) => identify::run(&a),
        Command::Ablation(a) => train::run_ablation(&a),
        Command::Man(a) => {
            let pages = crate::cli::man::write_pages(&a.out)
                .map_err(|e| anyhow::anyhow!("{}: {e}", a.out.display()))?;
            Ok(Summary::Stderr(format!(
                "wrote {} man pages to {}",
                pages.len(),
                a.out.display()
            )))
        }
    }
}
