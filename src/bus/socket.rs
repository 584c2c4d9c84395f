//! A SocketCAN interface as a bus: open by name, send, receive with the kernel's receive
//! timestamp, kernel-side ID filters, error frames as typed events, and a reopen loop
//! that survives the interface going down, being deleted and being created again.
//!
//! Built on the socketcan crate's tokio CAN FD socket (classic and FD frames both).

use std::io;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use socketcan::{CanAnyFrame, CanFilter, EmbeddedFrame, ExtendedId, Id, SocketOptions, StandardId};

use super::{ARPHRD_CAN, Bus, BusEvent, BusFault, Connect, OpenError, SendError};
use crate::can::frame::{CanId, Frame, FrameKind, Timestamp};

/// A SocketCAN interface.
pub struct SocketCanBus {
    name: String,
    socket: Option<socketcan::tokio::CanFdSocket>,
    /// Kernel index of the interface the socket is bound to: a re-created interface of
    /// the same name has a new one, and the old socket never hears from it.
    ifindex: Option<u32>,
    filters: Vec<CanId>,
    last_reopen: Option<std::time::Instant>,
    /// A `Lost` was reported and no `Restored` yet.
    lost: bool,
    /// When the receive side next reads the interface's state from sysfs: on a timer,
    /// not per frame (two sysfs reads per frame were most of the daemon's CPU time).
    next_link_check: tokio::time::Instant,
}

/// How often a lost interface is looked for again.
pub const REOPEN_INTERVAL: Duration = Duration::from_millis(100);
/// How often a receiving bus checks its interface's state. A raw socket hears of the
/// interface going down or away only through a socket error, which tokio reports only
/// with the next frame; the check makes `Lost` and `Restored` timely.
pub const LINK_CHECK_INTERVAL: Duration = Duration::from_millis(200);

/// What sysfs says about an interface.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
enum Link {
    Gone,
    Down,
    Up(u32),
}

fn link(name: &str) -> Link {
    match std::fs::read_to_string(format!("/sys/class/net/{name}/ifindex"))
        .ok()
        .and_then(|s| s.trim().parse().ok())
    {
        None => Link::Gone,
        Some(_) if !is_up(name) => Link::Down,
        Some(i) => Link::Up(i),
    }
}

fn link_type(name: &str) -> Option<u32> {
    std::fs::read_to_string(format!("/sys/class/net/{name}/type"))
        .ok()?
        .trim()
        .parse()
        .ok()
}

/// True when the interface exists and is administratively up (IFF_UP).
fn is_up(name: &str) -> bool {
    std::fs::read_to_string(format!("/sys/class/net/{name}/flags"))
        .ok()
        .and_then(|s| u32::from_str_radix(s.trim().trim_start_matches("0x"), 16).ok())
        .is_some_and(|f| f & 1 != 0)
}

fn to_socketcan_id(id: CanId) -> Option<Id> {
    match id {
        CanId::Standard(v) => StandardId::new(v).map(Id::Standard),
        CanId::Extended(v) => ExtendedId::new(v).map(Id::Extended),
    }
}

fn from_socketcan_id(id: Id) -> CanId {
    match id {
        Id::Standard(s) => CanId::Standard(s.as_raw()),
        Id::Extended(e) => CanId::Extended(e.as_raw()),
    }
}

fn timestamp(t: SystemTime) -> Timestamp {
    match t.duration_since(UNIX_EPOCH) {
        Ok(d) => Timestamp(d.as_nanos() as i64),
        Err(e) => Timestamp(-(e.duration().as_nanos() as i64)),
    }
}

/// Our frame in the kernel's form.
pub fn to_kernel_frame(frame: &Frame) -> Result<CanAnyFrame, SendError> {
    let id = to_socketcan_id(frame.id())
        .ok_or_else(|| SendError::Invalid(format!("identifier {}", frame.id())))?;
    let bad = || SendError::Invalid(format!("{frame:?}"));
    Ok(match (frame.kind(), frame.fd_flags()) {
        (FrameKind::Remote, _) => CanAnyFrame::Remote(
            socketcan::CanRemoteFrame::new_remote(id, frame.len()).ok_or_else(bad)?,
        ),
        (FrameKind::Error, _) => {
            return Err(SendError::Invalid(
                "error frames are the controller's, not ours to send".into(),
            ));
        }
        (_, Some(flags)) => {
            let f = socketcan::id::FdFlags::from_bits_truncate(flags);
            CanAnyFrame::Fd(socketcan::CanFdFrame::with_flags(id, frame.data(), f).ok_or_else(bad)?)
        }
        (_, None) => {
            CanAnyFrame::Normal(socketcan::CanDataFrame::new(id, frame.data()).ok_or_else(bad)?)
        }
    })
}

/// The kernel's frame in our form; `None` for an error frame (see [`faults`]).
pub fn from_kernel_frame(frame: &CanAnyFrame) -> Option<Frame> {
    match frame {
        CanAnyFrame::Normal(f) => Frame::new(from_socketcan_id(f.id()), f.data()).ok(),
        CanAnyFrame::Remote(f) => Frame::new_remote(from_socketcan_id(f.id()), f.dlc() as u8).ok(),
        CanAnyFrame::Fd(f) => {
            Frame::new_fd(from_socketcan_id(f.id()), f.flags().bits() & 0x3, f.data()).ok()
        }
        CanAnyFrame::Error(_) => None,
    }
}

/// The faults an error frame reports.
pub fn faults(frame: &socketcan::CanErrorFrame) -> Vec<BusFault> {
    use socketcan::errors::{ControllerProblems as P, ErrorCause};
    let err = socketcan::CanError::from(*frame);
    let mut out = Vec::new();
    for cause in err.causes() {
        match cause {
            ErrorCause::BusOff => out.push(BusFault::BusOff),
            ErrorCause::Restarted => out.push(BusFault::Restarted),
            ErrorCause::Controller(p) => {
                if p.intersects(P::RX_PASSIVE | P::TX_PASSIVE) {
                    out.push(BusFault::ErrorPassive);
                }
                if p.intersects(P::RX_WARNING | P::TX_WARNING) {
                    out.push(BusFault::ErrorWarning);
                }
                if p.contains(P::ACTIVE) {
                    out.push(BusFault::ErrorActive);
                }
                if p.intersects(P::RX_OVERFLOW | P::TX_OVERFLOW) {
                    out.push(BusFault::Other(format!("{p}")));
                }
            }
            other => out.push(BusFault::Other(other.to_string())),
        }
    }
    out
}

impl SocketCanBus {
    /// Opens interface `name`; fails when it does not exist or is not CAN.
    pub fn open(name: &str) -> Result<SocketCanBus, OpenError> {
        Self::open_filtered(name, &[])
    }

    /// Opens `name` receiving only `ids` (kernel-side filters; empty: everything).
    /// Error frames are always received.
    pub fn open_filtered(name: &str, ids: &[CanId]) -> Result<SocketCanBus, OpenError> {
        match link_type(name) {
            None => return Err(OpenError::NoSuchInterface(name.to_owned())),
            Some(ARPHRD_CAN) => {}
            Some(t) => {
                return Err(OpenError::NotCan {
                    name: name.to_owned(),
                    link_type: t,
                });
            }
        }
        let mut bus = SocketCanBus {
            name: name.to_owned(),
            socket: None,
            ifindex: None,
            filters: ids.to_vec(),
            last_reopen: None,
            next_link_check: tokio::time::Instant::now(),
            lost: false,
        };
        bus.socket = Some(bus.make_socket().map_err(|source| OpenError::Socket {
            name: name.to_owned(),
            source,
        })?);
        Ok(bus)
    }

    /// The interface name.
    pub fn name(&self) -> &str {
        &self.name
    }

    fn make_socket(&mut self) -> io::Result<socketcan::tokio::CanFdSocket> {
        self.ifindex = match link(&self.name) {
            Link::Up(i) => Some(i),
            _ => std::fs::read_to_string(format!("/sys/class/net/{}/ifindex", self.name))
                .ok()
                .and_then(|s| s.trim().parse().ok()),
        };
        let s = socketcan::tokio::CanFdSocket::open(&self.name)?;
        s.set_recv_timestamp(true)?;
        s.set_error_filter_accept_all()?;
        if !self.filters.is_empty() {
            let f: Vec<CanFilter> = self
                .filters
                .iter()
                .map(|id| match id {
                    CanId::Standard(v) => CanFilter::new(u32::from(*v), libc_masks::SFF_EXACT),
                    CanId::Extended(v) => {
                        CanFilter::new(*v | libc_masks::EFF_FLAG, libc_masks::EFF_EXACT)
                    }
                })
                .collect();
            s.set_filters(&f)?;
        }
        Ok(s)
    }

    /// Drops the socket after a fault; the next send or receive reopens it.
    fn lose(&mut self) {
        self.socket = None;
        self.lost = true;
    }

    /// Tries to reopen the socket, at most every [`REOPEN_INTERVAL`].
    fn try_reopen(&mut self) -> bool {
        if self.socket.is_some() {
            return true;
        }
        let now = std::time::Instant::now();
        if self.last_reopen.is_some_and(|t| now - t < REOPEN_INTERVAL) {
            return false;
        }
        self.last_reopen = Some(now);
        // Reopen only once the interface is back and up, so `Restored` means usable.
        if link_type(&self.name) != Some(ARPHRD_CAN) || !is_up(&self.name) {
            return false;
        }
        match self.make_socket() {
            Ok(s) => {
                self.socket = Some(s);
                true
            }
            Err(_) => false,
        }
    }

    /// Sends a frame now, without waiting: a full queue, a down or missing interface
    /// drop the frame and report [`SendError::Unavailable`].
    pub fn try_send(&mut self, frame: &Frame) -> Result<(), SendError> {
        let kf = to_kernel_frame(frame)?;
        let unavailable = |name: &str, source| SendError::Unavailable {
            name: name.to_owned(),
            source,
        };
        if !self.try_reopen() {
            return Err(unavailable(
                &self.name,
                io::Error::from_raw_os_error(19 /* ENODEV */),
            ));
        }
        let sock = self.socket.as_ref().expect("reopened above");
        match sock.try_write_frame(&kf) {
            Ok(()) => {
                self.lost = false;
                Ok(())
            }
            Err(e) => {
                // ENODEV/ENXIO: the interface is gone; its index will change when it is
                // re-created, so the socket must be reopened by name.
                if matches!(e.raw_os_error(), Some(19) | Some(6)) {
                    self.lose();
                }
                Err(unavailable(&self.name, e))
            }
        }
    }

    /// Receives the next frame or event, reopening the socket as long as it takes.
    /// An interface that goes down gives one `Lost`, then `Restored` when it is up again
    /// (the socket stays bound); one that is deleted gives `Lost`, and `Restored` once an
    /// interface of the same name exists and is up again (the socket is reopened by name).
    pub async fn recv(&mut self) -> BusEvent {
        loop {
            if self.socket.is_none() {
                if self.try_reopen() {
                    self.lost = false;
                    return BusEvent::Restored;
                }
                tokio::time::sleep(REOPEN_INTERVAL).await;
                continue;
            }
            let now = tokio::time::Instant::now();
            if now >= self.next_link_check {
                self.next_link_check = now + LINK_CHECK_INTERVAL;
                match link(&self.name) {
                    Link::Up(i) if Some(i) == self.ifindex => {
                        if self.lost {
                            self.lost = false;
                            return BusEvent::Restored;
                        }
                    }
                    Link::Down => {
                        if !self.lost {
                            self.lost = true;
                            return BusEvent::Lost(format!("{} is down", self.name));
                        }
                    }
                    // Gone, or re-created with a new index: this socket is dead.
                    _ => {
                        let was_lost = self.lost;
                        self.lose();
                        if !was_lost {
                            return BusEvent::Lost(format!("{} was removed", self.name));
                        }
                        continue;
                    }
                }
            }
            let sock = self.socket.as_ref().expect("checked above");
            tokio::select! {
                r = sock.read_frame_with_timestamp() => match r {
                    Ok((CanAnyFrame::Error(e), t)) => return BusEvent::Fault(timestamp(t), faults(&e)),
                    Ok((f, t)) => {
                        if let Some(frame) = from_kernel_frame(&f) {
                            return BusEvent::Frame(timestamp(t), frame);
                        }
                    }
                    // ENETDOWN: the socket stays bound and works again once the interface
                    // is up; the link check above reports the episode.
                    Err(e) if e.raw_os_error() == Some(100) => {}
                    Err(e) => {
                        let was_lost = self.lost;
                        self.lose();
                        if !was_lost {
                            return BusEvent::Lost(e.to_string());
                        }
                    }
                },
                _ = tokio::time::sleep_until(self.next_link_check) => {}
            }
        }
    }
}

impl Bus for SocketCanBus {
    fn name(&self) -> &str {
        SocketCanBus::name(self)
    }
    fn recv(&mut self) -> impl std::future::Future<Output = BusEvent> {
        SocketCanBus::recv(self)
    }
    fn try_send(&mut self, frame: &Frame) -> Result<(), SendError> {
        SocketCanBus::try_send(self, frame)
    }
}

/// Opens [`SocketCanBus`]es.
#[derive(Copy, Clone, Debug, Default)]
pub struct SocketCan;

impl Connect for SocketCan {
    type Bus = SocketCanBus;
    fn open(&mut self, interface: &str, ids: &[CanId]) -> Result<SocketCanBus, OpenError> {
        SocketCanBus::open_filtered(interface, ids)
    }
}

/// Filter masks from linux/can.h.
mod libc_masks {
    pub const EFF_FLAG: u32 = 0x8000_0000;
    pub const RTR_FLAG: u32 = 0x4000_0000;
    /// Match a standard ID exactly, and only standard frames.
    pub const SFF_EXACT: u32 = 0x7FF | EFF_FLAG | RTR_FLAG;
    /// Match an extended ID exactly, and only extended frames.
    pub const EFF_EXACT: u32 = 0x1FFF_FFFF | EFF_FLAG | RTR_FLAG;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_convert_both_ways() {
        let frames = [
            Frame::new(CanId::Standard(0x123), &[1, 2, 3]).unwrap(),
            Frame::new(CanId::Extended(0x1ABC_DEF0), &[9; 8]).unwrap(),
            Frame::new_fd(CanId::Standard(0x10), 1, &[7; 12]).unwrap(),
            Frame::new_remote(CanId::Standard(0x7FF), 4).unwrap(),
        ];
        for f in frames {
            let k = to_kernel_frame(&f).unwrap();
            assert_eq!(from_kernel_frame(&k), Some(f));
        }
        assert!(to_kernel_frame(&Frame::new_error(4, &[0; 8]).unwrap()).is_err());
    }

    #[test]
    fn error_frames_decode_to_typed_faults() {
        // CAN_ERR_BUSOFF = 0x40; CAN_ERR_CRTL = 0x04 with data[1] = RX_PASSIVE (0x10).
        let bus_off = socketcan::CanErrorFrame::new_error(0x40, &[0; 8]).unwrap();
        assert_eq!(faults(&bus_off), vec![BusFault::BusOff]);
        let passive =
            socketcan::CanErrorFrame::new_error(0x04, &[0, 0x10, 0, 0, 0, 0, 0, 0]).unwrap();
        assert_eq!(faults(&passive), vec![BusFault::ErrorPassive]);
    }

    #[test]
    fn missing_and_non_can_interfaces_are_refused() {
        let e = SocketCanBus::open("nosuchcan7").err().unwrap().to_string();
        assert!(e.contains("no such network interface"), "{e}");
        let e = SocketCanBus::open("lo").err().unwrap().to_string();
        assert!(e.contains("not a CAN interface (link type 772"), "{e}");
    }
}
