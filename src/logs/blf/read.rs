//! Vector BLF logs (binary logging format), read as a stream.
//!
//! A file is a 144-byte header (`LOGG`, the measurement's start as a Windows
//! SYSTEMTIME, to the ms) and then objects (`LOBJ`): log containers, each holding a
//! zlib-compressed (or stored) run of inner objects, which may continue in the next
//! container. Read here: CAN messages (types 1 and 86), CAN FD messages (100, 101) and
//! CAN error frames (73); other objects are skipped. An object's time is 10 µs or 1 ns
//! units after the start, as its flags say. Channels are Vector's 1-based numbers, read
//! as interface `canN-1` (python-can's channel numbers).
//!
//! One container is held in memory at a time: a log of any size reads in a few MB. A
//! file that ends inside an object, an object or container too large to be real, a bad
//! compressed block or an inner object that does not fit its own size is an error naming
//! the byte (of the file, and within the container's data); the frames before it have
//! been returned.
//!
//! Written by hand: the `blf_asc` crate (read, not run, for this) loops forever on an
//! inner object whose size is 0 and allocates whatever size a damaged header claims, and
//! keeps times as f64 seconds since 1970.

use std::collections::HashMap;
use std::io::{self, Read};
use std::path::{Path, PathBuf};

use crate::can::frame::{CanId, FD_LENGTHS, Frame, TimedFrame, Timestamp};
use crate::logs::channels;
use crate::logs::error::LogError;

const FILE_HEADER: usize = 72;
/// The header as written: its fields and padding.
pub(super) const FILE_HEADER_SIZE: usize = 144;
const OBJ_BASE: usize = 16;
pub(super) const LOG_CONTAINER: u32 = 10;
pub(super) const CAN_MESSAGE: u32 = 1;
pub(super) const APP_TEXT: u32 = 65;
pub(super) const CAN_ERROR_EXT: u32 = 73;
const CAN_MESSAGE2: u32 = 86;
pub(super) const CAN_FD_MESSAGE: u32 = 100;
const CAN_FD_MESSAGE_64: u32 = 101;
pub(super) const CAN_MSG_EXT: u32 = 0x8000_0000;
pub(super) const REMOTE_FLAG: u8 = 0x80;
/// No container or object of a real logger comes near this; a damaged size would.
const MAX_OBJECT: usize = 64 << 20;

fn u16_at(b: &[u8], at: usize) -> Option<u16> {
    Some(u16::from_le_bytes(b.get(at..at + 2)?.try_into().ok()?))
}
fn u32_at(b: &[u8], at: usize) -> Option<u32> {
    Some(u32::from_le_bytes(b.get(at..at + 4)?.try_into().ok()?))
}
fn u64_at(b: &[u8], at: usize) -> Option<u64> {
    Some(u64::from_le_bytes(b.get(at..at + 8)?.try_into().ok()?))
}

/// A Windows SYSTEMTIME (year, month, weekday, day, hour, minute, second, ms) as ns
/// since 1970 (UTC); 0 for an all-zero time (no start recorded).
fn systemtime_ns(b: &[u8]) -> Option<i64> {
    let f = |k: usize| u16_at(b, 2 * k).map(u32::from);
    let (y, mo, d, h, mi, s, ms) = (f(0)?, f(1)?, f(3)?, f(4)?, f(5)?, f(6)?, f(7)?);
    if y == 0 {
        return Some(0);
    }
    let date = chrono::NaiveDate::from_ymd_opt(y as i32, mo, d)?;
    let t = date.and_hms_milli_opt(h, mi, s, ms)?;
    t.and_utc().timestamp_nanos_opt()
}

/// Streams frames from a BLF file.
pub struct BlfReader<R> {
    input: R,
    path: PathBuf,
    /// Bytes of the file consumed.
    offset: u64,
    start_ns: i64,
    /// The current container's data, and where in it the next object starts.
    data: Vec<u8>,
    pos: usize,
    /// File offset of the current container.
    container_at: u64,
    done: bool,
    /// Channel names from the log's comments.
    names: HashMap<u32, String>,
}

impl BlfReader<io::BufReader<std::fs::File>> {
    /// Opens a BLF file and reads its header.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, LogError> {
        let path = path.as_ref();
        BlfReader::new(crate::logs::open_buffered(path)?, path)
    }
}

impl<R: Read> BlfReader<R> {
    /// Reads the header from `input`; `path` names it in errors.
    pub fn new(input: R, path: impl AsRef<Path>) -> Result<Self, LogError> {
        let mut r = BlfReader {
            input,
            path: path.as_ref().to_owned(),
            offset: 0,
            start_ns: 0,
            data: Vec::new(),
            pos: 0,
            container_at: 0,
            done: false,
            names: HashMap::new(),
        };
        let mut head = [0u8; FILE_HEADER];
        if !r.fill(&mut head)? {
            return Err(r.bad(0, "empty file: expected a BLF header".into()));
        }
        if &head[0..4] != b"LOGG" {
            return Err(r.bad(0, "not a BLF file (no LOGG signature)".into()));
        }
        let header_size = u32_at(&head, 4).unwrap_or(0) as usize;
        if !(FILE_HEADER..=4096).contains(&header_size) {
            return Err(r.bad(4, format!("header size {header_size}: expected 72 to 4096")));
        }
        r.start_ns = systemtime_ns(&head[40..56])
            .ok_or_else(|| r.bad(40, "the start time is not a date".into()))?;
        let mut rest = vec![0u8; header_size - FILE_HEADER];
        if !r.fill(&mut rest)? {
            return Err(r.bad(r.offset, "the file ends inside its header".into()));
        }
        Ok(r)
    }

    fn bad(&self, at: u64, what: String) -> LogError {
        LogError::Record {
            path: self.path.clone(),
            at: format!("byte {at}"),
            what,
        }
    }

    fn bad_inner(&self, at: usize, what: String) -> LogError {
        LogError::Record {
            path: self.path.clone(),
            at: format!("byte {at} of the container at byte {}", self.container_at),
            what,
        }
    }

    /// Fills `buf`; false at a clean end of file before its first byte.
    fn fill(&mut self, buf: &mut [u8]) -> Result<bool, LogError> {
        let mut got = 0;
        while got < buf.len() {
            match self.input.read(&mut buf[got..]) {
                Ok(0) => break,
                Ok(n) => got += n,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(source) => {
                    return Err(LogError::Io {
                        path: self.path.clone(),
                        source,
                    });
                }
            }
        }
        self.offset += got as u64;
        if got == 0 && !buf.is_empty() {
            return Ok(false);
        }
        if got < buf.len() {
            return Err(self.bad(
                self.offset,
                format!(
                    "the file ends inside an object ({got} of {} bytes)",
                    buf.len()
                ),
            ));
        }
        Ok(true)
    }

    /// The next container's data appended to what is left of the last; false at the end.
    fn next_container(&mut self) -> Result<bool, LogError> {
        loop {
            let at = self.offset;
            let mut base = [0u8; OBJ_BASE];
            if !self.fill(&mut base)? {
                return Ok(false);
            }
            if &base[0..4] != b"LOBJ" {
                return Err(self.bad(at, "no LOBJ signature: expected an object".into()));
            }
            let size = u32_at(&base, 8).unwrap_or(0) as usize;
            let kind = u32_at(&base, 12).unwrap_or(0);
            if !(OBJ_BASE..=MAX_OBJECT).contains(&size) {
                return Err(self.bad(at + 8, format!("object size {size}: expected 16 to 64 MiB")));
            }
            let mut body = vec![0u8; size - OBJ_BASE];
            if !self.fill(&mut body)? && !body.is_empty() {
                return Err(self.bad(self.offset, "the file ends inside an object".into()));
            }
            // Objects are padded to 4 bytes (python-can pads by size % 4; both read).
            let pad = size % 4;
            if pad != 0 {
                let mut p = [0u8; 3];
                let n = self.input.read(&mut p[..pad]).unwrap_or(0);
                self.offset += n as u64;
            }
            if kind != LOG_CONTAINER {
                continue;
            }
            let method = u16_at(&body, 0)
                .ok_or_else(|| self.bad(at, "container header too short".into()))?;
            let raw_size = u32_at(&body, 8).unwrap_or(0) as usize;
            let payload = body.get(16..).unwrap_or(&[]);
            self.container_at = at;
            // Keep the unread tail of the last container: an object may span two.
            let tail = self.data.split_off(self.pos.min(self.data.len()));
            self.data = tail;
            self.pos = 0;
            match method {
                0 => self.data.extend_from_slice(payload),
                2 => {
                    if raw_size > MAX_OBJECT {
                        return Err(
                            self.bad(at, format!("container of {raw_size} bytes: too large"))
                        );
                    }
                    let mut z = flate2::read::ZlibDecoder::new(payload).take(MAX_OBJECT as u64);
                    z.read_to_end(&mut self.data)
                        .map_err(|e| self.bad(at, format!("bad compressed block: {e}")))?;
                }
                m => return Err(self.bad(at, format!("compression method {m}: expected 0 or 2"))),
            }
            return Ok(true);
        }
    }

    /// The next frame, `Ok(None)` at the end.
    pub fn next_frame(&mut self) -> Result<Option<TimedFrame>, LogError> {
        if self.done {
            return Ok(None);
        }
        loop {
            match self.inner()? {
                Some(Some(f)) => return Ok(Some(f)),
                Some(None) => continue,
                None => {
                    if !self.next_container()? {
                        self.done = true;
                        if self.pos < self.data.len()
                            && self.data[self.pos..].iter().any(|b| *b != 0)
                        {
                            return Err(
                                self.bad_inner(self.pos, "the log ends inside an object".into())
                            );
                        }
                        return Ok(None);
                    }
                }
            }
        }
    }

    /// The next inner object: Some(Some(frame)), Some(None) for an object that is not a
    /// frame, None when the container holds no whole object more.
    fn inner(&mut self) -> Result<Option<Option<TimedFrame>>, LogError> {
        let Some(head) = self.object_header()? else {
            return Ok(None);
        };
        let obj = &self.data[head.at..head.at + head.size];
        self.pos = head.at + head.size;
        let Some((t, body_at)) = self.object_time(&head, obj)? else {
            return Ok(Some(None));
        };
        let body = obj.get(body_at..).unwrap_or(&[]);
        if head.kind == APP_TEXT {
            note_channel_name(&mut self.names, body);
            return Ok(Some(None));
        }
        let Some((channel, frame)) = self.object_frame(&head, body)? else {
            return Ok(Some(None));
        };
        let channel = u32::from(channel);
        Ok(Some(Some(TimedFrame {
            timestamp: Timestamp(t),
            interface: self
                .names
                .get(&channel)
                .cloned()
                .unwrap_or_else(|| channels::default_name(channel)),
            frame,
        })))
    }

    /// The next inner object's header, None when the container holds no whole object
    /// more (one that continues in the next container is left at `pos`).
    fn object_header(&mut self) -> Result<Option<ObjectHeader>, LogError> {
        let d = &self.data;
        // Padding: the next object starts within 8 bytes.
        let Some(skip) = (0..8).find(|k| d.get(self.pos + k..self.pos + k + 4) == Some(b"LOBJ"))
        else {
            if self.pos + 8 > d.len() {
                return Ok(None);
            }
            return Err(self.bad_inner(self.pos, "no LOBJ signature: expected an object".into()));
        };
        let at = self.pos + skip;
        if at + OBJ_BASE > d.len() {
            return Ok(None);
        }
        let head = ObjectHeader {
            at,
            header_size: usize::from(u16_at(d, at + 4).unwrap_or(0)),
            version: u16_at(d, at + 6).unwrap_or(0),
            size: u32_at(d, at + 8).unwrap_or(0) as usize,
            kind: u32_at(d, at + 12).unwrap_or(0),
        };
        let size = head.size;
        if !(OBJ_BASE..=MAX_OBJECT).contains(&size) {
            return Err(
                self.bad_inner(at + 8, format!("object size {size}: expected 16 to 64 MiB"))
            );
        }
        if at + size > d.len() {
            // Continues in the next container.
            self.pos = at;
            return Ok(None);
        }
        Ok(Some(head))
    }

    /// An object's time (ns since 1970) and where its body starts; None for an object
    /// header version we do not read.
    fn object_time(
        &self,
        head: &ObjectHeader,
        obj: &[u8],
    ) -> Result<Option<(i64, usize)>, LogError> {
        let (flags, ts, body_at) = match head.version {
            1 => (u32_at(obj, 16), u64_at(obj, 24), 32),
            2 => (u32_at(obj, 16), u64_at(obj, 24), 40),
            _ => return Ok(None),
        };
        let body_at = body_at.max(head.header_size);
        let (Some(flags), Some(ts)) = (flags, ts) else {
            return Err(self.bad_inner(
                head.at,
                format!("object of {} bytes is shorter than its header", head.size),
            ));
        };
        let unit: i64 = if flags == 1 { 10_000 } else { 1 };
        let t = i64::try_from(ts)
            .ok()
            .and_then(|ts| ts.checked_mul(unit))
            .and_then(|ns| ns.checked_add(self.start_ns))
            .ok_or_else(|| self.bad_inner(head.at + 24, "time beyond year 2262".into()))?;
        Ok(Some((t, body_at)))
    }

    /// The (channel, frame) of a frame object, None for any other type.
    fn object_frame(
        &self,
        head: &ObjectHeader,
        body: &[u8],
    ) -> Result<Option<(u16, Frame)>, LogError> {
        Ok(Some(match head.kind {
            CAN_MESSAGE | CAN_MESSAGE2 => self.can_message(head, body)?,
            CAN_ERROR_EXT => self.can_error(head, body)?,
            CAN_FD_MESSAGE => self.can_fd_message(head, body)?,
            CAN_FD_MESSAGE_64 => self.can_fd_message_64(head, body)?,
            _ => return Ok(None),
        }))
    }

    /// Types 1 and 86: a classic CAN message.
    fn can_message(&self, head: &ObjectHeader, body: &[u8]) -> Result<(u16, Frame), LogError> {
        if body.len() < 16 {
            return Err(self.short(head, 16));
        }
        let frame_err = |e| self.frame_err(head, e);
        let channel = u16_at(body, 0).unwrap_or(0);
        let (fl, dlc) = (body[2], body[3]);
        let id = self.can_id(head, u32_at(body, 4).unwrap_or(0))?;
        let frame = if fl & REMOTE_FLAG != 0 {
            Frame::new_remote(id, dlc.min(8)).map_err(frame_err)?
        } else {
            let n = usize::from(dlc.min(8));
            let f = Frame::new(id, &body[8..8 + n]).map_err(frame_err)?;
            if dlc > 8 {
                f.with_raw_dlc(dlc.min(15)).map_err(frame_err)?
            } else {
                f
            }
        };
        Ok((channel, frame))
    }

    /// Type 73: a CAN error frame.
    fn can_error(&self, head: &ObjectHeader, body: &[u8]) -> Result<(u16, Frame), LogError> {
        if body.len() < 32 {
            return Err(self.short(head, 32));
        }
        let channel = u16_at(body, 0).unwrap_or(0);
        let dlc = usize::from(body[10].min(8));
        Ok((
            channel,
            Frame::new_error(0, &body[24..24 + dlc]).map_err(|e| self.frame_err(head, e))?,
        ))
    }

    /// Type 100: a CAN FD message (or a classic one logged as FD).
    fn can_fd_message(&self, head: &ObjectHeader, body: &[u8]) -> Result<(u16, Frame), LogError> {
        if body.len() < 84 {
            return Err(self.short(head, 84));
        }
        let frame_err = |e| self.frame_err(head, e);
        let channel = u16_at(body, 0).unwrap_or(0);
        let (fl, dlc) = (body[2], body[3]);
        let id = self.can_id(head, u32_at(body, 4).unwrap_or(0))?;
        let fd = body[13];
        let n = usize::from(body[14]).min(64);
        let frame = if fd & 1 == 0 {
            // A classic frame logged as an FD object.
            if fl & REMOTE_FLAG != 0 {
                Frame::new_remote(id, dlc.min(8)).map_err(frame_err)?
            } else {
                Frame::new(id, &body[20..20 + n.min(8)]).map_err(frame_err)?
            }
        } else {
            // The valid bytes, else the DLC's length (both at most the 64 stored).
            let len = if FD_LENGTHS.contains(&n) {
                n
            } else {
                FD_LENGTHS[usize::from(dlc.min(15))]
            };
            let flags = u8::from(fd & 2 != 0) | (u8::from(fd & 4 != 0) << 1);
            Frame::new_fd(id, flags, &body[20..20 + len]).map_err(frame_err)?
        };
        Ok((channel, frame))
    }

    /// Type 101: a CAN FD message, 64-byte layout.
    fn can_fd_message_64(
        &self,
        head: &ObjectHeader,
        body: &[u8],
    ) -> Result<(u16, Frame), LogError> {
        if body.len() < 40 {
            return Err(self.short(head, 40));
        }
        let frame_err = |e| self.frame_err(head, e);
        let channel = u16::from(body[0]);
        let n = usize::from(body[2]).min(64);
        let id = self.can_id(head, u32_at(body, 4).unwrap_or(0))?;
        let fd = u32_at(body, 12).unwrap_or(0);
        // CANoe leaves out data bytes at the end of the object (python-can's
        // issue 1905: 48 of 64 bytes stored); they read as 0, as python-can
        // reads them.
        let stored = body.get(40..).unwrap_or(&[]);
        let mut padded = [0u8; 64];
        padded[..n.min(stored.len())].copy_from_slice(&stored[..n.min(stored.len())]);
        let data = &padded[..n];
        let frame = if fd & 0x1000 == 0 {
            if fd & 0x10 != 0 {
                Frame::new_remote(id, body[1].min(8)).map_err(frame_err)?
            } else {
                Frame::new(id, &data[..n.min(8)]).map_err(frame_err)?
            }
        } else {
            let flags = u8::from(fd & 0x2000 != 0) | (u8::from(fd & 0x4000 != 0) << 1);
            Frame::new_fd(id, flags, data).map_err(frame_err)?
        };
        Ok((channel, frame))
    }

    /// A frame object too short for its frame.
    fn short(&self, head: &ObjectHeader, need: usize) -> LogError {
        let (kind, size) = (head.kind, head.size);
        self.bad_inner(
            head.at,
            format!(
                "object type {kind} of {size} bytes: its frame needs {need} bytes after the header"
            ),
        )
    }

    fn frame_err(&self, head: &ObjectHeader, e: crate::can::frame::FrameError) -> LogError {
        self.bad_inner(head.at, e.to_string())
    }

    /// A frame object's identifier: bit 31 flags an extended one.
    fn can_id(&self, head: &ObjectHeader, raw: u32) -> Result<CanId, LogError> {
        let ext = raw & CAN_MSG_EXT != 0;
        let v = raw & 0x1FFF_FFFF;
        if ext {
            CanId::extended(v)
        } else {
            CanId::standard(v)
        }
        .ok_or_else(|| self.bad_inner(head.at, format!("ID {v:X} is not a standard ID")))
    }
}

/// The base header of an inner object, and where it starts in the container's data.
struct ObjectHeader {
    at: usize,
    header_size: usize,
    version: u16,
    size: usize,
    kind: u32,
}

/// An application text may name a channel (ours: `sideslip channel N = NAME`).
fn note_channel_name(names: &mut HashMap<u32, String>, body: &[u8]) {
    let len = u32_at(body, 8).unwrap_or(0) as usize;
    if u32_at(body, 0) == Some(0)
        && let Some(text) = body.get(16..16 + len)
        && let Some(Ok((n, name))) = channels::parse_comment(&String::from_utf8_lossy(text))
    {
        names.insert(n, name);
    }
}

impl<R: Read> Iterator for BlfReader<R> {
    type Item = Result<TimedFrame, LogError>;
    fn next(&mut self) -> Option<Self::Item> {
        let r = self.next_frame().transpose();
        if matches!(r, Some(Err(_))) {
            // An error ends the stream: the reader cannot resynchronise.
            self.done = true;
        }
        r
    }
}
