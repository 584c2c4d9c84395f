//! The records of every data group of a file, merged by time: what the bus-log reader
//! ([`super::read`]) and the measurement-file reader
//! ([`crate::recorded::mf4_measurement`]) share.
//!
//! Each data group is read through its own handle (`DataStream`), one data block at a
//! time, and the next record of all groups is the earliest. Sorted files (one channel
//! group per data group, as asammdf writes them) and unsorted ones (record IDs, as
//! loggers write them) both read. A channel group is read through a [`Layout`] that its
//! reader builds from the group's channels; groups without one are skipped.

use std::path::Path;

use super::data::DataStream;
use super::tree::{Block, Ctx, Input, ReadSeek, Seen};
use super::{ID_BLOCK, u16_at, u32_at, u64_at};
use crate::logs::error::LogError;

/// No record of a real channel group comes near this; a damaged size would.
const MAX_RECORD: usize = 1 << 20;

/// How one channel group's records are read.
pub trait Layout {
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
pub type MakeLayout<'a, T> =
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
pub struct Merged<T: Layout> {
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
    pub fn open(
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
    pub fn next_record(&mut self) -> Result<Option<T::Out>, LogError> {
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
