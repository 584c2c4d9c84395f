//! The daemon's loop: frames from the bus through the frame step (pipeline and output
//! encoder), each estimate's frame written back at once; bus trouble logged once per
//! episode and survived; reload on request (loaded off the loop; a bad new config is
//! rejected and the old one kept); stats lines; systemd notifications (no-ops outside
//! systemd). Generic over the [`Bus`], so tests run it in-process on a memory bus.
//!
//! The output follows the reference frame: one output frame per reference frame. While
//! other inputs are missing it keeps that rate with STALE set and VALID clear; while the
//! reference itself is missing it stops, and resumes with the reference — an estimate
//! needs an instant to be for, and a consumer detects the silence by its own timeout
//! as it does for any CAN signal.

use std::time::Duration;

use sd_notify::NotifyState;
use tokio::time::Instant;

use super::config::Loaded;
use super::control::Control;
use super::metrics::Metrics;
use super::stats::{FaultEpisode, Latency, RunStats};
use crate::bus::{Bus, BusEvent, Connect, OpenError, SendError};
use crate::can::CanId;
use crate::estimator::frame_step::FrameStep;

/// How often a missing interface is looked for at start.
pub const OPEN_RETRY: Duration = Duration::from_secs(1);

/// Opens the configured interface and runs until told to stop (or a finite bus ends).
/// An interface that does not exist yet is waited for, with one warning; one that can
/// never work (not CAN, no permission) is an error at once.
pub async fn serve<C: Connect>(
    loaded: Loaded,
    mut connect: C,
    control: Control,
) -> Result<RunStats, OpenError> {
    let ids = loaded.filter_ids();
    let mut warned = false;
    let bus = loop {
        match connect.open(&loaded.config.interface, &ids) {
            Ok(b) => break b,
            Err(e) if e.is_permanent() => return Err(e),
            Err(e) => {
                if !warned {
                    tracing::warn!(error = %e, "cannot open the interface; retrying every second");
                    warned = true;
                }
                tokio::select! {
                    _ = control.shutdown.cancelled() => return Ok(RunStats::default()),
                    _ = tokio::time::sleep(OPEN_RETRY) => {}
                }
            }
        }
    };
    Ok(run(loaded, bus, connect, control).await)
}

/// What the loop keeps across reloads.
struct State<C: Connect> {
    loaded: Loaded,
    ids: Vec<CanId>,
    bus: C::Bus,
    connect: C,
    step: FrameStep,
    metrics: Option<Metrics>,
    stats: RunStats,
}

/// Runs on `bus` (opened by `connect` for `loaded`'s interface and filter IDs) until
/// `control` says stop or the bus ends. Returns the counts.
pub async fn run<C: Connect>(
    loaded: Loaded,
    bus: C::Bus,
    connect: C,
    mut control: Control,
) -> RunStats {
    let (pipeline, encoder) = loaded.pipeline();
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
    let mut metrics_tick = tokio::time::interval(Duration::from_secs(1));
    let mut s = State {
        ids: loaded.filter_ids(),
        metrics: start_metrics(&loaded),
        loaded,
        bus,
        connect,
        step: FrameStep::new(pipeline, encoder),
        stats: RunStats::default(),
    };
    let mut pending: Option<tokio::task::JoinHandle<Result<Loaded, Vec<String>>>> = None;
    let _ = sd_notify::notify(&[NotifyState::Ready]);
    tracing::info!(interface = %s.loaded.config.interface, model = %s.loaded.config.model.display(), inputs = ?s.loaded.model.input_names(), "running");
    loop {
        tokio::select! {
            _ = control.shutdown.cancelled() => break,
            Some(()) = control.reload.recv(), if pending.is_none() => {
                let _ = sd_notify::notify(&[NotifyState::Reloading]);
                // File reads, SHA-256 and the DBC parse take milliseconds: off the loop,
                // so frames keep flowing meanwhile.
                let path = s.loaded.path.clone();
                pending = Some(tokio::task::spawn_blocking(move || Loaded::load(&path)));
            }
            done = async { pending.as_mut().expect("guarded").await }, if pending.is_some() => {
                pending = None;
                match done {
                    Ok(Ok(new)) => s.apply(new),
                    Ok(Err(problems)) => {
                        s.stats.reloads.rejected += 1;
                        for p in &problems {
                            tracing::error!(problem = %p, "reload rejected; keeping the running config");
                        }
                    }
                    Err(e) => {
                        s.stats.reloads.rejected += 1;
                        tracing::error!(error = %e, "reload rejected: loading failed; keeping the running config");
                    }
                }
                control.reloads.send_replace(s.stats.reloads);
                let _ = sd_notify::notify(&[NotifyState::Ready]);
            }
            _ = watchdog_tick.tick(), if watchdog.is_some() => {
                let _ = sd_notify::notify(&[NotifyState::Watchdog]);
            }
            _ = metrics_tick.tick(), if s.metrics.is_some() => {
                if let Some(m) = &s.metrics {
                    m.publish(&s.stats, &s.step.pipeline().stage().assembler().counts());
                }
            }
            _ = stats_tick.tick(), if !stats_every.is_zero() => {
                let l = latency.take();
                let c = s.step.pipeline().stage().assembler().counts();
                let st = &s.stats;
                tracing::info!(
                    frames = %per_id(st), estimates = st.estimates, valid = st.valid,
                    sent = st.sent, unsent = st.unsent, ignored = c.ignored, wrong_length = c.wrong_length,
                    crc_errors = c.crc_errors, counter_errors = c.counter_errors, not_finite = c.not_finite,
                    source_invalid = c.source_invalid, not_available = c.not_available,
                    latency_p50_us = l.p50, latency_p99_us = l.p99, clock_steps = st.clock_steps, "stats"
                );
            }
            event = s.bus.recv() => match event {
                BusEvent::Frame(ts, frame) => {
                    let received = Instant::now();
                    *s.stats.frames.entry(frame.id()).or_default() += 1;
                    if let Some(ep) = episode.take() {
                        tracing::info!(interface = %s.loaded.config.interface, error_frames = ep.frames, faults = ?ep.faults, "bus fault episode over: frames flow again");
                    }
                    let stamps = s.bus.stamps();
                    let out = s.step.step(stamps, ts, received.into_std(), &frame);
                    s.stats.clock_steps = s.step.clock_steps();
                    if let Some(out) = out {
                        s.stats.estimates += 1;
                        s.stats.valid += u64::from(out.estimate.valid);
                        match s.bus.try_send(&out.frame) {
                            Ok(()) => {
                                s.stats.sent += 1;
                                let us = received.elapsed().as_secs_f64() * 1e6;
                                latency.record(us);
                                if let Some(m) = &s.metrics {
                                    m.latency(us);
                                }
                            }
                            Err(SendError::Unavailable { source, .. }) => {
                                s.stats.unsent += 1;
                                tracing::debug!(error = %source, "output frame not sent");
                            }
                            Err(e) => tracing::error!(error = %e, "output frame not encodable"),
                        }
                    }
                }
                BusEvent::Fault(_, faults) => match &mut episode {
                    Some(ep) => ep.add(faults),
                    None => {
                        s.stats.faults += 1;
                        tracing::warn!(interface = %s.loaded.config.interface, faults = ?faults, "bus fault");
                        let mut ep = FaultEpisode::default();
                        ep.add(faults);
                        episode = Some(ep);
                    }
                },
                BusEvent::Lost(why) => {
                    s.stats.outages += 1;
                    tracing::warn!(interface = %s.loaded.config.interface, reason = %why, "interface lost; waiting for it to come back");
                }
                BusEvent::Restored => {
                    tracing::info!(interface = %s.loaded.config.interface, "interface back");
                }
                BusEvent::End => {
                    tracing::info!(interface = %s.loaded.config.interface, "end of input");
                    break;
                }
            }
        }
    }
    let _ = sd_notify::notify(&[NotifyState::Stopping]);
    let c = s.step.pipeline().stage().assembler().counts();
    let st = &s.stats;
    tracing::info!(
        frames = %per_id(st),
        estimates = st.estimates,
        valid = st.valid,
        sent = st.sent,
        unsent = st.unsent,
        accepted = c.accepted,
        ignored = c.ignored,
        wrong_length = c.wrong_length,
        crc_errors = c.crc_errors,
        counter_errors = c.counter_errors,
        not_finite = c.not_finite,
        source_invalid = c.source_invalid,
        not_available = c.not_available,
        outages = st.outages,
        faults = st.faults,
        clock_steps = st.clock_steps,
        reloads = st.reloads.applied,
        "stopped"
    );
    s.stats
}

impl<C: Connect> State<C> {
    /// Applies a loaded new config: a new bus when the interface or the filter IDs
    /// changed (else a reference frame with a new ID would never pass the old filters),
    /// a fresh pipeline only when the model, the DBC or the signal map changed (else
    /// the differentiators keep their state and VALID does not drop), and the output
    /// counter goes on in every case.
    fn apply(&mut self, new: Loaded) {
        let ids = new.filter_ids();
        if new.config.interface != self.loaded.config.interface || ids != self.ids {
            match self.connect.open(&new.config.interface, &ids) {
                Ok(b) => {
                    tracing::info!(interface = %new.config.interface, ids = ?ids, "bus reopened with the new filters");
                    self.bus = b;
                    self.ids = ids;
                }
                Err(e) => {
                    self.stats.reloads.rejected += 1;
                    tracing::error!(error = %e, "reload rejected: cannot open the new interface; keeping the running config");
                    return;
                }
            }
        }
        if new.config.metrics_listen != self.loaded.config.metrics_listen {
            drop(self.metrics.take()); // frees the old port first
            self.metrics = start_metrics(&new);
        }
        let keep = new.model == self.loaded.model
            && new.db == self.loaded.db
            && new.config.signals == self.loaded.config.signals
            && new.config.fusion == self.loaded.config.fusion
            && new.config.estimate == self.loaded.config.estimate;
        let (pipeline, encoder) = new.pipeline();
        self.step
            .reconfigure(if keep { None } else { Some(pipeline) }, encoder);
        self.loaded = new;
        self.stats.reloads.applied += 1;
        self.stats.reloads.kept_state += u64::from(keep);
        tracing::info!(path = %self.loaded.path.display(), model = %self.loaded.config.model.display(), pipeline_kept = keep, "reloaded");
    }
}

/// Frames per ID, `ID:count` sorted by ID.
fn per_id(stats: &RunStats) -> String {
    let mut v: Vec<(CanId, u64)> = stats.frames.iter().map(|(id, n)| (*id, *n)).collect();
    v.sort();
    v.iter()
        .map(|(id, n)| format!("{id}:{n}"))
        .collect::<Vec<_>>()
        .join(" ")
}

/// The metrics endpoint if the config asks for one; a port that cannot be bound is
/// logged and the daemon runs on without it (the estimates matter more).
fn start_metrics(loaded: &Loaded) -> Option<Metrics> {
    let addr = loaded.config.metrics_listen?;
    Metrics::start(addr)
        .map_err(|e| tracing::error!(error = %e, "metrics endpoint not started"))
        .ok()
}
