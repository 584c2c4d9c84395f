//! Measurement files in ASAM MDF 4: decoded physical signals (no bus frames), as
//! CANape, INCA, vSignalyzer or asammdf write them. Each signal the car profile maps
//! (`column = "NAME"` names the MDF channel) is read from the first channel group that
//! has a channel of that name, through its conversion (identity or linear) and then the
//! map's factor and offset. Every record of such a group is a row with that group's
//! quantities (the others: no sample), rows of different groups at the same instant
//! merged; times are the groups' master channels after the header's start.
//!
//! The file is streamed like a bus log ([`crate::logs::mf4::merge`]): a measurement of
//! any length reads in a few MB.

use std::collections::HashMap;
use std::path::Path;

use anyhow::{Context, bail};

use crate::can::Timestamp;
use crate::logs::error::LogError;
use crate::logs::mf4::merge::{Layout, Merged};
use crate::logs::mf4::tree::{Block, Ctx, Field, Input, ReadSeek, Time, chain, linear};
use crate::signals::SignalMap;
use crate::signals::map::QUANTITIES;
use crate::signals::quantity::Values;

/// A channel read into a quantity: field, its conversion a + b·x, quantity index, the
/// map's factor and offset.
struct Column {
    field: Field,
    a: f64,
    b: f64,
    quantity: usize,
    factor: f64,
    offset: f64,
}

struct Signals {
    group: String,
    time: Time,
    columns: Vec<Column>,
}

impl Layout for Signals {
    type Out = (Timestamp, Values);

    fn name(&self) -> &str {
        &self.group
    }

    fn time_ns(out: &Self::Out) -> i64 {
        out.0.0
    }

    fn decode(
        &mut self,
        rec: &[u8],
        record: u64,
        start_ns: i64,
        bad: &dyn Fn(String) -> LogError,
    ) -> Result<Self::Out, LogError> {
        let t = self.time.ns(rec, record, start_ns).map_err(bad)?;
        let mut values = [None; QUANTITIES.len()];
        for c in &self.columns {
            let v = (c.a + c.b * c.field.float(rec)) * c.factor + c.offset;
            // A NaN or infinite sample is no sample (loggers write NaN for "invalid").
            values[c.quantity] = v.is_finite().then_some(v);
        }
        Ok((Timestamp(t), values))
    }
}

const NONE: &str =
    "no channel of this MDF file is one the car profile's signals name (column = \"...\")";

/// Reads the rows of an MDF 4 measurement file through a signal map.
pub struct Mf4Measurement {
    merged: Merged<Signals>,
    held: Option<(Timestamp, Values)>,
}

impl Mf4Measurement {
    /// Opens `path` and finds the channels `map` names.
    pub fn open(path: &Path, map: &SignalMap) -> anyhow::Result<Mf4Measurement> {
        let at = path.display();
        // (channel name, key, quantity index, factor, offset), still to be found.
        let mut wanted: HashMap<String, (&'static str, usize, f64, f64)> = HashMap::new();
        for q in QUANTITIES {
            if let Some(s) = map.source(q)
                && let Some(c) = &s.column
            {
                wanted.insert(c.clone(), (q.key(), q.index(), s.factor, s.offset));
            }
        }
        if wanted.is_empty() {
            bail!(
                "{at}: the car profile maps no quantity to a channel (column = \"...\" under [signals])"
            );
        }
        let mut found: Vec<String> = Vec::new();
        let mut names: Vec<String> = Vec::new();
        let mut make = |ctx: &Ctx,
                        r: &mut dyn ReadSeek,
                        _: &Input,
                        cg: &Block,
                        len: usize|
         -> Result<Option<Signals>, LogError> {
            let channels = chain(ctx, r, cg.links[1])?;
            let mut columns = Vec::new();
            for c in &channels {
                names.push(c.name.clone());
                if found.contains(&c.name) {
                    continue;
                }
                let Some(&(_, quantity, factor, offset)) = wanted.get(&c.name) else {
                    continue;
                };
                let field = c.number(ctx, len)?;
                let (a, b) = linear(ctx, r, c.links[4], &c.name)?;
                found.push(c.name.clone());
                columns.push(Column {
                    field,
                    a,
                    b,
                    quantity,
                    factor,
                    offset,
                });
            }
            if columns.is_empty() {
                return Ok(None);
            }
            let group = format!("channel group at byte {}", cg.at);
            let time = Time::of(ctx, r, &channels, len, &group, cg.at)?;
            Ok(Some(Signals {
                group,
                time,
                columns,
            }))
        };
        let len = std::fs::metadata(path)
            .with_context(|| format!("{at}: cannot open"))?
            .len();
        let merged = Merged::open(Input::File(path.to_owned()), path, len, &mut make, NONE);
        let none_found = matches!(&merged, Err(LogError::Record { what, .. }) if what == NONE);
        if found.len() < wanted.len() && (merged.is_ok() || none_found) {
            let mut lost: Vec<String> = wanted
                .iter()
                .filter(|(n, _)| !found.contains(n))
                .map(|(n, (key, ..))| format!("{n:?} (signals.{key})"))
                .collect();
            lost.sort();
            names.sort();
            names.dedup();
            bail!(
                "{at}: no channel {}; the file has {}",
                lost.join(", "),
                names.join(", ")
            );
        }
        let merged = merged?;
        Ok(Mf4Measurement { merged, held: None })
    }

    /// The next row, None at the end.
    pub fn next_row(&mut self) -> anyhow::Result<Option<(Timestamp, Values)>> {
        let mut row = match self.held.take() {
            Some(r) => r,
            None => match self.merged.next_record()? {
                Some(r) => r,
                None => return Ok(None),
            },
        };
        // Rows of other groups at the same instant join this one.
        while let Some(next) = self.merged.next_record()? {
            if next.0 != row.0 {
                self.held = Some(next);
                break;
            }
            for (v, n) in row.1.iter_mut().zip(next.1) {
                if n.is_some() {
                    *v = n;
                }
            }
        }
        Ok(Some(row))
    }
}
