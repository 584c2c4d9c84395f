//! Bus log files: candump, Vector ASC, Vector BLF and ASAM MDF 4 bus logging, read as a
//! stream of timed frames ([`FrameSource`]) and written frame by frame ([`any`] picks the
//! format: by content when reading, by extension when writing). [`channels`] maps
//! interface names onto the numbered channels of the binary formats.

pub mod any;
pub mod asc;
pub mod blf;
pub mod candump;
pub mod channels;
pub mod error;
pub mod mf4;

use std::io::{self, Seek, Write};
use std::path::Path;

use crate::can::frame::{Frame, TimedFrame, Timestamp};
use error::LogError;

/// Anything frames are read from, one at a time.
pub trait FrameSource {
    /// The next frame, `Ok(None)` at the end.
    fn next_frame(&mut self) -> Result<Option<TimedFrame>, LogError>;
}

/// Anything frames are written to, one at a time, and then ended (the writer of a log
/// format); ending gives back the output `W`. Boxed, so a writer of any format can be
/// chosen at run time.
pub trait FrameSink<W> {
    /// Writes one frame.
    fn write(&mut self, timestamp: Timestamp, interface: &str, frame: &Frame) -> io::Result<()>;
    /// Ends the log, flushes and returns the output.
    fn finish(self: Box<Self>) -> io::Result<W>;
}

/// A log file opened for buffered reading (64 KiB), an error naming it otherwise.
pub fn open_buffered(path: &Path) -> Result<io::BufReader<std::fs::File>, LogError> {
    let f = std::fs::File::open(path).map_err(|source| LogError::Io {
        path: path.to_owned(),
        source,
    })?;
    Ok(io::BufReader::with_capacity(1 << 16, f))
}

/// The error of a writer whose format (`name`) completes its header at the end, given
/// an output that cannot seek.
pub(crate) fn unseekable(name: &str, e: io::Error) -> io::Error {
    io::Error::new(
        e.kind(),
        format!(
            "a {name} log is completed at its start when it ends, so it must be written to a file that can seek, not a pipe ({e})"
        ),
    )
}

/// An output that cannot seek (standard output, a `Vec`): the text formats are written
/// to it as they are; a format that must seek fails to start with a clear error.
pub struct Stream<W>(pub W);

impl<W> Stream<W> {
    /// The wrapped output.
    pub fn into_inner(self) -> W {
        self.0
    }
}

impl<W: Write> Write for Stream<W> {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.0.write(buf)
    }
    fn write_all(&mut self, buf: &[u8]) -> io::Result<()> {
        self.0.write_all(buf)
    }
    fn flush(&mut self) -> io::Result<()> {
        self.0.flush()
    }
}

impl<W> Seek for Stream<W> {
    fn seek(&mut self, _: io::SeekFrom) -> io::Result<u64> {
        Err(io::Error::new(
            io::ErrorKind::Unsupported,
            "the output is a stream, which cannot seek",
        ))
    }
}
