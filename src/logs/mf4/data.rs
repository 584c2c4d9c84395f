//! The data of a data group as one stream of bytes: its DT blocks read in 64 KiB
//! pieces, zlib-compressed DZ blocks inflated whole (capped), and lists of them (DL,
//! HL) followed in order. A file the logger did not finalise (`UnFinMF `, last DT
//! length not written) is read to its end.

use std::collections::VecDeque;
use std::io::{BufReader, Read, Seek, SeekFrom};

use super::tree::{Ctx, Input, ReadSeek, Seen, name};
use super::{HEADER, u32_at, u64_at};
use crate::logs::error::LogError;

/// Largest inflated DZ block (asammdf writes 4 MiB, loggers less).
const MAX_DZ: u64 = 256 << 20;
/// Limits on chains, against loops in a damaged file.
const MAX_CHAIN: usize = 1 << 20;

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
