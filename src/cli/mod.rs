//! The binaries' command lines: their clap types (whose doc comments are the help texts)
//! and what every binary does alike, the last word of a run and an error's one line.
//!
//! The commands take these types, not the other way round: [`crate::tools::run`] runs
//! `sideslip`'s subcommands from [`sideslip`]'s types, [`crate::sim::command::run`] runs
//! `sideslip-sim` from [`sim`]'s, so this layer imports neither. (The daemon's start on
//! SocketCAN, a few lines, is in [`sideslipd`].) The binaries only parse, call, print
//! and map errors to exit codes.

pub mod man;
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

    /// Prints it where it goes. A reader that has gone (`sideslip eval --json | head`)
    /// ends the output quietly: print! would panic on the broken pipe.
    pub fn print(&self) {
        use std::io::Write;
        let written = match self {
            Summary::Stdout(s) => std::io::stdout().lock().write_all(s.as_bytes()),
            Summary::Stderr(s) => writeln!(std::io::stderr().lock(), "{s}"),
        };
        if let Err(e) = written
            && e.kind() != std::io::ErrorKind::BrokenPipe
        {
            eprintln!("error: writing the output: {e}");
            std::process::exit(1);
        }
    }
}

/// An error and its causes on one line, `error: cause: root cause`, each text once: a
/// cause whose text the level above already shows (an error type whose message embeds
/// its source, as `{path}: {source}` does) is not repeated.
pub fn error_text(e: &anyhow::Error) -> String {
    chain_text(e.chain())
}

/// [`error_text`] of any chain of errors, outermost first.
pub fn chain_text<'a>(
    chain: impl IntoIterator<Item = &'a (dyn std::error::Error + 'static)>,
) -> String {
    let mut out = String::new();
    let mut shown = String::new();
    for (k, cause) in chain.into_iter().enumerate() {
        let text = cause.to_string();
        if k > 0 {
            if shown.contains(&text) {
                continue;
            }
            out.push_str(": ");
        }
        out.push_str(&text);
        shown = text;
    }
    out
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

    /// An error whose message embeds its source, as the library's `{path}: {source}` do.
    #[derive(Debug, thiserror::Error)]
    #[error("{path}: {source}")]
    struct Embeds {
        path: String,
        source: std::io::Error,
    }

    /// An error that names its source only through `source()`.
    #[derive(Debug, thiserror::Error)]
    #[error("cannot write output")]
    struct Wraps(#[source] std::io::Error);

    fn missing() -> std::io::Error {
        std::io::Error::from(std::io::ErrorKind::NotFound)
    }

    #[test]
    fn a_cause_the_message_embeds_is_printed_once() {
        let e = anyhow::Error::new(Embeds {
            path: "/nonexistent".into(),
            source: missing(),
        });
        let cause = missing().to_string();
        let text = error_text(&e);
        assert_eq!(text, format!("/nonexistent: {cause}"));
        assert_eq!(text.matches(&cause).count(), 1, "{text}");
        // Under context, and embedded twice over, still once.
        let e = anyhow::Error::new(Embeds {
            path: "outer".into(),
            source: std::io::Error::other(Embeds {
                path: "/x".into(),
                source: missing(),
            }),
        })
        .context("loading");
        let text = error_text(&e);
        assert_eq!(text, format!("loading: outer: /x: {cause}"));
    }

    #[test]
    fn the_library_s_missing_file_errors_name_the_cause_once() {
        // What `sideslip decode --dbc dbc/sideslip.dbc --log /nonexistent` and
        // `--dbc /nonexistent.dbc` print after `sideslip: error: `.
        let cause = std::io::Error::from_raw_os_error(2).to_string();
        assert!(cause.contains("os error 2"), "{cause}");
        let log = crate::logs::any::LogFileReader::open(std::path::Path::new("/nonexistent"))
            .err()
            .expect("no such log");
        let text = error_text(&log.into());
        assert_eq!(text, format!("/nonexistent: {cause}"));
        let dbc = crate::can::Database::load(std::path::Path::new("/nonexistent.dbc"))
            .expect_err("no such DBC");
        let text = error_text(&dbc.into());
        assert_eq!(text, format!("/nonexistent.dbc: cannot read DBC: {cause}"));
    }

    #[test]
    fn causes_not_in_the_message_are_all_printed_as_anyhow_does() {
        let e = anyhow::Error::new(Wraps(missing())).context("decoding");
        assert_eq!(error_text(&e), format!("{e:#}"));
        assert_eq!(
            error_text(&e),
            format!("decoding: cannot write output: {}", missing())
        );
        let e = anyhow::anyhow!("nothing to do");
        assert_eq!(error_text(&e), "nothing to do");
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
