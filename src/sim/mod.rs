//! The simulator: maneuver → vehicle model → sensors → frames, on one integer clock.
//!
//! Time advances in fixed steps (1 ms by default) counted in integer nanoseconds, so a
//! run is deterministic and sample instants never drift. At each step the maneuver
//! gives a command, the speed controller turns it into motor torques, due sensor
//! readings and truth rows are taken from the current state, then RK4 advances it.
//!
//! One run may carry several sensor clusters ([`Simulation::with_buses`]): the drive
//! does not depend on its sensors, so many sensor seeds can share one vehicle model,
//! each cluster's frames going to a sink of its own, exactly as separate runs would.

pub mod bus_encoder;
pub mod car_frames;
pub mod command;
pub mod encode_error;
pub mod files;
pub mod frames;
pub mod live;
pub mod scenario;
pub mod truth;
pub mod variation;

use crate::can::frame::{Frame, Timestamp};
use crate::maneuver::{Drive, Maneuver, SpeedController};
use crate::sensors::{Reading, SensorSuite, TrueSignals};
use crate::vehicle::{Evaluation, Inputs, State, Vehicle, idx, sideslip, speed};

pub use bus_encoder::BusEncoder;
pub use car_frames::CarEncoder;
pub use encode_error::EncoderError;
pub use files::FileSink;
pub use frames::FrameEncoder;
pub use scenario::{ManeuverSource, Scenario};
pub use truth::TruthRow;
pub use variation::Variation;

/// Default start of the log clock: 2023-11-14 22:13:20 UTC, fixed so runs are reproducible.
pub const DEFAULT_START: Timestamp = Timestamp(1_700_000_000_000_000_000);

/// Run settings.
#[derive(Clone, Debug)]
pub struct SimConfig {
    /// Integration step, ns (1 ms = 1 kHz).
    pub step_ns: i64,
    /// Truth rows per second.
    pub truth_rate_hz: f64,
    /// Log clock at t = 0.
    pub start: Timestamp,
    /// Length of the run, s (None: the maneuver's own).
    pub duration_s: Option<f64>,
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            step_ns: 1_000_000,
            truth_rate_hz: 100.0,
            start: DEFAULT_START,
            duration_s: None,
        }
    }
}

/// Where a run's output goes.
pub trait SimSink {
    /// A frame the car's ECUs send at `timestamp`.
    fn frame(&mut self, timestamp: Timestamp, frame: &Frame) -> anyhow::Result<()>;
    /// A truth row.
    fn truth(&mut self, row: &TruthRow) -> anyhow::Result<()>;
}

/// The simulation failed.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The state became NaN or infinite (e.g. absurd parameters).
    #[error(
        "the vehicle model diverged at t = {t:.3} s (state is not finite); check the vehicle parameters and the maneuver"
    )]
    Diverged {
        /// Time, s.
        t: f64,
    },
    /// A frame could not be encoded.
    #[error(transparent)]
    Encode(#[from] EncoderError),
    /// The sink failed (I/O).
    #[error(transparent)]
    Sink(#[from] anyhow::Error),
}

/// One simulation run in progress.
pub struct Simulation {
    vehicle: Vehicle,
    maneuver: Box<dyn Maneuver>,
    /// Sensor clusters with their frame encoders; none for a truth-only run (maneuver
    /// sizing).
    buses: Vec<(SensorSuite, BusEncoder)>,
    /// Frames of the current step (reused).
    frames: Vec<Frame>,
    controller: SpeedController,
    config: SimConfig,
    state: State,
    t_ns: i64,
    end_ns: i64,
    truth_period_ns: i64,
    next_truth_ns: i64,
    readings: Vec<Reading>,
    held_torque: f64,
    stopped_early: Option<String>,
}

/// Speed below which the run stops: the slip model is not meant for it.
const MIN_SPEED_MPS: f64 = 4.0;

impl Simulation {
    /// A run of `maneuver` with `vehicle`, `sensors` and `encoder`.
    pub fn new(
        vehicle: Vehicle,
        maneuver: Box<dyn Maneuver>,
        sensors: SensorSuite,
        encoder: impl Into<BusEncoder>,
        config: SimConfig,
    ) -> Simulation {
        Self::with_buses(vehicle, maneuver, vec![(sensors, encoder.into())], config)
    }

    /// A run of `maneuver` with one drive and many sensor clusters in lockstep: step it
    /// with one sink per cluster ([`Simulation::step_each`]). Each sink gets what a
    /// separate run with that cluster would give it, for the vehicle model's cost of one.
    pub fn with_buses(
        vehicle: Vehicle,
        maneuver: Box<dyn Maneuver>,
        buses: Vec<(SensorSuite, BusEncoder)>,
        config: SimConfig,
    ) -> Simulation {
        Self::build(vehicle, maneuver, buses, config)
    }

    /// A run that produces truth rows only, no sensor frames.
    pub fn truth_only(
        vehicle: Vehicle,
        maneuver: Box<dyn Maneuver>,
        config: SimConfig,
    ) -> Simulation {
        Self::build(vehicle, maneuver, Vec::new(), config)
    }

    fn build(
        vehicle: Vehicle,
        maneuver: Box<dyn Maneuver>,
        buses: Vec<(SensorSuite, BusEncoder)>,
        config: SimConfig,
    ) -> Simulation {
        let state = vehicle.straight_state(maneuver.initial_speed());
        let duration = config.duration_s.unwrap_or_else(|| maneuver.duration());
        let end_ns = (duration * 1e9).round() as i64;
        let truth_period_ns = ((1e9 / config.truth_rate_hz).round() as i64).max(config.step_ns);
        Simulation {
            vehicle,
            maneuver,
            buses,
            frames: Vec::with_capacity(8),
            controller: SpeedController::default(),
            state,
            t_ns: 0,
            end_ns,
            truth_period_ns,
            next_truth_ns: 0,
            readings: Vec::with_capacity(8),
            held_torque: 0.0,
            stopped_early: None,
            config,
        }
    }

    /// Simulated time so far, s.
    pub fn time_s(&self) -> f64 {
        self.t_ns as f64 * 1e-9
    }

    /// Total simulated time the run will cover, s.
    pub fn duration_s(&self) -> f64 {
        self.end_ns as f64 * 1e-9
    }

    /// The current model state.
    pub fn state(&self) -> &State {
        &self.state
    }

    /// The (first) sensor cluster, with its drawn biases; None in a truth-only run.
    pub fn sensors(&self) -> Option<&SensorSuite> {
        self.buses.first().map(|b| &b.0)
    }

    /// The maneuver's description.
    pub fn describe(&self) -> String {
        self.maneuver.describe()
    }

    /// True once the end time has been simulated, or the run stopped early.
    pub fn finished(&self) -> bool {
        self.t_ns > self.end_ns || self.stopped_early.is_some()
    }

    /// Why the run ended before its end time (the car slowed below the model's range,
    /// e.g. after a spin), if it did.
    pub fn stopped_early(&self) -> Option<&str> {
        self.stopped_early.as_deref()
    }

    fn inputs(&mut self, t: f64) -> (Inputs, f64) {
        let cmd = self.maneuver.command(t, &self.state);
        let p = &self.vehicle.params;
        let max = p.max_motor_torque_nm;
        let h = self.config.step_ns as f64 * 1e-9;
        let (rl, rr) = match cmd.drive {
            Drive::TargetSpeed {
                speed_mps,
                yaw_torque_nm,
            } => {
                let total = self.controller.total_torque(
                    p,
                    speed_mps,
                    speed(&self.state),
                    self.state[idx::AY_LOAD],
                    cmd.mu,
                    h,
                );
                self.held_torque = total;
                (total / 2.0 - yaw_torque_nm, total / 2.0 + yaw_torque_nm)
            }
            Drive::HoldTorque { yaw_torque_nm } => {
                let total = self.held_torque;
                (total / 2.0 - yaw_torque_nm, total / 2.0 + yaw_torque_nm)
            }
            Drive::Torques { rl, rr } => (rl, rr),
        };
        let inputs = Inputs {
            delta: cmd.steering_wheel_rad / p.steering_ratio,
            drive_torque: [0.0, 0.0, rl.clamp(-max, max), rr.clamp(-max, max)],
            brake_torque: [0.0; 4],
            mu: cmd.mu,
            road: cmd.road,
        };
        (inputs, cmd.steering_wheel_rad)
    }

    /// Advances one step, sending due frames and truth rows to `sink`.
    pub fn step(&mut self, sink: &mut dyn SimSink) -> Result<(), SimError> {
        self.step_each(&mut [sink])
    }

    /// Advances one step: the due frames of cluster `i` go to `sinks[i]`, truth rows to
    /// every sink. A truth-only run takes one sink.
    ///
    /// # Panics
    /// If there is not one sink per cluster (a caller's bug, not an input's).
    pub fn step_each(&mut self, sinks: &mut [&mut dyn SimSink]) -> Result<(), SimError> {
        assert_eq!(
            sinks.len(),
            self.buses.len().max(1),
            "one sink per sensor cluster"
        );
        let t = self.time_s();
        let (u, steering_wheel) = self.inputs(t);
        let x = &self.state;
        // Every step, not only where something is due: the run must end at the same
        // step whichever clusters ride along.
        if !x.iter().all(|v| v.is_finite()) {
            return Err(SimError::Diverged { t });
        }
        if speed(x) < MIN_SPEED_MPS {
            self.stopped_early = Some(format!(
                "the car slowed to {:.1} km/h at t = {t:.3} s (|beta| {:.1} deg), below the model's range of 18 km/h and up; the run ends there",
                speed(x) * 3.6,
                sideslip(x).to_degrees().abs()
            ));
            return Ok(());
        }
        let truth_due = self.t_ns >= self.next_truth_ns;
        let sensors_due = self.buses.iter().any(|(s, _)| s.any_due(self.t_ns));
        if truth_due || sensors_due {
            let ev = self.vehicle.evaluate(x, &u);
            let ts = self.config.start.add_nanos(self.t_ns);
            if sensors_due {
                let (imu_ax, imu_ay) = self.vehicle.imu_specific_force(x, &ev, &u.road);
                let signals = TrueSignals {
                    omega: [
                        x[idx::OMEGA],
                        x[idx::OMEGA + 1],
                        x[idx::OMEGA + 2],
                        x[idx::OMEGA + 3],
                    ],
                    wheel_radius_m: self.vehicle.params.wheel_radius_m,
                    ax: imu_ax,
                    ay: imu_ay,
                    yaw_rate: x[idx::GAMMA],
                    steering_wheel,
                    torque: [u.drive_torque[2], u.drive_torque[3]],
                    beta: sideslip(x),
                };
                for ((sensors, encoder), sink) in self.buses.iter_mut().zip(sinks.iter_mut()) {
                    if !sensors.any_due(self.t_ns) {
                        continue;
                    }
                    self.readings.clear();
                    sensors.sample(self.t_ns, &signals, &mut self.readings);
                    for r in &self.readings {
                        self.frames.clear();
                        encoder.encode(r, &mut self.frames)?;
                        for frame in &self.frames {
                            sink.frame(ts, frame)?;
                        }
                    }
                }
            }
            if truth_due {
                self.next_truth_ns += self.truth_period_ns;
                let row = truth_row(t, ts, x, &ev, &u, steering_wheel);
                for sink in sinks.iter_mut() {
                    sink.truth(&row)?;
                }
            }
        }
        let h = self.config.step_ns as f64 * 1e-9;
        self.vehicle.step_rk4(&mut self.state, &u, h);
        self.t_ns += self.config.step_ns;
        Ok(())
    }

    /// Runs to the end.
    pub fn run(&mut self, sink: &mut dyn SimSink) -> Result<(), SimError> {
        self.run_each(&mut [sink])
    }

    /// Runs to the end, one sink per sensor cluster ([`Simulation::step_each`]).
    pub fn run_each(&mut self, sinks: &mut [&mut dyn SimSink]) -> Result<(), SimError> {
        while !self.finished() {
            self.step_each(sinks)?;
        }
        Ok(())
    }
}

/// The truth row of the state `x` at `t` (log clock `ts`) under inputs `u`.
fn truth_row(
    t: f64,
    ts: Timestamp,
    x: &State,
    ev: &Evaluation,
    u: &Inputs,
    steering_wheel: f64,
) -> TruthRow {
    let (v, beta) = (speed(x), sideslip(x));
    let a = |i: usize| ev.tan_alpha[i].atan().to_degrees();
    TruthRow {
        t,
        log_time_s: ts.as_secs_f64(),
        beta_deg: beta.to_degrees(),
        yaw_rate_dps: x[idx::GAMMA].to_degrees(),
        vx_mps: x[idx::VX],
        vy_mps: x[idx::VY],
        v_mps: v,
        ax_mps2: ev.ax,
        ay_mps2: ev.ay,
        delta_deg: u.delta.to_degrees(),
        steering_wheel_deg: steering_wheel.to_degrees(),
        torque_rl_nm: u.drive_torque[2],
        torque_rr_nm: u.drive_torque[3],
        mu: u.mu,
        omega_fl_radps: x[idx::OMEGA],
        omega_fr_radps: x[idx::OMEGA + 1],
        omega_rl_radps: x[idx::OMEGA + 2],
        omega_rr_radps: x[idx::OMEGA + 3],
        fz_fl_n: ev.fz[0],
        fz_fr_n: ev.fz[1],
        fz_rl_n: ev.fz[2],
        fz_rr_n: ev.fz[3],
        alpha_fl_deg: a(0),
        alpha_fr_deg: a(1),
        alpha_rl_deg: a(2),
        alpha_rr_deg: a(3),
        kappa_fl: ev.kappa[0],
        kappa_fr: ev.kappa[1],
        kappa_rl: ev.kappa[2],
        kappa_rr: ev.kappa[3],
        x_m: x[idx::X],
        y_m: x[idx::Y],
        psi_deg: x[idx::PSI].to_degrees(),
    }
}

/// Collects a run in memory (tests, benches, dataset generation).
#[derive(Default, Debug)]
pub struct MemorySink {
    /// Frames with their timestamps.
    pub frames: Vec<(Timestamp, Frame)>,
    /// Truth rows.
    pub truth: Vec<TruthRow>,
}

impl SimSink for MemorySink {
    fn frame(&mut self, timestamp: Timestamp, frame: &Frame) -> anyhow::Result<()> {
        self.frames.push((timestamp, *frame));
        Ok(())
    }
    fn truth(&mut self, row: &TruthRow) -> anyhow::Result<()> {
        self.truth.push(row.clone());
        Ok(())
    }
}
