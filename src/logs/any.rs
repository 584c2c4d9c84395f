//! Bus logs of any supported format: chosen by content, the extension only a hint.
//!
//! Readers and writers: candump (`(1700000000.123456) vcan0 123#…`), Vector ASC, Vector
//! BLF (`LOGG`) and ASAM MDF 4 bus logging (`MDF     `, `UnFinMF `). A writer's format
//! comes from the output's extension: `.asc`, `.blf`, `.mf4`, else candump.

use std::fs::File;
use std::io::{self, BufReader, Read, Seek, Write};
use std::path::Path;

use super::asc::{AscReader, AscWriter};
use super::blf::BlfReader;
use super::blf::BlfWriter;
use super::candump::{LogReader, LogWriter};
use super::error::LogError;
use super::mf4::{Mf4Reader, Mf4Writer};
use super::{FrameSink, FrameSource};
use crate::can::frame::{Frame, TimedFrame, Timestamp};

/// A log format.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum LogFormat {
    /// Linux `candump -l`.
    Candump,
    /// Vector ASC (text).
    Asc,
    /// Vector BLF (binary).
    Blf,
    /// ASAM MDF 4 bus logging.
    Mf4,
}

impl LogFormat {
    /// The format's name in messages.
    pub fn name(self) -> &'static str {
        match self {
            LogFormat::Candump => "candump",
            LogFormat::Asc => "Vector ASC",
            LogFormat::Blf => "Vector BLF",
            LogFormat::Mf4 => "ASAM MDF 4",
        }
    }

    /// The format an output path asks for: ASC for `.asc`, BLF for `.blf`, MDF 4 for
    /// `.mf4`, else candump.
    pub fn for_output(path: &Path) -> LogFormat {
        match extension(path).as_deref() {
            Some("asc") => LogFormat::Asc,
            Some("blf") => LogFormat::Blf,
            Some("mf4") | Some("mdf") => LogFormat::Mf4,
            _ => LogFormat::Candump,
        }
    }
}

fn extension(path: &Path) -> Option<String> {
    path.extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
}

/// The format of `head` (the file's first bytes), `path`'s extension breaking a tie.
pub fn detect(head: &[u8], path: &Path) -> Option<LogFormat> {
    if head.starts_with(b"LOGG") {
        return Some(LogFormat::Blf);
    }
    if head.starts_with(b"MDF     ") || head.starts_with(b"UnFinMF ") {
        return Some(LogFormat::Mf4);
    }
    // Text: the first line that says something.
    let text = String::from_utf8_lossy(head);
    for line in text.lines().map(str::trim).filter(|l| !l.is_empty()) {
        let lower = line.to_ascii_lowercase();
        if line.starts_with('(') {
            return Some(LogFormat::Candump);
        }
        if lower.starts_with("date ")
            || lower.starts_with("base ")
            || lower.starts_with("begin triggerblock")
            || lower.contains("internal events logged")
        {
            return Some(LogFormat::Asc);
        }
        if line.starts_with("//") {
            // ASC comment, or candump's own lines that are skipped: go on.
            continue;
        }
        break;
    }
    match extension(path).as_deref() {
        Some("asc") => Some(LogFormat::Asc),
        Some("log") | Some("candump") => Some(LogFormat::Candump),
        Some("blf") => Some(LogFormat::Blf),
        Some("mf4") | Some("mdf") => Some(LogFormat::Mf4),
        _ => None,
    }
}

/// Frames from a log of any readable format.
pub enum LogFileReader {
    /// candump.
    Candump(LogReader<BufReader<File>>),
    /// ASC.
    Asc(AscReader<BufReader<File>>),
    /// BLF.
    Blf(BlfReader<BufReader<File>>),
    /// MDF 4.
    Mf4(Mf4Reader),
}

impl LogFileReader {
    /// Opens `path`, recognising its format by content.
    pub fn open(path: impl AsRef<Path>) -> Result<LogFileReader, LogError> {
        let path = path.as_ref();
        let io_err = |source| LogError::Io {
            path: path.to_owned(),
            source,
        };
        let mut f = File::open(path).map_err(io_err)?;
        let mut head = Vec::with_capacity(4096);
        (&mut f).take(4096).read_to_end(&mut head).map_err(io_err)?;
        drop(f);
        let format = detect(&head, path).ok_or_else(|| LogError::Record {
            path: path.to_owned(),
            at: "start".into(),
            what: "not a bus log this build reads (expected candump, Vector ASC or BLF, or ASAM MDF 4)".into(),
        })?;
        match format {
            LogFormat::Candump => Ok(LogFileReader::Candump(LogReader::open(path)?)),
            LogFormat::Asc => Ok(LogFileReader::Asc(AscReader::open(path)?)),
            LogFormat::Blf => Ok(LogFileReader::Blf(BlfReader::open(path)?)),
            LogFormat::Mf4 => Ok(LogFileReader::Mf4(Mf4Reader::open(path)?)),
        }
    }

    /// The format being read.
    pub fn format(&self) -> LogFormat {
        match self {
            LogFileReader::Candump(_) => LogFormat::Candump,
            LogFileReader::Asc(_) => LogFormat::Asc,
            LogFileReader::Blf(_) => LogFormat::Blf,
            LogFileReader::Mf4(_) => LogFormat::Mf4,
        }
    }

    /// The next frame, `Ok(None)` at the end.
    pub fn next_frame(&mut self) -> Result<Option<TimedFrame>, LogError> {
        match self {
            LogFileReader::Candump(r) => r.next_frame(),
            LogFileReader::Asc(r) => r.next_frame(),
            LogFileReader::Blf(r) => r.next_frame(),
            LogFileReader::Mf4(r) => r.next_frame(),
        }
    }
}

impl Iterator for LogFileReader {
    type Item = Result<TimedFrame, LogError>;
    fn next(&mut self) -> Option<Self::Item> {
        self.next_frame().transpose()
    }
}

/// Writes frames in a chosen format. The output must be able to seek (BLF completes
/// its header at the end); a pipe or terminal goes in a [`Stream`](super::Stream).
pub struct LogFileWriter<W: Write + Seek> {
    sink: Box<dyn FrameSink<W>>,
}

impl<W: Write + Seek + 'static> LogFileWriter<W> {
    /// A writer of `format` on `out`.
    pub fn new(format: LogFormat, out: W) -> io::Result<LogFileWriter<W>> {
        let sink: Box<dyn FrameSink<W>> = match format {
            LogFormat::Candump => Box::new(LogWriter::new(out)),
            LogFormat::Asc => Box::new(AscWriter::new(out)),
            LogFormat::Blf => Box::new(BlfWriter::new(out)?),
            LogFormat::Mf4 => Box::new(Mf4Writer::new(out)?),
        };
        Ok(LogFileWriter { sink })
    }
}

impl<W: Write + Seek> LogFileWriter<W> {
    /// Writes one frame.
    pub fn write(
        &mut self,
        timestamp: Timestamp,
        interface: &str,
        frame: &Frame,
    ) -> io::Result<()> {
        self.sink.write(timestamp, interface, frame)
    }

    /// Ends the log, flushes and returns the output.
    pub fn finish(self) -> io::Result<W> {
        self.sink.finish()
    }
}

impl FrameSource for LogFileReader {
    fn next_frame(&mut self) -> Result<Option<TimedFrame>, LogError> {
        LogFileReader::next_frame(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn detects_by_content_before_extension() {
        let p = |s: &str| Path::new(s).to_owned();
        assert_eq!(
            detect(b"(1.000000) vcan0 123#", &p("x.asc")),
            Some(LogFormat::Candump)
        );
        assert_eq!(
            detect(b"date Mon Dec 14 11:43:05.120 pm 2026\n", &p("x.log")),
            Some(LogFormat::Asc)
        );
        assert_eq!(
            detect(b"// version 9\nbase hex\n", &p("x")),
            Some(LogFormat::Asc)
        );
        assert_eq!(detect(b"LOGG\x90\0\0\0", &p("x.log")), Some(LogFormat::Blf));
        assert_eq!(
            detect(b"MDF     4.10    ", &p("x.log")),
            Some(LogFormat::Mf4)
        );
        assert_eq!(detect(b"", &p("x.asc")), Some(LogFormat::Asc));
        assert_eq!(detect(b"hello\n", &p("x.txt")), None);
        assert_eq!(LogFormat::for_output(&p("o.ASC")), LogFormat::Asc);
        assert_eq!(LogFormat::for_output(&p("o.log")), LogFormat::Candump);
    }

    #[test]
    fn a_short_mf4_and_unknown_files_are_refused_by_name() {
        let d = tempfile::tempdir().unwrap();
        let mf4 = d.path().join("drive.log");
        std::fs::write(&mf4, b"MDF     4.10    rest").unwrap();
        let e = LogFileReader::open(&mf4).err().unwrap().to_string();
        assert!(
            e.contains("drive.log: byte 0: shorter than an MDF identification block"),
            "{e}"
        );
        let txt = d.path().join("notes.txt");
        std::fs::write(&txt, b"hello\n").unwrap();
        let e = LogFileReader::open(&txt).err().unwrap().to_string();
        assert!(
            e.contains("notes.txt") && e.contains("not a bus log"),
            "{e}"
        );
    }
}
