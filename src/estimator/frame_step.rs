//! One frame step: a received frame in, the output frame for it out (when it is a
//! reference frame), and the GRIP frame too when the friction estimator updated (every
//! 50 ms) and a GRIP encoder is configured. The daemon's loop and `sideslip replay` both
//! run this, so what the daemon publishes for some input frames is what a replay of them
//! writes.
//!
//! Live stamps (kernel receive times, CLOCK_REALTIME) are cut to microseconds, candump's
//! resolution, so a capture of the inputs replays to the very same payloads, and mapped
//! onto a continuous clock across NTP steps; recorded stamps are used as they are.

use std::time::Instant;

use super::output_frame::{GripEncoder, OutputEncoder};
use super::pipeline::{Estimate, Pipeline};
use crate::bus::Stamps;
use crate::bus::stamp_clock::StampClock;
use crate::can::{Frame, Timestamp};

/// An estimate and the frames that carry it.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct Output {
    /// The estimate.
    pub estimate: Estimate,
    /// Its encoded frame.
    pub frame: Frame,
    /// The GRIP frame, when one is due: a GRIP encoder configured and the estimate's
    /// grip estimate fresh (sent after `frame`).
    pub grip_frame: Option<Frame>,
}

/// Pipeline, output encoders and the clock of live stamps.
#[derive(Clone, Debug)]
pub struct FrameStep {
    pipeline: Pipeline,
    encoder: OutputEncoder,
    grip: Option<GripEncoder>,
    clock: StampClock,
}

impl FrameStep {
    /// A step running `pipeline`, encoding with `encoder` and, when given, the grip
    /// estimate with `grip`.
    pub fn new(pipeline: Pipeline, encoder: OutputEncoder, grip: Option<GripEncoder>) -> FrameStep {
        FrameStep {
            pipeline,
            encoder,
            grip,
            clock: StampClock::default(),
        }
    }

    /// Takes one frame stamped `stamp` (of kind `stamps`), received at `received` on the
    /// monotonic clock.
    pub fn step(
        &mut self,
        stamps: Stamps,
        stamp: Timestamp,
        received: Instant,
        frame: &Frame,
    ) -> Option<Output> {
        let t = match stamps {
            Stamps::Live => Timestamp(self.clock.map(stamp.0 - stamp.0.rem_euclid(1000), received)),
            Stamps::Recorded => stamp,
        };
        let estimate = self.pipeline.push(t, frame)?;
        let grip_frame = match (&mut self.grip, &estimate.grip) {
            (Some(enc), Some(g)) if g.fresh => Some(enc.encode(g)),
            _ => None,
        };
        Some(Output {
            estimate,
            frame: self.encoder.encode(&estimate),
            grip_frame,
        })
    }

    /// Swaps in a new configuration: a new pipeline when `pipeline` is given (its state
    /// starts afresh), else the running one keeps its state; the output counters go on
    /// either way (GRIP's when GRIP was sent before and still is).
    pub fn reconfigure(
        &mut self,
        pipeline: Option<Pipeline>,
        mut encoder: OutputEncoder,
        mut grip: Option<GripEncoder>,
    ) {
        if let Some(p) = pipeline {
            self.pipeline = p;
        }
        encoder.continue_from(&self.encoder);
        self.encoder = encoder;
        if let (Some(new), Some(old)) = (&mut grip, &self.grip) {
            new.continue_from(old);
        }
        self.grip = grip;
    }

    /// The pipeline (assembler counts, features).
    pub fn pipeline(&self) -> &Pipeline {
        &self.pipeline
    }

    /// The pipeline, to restore what it learned before.
    pub fn pipeline_mut(&mut self) -> &mut Pipeline {
        &mut self.pipeline
    }

    /// Clock steps seen in live stamps.
    pub fn clock_steps(&self) -> u64 {
        self.clock.steps
    }
}
