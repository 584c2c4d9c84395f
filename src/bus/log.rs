//! A bus log (any format of [`crate::logs::any`]) as a bus: frames come from the log, as fast as they are taken, with
//! their recorded stamps; frames sent go to an output log, stamped with the time and
//! interface of the last frame read (the instant they were computed for). So the daemon's
//! loop runs over a recorded drive exactly as it would have run live.
//!
//! Reading is synchronous: fine for replays and tests, which have nothing else to do.

use std::io::{Seek, Write};

use super::{Bus, BusEvent, SendError, Stamps};
use crate::can::frame::{Frame, Timestamp};
use crate::logs::FrameSource;
use crate::logs::any::{LogFileWriter, LogFormat};
use crate::logs::error::LogError;

/// A log in, a log out.
pub struct LogBus<R, W: Write + Seek> {
    reader: R,
    writer: LogFileWriter<W>,
    name: String,
    last: Option<(Timestamp, String)>,
    error: Option<LogError>,
    write_error: Option<std::io::Error>,
    /// Frames read.
    pub frames_read: u64,
}

impl<R: FrameSource, W: Write + Seek + 'static> LogBus<R, W> {
    /// Reads `reader`, writes a candump log to `out`.
    pub fn new(reader: R, out: W) -> Self {
        Self::with_format(reader, out, LogFormat::Candump).expect("candump is written")
    }

    /// Reads `reader`, writes a log of `format` to `out`.
    pub fn with_format(reader: R, out: W, format: LogFormat) -> std::io::Result<Self> {
        Ok(LogBus {
            reader,
            writer: LogFileWriter::new(format, out)?,
            name: "log".into(),
            last: None,
            error: None,
            write_error: None,
            frames_read: 0,
        })
    }

    /// Flushes the output; the first read or write error, if any, ended the log early.
    pub fn finish(self) -> anyhow::Result<W> {
        if let Some(e) = self.error {
            return Err(e.into());
        }
        if let Some(e) = self.write_error {
            return Err(anyhow::Error::new(e).context("cannot write the output log"));
        }
        Ok(self.writer.finish()?)
    }
}

impl<R: FrameSource, W: Write + Seek> Bus for LogBus<R, W> {
    fn name(&self) -> &str {
        self.last.as_ref().map_or(&self.name, |(_, i)| i)
    }

    async fn recv(&mut self) -> BusEvent {
        self.next_event()
    }

    fn try_send(&mut self, frame: &Frame) -> Result<(), SendError> {
        LogBus::try_send(self, frame)
    }

    fn stamps(&self) -> Stamps {
        Stamps::Recorded
    }
}

impl<R: FrameSource, W: Write + Seek> LogBus<R, W> {
    /// The next frame of the log ([`Bus::recv`] without the future: a log never waits).
    pub fn next_event(&mut self) -> BusEvent {
        if self.error.is_some() || self.write_error.is_some() {
            return BusEvent::End;
        }
        match self.reader.next_frame() {
            Ok(Some(tf)) => {
                self.frames_read += 1;
                match &mut self.last {
                    Some((t, i)) if *i == tf.interface => *t = tf.timestamp,
                    _ => self.last = Some((tf.timestamp, tf.interface)),
                }
                BusEvent::Frame(tf.timestamp, tf.frame)
            }
            Ok(None) => BusEvent::End,
            Err(e) => {
                self.error = Some(e);
                BusEvent::End
            }
        }
    }

    /// Writes `frame` to the output log.
    pub fn try_send(&mut self, frame: &Frame) -> Result<(), SendError> {
        let (t, interface) = self
            .last
            .as_ref()
            .map_or((Timestamp(0), "log"), |(t, i)| (*t, i));
        match self.writer.write(t, interface, frame) {
            Ok(()) => Ok(()),
            Err(e) => {
                let err = SendError::Unavailable {
                    name: interface.to_owned(),
                    source: std::io::Error::new(e.kind(), e.to_string()),
                };
                self.write_error = Some(e);
                Err(err)
            }
        }
    }
}
