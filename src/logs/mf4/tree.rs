//! The block tree of an MDF 4 file: blocks and their links, text blocks, channels and
//! their conversions, and the walk along a chain of links (which a damaged file may
//! close into a loop).
//!
//! The tree (HD → DG → CG → CN) is read when the file is opened, through a [`Ctx`] that
//! names the file in errors; a channel group's readers find their channels with
//! [`chain`] and read each record's fields through [`Field`] and its time through
//! [`Time`].

use std::io::{self, Read, Seek, SeekFrom};
use std::path::PathBuf;
use std::sync::Arc;

use super::{
    CC_IDENTITY, CC_LINEAR, CN_MASTER, CN_VIRTUAL_MASTER, DT_FLOAT_BE, DT_FLOAT_LE, DT_INT_BE,
    DT_INT_LE, DT_UINT_BE, DT_UINT_LE, HEADER, ID_BLOCK, f64_at, u32_at, u64_at,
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

/// A file or a buffer in memory, read with seeks.
pub trait ReadSeek: Read + Seek + Send {}
impl<T: Read + Seek + Send> ReadSeek for T {}

/// Where the bytes are: each data group reads through its own handle.
#[derive(Clone)]
pub enum Input {
    /// A file, opened once per data group.
    File(PathBuf),
    /// Bytes in memory.
    Memory(Arc<[u8]>),
}

impl Input {
    pub(crate) fn open(&self) -> io::Result<Box<dyn ReadSeek>> {
        Ok(match self {
            Input::File(p) => Box::new(std::fs::File::open(p)?),
            Input::Memory(b) => Box::new(io::Cursor::new(Arc::clone(b))),
        })
    }
}

/// Reads blocks and names the file in errors.
#[derive(Clone)]
pub struct Ctx {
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

/// A block id's name (`DG` of `##DG`), for errors.
pub(crate) fn name(id: &[u8; 4]) -> String {
    String::from_utf8_lossy(&id[2..]).into_owned()
}

/// A metadata block read whole.
pub struct Block {
    /// Its file offset.
    pub at: u64,
    /// Its id (`##CG`, …).
    pub id: [u8; 4],
    /// Its links (file offsets, 0: none).
    pub links: Vec<u64>,
    /// Its data after the links.
    pub data: Vec<u8>,
}

/// A bit field of a record.
#[derive(Clone, Copy, Debug)]
pub struct Field {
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

    /// The field of record `rec` as a number (an integer converted, a float widened).
    pub fn float(&self, rec: &[u8]) -> f64 {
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

/// The master channel: seconds = a + b · raw (or record index, for a virtual master).
#[derive(Clone, Copy, Debug)]
pub enum Time {
    /// Stored in each record.
    Stored {
        /// The raw time's field.
        field: Field,
        /// Offset, s.
        a: f64,
        /// Factor, s per raw unit.
        b: f64,
    },
    /// The record index.
    Virtual {
        /// Offset, s.
        a: f64,
        /// Factor, s per record.
        b: f64,
    },
}

impl Time {
    /// The time of record number `record` as ns since 1970, given the file's start.
    pub fn ns(&self, rec: &[u8], record: u64, start_ns: i64) -> Result<i64, String> {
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
    pub fn of(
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

/// A channel read for its layout.
pub struct Channel {
    pub(crate) at: u64,
    /// Its name.
    pub name: String,
    pub(crate) kind: u8,
    pub(crate) sync: u8,
    pub(crate) field: Field,
    /// Its links (file offsets, 0: none), as in the CN block.
    pub links: Vec<u64>,
}

/// The channel at `at`.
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

/// The channels of a chain, from the first at `first` (0: none).
pub fn chain(ctx: &Ctx, r: &mut dyn ReadSeek, first: u64) -> Result<Vec<Channel>, LogError> {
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
pub fn linear(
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
    pub fn number(&self, ctx: &Ctx, len: usize) -> Result<Field, LogError> {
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
