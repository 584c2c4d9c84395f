//! A [`SimSink`] that writes a bus log (candump, or ASC for `.asc`) and a truth CSV.

use std::fs::File;
use std::io::BufWriter;

use anyhow::Context;

use super::{SimSink, TruthRow};
use crate::can::frame::{Frame, Timestamp};
use crate::logs::any::{LogFileWriter, LogFormat};
use crate::output::{AtomicFile, flush};

/// Writes frames to a candump log and truth rows to CSV; either may be absent.
pub struct FileSink {
    interface: String,
    log: Option<(AtomicFile, LogFileWriter<BufWriter<File>>)>,
    truth: Option<(AtomicFile, csv::Writer<BufWriter<File>>)>,
    /// Frames written.
    pub frames: u64,
    /// Truth rows written.
    pub rows: u64,
}

impl FileSink {
    /// Opens the outputs; `interface` names the bus in the log lines.
    pub fn create(
        log: Option<&std::path::Path>,
        truth: Option<&std::path::Path>,
        interface: &str,
    ) -> anyhow::Result<FileSink> {
        let log = match log {
            Some(p) => {
                let f = AtomicFile::create(p)?;
                let w = LogFileWriter::new(LogFormat::for_output(p), f.writer()?)?;
                Some((f, w))
            }
            None => None,
        };
        let truth = match truth {
            Some(p) => {
                let f = AtomicFile::create(p)?;
                let w = csv::Writer::from_writer(f.writer()?);
                Some((f, w))
            }
            None => None,
        };
        Ok(FileSink {
            interface: interface.to_owned(),
            log,
            truth,
            frames: 0,
            rows: 0,
        })
    }

    /// Flushes both files and moves them into place.
    pub fn commit(self) -> anyhow::Result<()> {
        if let Some((f, w)) = self.log {
            let mut inner = w
                .finish()
                .with_context(|| format!("{}: write failed", f.path().display()))?;
            flush(&mut inner, f.path())?;
            drop(inner);
            f.commit()?;
        }
        if let Some((f, w)) = self.truth {
            let mut inner = w.into_inner().map_err(|e| {
                anyhow::anyhow!("{}: write failed: {}", f.path().display(), e.error())
            })?;
            flush(&mut inner, f.path())?;
            drop(inner);
            f.commit()?;
        }
        Ok(())
    }
}

impl SimSink for FileSink {
    fn frame(&mut self, timestamp: Timestamp, frame: &Frame) -> anyhow::Result<()> {
        if let Some((f, w)) = &mut self.log {
            w.write(timestamp, &self.interface, frame)
                .with_context(|| format!("{}: write failed", f.path().display()))?;
        }
        self.frames += 1;
        Ok(())
    }

    fn truth(&mut self, row: &TruthRow) -> anyhow::Result<()> {
        if let Some((f, w)) = &mut self.truth {
            w.serialize(row)
                .with_context(|| format!("{}: write failed", f.path().display()))?;
        }
        self.rows += 1;
        Ok(())
    }
}
