//! `sideslip-sim --interface`: the simulation sent live on a SocketCAN interface, each
//! frame at its simulated time, paced against the monotonic clock.
//!
//! Deadlines are computed from the start instant and the frame's simulated time (never
//! from the previous frame), so pacing errors do not accumulate into drift. Waiting is
//! coarse on tokio's timer (1 ms wheel) and then fine with the thread's hrtimer sleep.
//! A frame that cannot be sent (interface down, deleted, queue full) is counted, with a
//! warning once per outage, and the run goes on; the bus reopens the interface when it
//! comes back.

use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use super::{FileSink, SimError, SimSink, Simulation, TruthRow};
use crate::bus::{SendError, SocketCanBus};
use crate::can::frame::{Frame, Timestamp};

/// What a live run did.
#[derive(Clone, Debug, Default)]
pub struct LiveReport {
    /// Frames sent.
    pub sent: u64,
    /// Frames that could not be sent.
    pub unsent: u64,
    /// Outages (runs of unsendable frames).
    pub outages: u64,
    /// Pacing error (send instant minus deadline) percentiles, µs: p50, p99, max.
    pub pacing_us: (f64, f64, f64),
    /// Wall time of the run, s.
    pub wall_s: f64,
    /// Simulated time, s.
    pub sim_s: f64,
}

struct Collect<'a> {
    files: &'a mut FileSink,
    frames: Vec<(Timestamp, Frame)>,
}

impl SimSink for Collect<'_> {
    fn frame(&mut self, timestamp: Timestamp, frame: &Frame) -> anyhow::Result<()> {
        self.frames.push((timestamp, *frame));
        Ok(())
    }
    fn truth(&mut self, row: &TruthRow) -> anyhow::Result<()> {
        self.files.truth(row)
    }
}

async fn wait_until(deadline: Instant) {
    let now = Instant::now();
    if deadline > now + Duration::from_millis(3) {
        tokio::time::sleep_until((deadline - Duration::from_millis(2)).into()).await;
    }
    let now = Instant::now();
    if deadline > now {
        std::thread::sleep(deadline - now);
    }
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

/// Runs `sim` live on `bus`, `speedup` times faster than real time. Sent frames go to
/// `files`' log with the wall-clock time they were sent, truth rows to its CSV.
pub async fn run_live(
    sim: &mut Simulation,
    bus: &mut SocketCanBus,
    speedup: f64,
    files: &mut FileSink,
) -> Result<LiveReport, SimError> {
    let start = Instant::now();
    let mut report = LiveReport::default();
    let mut errors_us: Vec<f64> = Vec::with_capacity(1 << 16);
    let mut in_outage = false;
    let mut first_ts: Option<Timestamp> = None;
    let mut collect = Collect {
        files,
        frames: Vec::with_capacity(8),
    };
    while !sim.finished() {
        collect.frames.clear();
        sim.step(&mut collect)?;
        for i in 0..collect.frames.len() {
            let (ts, frame) = collect.frames[i];
            let t0 = *first_ts.get_or_insert(ts);
            let offset = Duration::from_nanos(((ts.0 - t0.0) as f64 / speedup) as u64);
            let deadline = start + offset;
            wait_until(deadline).await;
            let sent_at = Instant::now();
            match bus.try_send(&frame) {
                Ok(()) => {
                    let wall = SystemTime::now()
                        .duration_since(UNIX_EPOCH)
                        .map_or(0, |d| d.as_nanos() as i64);
                    collect.files.frame(Timestamp(wall), &frame)?;
                    report.sent += 1;
                    errors_us.push((sent_at - deadline).as_secs_f64() * 1e6);
                    if in_outage {
                        in_outage = false;
                        eprintln!("sideslip-sim: {}: sending again", bus.name());
                    }
                }
                Err(SendError::Unavailable { name, source }) => {
                    report.unsent += 1;
                    if !in_outage {
                        in_outage = true;
                        report.outages += 1;
                        eprintln!(
                            "sideslip-sim: warning: {name}: frames not sent ({source}); still simulating"
                        );
                    }
                }
                Err(e @ SendError::Invalid(_)) => return Err(SimError::Sink(e.into())),
            }
        }
    }
    errors_us.sort_by(|a, b| a.total_cmp(b));
    report.pacing_us = (
        percentile(&errors_us, 0.5),
        percentile(&errors_us, 0.99),
        errors_us.last().copied().unwrap_or(0.0),
    );
    report.wall_s = start.elapsed().as_secs_f64();
    report.sim_s = sim.time_s();
    Ok(report)
}
