//! `sideslip replay`: the daemon's frame step over a bus log (a [`LogBus`]): every
//! output frame it would have sent (SIDESLIP, and GRIP after it when the profile names a
//! `grip_message`), stamped with its reference frame's timestamp and interface, as a bus
//! log of any format, in time order. The same step as the daemon, so the output is what the
//! daemon publishes for the same input frames, byte for byte.

use std::io::{BufWriter, Seek, Write};
use std::time::Instant;

use anyhow::Context;

use crate::bus::log::LogBus;
use crate::bus::{Bus, BusEvent};
use crate::can::Database;
use crate::car::Car;
use crate::cli::Summary;
use crate::cli::sideslip::ReplayArgs;
use crate::estimator::frame_step::FrameStep;
use crate::estimator::output_frame::{GripEncoder, OutputEncoder};
use crate::estimator::{Model, Pipeline};
use crate::logs::any::{LogFileReader, LogFormat};
use crate::logs::{FrameSource, Stream};
use crate::output::AtomicFile;

/// What a replay saw.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ReplayStats {
    /// Input frames read.
    pub frames: u64,
    /// Estimates written.
    pub estimates: u64,
    /// Estimates with VALID set.
    pub valid: u64,
    /// GRIP frames written (None: no `grip_message`).
    pub grip: Option<u64>,
    /// Input counts of the assembler.
    pub inputs: crate::estimator::assembler::InputCounts,
}

/// Replays the log `reader` through `pipeline` into `out` (a log of `format`),
/// encoding message `output` of `db`, and the grip estimate in message `grip` when
/// given.
pub fn replay<R: FrameSource, W: Write + Seek + 'static>(
    reader: R,
    pipeline: Pipeline,
    db: &Database,
    (output, grip): (&str, Option<&str>),
    out: W,
    format: LogFormat,
) -> anyhow::Result<(ReplayStats, W)> {
    let encoder = OutputEncoder::new(db, output)?;
    let grip = grip.map(|name| GripEncoder::new(db, name)).transpose()?;
    let mut stats = ReplayStats {
        grip: grip.as_ref().map(|_| 0),
        ..ReplayStats::default()
    };
    let mut step = FrameStep::new(pipeline, encoder, grip);
    let mut bus = LogBus::with_format(reader, out, format)?;
    let now = Instant::now(); // unused for recorded stamps
    loop {
        match bus.next_event() {
            BusEvent::Frame(ts, frame) => {
                if let Some(o) = step.step(bus.stamps(), ts, now, &frame) {
                    stats.estimates += 1;
                    stats.valid += u64::from(o.estimate.valid);
                    // A write error ends the log; finish() reports it.
                    let _ = bus.try_send(&o.frame);
                    if let (Some(f), Some(n)) = (&o.grip_frame, &mut stats.grip) {
                        *n += 1;
                        let _ = bus.try_send(f);
                    }
                }
            }
            BusEvent::End => break,
            _ => {}
        }
    }
    stats.frames = bus.frames_read;
    stats.inputs = step.pipeline().stage().assembler().counts();
    let out = bus.finish()?;
    Ok((stats, out))
}

impl std::fmt::Display for ReplayStats {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let c = &self.inputs;
        write!(
            f,
            "{} frames in, {} SIDESLIP frames out ({} valid){}; inputs: {} used, {} ignored, {} wrong length, {} CRC errors, {} counter errors, {} values invalid at the source, {} not available",
            self.frames,
            self.estimates,
            self.valid,
            self.grip
                .map_or(String::new(), |n| format!(", {n} GRIP frames")),
            c.accepted,
            c.ignored,
            c.wrong_length,
            c.crc_errors,
            c.counter_errors,
            c.source_invalid,
            c.not_available
        )
    }
}

/// `sideslip replay`: the car profile and model `args` name, the log through them, the
/// output frames to the file `out` (its format from its extension) or, for `-`, as a
/// candump log on standard output.
pub fn run(args: &ReplayArgs) -> anyhow::Result<Summary> {
    let car = Car::load(&args.config)?;
    for w in &car.warnings {
        eprintln!("sideslip: warning: {w}");
    }
    let model_path = args.model.as_deref().unwrap_or(&car.profile.model);
    let m = Model::load(model_path)?;
    let problems = car
        .profile
        .grip_problems(&car.path, Some(&car.db), Some((model_path, &m)));
    if !problems.is_empty() {
        anyhow::bail!("{}", problems.join("\n"));
    }
    let db = &car.db;
    let output = (
        car.profile.output_message.as_str(),
        car.profile.grip_message.as_deref(),
    );
    let pipeline = car.profile.pipeline(m, db)?;
    let reader = LogFileReader::open(&args.log)?;
    let stats = if args.out.as_os_str() == "-" {
        let stdout = std::io::stdout();
        let w = BufWriter::with_capacity(1 << 16, stdout.lock());
        let (stats, w) = replay(reader, pipeline, db, output, Stream(w), LogFormat::Candump)?;
        w.into_inner()
            .flush()
            .context("cannot write standard output")?;
        stats
    } else {
        let file = AtomicFile::create(&args.out)?;
        let format = LogFormat::for_output(&args.out);
        let (stats, _) = replay(reader, pipeline, db, output, file.writer()?, format)?;
        file.commit()?;
        stats
    };
    Ok(Summary::Stderr(stats.to_string()))
}
