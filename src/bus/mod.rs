//! A bus: where the estimator's frames come from and where its output goes. SocketCAN
//! ([`socket`]), a candump log ([`log`]) and memory ([`memory`], for in-process tests of
//! the daemon) implement the same [`Bus`] trait, so the daemon's loop runs on any of them.

pub mod log;
pub mod memory;
pub mod socket;
pub mod stamp_clock;

use std::future::Future;
use std::io;

use crate::can::frame::{CanId, Frame, Timestamp};

pub use socket::{SocketCan, SocketCanBus};

/// ARPHRD_CAN, the link type of CAN interfaces in /sys/class/net/*/type.
pub const ARPHRD_CAN: u32 = 280;

/// Why an interface cannot be used at all (at start-up: a typo, not a transient fault).
#[derive(Debug, thiserror::Error)]
pub enum OpenError {
    /// No interface of that name.
    #[error(
        "{0}: no such network interface (see `ip link show`; for a test bus: `modprobe vcan && ip link add dev {0} type vcan && ip link set up {0}`)"
    )]
    NoSuchInterface(String),
    /// The interface is not CAN.
    #[error("{name}: not a CAN interface (link type {link_type}, CAN is {ARPHRD_CAN})")]
    NotCan {
        /// Interface.
        name: String,
        /// What sysfs says.
        link_type: u32,
    },
    /// The socket could not be opened or configured.
    #[error("{name}: cannot open a CAN socket: {source}")]
    Socket {
        /// Interface.
        name: String,
        /// Cause.
        source: io::Error,
    },
}

/// Bus faults the controller reports in error frames.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum BusFault {
    /// The controller went bus-off.
    BusOff,
    /// Error-passive (receive or transmit error counter above 127).
    ErrorPassive,
    /// Error-warning level (counter above 96).
    ErrorWarning,
    /// Back to error-active.
    ErrorActive,
    /// The controller restarted after bus-off.
    Restarted,
    /// Anything else (lost arbitration, protocol violation, no ACK, ...), as text.
    Other(String),
}

/// What a receive returns.
#[derive(Clone, Debug, PartialEq)]
pub enum BusEvent {
    /// A data or remote frame with the kernel's receive time.
    Frame(Timestamp, Frame),
    /// An error frame, decoded.
    Fault(Timestamp, Vec<BusFault>),
    /// The interface stopped carrying frames (down or deleted); the bus is reopening.
    Lost(String),
    /// The interface is back and the socket reopened.
    Restored,
    /// A finite source (a log, a closed memory wire) has no more frames.
    End,
}

/// Why a frame was not sent.
#[derive(Debug, thiserror::Error)]
pub enum SendError {
    /// The interface is down, gone or its queue full; the frame is dropped and the bus
    /// will reopen the socket when the interface returns.
    #[error("{name}: frame not sent: {source}")]
    Unavailable {
        /// Interface.
        name: String,
        /// Cause.
        source: io::Error,
    },
    /// The frame cannot be expressed for the kernel (never for frames we built).
    #[error("frame cannot be sent: {0}")]
    Invalid(String),
}

/// What the timestamps of received frames are.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum Stamps {
    /// Receive times on this machine's realtime clock: they may step (NTP), so the
    /// daemon maps them onto a continuous clock (`bus::stamp_clock`).
    Live,
    /// Recorded times (a log): used exactly as they are, so a replay is reproducible.
    Recorded,
}

/// A CAN bus seen from one node: receive frames and events, send frames.
pub trait Bus {
    /// The interface name (for log lines).
    fn name(&self) -> &str;
    /// The next frame or event; waits as long as it takes (a lost interface is reopened
    /// inside). [`BusEvent::End`] once a finite source is exhausted.
    fn recv(&mut self) -> impl Future<Output = BusEvent>;
    /// Sends a frame now, without waiting; a frame that cannot go out now is dropped and
    /// reported as [`SendError::Unavailable`].
    fn try_send(&mut self, frame: &Frame) -> Result<(), SendError>;
    /// What the stamps of received frames are.
    fn stamps(&self) -> Stamps {
        Stamps::Live
    }
}

/// Opens buses by interface name with kernel-side ID filters (the daemon opens one at
/// start and again when a reload changes the interface or the IDs).
pub trait Connect {
    /// The bus it opens.
    type Bus: Bus;
    /// Opens `interface` receiving only `ids` (empty: everything; error frames always).
    fn open(&mut self, interface: &str, ids: &[CanId]) -> Result<Self::Bus, OpenError>;
}

impl OpenError {
    /// True when waiting cannot help: the interface exists but is not CAN, or the
    /// process may not open CAN sockets. A missing interface may still appear (a USB
    /// adapter, a late vcan), and other socket errors may pass.
    pub fn is_permanent(&self) -> bool {
        match self {
            OpenError::NoSuchInterface(_) => false,
            OpenError::NotCan { .. } => true,
            OpenError::Socket { source, .. } => {
                source.kind() == io::ErrorKind::PermissionDenied
                    // EAFNOSUPPORT, EPROTONOSUPPORT: the kernel has no CAN.
                    || matches!(source.raw_os_error(), Some(97) | Some(93))
            }
        }
    }
}
