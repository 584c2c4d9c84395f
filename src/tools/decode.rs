//! `sideslip decode`: a bus log (candump, ASC, BLF, MDF 4) decoded with a DBC, one JSON object per frame.

use std::io::{BufWriter, Write};

use anyhow::Context;

use crate::can::dbc::{Database, Raw};
use crate::can::frame::{FrameKind, Timestamp};
use crate::cli::Summary;
use crate::cli::sideslip::DecodeArgs;
use crate::logs::FrameSource;
use crate::logs::any::LogFileReader;
use crate::logs::candump::LogReader;
use crate::logs::error::LogError;

/// What a decode run saw.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct DecodeStats {
    /// Frames decoded and printed.
    pub decoded: u64,
    /// Frames whose identifier the DBC does not define (skipped).
    pub unknown_id: u64,
    /// Remote and error frames (skipped: they carry no signals).
    pub not_data: u64,
    /// Data frames shorter than their message (skipped).
    pub too_short: u64,
}

/// Errors of a decode run.
#[derive(Debug, thiserror::Error)]
pub enum DecodeError {
    /// The log is unreadable or malformed.
    #[error(transparent)]
    Log(#[from] LogError),
    /// Writing the output failed.
    #[error("cannot write output")]
    Output(#[from] std::io::Error),
}

fn write_time(out: &mut impl Write, t: Timestamp) -> std::io::Result<()> {
    let secs = t.0.div_euclid(1_000_000_000);
    let ns = t.0.rem_euclid(1_000_000_000);
    if ns % 1000 == 0 {
        write!(out, "{secs}.{:06}", ns / 1000)
    } else {
        write!(out, "{secs}.{ns:09}")
    }
}

fn write_value(
    out: &mut impl Write,
    identity: bool,
    raw: Raw,
    physical: f64,
) -> std::io::Result<()> {
    match (identity, raw) {
        // Integers with factor 1 and offset 0 are printed exactly, even past 2^53.
        (true, Raw::Unsigned(v)) => write!(out, "{v}"),
        (true, Raw::Signed(v)) => write!(out, "{v}"),
        _ if physical.is_finite() => {
            // serde_json prints the shortest text that reads back as the same f64.
            serde_json::to_writer(&mut *out, &physical).map_err(std::io::Error::other)
        }
        _ => write!(out, "null"),
    }
}

/// Decodes every frame of `reader` (a bus log) and writes
/// `{"t":…,"id":…,"name":…,"signals":{…}}` lines to `out`; value-table texts of the
/// frame's signals, where defined, go in `"labels"`.
pub fn decode_log(
    db: &Database,
    mut reader: impl FrameSource,
    out: &mut impl Write,
) -> Result<DecodeStats, DecodeError> {
    let mut stats = DecodeStats::default();
    let mut labels: Vec<(usize, String)> = Vec::new();
    while let Some(tf) = reader.next_frame()? {
        let frame = &tf.frame;
        if frame.kind() != FrameKind::Data {
            stats.not_data += 1;
            continue;
        }
        let Some(m) = db.message(frame.id()) else {
            stats.unknown_id += 1;
            continue;
        };
        if frame.len() < m.size {
            stats.too_short += 1;
            continue;
        }
        out.write_all(b"{\"t\":")?;
        write_time(out, tf.timestamp)?;
        write!(
            out,
            ",\"id\":{},\"extended\":{},\"name\":",
            frame.id().raw(),
            frame.id().is_extended()
        )?;
        serde_json::to_writer(&mut *out, &m.name).map_err(std::io::Error::other)?;
        out.write_all(b",\"signals\":{")?;
        labels.clear();
        for (k, (i, s, raw)) in m.decode_iter(frame.data()).enumerate() {
            if k > 0 {
                out.write_all(b",")?;
            }
            serde_json::to_writer(&mut *out, &s.name).map_err(std::io::Error::other)?;
            out.write_all(b":")?;
            write_value(out, s.is_identity_integer(), raw, s.scale(raw))?;
            if let Some(text) = s.choice(raw) {
                labels.push((i, text.to_owned()));
            }
        }
        out.write_all(b"}")?;
        if !labels.is_empty() {
            out.write_all(b",\"labels\":{")?;
            for (k, (i, text)) in labels.iter().enumerate() {
                if k > 0 {
                    out.write_all(b",")?;
                }
                serde_json::to_writer(&mut *out, &m.signals[*i].name)
                    .map_err(std::io::Error::other)?;
                out.write_all(b":")?;
                serde_json::to_writer(&mut *out, text).map_err(std::io::Error::other)?;
            }
            out.write_all(b"}")?;
        }
        out.write_all(b"}\n")?;
        stats.decoded += 1;
    }
    Ok(stats)
}

impl DecodeStats {
    /// The summary line, naming the DBC.
    pub fn summary(&self, dbc: &std::path::Path) -> String {
        format!(
            "decoded {} frames; skipped {} with IDs not in {}, {} remote/error frames, {} shorter than their message",
            self.decoded,
            self.unknown_id,
            dbc.display(),
            self.not_data,
            self.too_short
        )
    }
}

/// `sideslip decode`: the DBC `args` name, their log (a file, or for `-` or none a
/// candump log on standard input) decoded to standard output.
pub fn run(args: &DecodeArgs) -> anyhow::Result<Summary> {
    let db = Database::load(&args.dbc)?;
    let stdout = std::io::stdout();
    let mut out = BufWriter::with_capacity(1 << 16, stdout.lock());
    let stats = match args.log.as_deref() {
        Some(p) if p.as_os_str() != "-" => decode_log(&db, LogFileReader::open(p)?, &mut out)?,
        _ => decode_log(&db, LogReader::new(std::io::stdin().lock(), "-"), &mut out)?,
    };
    out.flush().context("cannot write output")?;
    Ok(Summary::Stderr(stats.summary(&args.dbc)))
}
