//! Changes of the simulated world that no training drive saw: another car than the one
//! the model was trained on, worse sensors. The generalization suite of `sideslip eval`
//! runs its drives under them; the estimators keep the nominal car's parameters, as they
//! would on a car nobody measured.

use serde::Serialize;

use crate::sensors::SensorConfig;
use crate::vehicle::VehicleParams;

/// One change of the simulated car or its sensors.
#[derive(Copy, Clone, Debug, Default, PartialEq, Serialize)]
#[serde(rename_all = "kebab-case", tag = "kind")]
pub enum Variation {
    /// The car and sensors as the files say.
    #[default]
    Nominal,
    /// Mass and yaw inertia times `factor` (a loaded car).
    Mass {
        /// e.g. 1.25.
        factor: f64,
    },
    /// The CG moved forward by `share` of its distance to the front axle (lf shrinks,
    /// lr grows by as much; the wheelbase stays).
    CgForward {
        /// e.g. 0.10.
        share: f64,
    },
    /// Both axles' cornering stiffness times `factor` (other tyres, worn or cold).
    AxleStiffness {
        /// e.g. 0.75.
        factor: f64,
    },
    /// Another Magic Formula parameter set: a peakier, sharper-falling lateral curve
    /// (shape C 1.3 → 1.6, curvature E −0.2 → 0.3) and longitudinal (C 1.65 → 1.45).
    OtherMagicFormula,
    /// Every sensor error (noise, turn-on bias, bias walk, scale and radius errors)
    /// times `factor`; rates and latencies stay.
    SensorErrors {
        /// e.g. 2.0.
        factor: f64,
    },
    /// A raw, vibrating accelerometer: ax and ay white noise of `rms_mps2`.
    RawAccelerometer {
        /// RMS, m/s².
        rms_mps2: f64,
    },
}

impl Variation {
    /// The car the simulator drives.
    pub fn vehicle(&self, mut p: VehicleParams) -> VehicleParams {
        match *self {
            Variation::Mass { factor } => {
                p.mass_kg *= factor;
                p.yaw_inertia_kgm2 *= factor;
            }
            Variation::CgForward { share } => {
                let shift = share * p.lf_m;
                p.lf_m -= shift;
                p.lr_m += shift;
            }
            Variation::AxleStiffness { factor } => {
                p.cornering_stiffness_front_n_per_rad *= factor;
                p.cornering_stiffness_rear_n_per_rad *= factor;
            }
            Variation::OtherMagicFormula => {
                p.mf_lateral_shape_c = 1.6;
                p.mf_lateral_curvature_e = 0.3;
                p.mf_longitudinal_shape_c = 1.45;
            }
            _ => {}
        }
        p
    }

    /// The sensors the simulator reads the car with.
    pub fn sensors(&self, mut s: SensorConfig) -> SensorConfig {
        match *self {
            Variation::SensorErrors { factor } => {
                for x in [
                    &mut s.yaw_rate_noise_dps,
                    &mut s.yaw_rate_bias_max_dps,
                    &mut s.accel_noise_mps2,
                    &mut s.accel_bias_max_mps2,
                    &mut s.steering_noise_deg,
                    &mut s.wheel_speed_noise_kmh,
                    &mut s.torque_gain_error_max,
                    &mut s.torque_noise_nm,
                    &mut s.yaw_rate_bias_walk_dps_per_sqrt_s,
                    &mut s.accel_bias_walk_mps2_per_sqrt_s,
                    &mut s.yaw_rate_scale_error_max,
                    &mut s.accel_scale_error_max,
                    &mut s.wheel_radius_error_max,
                ] {
                    *x *= factor;
                }
            }
            Variation::RawAccelerometer { rms_mps2 } => s.accel_noise_mps2 = rms_mps2,
            _ => {}
        }
        s
    }

    /// e.g. `mass +25 %`; empty for [`Variation::Nominal`].
    pub fn label(&self) -> String {
        let pct = |f: f64| format!("{:+.0} %", (f - 1.0) * 100.0);
        match *self {
            Variation::Nominal => String::new(),
            Variation::Mass { factor } => format!("mass {}", pct(factor)),
            Variation::CgForward { share } => format!("CG forward {:.0} %", share * 100.0),
            Variation::AxleStiffness { factor } => format!("axle stiffness {}", pct(factor)),
            Variation::OtherMagicFormula => "other Magic Formula set".into(),
            Variation::SensorErrors { factor } => format!("sensor errors x{factor}"),
            Variation::RawAccelerometer { rms_mps2 } => {
                format!("raw accelerometer {rms_mps2} m/s2 RMS")
            }
        }
    }

    /// File-name part, e.g. `mass-1.25`; empty for [`Variation::Nominal`].
    pub fn stem(&self) -> String {
        match *self {
            Variation::Nominal => String::new(),
            Variation::Mass { factor } => format!("mass-{factor}"),
            Variation::CgForward { share } => format!("cg-forward-{share}"),
            Variation::AxleStiffness { factor } => format!("axle-stiffness-{factor}"),
            Variation::OtherMagicFormula => "other-mf".into(),
            Variation::SensorErrors { factor } => format!("sensor-errors-{factor}"),
            Variation::RawAccelerometer { rms_mps2 } => format!("raw-accel-{rms_mps2}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_variation_changes_what_it_names_and_nothing_else() {
        let p = VehicleParams::default_sedan();
        let s = SensorConfig::default();
        let heavy = Variation::Mass { factor: 1.25 }.vehicle(p.clone());
        assert_eq!(heavy.mass_kg, p.mass_kg * 1.25);
        assert_eq!(heavy.yaw_inertia_kgm2, p.yaw_inertia_kgm2 * 1.25);
        assert_eq!(Variation::Mass { factor: 1.25 }.sensors(s.clone()), s);
        let fwd = Variation::CgForward { share: 0.1 }.vehicle(p.clone());
        assert!((fwd.lf_m - 0.9 * p.lf_m).abs() < 1e-12);
        assert!((fwd.lf_m + fwd.lr_m - p.lf_m - p.lr_m).abs() < 1e-12);
        let noisy = Variation::SensorErrors { factor: 2.0 }.sensors(s.clone());
        assert_eq!(noisy.accel_bias_max_mps2, 2.0 * s.accel_bias_max_mps2);
        assert_eq!(noisy.imu_latency_ms, s.imu_latency_ms);
        assert_eq!(
            Variation::SensorErrors { factor: 2.0 }.vehicle(p.clone()),
            p
        );
        let raw = Variation::RawAccelerometer { rms_mps2: 2.0 }.sensors(s.clone());
        assert_eq!(raw.accel_noise_mps2, 2.0);
        assert_eq!(raw.yaw_rate_noise_dps, s.yaw_rate_noise_dps);
        let mf = Variation::OtherMagicFormula.vehicle(p.clone());
        assert_ne!(mf.mf_lateral_shape_c, p.mf_lateral_shape_c);
        assert_eq!(mf.mass_kg, p.mass_kg);
    }
}
