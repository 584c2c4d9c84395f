//! A physical model of β the network can be trained to correct (`residual` in
//! config/train.toml): the network then learns β − prior, and the pipeline adds the
//! prior back. The model's parameters are stored in the model file, so the daemon and
//! replay compute the very prior the network was trained against.
//!
//! The one model is the rear axle with a linear tyre. The rear slip angle is
//! α_r = β − l_r·γ/v_x and the tyre's force F_yr = −C_r·α_r, so β = l_r·γ/v_x − F_yr/C_r; the rear axle's lateral force
//! follows from the two equations of motion of the single-track model,
//! m·a_y = F_yf + F_yr and I_z·γ̇ = l_f·F_yf − l_r·F_yr:
//! F_yr = (l_f·m·a_y,cg − I_z·γ̇)/L. The accelerometer sits `imu_x_m` ahead of the CG,
//! where it reads a_y,cg + x·γ̇. Every term is measured (v_x, a_y, γ, γ̇); no steering
//! angle and no front tyre enter, so the prior holds at any steering ratio and is wrong
//! only by the rear tyre's nonlinearity — which is the network's to learn.
//!
//! `rear-axle-brush` takes that nonlinearity from the friction estimate: the rear axle
//! as a brush tyre (Fiala) at μ̂ (the model input `mu_hat`), F = μF_z·(1 − (1 − x)³),
//! x = C·|α|/(3μF_z), inverted in closed form: |α| = (3μF_z/C)·(1 − (1 − |F|/μF_z)^(1/3)),
//! F_z the static rear axle load. Below the limit it is the linear tyre's α grown by
//! up to 2.2× (|F| capped at 98 % of μF_z); without a μ̂ it is the linear one.

use serde::{Deserialize, Serialize};

use super::features::{Channel, InputName};
use crate::vehicle::VehicleParams;

/// Below this speed the prior uses this speed (l_r·γ/v_x is undefined at rest).
pub const MIN_SPEED_MPS: f64 = 3.0;

/// The names of the model inputs the prior reads, in the order of [`Prior::beta_deg`]
/// (`rear-axle-brush` reads μ̂ too: [`MU_INPUT`]).
pub const PRIOR_INPUTS: [InputName; 4] = [
    InputName::value(Channel::Vx),
    InputName::value(Channel::Ay),
    InputName::value(Channel::YawRate),
    InputName::rate(Channel::YawRate),
];

/// The input `rear-axle-brush` reads μ̂ from.
pub const MU_INPUT: InputName = InputName::value(Channel::MuHat);

/// The share of μF_z the brush inverse is capped at (beyond it the tyre slides, and
/// α is no function of the force).
pub const BRUSH_CAP: f64 = 0.98;

/// The brush tyre's slip angle at a force `u` of μF_z (capped at [`BRUSH_CAP`]), in units
/// of μF_z/C: 3(1 − (1 − u)^⅓). The rear-axle-brush prior and the physical model's
/// secant stiffness both read it.
pub fn brush_slip(u: f64) -> f64 {
    3.0 * (1.0 - (1.0 - u.abs().min(BRUSH_CAP)).cbrt())
}

/// Where the prior's inputs are among the model's: [`PRIOR_INPUTS`] in order, then μ̂'s
/// (`usize::MAX`: the inputs have none).
pub type PriorAt = [usize; 5];

/// Which physical model (config/train.toml `residual`).
#[derive(Copy, Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PriorKind {
    /// The rear axle with a linear tyre (module doc).
    RearAxle,
    /// The rear axle as a brush tyre at μ̂ (module doc).
    RearAxleBrush,
}

impl PriorKind {
    /// The model reads μ̂ (the input `mu_hat`).
    pub fn reads_mu(self) -> bool {
        self == PriorKind::RearAxleBrush
    }
}

/// The prior with the car's parameters, as stored in the model file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Prior {
    /// The model.
    pub kind: PriorKind,
    /// Mass, kg.
    pub mass_kg: f64,
    /// Yaw inertia, kg·m².
    pub yaw_inertia_kgm2: f64,
    /// CG to front axle, m.
    pub lf_m: f64,
    /// CG to rear axle, m.
    pub lr_m: f64,
    /// Rear axle cornering stiffness (both tyres), N/rad.
    pub c_rear_axle_n_per_rad: f64,
    /// Accelerometer ahead of the CG, m.
    pub imu_x_m: f64,
    /// Range of the true β in the training data, deg (the network's output range is
    /// that of the residual).
    pub beta_min_deg: f64,
    /// See `beta_min_deg`.
    pub beta_max_deg: f64,
}

impl Prior {
    /// The prior for the car `p` (β range to be set by training).
    pub fn for_vehicle(kind: PriorKind, p: &VehicleParams) -> Prior {
        Prior {
            kind,
            mass_kg: p.mass_kg,
            yaw_inertia_kgm2: p.yaw_inertia_kgm2,
            lf_m: p.lf_m,
            lr_m: p.lr_m,
            c_rear_axle_n_per_rad: p.axle_cornering_stiffness().1,
            imu_x_m: p.imu_x_m,
            beta_min_deg: 0.0,
            beta_max_deg: 0.0,
        }
    }

    /// β from the measured v_x (m/s), a_y at the IMU (m/s²), γ (rad/s) and γ̇ (rad/s²), deg.
    pub fn beta_deg(&self, vx: f64, ay: f64, yaw_rate: f64, yaw_accel: f64) -> f64 {
        self.beta_at_mu_deg(vx, ay, yaw_rate, yaw_accel, f64::NAN)
    }

    /// [`Prior::beta_deg`] on a road of friction `mu` (used by `rear-axle-brush`; NaN:
    /// the linear tyre).
    pub fn beta_at_mu_deg(&self, vx: f64, ay: f64, yaw_rate: f64, yaw_accel: f64, mu: f64) -> f64 {
        let l = self.lf_m + self.lr_m;
        let ay_cg = ay - self.imu_x_m * yaw_accel;
        let fy_rear = (self.lf_m * self.mass_kg * ay_cg - self.yaw_inertia_kgm2 * yaw_accel) / l;
        let c = self.c_rear_axle_n_per_rad;
        let alpha = match self.kind {
            PriorKind::RearAxleBrush if mu.is_finite() && mu > 0.0 => {
                let grip = mu * self.mass_kg * crate::vehicle::G * self.lf_m / l;
                -fy_rear.signum() * grip / c * brush_slip(fy_rear / grip)
            }
            _ => -fy_rear / c,
        };
        (self.lr_m * yaw_rate / vx.max(MIN_SPEED_MPS) + alpha).to_degrees()
    }

    /// The prior of one feature row; `at` from [`Prior::locate`].
    pub fn of_row(&self, row: &[f64], at: &PriorAt) -> f64 {
        let mu = row.get(at[4]).copied().unwrap_or(f64::NAN);
        self.beta_at_mu_deg(row[at[0]], row[at[1]], row[at[2]], row[at[3]], mu)
    }

    /// Where each of [`PRIOR_INPUTS`] is among `inputs`; the first missing one otherwise.
    pub fn locate(inputs: &[InputName]) -> Result<PriorAt, InputName> {
        let mut at = [usize::MAX; 5];
        for (slot, want) in at.iter_mut().zip(PRIOR_INPUTS) {
            *slot = inputs.iter().position(|n| *n == want).ok_or(want)?;
        }
        if let Some(k) = inputs.iter().position(|n| *n == MU_INPUT) {
            at[4] = k;
        }
        Ok(at)
    }

    /// [`Prior::locate`] for `kind`: `rear-axle-brush` needs μ̂ too.
    pub fn locate_for(kind: PriorKind, inputs: &[InputName]) -> Result<PriorAt, InputName> {
        let at = Prior::locate(inputs)?;
        if kind.reads_mu() && at[4] == usize::MAX {
            return Err(MU_INPUT);
        }
        Ok(at)
    }

    /// Range checks; the first problem.
    pub fn check(&self) -> Result<(), String> {
        crate::config_file::check_positive(
            "prior",
            &[
                ("mass_kg", self.mass_kg),
                ("yaw_inertia_kgm2", self.yaw_inertia_kgm2),
                ("lf_m", self.lf_m),
                ("lr_m", self.lr_m),
                ("c_rear_axle_n_per_rad", self.c_rear_axle_n_per_rad),
            ],
        )?;
        if !self.imu_x_m.is_finite() {
            return Err(format!(
                "prior.imu_x_m = {}: expected a number",
                self.imu_x_m
            ));
        }
        if !(self.beta_min_deg.is_finite()
            && self.beta_max_deg.is_finite()
            && self.beta_min_deg <= self.beta_max_deg)
        {
            return Err(format!(
                "prior: β range {}..{} is not finite with min <= max",
                self.beta_min_deg, self.beta_max_deg
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn is_the_rear_axle_relation_of_the_single_track_model() {
        let p = VehicleParams::default_sedan();
        let prior = Prior::for_vehicle(PriorKind::RearAxle, &p);
        // Steady turn at 20 m/s, 4 m/s²: γ = ay/vx, F_yr = m·lf·ay/L, α_r = −F_yr/C_r.
        let (vx, ay) = (20.0, 4.0);
        let gamma = ay / vx;
        let l = p.lf_m + p.lr_m;
        let cr = 2.0 * p.cornering_stiffness_rear_n_per_rad;
        let want = (p.lr_m * gamma / vx - p.mass_kg * p.lf_m * ay / (l * cr)).to_degrees();
        assert!((prior.beta_deg(vx, ay, gamma, 0.0) - want).abs() < 1e-12);
        // A yaw acceleration with no lateral acceleration at the CG: the front axle
        // pushes, the rear pulls, F_yr = −Iz·γ̇/L, and the rear slips outwards.
        let g_dot = 0.5;
        let ay_imu = p.imu_x_m * g_dot;
        let want = (p.yaw_inertia_kgm2 * g_dot / (l * cr)).to_degrees();
        assert!((prior.beta_deg(vx, ay_imu, 0.0, g_dot) - want).abs() < 1e-12);
        // Standstill does not divide by zero.
        assert!(prior.beta_deg(0.0, 0.0, 0.1, 0.0).is_finite());
    }

    #[test]
    fn the_brush_axle_is_linear_when_gentle_and_slips_more_near_the_limit() {
        let p = VehicleParams::default_sedan();
        let linear = Prior::for_vehicle(PriorKind::RearAxle, &p);
        let brush = Prior::for_vehicle(PriorKind::RearAxleBrush, &p);
        let (vx, gentle) = (20.0, 0.5);
        let b = |ay: f64, mu: f64| brush.beta_at_mu_deg(vx, ay, ay / vx, 0.0, mu);
        let l = |ay: f64| linear.beta_deg(vx, ay, ay / vx, 0.0);
        let slip = |beta: f64, ay: f64| beta - (p.lr_m * ay / vx / vx).to_degrees();
        // 0.5 m/s² on μ 1: within 2 % of the linear tyre's slip.
        assert!((slip(b(gentle, 1.0), gentle) / slip(l(gentle), gentle) - 1.0).abs() < 0.02);
        // 7 m/s² on μ 0.8 (the rear axle at ~89 % of its grip): 1.5-2.2× the slip.
        let r = slip(b(7.0, 0.8), 7.0) / slip(l(7.0), 7.0);
        assert!((1.5..=2.2).contains(&r), "{r}");
        // No μ̂: the linear tyre; a force beyond the grip: capped, finite.
        assert_eq!(b(7.0, f64::NAN), l(7.0));
        assert!(b(20.0, 0.3).is_finite());
        let names: Vec<InputName> = ["vx", "ay", "yaw_rate", "d_yaw_rate"]
            .iter()
            .map(|s| s.parse().unwrap())
            .collect();
        assert_eq!(
            Prior::locate_for(PriorKind::RearAxleBrush, &names),
            Err(MU_INPUT)
        );
    }

    #[test]
    fn locates_its_inputs_or_names_the_missing_one() {
        let names: Vec<InputName> = ["ay", "d_yaw_rate", "vx", "delta", "yaw_rate"]
            .iter()
            .map(|s| s.parse().unwrap())
            .collect();
        assert_eq!(Prior::locate(&names), Ok([2, 0, 4, 1, usize::MAX]));
        assert_eq!(
            Prior::locate(&names[..4]).unwrap_err().to_string(),
            "yaw_rate"
        );
    }
}
