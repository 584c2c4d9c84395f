//! Reads MDF 4 bus logs as a stream of frames.
//!
//! The block tree (HD → DG → CG → CN) is read when the file is opened; then each data
//! group is read through its own handle, one data block at a time (a DT block in 64 KiB
//! reads, a DZ block inflated whole, capped), and the frames of all groups are merged by
//! time. Sorted files (one channel group per data group, as asammdf writes them) and
//! unsorted ones (record IDs, as loggers write them) both read. Channel groups that
//! hold no frames (measured signals, other buses) are skipped.
//!
//! A frame structure's components are found by name (`CAN_DataFrame.ID`, …; a prefix
//! such as `CAN1.` before the structure's name is allowed) and read as bit fields of
//! any offset and width; `DataBytes` as a fixed byte array or as variable-length signal
//! data (an SD block, or a DL/DZ of them, read in step with the records). Times are the
//! master channel (float, or integer with a linear conversion, or a virtual master)
//! after the header's start, to the nanosecond. A file the logger did not finalise
//! (`UnFinMF `, last DT length not written) is read to its end.
//!
//! Errors name the byte (of the block, or of the record in the data), and the frames
//! before them have been returned.

use std::collections::{HashMap, VecDeque};
use std::io::{self, BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use super::{
    CC_IDENTITY, CC_LINEAR, CN_MASTER, CN_VIRTUAL_MASTER, DATA_FRAME, DT_BYTES, DT_FLOAT_BE,
    DT_FLOAT_LE, DT_INT_BE, DT_INT_LE, DT_UINT_BE, DT_UINT_LE, ERROR_FRAME, HEADER, ID_BLOCK,
    REMOTE_FRAME, SOCKETCAN_CLASS, f64_at, u16_at, u32_at, u64_at,
};
use crate::can::candump::LogError;
use crate::can::channels;
use crate::can::frame::{CanId, FD_LENGTHS, Frame, FrameError, TimedFrame, Timestamp};

/// No metadata block of a real file comes near this; a damaged length would.
const MAX_META: u64 = 16 << 20;
/// Largest inflated DZ block (asammdf writes 4 MiB, loggers less).
const MAX_DZ: u64 = 256 << 20;
/// Limits on chains, against loops in a damaged file.
const MAX_CHAIN: usize = 1 << 20;

trait ReadSeek: Read + Seek + Send {}
impl<T: Read + Seek + Send> ReadSeek for T {}

/// Where the bytes are: each data group reads through its own handle.
#[derive(Clone)]
enum Input {
    File(PathBuf),
    Memory(Arc<[u8]>),
}

impl Input {
    fn open(&self) -> io::Result<Box<dyn ReadSeek>> {
        Ok(match self {
            Input::File(p) => Box::new(std::fs::File::open(p)?),
            Input::Memory(b) => Box::new(io::Cursor::new(Arc::clone(b))),
        })
    }
}

/// Reads blocks and names the file in errors.
#[derive(Clone)]
struct Ctx {
    path: PathBuf,
    len: u64,
}

impl Ctx {
    fn bad(&self, at: u64, what: impl Into<String>) -> LogError {
        LogError::Record {
            path: self.path.clone(),
            at: format!("byte {at}"),
            what: what.into(),
        }
    }

    fn io(&self, source: io::Error) -> LogError {
        LogError::Io {
            path: self.path.clone(),
            source,
        }
    }

    /// A block's id, length and link count.
    fn header(&self, r: &mut dyn ReadSeek, at: u64) -> Result<([u8; 4], u64, u64), LogError> {
        if at < ID_BLOCK as u64 {
            return Err(self.bad(at, "a link into the identification block"));
        }
        if at + HEADER as u64 > self.len {
            return Err(self.bad(
                at,
                format!("a link beyond the file's end ({} bytes)", self.len),
            ));
        }
        let mut h = [0u8; HEADER];
        r.seek(SeekFrom::Start(at)).map_err(|e| self.io(e))?;
        r.read_exact(&mut h).map_err(|e| self.io(e))?;
        if &h[0..2] != b"##" {
            return Err(self.bad(at, "no block here (expected `##`)"));
        }
        let id: [u8; 4] = h[0..4].try_into().expect("4 bytes");
        let len = u64_at(&h, 8).unwrap_or(0);
        let links = u64_at(&h, 16).unwrap_or(0);
        if len < HEADER as u64 || links > (len - HEADER as u64) / 8 {
            return Err(self.bad(
                at,
                format!("block {} of length {len} with {links} links", name(&id)),
            ));
        }
        Ok((id, len, links))
    }

    /// A whole metadata block: id, links, data.
    fn block(&self, r: &mut dyn ReadSeek, at: u64) -> Result<Block, LogError> {
        let (id, len, links) = self.header(r, at)?;
        if len > MAX_META {
            return Err(self.bad(
                at,
                format!("block {} of {len} bytes: too large for its kind", name(&id)),
            ));
        }
        if at + len > self.len {
            return Err(self.bad(
                at,
                format!("the file ends inside block {} ({len} bytes)", name(&id)),
            ));
        }
        let mut body = vec![0u8; (len - HEADER as u64) as usize];
        r.read_exact(&mut body).map_err(|e| self.io(e))?;
        let n = links as usize * 8;
        let links = body[..n]
            .chunks_exact(8)
            .map(|c| u64::from_le_bytes(c.try_into().expect("8 bytes")))
            .collect();
        Ok(Block {
            at,
            id,
            links,
            data: body[n..].to_vec(),
        })
    }

    fn expect(&self, b: &Block, id: &[u8; 4], links: usize, data: usize) -> Result<(), LogError> {
        if &b.id != id {
            return Err(self.bad(
                b.at,
                format!("block {}: expected {}", name(&b.id), name(id)),
            ));
        }
        if b.links.len() < links || b.data.len() < data {
            return Err(self.bad(b.at, format!("block {} too short", name(id))));
        }
        Ok(())
    }

    /// The text of a TX or MD block (0: none).
    fn text(&self, r: &mut dyn ReadSeek, at: u64) -> Result<String, LogError> {
        if at == 0 {
            return Ok(String::new());
        }
        let b = self.block(r, at)?;
        if &b.id != b"##TX" && &b.id != b"##MD" {
            return Err(self.bad(
                at,
                format!("block {}: expected a text (TX or MD)", name(&b.id)),
            ));
        }
        let end = b.data.iter().position(|c| *c == 0).unwrap_or(b.data.len());
        Ok(String::from_utf8_lossy(&b.data[..end]).into_owned())
    }
}

fn name(id: &[u8; 4]) -> String {
    String::from_utf8_lossy(&id[2..]).into_owned()
}

struct Block {
    at: u64,
    id: [u8; 4],
    links: Vec<u64>,
    data: Vec<u8>,
}

/// A bit field of a record.
#[derive(Clone, Copy, Debug)]
struct Field {
    byte: usize,
    bit: u32,
    bits: u32,
    dtype: u8,
}

impl Field {
    fn end(&self) -> usize {
        self.byte + ((self.bit + self.bits) as usize).div_ceil(8)
    }

    fn uint(&self, rec: &[u8]) -> u64 {
        let n = ((self.bit + self.bits) as usize).div_ceil(8).min(8);
        let b = &rec[self.byte..self.byte + n];
        let mut v = 0u64;
        if self.dtype == DT_UINT_BE || self.dtype == DT_INT_BE {
            for x in b {
                v = (v << 8) | u64::from(*x);
            }
        } else {
            for x in b.iter().rev() {
                v = (v << 8) | u64::from(*x);
            }
        }
        let v = v >> self.bit;
        if self.bits >= 64 {
            v
        } else {
            v & ((1u64 << self.bits) - 1)
        }
    }

    fn float(&self, rec: &[u8]) -> f64 {
        let b = &rec[self.byte..];
        match (self.dtype, self.bits) {
            (DT_FLOAT_LE, 64) => f64::from_le_bytes(b[..8].try_into().expect("8")),
            (DT_FLOAT_BE, 64) => f64::from_be_bytes(b[..8].try_into().expect("8")),
            (DT_FLOAT_LE, 32) => f64::from(f32::from_le_bytes(b[..4].try_into().expect("4"))),
            (DT_FLOAT_BE, 32) => f64::from(f32::from_be_bytes(b[..4].try_into().expect("4"))),
            (DT_INT_LE | DT_INT_BE, n) => {
                let v = self.uint(rec);
                let shift = 64 - n.min(64);
                (((v << shift) as i64) >> shift) as f64
            }
            _ => self.uint(rec) as f64,
        }
    }
}

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Kind {
    Data,
    Remote,
    Error,
}

/// The master channel: seconds = a + b · raw (or record index, for a virtual master).
#[derive(Clone, Copy, Debug)]
enum Time {
    Stored { field: Field, a: f64, b: f64 },
    Virtual { a: f64, b: f64 },
}

/// Where DataBytes are.
#[derive(Clone, Copy, Debug)]
enum Bytes {
    Fixed(usize, usize),
    /// An 8-byte offset into the channel's signal data.
    Signal(Field),
}

/// How to read frames from one channel group's records.
struct Frames {
    kind: Kind,
    group: String,
    time: Time,
    bus: Option<Field>,
    id: Option<Field>,
    ide: Option<Field>,
    dlc: Option<Field>,
    len: Option<Field>,
    edl: Option<Field>,
    brs: Option<Field>,
    esi: Option<Field>,
    class: Option<Field>,
    data: Option<Bytes>,
    /// Signal data of a variable-length DataBytes, read in step with the records.
    signal: Option<DataStream>,
    names: HashMap<u32, String>,
    records: u64,
}

/// One channel group of a data group.
struct Group {
    record_id: u64,
    len: usize,
    vlsd: bool,
    frames: Option<Frames>,
}

/// The bytes of a data group's data blocks, in order.
struct DataStream {
    r: BufReader<Box<dyn ReadSeek>>,
    ctx: Ctx,
    pending: VecDeque<u64>,
    next_list: u64,
    chunk: Chunk,
    /// Bytes of the stream consumed.
    pos: u64,
    unfinished_dt: bool,
    /// The current block runs past the file's end: (block, its length).
    cut: Option<(u64, u64)>,
}

enum Chunk {
    None,
    File { at: u64, left: u64 },
    Memory { buf: Vec<u8>, at: usize },
}

impl DataStream {
    fn new(input: &Input, ctx: &Ctx, data: u64, unfinished_dt: bool) -> Result<Self, LogError> {
        let r = input.open().map_err(|e| ctx.io(e))?;
        let mut s = DataStream {
            r: BufReader::with_capacity(1 << 16, r),
            ctx: ctx.clone(),
            pending: VecDeque::new(),
            next_list: 0,
            chunk: Chunk::None,
            pos: 0,
            unfinished_dt,
            cut: None,
        };
        if data != 0 {
            let (id, _, _) = ctx.header(s.r.get_mut(), data)?;
            match &id {
                b"##DL" => s.next_list = data,
                b"##HL" => {
                    let hl = ctx.block(s.r.get_mut(), data)?;
                    ctx.expect(&hl, b"##HL", 1, 0)?;
                    s.next_list = hl.links[0];
                }
                _ => s.pending.push_back(data),
            }
        }
        Ok(s)
    }

    /// Opens the next data block; false when there is none.
    fn next_block(&mut self) -> Result<bool, LogError> {
        let ctx = self.ctx.clone();
        while self.pending.is_empty() {
            if self.next_list == 0 {
                return Ok(false);
            }
            let dl = ctx.block(self.r.get_mut(), self.next_list)?;
            ctx.expect(&dl, b"##DL", 1, 0)?;
            self.next_list = dl.links[0];
            self.pending
                .extend(dl.links[1..].iter().filter(|l| **l != 0));
            if self.pending.len() > MAX_CHAIN {
                return Err(ctx.bad(dl.at, "data list too long"));
            }
        }
        let at = self.pending.pop_front().expect("not empty");
        let (id, len, links) = ctx.header(self.r.get_mut(), at)?;
        let body = at + HEADER as u64 + 8 * links;
        match &id {
            b"##DT" | b"##SD" | b"##RD" | b"##DV" => {
                let mut end = at + len;
                let last = self.pending.is_empty() && self.next_list == 0;
                if self.unfinished_dt && last && len == HEADER as u64 {
                    end = ctx.len;
                }
                if body > ctx.len {
                    return Err(ctx.bad(
                        at,
                        format!("the file ends inside block {} ({len} bytes)", name(&id)),
                    ));
                }
                // A file cut short: its records up to the cut are read, then an error.
                self.cut = (end > ctx.len).then_some((at, len));
                self.r.seek(SeekFrom::Start(body)).map_err(|e| ctx.io(e))?;
                self.chunk = Chunk::File {
                    at: body,
                    left: end.min(ctx.len) - body,
                };
            }
            b"##DZ" => {
                let dz = ctx.block(self.r.get_mut(), at)?;
                ctx.expect(&dz, b"##DZ", 0, 24)?;
                let d = &dz.data;
                let (zip, param) = (d[2], u32_at(d, 4).unwrap_or(0) as usize);
                let (org, stored) = (u64_at(d, 8).unwrap_or(0), u64_at(d, 16).unwrap_or(0));
                if org > MAX_DZ {
                    return Err(
                        ctx.bad(at, format!("DZ block inflating to {org} bytes: too large"))
                    );
                }
                let packed = d
                    .get(24..24 + stored as usize)
                    .ok_or_else(|| ctx.bad(at, "DZ block shorter than its data length"))?;
                let mut buf = Vec::with_capacity(org as usize);
                flate2::read::ZlibDecoder::new(packed)
                    .take(org + 1)
                    .read_to_end(&mut buf)
                    .map_err(|e| ctx.bad(at, format!("bad compressed DZ block: {e}")))?;
                if buf.len() as u64 != org {
                    return Err(ctx.bad(
                        at,
                        format!(
                            "DZ block inflates to {} bytes, its header says {org}",
                            buf.len()
                        ),
                    ));
                }
                if zip == 1 && param > 0 {
                    buf = untranspose(&buf, param);
                } else if zip > 1 {
                    return Err(ctx.bad(
                        at,
                        format!(
                            "DZ zip type {zip}: expected 0 (deflate) or 1 (transposition + deflate)"
                        ),
                    ));
                }
                self.chunk = Chunk::Memory { buf, at: 0 };
            }
            _ => {
                return Err(ctx.bad(
                    at,
                    format!(
                        "block {}: expected a data block (DT, DZ, DL, HL)",
                        name(&id)
                    ),
                ));
            }
        }
        Ok(true)
    }

    /// Fills `out`; the bytes read (fewer only at the end of the data).
    fn read(&mut self, out: &mut [u8]) -> Result<usize, LogError> {
        let mut got = 0;
        while got < out.len() {
            match &mut self.chunk {
                Chunk::None => {
                    if !self.next_block()? {
                        break;
                    }
                }
                Chunk::File { at, left } => {
                    if *left == 0 {
                        if let Some((block, len)) = self.cut {
                            return Err(self.ctx.bad(
                                *at,
                                format!(
                                    "the file ends inside the DT block at byte {block} ({len} bytes)"
                                ),
                            ));
                        }
                        self.chunk = Chunk::None;
                        continue;
                    }
                    let n = (out.len() - got).min(*left as usize);
                    self.r
                        .read_exact(&mut out[got..got + n])
                        .map_err(|e| self.ctx.io(e))?;
                    *at += n as u64;
                    *left -= n as u64;
                    got += n;
                }
                Chunk::Memory { buf, at } => {
                    if *at == buf.len() {
                        self.chunk = Chunk::None;
                        continue;
                    }
                    let n = (out.len() - got).min(buf.len() - *at);
                    out[got..got + n].copy_from_slice(&buf[*at..*at + n]);
                    *at += n;
                    got += n;
                }
            }
        }
        self.pos += got as u64;
        Ok(got)
    }

    /// Skips `n` bytes; false if the data ends first.
    fn skip(&mut self, mut n: u64) -> Result<bool, LogError> {
        let mut buf = [0u8; 4096];
        while n > 0 {
            let k = n.min(buf.len() as u64) as usize;
            if self.read(&mut buf[..k])? < k {
                return Ok(false);
            }
            n -= k as u64;
        }
        Ok(true)
    }
}

/// Transposed data (`param` columns, stored column by column) back to rows; bytes past
/// the last whole row are stored as they are.
fn untranspose(buf: &[u8], param: usize) -> Vec<u8> {
    let rows = buf.len() / param;
    let mut out = vec![0u8; buf.len()];
    for c in 0..param {
        for r in 0..rows {
            out[r * param + c] = buf[c * rows + r];
        }
    }
    out[rows * param..].copy_from_slice(&buf[rows * param..]);
    out
}

/// The frames of one data group, in record order.
struct GroupCursor {
    data: DataStream,
    at: u64,
    rec_id_size: usize,
    groups: Vec<Group>,
    start_ns: i64,
    record: Vec<u8>,
}

impl GroupCursor {
    fn bad(&self, what: impl Into<String>) -> LogError {
        self.data.ctx.bad(
            self.data.pos,
            format!(
                "in the data of the data group at byte {}: {}",
                self.at,
                what.into()
            ),
        )
    }

    /// Reads exactly `n` bytes into the record buffer; false at a clean end before them.
    fn take(&mut self, n: usize, first: bool) -> Result<bool, LogError> {
        self.record.resize(n, 0);
        let got = self.data.read(&mut self.record[..n])?;
        if got == 0 && first {
            return Ok(false);
        }
        if got < n {
            return Err(self.bad(format!(
                "the data ends inside a record ({got} of {n} bytes)"
            )));
        }
        Ok(true)
    }

    fn next_frame(&mut self) -> Result<Option<TimedFrame>, LogError> {
        loop {
            let k = if self.rec_id_size == 0 {
                0
            } else {
                if !self.take(self.rec_id_size, true)? {
                    return Ok(None);
                }
                let mut id = 0u64;
                for b in self.record.iter().rev() {
                    id = (id << 8) | u64::from(*b);
                }
                self.groups
                    .iter()
                    .position(|g| g.record_id == id)
                    .ok_or_else(|| {
                        self.bad(format!(
                            "record ID {id} is not one of the data group's channel groups"
                        ))
                    })?
            };
            let first = self.rec_id_size == 0;
            if self.groups[k].vlsd {
                if !self.take(4, first)? {
                    return Ok(None);
                }
                let n = u32_at(&self.record, 0).unwrap_or(0);
                if !self.data.skip(u64::from(n))? {
                    return Err(self.bad("the data ends inside a variable-length record"));
                }
                continue;
            }
            let len = self.groups[k].len;
            if !self.take(len, first)? {
                return Ok(None);
            }
            if self.groups[k].frames.is_none() {
                continue;
            }
            let frame = self.frame(k)?;
            return Ok(Some(frame));
        }
    }

    fn frame(&mut self, k: usize) -> Result<TimedFrame, LogError> {
        let rec = std::mem::take(&mut self.record);
        let start_ns = self.start_ns;
        let r = self.decode(k, &rec, start_ns);
        self.record = rec;
        r
    }

    fn decode(&mut self, k: usize, rec: &[u8], start_ns: i64) -> Result<TimedFrame, LogError> {
        let pos = self.data.pos;
        let at = self.at;
        let ctx = self.data.ctx.clone();
        let g = &mut self.groups[k];
        let f = g.frames.as_mut().expect("a frame group");
        let (group, record) = (&f.group, f.records);
        f.records += 1;
        let bad = |what: String| {
            ctx.bad(
                pos,
                format!(
                    "in the data of the data group at byte {at}: {group} record {record}: {what}"
                ),
            )
        };
        let seconds = match f.time {
            Time::Stored { field, a, b } => a + b * field.float(rec),
            Time::Virtual { a, b } => a + b * record as f64,
        };
        let ns = (seconds * 1e9).round();
        if !ns.is_finite() || ns.abs() > 9.0e18 {
            return Err(bad(format!("time {seconds} s is not a time")));
        }
        let t = start_ns
            .checked_add(ns as i64)
            .ok_or_else(|| bad("time beyond year 2262".into()))?;
        let get = |fl: Option<Field>| fl.map(|x| x.uint(rec));
        let channel = get(f.bus).unwrap_or(1) as u32;
        let raw_id = get(f.id).unwrap_or(0) as u32;
        let ext = get(f.ide).map_or(raw_id & 0x8000_0000 != 0, |v| v != 0);
        let idv = raw_id & CanId::MAX_EXTENDED;
        let frame_err = |e: FrameError| bad(e.to_string());
        let dlc = get(f.dlc).map(|v| v as u8);
        let interface = f
            .names
            .get(&channel)
            .cloned()
            .unwrap_or_else(|| channels::default_name(channel));
        let id = || {
            if ext {
                CanId::extended(idv)
            } else {
                CanId::standard(idv)
            }
            .ok_or_else(|| bad(format!("ID {idv:X} is not a standard ID")))
        };
        let fd = get(f.edl).is_some_and(|v| v != 0);
        let frame = match f.kind {
            Kind::Remote => Frame::new_remote(id()?, dlc.unwrap_or(0).min(8)).map_err(frame_err)?,
            Kind::Data | Kind::Error => {
                let len = match (get(f.len), dlc) {
                    (Some(n), _) => n as usize,
                    (None, Some(d)) if fd => FD_LENGTHS[usize::from(d.min(15))],
                    (None, Some(d)) => usize::from(d.min(8)),
                    (None, None) => 0,
                };
                let mut buf = [0u8; 64];
                let n = if f.kind == Kind::Error {
                    len.min(8)
                } else {
                    len.min(64)
                };
                match f.data {
                    Some(Bytes::Fixed(byte, size)) => {
                        if n > size {
                            return Err(bad(format!("{n} data bytes, DataBytes holds {size}")));
                        }
                        buf[..n].copy_from_slice(&rec[byte..byte + n]);
                    }
                    Some(Bytes::Signal(field)) => {
                        let offset = field.uint(rec);
                        let s = f.signal.as_mut().expect("signal data for a signal field");
                        if offset < s.pos || !s.skip(offset - s.pos)? {
                            return Err(bad(format!(
                                "signal data offset {offset}: not after the last one read ({})",
                                s.pos
                            )));
                        }
                        let mut l = [0u8; 4];
                        if s.read(&mut l)? < 4 {
                            return Err(bad("the signal data ends".into()));
                        }
                        let size = u32::from_le_bytes(l) as usize;
                        let mut v = vec![0u8; size];
                        if s.read(&mut v)? < size {
                            return Err(bad("the signal data ends inside a value".into()));
                        }
                        if n > size {
                            return Err(bad(format!(
                                "{n} data bytes, the signal data holds {size}"
                            )));
                        }
                        buf[..n].copy_from_slice(&v[..n]);
                    }
                    None if n > 0 => {
                        return Err(bad("data bytes without a DataBytes component".into()));
                    }
                    None => {}
                }
                if f.kind == Kind::Error {
                    // Another tool's error frame has no SocketCAN class or details.
                    match get(f.class) {
                        Some(class) => {
                            Frame::new_error(class as u32, &buf[..n]).map_err(frame_err)?
                        }
                        None => Frame::new_error(0, &[]).map_err(frame_err)?,
                    }
                } else if fd {
                    let flags =
                        u8::from(get(f.brs) == Some(1)) | (u8::from(get(f.esi) == Some(1)) << 1);
                    Frame::new_fd(id()?, flags, &buf[..n]).map_err(frame_err)?
                } else {
                    let fr = Frame::new(id()?, &buf[..n]).map_err(frame_err)?;
                    match dlc {
                        Some(d @ 9..=15) if n == 8 => fr.with_raw_dlc(d).map_err(frame_err)?,
                        _ => fr,
                    }
                }
            }
        };
        Ok(TimedFrame {
            timestamp: Timestamp(t),
            interface,
            frame,
        })
    }
}

/// Streams the frames of an MDF 4 bus log, merged by time.
pub struct Mf4Reader {
    cursors: Vec<GroupCursor>,
    heads: Vec<Option<TimedFrame>>,
    primed: bool,
    done: bool,
    /// An error met while reading ahead, returned after the frame in hand.
    pending: Option<LogError>,
}

impl Mf4Reader {
    /// Opens an MDF 4 file.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, LogError> {
        let path = path.as_ref();
        let len = std::fs::metadata(path)
            .map_err(|source| LogError::Io {
                path: path.to_owned(),
                source,
            })?
            .len();
        Self::with_input(Input::File(path.to_owned()), path, len)
    }

    /// Reads an MDF 4 file held in memory; `path` names it in errors.
    pub fn from_bytes(bytes: &[u8], path: impl AsRef<Path>) -> Result<Self, LogError> {
        Self::with_input(
            Input::Memory(bytes.into()),
            path.as_ref(),
            bytes.len() as u64,
        )
    }

    fn with_input(input: Input, path: &Path, len: u64) -> Result<Self, LogError> {
        let ctx = Ctx {
            path: path.to_owned(),
            len,
        };
        let mut r = input.open().map_err(|e| ctx.io(e))?;
        let r = r.as_mut();
        let mut id = [0u8; ID_BLOCK];
        if len < ID_BLOCK as u64 {
            return Err(ctx.bad(0, "shorter than an MDF identification block (64 bytes)"));
        }
        r.read_exact(&mut id).map_err(|e| ctx.io(e))?;
        let unfinished = match &id[0..8] {
            b"MDF     " => false,
            b"UnFinMF " => true,
            _ => return Err(ctx.bad(0, "not an MDF file (expected `MDF     ` or `UnFinMF `)")),
        };
        let version = u16_at(&id, 28).unwrap_or(0);
        if version < 400 {
            return Err(ctx.bad(
                28,
                format!("MDF version {version}: only MDF 4 (4.00 and later) is read"),
            ));
        }
        let unfinished_dt = unfinished && u16_at(&id, 60).unwrap_or(0) & 4 != 0;
        let hd = ctx.block(r, ID_BLOCK as u64)?;
        ctx.expect(&hd, b"##HD", 6, 14)?;
        let mut start_ns = u64_at(&hd.data, 0).unwrap_or(0) as i64;
        let (tz, dst, flags) = (
            i64::from(u16_at(&hd.data, 8).unwrap_or(0) as i16),
            i64::from(u16_at(&hd.data, 10).unwrap_or(0) as i16),
            hd.data[12],
        );
        if flags & 1 != 0 && flags & 2 != 0 {
            // Local time with known offsets: to UTC.
            start_ns -= (tz + dst) * 60_000_000_000;
        }
        let mut cursors = Vec::new();
        let mut dg_at = hd.links[0];
        let mut seen = 0;
        while dg_at != 0 {
            seen += 1;
            if seen > MAX_CHAIN {
                return Err(ctx.bad(dg_at, "data group chain too long (a loop?)"));
            }
            let dg = ctx.block(r, dg_at)?;
            ctx.expect(&dg, b"##DG", 3, 1)?;
            let rec_id_size = usize::from(dg.data[0]);
            if ![0, 1, 2, 4, 8].contains(&rec_id_size) {
                return Err(ctx.bad(
                    dg_at,
                    format!("record ID size {rec_id_size}: expected 0, 1, 2, 4 or 8"),
                ));
            }
            let groups = read_groups(&ctx, r, &input, dg.links[1])?;
            if rec_id_size == 0 && groups.len() > 1 {
                return Err(ctx.bad(dg_at, "several channel groups without record IDs"));
            }
            if groups.iter().any(|g| g.frames.is_some()) {
                cursors.push(GroupCursor {
                    data: DataStream::new(&input, &ctx, dg.links[2], unfinished_dt)?,
                    at: dg_at,
                    rec_id_size,
                    groups,
                    start_ns,
                    record: Vec::with_capacity(128),
                });
            }
            dg_at = dg.links[0];
        }
        if cursors.is_empty() {
            return Err(ctx.bad(
                0,
                "no CAN bus logging in this MDF file (no CAN_DataFrame, CAN_RemoteFrame or CAN_ErrorFrame channel group): a measurement file of decoded signals is not a bus log",
            ));
        }
        Ok(Mf4Reader {
            pending: None,
            heads: Vec::new(),
            cursors,
            primed: false,
            done: false,
        })
    }

    /// The next frame in time order, `Ok(None)` at the end.
    pub fn next_frame(&mut self) -> Result<Option<TimedFrame>, LogError> {
        if self.done {
            return Ok(None);
        }
        if let Some(e) = self.pending.take() {
            self.done = true;
            return Err(e);
        }
        let r = self.merge();
        if r.is_err() {
            self.done = true;
        }
        r
    }

    fn merge(&mut self) -> Result<Option<TimedFrame>, LogError> {
        if !self.primed {
            self.primed = true;
            for c in &mut self.cursors {
                self.heads.push(c.next_frame()?);
            }
        }
        let Some(k) = (0..self.heads.len())
            .filter(|k| self.heads[*k].is_some())
            .min_by_key(|k| self.heads[*k].as_ref().map(|f| f.timestamp.0))
        else {
            return Ok(None);
        };
        let next = self.cursors[k].next_frame();
        let out = self.heads[k].take();
        match next {
            Ok(n) => self.heads[k] = n,
            Err(e) => {
                // The frame in hand first; the error on the next call.
                self.pending = Some(e);
            }
        }
        Ok(out)
    }
}

/// The channel groups of a data group, with the frame layout of those that hold frames.
fn read_groups(
    ctx: &Ctx,
    r: &mut dyn ReadSeek,
    input: &Input,
    first: u64,
) -> Result<Vec<Group>, LogError> {
    let mut out = Vec::new();
    let mut at = first;
    while at != 0 {
        if out.len() > MAX_CHAIN {
            return Err(ctx.bad(at, "channel group chain too long (a loop?)"));
        }
        let cg = ctx.block(r, at)?;
        ctx.expect(&cg, b"##CG", 6, 32)?;
        let d = &cg.data;
        let record_id = u64_at(d, 0).unwrap_or(0);
        let flags = u16_at(d, 16).unwrap_or(0);
        let len = u32_at(d, 24).unwrap_or(0) as usize + u32_at(d, 28).unwrap_or(0) as usize;
        let vlsd = flags & 1 != 0;
        let frames = if vlsd {
            None
        } else {
            frame_layout(ctx, r, input, &cg, len)?
        };
        out.push(Group {
            record_id,
            len,
            vlsd,
            frames,
        });
        at = cg.links[0];
    }
    Ok(out)
}

/// A channel read for its layout.
struct Channel {
    at: u64,
    name: String,
    kind: u8,
    sync: u8,
    field: Field,
    links: Vec<u64>,
}

fn channel(ctx: &Ctx, r: &mut dyn ReadSeek, at: u64) -> Result<Channel, LogError> {
    let cn = ctx.block(r, at)?;
    ctx.expect(&cn, b"##CN", 8, 16)?;
    let d = &cn.data;
    let field = Field {
        byte: u32_at(d, 4).unwrap_or(0) as usize,
        bit: u32::from(d[3]),
        bits: u32_at(d, 8).unwrap_or(0),
        dtype: d[2],
    };
    Ok(Channel {
        at,
        name: ctx.text(r, cn.links[2])?,
        kind: d[0],
        sync: d[1],
        field,
        links: cn.links,
    })
}

fn chain(ctx: &Ctx, r: &mut dyn ReadSeek, first: u64) -> Result<Vec<Channel>, LogError> {
    let mut out: Vec<Channel> = Vec::new();
    let mut at = first;
    while at != 0 {
        if out.len() > MAX_CHAIN {
            return Err(ctx.bad(at, "channel chain too long (a loop?)"));
        }
        let c = channel(ctx, r, at)?;
        at = c.links[0];
        out.push(c);
    }
    Ok(out)
}

/// `a + b·x` of a conversion (identity or linear); other conversions are refused.
fn linear(ctx: &Ctx, r: &mut dyn ReadSeek, at: u64, what: &str) -> Result<(f64, f64), LogError> {
    if at == 0 {
        return Ok((0.0, 1.0));
    }
    let cc = ctx.block(r, at)?;
    ctx.expect(&cc, b"##CC", 4, 24)?;
    match cc.data[0] {
        CC_IDENTITY => Ok((0.0, 1.0)),
        CC_LINEAR => Ok((
            f64_at(&cc.data, 24).unwrap_or(0.0),
            f64_at(&cc.data, 32).unwrap_or(1.0),
        )),
        t => Err(ctx.bad(
            at,
            format!("{what}: conversion type {t}; only identity and linear are read"),
        )),
    }
}

fn frame_layout(
    ctx: &Ctx,
    r: &mut dyn ReadSeek,
    input: &Input,
    cg: &Block,
    len: usize,
) -> Result<Option<Frames>, LogError> {
    let channels = chain(ctx, r, cg.links[1])?;
    let is = |n: &str, s: &str| n == s || n.ends_with(&format!(".{s}"));
    let Some((structure, kind)) = channels.iter().find_map(|c| {
        [
            (DATA_FRAME, Kind::Data),
            (REMOTE_FRAME, Kind::Remote),
            (ERROR_FRAME, Kind::Error),
        ]
        .into_iter()
        .find(|(s, _)| is(&c.name, s))
        .map(|(_, k)| (c, k))
    }) else {
        return Ok(None);
    };
    let group = structure.name.clone();
    let in_record = |c: &Channel| -> Result<Field, LogError> {
        if c.field.end() > len || c.field.bit > 7 || c.field.bits == 0 {
            return Err(ctx.bad(
                c.at,
                format!(
                    "{}: {} bits at byte {} bit {} do not fit the {len}-byte record",
                    c.name, c.field.bits, c.field.byte, c.field.bit
                ),
            ));
        }
        if c.field.dtype != DT_BYTES && c.field.bits > 64 {
            return Err(ctx.bad(
                c.at,
                format!("{}: {} bits: a number has at most 64", c.name, c.field.bits),
            ));
        }
        Ok(c.field)
    };
    let time = match channels
        .iter()
        .find(|c| (c.kind == CN_MASTER || c.kind == CN_VIRTUAL_MASTER) && c.sync == 1)
    {
        None => return Err(ctx.bad(cg.at, format!("channel group of {group}: no time channel"))),
        Some(c) => {
            let (a, b) = linear(ctx, r, c.links[4], &c.name)?;
            if c.kind == CN_VIRTUAL_MASTER {
                Time::Virtual { a, b }
            } else {
                let f = in_record(c)?;
                if ![
                    DT_UINT_LE,
                    DT_UINT_BE,
                    DT_INT_LE,
                    DT_INT_BE,
                    DT_FLOAT_LE,
                    DT_FLOAT_BE,
                ]
                .contains(&f.dtype)
                    || (matches!(f.dtype, DT_FLOAT_LE | DT_FLOAT_BE)
                        && f.bits != 32
                        && f.bits != 64)
                {
                    return Err(ctx.bad(
                        c.at,
                        format!("{}: data type {} is not a number", c.name, f.dtype),
                    ));
                }
                Time::Stored { field: f, a, b }
            }
        }
    };
    let parts = chain(ctx, r, structure.links[1])?;
    if parts.is_empty() {
        return Err(ctx.bad(
            structure.at,
            format!("{group} has no components (ID, DLC, DataBytes, …)"),
        ));
    }
    let mut f = Frames {
        kind,
        group: group.clone(),
        time,
        bus: None,
        id: None,
        ide: None,
        dlc: None,
        len: None,
        edl: None,
        brs: None,
        esi: None,
        class: None,
        data: None,
        signal: None,
        names: HashMap::new(),
        records: 0,
    };
    for p in &parts {
        let short = p.name.rsplit('.').next().unwrap_or(&p.name);
        let slot = match short {
            "BusChannel" => &mut f.bus,
            "ID" => &mut f.id,
            "IDE" => &mut f.ide,
            "DLC" => &mut f.dlc,
            "DataLength" => &mut f.len,
            "EDL" => &mut f.edl,
            "BRS" => &mut f.brs,
            "ESI" => &mut f.esi,
            s if s == SOCKETCAN_CLASS => &mut f.class,
            "DataBytes" => {
                if p.kind == 1 {
                    // Variable length: the record holds an offset into the signal data.
                    let field = in_record(p)?;
                    let sd = p.links[5];
                    if sd != 0 {
                        let (id, _, _) = ctx.header(r, sd)?;
                        if &id == b"##CG" {
                            return Err(ctx.bad(sd, format!("{}: signal data in a channel group (MDF 4.2 VLSD groups) is not read", p.name)));
                        }
                    }
                    f.data = Some(Bytes::Signal(field));
                    f.signal = Some(DataStream::new(input, ctx, sd, false)?);
                } else {
                    let field = in_record(p)?;
                    if field.dtype != DT_BYTES || field.bit != 0 || !field.bits.is_multiple_of(8) {
                        return Err(ctx.bad(p.at, format!("{}: expected a byte array", p.name)));
                    }
                    f.data = Some(Bytes::Fixed(field.byte, field.bits as usize / 8));
                }
                continue;
            }
            _ => continue,
        };
        let field = in_record(p)?;
        if !matches!(field.dtype, DT_UINT_LE | DT_UINT_BE) {
            return Err(ctx.bad(
                p.at,
                format!(
                    "{}: data type {}: expected an unsigned integer",
                    p.name, field.dtype
                ),
            ));
        }
        *slot = Some(field);
        // The names are written last: a file cut short (or never finalised) has
        // none, and its channels read as `canN-1`.
        if short == "BusChannel" && p.links[7] < ctx.len {
            for line in ctx.text(r, p.links[7])?.lines() {
                if let Some(Ok((n, name))) = channels::parse_comment(line) {
                    f.names.insert(n, name);
                }
            }
        }
    }
    if kind != Kind::Error && f.id.is_none() {
        return Err(ctx.bad(structure.at, format!("{group} has no ID component")));
    }
    Ok(Some(f))
}

impl Iterator for Mf4Reader {
    type Item = Result<TimedFrame, LogError>;
    fn next(&mut self) -> Option<Self::Item> {
        self.next_frame().transpose()
    }
}
