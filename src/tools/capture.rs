//! `sideslip capture`: frames from a SocketCAN interface to a candump log, through the
//! same bus type the daemon uses (kernel receive timestamps, kernel-side ID filters,
//! error frames reported, and the interface survived going down or being re-created).

use std::io::Write;
use std::time::Duration;

use crate::can::bus::{BusEvent, SocketCanBus};
use crate::can::candump::LogWriter;
use crate::can::frame::CanId;

/// What a capture saw.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct CaptureStats {
    /// Frames written.
    pub frames: u64,
    /// Error frames seen (reported on stderr, not written).
    pub faults: u64,
    /// Times the interface was lost and came back.
    pub restored: u64,
}

/// Captures from `interface` (only `ids` when not empty) for `duration`, until the count
/// `max_frames` is reached, or until SIGINT/SIGTERM, writing candump lines to `out`.
pub async fn capture(
    interface: &str,
    ids: &[CanId],
    duration: Option<Duration>,
    max_frames: Option<u64>,
    out: impl Write,
) -> anyhow::Result<CaptureStats> {
    let mut bus = SocketCanBus::open_filtered(interface, ids)?;
    let mut log = LogWriter::new(out);
    let mut stats = CaptureStats::default();
    let deadline = duration.map(|d| tokio::time::Instant::now() + d);
    // SIGINT/SIGTERM end the capture like the deadline does: the buffered tail of the
    // log is written, not lost with the process.
    use tokio::signal::unix::{SignalKind, signal};
    let (mut int, mut term) = (
        signal(SignalKind::interrupt())?,
        signal(SignalKind::terminate())?,
    );
    loop {
        if max_frames.is_some_and(|m| stats.frames >= m) {
            break;
        }
        let until = async {
            match deadline {
                Some(d) => tokio::time::sleep_until(d).await,
                None => std::future::pending().await,
            }
        };
        let event = tokio::select! {
            e = bus.recv() => e,
            _ = until => break,
            _ = int.recv() => break,
            _ = term.recv() => break,
        };
        match event {
            BusEvent::Frame(ts, frame) => {
                log.write(ts, interface, &frame)?;
                stats.frames += 1;
            }
            BusEvent::Fault(_, faults) => {
                stats.faults += 1;
                eprintln!("sideslip capture: {interface}: bus fault {faults:?}");
            }
            BusEvent::Lost(why) => {
                eprintln!("sideslip capture: warning: {interface} lost ({why}); waiting for it")
            }
            BusEvent::Restored => {
                stats.restored += 1;
                eprintln!("sideslip capture: {interface} is back");
            }
        }
    }
    log.finish()?;
    Ok(stats)
}
