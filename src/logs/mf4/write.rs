//! Writes an MDF 4.10 bus log: one data group, three channel groups (data frames,
//! remote frames, error frames) told apart by a 1-byte record ID, records streamed into
//! one DT block. The file starts as unfinalised (`UnFinMF `, "cycle counts and the last
//! DT length not updated"), which readers such as asammdf know how to recover; `finish`
//! writes the counts, the DT length, the start time and the interface names, then marks
//! the file finalised (`MDF     `).
//!
//! Times are float64 seconds after the first frame (the header's start, in ns): exact
//! to the nanosecond for a log of up to 52 days. Interface names: see
//! [`crate::logs::channels`]; the comments are the `BusChannel` channels' comment,
//! written at the end (only then are all interfaces known): a file cut short or never
//! finished reads with channels `canN-1`.
//! An error frame keeps its SocketCAN class in an extra component,
//! `CAN_ErrorFrame.SocketCanErrorClass`, and its data bytes in `.DataBytes`.

use std::io::{self, Seek, SeekFrom, Write};

use super::{
    CG_BUS_EVENT, CN_BUS_EVENT, CN_FIXED, CN_MASTER, DATA_FRAME, DT_BYTES, DT_FLOAT_LE, DT_UINT_LE,
    ERROR_FRAME, HEADER, ID_BLOCK, REMOTE_FRAME, SI_BUS, SI_CAN, SOCKETCAN_CLASS,
};
use crate::can::frame::{CanId, FD_LENGTHS, Frame, FrameKind, Timestamp};
use crate::logs::FrameSink;
use crate::logs::channels::ChannelNumbers;

/// A component: name, byte offset in the record (after the record ID), bits, type.
type Component = (&'static str, u32, u32, u8);

const DATA: &[Component] = &[
    ("BusChannel", 8, 16, DT_UINT_LE),
    ("ID", 10, 29, DT_UINT_LE),
    ("IDE", 14, 1, DT_UINT_LE),
    ("DLC", 15, 4, DT_UINT_LE),
    ("DataLength", 16, 7, DT_UINT_LE),
    ("Dir", 17, 1, DT_UINT_LE),
    ("EDL", 18, 1, DT_UINT_LE),
    ("BRS", 19, 1, DT_UINT_LE),
    ("ESI", 20, 1, DT_UINT_LE),
    ("DataBytes", 21, 512, DT_BYTES),
];
const DATA_RECORD: usize = 85;
const REMOTE: &[Component] = &[
    ("BusChannel", 8, 16, DT_UINT_LE),
    ("ID", 10, 29, DT_UINT_LE),
    ("IDE", 14, 1, DT_UINT_LE),
    ("DLC", 15, 4, DT_UINT_LE),
    ("DataLength", 16, 7, DT_UINT_LE),
    ("Dir", 17, 1, DT_UINT_LE),
];
const REMOTE_RECORD: usize = 18;
const ERROR: &[Component] = &[
    ("BusChannel", 8, 16, DT_UINT_LE),
    ("ID", 10, 29, DT_UINT_LE),
    ("IDE", 14, 1, DT_UINT_LE),
    ("DLC", 15, 4, DT_UINT_LE),
    ("DataLength", 16, 7, DT_UINT_LE),
    ("Dir", 17, 1, DT_UINT_LE),
    ("ErrorType", 18, 8, DT_UINT_LE),
    (SOCKETCAN_CLASS, 19, 32, DT_UINT_LE),
    ("DataBytes", 23, 64, DT_BYTES),
];
const ERROR_RECORD: usize = 31;

/// Offsets inside blocks, for the values completed at the end.
const HD_START_TIME: u64 = (HEADER + 6 * 8) as u64;
const CG_CYCLE_COUNT: u64 = (HEADER + 6 * 8 + 8) as u64;
const CN_COMMENT_LINK: u64 = (HEADER + 7 * 8) as u64;
const DT_LENGTH: u64 = 8;

/// Blocks laid out in memory at known file addresses, links patched before writing.
struct Blocks {
    base: u64,
    buf: Vec<u8>,
}

impl Blocks {
    fn add(&mut self, id: &[u8; 4], links: &[u64], data: &[u8]) -> u64 {
        self.buf.resize(self.buf.len().next_multiple_of(8), 0);
        let at = self.base + self.buf.len() as u64;
        let padded = data.len().next_multiple_of(8);
        let len = HEADER + 8 * links.len() + padded;
        self.buf.extend_from_slice(b"##");
        self.buf.extend_from_slice(&id[2..]);
        self.buf.extend_from_slice(&[0u8; 4]);
        self.buf.extend_from_slice(&(len as u64).to_le_bytes());
        self.buf
            .extend_from_slice(&(links.len() as u64).to_le_bytes());
        for l in links {
            self.buf.extend_from_slice(&l.to_le_bytes());
        }
        self.buf.extend_from_slice(data);
        self.buf.resize(self.buf.len() + padded - data.len(), 0);
        at
    }

    fn text(&mut self, s: &str) -> u64 {
        let mut d = s.as_bytes().to_vec();
        d.push(0);
        self.add(b"##TX", &[], &d)
    }

    fn link(&mut self, block: u64, k: usize, to: u64) {
        let at = (block - self.base) as usize + HEADER + 8 * k;
        self.buf[at..at + 8].copy_from_slice(&to.to_le_bytes());
    }

    /// A channel block; returns its address.
    fn channel(&mut self, name: &str, kind: u8, sync: u8, dtype: u8, byte: u32, bits: u32) -> u64 {
        let name = self.text(name);
        let flags = if kind == CN_MASTER { 0 } else { CN_BUS_EVENT };
        let mut d = Vec::with_capacity(72);
        d.extend_from_slice(&[kind, sync, dtype, 0]);
        d.extend_from_slice(&byte.to_le_bytes());
        d.extend_from_slice(&bits.to_le_bytes());
        d.extend_from_slice(&flags.to_le_bytes());
        d.extend_from_slice(&0u32.to_le_bytes()); // invalidation bit
        d.extend_from_slice(&[0, 0, 0, 0]); // precision, reserved, attachments
        d.extend_from_slice(&[0u8; 48]); // ranges and limits: none
        self.add(b"##CN", &[0, 0, name, 0, 0, 0, 0, 0], &d)
    }
}

/// Writes frames as an MDF 4 bus log.
pub struct Mf4Writer<W: Write + Seek> {
    out: W,
    origin: u64,
    dt_at: u64,
    /// Channel groups (data, remote, error) and their BusChannel channels.
    groups: [u64; 3],
    bus_channels: [u64; 3],
    counts: [u64; 3],
    data_len: u64,
    start_ns: Option<i64>,
    channels: ChannelNumbers,
    comments: Vec<String>,
    record: Vec<u8>,
}

impl<W: Write + Seek> Mf4Writer<W> {
    /// Starts a log on `out` (at its current position), which must be able to seek.
    pub fn new(mut out: W) -> io::Result<Self> {
        let origin = out
            .stream_position()
            .map_err(|e| crate::logs::unseekable("ASAM MDF 4", e))?;
        let mut b = Blocks {
            base: ID_BLOCK as u64,
            buf: Vec::with_capacity(16 << 10),
        };
        let hd = b.add(b"##HD", &[0; 6], &[0u8; 32]);
        let version = env!("CARGO_PKG_VERSION");
        let xml = format!(
            "<FHcomment><TX>bus log</TX><tool_id>sideslip</tool_id><tool_vendor>sideslip</tool_vendor><tool_version>{version}</tool_version></FHcomment>"
        );
        let mut md = xml.into_bytes();
        md.push(0);
        let md = b.add(b"##MD", &[], &md);
        let fh = b.add(b"##FH", &[0, md], &[0u8; 16]);
        b.link(hd, 1, fh);
        let dg = b.add(b"##DG", &[0, 0, 0, 0], &[1, 0, 0, 0, 0, 0, 0, 0]);
        b.link(hd, 0, dg);
        let acq_name = b.text("CAN");
        let si_name = b.text("CAN");
        let si = b.add(
            b"##SI",
            &[si_name, 0, 0],
            &[SI_BUS, SI_CAN, 0, 0, 0, 0, 0, 0],
        );
        let mut groups = [0u64; 3];
        let mut bus_channels = [0u64; 3];
        let layouts = [
            (DATA_FRAME, DATA, DATA_RECORD),
            (REMOTE_FRAME, REMOTE, REMOTE_RECORD),
            (ERROR_FRAME, ERROR, ERROR_RECORD),
        ];
        for (k, (name, components, record)) in layouts.iter().enumerate() {
            let time = b.channel("Timestamp", CN_MASTER, 1, DT_FLOAT_LE, 0, 64);
            let unit = b.text("s");
            b.link(time, 6, unit);
            let bits = (*record as u32 - 8) * 8;
            let structure = b.channel(name, CN_FIXED, 0, DT_BYTES, 8, bits);
            b.link(time, 0, structure);
            let mut prev: Option<u64> = None;
            for (part, byte, bits, dtype) in components.iter() {
                let cn = b.channel(&format!("{name}.{part}"), CN_FIXED, 0, *dtype, *byte, *bits);
                match prev {
                    None => b.link(structure, 1, cn),
                    Some(p) => b.link(p, 0, cn),
                }
                if *part == "BusChannel" {
                    bus_channels[k] = cn;
                }
                prev = Some(cn);
            }
            let mut d = Vec::with_capacity(32);
            d.extend_from_slice(&(k as u64 + 1).to_le_bytes()); // record ID
            d.extend_from_slice(&0u64.to_le_bytes()); // cycle count: at the end
            d.extend_from_slice(&CG_BUS_EVENT.to_le_bytes());
            d.extend_from_slice(&u16::from(b'.').to_le_bytes());
            d.extend_from_slice(&[0u8; 4]);
            d.extend_from_slice(&(*record as u32).to_le_bytes());
            d.extend_from_slice(&0u32.to_le_bytes());
            let cg = b.add(b"##CG", &[0, time, acq_name, si, 0, 0], &d);
            match k {
                0 => b.link(dg, 1, cg),
                _ => b.link(groups[k - 1], 0, cg),
            }
            groups[k] = cg;
        }
        b.buf.resize(b.buf.len().next_multiple_of(8), 0);
        let dt_at = b.base + b.buf.len() as u64;
        b.link(dg, 2, dt_at);
        // Identification: unfinalised until `finish` (cycle counts, last DT length).
        let mut id = Vec::with_capacity(ID_BLOCK);
        id.extend_from_slice(b"UnFinMF 4.10    sideslip");
        id.extend_from_slice(&[0u8; 4]);
        id.extend_from_slice(&410u16.to_le_bytes());
        id.resize(60, 0);
        id.extend_from_slice(&(1u16 | 4).to_le_bytes());
        id.extend_from_slice(&0u16.to_le_bytes());
        out.write_all(&id)?;
        out.write_all(&b.buf)?;
        out.write_all(b"##DT\0\0\0\0")?;
        out.write_all(&(HEADER as u64).to_le_bytes())?;
        out.write_all(&0u64.to_le_bytes())?;
        Ok(Mf4Writer {
            out,
            origin,
            dt_at,
            groups,
            bus_channels,
            counts: [0; 3],
            data_len: 0,
            start_ns: None,
            channels: ChannelNumbers::default(),
            comments: Vec::new(),
            record: Vec::with_capacity(1 + DATA_RECORD),
        })
    }

    /// Writes one frame.
    pub fn write(
        &mut self,
        timestamp: Timestamp,
        interface: &str,
        frame: &Frame,
    ) -> io::Result<()> {
        let start = *self.start_ns.get_or_insert(timestamp.0);
        let (channel, named) = self.channels.number(interface);
        if let Some(c) = named {
            self.comments.push(c);
        }
        let channel = u16::try_from(channel).map_err(|_| {
            io::Error::new(io::ErrorKind::InvalidInput, "more than 65535 interfaces")
        })?;
        let (id, ide) = match frame.id() {
            CanId::Standard(i) => (u32::from(i), 0u8),
            CanId::Extended(i) => (i, 1),
        };
        let r = &mut self.record;
        r.clear();
        let group = match frame.kind() {
            FrameKind::Data => 0,
            FrameKind::Remote => 1,
            FrameKind::Error => 2,
        };
        r.push(group as u8 + 1);
        r.extend_from_slice(&((timestamp.0 - start) as f64 / 1e9).to_le_bytes());
        r.extend_from_slice(&channel.to_le_bytes());
        let len = frame.len() as u8;
        match frame.kind() {
            FrameKind::Data => {
                let (dlc, fd) = match frame.fd_flags() {
                    Some(f) => (
                        FD_LENGTHS
                            .iter()
                            .position(|n| *n == frame.len())
                            .expect("FD length") as u8,
                        Some(f),
                    ),
                    None => (frame.raw_dlc().unwrap_or(len), None),
                };
                r.extend_from_slice(&id.to_le_bytes());
                r.extend_from_slice(&[ide, dlc, len, 0]);
                let f = fd.unwrap_or(0);
                r.extend_from_slice(&[u8::from(fd.is_some()), f & 1, (f >> 1) & 1]);
                let mut d = [0u8; 64];
                d[..frame.data().len()].copy_from_slice(frame.data());
                r.extend_from_slice(&d);
            }
            FrameKind::Remote => {
                r.extend_from_slice(&id.to_le_bytes());
                r.extend_from_slice(&[ide, len, len, 0]);
            }
            FrameKind::Error => {
                // The ID of the frame in error is unknown; the class is ours.
                r.extend_from_slice(&0u32.to_le_bytes());
                r.extend_from_slice(&[0, len, len, 0, 0]);
                r.extend_from_slice(&id.to_le_bytes());
                let mut d = [0u8; 8];
                d[..frame.data().len()].copy_from_slice(frame.data());
                r.extend_from_slice(&d);
            }
        }
        self.out.write_all(r)?;
        self.data_len += r.len() as u64;
        self.counts[group] += 1;
        Ok(())
    }

    fn patch(&mut self, at: u64, bytes: &[u8]) -> io::Result<()> {
        self.out.seek(SeekFrom::Start(self.origin + at))?;
        self.out.write_all(bytes)
    }

    /// Completes the file (counts, lengths, start time, names) and returns the output.
    pub fn finish(mut self) -> io::Result<W> {
        let end = self.dt_at + HEADER as u64 + self.data_len;
        // The interface names: a text block after the data, 8-byte aligned.
        let mut tail = vec![0u8; (end.next_multiple_of(8) - end) as usize];
        let comment_at = end.next_multiple_of(8);
        let mut b = Blocks {
            base: comment_at,
            buf: Vec::new(),
        };
        b.text(&self.comments.join("\n"));
        tail.extend_from_slice(&b.buf);
        self.out.write_all(&tail)?;
        let file_end = self.out.stream_position()?;
        self.patch(
            self.dt_at + DT_LENGTH,
            &(HEADER as u64 + self.data_len).to_le_bytes(),
        )?;
        for k in 0..3 {
            self.patch(
                self.groups[k] + CG_CYCLE_COUNT,
                &self.counts[k].to_le_bytes(),
            )?;
            self.patch(
                self.bus_channels[k] + CN_COMMENT_LINK,
                &comment_at.to_le_bytes(),
            )?;
        }
        let start = self.start_ns.unwrap_or(0).max(0) as u64;
        self.patch(ID_BLOCK as u64 + HD_START_TIME, &start.to_le_bytes())?;
        self.patch(0, b"MDF     ")?;
        self.patch(60, &[0u8; 4])?;
        self.out.seek(SeekFrom::Start(file_end))?;
        self.out.flush()?;
        Ok(self.out)
    }
}

impl<W: Write + Seek> FrameSink<W> for Mf4Writer<W> {
    fn write(&mut self, timestamp: Timestamp, interface: &str, frame: &Frame) -> io::Result<()> {
        Mf4Writer::write(self, timestamp, interface, frame)
    }

    fn finish(self: Box<Self>) -> io::Result<W> {
        Mf4Writer::finish(*self)
    }
}
