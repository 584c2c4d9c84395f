//! `sideslip capture`: frames from a SocketCAN interface to a bus log (candump, ASC, BLF, MF4), through the
//! same bus type the daemon uses (kernel receive timestamps, kernel-side ID filters,
//! error frames reported, and the interface survived going down or being re-created).

use std::io::{BufWriter, Seek, Write};
use std::time::Duration;

use anyhow::Context;

use crate::bus::{Bus, BusEvent, SocketCanBus};
use crate::cli::Summary;
use crate::cli::sideslip::CaptureArgs;
use crate::logs::Stream;
use crate::logs::any::{LogFileWriter, LogFormat};

/// What a capture saw.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct CaptureStats {
    /// The interface.
    pub interface: String,
    /// Frames written.
    pub frames: u64,
    /// Error frames seen (reported on stderr, not written).
    pub faults: u64,
    /// Times the interface was lost and came back.
    pub restored: u64,
}

/// Captures from `bus` for `duration`, until the count `max_frames` is reached, until
/// the bus ends, or until SIGINT/SIGTERM, writing a log of `format` to `out`.
pub async fn capture(
    mut bus: impl Bus,
    duration: Option<Duration>,
    max_frames: Option<u64>,
    out: impl Write + Seek + 'static,
    format: LogFormat,
) -> anyhow::Result<CaptureStats> {
    let name = bus.name().to_owned();
    let interface = name.as_str();
    let mut log = LogFileWriter::new(format, out)?;
    let mut stats = CaptureStats {
        interface: name.clone(),
        ..CaptureStats::default()
    };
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
            BusEvent::End => break,
        }
    }
    log.finish()?;
    Ok(stats)
}

impl std::fmt::Display for CaptureStats {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "captured {} frames on {}; {} error frames; interface restored {} times",
            self.frames, self.interface, self.faults, self.restored
        )
    }
}

/// `sideslip capture`: the interface `args` name (with its kernel-side filters), for
/// their duration or frame count, to the file `out` or standard output in their format
/// (default: from `out`'s extension, else candump).
pub fn run(args: &CaptureArgs) -> anyhow::Result<Summary> {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    let format = args.format.unwrap_or_else(|| {
        args.out
            .as_deref()
            .map_or(LogFormat::Candump, LogFormat::for_output)
    });
    let (d, count) = (args.duration.map(Duration::from_secs_f64), args.count);
    // The socket registers with the runtime's reactor, so it is opened inside it.
    let bus = || SocketCanBus::open_filtered(&args.interface, &args.ids);
    let stats = match args.out.as_deref() {
        Some(p) => {
            let f = std::fs::File::create(p)
                .with_context(|| format!("{}: cannot create", p.display()))?;
            let w = BufWriter::with_capacity(1 << 16, f);
            rt.block_on(async { capture(bus()?, d, count, w, format).await })?
        }
        None => {
            let w = Stream(BufWriter::new(std::io::stdout().lock()));
            rt.block_on(async { capture(bus()?, d, count, w, format).await })?
        }
    };
    Ok(Summary::Stderr(stats.to_string()))
}
