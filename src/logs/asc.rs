//! Vector ASC logs (CANoe/CANalyzer's text format), read and written.
//!
//! ```text
//! date Mon Dec 14 23:43:05.120 2026
//! base hex  timestamps absolute
//! internal events logged
//! // version 9.0.0
//! Begin Triggerblock Mon Dec 14 23:43:05.120 2026
//!    0.000000 Start of measurement
//!    0.001000 1  130             Rx   d 8 01 02 03 04 05 06 07 08
//!    0.002000 1  18FEF100x       Rx   d 2 01 02
//!    0.003000 1  7DF             Rx   r 8
//!    0.004000 CANFD   1 Rx        1A0                                   1 0 9 12 01 … 0C
//!    0.005000 1  ErrorFrame
//! End TriggerBlock
//! ```
//!
//! Times are seconds after the `Begin Triggerblock` date (`timestamps absolute`) or after
//! the previous event (`relative`); the date has milliseconds, the times microseconds,
//! and both are read as integers, so a time survives to the microsecond. The date has
//! no zone: it is read and written as UTC. Channels are Vector's 1-based numbers; a
//! frame read from channel N is on interface `canN-1` (python-can's channel N − 1),
//! unless the file maps the number to a name with our comment `// sideslip channel N =
//! NAME`, which the writer puts before a channel's first frame (other tools skip
//! comments), so a candump log survives a round trip with its interface names.
//! An ASC error frame has no SocketCAN error class: it is read as an error frame with
//! class 0 and no data, and a SocketCAN error frame is written as `ErrorFrame` (its class
//! and data bytes are lost). Lines that are not frames (statistics, chip status, J1939,
//! comments) are skipped; a line that starts like a frame but is not one is an error
//! naming the line.
//!
//! Written by hand: the `blf_asc` crate reads ASC too, but reports no line numbers and
//! keeps times as f64 seconds since 1970 (0.24 µs steps).

use std::collections::HashMap;
use std::io::{self, BufRead, Write};
use std::path::{Path, PathBuf};

use super::channels::{self, ChannelNumbers};
use super::error::{LineError, LogError};
use super::{FrameSink, FrameSource};
use crate::can::frame::{CanId, Frame, FrameKind, TimedFrame, Timestamp};

fn bad(what: impl Into<String>) -> LineError {
    LineError { what: what.into() }
}

const NS_PER_MS: i64 = 1_000_000;

/// Seconds with up to 9 decimals as nanoseconds, without going through f64.
fn parse_seconds(s: &str) -> Option<i64> {
    let (int, frac) = s.split_once('.').unwrap_or((s, ""));
    // At most 9 digits of seconds (31 years): the sum with a date stays in i64.
    if int.is_empty() || int.len() > 9 || frac.len() > 9 {
        return None;
    }
    if !int.bytes().all(|c| c.is_ascii_digit()) || !frac.bytes().all(|c| c.is_ascii_digit()) {
        return None;
    }
    let mut ns: i64 = int.parse::<i64>().ok()? * 1_000_000_000;
    let mut scale = 100_000_000;
    for c in frac.bytes() {
        ns += i64::from(c - b'0') * scale;
        scale /= 10;
    }
    Some(ns)
}

/// Vector's date (`Mon Dec 14 11:43:05.120 pm 2026`, 12- or 24-hour, English or German
/// month names, as python-can reads it) as nanoseconds since 1970, UTC.
fn parse_date(s: &str) -> Option<i64> {
    let mut words: Vec<&str> = s.split_whitespace().collect();
    let month = |m: &str| -> Option<&'static str> {
        Some(match m {
            "Jan" => "01",
            "Feb" => "02",
            // Latin-1 "Mär" (CANoe on a German Windows) reads as "M\u{FFFD}r".
            "Mar" | "Mär" | "M\u{FFFD}r" => "03",
            "Apr" => "04",
            "May" | "Mai" => "05",
            "Jun" => "06",
            "Jul" => "07",
            "Aug" => "08",
            "Sep" => "09",
            "Oct" | "Okt" => "10",
            "Nov" => "11",
            "Dec" | "Dez" => "12",
            _ => return None,
        })
    };
    // The weekday is not needed (and may be localised).
    if month(words.first()?).is_none() {
        words.remove(0);
    }
    let m = month(words.first()?)?;
    let text = std::iter::once(m)
        .chain(words[1..].iter().copied())
        .collect::<Vec<_>>()
        .join(" ");
    for fmt in [
        "%m %d %I:%M:%S%.f %p %Y",
        "%m %d %I:%M:%S %p %Y",
        "%m %d %H:%M:%S%.f %Y",
        "%m %d %H:%M:%S %Y",
    ] {
        if let Ok(t) = chrono::NaiveDateTime::parse_from_str(&text, fmt) {
            return t.and_utc().timestamp_nanos_opt();
        }
    }
    None
}

/// The date line's text for `ns` since 1970 (UTC, milliseconds).
fn format_date(ns: i64) -> String {
    let t = chrono::DateTime::from_timestamp_nanos(ns);
    // 24-hour, as python-can 4 and CANoe write it.
    t.format("%a %b %d %H:%M:%S%.3f %Y").to_string()
}

/// Hex or decimal, as the `base` line says.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
enum Base {
    Hex,
    Dec,
}

impl Base {
    fn radix(self) -> u32 {
        match self {
            Base::Hex => 16,
            Base::Dec => 10,
        }
    }
}

/// Streams frames from an ASC log.
pub struct AscReader<R> {
    input: R,
    path: PathBuf,
    line_no: usize,
    buf: Vec<u8>,
    base: Base,
    relative: bool,
    /// The trigger block's start, ns since 1970.
    start_ns: i64,
    /// The previous event's time (relative timestamps), ns after the start.
    last_ns: i64,
    names: HashMap<u32, String>,
}

impl AscReader<io::BufReader<std::fs::File>> {
    /// Opens an ASC file.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, LogError> {
        let path = path.as_ref();
        Ok(AscReader::new(super::open_buffered(path)?, path))
    }
}

impl<R: BufRead> AscReader<R> {
    /// Reads from any buffered input; `path` names it in errors.
    pub fn new(input: R, path: impl AsRef<Path>) -> Self {
        AscReader {
            input,
            path: path.as_ref().to_owned(),
            line_no: 0,
            buf: Vec::new(),
            base: Base::Hex,
            relative: false,
            start_ns: 0,
            last_ns: 0,
            names: HashMap::new(),
        }
    }

    /// Lines read so far (the line of the last frame or error).
    pub fn line(&self) -> usize {
        self.line_no
    }

    /// The next frame, `Ok(None)` at end of input.
    pub fn next_frame(&mut self) -> Result<Option<TimedFrame>, LogError> {
        loop {
            self.buf.clear();
            let n = self
                .input
                .read_until(b'\n', &mut self.buf)
                .map_err(|source| LogError::Io {
                    path: self.path.clone(),
                    source,
                })?;
            if n == 0 {
                return Ok(None);
            }
            self.line_no += 1;
            // Windows tools write Latin-1 names and dates: not UTF-8, but the frames are
            // ASCII, so a lossy line reads the same.
            let buf = std::mem::take(&mut self.buf);
            let got = self.parse(String::from_utf8_lossy(&buf).trim());
            self.buf = buf;
            match got {
                Ok(Some(f)) => return Ok(Some(f)),
                Ok(None) => continue,
                Err(e) => {
                    return Err(LogError::Record {
                        path: self.path.clone(),
                        at: format!("line {}", self.line_no),
                        what: e.what,
                    });
                }
            }
        }
    }

    fn parse(&mut self, line: &str) -> Result<Option<TimedFrame>, LineError> {
        let mut words = line.split_whitespace();
        let Some(first) = words.next() else {
            return Ok(None);
        };
        if self.header_line(first, line, &mut words)? {
            return Ok(None);
        }
        if let Some(comment) = line.strip_prefix("//") {
            // `// sideslip channel N = NAME`
            if let Some(named) = channels::parse_comment(comment) {
                let (n, name) = named.map_err(bad)?;
                self.names.insert(n, name);
            }
            return Ok(None);
        }
        let Some(t_ns) = parse_seconds(first) else {
            // Header lines, `End TriggerBlock`, anything that is not an event.
            return Ok(None);
        };
        let Some(second) = words.next() else {
            return Ok(None);
        };
        let Some((frame, channel)) = self.event(second, words)? else {
            return Ok(None);
        };
        self.timed(t_ns, channel, frame).map(Some)
    }

    /// `date …`, `base …` and `Begin Triggerblock …`: true when `line` is one of them,
    /// its setting taken.
    fn header_line(
        &mut self,
        first: &str,
        line: &str,
        words: &mut std::str::SplitWhitespace<'_>,
    ) -> Result<bool, LineError> {
        let lower = first.to_ascii_lowercase();
        match lower.as_str() {
            "date" => {
                let rest = line[4..].trim();
                self.start_ns = parse_date(rest)
                    .ok_or_else(|| bad(format!("date `{rest}` is not a Vector ASC date")))?;
            }
            "base" => {
                self.base = match words.next().map(str::to_ascii_lowercase).as_deref() {
                    Some("hex") => Base::Hex,
                    Some("dec") => Base::Dec,
                    other => return Err(bad(format!("base {other:?}: expected hex or dec"))),
                };
                if words
                    .next()
                    .is_some_and(|w| w.eq_ignore_ascii_case("timestamps"))
                {
                    self.relative = words
                        .next()
                        .is_some_and(|w| w.eq_ignore_ascii_case("relative"));
                }
            }
            "begin" => {
                // `Begin Triggerblock <date>`: times count from this date.
                if words
                    .next()
                    .is_some_and(|w| w.eq_ignore_ascii_case("triggerblock"))
                {
                    let rest: Vec<&str> = words.collect();
                    if !rest.is_empty() {
                        let d = rest.join(" ");
                        self.start_ns = parse_date(&d).ok_or_else(|| {
                            bad(format!(
                                "Begin Triggerblock date `{d}` is not a Vector ASC date"
                            ))
                        })?;
                    }
                    self.last_ns = 0;
                }
            }
            _ => return Ok(false),
        }
        Ok(true)
    }

    /// The frame and channel of an event line after its time (`second` its next word);
    /// None for an event that is not a frame.
    fn event(
        &self,
        second: &str,
        mut words: std::str::SplitWhitespace<'_>,
    ) -> Result<Option<(Frame, u32)>, LineError> {
        Ok(Some(if second.eq_ignore_ascii_case("CANFD") {
            let mut w = words;
            let channel = channel_number(w.next())?;
            direction(w.next())?;
            let id_word = w
                .next()
                .ok_or_else(|| bad("CANFD line ends before the ID"))?;
            if id_word.eq_ignore_ascii_case("ErrorFrame") {
                (error_frame(), channel)
            } else {
                (self.fd_frame(id_word, &mut w)?, channel)
            }
        } else if second.bytes().all(|c| c.is_ascii_digit()) {
            let channel = channel_number(Some(second))?;
            let Some(third) = words.next() else {
                return Ok(None);
            };
            if third.eq_ignore_ascii_case("ErrorFrame") {
                (error_frame(), channel)
            } else {
                // A frame is `ID Rx|Tx d|r …`; other events on a channel (`Statistic:`,
                // `Status:`, …) are skipped.
                let mut w = words.clone();
                match w.next() {
                    Some(d) if d == "Rx" || d == "Tx" => {}
                    _ => return Ok(None),
                }
                let id = self.id(third)?;
                (self.classic_frame(id, &mut w)?, channel)
            }
        } else {
            return Ok(None);
        }))
    }

    /// The frame at its absolute time (a relative time adds to the last one), on its
    /// channel's interface.
    fn timed(&mut self, t_ns: i64, channel: u32, frame: Frame) -> Result<TimedFrame, LineError> {
        let at = if self.relative {
            self.last_ns = self
                .last_ns
                .checked_add(t_ns)
                .ok_or_else(|| bad("relative times add up beyond year 2262"))?;
            self.last_ns
        } else {
            t_ns
        };
        let timestamp = self
            .start_ns
            .checked_add(at)
            .ok_or_else(|| bad("time is beyond year 2262"))?;
        let interface = self
            .names
            .get(&channel)
            .cloned()
            .unwrap_or_else(|| channels::default_name(channel));
        Ok(TimedFrame {
            timestamp: Timestamp(timestamp),
            interface,
            frame,
        })
    }

    fn id(&self, word: &str) -> Result<CanId, LineError> {
        let (digits, extended) = match word.strip_suffix(['x', 'X']) {
            Some(d) => (d, true),
            None => (word, false),
        };
        let raw = u32::from_str_radix(digits, self.base.radix())
            .map_err(|_| bad(format!("ID `{word}` is not a number")))?;
        let id = if extended {
            CanId::extended(raw)
        } else {
            CanId::standard(raw)
        };
        id.ok_or_else(|| bad(format!("ID `{word}` is out of range")))
    }

    fn byte(&self, word: Option<&str>, k: usize) -> Result<u8, LineError> {
        let w = word.ok_or_else(|| bad(format!("data byte {k} is missing")))?;
        u8::from_str_radix(w, self.base.radix())
            .map_err(|_| bad(format!("data byte {k} `{w}` is not a byte")))
    }

    /// `d DLC BYTES…` or `r [DLC]` after the ID and direction.
    fn classic_frame<'a>(
        &self,
        id: CanId,
        w: &mut impl Iterator<Item = &'a str>,
    ) -> Result<Frame, LineError> {
        let kind = w.next().ok_or_else(|| bad("line ends before `d` or `r`"))?;
        let mut dlc_word = w.next();
        if matches!(kind, "r" | "R") && dlc_word.is_some_and(|d| u8::from_str_radix(d, 16).is_err())
        {
            // A remote frame without a DLC, then Vector's `Length = …` details.
            dlc_word = None;
        }
        let dlc = match dlc_word {
            Some(d) => u8::from_str_radix(d, 16)
                .ok()
                .filter(|d| *d <= 15)
                .ok_or_else(|| bad(format!("DLC `{d}` is not 0-F")))?,
            None => 0,
        };
        match kind {
            "r" | "R" => Frame::new_remote(id, dlc.min(8)).map_err(|e| bad(e.to_string())),
            "d" | "D" => {
                if dlc_word.is_none() {
                    return Err(bad("a data frame needs a DLC"));
                }
                let n = usize::from(dlc.min(8));
                let mut data = [0u8; 8];
                for (k, b) in data[..n].iter_mut().enumerate() {
                    *b = self.byte(w.next(), k)?;
                }
                let f = Frame::new(id, &data[..n]).map_err(|e| bad(e.to_string()))?;
                if dlc > 8 {
                    f.with_raw_dlc(dlc).map_err(|e| bad(e.to_string()))
                } else {
                    Ok(f)
                }
            }
            other => Err(bad(format!("`{other}`: expected d (data) or r (remote)"))),
        }
    }

    /// `ID [NAME] BRS ESI DLC LENGTH BYTES…` after `CANFD CH DIR`.
    fn fd_frame<'a>(
        &self,
        id_word: &str,
        w: &mut impl Iterator<Item = &'a str>,
    ) -> Result<Frame, LineError> {
        let id = self.id(id_word)?;
        let mut next = w
            .next()
            .ok_or_else(|| bad("CANFD line ends after the ID"))?;
        if !(next == "0" || next == "1") {
            // A symbolic name.
            next = w
                .next()
                .ok_or_else(|| bad("CANFD line ends after the name"))?;
        }
        let flag = |s: &str, what: &str| match s {
            "0" => Ok(false),
            "1" => Ok(true),
            _ => Err(bad(format!("{what} `{s}`: expected 0 or 1"))),
        };
        let brs = flag(next, "BRS")?;
        let esi = flag(
            w.next().ok_or_else(|| bad("CANFD line ends before ESI"))?,
            "ESI",
        )?;
        let dlc_word = w
            .next()
            .ok_or_else(|| bad("CANFD line ends before the DLC"))?;
        let dlc = u8::from_str_radix(dlc_word, 16)
            .ok()
            .filter(|d| *d <= 15)
            .ok_or_else(|| bad(format!("DLC `{dlc_word}` is not 0-F")))?;
        let len_word = w
            .next()
            .ok_or_else(|| bad("CANFD line ends before the length"))?;
        let len: usize = len_word
            .parse()
            .ok()
            .filter(|n| *n <= 64)
            .ok_or_else(|| bad(format!("data length `{len_word}` is not 0-64")))?;
        if len > 0 && crate::can::frame::FD_LENGTHS.get(usize::from(dlc)) != Some(&len) {
            return Err(bad(format!("DLC {dlc:X} does not give {len} bytes")));
        }
        let mut data = [0u8; 64];
        for (k, b) in data[..len].iter_mut().enumerate() {
            *b = self.byte(w.next(), k)?;
        }
        // Then duration, bit count and the message flags: RTR (0x10) without EDL
        // (0x1000) is a classic remote frame on an FD channel. (Other flags are not
        // trusted: files written by hand leave them 0 on FD frames.)
        let flags = w.nth(2).and_then(|f| u32::from_str_radix(f, 16).ok());
        if flags.is_some_and(|f| f & 0x1000 == 0 && f & 0x10 != 0) {
            return Frame::new_remote(id, dlc.min(8)).map_err(|e| bad(e.to_string()));
        }
        if len == 0 && dlc != 0 {
            return Err(bad(
                "a CAN FD remote frame does not exist (length 0, DLC not 0)",
            ));
        }
        if crate::can::frame::FD_LENGTHS.get(usize::from(dlc)) != Some(&len) {
            return Err(bad(format!("DLC {dlc:X} does not give {len} bytes")));
        }
        let flags = u8::from(brs) | (u8::from(esi) << 1);
        Frame::new_fd(id, flags, &data[..len]).map_err(|e| bad(e.to_string()))
    }
}

fn error_frame() -> Frame {
    Frame::new_error(0, &[]).expect("an empty error frame")
}

fn channel_number(word: Option<&str>) -> Result<u32, LineError> {
    let w = word.ok_or_else(|| bad("line ends before the channel"))?;
    w.parse::<u32>()
        .ok()
        .filter(|c| (1..=65535).contains(c))
        .ok_or_else(|| bad(format!("channel `{w}` is not 1-65535")))
}

fn direction(word: Option<&str>) -> Result<(), LineError> {
    match word {
        Some("Rx" | "Tx") => Ok(()),
        other => Err(bad(format!("direction {other:?}: expected Rx or Tx"))),
    }
}

impl<R: BufRead> Iterator for AscReader<R> {
    type Item = Result<TimedFrame, LogError>;
    fn next(&mut self) -> Option<Self::Item> {
        self.next_frame().transpose()
    }
}

/// Writes frames as an ASC log. Times are written relative to the first frame's
/// millisecond (the date's resolution), so every frame keeps its microsecond.
pub struct AscWriter<W: Write> {
    out: W,
    start_ns: Option<i64>,
    channels: ChannelNumbers,
    line: String,
}

impl<W: Write> AscWriter<W> {
    /// Wraps an output; the header is written with the first frame (or at `finish`).
    pub fn new(out: W) -> Self {
        AscWriter {
            out,
            start_ns: None,
            channels: ChannelNumbers::default(),
            line: String::with_capacity(160),
        }
    }

    fn header(&mut self, start_ns: i64) -> io::Result<()> {
        let date = format_date(start_ns);
        write!(
            self.out,
            "date {date}\nbase hex  timestamps absolute\ninternal events logged\n// version 9.0.0\nBegin Triggerblock {date}\n   0.000000 Start of measurement\n"
        )
    }

    /// Writes one frame.
    pub fn write(
        &mut self,
        timestamp: Timestamp,
        interface: &str,
        frame: &Frame,
    ) -> io::Result<()> {
        use std::fmt::Write as _;
        let start = match self.start_ns {
            Some(s) => s,
            None => {
                let s = timestamp.0.div_euclid(NS_PER_MS) * NS_PER_MS;
                self.header(s)?;
                self.start_ns = Some(s);
                s
            }
        };
        let (channel, named) = self.channels.number(interface);
        if let Some(comment) = named {
            writeln!(self.out, "// {comment}")?;
        }
        let dt = timestamp.0 - start;
        if dt < 0 {
            return Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                "ASC times cannot go before the first frame's millisecond",
            ));
        }
        // Microseconds, as Vector writes them.
        let us = (dt + 500) / 1000;
        let l = &mut self.line;
        l.clear();
        let _ = write!(l, "{:>4}.{:06} ", us / 1_000_000, us % 1_000_000);
        let id = match frame.id() {
            CanId::Standard(i) => format!("{i:X}"),
            CanId::Extended(i) => format!("{i:X}x"),
        };
        match (frame.kind(), frame.fd_flags()) {
            (FrameKind::Error, _) => {
                let _ = write!(l, "{channel}  ErrorFrame");
            }
            (FrameKind::Remote, _) => {
                let _ = write!(l, "{channel}  {id:<15} Rx   r {:x}", frame.len());
            }
            (FrameKind::Data, None) => {
                let dlc = frame.raw_dlc().unwrap_or(frame.len() as u8);
                let _ = write!(l, "{channel}  {id:<15} Rx   d {dlc:x}");
                for b in frame.data() {
                    let _ = write!(l, " {b:02X}");
                }
            }
            (FrameKind::Data, Some(flags)) => {
                let dlc = crate::can::frame::FD_LENGTHS
                    .iter()
                    .position(|n| *n == frame.len())
                    .expect("an FD frame has an FD length");
                let _ = write!(
                    l,
                    "CANFD {channel:>3} Rx   {id:>8}  {:>32} {} {} {dlc:x} {:>2}",
                    "",
                    flags & 1,
                    (flags >> 1) & 1,
                    frame.len()
                );
                for b in frame.data() {
                    let _ = write!(l, " {b:02X}");
                }
                // Duration, bit count, flags, CRC and bit timings: unknown.
                let _ = write!(
                    l,
                    " {:>8} {:>4} {:>8X} {:>8} {:>8} {:>8} {:>8} {:>8}",
                    0,
                    0,
                    0x1000
                        | if flags & 1 != 0 { 0x2000 } else { 0 }
                        | if flags & 2 != 0 { 0x4000 } else { 0 },
                    0,
                    0,
                    0,
                    0,
                    0
                );
            }
        }
        l.push('\n');
        self.out.write_all(l.as_bytes())
    }

    /// Writes the end of the trigger block, flushes and returns the output.
    pub fn finish(mut self) -> io::Result<W> {
        if self.start_ns.is_none() {
            self.header(0)?;
        }
        writeln!(self.out, "End TriggerBlock")?;
        self.out.flush()?;
        Ok(self.out)
    }
}

impl<R: BufRead> FrameSource for AscReader<R> {
    fn next_frame(&mut self) -> Result<Option<TimedFrame>, LogError> {
        AscReader::next_frame(self)
    }
}

impl<W: Write> FrameSink<W> for AscWriter<W> {
    fn write(&mut self, timestamp: Timestamp, interface: &str, frame: &Frame) -> io::Result<()> {
        AscWriter::write(self, timestamp, interface, frame)
    }

    fn finish(self: Box<Self>) -> io::Result<W> {
        AscWriter::finish(*self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn read(text: &str) -> Result<Vec<TimedFrame>, LogError> {
        AscReader::new(text.as_bytes(), "t.asc").collect()
    }

    #[test]
    fn reads_what_vector_and_python_can_write() {
        let text = "date Mon Dec 14 11:43:05.120 pm 2026\nbase hex  timestamps absolute\ninternal events logged\n// version 9.0.0\nBegin Triggerblock Mon Dec 14 11:43:05.120 pm 2026\n   0.000000 Start of measurement\n   0.001000 1  130             Rx   d 8 01 02 03 04 05 06 07 08\n   0.002001 2  18FEF100x       Tx   d 2 0A 0B\n   0.003000 1  7DF             Rx   r 8\n   0.003500 1  Statistic: D 0 R 0 XD 0 XR 0 E 0 O 0 B 0.00%\n   0.004000 CANFD   1 Rx        1A0  Name 1 0 9 12 01 02 03 04 05 06 07 08 09 0A 0B 0C 0 0 1000 0 0 0 0 0\n   0.005000 1  ErrorFrame\nEnd TriggerBlock\n";
        let f = read(text).unwrap();
        assert_eq!(f.len(), 5);
        let start = parse_date("Mon Dec 14 23:43:05.120 2026").unwrap();
        assert_eq!(
            start,
            parse_date("Mon Dec 14 11:43:05.120 pm 2026").unwrap()
        );
        assert_eq!(f[0].timestamp.0, start + 1_000_000);
        assert_eq!(f[0].interface, "can0");
        assert_eq!(f[0].frame.data(), &[1, 2, 3, 4, 5, 6, 7, 8]);
        assert_eq!(f[1].timestamp.0, start + 2_001_000);
        assert_eq!(f[1].interface, "can1");
        assert_eq!(f[1].frame.id(), CanId::extended(0x18FE_F100).unwrap());
        assert_eq!(f[2].frame.kind(), FrameKind::Remote);
        assert_eq!(f[2].frame.len(), 8);
        assert_eq!(f[3].frame.fd_flags(), Some(1));
        assert_eq!(f[3].frame.len(), 12);
        assert_eq!(f[4].frame.kind(), FrameKind::Error);
    }

    #[test]
    fn bad_lines_name_the_line_and_what_is_wrong() {
        let head = "date Mon Dec 14 11:43:05.120 pm 2026\nbase hex  timestamps absolute\n";
        for (line, want) in [
            ("0.1 1  130 Rx d 8 01 02\n", "data byte 2 is missing"),
            ("0.1 1  130 Rx d 2 01 ZZ\n", "data byte 1 `ZZ`"),
            ("0.1 1  900 Rx d 1 01\n", "out of range"),
            ("0.1 1  130 Rx q 1 01\n", "expected d (data) or r (remote)"),
            (
                "0.1 CANFD 1 Rx 130 1 0 9 11 01\n",
                "DLC 9 does not give 11 bytes",
            ),
            ("0.1 CANFD 1 Up 130 1 0 9 12 01\n", "expected Rx or Tx"),
        ] {
            let mut r =
                AscReader::new(format!("{head}0.0 1  1 Rx d 0\n{line}").as_bytes(), "t.asc")
                    .collect::<Vec<_>>()
                    .into_iter();
            let first = r.next().unwrap();
            assert!(first.is_ok(), "{line}: {first:?}");
            let e = r.next().unwrap().unwrap_err().to_string();
            assert!(
                e.starts_with("t.asc: line 4: ") && e.contains(want),
                "{line}: {e}"
            );
        }
    }

    #[test]
    fn a_latin1_german_date_reads() {
        let mut text =
            b"date Di M\xe4r 03 10:00:00.000 2026\nbase hex  timestamps absolute\n".to_vec();
        text.extend_from_slice(b"1.0 1  10 Rx d 1 FF\n");
        let f: Vec<_> = AscReader::new(&text[..], "de.asc")
            .collect::<Result<_, _>>()
            .unwrap();
        let start = parse_date("Tue Mar 03 10:00:00.000 2026").unwrap();
        assert_eq!(f[0].timestamp.0, start + 1_000_000_000);
    }

    #[test]
    fn relative_times_and_decimal_base() {
        let text = "date Mon Jan 05 01:00:00.000 am 2026\nbase dec  timestamps relative\n0.5 1  304 Rx d 2 255 16\n0.25 1  304 Rx d 1 7\n";
        let f = read(text).unwrap();
        let start = parse_date("Jan 05 01:00:00 2026").unwrap();
        assert_eq!(f[0].timestamp.0, start + 500_000_000);
        assert_eq!(f[1].timestamp.0, start + 750_000_000);
        assert_eq!(f[0].frame.id(), CanId::standard(304).unwrap());
        assert_eq!(f[0].frame.data(), &[255, 16]);
    }

    #[test]
    fn round_trips_frames_interfaces_and_microseconds() {
        let t0 = 1_765_755_785_123_456_000;
        let frames = vec![
            (
                t0,
                "vcan0",
                Frame::new(CanId::standard(0x130).unwrap(), &[1, 2, 3]).unwrap(),
            ),
            (
                t0 + 1_001_000,
                "can1",
                Frame::new(CanId::extended(0x1234_5678).unwrap(), &[]).unwrap(),
            ),
            (
                t0 + 2_000_000,
                "vcan0",
                Frame::new_remote(CanId::standard(0x7FF).unwrap(), 4).unwrap(),
            ),
            (
                t0 + 3_000_000,
                "vcan0",
                Frame::new_fd(CanId::standard(0x1A0).unwrap(), 1, &[9; 48]).unwrap(),
            ),
            (
                t0 + 4_000_000,
                "vcan0",
                Frame::new(CanId::standard(0x1).unwrap(), &[0; 8])
                    .unwrap()
                    .with_raw_dlc(12)
                    .unwrap(),
            ),
        ];
        let mut w = AscWriter::new(Vec::new());
        for (t, i, f) in &frames {
            w.write(Timestamp(*t), i, f).unwrap();
        }
        let text = String::from_utf8(w.finish().unwrap()).unwrap();
        let back = read(&text).unwrap();
        assert_eq!(back.len(), frames.len(), "{text}");
        for ((t, i, f), b) in frames.iter().zip(&back) {
            assert_eq!(
                (b.timestamp.0, b.interface.as_str(), &b.frame),
                (*t, *i, f),
                "{text}"
            );
        }
    }
}
