//! One frame step: a received frame in, the output frame for it out (when it is a
//! reference frame). The daemon's loop and `sideslip replay` both run this, so what the
//! daemon publishes for some input frames is what a replay of them writes.
//!
//! Live stamps (kernel receive times, CLOCK_REALTIME) are cut to microseconds, candump's
//! resolution, so a capture of the inputs replays to the very same payloads, and mapped
//! onto a continuous clock across NTP steps; recorded stamps are used as they are.

use std::time::Instant;

use super::output_frame::OutputEncoder;
use super::pipeline::{Estimate, Pipeline};
use crate::bus::Stamps;
use crate::bus::stamp_clock::StampClock;
use crate::can::{Frame, Timestamp};

/// An estimate and the frame that carries it.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct Output {
    /// The estimate.
    pub estimate: Estimate,
    /// Its encoded frame.
    pub frame: Frame,
}

/// Pipeline, output encoder and the clock of live stamps.
#[derive(Clone, Debug)]
pub struct FrameStep {
    pipeline: Pipeline,
    encoder: OutputEncoder,
    clock: StampClock,
}

impl FrameStep {
    /// A step running `pipeline`, encoding with `encoder`.
    pub fn new(pipeline: Pipeline, encoder: OutputEncoder) -> FrameStep {
        FrameStep {
            pipeline,
            encoder,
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
        Some(Output {
            estimate,
            frame: self.encoder.encode(&estimate),
        })
    }

    /// Swaps in a new configuration: a new pipeline when `pipeline` is given (its state
    /// starts afresh), else the running one keeps its state; the output counter goes on
    /// either way.
    pub fn reconfigure(&mut self, pipeline: Option<Pipeline>, mut encoder: OutputEncoder) {
        if let Some(p) = pipeline {
            self.pipeline = p;
        }
        encoder.continue_from(&self.encoder);
        self.encoder = encoder;
    }

    /// The pipeline (assembler counts, features).
    pub fn pipeline(&self) -> &Pipeline {
        &self.pipeline
    }

    /// Clock steps seen in live stamps.
    pub fn clock_steps(&self) -> u64 {
        self.clock.steps
    }
}
