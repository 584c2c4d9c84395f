//! What ordinary sensors report about the simulated car: rates, latencies, white noise,
//! turn-on biases that then wander (a random walk: bias instability), scale-factor
//! errors, and the wheel radii the ESC does not know exactly; all drawn from the run's
//! seed. Gravity through roll, pitch, bank and grade and the IMU's lever arm come with
//! the true specific force ([`TrueSignals`]). Quantisation happens later, in the DBC
//! encoding.

use std::path::Path;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::config_file::{ConfigError, check_all, parse_toml, read_toml};

/// Sensor settings (`config/sensors.toml`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct SensorConfig {
    pub wheel_speed_rate_hz: f64,
    pub imu_rate_hz: f64,
    pub steering_rate_hz: f64,
    pub inverter_rate_hz: f64,
    pub wheel_speed_phase_ms: f64,
    pub steering_phase_ms: f64,
    pub imu_phase_ms: f64,
    pub inverter_phase_ms: f64,
    pub yaw_rate_noise_dps: f64,
    pub yaw_rate_bias_max_dps: f64,
    pub accel_noise_mps2: f64,
    pub accel_bias_max_mps2: f64,
    pub steering_noise_deg: f64,
    pub wheel_speed_noise_kmh: f64,
    pub torque_gain_error_max: f64,
    pub torque_noise_nm: f64,
    pub yaw_rate_bias_walk_dps_per_sqrt_s: f64,
    pub accel_bias_walk_mps2_per_sqrt_s: f64,
    pub yaw_rate_scale_error_max: f64,
    pub accel_scale_error_max: f64,
    pub wheel_radius_error_max: f64,
    pub wheel_speed_latency_ms: f64,
    pub imu_latency_ms: f64,
    pub steering_latency_ms: f64,
    pub inverter_latency_ms: f64,
    /// A reference slip-angle sensor (REF_SENSOR frames, like a Kistler Correvit or an
    /// OxTS INS on a test day): off unless asked for.
    #[serde(default)]
    pub reference_sensor: bool,
    #[serde(default = "default_reference_rate")]
    pub reference_rate_hz: f64,
    #[serde(default = "default_reference_phase")]
    pub reference_phase_ms: f64,
    /// RMS white noise of the measured β, deg.
    #[serde(default = "default_reference_noise")]
    pub reference_noise_deg: f64,
}

fn default_reference_rate() -> f64 {
    100.0
}
fn default_reference_phase() -> f64 {
    0.0
}
fn default_reference_noise() -> f64 {
    0.1
}

/// The shipped sensor file, compiled in.
pub use crate::assets::SENSORS_TOML as DEFAULT_TOML;

/// A sensor file that cannot be used.
pub type SensorConfigError = ConfigError;

impl Default for SensorConfig {
    fn default() -> Self {
        SensorConfig::from_toml(DEFAULT_TOML, "config/sensors.toml", 1_000_000)
            .expect("shipped sensors.toml is valid")
    }
}

/// Sample timing of one channel on the simulator's integer-nanosecond clock: the next
/// due instant, advanced by whole periods (no modulo per step, no drift).
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub struct Schedule {
    /// Period, ns.
    pub period_ns: i64,
    /// Next sample instant, ns.
    pub next_ns: i64,
}

impl Schedule {
    /// True when a sample is due at `t_ns`.
    #[inline]
    pub fn due(&self, t_ns: i64) -> bool {
        t_ns >= self.next_ns
    }

    /// Marks the sample at `t_ns` as taken.
    #[inline]
    pub fn advance(&mut self, t_ns: i64) {
        while self.next_ns <= t_ns {
            self.next_ns += self.period_ns;
        }
    }
}

impl SensorConfig {
    /// Loads a file, checking rates against the simulator step `step_ns`.
    pub fn load(path: impl AsRef<Path>, step_ns: i64) -> Result<SensorConfig, SensorConfigError> {
        let path = path.as_ref();
        let (c, _): (SensorConfig, _) = read_toml(path)?;
        c.validate(path, step_ns)?;
        Ok(c)
    }

    /// Parses and validates TOML text.
    pub fn from_toml(
        text: &str,
        path: impl AsRef<Path>,
        step_ns: i64,
    ) -> Result<SensorConfig, SensorConfigError> {
        let path = path.as_ref();
        let c: SensorConfig = parse_toml(text, path)?;
        c.validate(path, step_ns)?;
        Ok(c)
    }

    fn validate(&self, path: &Path, step_ns: i64) -> Result<(), SensorConfigError> {
        let step_ms = step_ns as f64 / 1e6;
        let multiple_of_step = |ns: f64| (ns / step_ns as f64).fract().abs() < 1e-9;
        for (rate_key, rate, phase_key, phase) in self.channels() {
            check_all(
                path,
                &[(rate_key, rate)],
                |r| r > 0.0 && multiple_of_step(1e9 / r),
                &format!(
                    "must be above 0 and divide the simulation rate of {} Hz",
                    1e3 / step_ms
                ),
            )?;
            let period_ms = 1e3 / rate;
            check_all(
                path,
                &[(phase_key, phase)],
                |ph| (0.0..period_ms).contains(&ph) && multiple_of_step(ph * 1e6),
                &format!(
                    "must be a multiple of the {step_ms} ms step and below the {period_ms} ms period"
                ),
            )?;
        }
        check_all(
            path,
            &[
                ("yaw_rate_noise_dps", self.yaw_rate_noise_dps),
                ("yaw_rate_bias_max_dps", self.yaw_rate_bias_max_dps),
                ("accel_noise_mps2", self.accel_noise_mps2),
                ("accel_bias_max_mps2", self.accel_bias_max_mps2),
                ("steering_noise_deg", self.steering_noise_deg),
                ("wheel_speed_noise_kmh", self.wheel_speed_noise_kmh),
                ("torque_gain_error_max", self.torque_gain_error_max),
                ("torque_noise_nm", self.torque_noise_nm),
                ("reference_noise_deg", self.reference_noise_deg),
                (
                    "yaw_rate_bias_walk_dps_per_sqrt_s",
                    self.yaw_rate_bias_walk_dps_per_sqrt_s,
                ),
                (
                    "accel_bias_walk_mps2_per_sqrt_s",
                    self.accel_bias_walk_mps2_per_sqrt_s,
                ),
            ],
            |v| v.is_finite() && v >= 0.0,
            "a finite number, 0 or more",
        )?;
        check_all(
            path,
            &[
                ("yaw_rate_scale_error_max", self.yaw_rate_scale_error_max),
                ("accel_scale_error_max", self.accel_scale_error_max),
                ("wheel_radius_error_max", self.wheel_radius_error_max),
            ],
            |v| (0.0..0.5).contains(&v),
            "a fraction in [0, 0.5)",
        )?;
        check_all(
            path,
            &[
                ("wheel_speed_latency_ms", self.wheel_speed_latency_ms),
                ("imu_latency_ms", self.imu_latency_ms),
                ("steering_latency_ms", self.steering_latency_ms),
                ("inverter_latency_ms", self.inverter_latency_ms),
            ],
            |ms| (0.0..=1000.0).contains(&ms) && multiple_of_step(ms * 1e6),
            &format!("a multiple of the {step_ms} ms step, 0 to 1000"),
        )
    }

    fn latency_ns(ms: f64) -> i64 {
        (ms * 1e6).round() as i64
    }

    /// (rate key, rate, phase key, phase) of each channel.
    fn channels(&self) -> [(&'static str, f64, &'static str, f64); 5] {
        [
            (
                "reference_rate_hz",
                self.reference_rate_hz,
                "reference_phase_ms",
                self.reference_phase_ms,
            ),
            (
                "wheel_speed_rate_hz",
                self.wheel_speed_rate_hz,
                "wheel_speed_phase_ms",
                self.wheel_speed_phase_ms,
            ),
            (
                "imu_rate_hz",
                self.imu_rate_hz,
                "imu_phase_ms",
                self.imu_phase_ms,
            ),
            (
                "steering_rate_hz",
                self.steering_rate_hz,
                "steering_phase_ms",
                self.steering_phase_ms,
            ),
            (
                "inverter_rate_hz",
                self.inverter_rate_hz,
                "inverter_phase_ms",
                self.inverter_phase_ms,
            ),
        ]
    }

    fn schedule(rate_hz: f64, phase_ms: f64) -> Schedule {
        Schedule {
            period_ns: (1e9 / rate_hz).round() as i64,
            next_ns: (phase_ms * 1e6).round() as i64,
        }
    }
}

/// What the car's true motion is at a sample instant (inputs to the sensors).
#[derive(Copy, Clone, Debug, PartialEq, Default)]
pub struct TrueSignals {
    /// Wheel angular speeds, rad/s.
    pub omega: [f64; 4],
    /// Wheel rolling radius, m.
    pub wheel_radius_m: f64,
    /// Body-frame accelerations at the CG, m/s².
    pub ax: f64,
    /// See `ax`.
    pub ay: f64,
    /// Yaw rate, rad/s.
    pub yaw_rate: f64,
    /// Steering-wheel angle, rad.
    pub steering_wheel: f64,
    /// Rear motor torques (left, right), N·m.
    pub torque: [f64; 2],
    /// Sideslip at the CG, rad (what a reference sensor measures).
    pub beta: f64,
}

/// One sensor reading, in the units the DBC carries.
#[derive(Copy, Clone, Debug, PartialEq)]
pub enum Reading {
    /// Four wheel speeds, km/h (FL, FR, RL, RR).
    WheelSpeeds([f64; 4]),
    /// IMU.
    Imu {
        /// deg/s.
        yaw_rate_dps: f64,
        /// m/s².
        ax: f64,
        /// m/s².
        ay: f64,
    },
    /// Steering-wheel angle sensor.
    Steering {
        /// deg.
        angle_deg: f64,
        /// deg/s.
        rate_dps: f64,
    },
    /// One rear inverter (0 = left, 1 = right).
    Inverter {
        /// Which side.
        side: usize,
        /// Reported torque, N·m.
        torque_nm: f64,
        /// Motor (= wheel) speed, rpm.
        speed_rpm: f64,
    },
    /// Reference sensor's sideslip, deg.
    Reference {
        /// deg.
        beta_deg: f64,
    },
}

/// The sensor cluster of one run: its configuration, the biases drawn for it, its RNG.
#[derive(Clone, Debug)]
pub struct SensorSuite {
    config: SensorConfig,
    rng: ChaCha8Rng,
    wheel: Schedule,
    imu: Schedule,
    steering: Schedule,
    inverter: Schedule,
    reference: Schedule,
    /// The reference sensor's own noise stream: switching it on changes no other reading.
    reference_rng: ChaCha8Rng,
    /// Biases now: yaw rate (deg/s), ax, ay (m/s²); drawn at turn-on, then wandering.
    pub bias: (f64, f64, f64),
    /// Drawn scale factors: yaw rate, ax, ay (1 + error).
    pub scale: (f64, f64, f64),
    /// Drawn wheel-radius factors (true radius over the one the ESC assumes), FL..RR.
    pub wheel_radius: [f64; 4],
    /// Drawn inverter gain errors (left, right).
    pub torque_gain: [f64; 2],
    /// Latency per channel, ns (wheel, steering, reference, IMU, inverters).
    latency_ns: [i64; 5],
    /// Readings taken, waiting out their channel's latency: (release ns, channel order,
    /// reading).
    in_flight: Vec<(i64, u8, Reading)>,
    last_steer_deg: Option<f64>,
    next_any: i64,
}

impl SensorSuite {
    /// A cluster with biases drawn from `seed`.
    pub fn new(config: SensorConfig, seed: u64) -> SensorSuite {
        // A separate stream from the maneuver's, so changing a sensor does not change the drive.
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5E45_0125_EED5_0000);
        let mut sym = |m: f64| {
            if m > 0.0 {
                rng.random_range(-m..=m)
            } else {
                0.0
            }
        };
        let bias = (
            sym(config.yaw_rate_bias_max_dps),
            sym(config.accel_bias_max_mps2),
            sym(config.accel_bias_max_mps2),
        );
        let torque_gain = [
            1.0 + sym(config.torque_gain_error_max),
            1.0 + sym(config.torque_gain_error_max),
        ];
        let scale = (
            1.0 + sym(config.yaw_rate_scale_error_max),
            1.0 + sym(config.accel_scale_error_max),
            1.0 + sym(config.accel_scale_error_max),
        );
        let wheel_radius = [(); 4].map(|_| 1.0 + sym(config.wheel_radius_error_max));
        let latency_ns = [
            SensorConfig::latency_ns(config.wheel_speed_latency_ms),
            SensorConfig::latency_ns(config.steering_latency_ms),
            0,
            SensorConfig::latency_ns(config.imu_latency_ms),
            SensorConfig::latency_ns(config.inverter_latency_ms),
        ];
        let mut suite = SensorSuite {
            wheel: SensorConfig::schedule(config.wheel_speed_rate_hz, config.wheel_speed_phase_ms),
            imu: SensorConfig::schedule(config.imu_rate_hz, config.imu_phase_ms),
            steering: SensorConfig::schedule(config.steering_rate_hz, config.steering_phase_ms),
            inverter: SensorConfig::schedule(config.inverter_rate_hz, config.inverter_phase_ms),
            reference: if config.reference_sensor {
                SensorConfig::schedule(config.reference_rate_hz, config.reference_phase_ms)
            } else {
                Schedule {
                    period_ns: i64::MAX,
                    next_ns: i64::MAX,
                }
            },
            reference_rng: ChaCha8Rng::seed_from_u64(seed ^ 0x2EF0_5E45_0000_0001),
            config,
            rng,
            bias,
            scale,
            wheel_radius,
            torque_gain,
            latency_ns,
            in_flight: Vec::with_capacity(8),
            last_steer_deg: None,
            next_any: 0,
        };
        suite.update_next_any();
        suite
    }

    /// The configuration in use.
    pub fn config(&self) -> &SensorConfig {
        &self.config
    }

    /// True when any reading is due at `t_ns` (lets the simulator skip work otherwise).
    #[inline]
    pub fn any_due(&self, t_ns: i64) -> bool {
        t_ns >= self.next_any
    }

    fn update_next_any(&mut self) {
        self.next_any = self
            .wheel
            .next_ns
            .min(self.imu.next_ns)
            .min(self.steering.next_ns)
            .min(self.inverter.next_ns)
            .min(self.reference.next_ns);
        for (release, _, _) in &self.in_flight {
            self.next_any = self.next_any.min(*release);
        }
    }

    /// Bias random walk over `dt` s: one step of σ·√dt.
    fn walk(&mut self, sigma_per_sqrt_s: f64, dt: f64) -> f64 {
        self.noise(sigma_per_sqrt_s * dt.sqrt())
    }

    fn noise(&mut self, rms: f64) -> f64 {
        if rms == 0.0 {
            return 0.0;
        }
        let z: f64 = StandardNormal.sample(&mut self.rng);
        rms * z
    }

    /// Readings due at `t_ns`: each channel samples the truth on its schedule, and the
    /// reading reaches the bus its latency later. Readings leaving together leave in a
    /// fixed order (wheel, steering, reference, IMU, inverters: a reference sample
    /// leaving with the IMU's is on the bus before it).
    pub fn sample(&mut self, t_ns: i64, truth: &TrueSignals, out: &mut Vec<Reading>) {
        let latency = self.latency_ns;
        if self.wheel.due(t_ns) {
            let mut ws = [0.0; 4];
            for (i, w) in ws.iter_mut().enumerate() {
                let n = self.noise(self.config.wheel_speed_noise_kmh);
                *w = (truth.omega[i].abs() * truth.wheel_radius_m * self.wheel_radius[i] * 3.6 + n)
                    .max(0.0);
            }
            self.in_flight
                .push((t_ns + latency[0], 0, Reading::WheelSpeeds(ws)));
            self.wheel.advance(t_ns);
        }
        if self.steering.due(t_ns) {
            let angle_deg =
                truth.steering_wheel.to_degrees() + self.noise(self.config.steering_noise_deg);
            let period = self.steering.period_ns as f64 * 1e-9;
            let rate_dps = self
                .last_steer_deg
                .map_or(0.0, |prev| (angle_deg - prev) / period);
            self.last_steer_deg = Some(angle_deg);
            self.in_flight.push((
                t_ns + latency[1],
                1,
                Reading::Steering {
                    angle_deg,
                    rate_dps,
                },
            ));
            self.steering.advance(t_ns);
        }
        if self.reference.due(t_ns) {
            let rms = self.config.reference_noise_deg;
            let n = if rms > 0.0 {
                let z: f64 = StandardNormal.sample(&mut self.reference_rng);
                rms * z
            } else {
                0.0
            };
            self.in_flight.push((
                t_ns + latency[2],
                2,
                Reading::Reference {
                    beta_deg: truth.beta.to_degrees() + n,
                },
            ));
            self.reference.advance(t_ns);
        }
        if self.imu.due(t_ns) {
            let dt = self.imu.period_ns as f64 * 1e-9;
            let (gw, aw) = (
                self.config.yaw_rate_bias_walk_dps_per_sqrt_s,
                self.config.accel_bias_walk_mps2_per_sqrt_s,
            );
            self.bias.0 += self.walk(gw, dt);
            self.bias.1 += self.walk(aw, dt);
            self.bias.2 += self.walk(aw, dt);
            let yaw_rate_dps = truth.yaw_rate.to_degrees() * self.scale.0
                + self.bias.0
                + self.noise(self.config.yaw_rate_noise_dps);
            let ax =
                truth.ax * self.scale.1 + self.bias.1 + self.noise(self.config.accel_noise_mps2);
            let ay =
                truth.ay * self.scale.2 + self.bias.2 + self.noise(self.config.accel_noise_mps2);
            self.in_flight.push((
                t_ns + latency[3],
                3,
                Reading::Imu {
                    yaw_rate_dps,
                    ax,
                    ay,
                },
            ));
            self.imu.advance(t_ns);
        }
        if self.inverter.due(t_ns) {
            for side in 0..2 {
                let torque_nm = truth.torque[side] * self.torque_gain[side]
                    + self.noise(self.config.torque_noise_nm);
                let speed_rpm = truth.omega[2 + side] * 60.0 / (2.0 * std::f64::consts::PI);
                self.in_flight.push((
                    t_ns + latency[4],
                    4,
                    Reading::Inverter {
                        side,
                        torque_nm,
                        speed_rpm,
                    },
                ));
            }
            self.inverter.advance(t_ns);
        }
        // Oldest first; at equal release times in channel order (wheel, steering,
        // reference, IMU, inverters), readings of one channel in the order sampled.
        self.in_flight
            .sort_by_key(|(release, order, _)| (*release, *order));
        let ready = self
            .in_flight
            .partition_point(|(release, _, _)| *release <= t_ns);
        out.extend(self.in_flight.drain(..ready).map(|(_, _, r)| r));
        self.update_next_any();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_rates_and_phases_name_the_key() {
        let cases = [
            (
                "imu_rate_hz = 100.0",
                "imu_rate_hz = 300.0",
                "imu_rate_hz = 300 is invalid: must be above 0 and divide",
            ),
            (
                "imu_phase_ms = 5.0",
                "imu_phase_ms = 10.0",
                "imu_phase_ms = 10 is invalid: must be a multiple of the 1 ms step and below the 10 ms period",
            ),
            (
                "torque_noise_nm = 1.0",
                "torque_noise_nm = -1.0",
                "torque_noise_nm = -1 is invalid",
            ),
        ];
        for (from, to, want) in cases {
            let text = DEFAULT_TOML.replace(from, to);
            let e = SensorConfig::from_toml(&text, "s.toml", 1_000_000)
                .unwrap_err()
                .to_string();
            assert!(e.starts_with("s.toml: ") && e.contains(want), "{e}");
        }
        let e = SensorConfig::from_toml("imu_rate_hz = 100.0\n", "s.toml", 1_000_000)
            .unwrap_err()
            .to_string();
        assert!(e.contains("missing field"), "{e}");
    }
}
