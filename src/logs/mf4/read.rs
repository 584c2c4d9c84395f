//! Reads MDF 4 bus logs as a stream of frames ([`super::merge`] reads the file).
//!
//! A frame structure's components are found by name (`CAN_DataFrame.ID`, …; a prefix
//! such as `CAN1.` before the structure's name is allowed) and read as bit fields of
//! any offset and width; `DataBytes` as a fixed byte array or as variable-length signal
//! data (an SD block, or a DL/DZ of them, read in step with the records). Times are the
//! master channel (float, or integer with a linear conversion, or a virtual master)
//! after the header's start, to the nanosecond. Channel groups without frames
//! (measured signals, other buses) are skipped.
//!
//! Errors name the byte (of the block, or of the record in the data), and the frames
//! before them have been returned.

use std::collections::HashMap;
use std::path::Path;

use super::data::DataStream;
use super::merge::{Layout, Merged};
use super::tree::{Block, Channel, Ctx, Field, Input, ReadSeek, Time, chain};
use super::{
    DATA_FRAME, DT_BYTES, DT_UINT_BE, DT_UINT_LE, ERROR_FRAME, REMOTE_FRAME, SOCKETCAN_CLASS,
};
use crate::can::frame::{CanId, FD_LENGTHS, Frame, FrameError, TimedFrame, Timestamp};
use crate::logs::channels;
use crate::logs::error::LogError;

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Kind {
    Data,
    Remote,
    Error,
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
}

impl Layout for Frames {
    type Out = TimedFrame;

    fn name(&self) -> &str {
        &self.group
    }

    fn time_ns(out: &TimedFrame) -> i64 {
        out.timestamp.0
    }

    fn decode(
        &mut self,
        rec: &[u8],
        record: u64,
        start_ns: i64,
        bad: &dyn Fn(String) -> LogError,
    ) -> Result<TimedFrame, LogError> {
        let f = self;
        let t = f.time.ns(rec, record, start_ns).map_err(bad)?;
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
                let n = if f.kind == Kind::Error {
                    len.min(8)
                } else {
                    len.min(64)
                };
                let buf = f.data_bytes(rec, n, bad)?;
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

impl Frames {
    /// The first `n` data bytes of record `rec` (from the record, or its signal data).
    #[inline]
    fn data_bytes(
        &mut self,
        rec: &[u8],
        n: usize,
        bad: &dyn Fn(String) -> LogError,
    ) -> Result<[u8; 64], LogError> {
        let f = self;
        let mut buf = [0u8; 64];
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
                if n > size {
                    return Err(bad(format!("{n} data bytes, the signal data holds {size}")));
                }
                // The frame's bytes; the rest of the value (none, normally) skipped.
                if s.read(&mut buf[..n])? < n || !s.skip((size - n) as u64)? {
                    return Err(bad("the signal data ends inside a value".into()));
                }
            }
            None if n > 0 => {
                return Err(bad("data bytes without a DataBytes component".into()));
            }
            None => {}
        }
        Ok(buf)
    }
}

/// Streams the frames of an MDF 4 bus log, merged by time.
pub struct Mf4Reader {
    merged: Merged<Frames>,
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
        let merged = Merged::open(
            input,
            path,
            len,
            &mut frame_layout,
            "no CAN bus logging in this MDF file (no CAN_DataFrame, CAN_RemoteFrame or CAN_ErrorFrame channel group): a measurement file of decoded signals is not a bus log",
        )?;
        Ok(Mf4Reader { merged })
    }

    /// The next frame in time order, `Ok(None)` at the end.
    pub fn next_frame(&mut self) -> Result<Option<TimedFrame>, LogError> {
        self.merged.next_record()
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
    let time = Time::of(ctx, r, &channels, len, &group, cg.at)?;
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
    };
    for p in &parts {
        f.component(ctx, r, input, p, len)?;
    }
    if kind != Kind::Error && f.id.is_none() {
        return Err(ctx.bad(structure.at, format!("{group} has no ID component")));
    }
    Ok(Some(f))
}

/// A component's field, checked to lie in a record of `len` bytes and, unless it is a
/// byte array, to be a number of at most 64 bits.
fn in_record(ctx: &Ctx, c: &Channel, len: usize) -> Result<Field, LogError> {
    let f = c.in_record(ctx, len)?;
    if f.dtype != DT_BYTES && f.bits > 64 {
        return Err(ctx.bad(
            c.at,
            format!("{}: {} bits: a number has at most 64", c.name, f.bits),
        ));
    }
    Ok(f)
}

impl Frames {
    /// Takes one component of the frame structure; unknown ones are skipped.
    fn component(
        &mut self,
        ctx: &Ctx,
        r: &mut dyn ReadSeek,
        input: &Input,
        p: &Channel,
        len: usize,
    ) -> Result<(), LogError> {
        let short = p.name.rsplit('.').next().unwrap_or(&p.name);
        let slot = match short {
            "BusChannel" => &mut self.bus,
            "ID" => &mut self.id,
            "IDE" => &mut self.ide,
            "DLC" => &mut self.dlc,
            "DataLength" => &mut self.len,
            "EDL" => &mut self.edl,
            "BRS" => &mut self.brs,
            "ESI" => &mut self.esi,
            s if s == SOCKETCAN_CLASS => &mut self.class,
            "DataBytes" => return self.data_bytes_component(ctx, r, input, p, len),
            _ => return Ok(()),
        };
        let field = in_record(ctx, p, len)?;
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
                    self.names.insert(n, name);
                }
            }
        }
        Ok(())
    }

    /// The DataBytes component: a byte array in the record, or (variable length) an
    /// offset into the signal data.
    fn data_bytes_component(
        &mut self,
        ctx: &Ctx,
        r: &mut dyn ReadSeek,
        input: &Input,
        p: &Channel,
        len: usize,
    ) -> Result<(), LogError> {
        if p.kind == 1 {
            // Variable length: the record holds an offset into the signal data.
            let field = in_record(ctx, p, len)?;
            let sd = p.links[5];
            if sd != 0 {
                let (id, _, _) = ctx.header(r, sd)?;
                if &id == b"##CG" {
                    return Err(ctx.bad(
                        sd,
                        format!(
                            "{}: signal data in a channel group (MDF 4.2 VLSD groups) is not read",
                            p.name
                        ),
                    ));
                }
            }
            self.data = Some(Bytes::Signal(field));
            self.signal = Some(DataStream::new(input, ctx, sd, false)?);
        } else {
            let field = in_record(ctx, p, len)?;
            if field.dtype != DT_BYTES || field.bit != 0 || !field.bits.is_multiple_of(8) {
                return Err(ctx.bad(p.at, format!("{}: expected a byte array", p.name)));
            }
            self.data = Some(Bytes::Fixed(field.byte, field.bits as usize / 8));
        }
        Ok(())
    }
}

impl Iterator for Mf4Reader {
    type Item = Result<TimedFrame, LogError>;
    fn next(&mut self) -> Option<Self::Item> {
        self.next_frame().transpose()
    }
}
