//! candump log files (`candump -l` / `-L`), read and written.
//!
//! A line is `(1700000000.123456) vcan0 123#11223344`. The reader accepts everything
//! candump writes and canplayer reads: 6 or 9 (any 1 to 9) fractional digits, interface
//! names padded with spaces, a trailing ` R`/` T` direction flag, 8-digit extended IDs,
//! `R` remote frames with optional DLC, `##<flags>` CAN FD frames, error frames
//! (CAN_ERR_FLAG in the ID), `.` separators in the data and the `_<dlc>` raw-DLC suffix.
//! Lines that do not start with `(` (e.g. `DROPCOUNT`) are skipped. socketcan's
//! `dump::Reader` rejects several of these forms, so this parser is our own; it does not
//! allocate per line.

use std::io::{self, BufRead, Write};
use std::path::{Path, PathBuf};

use super::error::{LineError, LogError};
use super::{FrameSink, FrameSource};
use crate::can::frame::{CanId, Frame, FrameKind, TimedFrame, Timestamp};

/// SocketCAN's error-frame flag in the 32-bit ID word.
pub const CAN_ERR_FLAG: u32 = 0x2000_0000;

fn bad(what: impl Into<String>) -> LineError {
    LineError { what: what.into() }
}

/// One parsed log line, borrowing the interface name from the line.
#[derive(Debug, Clone, PartialEq)]
pub struct LogLine<'a> {
    /// Frame time.
    pub timestamp: Timestamp,
    /// Interface name.
    pub interface: &'a str,
    /// The frame.
    pub frame: Frame,
}

#[inline]
fn hex_val(c: u8) -> Option<u8> {
    match c {
        b'0'..=b'9' => Some(c - b'0'),
        b'a'..=b'f' => Some(c - b'a' + 10),
        b'A'..=b'F' => Some(c - b'A' + 10),
        _ => None,
    }
}

fn parse_timestamp(s: &str) -> Result<Timestamp, LineError> {
    let (sec, frac) = s
        .split_once('.')
        .ok_or_else(|| bad(format!("timestamp `{s}` has no fractional part")))?;
    if sec.is_empty() || !sec.bytes().all(|c| c.is_ascii_digit()) || sec.len() > 12 {
        return Err(bad(format!(
            "timestamp `{s}`: seconds must be decimal digits"
        )));
    }
    if frac.is_empty() || frac.len() > 9 || !frac.bytes().all(|c| c.is_ascii_digit()) {
        return Err(bad(format!(
            "timestamp `{s}`: fraction must be 1 to 9 decimal digits"
        )));
    }
    let mut secs: i64 = 0;
    for c in sec.bytes() {
        secs = secs * 10 + i64::from(c - b'0');
    }
    let mut nanos: i64 = 0;
    for c in frac.bytes() {
        nanos = nanos * 10 + i64::from(c - b'0');
    }
    nanos *= 10i64.pow(9 - frac.len() as u32);
    // Nanoseconds in an i64 reach the year 2262; beyond that is not a capture.
    secs.checked_mul(1_000_000_000)
        .and_then(|ns| ns.checked_add(nanos))
        .map(Timestamp)
        .ok_or_else(|| bad(format!("timestamp `{s}` is beyond the year 2262")))
}

/// Parses the `ID#DATA` part, as can-utils' `parse_canframe` does.
pub fn parse_frame(s: &str) -> Result<Frame, LineError> {
    let b = s.as_bytes();
    let hash = b
        .iter()
        .position(|&c| c == b'#')
        .ok_or_else(|| bad(format!("frame `{s}` has no `#`")))?;
    let id_str = &s[..hash];
    let (id, can_id, is_error) = parse_id(id_str)?;
    let rest = &b[hash + 1..];
    // Remote frame: `R`, optional DLC digit, optional `_<raw dlc>`.
    if let [b'R' | b'r', tail @ ..] = rest {
        let dlc = match tail {
            [] => 0,
            [d] | [d, b'_', _] if d.is_ascii_digit() && *d <= b'8' => d - b'0',
            _ => return Err(bad(format!("remote frame `{s}`: expected `R` or `R<0-8>`"))),
        };
        return Frame::new_remote(can_id, dlc).map_err(|e| bad(e.to_string()));
    }
    let (fd_flags, data_part) = match rest {
        [b'#', flags, tail @ ..] => (
            Some(
                hex_val(*flags)
                    .ok_or_else(|| bad(format!("CAN FD flags in `{s}` are not a hex digit")))?,
            ),
            tail,
        ),
        [b'#'] => return Err(bad(format!("CAN FD frame `{s}` lacks its flags digit"))),
        _ => (None, rest),
    };
    let (data, len, raw_dlc) = parse_data(s, data_part, fd_flags.is_none())?;
    let frame = if is_error {
        Frame::new_error(id & CanId::MAX_EXTENDED, &data[..len])
    } else {
        Frame::from_buffer(can_id, fd_flags, data, len)
    }
    .map_err(|e| bad(format!("frame `{s}`: {e}")))?;
    match raw_dlc {
        Some(d) if d >= 9 => frame.with_raw_dlc(d).map_err(|e| bad(e.to_string())),
        _ => Ok(frame),
    }
}

/// The ID before the `#`: its raw value, the identifier, and whether the error flag is set.
#[inline]
fn parse_id(id_str: &str) -> Result<(u32, CanId, bool), LineError> {
    let mut id: u32 = 0;
    for c in id_str.bytes() {
        id = (id << 4)
            | u32::from(hex_val(c).ok_or_else(|| bad(format!("CAN ID `{id_str}` is not hex")))?);
    }
    let (can_id, is_error) = match id_str.len() {
        3 => (
            CanId::standard(id)
                .ok_or_else(|| bad(format!("standard ID {id_str} exceeds 0x7FF")))?,
            false,
        ),
        8 if id & CAN_ERR_FLAG != 0 => (CanId::Extended(id & CanId::MAX_EXTENDED), true),
        8 => (
            CanId::extended(id & CanId::MAX_EXTENDED)
                .ok_or_else(|| bad(format!("extended ID {id_str} exceeds 29 bits")))?,
            false,
        ),
        n => {
            return Err(bad(format!(
                "CAN ID `{id_str}` has {n} hex digits; expected 3 (standard) or 8 (extended)"
            )));
        }
    };
    Ok((id, can_id, is_error))
}

/// The data bytes of frame `s` (`.` separators skipped) and, for a classic frame, its
/// raw DLC suffix `_<hex>`.
#[inline]
fn parse_data(
    s: &str,
    data_part: &[u8],
    classic: bool,
) -> Result<([u8; 64], usize, Option<u8>), LineError> {
    let mut data = [0u8; 64];
    let mut len = 0usize;
    let mut raw_dlc = None;
    let mut i = 0;
    while i < data_part.len() {
        let c = data_part[i];
        if c == b'.' {
            i += 1;
            continue;
        }
        if c == b'_' && classic {
            // `_<hex>`: raw DLC 9..F of an 8-byte classic frame.
            let d = data_part
                .get(i + 1)
                .and_then(|c| hex_val(*c))
                .filter(|_| i + 2 == data_part.len())
                .ok_or_else(|| {
                    bad(format!(
                        "raw DLC suffix in `{s}` must be `_` and one hex digit"
                    ))
                })?;
            if len != 8 {
                return Err(bad(format!("raw DLC suffix in `{s}` needs 8 data bytes")));
            }
            raw_dlc = Some(d);
            break;
        }
        let hi = hex_val(c);
        let lo = data_part.get(i + 1).and_then(|c| hex_val(*c));
        let (Some(hi), Some(lo)) = (hi, lo) else {
            return Err(bad(format!("data in `{s}` is not pairs of hex digits")));
        };
        if len == 64 {
            return Err(bad(format!("frame `{s}` has more than 64 data bytes")));
        }
        data[len] = (hi << 4) | lo;
        len += 1;
        i += 2;
    }
    Ok((data, len, raw_dlc))
}

/// Splits off the next run of non-blank bytes, skipping blanks before it.
#[inline]
fn next_field(s: &str) -> (&str, &str) {
    let b = s.as_bytes();
    let start = b
        .iter()
        .position(|c| !c.is_ascii_whitespace())
        .unwrap_or(b.len());
    let end = b[start..]
        .iter()
        .position(|c| c.is_ascii_whitespace())
        .map_or(b.len(), |n| start + n);
    (&s[start..end], &s[end..])
}

/// Parses one log line. `Ok(None)` for lines that carry no frame (not starting with `(`).
pub fn parse_line(line: &str) -> Result<Option<LogLine<'_>>, LineError> {
    let t = line.trim_start();
    let Some(after_paren) = t.strip_prefix('(') else {
        return Ok(None);
    };
    let close = after_paren
        .bytes()
        .position(|c| c == b')')
        .ok_or_else(|| bad("timestamp has no closing `)`"))?;
    let timestamp = parse_timestamp(&after_paren[..close])?;
    let (interface, rest) = next_field(&after_paren[close + 1..]);
    if interface.is_empty() {
        return Err(bad("missing interface name"));
    }
    let (frame_str, rest) = next_field(rest);
    if frame_str.is_empty() {
        return Err(bad("missing frame after interface"));
    }
    let (flag, rest) = next_field(rest);
    if !matches!(flag, "" | "R" | "T") {
        return Err(bad(format!("unexpected `{flag}` after the frame")));
    }
    let (extra, _) = next_field(rest);
    if !extra.is_empty() {
        return Err(bad(format!("unexpected `{extra}` at end of line")));
    }
    let frame = parse_frame(frame_str)?;
    Ok(Some(LogLine {
        timestamp,
        interface,
        frame,
    }))
}

/// Streams frames from a candump log.
pub struct LogReader<R> {
    input: R,
    path: PathBuf,
    line_no: usize,
    buf: String,
}

impl LogReader<io::BufReader<std::fs::File>> {
    /// Opens a log file.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, LogError> {
        let path = path.as_ref();
        Ok(LogReader::new(super::open_buffered(path)?, path))
    }
}

impl<R: BufRead> LogReader<R> {
    /// Reads from any buffered input; `path` names it in errors.
    pub fn new(input: R, path: impl AsRef<Path>) -> Self {
        LogReader {
            input,
            path: path.as_ref().to_owned(),
            line_no: 0,
            buf: String::new(),
        }
    }

    /// The next frame, `Ok(None)` at end of input.
    pub fn next_frame(&mut self) -> Result<Option<TimedFrame>, LogError> {
        loop {
            self.buf.clear();
            let n = self
                .input
                .read_line(&mut self.buf)
                .map_err(|source| LogError::Io {
                    path: self.path.clone(),
                    source,
                })?;
            if n == 0 {
                return Ok(None);
            }
            self.line_no += 1;
            match parse_line(&self.buf) {
                Ok(Some(l)) => {
                    return Ok(Some(TimedFrame {
                        timestamp: l.timestamp,
                        interface: l.interface.to_owned(),
                        frame: l.frame,
                    }));
                }
                Ok(None) => continue,
                Err(source) => {
                    return Err(LogError::Line {
                        path: self.path.clone(),
                        line: self.line_no,
                        source,
                    });
                }
            }
        }
    }
}

impl<R: BufRead> Iterator for LogReader<R> {
    type Item = Result<TimedFrame, LogError>;
    fn next(&mut self) -> Option<Self::Item> {
        self.next_frame().transpose()
    }
}

const HEX: &[u8; 16] = b"0123456789ABCDEF";

/// Formats the `ID#DATA` part as candump does.
pub fn format_frame(frame: &Frame, out: &mut String) {
    use std::fmt::Write as _;
    match frame.kind() {
        FrameKind::Error => {
            let _ = write!(out, "{:08X}#", frame.id().raw() | CAN_ERR_FLAG);
        }
        _ => {
            let _ = write!(out, "{}#", frame.id());
        }
    }
    if frame.kind() == FrameKind::Remote {
        out.push('R');
        if !frame.is_empty() {
            out.push(char::from(b'0' + frame.len() as u8));
        }
        return;
    }
    if let Some(flags) = frame.fd_flags() {
        out.push('#');
        out.push(char::from(HEX[usize::from(flags & 0xF)]));
    }
    for b in frame.data() {
        out.push(char::from(HEX[usize::from(b >> 4)]));
        out.push(char::from(HEX[usize::from(b & 0xF)]));
    }
    if let Some(d) = frame.raw_dlc() {
        out.push('_');
        out.push(char::from(HEX[usize::from(d)]));
    }
}

/// Formats a whole `candump -l` line (microsecond timestamps, as candump writes), with
/// a trailing newline.
pub fn format_line(timestamp: Timestamp, interface: &str, frame: &Frame, out: &mut String) {
    use std::fmt::Write as _;
    let secs = timestamp.0.div_euclid(1_000_000_000);
    let micros = timestamp.0.rem_euclid(1_000_000_000) / 1000;
    let _ = write!(out, "({secs}.{micros:06}) {interface} ");
    format_frame(frame, out);
    out.push('\n');
}

/// Writes frames as a candump log.
pub struct LogWriter<W: Write> {
    out: W,
    line: String,
}

impl<W: Write> LogWriter<W> {
    /// Wraps an output.
    pub fn new(out: W) -> Self {
        LogWriter {
            out,
            line: String::with_capacity(128),
        }
    }

    /// Writes one frame.
    pub fn write(
        &mut self,
        timestamp: Timestamp,
        interface: &str,
        frame: &Frame,
    ) -> io::Result<()> {
        self.line.clear();
        format_line(timestamp, interface, frame, &mut self.line);
        self.out.write_all(self.line.as_bytes())
    }

    /// Flushes and returns the output.
    pub fn finish(mut self) -> io::Result<W> {
        self.out.flush()?;
        Ok(self.out)
    }
}

impl<R: BufRead> FrameSource for LogReader<R> {
    fn next_frame(&mut self) -> Result<Option<TimedFrame>, LogError> {
        LogReader::next_frame(self)
    }
}

impl<W: Write> FrameSink<W> for LogWriter<W> {
    fn write(&mut self, timestamp: Timestamp, interface: &str, frame: &Frame) -> io::Result<()> {
        LogWriter::write(self, timestamp, interface, frame)
    }

    fn finish(self: Box<Self>) -> io::Result<W> {
        LogWriter::finish(*self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn one(line: &str) -> LogLine<'_> {
        parse_line(line).unwrap().unwrap()
    }

    #[test]
    fn classic_line() {
        let l = one("(1700000000.123456) vcan0 123#11223344\n");
        assert_eq!(l.timestamp, Timestamp(1_700_000_000_123_456_000));
        assert_eq!(l.interface, "vcan0");
        assert_eq!(l.frame.id(), CanId::Standard(0x123));
        assert_eq!(l.frame.data(), &[0x11, 0x22, 0x33, 0x44]);
    }

    #[test]
    fn nine_digits_padding_direction() {
        let l = one("(1700000000.123456789)  can1 12345678#DEADBEEF R");
        assert_eq!(l.timestamp, Timestamp(1_700_000_000_123_456_789));
        assert_eq!(l.interface, "can1");
        assert_eq!(l.frame.id(), CanId::Extended(0x1234_5678));
    }

    #[test]
    fn timestamps_beyond_i64_nanoseconds_are_refused() {
        // Found by the candump_log fuzz target: 12 digits of seconds overflowed.
        let e = parse_line("(999999999999.000000) vcan0 123#00").unwrap_err();
        assert!(e.to_string().contains("beyond the year 2262"), "{e}");
        assert!(parse_line("(9223372036.854775807) vcan0 123#00").is_ok());
        assert!(parse_line("(9223372036.854775808) vcan0 123#00").is_err());
    }

    #[test]
    fn remote_fd_error_rawdlc_dots() {
        let r = one("(1.000001) vcan0 123#R5").frame;
        assert_eq!((r.kind(), r.len()), (FrameKind::Remote, 5));
        let fd = one("(1.000001) vcan0 123##311223344556677889900AABB").frame;
        assert_eq!(fd.fd_flags(), Some(3));
        assert_eq!(fd.len(), 12);
        let e = one("(1.000001) vcan0 20000080#0000000000000000").frame;
        assert_eq!(e.kind(), FrameKind::Error);
        assert_eq!(e.id().raw(), 0x80);
        let d = one("(1.000001) vcan0 123#1122334455667788_C").frame;
        assert_eq!(d.raw_dlc(), Some(0xC));
        let dots = one("(1.000001) vcan0 123#11.22.33").frame;
        assert_eq!(dots.data(), &[0x11, 0x22, 0x33]);
        assert_eq!(one("(1.000001) vcan0 123#").frame.len(), 0);
    }

    #[test]
    fn skipped_and_rejected_lines() {
        assert_eq!(parse_line("DROPCOUNT: 3").unwrap(), None);
        assert_eq!(parse_line("").unwrap(), None);
        for bad_line in [
            "(1.5 vcan0 123#00",
            "(abc.1) vcan0 123#00",
            "(1.1234567890) vcan0 123#00",
            "(1.1) vcan0 1234#00",
            "(1.1) vcan0 800#00",
            "(1.1) vcan0 123#0",
            "(1.1) vcan0 123#001122334455667788",
            "(1.1) vcan0 123##",
            "(1.1) vcan0 123##1001122334455667788",
            "(1.1) vcan0 123#00 X",
            "(1.1) vcan0",
            "(1.1) vcan0 123#0011_C",
        ] {
            assert!(parse_line(bad_line).is_err(), "accepted {bad_line:?}");
        }
    }

    #[test]
    fn write_then_read_all_kinds() {
        let frames = [
            Frame::new(CanId::Standard(0x7FF), &[1, 2, 3]).unwrap(),
            Frame::new(CanId::Extended(0x1ABC_DEF0), &[]).unwrap(),
            Frame::new_remote(CanId::Standard(1), 8).unwrap(),
            Frame::new_fd(CanId::Standard(2), 1, &[0xAA; 64]).unwrap(),
            Frame::new_error(0x4, &[0, 4, 0, 0, 0, 0, 0, 0]).unwrap(),
            Frame::new(CanId::Standard(3), &[9; 8])
                .unwrap()
                .with_raw_dlc(15)
                .unwrap(),
        ];
        let mut w = LogWriter::new(Vec::new());
        for (i, f) in frames.iter().enumerate() {
            w.write(Timestamp(1_000_000_000 + i as i64 * 1000), "vcan0", f)
                .unwrap();
        }
        let bytes = w.finish().unwrap();
        let text = String::from_utf8(bytes).unwrap();
        assert!(text.starts_with("(1.000000) vcan0 7FF#010203\n"), "{text}");
        let back: Vec<_> = LogReader::new(text.as_bytes(), "mem")
            .map(|r| r.unwrap().frame)
            .collect();
        assert_eq!(back, frames);
    }

    #[test]
    fn reader_reports_line_numbers() {
        let text = "(1.000000) vcan0 123#00\nDROPCOUNT 1\n(1.000000) vcan0 12#00\n";
        let mut r = LogReader::new(text.as_bytes(), "x.log");
        assert!(r.next_frame().unwrap().is_some());
        let err = r.next_frame().unwrap_err().to_string();
        assert!(err.starts_with("x.log:3:"), "{err}");
    }
}
