//! `sideslip replay`: the estimator pipeline over a candump log, writing the SIDESLIP
//! frames it would have sent, stamped with their reference frames' timestamps and
//! interface, as a candump log. Same code as the daemon, so the output is what the
//! daemon publishes for the same input frames, byte for byte.

use std::io::Write;
use std::path::Path;

use crate::can::Database;
use crate::can::candump::{LogReader, LogWriter};
use crate::estimator::output_frame::OutputEncoder;
use crate::estimator::{Model, Pipeline, SignalMap};

/// What a replay saw.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ReplayStats {
    /// Input frames read.
    pub frames: u64,
    /// Estimates written.
    pub estimates: u64,
    /// Estimates with VALID set.
    pub valid: u64,
    /// Input counts of the assembler.
    pub inputs: crate::estimator::assembler::InputCounts,
}

/// Replays `log` through `model` into `out` (candump format).
pub fn replay(
    log: &Path,
    model: Model,
    map: &SignalMap,
    db: &Database,
    output: &str,
    out: impl Write,
) -> anyhow::Result<ReplayStats> {
    let mut pipeline = Pipeline::new(model, map, db)?;
    let mut encoder = OutputEncoder::new(db, output)?;
    let mut reader = LogReader::open(log)?;
    let mut writer = LogWriter::new(out);
    let mut stats = ReplayStats::default();
    while let Some(tf) = reader.next_frame()? {
        stats.frames += 1;
        if let Some(e) = pipeline.push(tf.timestamp.0, &tf.frame) {
            stats.estimates += 1;
            stats.valid += u64::from(e.valid);
            writer.write(tf.timestamp, &tf.interface, &encoder.encode(&e))?;
        }
    }
    writer.finish()?;
    stats.inputs = pipeline.stage().assembler().counts();
    Ok(stats)
}
