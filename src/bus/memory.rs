//! A bus in memory, for running the daemon's loop in-process (tests): the test holds a
//! [`MemoryTap`] and injects frames and events onto the wire; every [`MemoryBus`] opened
//! from the [`MemoryNet`] hears them through its own ID filters (as the kernel's filters
//! would pass them), and what a bus sends comes out at the tap. The net records every
//! open with its filters, and can play a missing or a non-CAN interface.

use std::sync::{Arc, Mutex};

use tokio::sync::{broadcast, mpsc};

use super::{Bus, BusEvent, Connect, OpenError, SendError};
use crate::can::frame::{CanId, Frame, Timestamp};

/// Events the wire holds for a slow reader before it reports an overrun.
const WIRE_CAPACITY: usize = 1 << 16;

/// What opening the interface finds.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum Link {
    /// No such interface (yet).
    Missing,
    /// An interface that is not CAN (an Ethernet port).
    NotCan,
    /// A CAN interface.
    Can,
}

#[derive(Debug)]
struct Shared {
    link: Link,
    opened: Vec<Vec<CanId>>,
}

/// Opens [`MemoryBus`]es on one wire.
#[derive(Clone, Debug)]
pub struct MemoryNet {
    name: String,
    wire: broadcast::Sender<BusEvent>,
    sent: mpsc::UnboundedSender<Frame>,
    shared: Arc<Mutex<Shared>>,
    opened: Arc<tokio::sync::Notify>,
}

/// The test's end of the wire.
#[derive(Debug)]
pub struct MemoryTap {
    net: MemoryNet,
    sent: mpsc::UnboundedReceiver<Frame>,
}

/// One node's view of the wire.
#[derive(Debug)]
pub struct MemoryBus {
    name: String,
    rx: broadcast::Receiver<BusEvent>,
    sent: mpsc::UnboundedSender<Frame>,
    filters: Vec<CanId>,
}

/// A wire with one interface called `name`, present and CAN.
pub fn network(name: &str) -> (MemoryNet, MemoryTap) {
    let (wire, _) = broadcast::channel(WIRE_CAPACITY);
    let (sent, sent_rx) = mpsc::unbounded_channel();
    let net = MemoryNet {
        name: name.to_owned(),
        wire,
        sent,
        shared: Arc::new(Mutex::new(Shared {
            link: Link::Can,
            opened: Vec::new(),
        })),
        opened: Arc::new(tokio::sync::Notify::new()),
    };
    let tap = MemoryTap {
        net: net.clone(),
        sent: sent_rx,
    };
    (net, tap)
}

impl Connect for MemoryNet {
    type Bus = MemoryBus;
    fn open(&mut self, interface: &str, ids: &[CanId]) -> Result<MemoryBus, OpenError> {
        let mut shared = self.shared.lock().expect("not poisoned");
        match (interface == self.name, shared.link) {
            (false, _) | (true, Link::Missing) => {
                return Err(OpenError::NoSuchInterface(interface.to_owned()));
            }
            (true, Link::NotCan) => {
                return Err(OpenError::NotCan {
                    name: interface.to_owned(),
                    link_type: 1, // ARPHRD_ETHER
                });
            }
            (true, Link::Can) => {}
        }
        shared.opened.push(ids.to_vec());
        self.opened.notify_waiters();
        Ok(MemoryBus {
            name: interface.to_owned(),
            rx: self.wire.subscribe(),
            sent: self.sent.clone(),
            filters: ids.to_vec(),
        })
    }
}

impl MemoryTap {
    /// Puts a data frame on the wire, stamped `t_ns`.
    pub fn frame(&self, t_ns: i64, frame: &Frame) {
        self.event(BusEvent::Frame(Timestamp(t_ns), *frame));
    }

    /// Puts any event on the wire (every open bus hears it).
    pub fn event(&self, event: BusEvent) {
        // No receiver yet is not an error: nobody listens, as on a real bus.
        let _ = self.net.wire.send(event);
    }

    /// The next frame some bus sent; `None` when every bus and the net are gone.
    pub async fn sent(&mut self) -> Option<Frame> {
        self.sent.recv().await
    }

    /// A frame sent already, without waiting.
    pub fn try_sent(&mut self) -> Option<Frame> {
        self.sent.try_recv().ok()
    }

    /// Sets what opening the interface finds from now on.
    pub fn set_link(&self, link: Link) {
        self.net.shared.lock().expect("not poisoned").link = link;
    }

    /// The filters of every successful open so far, in order.
    pub fn opened(&self) -> Vec<Vec<CanId>> {
        self.net.shared.lock().expect("not poisoned").opened.clone()
    }

    /// Waits until at least `n` buses have been opened.
    pub async fn wait_opened(&self, n: usize) {
        loop {
            let notified = self.net.opened.notified();
            if self.opened().len() >= n {
                return;
            }
            notified.await;
        }
    }
}

impl Bus for MemoryBus {
    fn name(&self) -> &str {
        &self.name
    }

    async fn recv(&mut self) -> BusEvent {
        loop {
            match self.rx.recv().await {
                Ok(BusEvent::Frame(t, f)) => {
                    if self.filters.is_empty() || self.filters.contains(&f.id()) {
                        return BusEvent::Frame(t, f);
                    }
                }
                Ok(other) => return other,
                Err(broadcast::error::RecvError::Lagged(n)) => {
                    return BusEvent::Lost(format!("memory wire overrun: {n} events lost"));
                }
                Err(broadcast::error::RecvError::Closed) => return BusEvent::End,
            }
        }
    }

    fn try_send(&mut self, frame: &Frame) -> Result<(), SendError> {
        self.sent.send(*frame).map_err(|_| SendError::Unavailable {
            name: self.name.clone(),
            source: std::io::Error::from(std::io::ErrorKind::BrokenPipe),
        })
    }
}
