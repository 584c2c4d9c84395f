//! Measurement files: a CSV time series of physical signals, one column per quantity, as
//! measurement tools export them (gzip-compressed or not, told by the content), or an
//! MDF 4 file of decoded signals ([`super::mf4_measurement`], told by its magic bytes). The car
//! profile's signal map says which column feeds which quantity (`column = "..."`, with
//! the same factor and offset as a bus signal) and which column is the time in seconds
//! (`time_column`).
//!
//! An empty cell is "no sample of that quantity in this row" (tools export mixed rates
//! that way); anything else that is not a finite number is an error naming the file,
//! line and column.

use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};

use anyhow::{Context, bail};

use super::mf4_measurement::Mf4Measurement;
use crate::can::Timestamp;
use crate::signals::SignalMap;
use crate::signals::map::QUANTITIES;

use crate::signals::quantity::Values;

/// Reads the rows of a measurement file (CSV, or MDF 4: told by the content) through a
/// signal map.
pub enum MeasurementReader {
    /// CSV.
    Csv(CsvReader),
    /// MDF 4 ([`super::mf4_measurement`]).
    Mf4(Mf4Measurement),
}

impl MeasurementReader {
    /// Opens `path` and finds the columns (CSV) or channels (MDF 4) `map` names.
    pub fn open(path: &Path, map: &SignalMap) -> anyhow::Result<MeasurementReader> {
        let mut head = [0u8; 8];
        let n = std::fs::File::open(path)
            .and_then(|mut f| f.read(&mut head))
            .with_context(|| format!("{}: cannot open", path.display()))?;
        if n == 8 && (&head == b"MDF     " || &head == b"UnFinMF ") {
            return Ok(MeasurementReader::Mf4(Mf4Measurement::open(path, map)?));
        }
        Ok(MeasurementReader::Csv(CsvReader::open(path, map)?))
    }

    /// The next row, None at the end.
    pub fn next_row(&mut self) -> anyhow::Result<Option<(Timestamp, Values)>> {
        match self {
            MeasurementReader::Csv(r) => r.next_row(),
            MeasurementReader::Mf4(r) => r.next_row(),
        }
    }
}

/// Reads the rows of a measurement CSV through a signal map.
pub struct CsvReader {
    records: csv::StringRecordsIntoIter<Box<dyn Read>>,
    path: PathBuf,
    header: Vec<String>,
    time: (usize, f64),
    /// (column index, quantity index, factor, offset).
    columns: Vec<(usize, usize, f64, f64)>,
    line: usize,
    last_t: Option<f64>,
}

/// Opens `path`, decompressing gzip (magic bytes 1f 8b).
fn open(path: &Path) -> anyhow::Result<Box<dyn Read>> {
    let f =
        std::fs::File::open(path).with_context(|| format!("{}: cannot open", path.display()))?;
    let mut r = BufReader::with_capacity(1 << 16, f);
    let gz = r
        .fill_buf()
        .with_context(|| format!("{}: cannot read", path.display()))?
        .starts_with(&[0x1f, 0x8b]);
    Ok(if gz {
        Box::new(BufReader::new(flate2::bufread::MultiGzDecoder::new(r)))
    } else {
        Box::new(r)
    })
}

impl CsvReader {
    /// Opens `path` and matches its header against the columns `map` names.
    pub fn open(path: &Path, map: &SignalMap) -> anyhow::Result<CsvReader> {
        let at = path.display();
        let mut r = csv::ReaderBuilder::new()
            .trim(csv::Trim::All)
            .from_reader(open(path)?);
        let header: Vec<String> = r
            .headers()
            .with_context(|| format!("{at}: line 1: cannot read the header"))?
            .iter()
            .map(str::to_owned)
            .collect();
        let find = |key: &str, col: &str| -> anyhow::Result<usize> {
            header.iter().position(|h| h == col).with_context(|| {
                format!(
                    "{at}: line 1: no column {col:?} (signals.{key}); the header has {}",
                    header.join(",")
                )
            })
        };
        let Some(tc) = &map.time_column else {
            bail!(
                "{at}: the car profile's signals.time_column is not set: it names the time column (s) of measurement files"
            );
        };
        let time = (find("time_column", tc)?, 1.0);
        let mut columns = Vec::new();
        for q in QUANTITIES {
            if let Some(s) = map.source(q)
                && let Some(c) = &s.column
            {
                columns.push((find(q.key(), c)?, q.index(), s.factor, s.offset));
            }
        }
        if columns.is_empty() {
            bail!(
                "{at}: the car profile maps no quantity to a column (column = \"...\" under [signals])"
            );
        }
        Ok(CsvReader {
            records: r.into_records(),
            path: path.to_owned(),
            header,
            time,
            columns,
            line: 1,
            last_t: None,
        })
    }

    /// The next row, None at the end.
    pub fn next_row(&mut self) -> anyhow::Result<Option<(Timestamp, Values)>> {
        let Some(rec) = self.records.next() else {
            return Ok(None);
        };
        self.line += 1;
        let (at, line) = (self.path.display(), self.line);
        let rec = rec.with_context(|| format!("{at}: line {line}"))?;
        if rec.len() != self.header.len() {
            bail!(
                "{at}: line {line}: {} fields, the header has {}",
                rec.len(),
                self.header.len()
            );
        }
        let cell = |c: usize| -> anyhow::Result<Option<f64>> {
            let s = &rec[c];
            if s.is_empty() {
                return Ok(None);
            }
            match s.parse::<f64>() {
                Ok(v) if v.is_finite() => Ok(Some(v)),
                _ => bail!(
                    "{at}: line {line}, column {}: expected a finite number, found {s:?}",
                    self.header[c]
                ),
            }
        };
        let t = cell(self.time.0)?.with_context(|| {
            format!(
                "{at}: line {line}, column {}: the time is empty",
                self.header[self.time.0]
            )
        })? * self.time.1;
        if let Some(prev) = self.last_t
            && t <= prev
        {
            bail!(
                "{at}: line {line}, column {}: time {t} s does not increase (previous row {prev} s)",
                self.header[self.time.0]
            );
        }
        self.last_t = Some(t);
        let mut values = [None; QUANTITIES.len()];
        for &(c, q, factor, offset) in &self.columns {
            values[q] = cell(c)?.map(|v| v * factor + offset);
        }
        Ok(Some((Timestamp((t * 1e9).round() as i64), values)))
    }
}
