//! The block tree of an MDF 4 file and its data, read as streams: what the bus-log
//! reader ([`super::read`]) and the measurement-file reader ([`super::signals`]) share.
//!
//! The tree (HD → DG → CG → CN) is read when the file is opened; then each data group
//! is read through its own handle, one data block at a time (a DT block in 64 KiB
//! reads, a DZ block inflated whole, capped), and the records of all groups are merged
//! by time. Sorted files (one channel group per data group, as asammdf writes them) and
//! unsorted ones (record IDs, as loggers write them) both read. A channel group is read
//! through a [`Layout`] that its reader builds from the group's channels; groups
//! without one are skipped. A file the logger did not finalise (`UnFinMF `, last DT
//! length not written) is read to its end.

use std::collections::VecDeque;
use std::io::{self, BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use super::{
    CC_IDENTITY, CC_LINEAR, CN_MASTER, CN_VIRTUAL_MASTER, DT_FLOAT_BE, DT_FLOAT_LE, DT_INT_BE,
    DT_INT_LE, DT_UINT_BE, DT_UINT_LE, HEADER, ID_BLOCK, f64_at, u16_at, u32_at, u64_at,
};
use crate::logs::error::LogError;

/// Remembers the blocks of a chain: a block met twice is a loop in a damaged file.
#[derive(Default)]
pub(crate) struct Seen(std::collections::HashSet<u64>);

impl Seen {
    pub(crate) fn visit(&mut self, ctx: &Ctx, at: u64, chain: &str) -> Result<(), LogError> {
        if !self.0.insert(at) {
            return Err(ctx.bad(
                at,
                format!("the {chain} chain links back to this block (a loop)"),
            ));
        }
        Ok(())
    }
}

/// No metadata block of a real file comes near this; a damaged length would.
const MAX_META: u64 = 16 << 20;
/// Largest inflated DZ block (asammdf writes 4 MiB, loggers less).
const MAX_DZ: u64 = 256 << 20;
/// No record of a real channel group comes near this; a damaged size would.
const MAX_RECORD: usize = 1 << 20;
/// Limits on chains, against loops in a damaged file.
const MAX_CHAIN: usize = 1 << 20;

pub(crate) trait ReadSeek: Read + Seek + Send {}
impl<T: Read + Seek + Send> ReadSeek for T {}

/// Where the bytes are: each data group reads through its own handle.
#[derive(Clone)]
pub(crate) enum Input {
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
pub(crate) struct Ctx {
    pub(crate) path: PathBuf,
    pub(crate) len: u64,
}

impl Ctx {
    pub(crate) fn bad(&self, at: u64, what: impl Into<String>) -> LogError {
        LogError::Record {
            path: self.path.clone(),
            at: format!("byte {at}"),
            what: what.into(),
        }
    }

    pub(crate) fn io(&self, source: io::Error) -> LogError {
        LogError::Io {
            path: self.path.clone(),
            source,
        }
    }

    /// A block's id, length and link count.
    pub(crate) fn header(
        &self,
        r: &mut dyn ReadSeek,
        at: u64,
    ) -> Result<([u8; 4], u64, u64), LogError> {
        if at < ID_BLOCK as u64 {
            return Err(self.bad(at, "a link into the identification block"));
        }
        if at.saturating_add(HEADER as u64) > self.len {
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
    pub(crate) fn block(&self, r: &mut dyn ReadSeek, at: u64) -> Result<Block, LogError> {
        let (id, len, links) = self.header(r, at)?;
        if len > MAX_META {
            return Err(self.bad(
                at,
                format!("block {} of {len} bytes: too large for its kind", name(&id)),
            ));
        }
        if at.saturating_add(len) > self.len {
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

    pub(crate) fn expect(
        &self,
        b: &Block,
        id: &[u8; 4],
        links: usize,
        data: usize,
    ) -> Result<(), LogError> {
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
    pub(crate) fn text(&self, r: &mut dyn ReadSeek, at: u64) -> Result<String, LogError> {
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

pub(crate) struct Block {
    pub(crate) at: u64,
    pub(crate) id: [u8; 4],
    pub(crate) links: Vec<u64>,
    pub(crate) data: Vec<u8>,
}

/// A bit field of a record.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Field {
    pub(crate) byte: usize,
    pub(crate) bit: u32,
    pub(crate) bits: u32,
    pub(crate) dtype: u8,
}

impl Field {
    pub(crate) fn end(&self) -> usize {
        self.byte + (self.bit as usize + self.bits as usize).div_ceil(8)
    }

    pub(crate) fn uint(&self, rec: &[u8]) -> u64 {
        let n = (self.bit as usize + self.bits as usize).div_ceil(8).min(8);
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

    pub(crate) fn float(&self, rec: &[u8]) -> f64 {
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

/// The bytes of a data group's data blocks, in order.
pub(crate) struct DataStream {
    r: BufReader<Box<dyn ReadSeek>>,
    pub(crate) ctx: Ctx,
    pending: VecDeque<u64>,
    next_list: u64,
    chunk: Chunk,
    /// Bytes of the stream consumed.
    pub(crate) pos: u64,
    unfinished_dt: bool,
    /// The current block runs past the file's end: (block, its length).
    cut: Option<(u64, u64)>,
    lists: Seen,
}

enum Chunk {
    None,
    File { at: u64, left: u64 },
    Memory { buf: Vec<u8>, at: usize },
}

impl DataStream {
    pub(crate) fn new(
        input: &Input,
        ctx: &Ctx,
        data: u64,
        unfinished_dt: bool,
    ) -> Result<Self, LogError> {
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
            lists: Seen::default(),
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
            self.lists.visit(&ctx, self.next_list, "data list")?;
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
        let body = at.saturating_add(HEADER as u64 + 8 * links);
        match &id {
            b"##DT" | b"##SD" | b"##RD" | b"##DV" => {
                let mut end = at.saturating_add(len);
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
                // Deflate packs at most ~1032:1: a larger claim is not trusted up front.
                let mut buf = Vec::with_capacity(org.min(stored.saturating_mul(1032)) as usize);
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
    pub(crate) fn read(&mut self, out: &mut [u8]) -> Result<usize, LogError> {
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
    pub(crate) fn skip(&mut self, mut n: u64) -> Result<bool, LogError> {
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

/// The master channel: seconds = a + b · raw (or record index, for a virtual master).
#[derive(Clone, Copy, Debug)]
pub(crate) enum Time {
    Stored { field: Field, a: f64, b: f64 },
    Virtual { a: f64, b: f64 },
}

impl Time {
    /// The time of record number `record` as ns since 1970, given the file's start.
    pub(crate) fn ns(&self, rec: &[u8], record: u64, start_ns: i64) -> Result<i64, String> {
        let seconds = match *self {
            Time::Stored { field, a, b } => a + b * field.float(rec),
            Time::Virtual { a, b } => a + b * record as f64,
        };
        let ns = (seconds * 1e9).round();
        if !ns.is_finite() || ns.abs() > 9.0e18 {
            return Err(format!("time {seconds} s is not a time"));
        }
        start_ns
            .checked_add(ns as i64)
            .ok_or_else(|| "time beyond year 2262".to_owned())
    }

    /// The master channel of a channel group's channels.
    pub(crate) fn of(
        ctx: &Ctx,
        r: &mut dyn ReadSeek,
        channels: &[Channel],
        record_len: usize,
        group: &str,
        cg_at: u64,
    ) -> Result<Time, LogError> {
        let Some(c) = channels
            .iter()
            .find(|c| (c.kind == CN_MASTER || c.kind == CN_VIRTUAL_MASTER) && c.sync == 1)
        else {
            return Err(ctx.bad(cg_at, format!("channel group of {group}: no time channel")));
        };
        let (a, b) = linear(ctx, r, c.links[4], &c.name)?;
        if c.kind == CN_VIRTUAL_MASTER {
            return Ok(Time::Virtual { a, b });
        }
        let f = c.number(ctx, record_len)?;
        Ok(Time::Stored { field: f, a, b })
    }
}

/// How one channel group's records are read.
pub(crate) trait Layout {
    /// What a record gives.
    type Out;
    /// The group's name in errors.
    fn name(&self) -> &str;
    /// Decodes record number `record`; `bad` makes an error naming the record.
    fn decode(
        &mut self,
        rec: &[u8],
        record: u64,
        start_ns: i64,
        bad: &dyn Fn(String) -> LogError,
    ) -> Result<Self::Out, LogError>;
    /// The time of what a record gave, ns since 1970 (the merge order).
    fn time_ns(out: &Self::Out) -> i64;
}

/// Builds the layout of a channel group (None: the group is skipped).
pub(crate) type MakeLayout<'a, T> =
    dyn FnMut(&Ctx, &mut dyn ReadSeek, &Input, &Block, usize) -> Result<Option<T>, LogError> + 'a;

/// One channel group of a data group.
struct Group<T> {
    record_id: u64,
    len: usize,
    vlsd: bool,
    layout: Option<T>,
    records: u64,
}

/// The records of one data group, in order.
struct GroupCursor<T> {
    data: DataStream,
    at: u64,
    rec_id_size: usize,
    groups: Vec<Group<T>>,
    start_ns: i64,
    record: Vec<u8>,
}

impl<T: Layout> GroupCursor<T> {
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

    fn next(&mut self) -> Result<Option<T::Out>, LogError> {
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
            let (pos, at, start_ns) = (self.data.pos, self.at, self.start_ns);
            let ctx = &self.data.ctx;
            let g = &mut self.groups[k];
            let record = g.records;
            g.records += 1;
            let Some(layout) = g.layout.as_mut() else {
                continue;
            };
            let name = layout.name().to_owned();
            let bad = |what: String| {
                ctx.bad(
                    pos,
                    format!(
                        "in the data of the data group at byte {at}: {name} record {record}: {what}"
                    ),
                )
            };
            return layout
                .decode(&self.record, record, start_ns, &bad)
                .map(Some);
        }
    }
}

/// The records of every data group of a file, merged by time.
pub(crate) struct Merged<T: Layout> {
    cursors: Vec<GroupCursor<T>>,
    heads: Vec<Option<T::Out>>,
    primed: bool,
    done: bool,
    /// An error met while reading ahead, returned after the record in hand.
    pending: Option<LogError>,
}

impl<T: Layout> Merged<T> {
    /// Opens `path` (its length `len`); `make` builds each channel group's layout. No
    /// group with a layout is an error `empty` describes.
    pub(crate) fn open(
        input: Input,
        path: &Path,
        len: u64,
        make: &mut MakeLayout<'_, T>,
        empty: &str,
    ) -> Result<Self, LogError> {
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
        let mut seen = Seen::default();
        while dg_at != 0 {
            seen.visit(&ctx, dg_at, "data group")?;
            let dg = ctx.block(r, dg_at)?;
            ctx.expect(&dg, b"##DG", 3, 1)?;
            let rec_id_size = usize::from(dg.data[0]);
            if ![0, 1, 2, 4, 8].contains(&rec_id_size) {
                return Err(ctx.bad(
                    dg_at,
                    format!("record ID size {rec_id_size}: expected 0, 1, 2, 4 or 8"),
                ));
            }
            let groups = read_groups(&ctx, r, &input, dg.links[1], make)?;
            if rec_id_size == 0 && groups.len() > 1 {
                return Err(ctx.bad(dg_at, "several channel groups without record IDs"));
            }
            if groups.iter().any(|g| g.layout.is_some()) {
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
            return Err(ctx.bad(0, empty));
        }
        Ok(Merged {
            pending: None,
            heads: Vec::new(),
            cursors,
            primed: false,
            done: false,
        })
    }

    /// The next record in time order, `Ok(None)` at the end.
    pub(crate) fn next(&mut self) -> Result<Option<T::Out>, LogError> {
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

    fn merge(&mut self) -> Result<Option<T::Out>, LogError> {
        if !self.primed {
            self.primed = true;
            for c in &mut self.cursors {
                self.heads.push(c.next()?);
            }
        }
        let Some(k) = (0..self.heads.len())
            .filter(|k| self.heads[*k].is_some())
            .min_by_key(|k| self.heads[*k].as_ref().map(T::time_ns))
        else {
            return Ok(None);
        };
        let next = self.cursors[k].next();
        let out = self.heads[k].take();
        match next {
            Ok(n) => self.heads[k] = n,
            // The record in hand first; the error on the next call.
            Err(e) => self.pending = Some(e),
        }
        Ok(out)
    }
}

/// The channel groups of a data group, with the layouts `make` gives them.
fn read_groups<T>(
    ctx: &Ctx,
    r: &mut dyn ReadSeek,
    input: &Input,
    first: u64,
    make: &mut MakeLayout<'_, T>,
) -> Result<Vec<Group<T>>, LogError> {
    let mut out = Vec::new();
    let mut at = first;
    let mut seen = Seen::default();
    while at != 0 {
        seen.visit(ctx, at, "channel group")?;
        let cg = ctx.block(r, at)?;
        ctx.expect(&cg, b"##CG", 6, 32)?;
        let d = &cg.data;
        let record_id = u64_at(d, 0).unwrap_or(0);
        let flags = u16_at(d, 16).unwrap_or(0);
        let len = u32_at(d, 24).unwrap_or(0) as usize + u32_at(d, 28).unwrap_or(0) as usize;
        let vlsd = flags & 1 != 0;
        if len > MAX_RECORD {
            return Err(ctx.bad(at, format!("records of {len} bytes: too large to be real")));
        }
        let layout = if vlsd {
            None
        } else {
            make(ctx, r, input, &cg, len)?
        };
        out.push(Group {
            record_id,
            len,
            vlsd,
            layout,
            records: 0,
        });
        at = cg.links[0];
    }
    Ok(out)
}

/// A channel read for its layout.
pub(crate) struct Channel {
    pub(crate) at: u64,
    pub(crate) name: String,
    pub(crate) kind: u8,
    pub(crate) sync: u8,
    pub(crate) field: Field,
    pub(crate) links: Vec<u64>,
}

pub(crate) fn channel(ctx: &Ctx, r: &mut dyn ReadSeek, at: u64) -> Result<Channel, LogError> {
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

pub(crate) fn chain(ctx: &Ctx, r: &mut dyn ReadSeek, first: u64) -> Result<Vec<Channel>, LogError> {
    let mut out: Vec<Channel> = Vec::new();
    let mut at = first;
    let mut seen = Seen::default();
    while at != 0 {
        seen.visit(ctx, at, "channel")?;
        let c = channel(ctx, r, at)?;
        at = c.links[0];
        out.push(c);
    }
    Ok(out)
}

/// `a + b·x` of a conversion (identity or linear); other conversions are refused.
pub(crate) fn linear(
    ctx: &Ctx,
    r: &mut dyn ReadSeek,
    at: u64,
    what: &str,
) -> Result<(f64, f64), LogError> {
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

impl Channel {
    /// The channel's bit field, checked to lie inside a record of `len` bytes.
    pub(crate) fn in_record(&self, ctx: &Ctx, len: usize) -> Result<Field, LogError> {
        let f = self.field;
        if f.end() > len || f.bit > 7 || f.bits == 0 {
            return Err(ctx.bad(
                self.at,
                format!(
                    "{}: {} bits at byte {} bit {} do not fit the {len}-byte record",
                    self.name, f.bits, f.byte, f.bit
                ),
            ));
        }
        Ok(f)
    }

    /// The channel as a number (integer up to 64 bits, or a 32/64-bit float).
    pub(crate) fn number(&self, ctx: &Ctx, len: usize) -> Result<Field, LogError> {
        let f = self.in_record(ctx, len)?;
        let ints = [DT_UINT_LE, DT_UINT_BE, DT_INT_LE, DT_INT_BE];
        let ok = (ints.contains(&f.dtype) && f.bits <= 64)
            || (matches!(f.dtype, DT_FLOAT_LE | DT_FLOAT_BE) && (f.bits == 32 || f.bits == 64));
        if !ok {
            return Err(ctx.bad(
                self.at,
                format!(
                    "{}: data type {} of {} bits is not a number",
                    self.name, f.dtype, f.bits
                ),
            ));
        }
        Ok(f)
    }
}
