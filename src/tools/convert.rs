//! `sideslip convert IN OUT`: a bus log from one format to another, streamed frame by
//! frame (a log of any size in constant memory). The input's format is recognised by
//! its content; the output's by its extension (`.asc`, `.blf`, `.mf4`, else candump).

use std::path::Path;

use anyhow::Context;

use crate::cli::Summary;
use crate::cli::sideslip::ConvertArgs;
use crate::logs::any::{LogFileReader, LogFileWriter, LogFormat};
use crate::output::{AtomicFile, flush};

/// Converts `input` to `output`; returns the frames written. On a bad input record the
/// error names its position and how many frames came before it, and `output` is left
/// as it was (written to a temporary file, renamed only when complete).
pub fn convert(input: &Path, output: &Path) -> anyhow::Result<u64> {
    let mut reader = LogFileReader::open(input)?;
    let file = AtomicFile::create(output)?;
    let mut writer = LogFileWriter::new(LogFormat::for_output(output), file.writer()?)?;
    let mut n = 0u64;
    loop {
        let tf = match reader.next_frame() {
            Ok(Some(tf)) => tf,
            Ok(None) => break,
            Err(e) => {
                return Err(anyhow::Error::new(e).context(format!(
                    "{n} frames read before the error; {} not written",
                    output.display()
                )));
            }
        };
        writer
            .write(tf.timestamp, &tf.interface, &tf.frame)
            .with_context(|| format!("{}: write failed", output.display()))?;
        n += 1;
    }
    let mut inner = writer
        .finish()
        .with_context(|| format!("{}: write failed", output.display()))?;
    flush(&mut inner, output)?;
    drop(inner);
    file.commit()?;
    Ok(n)
}

/// `sideslip convert`: [`convert`] of the two files `args` name.
pub fn run(args: &ConvertArgs) -> anyhow::Result<Summary> {
    let n = convert(&args.input, &args.output)?;
    Ok(Summary::Stderr(format!(
        "{n} frames from {} to {}",
        args.input.display(),
        args.output.display()
    )))
}
