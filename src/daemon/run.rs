//! The daemon's loop: frames from the bus through the frame step (pipeline and output
//! encoders), each estimate's frame written back at once (and a GRIP frame after it
//! every 50 ms when the config names a `grip_message`); bus trouble logged once per
//! episode and survived; reload on request (loaded off the loop; a bad new config is
//! rejected and the old one kept); stats lines; systemd notifications (no-ops outside
//! systemd). Generic over the [`Bus`], so tests run it in-process on a memory bus.
//!
//! The output follows the reference frame: one output frame per reference frame. While
//! other inputs are missing it keeps that rate with STALE set and VALID clear; while the
//! reference itself is missing it stops, and resumes with the reference — an estimate
//! needs an instant to be for, and a consumer detects the silence by its own timeout
//! as it does for any CAN signal.

use std::ops::ControlFlow;
use std::time::Duration;

use sd_notify::NotifyState;
use tokio::time::Instant;

use super::config::Loaded;
use super::control::Control;
use super::metrics::Metrics;
use super::stats::{FaultEpisode, Latency, RunStats};
use crate::bus::{Bus, BusEvent, BusFault, Connect, OpenError, SendError};
use crate::can::{CanId, Frame, Timestamp};
use crate::estimator::frame_step::FrameStep;
use crate::estimator::grip::GripEstimate;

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

/// A reload being loaded off the loop: the new config, or its problems.
type PendingLoad = tokio::task::JoinHandle<Result<Loaded, Vec<String>>>;

/// The loop's timers: the stats lines, the systemd watchdog and the metrics.
struct Ticks {
    /// Between stats lines (zero: none).
    stats_every: Duration,
    stats: tokio::time::Interval,
    /// The watchdog's interval if systemd asks for one.
    watchdog: Option<Duration>,
    watchdog_tick: tokio::time::Interval,
    metrics: tokio::time::Interval,
    /// Between saves of the state file.
    state: tokio::time::Interval,
}

impl Ticks {
    /// The timers of `loaded`'s config; the first stats tick (at once) already taken.
    async fn start(loaded: &Loaded) -> Ticks {
        let stats_every = Duration::from_secs_f64(loaded.config.stats_interval_s.max(0.0));
        let mut stats = tokio::time::interval(if stats_every.is_zero() {
            Duration::from_secs(3600 * 24)
        } else {
            stats_every
        });
        stats.tick().await;
        let watchdog = sd_notify::watchdog_enabled();
        let watchdog_tick =
            tokio::time::interval(watchdog.map_or(Duration::from_secs(3600), |d| d / 2));
        let metrics = tokio::time::interval(Duration::from_secs(1));
        let mut state = tokio::time::interval(Duration::from_secs(super::state::SAVE_EVERY_S));
        state.tick().await;
        Ticks {
            state,
            stats_every,
            stats,
            watchdog,
            watchdog_tick,
            metrics,
        }
    }
}

/// What the loop keeps, across reloads too; one handler per event.
struct Daemon<C: Connect> {
    loaded: Loaded,
    ids: Vec<CanId>,
    bus: C::Bus,
    connect: C,
    step: FrameStep,
    metrics: Option<Metrics>,
    stats: RunStats,
    /// Frame-in to frame-out latencies since the last stats line, µs.
    latency: Latency,
    /// The bus fault episode going on, if any.
    episode: Option<FaultEpisode>,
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
    let step = FrameStep::new(pipeline, encoder, loaded.grip_encoder());
    let mut ticks = Ticks::start(&loaded).await;
    let mut d = Daemon::new(loaded, bus, connect, step);
    let mut pending: Option<PendingLoad> = None;
    d.on_start();
    loop {
        tokio::select! {
            _ = control.shutdown.cancelled() => break,
            Some(()) = control.reload.recv(), if pending.is_none() => {
                pending = Some(d.on_reload());
            }
            done = async { pending.as_mut().expect("guarded").await }, if pending.is_some() => {
                pending = None;
                d.on_reloaded(done, &control);
            }
            _ = ticks.watchdog_tick.tick(), if ticks.watchdog.is_some() => on_watchdog(),
            _ = ticks.metrics.tick(), if d.metrics.is_some() => d.on_metrics(),
            _ = ticks.state.tick(), if d.loaded.config.state_file.is_some() => d.save_state(),
            _ = ticks.stats.tick(), if !ticks.stats_every.is_zero() => d.on_stats(),
            event = d.bus.recv() => {
                if d.on_bus(event).is_break() {
                    break;
                }
            }
        }
    }
    d.stop()
}

/// Tells systemd's watchdog the loop is alive.
fn on_watchdog() {
    let _ = sd_notify::notify(&[NotifyState::Watchdog]);
}

impl<C: Connect> Daemon<C> {
    fn new(loaded: Loaded, bus: C::Bus, connect: C, step: FrameStep) -> Daemon<C> {
        Daemon {
            ids: loaded.filter_ids(),
            metrics: start_metrics(&loaded),
            loaded,
            bus,
            connect,
            step,
            stats: RunStats::default(),
            latency: Latency::default(),
            episode: None,
        }
    }

    /// Restores what the state file holds of this car (see [`super::state`]).
    fn restore_state(&mut self) {
        let Some(path) = self.loaded.config.state_file.clone() else {
            return;
        };
        let Some(car) = self.step.pipeline().axle_car().cloned() else {
            return;
        };
        match super::state::load(&path, &car) {
            Ok(super::state::Found::Axles(a)) => {
                self.step.pipeline_mut().restore_axles(&a);
                tracing::info!(path = %path.display(), c_front = a.c_front_n_per_rad, c_rear = a.c_rear_n_per_rad, steering_offset_deg = a.delta_offset_rad.to_degrees(), "learned axles restored");
            }
            Ok(super::state::Found::None) => {}
            Ok(super::state::Found::OtherCar) => {
                tracing::info!(path = %path.display(), "state file is of another car (model): the axles start from the car file")
            }
            Err(e) => tracing::warn!(error = %e, "state file not used"),
        }
    }

    /// Saves what the physical model learned to the state file.
    fn save_state(&self) {
        let Some(path) = &self.loaded.config.state_file else {
            return;
        };
        let p = self.step.pipeline();
        let (Some(car), Some(axles)) = (p.axle_car(), p.axles()) else {
            return;
        };
        if let Err(e) = super::state::save(path, car, &axles) {
            tracing::warn!(error = %format!("{e:#}"), "state file not saved");
        }
    }

    /// Ready: tells systemd and logs what runs.
    fn on_start(&mut self) {
        self.restore_state();
        let _ = sd_notify::notify(&[NotifyState::Ready]);
        tracing::info!(interface = %self.loaded.config.interface, model = %self.loaded.config.model.display(), inputs = ?self.loaded.model.input_names(), "running");
        for w in &self.loaded.warnings {
            tracing::warn!(warning = %w, "config");
        }
    }

    /// A reload request: the config is loaded off the loop (file reads, SHA-256 and the
    /// DBC parse take milliseconds), so frames keep flowing meanwhile.
    fn on_reload(&self) -> PendingLoad {
        let _ = sd_notify::notify(&[NotifyState::Reloading]);
        let path = self.loaded.path.clone();
        tokio::task::spawn_blocking(move || Loaded::load(&path))
    }

    /// The reload's load is done: applied, or rejected keeping the running config.
    fn on_reloaded(
        &mut self,
        done: Result<Result<Loaded, Vec<String>>, tokio::task::JoinError>,
        control: &Control,
    ) {
        match done {
            Ok(Ok(new)) => self.apply(new),
            Ok(Err(problems)) => {
                self.stats.reloads.rejected += 1;
                for p in &problems {
                    tracing::error!(problem = %p, "reload rejected; keeping the running config");
                }
            }
            Err(e) => {
                self.stats.reloads.rejected += 1;
                tracing::error!(error = %e, "reload rejected: loading failed; keeping the running config");
            }
        }
        control.reloads.send_replace(self.stats.reloads);
        let _ = sd_notify::notify(&[NotifyState::Ready]);
    }

    /// Publishes the counts to the metrics endpoint.
    fn on_metrics(&self) {
        if let Some(m) = &self.metrics {
            m.publish(
                &self.stats,
                &self.step.pipeline().stage().assembler().counts(),
                self.step.pipeline().axles().as_ref(),
            );
        }
    }

    /// The stats line (the latency percentiles are since the last one).
    fn on_stats(&mut self) {
        let l = self.latency.take();
        let c = self.step.pipeline().stage().assembler().counts();
        let st = &self.stats;
        tracing::info!(
            frames = %per_id(st), estimates = st.estimates, valid = st.valid,
            fusion_restarts = st.fusion_restarts, sent = st.sent, unsent = st.unsent,
            grip_sent = st.grip.sent, mu = %LastMu(st.grip.last), ignored = c.ignored, wrong_length = c.wrong_length,
            crc_errors = c.crc_errors, counter_errors = c.counter_errors, not_finite = c.not_finite,
            source_invalid = c.source_invalid, not_available = c.not_available,
            latency_p50_us = l.p50, latency_p99_us = l.p99, clock_steps = st.clock_steps, "stats"
        );
    }

    /// One event of the bus; `Break` at the end of a finite bus.
    fn on_bus(&mut self, event: BusEvent) -> ControlFlow<()> {
        match event {
            BusEvent::Frame(ts, frame) => self.on_frame(ts, &frame),
            BusEvent::Fault(_, faults) => self.on_fault(faults),
            BusEvent::Lost(why) => self.on_lost(&why),
            BusEvent::Restored => self.on_restored(),
            BusEvent::End => {
                tracing::info!(interface = %self.loaded.config.interface, "end of input");
                return ControlFlow::Break(());
            }
        }
        ControlFlow::Continue(())
    }

    /// A frame: counted, through the frame step, and its estimate's frame sent at once.
    /// The first frame after bus faults ends their episode.
    fn on_frame(&mut self, ts: Timestamp, frame: &Frame) {
        let received = Instant::now();
        *self.stats.frames.entry(frame.id()).or_default() += 1;
        if let Some(ep) = self.episode.take() {
            tracing::info!(interface = %self.loaded.config.interface, error_frames = ep.frames, faults = ?ep.faults, "bus fault episode over: frames flow again");
        }
        let stamps = self.bus.stamps();
        let out = self.step.step(stamps, ts, received.into_std(), frame);
        self.stats.clock_steps = self.step.clock_steps();
        if let Some(out) = out {
            self.stats.estimates += 1;
            self.stats.valid += u64::from(out.estimate.valid);
            self.stats.fusion_restarts += u64::from(out.estimate.fusion_restarted);
            self.send(&out.frame, received);
            if let (Some(f), Some(g)) = (&out.grip_frame, out.estimate.grip) {
                self.send_grip(f, g);
            }
        }
    }

    /// Writes an output frame; the latency from `received` is recorded when it went.
    fn send(&mut self, frame: &Frame, received: Instant) {
        match self.hand_over(frame) {
            Handed::Sent => {
                self.stats.sent += 1;
                let us = received.elapsed().as_secs_f64() * 1e6;
                self.latency.record(us);
                if let Some(m) = &self.metrics {
                    m.latency(us);
                }
            }
            Handed::Unsent => self.stats.unsent += 1,
            Handed::Refused => {}
        }
    }

    /// Writes a GRIP frame (after its SIDESLIP frame), carrying `g`.
    fn send_grip(&mut self, frame: &Frame, g: GripEstimate) {
        match self.hand_over(frame) {
            Handed::Sent => self.stats.grip.sent += 1,
            Handed::Unsent => self.stats.grip.unsent += 1,
            Handed::Refused => {}
        }
        self.stats.grip.last = Some(g);
    }

    /// Hands `frame` to the bus.
    fn hand_over(&mut self, frame: &Frame) -> Handed {
        match self.bus.try_send(frame) {
            Ok(()) => Handed::Sent,
            Err(SendError::Unavailable { source, .. }) => {
                tracing::debug!(id = %frame.id(), error = %source, "output frame not sent");
                Handed::Unsent
            }
            Err(e) => {
                tracing::error!(error = %e, "output frame not encodable");
                Handed::Refused
            }
        }
    }

    /// Bus faults: the first of an episode is counted and logged, the rest collected.
    fn on_fault(&mut self, faults: Vec<BusFault>) {
        match &mut self.episode {
            Some(ep) => ep.add(faults),
            None => {
                self.stats.faults += 1;
                tracing::warn!(interface = %self.loaded.config.interface, faults = ?faults, "bus fault");
                let mut ep = FaultEpisode::default();
                ep.add(faults);
                self.episode = Some(ep);
            }
        }
    }

    /// The interface went away (the bus reopens it by itself).
    fn on_lost(&mut self, why: &str) {
        self.stats.outages += 1;
        tracing::warn!(interface = %self.loaded.config.interface, reason = %why, "interface lost; waiting for it to come back");
    }

    /// The interface is back.
    fn on_restored(&self) {
        tracing::info!(interface = %self.loaded.config.interface, "interface back");
    }

    /// Stopping: tells systemd, logs the totals and returns the counts.
    fn stop(self) -> RunStats {
        let _ = sd_notify::notify(&[NotifyState::Stopping]);
        self.save_state();
        let c = self.step.pipeline().stage().assembler().counts();
        let st = &self.stats;
        tracing::info!(
            frames = %per_id(st),
            estimates = st.estimates,
            valid = st.valid,
            sent = st.sent,
            unsent = st.unsent,
            grip_sent = st.grip.sent,
            grip_unsent = st.grip.unsent,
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
        self.stats
    }

    /// Applies a loaded new config: a new bus when the interface or the filter IDs
    /// changed (else a reference frame with a new ID would never pass the old filters),
    /// a fresh pipeline only when what it reads changed: the model, the input messages'
    /// definitions, the signal map, the fusion settings (else the differentiators, the
    /// filter and the friction posterior keep their state and VALID does not drop; an
    /// output message moved by `output_id` or `grip_id` is only the encoders'), and the
    /// output counters go on in every case.
    fn apply(&mut self, new: Loaded) {
        for w in &new.warnings {
            tracing::warn!(warning = %w, "reloaded config");
        }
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
            && new.input_messages() == self.loaded.input_messages()
            && new.config.signals == self.loaded.config.signals
            && new.config.fusion == self.loaded.config.fusion
            && new.config.estimate == self.loaded.config.estimate;
        let (pipeline, encoder) = new.pipeline();
        if !keep {
            // What the running pipeline learned goes into the file the new one reads.
            self.save_state();
        }
        self.step.reconfigure(
            if keep { None } else { Some(pipeline) },
            encoder,
            new.grip_encoder(),
        );
        self.loaded = new;
        if !keep {
            self.restore_state();
        }
        self.stats.reloads.applied += 1;
        self.stats.reloads.kept_state += u64::from(keep);
        tracing::info!(path = %self.loaded.path.display(), model = %self.loaded.config.model.display(), pipeline_kept = keep, "reloaded");
    }
}

/// What became of a frame handed to the bus.
enum Handed {
    Sent,
    /// The bus could not take it (a full queue, the interface gone): counted unsent.
    Unsent,
    /// The bus cannot encode it (logged).
    Refused,
}

/// The last GRIP frame's μ for the stats line, `-` before the first.
struct LastMu(Option<GripEstimate>);

impl std::fmt::Display for LastMu {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.0 {
            Some(g) => write!(f, "{:.3}", g.mu),
            None => f.write_str("-"),
        }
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
