//! Baseline (c): an extended Kalman filter on the two-track model of the simulator
//! itself (crate::vehicle, Dugoff tyres) at a fixed nominal μ. States (vx, vy, γ); the
//! wheel speeds, steering, motor torques and measured accelerations (for the load
//! transfer) enter as known inputs; measurements vx (front wheels), ax, ay, γ.
//! Jacobians by central differences of the model.

use nalgebra::{Matrix3, Matrix4, Matrix4x3, Vector3, Vector4};

use super::{MIN_SPEED_MPS, Measurements, Observer, step};
use crate::vehicle::{Inputs, State, TireModel, Vehicle, VehicleParams, idx};

/// Friction the EKF assumes: a dry road.
pub const NOMINAL_MU: f64 = 1.0;

/// The two-track EKF.
#[derive(Clone, Debug)]
pub struct TwoTrackEkf {
    vehicle: Vehicle,
    mu: f64,
    x: Vector3<f64>,
    p: Matrix3<f64>,
    q: Matrix3<f64>,
    r: Matrix4<f64>,
    last_t: Option<f64>,
}

impl TwoTrackEkf {
    /// An EKF for car `p` at friction `mu`.
    pub fn new(p: &VehicleParams, mu: f64) -> TwoTrackEkf {
        TwoTrackEkf {
            vehicle: Vehicle::new(p.clone(), TireModel::Dugoff),
            mu,
            x: Vector3::zeros(),
            p: Matrix3::from_diagonal(&Vector3::new(1.0, 0.1, 0.01)),
            q: Matrix3::from_diagonal(&Vector3::new(0.1, 0.05, 0.01)),
            r: Matrix4::from_diagonal(&Vector4::new(
                0.05f64.powi(2),
                0.3f64.powi(2),
                0.3f64.powi(2),
                0.004f64.powi(2),
            )),
            last_t: None,
        }
    }

    /// (ẋ, [vx, ax, ay, γ]) of the model at states `s` with measured inputs `z`.
    fn model(&self, s: &Vector3<f64>, z: &Measurements) -> (Vector3<f64>, Vector4<f64>) {
        let mut x = State::zeros();
        x[idx::VX] = s[0];
        x[idx::VY] = s[1];
        x[idx::GAMMA] = s[2];
        let r = self.vehicle.params.wheel_radius_m;
        for i in 0..4 {
            x[idx::OMEGA + i] = z.wheel[i] / r;
        }
        x[idx::AX_LOAD] = z.ax;
        x[idx::AY_LOAD] = z.ay;
        let u = Inputs {
            delta: z.delta,
            drive_torque: [0.0, 0.0, z.torque[0], z.torque[1]],
            brake_torque: [0.0; 4],
            mu: self.mu,
            road: crate::vehicle::Road::FLAT,
        };
        let ev = self.vehicle.evaluate(&x, &u);
        (
            Vector3::new(ev.deriv[idx::VX], ev.deriv[idx::VY], ev.deriv[idx::GAMMA]),
            Vector4::new(s[0], ev.ax, ev.ay, s[2]),
        )
    }
}

impl Observer for TwoTrackEkf {
    fn name(&self) -> &'static str {
        "two-track EKF"
    }

    fn update(&mut self, z: &Measurements) -> f64 {
        let dt = step(&mut self.last_t, z.t);
        if z.vx <= MIN_SPEED_MPS || self.x[0] <= MIN_SPEED_MPS {
            self.x = Vector3::new(z.vx, 0.0, z.yaw_rate);
            return 0.0;
        }
        let Some(dt) = dt else {
            return self.x[1].atan2(self.x[0]).to_degrees();
        };
        let (f0, _) = self.model(&self.x, z);
        let mut fj = Matrix3::zeros();
        let mut hj = Matrix4x3::zeros();
        for k in 0..3 {
            let e = [1e-3, 1e-4, 1e-5][k];
            let (mut up, mut dn) = (self.x, self.x);
            up[k] += e;
            dn[k] -= e;
            let ((fu, hu), (fd, hd)) = (self.model(&up, z), self.model(&dn, z));
            fj.set_column(k, &((fu - fd) / (2.0 * e)));
            hj.set_column(k, &((hu - hd) / (2.0 * e)));
        }
        let f = Matrix3::identity() + fj * dt;
        self.x += f0 * dt;
        self.p = f * self.p * f.transpose() + self.q * dt;
        let (_, h) = self.model(&self.x, z);
        let y = Vector4::new(z.vx, z.ax, z.ay, z.yaw_rate) - h;
        let s = hj * self.p * hj.transpose() + self.r;
        if let Some(s_inv) = s.try_inverse() {
            let k = self.p * hj.transpose() * s_inv;
            self.x += k * y;
            self.p = (Matrix3::identity() - k * hj) * self.p;
        }
        self.x[1].atan2(self.x[0]).to_degrees()
    }
}
