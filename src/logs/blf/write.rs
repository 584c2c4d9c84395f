//! Vector BLF logs, written: the layout [`super::blf`] reads and python-can writes.
//!
//! Frames go into 128 KiB log containers, each zlib-compressed as it fills, so a log of
//! any length is written in constant memory. Object times are nanoseconds after the
//! first frame's millisecond (the header's SYSTEMTIME has ms), so every frame keeps its
//! nanosecond. The header's size, object count and stop time are known only at the
//! end: `finish` seeks back to complete it, so the output must be a file, not a pipe.
//!
//! Interface names: see [`crate::logs::channels`]; the naming comment is an `APP_TEXT`
//! object (type 65, source 0: a measurement comment). An error frame is written as a
//! `CAN_ERROR_EXT` with its data bytes; its SocketCAN error class has no place in BLF.

use std::io::{self, Seek, SeekFrom, Write};

use flate2::Compression;
use flate2::write::ZlibEncoder;

use super::read::{
    APP_TEXT, CAN_ERROR_EXT, CAN_FD_MESSAGE, CAN_MESSAGE, CAN_MSG_EXT, FILE_HEADER_SIZE,
    LOG_CONTAINER, REMOTE_FLAG,
};
use crate::can::frame::{CanId, FD_LENGTHS, Frame, FrameKind, Timestamp};
use crate::logs::FrameSink;
use crate::logs::channels::ChannelNumbers;

const CONTAINER_BYTES: usize = 128 * 1024;
const NS_PER_MS: i64 = 1_000_000;
/// Object header version 1 (base + flags, client, version, time): 32 bytes.
const OBJ_HEADER_V1: usize = 32;
const TIME_ONE_NANS: u32 = 2;
const EDL: u8 = 1;
const BRS: u8 = 2;
const ESI: u8 = 4;

/// Writes frames as a BLF log.
pub struct BlfWriter<W: Write + Seek> {
    out: W,
    /// Where the header is.
    origin: u64,
    container: Vec<u8>,
    start_ns: Option<i64>,
    stop_ns: i64,
    objects: u32,
    /// Uncompressed size of everything written, as the header counts it.
    uncompressed: u64,
    channels: ChannelNumbers,
}

impl<W: Write + Seek> BlfWriter<W> {
    /// Starts a log on `out` (at its current position), which must be able to seek.
    pub fn new(mut out: W) -> io::Result<Self> {
        let origin = out
            .stream_position()
            .map_err(|e| crate::logs::unseekable("Vector BLF", e))?;
        out.write_all(&[0u8; FILE_HEADER_SIZE])?;
        Ok(BlfWriter {
            out,
            origin,
            container: Vec::with_capacity(CONTAINER_BYTES + 256),
            start_ns: None,
            stop_ns: 0,
            objects: 0,
            uncompressed: FILE_HEADER_SIZE as u64,
            channels: ChannelNumbers::default(),
        })
    }

    /// Writes one frame.
    pub fn write(
        &mut self,
        timestamp: Timestamp,
        interface: &str,
        frame: &Frame,
    ) -> io::Result<()> {
        let start = *self
            .start_ns
            .get_or_insert(timestamp.0.div_euclid(NS_PER_MS) * NS_PER_MS);
        let t = u64::try_from(timestamp.0 - start).map_err(|_| {
            io::Error::new(
                io::ErrorKind::InvalidInput,
                "BLF times cannot go before the first frame's millisecond",
            )
        })?;
        self.stop_ns = self.stop_ns.max(timestamp.0);
        let (channel, named) = self.channels.number(interface);
        if let Some(comment) = named {
            let mut body = Vec::with_capacity(16 + comment.len());
            body.extend_from_slice(&0u32.to_le_bytes()); // source: measurement comment
            body.extend_from_slice(&0u32.to_le_bytes());
            body.extend_from_slice(&(comment.len() as u32).to_le_bytes());
            body.extend_from_slice(&0u32.to_le_bytes());
            body.extend_from_slice(comment.as_bytes());
            self.object(APP_TEXT, t, &body)?;
        }
        let channel = u16::try_from(channel).map_err(|_| {
            io::Error::new(io::ErrorKind::InvalidInput, "more than 65535 interfaces")
        })?;
        let id = match frame.id() {
            CanId::Standard(i) => u32::from(i),
            CanId::Extended(i) => i | CAN_MSG_EXT,
        };
        let mut body = Vec::with_capacity(84);
        body.extend_from_slice(&channel.to_le_bytes());
        match (frame.kind(), frame.fd_flags()) {
            (FrameKind::Error, _) => {
                let data = frame.data();
                body.extend_from_slice(&0u16.to_le_bytes()); // length
                body.extend_from_slice(&0u32.to_le_bytes()); // flags
                body.extend_from_slice(&[0, 0, data.len() as u8, 0]); // ecc, position, dlc
                body.extend_from_slice(&0u32.to_le_bytes()); // frame length
                body.extend_from_slice(&0u32.to_le_bytes()); // id
                body.extend_from_slice(&[0u8; 4]); // extended flags, reserved
                let mut d = [0u8; 8];
                d[..data.len()].copy_from_slice(data);
                body.extend_from_slice(&d);
                self.object(CAN_ERROR_EXT, t, &body)
            }
            (kind, None) => {
                let (flags, dlc) = match kind {
                    FrameKind::Remote => (REMOTE_FLAG, frame.len() as u8),
                    _ => (0, frame.raw_dlc().unwrap_or(frame.len() as u8)),
                };
                body.extend_from_slice(&[flags, dlc]);
                body.extend_from_slice(&id.to_le_bytes());
                let mut d = [0u8; 8];
                d[..frame.data().len()].copy_from_slice(frame.data());
                body.extend_from_slice(&d);
                self.object(CAN_MESSAGE, t, &body)
            }
            (_, Some(fd)) => {
                let dlc = FD_LENGTHS
                    .iter()
                    .position(|n| *n == frame.len())
                    .expect("an FD frame has an FD length") as u8;
                let mut fd_flags = EDL;
                if fd & 1 != 0 {
                    fd_flags |= BRS;
                }
                if fd & 2 != 0 {
                    fd_flags |= ESI;
                }
                body.extend_from_slice(&[0, dlc]);
                body.extend_from_slice(&id.to_le_bytes());
                body.extend_from_slice(&0u32.to_le_bytes()); // frame length
                body.extend_from_slice(&[0, fd_flags, frame.len() as u8, 0, 0, 0, 0, 0]);
                let mut d = [0u8; 64];
                d[..frame.len()].copy_from_slice(frame.data());
                body.extend_from_slice(&d);
                self.object(CAN_FD_MESSAGE, t, &body)
            }
        }
    }

    /// Appends one inner object (version 1 header, times in ns) to the container.
    fn object(&mut self, kind: u32, t_ns: u64, body: &[u8]) -> io::Result<()> {
        let size = OBJ_HEADER_V1 + body.len();
        let c = &mut self.container;
        c.extend_from_slice(b"LOBJ");
        c.extend_from_slice(&(OBJ_HEADER_V1 as u16).to_le_bytes());
        c.extend_from_slice(&1u16.to_le_bytes());
        c.extend_from_slice(&(size as u32).to_le_bytes());
        c.extend_from_slice(&kind.to_le_bytes());
        c.extend_from_slice(&TIME_ONE_NANS.to_le_bytes());
        c.extend_from_slice(&0u16.to_le_bytes()); // client index
        c.extend_from_slice(&0u16.to_le_bytes()); // object version
        c.extend_from_slice(&t_ns.to_le_bytes());
        c.extend_from_slice(body);
        c.resize(c.len() + (4 - size % 4) % 4, 0);
        self.objects += 1;
        if self.container.len() >= CONTAINER_BYTES {
            self.flush_container()?;
        }
        Ok(())
    }

    /// Compresses the container's objects and writes them as one log container.
    fn flush_container(&mut self) -> io::Result<()> {
        if self.container.is_empty() {
            return Ok(());
        }
        let mut z = ZlibEncoder::new(Vec::new(), Compression::default());
        z.write_all(&self.container)?;
        let data = z.finish()?;
        let size = 32 + data.len();
        let mut head = Vec::with_capacity(32);
        head.extend_from_slice(b"LOBJ");
        head.extend_from_slice(&16u16.to_le_bytes());
        head.extend_from_slice(&1u16.to_le_bytes());
        head.extend_from_slice(&(size as u32).to_le_bytes());
        head.extend_from_slice(&LOG_CONTAINER.to_le_bytes());
        head.extend_from_slice(&2u16.to_le_bytes()); // zlib
        head.extend_from_slice(&[0u8; 6]);
        head.extend_from_slice(&(self.container.len() as u32).to_le_bytes());
        head.extend_from_slice(&[0u8; 4]);
        self.out.write_all(&head)?;
        self.out.write_all(&data)?;
        // Padding as Vector's and python-can's writers do it: size % 4 bytes.
        self.out.write_all(&[0u8; 3][..size % 4])?;
        self.uncompressed += 32 + self.container.len() as u64;
        self.container.clear();
        Ok(())
    }

    /// Writes the last container, completes the header and returns the output.
    pub fn finish(mut self) -> io::Result<W> {
        self.flush_container()?;
        let end = self.out.stream_position()?;
        let start = self.start_ns.unwrap_or(0);
        let mut h = Vec::with_capacity(FILE_HEADER_SIZE);
        h.extend_from_slice(b"LOGG");
        h.extend_from_slice(&(FILE_HEADER_SIZE as u32).to_le_bytes());
        // Application 0 (unknown) 0.0.0, BLF format 2.6.8.1 (as python-can writes).
        h.extend_from_slice(&[0, 0, 0, 0, 2, 6, 8, 1]);
        h.extend_from_slice(&(end - self.origin).to_le_bytes());
        h.extend_from_slice(&self.uncompressed.to_le_bytes());
        h.extend_from_slice(&self.objects.to_le_bytes());
        h.extend_from_slice(&0u32.to_le_bytes());
        h.extend_from_slice(&systemtime(self.start_ns.map(|_| start)));
        h.extend_from_slice(&systemtime(self.start_ns.map(|_| self.stop_ns)));
        h.resize(FILE_HEADER_SIZE, 0);
        self.out.seek(SeekFrom::Start(self.origin))?;
        self.out.write_all(&h)?;
        self.out.seek(SeekFrom::Start(end))?;
        self.out.flush()?;
        Ok(self.out)
    }
}

/// A time as a Windows SYSTEMTIME in UTC (all zero for none).
fn systemtime(ns: Option<i64>) -> [u8; 16] {
    use chrono::{Datelike, Timelike};
    let mut out = [0u8; 16];
    let Some(t) = ns.map(chrono::DateTime::from_timestamp_nanos) else {
        return out;
    };
    let fields = [
        t.year() as u16,
        t.month() as u16,
        t.weekday().num_days_from_sunday() as u16,
        t.day() as u16,
        t.hour() as u16,
        t.minute() as u16,
        t.second() as u16,
        (t.nanosecond() / 1_000_000).min(999) as u16,
    ];
    for (k, v) in fields.iter().enumerate() {
        out[2 * k..2 * k + 2].copy_from_slice(&v.to_le_bytes());
    }
    out
}

impl<W: Write + Seek> FrameSink<W> for BlfWriter<W> {
    fn write(&mut self, timestamp: Timestamp, interface: &str, frame: &Frame) -> io::Result<()> {
        BlfWriter::write(self, timestamp, interface, frame)
    }

    fn finish(self: Box<Self>) -> io::Result<W> {
        BlfWriter::finish(*self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::logs::Stream;
    use crate::logs::blf::read::BlfReader;
    use std::io::Cursor;

    #[test]
    fn many_containers_read_back_and_the_header_is_completed() {
        let id = CanId::standard(0x130).unwrap();
        let t0 = 1_765_000_000_123_456_789i64;
        let mut w = BlfWriter::new(Cursor::new(Vec::new())).unwrap();
        let n = 10_000u32;
        for k in 0..n {
            let f = Frame::new(id, &k.to_le_bytes()).unwrap();
            let iface = if k % 2 == 0 { "vcan0" } else { "vcan1" };
            w.write(Timestamp(t0 + i64::from(k) * 1_000_001), iface, &f)
                .unwrap();
        }
        let bytes = w.finish().unwrap().into_inner();
        // 10,000 objects of 48 bytes and two comments: four 128 KiB containers.
        let containers = bytes.windows(4).filter(|w| *w == b"LOBJ").count();
        assert_eq!(containers, 4);
        assert_eq!(&bytes[8..16], &[0, 0, 0, 0, 2, 6, 8, 1]);
        assert_eq!(
            u64::from_le_bytes(bytes[16..24].try_into().unwrap()),
            bytes.len() as u64
        );
        assert_eq!(u32::from_le_bytes(bytes[32..36].try_into().unwrap()), n + 2);
        let back: Vec<_> = BlfReader::new(&bytes[..], "x.blf")
            .unwrap()
            .map(Result::unwrap)
            .collect();
        assert_eq!(back.len(), n as usize);
        for (k, f) in back.iter().enumerate() {
            assert_eq!(f.timestamp.0, t0 + k as i64 * 1_000_001);
            assert_eq!(f.frame.data(), (k as u32).to_le_bytes());
            assert_eq!(f.interface, if k % 2 == 0 { "vcan0" } else { "vcan1" });
        }
    }

    #[test]
    fn a_stream_or_an_earlier_frame_is_refused() {
        let e = BlfWriter::new(Stream(Vec::new()))
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("must be written to a file that can seek"), "{e}");
        let mut w = BlfWriter::new(Cursor::new(Vec::new())).unwrap();
        let f = Frame::new(CanId::standard(1).unwrap(), &[]).unwrap();
        w.write(Timestamp(5_000_000), "can0", &f).unwrap();
        let e = w.write(Timestamp(4_999_999), "can0", &f).unwrap_err();
        assert!(
            e.to_string()
                .contains("before the first frame's millisecond")
        );
    }
}
