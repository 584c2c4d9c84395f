//! The daemon's loop: frames from the bus through the pipeline, each estimate's
//! SIDESLIP frame written back at once; bus trouble logged once per episode and
//! survived; reload on request (a bad new config is rejected and the old one kept);
//! stats lines; systemd notifications (no-ops outside systemd).
//!
//! The output follows the reference frame: one SIDESLIP frame per IMU frame. While
//! other inputs are missing it keeps that rate with STALE set and VALID clear; while the
//! reference itself is missing it stops, and resumes with the reference — an estimate
//! needs an instant to be for, and a consumer detects the silence by its own timeout
//! as it does for any CAN signal.

use std::time::{Duration, Instant};

use rustc_hash::FxHashMap;
use sd_notify::NotifyState;
use tokio_util::sync::CancellationToken;

use super::clock::StampClock;
use super::config::Loaded;
use super::metrics::Metrics;
use crate::can::CanId;
use crate::can::bus::{BusEvent, BusFault, SendError, SocketCanBus};
use crate::estimator::assembler::Assembler;

/// Counts since the start (the stats line, the tests).
#[derive(Clone, Debug, Default)]
pub struct RunStats {
    /// Frames received, per ID.
    pub frames: FxHashMap<CanId, u64>,
    /// Estimates made.
    pub estimates: u64,
    /// Of which VALID.
    pub valid: u64,
    /// SIDESLIP frames handed to the socket.
    pub sent: u64,
    /// SIDESLIP frames that could not be sent.
    pub unsent: u64,
    /// Bus fault episodes (error frames) seen.
    pub faults: u64,
    /// Times the interface was lost.
    pub outages: u64,
    /// Reloads applied / rejected.
    pub reloads: (u64, u64),
    /// Clock steps of the receive stamps.
    pub clock_steps: u64,
}

/// Error frames since the last data frame: logged when the first arrives and summed up
/// when frames flow again, so a controller stuck in bus-off does not flood the journal.
#[derive(Default)]
struct FaultEpisode {
    frames: u64,
    faults: Vec<BusFault>,
}

impl FaultEpisode {
    fn add(&mut self, faults: Vec<BusFault>) {
        self.frames += 1;
        for f in faults {
            if !self.faults.contains(&f) {
                self.faults.push(f);
            }
        }
    }
}

/// Reference frame in → SIDESLIP frame handed to the socket, µs, since the last stats line.
#[derive(Default)]
struct Latency(Vec<f64>);

impl Latency {
    fn take_percentiles(&mut self) -> (f64, f64) {
        let v = &mut self.0;
        if v.is_empty() {
            return (0.0, 0.0);
        }
        v.sort_by(f64::total_cmp);
        let p = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
        let r = (p(0.5), p(0.99));
        v.clear();
        r
    }
}

/// Runs until `shutdown` is cancelled; every message on `reload` reloads the config
/// from its file. Returns the counts.
pub async fn run(
    mut loaded: Loaded,
    mut bus: SocketCanBus,
    shutdown: CancellationToken,
    mut reload: tokio::sync::mpsc::Receiver<()>,
) -> RunStats {
    let (mut pipeline, mut encoder) = loaded.pipeline();
    let mut stats = RunStats::default();
    let mut clock = StampClock::default();
    let mut latency = Latency::default();
    let mut episode: Option<FaultEpisode> = None;
    let stats_every = Duration::from_secs_f64(loaded.config.stats_interval_s.max(0.0));
    let mut stats_tick = tokio::time::interval(if stats_every.is_zero() {
        Duration::from_secs(3600 * 24)
    } else {
        stats_every
    });
    stats_tick.tick().await;
    let watchdog = sd_notify::watchdog_enabled();
    let mut watchdog_tick =
        tokio::time::interval(watchdog.map_or(Duration::from_secs(3600), |d| d / 2));
    let mut metrics = start_metrics(&loaded);
    let mut metrics_tick = tokio::time::interval(Duration::from_secs(1));
    let _ = sd_notify::notify(&[NotifyState::Ready]);
    tracing::info!(interface = %loaded.config.interface, model = %loaded.config.model.display(), inputs = ?loaded.model.input_names(), "running");
    loop {
        tokio::select! {
            _ = shutdown.cancelled() => break,
            Some(()) = reload.recv() => {
                let _ = sd_notify::notify(&[NotifyState::Reloading]);
                match Loaded::load(&loaded.path) {
                    Ok(new) => {
                        if new.config.interface != loaded.config.interface || new.config.signals != loaded.config.signals {
                            match SocketCanBus::open_filtered(&new.config.interface, &pipeline_ids(&new)) {
                                Ok(b) => bus = b,
                                Err(e) => {
                                    stats.reloads.1 += 1;
                                    tracing::error!(error = %e, "reload rejected: cannot open the new interface; keeping the running config");
                                    let _ = sd_notify::notify(&[NotifyState::Ready]);
                                    continue;
                                }
                            }
                        }
                        if new.config.metrics_listen != loaded.config.metrics_listen {
                            drop(metrics.take()); // frees the old port first
                            metrics = start_metrics(&new);
                        }
                        loaded = new;
                        (pipeline, encoder) = loaded.pipeline();
                        stats.reloads.0 += 1;
                        tracing::info!(path = %loaded.path.display(), model = %loaded.config.model.display(), "reloaded");
                    }
                    Err(problems) => {
                        stats.reloads.1 += 1;
                        for p in &problems {
                            tracing::error!(problem = %p, "reload rejected; keeping the running config");
                        }
                    }
                }
                let _ = sd_notify::notify(&[NotifyState::Ready]);
            }
            _ = watchdog_tick.tick(), if watchdog.is_some() => {
                let _ = sd_notify::notify(&[NotifyState::Watchdog]);
            }
            _ = metrics_tick.tick(), if metrics.is_some() => {
                if let Some(m) = &metrics {
                    m.publish(&stats, &pipeline.stage().assembler().counts());
                }
            }
            _ = stats_tick.tick(), if !stats_every.is_zero() => {
                let (p50, p99) = latency.take_percentiles();
                let c = pipeline.stage().assembler().counts();
                let mut per_id: Vec<String> = stats.frames.iter().map(|(id, n)| format!("{id}:{n}")).collect();
                per_id.sort();
                tracing::info!(
                    frames = %per_id.join(" "), estimates = stats.estimates, valid = stats.valid,
                    sent = stats.sent, unsent = stats.unsent, ignored = c.ignored, wrong_length = c.wrong_length,
                    crc_errors = c.crc_errors, counter_errors = c.counter_errors, not_finite = c.not_finite,
                    latency_p50_us = p50, latency_p99_us = p99, clock_steps = clock.steps, "stats"
                );
            }
            event = bus.recv() => match event {
                BusEvent::Frame(ts, frame) => {
                    let received = Instant::now();
                    *stats.frames.entry(frame.id()).or_default() += 1;
                    if let Some(ep) = episode.take() {
                        tracing::info!(interface = %loaded.config.interface, error_frames = ep.frames, faults = ?ep.faults, "bus fault episode over: frames flow again");
                    }
                    // Microseconds, the resolution of candump logs: a capture of the
                    // inputs then replays to the very same SIDESLIP payloads.
                    let t = clock.map(ts.0 - ts.0.rem_euclid(1000), received);
                    stats.clock_steps = clock.steps;
                    if let Some(e) = pipeline.push(t, &frame) {
                        stats.estimates += 1;
                        stats.valid += u64::from(e.valid);
                        let out = encoder.encode(&e);
                        match bus.try_send(&out) {
                            Ok(()) => {
                                stats.sent += 1;
                                let us = received.elapsed().as_secs_f64() * 1e6;
                                latency.0.push(us);
                                if let Some(m) = &metrics {
                                    m.latency(us);
                                }
                            }
                            Err(SendError::Unavailable { source, .. }) => {
                                stats.unsent += 1;
                                tracing::debug!(error = %source, "SIDESLIP frame not sent");
                            }
                            Err(e) => tracing::error!(error = %e, "SIDESLIP frame not encodable"),
                        }
                    }
                }
                BusEvent::Fault(_, faults) => match &mut episode {
                    Some(ep) => ep.add(faults),
                    None => {
                        stats.faults += 1;
                        tracing::warn!(interface = %loaded.config.interface, faults = ?faults, "bus fault");
                        let mut ep = FaultEpisode::default();
                        ep.add(faults);
                        episode = Some(ep);
                    }
                },
                BusEvent::Lost(why) => {
                    stats.outages += 1;
                    tracing::warn!(interface = %loaded.config.interface, reason = %why, "interface lost; waiting for it to come back");
                }
                BusEvent::Restored => {
                    tracing::info!(interface = %loaded.config.interface, "interface back");
                }
            }
        }
    }
    let _ = sd_notify::notify(&[NotifyState::Stopping]);
    let c = pipeline.stage().assembler().counts();
    tracing::info!(
        estimates = stats.estimates,
        valid = stats.valid,
        sent = stats.sent,
        unsent = stats.unsent,
        accepted = c.accepted,
        ignored = c.ignored,
        wrong_length = c.wrong_length,
        crc_errors = c.crc_errors,
        counter_errors = c.counter_errors,
        not_finite = c.not_finite,
        outages = stats.outages,
        faults = stats.faults,
        clock_steps = stats.clock_steps,
        "stopped"
    );
    stats
}

/// The metrics endpoint if the config asks for one; a port that cannot be bound is
/// logged and the daemon runs on without it (the estimates matter more).
fn start_metrics(loaded: &Loaded) -> Option<Metrics> {
    let addr = loaded.config.metrics_listen?;
    Metrics::start(addr)
        .map_err(|e| tracing::error!(error = %e, "metrics endpoint not started"))
        .ok()
}

/// The IDs the pipeline listens to (the kernel filters).
pub fn pipeline_ids(loaded: &Loaded) -> Vec<CanId> {
    Assembler::new(&loaded.config.signals, &loaded.db)
        .expect("checked by Loaded::load")
        .ids()
}
