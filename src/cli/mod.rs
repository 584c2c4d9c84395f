//! The binaries' command lines: their clap types (whose doc comments are the help texts)
//! and what every binary does alike: the last word of a run, and a closed pipe seen.
//!
//! The commands take these types, not the other way round: [`crate::tools::run`] runs
//! `sideslip`'s subcommands from [`sideslip`]'s types, [`crate::sim::command::run`] runs
//! `sideslip-sim` from [`sim`]'s, so this layer imports neither. (The daemon's start on
//! SocketCAN, a few lines, is in [`sideslipd`].) The binaries only parse, call, print
//! and map errors to exit codes.

pub mod sideslip;
pub mod sideslipd;
pub mod sim;

/// What a command has to say when it is done.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Summary {
    /// A result for standard output, printed as it is (a table, a JSON document).
    Stdout(String),
    /// A summary for standard error, printed with a newline after it.
    Stderr(String),
}

impl Summary {
    /// A JSON document of `value` for standard output, pretty-printed, with a newline.
    pub fn json(value: &impl serde::Serialize) -> anyhow::Result<Summary> {
        Ok(Summary::Stdout(format!(
            "{}\n",
            serde_json::to_string_pretty(value)?
        )))
    }

    /// Prints it where it goes.
    pub fn print(&self) {
        match self {
            Summary::Stdout(s) => print!("{s}"),
            Summary::Stderr(s) => eprintln!("{s}"),
        }
    }
}

/// True when the error is, or was caused by, a closed pipe (`| head`): the reader's
/// choice, not a failure.
pub fn is_broken_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<std::io::Error>()
            .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn missing() -> std::io::Error {
        std::io::Error::from(std::io::ErrorKind::NotFound)
    }

    #[test]
    fn a_broken_pipe_anywhere_in_the_chain_is_seen() {
        let pipe = std::io::Error::from(std::io::ErrorKind::BrokenPipe);
        assert!(is_broken_pipe(
            &anyhow::Error::new(pipe).context("cannot write")
        ));
        assert!(!is_broken_pipe(&anyhow::Error::new(missing())));
    }
}
