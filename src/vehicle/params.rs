//! Vehicle parameters, loaded from `config/vehicle.toml`.

use std::path::Path;

use crate::config_file::{ConfigError, check_all, parse_toml, read_toml};

use serde::{Deserialize, Serialize};

/// Standard gravity, m/s².
pub const G: f64 = 9.80665;

/// Every parameter of the simulated car. Field names carry their units.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct VehicleParams {
    pub mass_kg: f64,
    pub yaw_inertia_kgm2: f64,
    pub lf_m: f64,
    pub lr_m: f64,
    pub track_m: f64,
    pub cg_height_m: f64,
    pub roll_stiffness_front_share: f64,
    pub load_transfer_time_constant_s: f64,
    pub roll_gradient_deg_per_g: f64,
    pub pitch_gradient_deg_per_g: f64,
    pub imu_x_m: f64,
    pub imu_y_m: f64,
    pub drag_coefficient: f64,
    pub frontal_area_m2: f64,
    pub air_density_kg_per_m3: f64,
    pub rolling_resistance_coefficient: f64,
    pub wheel_radius_m: f64,
    pub wheel_inertia_front_kgm2: f64,
    pub wheel_inertia_rear_kgm2: f64,
    pub cornering_stiffness_front_n_per_rad: f64,
    pub cornering_stiffness_rear_n_per_rad: f64,
    pub longitudinal_stiffness_n: f64,
    pub friction_load_sensitivity: f64,
    pub mf_lateral_shape_c: f64,
    pub mf_lateral_curvature_e: f64,
    pub mf_longitudinal_shape_c: f64,
    pub mf_longitudinal_curvature_e: f64,
    pub steering_ratio: f64,
    pub max_motor_torque_nm: f64,
    pub max_steering_wheel_deg: f64,
}

/// A parameter file that cannot be used.
pub type ParamsError = ConfigError;

/// The parameter file shipped with the repository, compiled in so the tools work from
/// any directory.
pub use crate::assets::VEHICLE_TOML as DEFAULT_TOML;

impl VehicleParams {
    /// The shipped mid-size sedan.
    pub fn default_sedan() -> VehicleParams {
        Self::from_toml(DEFAULT_TOML, "config/vehicle.toml")
            .expect("shipped config/vehicle.toml is valid")
    }

    /// Loads a parameter file.
    pub fn load(path: impl AsRef<Path>) -> Result<VehicleParams, ParamsError> {
        let path = path.as_ref();
        let (p, _): (VehicleParams, _) = read_toml(path)?;
        p.validate(path)?;
        Ok(p)
    }

    /// Parses and validates TOML text; `path` names it in errors.
    pub fn from_toml(text: &str, path: impl AsRef<Path>) -> Result<VehicleParams, ParamsError> {
        let path = path.as_ref();
        let p: VehicleParams = parse_toml(text, path)?;
        p.validate(path)?;
        Ok(p)
    }

    fn validate(&self, path: &Path) -> Result<(), ParamsError> {
        self.check_sizes(path)?;
        self.check_shares_and_shapes(path)
    }

    /// Masses, lengths, stiffnesses, limits: positive; drag and rolling resistance: not
    /// negative.
    fn check_sizes(&self, path: &Path) -> Result<(), ParamsError> {
        let positive = [
            ("mass_kg", self.mass_kg),
            ("yaw_inertia_kgm2", self.yaw_inertia_kgm2),
            ("lf_m", self.lf_m),
            ("lr_m", self.lr_m),
            ("track_m", self.track_m),
            ("cg_height_m", self.cg_height_m),
            (
                "load_transfer_time_constant_s",
                self.load_transfer_time_constant_s,
            ),
            ("air_density_kg_per_m3", self.air_density_kg_per_m3),
            ("wheel_radius_m", self.wheel_radius_m),
            ("wheel_inertia_front_kgm2", self.wheel_inertia_front_kgm2),
            ("wheel_inertia_rear_kgm2", self.wheel_inertia_rear_kgm2),
            (
                "cornering_stiffness_front_n_per_rad",
                self.cornering_stiffness_front_n_per_rad,
            ),
            (
                "cornering_stiffness_rear_n_per_rad",
                self.cornering_stiffness_rear_n_per_rad,
            ),
            ("longitudinal_stiffness_n", self.longitudinal_stiffness_n),
            ("steering_ratio", self.steering_ratio),
            ("max_motor_torque_nm", self.max_motor_torque_nm),
            ("max_steering_wheel_deg", self.max_steering_wheel_deg),
        ];
        check_all(
            path,
            &positive,
            |v| v.is_finite() && v > 0.0,
            "a finite number greater than 0",
        )?;
        let non_negative = [
            ("drag_coefficient", self.drag_coefficient),
            ("frontal_area_m2", self.frontal_area_m2),
            (
                "rolling_resistance_coefficient",
                self.rolling_resistance_coefficient,
            ),
        ];
        check_all(
            path,
            &non_negative,
            |v| v.is_finite() && v >= 0.0,
            "a finite number, 0 or more",
        )?;
        Ok(())
    }

    /// Gradients, positions, shares and the Magic Formula's shape within their ranges.
    fn check_shares_and_shapes(&self, path: &Path) -> Result<(), ParamsError> {
        check_all(
            path,
            &[
                ("roll_gradient_deg_per_g", self.roll_gradient_deg_per_g),
                ("pitch_gradient_deg_per_g", self.pitch_gradient_deg_per_g),
            ],
            |v| (0.0..=15.0).contains(&v),
            "in [0, 15] deg per g",
        )?;
        check_all(
            path,
            &[("imu_x_m", self.imu_x_m), ("imu_y_m", self.imu_y_m)],
            |v| v.is_finite() && v.abs() <= 3.0,
            "a position within 3 m of the CG",
        )?;
        check_all(
            path,
            &[("friction_load_sensitivity", self.friction_load_sensitivity)],
            |v| (-0.5..=0.0).contains(&v),
            "in [-0.5, 0] (friction falls with load)",
        )?;
        check_all(
            path,
            &[(
                "roll_stiffness_front_share",
                self.roll_stiffness_front_share,
            )],
            |v| (0.0..=1.0).contains(&v),
            "a fraction in [0, 1]",
        )?;
        check_all(
            path,
            &[
                ("mf_lateral_shape_c", self.mf_lateral_shape_c),
                ("mf_longitudinal_shape_c", self.mf_longitudinal_shape_c),
            ],
            |v| v > 0.0 && v < 2.0,
            "a Magic Formula shape factor in (0, 2)",
        )?;
        check_all(
            path,
            &[
                ("mf_lateral_curvature_e", self.mf_lateral_curvature_e),
                (
                    "mf_longitudinal_curvature_e",
                    self.mf_longitudinal_curvature_e,
                ),
            ],
            |v| v.is_finite() && v < 1.0,
            "a Magic Formula curvature factor below 1",
        )
    }

    /// Wheelbase L = lf + lr.
    pub fn wheelbase_m(&self) -> f64 {
        self.lf_m + self.lr_m
    }

    /// Axle cornering stiffnesses (front, rear), N/rad.
    pub fn axle_cornering_stiffness(&self) -> (f64, f64) {
        (
            2.0 * self.cornering_stiffness_front_n_per_rad,
            2.0 * self.cornering_stiffness_rear_n_per_rad,
        )
    }

    /// Understeer gradient of the linear bicycle model, rad per m/s² of lateral
    /// acceleration: K = m/L · (lr/Cf − lf/Cr).
    pub fn understeer_gradient(&self) -> f64 {
        let (cf, cr) = self.axle_cornering_stiffness();
        self.mass_kg / self.wheelbase_m() * (self.lr_m / cf - self.lf_m / cr)
    }

    /// Road-wheel angle (rad) that gives lateral acceleration `ay` at speed `v` in the
    /// linear bicycle model's steady state: δ = ay·(L + K·v²)/v². Used to size maneuvers.
    pub fn steady_state_delta_for_ay(&self, v_mps: f64, ay: f64) -> f64 {
        let v2 = v_mps.max(1.0).powi(2);
        ay * (self.wheelbase_m() + self.understeer_gradient() * v2) / v2
    }

    /// Road-wheel angle (rad) for a steady turn at lateral acceleration `ay` and speed
    /// `v` on friction `mu`, from the bicycle model with Dugoff axle characteristics
    /// (δ = L·γ/v + α_f − α_r, each α from inverting eq. 3–5 for the axle's share of
    /// m·ay). Unlike the linear model it accounts for the tyres saturating, so maneuvers
    /// sized with it reach the lateral acceleration they aim at. `ay` is capped at 98 %
    /// of μ·g, beyond which no steady turn exists.
    pub fn steady_state_delta_nonlinear(&self, v_mps: f64, ay: f64, mu: f64) -> f64 {
        let ay = ay.clamp(-0.98 * mu * G, 0.98 * mu * G);
        let v = v_mps.max(1.0);
        let (fz_f, fz_r) = self.static_loads();
        let l = self.wheelbase_m();
        // Per-tyre lateral force of each axle.
        let fy_f = self.mass_kg * ay * self.lr_m / l / 2.0;
        let fy_r = self.mass_kg * ay * self.lf_m / l / 2.0;
        let slip = |fy: f64, fz: f64, c: f64| {
            let q = (fy / (mu * fz)).abs();
            let tan_a = if q <= 0.5 {
                q * mu * fz / c
            } else {
                mu * fz / (2.0 * c * 2.0 * (1.0 - q))
            };
            tan_a.atan().copysign(fy)
        };
        let af = slip(fy_f, fz_f, self.cornering_stiffness_front_n_per_rad);
        let ar = slip(fy_r, fz_r, self.cornering_stiffness_rear_n_per_rad);
        l * ay / (v * v) + af - ar
    }

    /// Static normal load per tyre (front, rear), N.
    pub fn static_loads(&self) -> (f64, f64) {
        let w = self.mass_kg * G / (2.0 * self.wheelbase_m());
        (w * self.lr_m, w * self.lf_m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_file_loads() {
        let p = VehicleParams::default_sedan();
        assert_eq!(p.mass_kg, 1610.0);
    }

    #[test]
    fn unknown_key_and_range_errors_name_file_and_field() {
        let text = format!("{DEFAULT_TOML}\nwingspan_m = 3.0\n");
        let e = VehicleParams::from_toml(&text, "v.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("v.toml") && e.contains("wingspan_m"), "{e}");
        let text = DEFAULT_TOML.replace("mass_kg = 1610.0", "mass_kg = -3.0");
        let e = VehicleParams::from_toml(&text, "v.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("mass_kg") && e.contains("greater than 0"), "{e}");
        let text = DEFAULT_TOML.replace("mass_kg = 1610.0", "mass_kg = \"heavy\"");
        let e = VehicleParams::from_toml(&text, "v.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("line"), "no line number: {e}");
    }
}
