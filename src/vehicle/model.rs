//! The nonlinear two-track yaw-plane model of the paper (eq. 1–7) with wheel dynamics.
//!
//! Body axes at the centre of gravity: x forward, y left, z up; yaw positive
//! counter-clockwise. Wheels are numbered as in the paper: 1 front left, 2 front right,
//! 3 rear left, 4 rear right (indices 0..4 here).
//!
//! Eq. 1 is integrated in its Cartesian body-frame form, v̇x = ax + γ·vy,
//! v̇y = ay − γ·vx, γ̇ = Mz/Jz, with v = |(vx, vy)| and β = atan2(vy, vx) derived
//! ([`speed`], [`sideslip`]). It is the same model as the paper's (v, β) form — eq. 1 is
//! this one projected on and across the velocity — but needs no trigonometry per
//! evaluation and has no 1/v singularity. Further states: the wheel speeds ω_i (eq. 2,
//! J·ω̇ = T − R·Fx − rolling resistance − brake), the lagged accelerations that drive
//! load transfer (eq. 6), and the pose X, Y, ψ used by path-following maneuvers.

use nalgebra::SVector;

use super::params::{G, VehicleParams};
use super::tire::{TireForce, TireModel, TireParams};

/// Number of state variables.
pub const N_STATES: usize = 12;
/// The state vector.
pub type State = SVector<f64, N_STATES>;

/// State indices.
pub mod idx {
    /// Longitudinal velocity at the CG, body frame, m/s.
    pub const VX: usize = 0;
    /// Lateral velocity at the CG, body frame, m/s.
    pub const VY: usize = 1;
    /// Yaw rate γ, rad/s.
    pub const GAMMA: usize = 2;
    /// First wheel speed ω_1, rad/s (then 4, 5, 6).
    pub const OMEGA: usize = 3;
    /// Lagged longitudinal acceleration for load transfer, m/s².
    pub const AX_LOAD: usize = 7;
    /// Lagged lateral acceleration for load transfer, m/s².
    pub const AY_LOAD: usize = 8;
    /// Position X (ground), m.
    pub const X: usize = 9;
    /// Position Y (ground), m.
    pub const Y: usize = 10;
    /// Heading ψ, rad.
    pub const PSI: usize = 11;
}

/// Speed v at the CG, m/s.
#[inline]
pub fn speed(x: &State) -> f64 {
    x[idx::VX].hypot(x[idx::VY])
}

/// Body sideslip angle β = atan2(vy, vx), rad.
#[inline]
pub fn sideslip(x: &State) -> f64 {
    x[idx::VY].atan2(x[idx::VX])
}

/// Below this speed the slip-ratio denominator is held, so the wheel modes stay stable
/// at the 1 kHz step; the model is meant for driving, not parking (18 km/h and up).
const SLIP_SPEED_FLOOR: f64 = 5.0;
/// Wheel speed (rad/s) over which rolling resistance and brake torque fade in, so they
/// stop a wheel instead of reversing it.
const OMEGA_SMOOTH: f64 = 0.5;

/// What acts on the car during one step.
#[derive(Copy, Clone, Debug, PartialEq, Default)]
pub struct Inputs {
    /// Road-wheel steering angle δ of both front wheels, rad (positive left).
    pub delta: f64,
    /// Drive torque per wheel, N·m (front wheels are undriven: keep 0).
    pub drive_torque: [f64; 4],
    /// Brake torque per wheel, N·m, ≥ 0, always opposing rotation.
    pub brake_torque: [f64; 4],
    /// Tyre–road friction coefficient.
    pub mu: f64,
    /// The road's slopes under the car (gravity in the road plane).
    pub road: Road,
}

/// The road's slopes, relative to the car's heading.
#[derive(Copy, Clone, Debug, PartialEq, Default)]
pub struct Road {
    /// Cross slope (bank), rad, positive when the road's left edge is higher: gravity
    /// pulls the car to the right.
    pub bank_rad: f64,
    /// Grade, rad, positive uphill: gravity pulls the car back.
    pub grade_rad: f64,
}

impl Road {
    /// Gravity's components along the road plane's x and y, m/s².
    #[inline]
    pub fn gravity(&self) -> (f64, f64) {
        if self.bank_rad == 0.0 && self.grade_rad == 0.0 {
            return (0.0, 0.0);
        }
        (-G * self.grade_rad.sin(), -G * self.bank_rad.sin())
    }

    /// A level road.
    pub const FLAT: Road = Road {
        bank_rad: 0.0,
        grade_rad: 0.0,
    };
}

/// Everything the model computes at one instant.
#[derive(Copy, Clone, Debug, PartialEq, Default)]
pub struct Evaluation {
    /// Time derivative of the state.
    pub deriv: State,
    /// Longitudinal specific force at the CG in the road plane (what an IMU mounted level
    /// at the CG would measure: tyre and air forces over mass, gravity not included), m/s².
    pub ax: f64,
    /// Lateral specific force at the CG, m/s² (see `ax`).
    pub ay: f64,
    /// Tyre forces in each wheel's frame.
    pub tire: [TireForce; 4],
    /// Normal loads, N.
    pub fz: [f64; 4],
    /// Slip ratios.
    pub kappa: [f64; 4],
    /// Tangent of the slip angles (the tyre models need only tan α; α = atan of it).
    pub tan_alpha: [f64; 4],
}

/// The simulated car: parameters plus the tyre model in use.
#[derive(Clone, Debug)]
pub struct Vehicle {
    /// Parameters.
    pub params: VehicleParams,
    /// Tyre model.
    pub tire_model: TireModel,
    tires: [TireParams; 4],
    /// Wheel positions (x, y) relative to the CG.
    pos: [(f64, f64); 4],
    inv_inertia: [f64; 4],
    inv_static_fz: [f64; 4],
    inv_mass: f64,
    inv_yaw_inertia: f64,
    inv_tau: f64,
}

impl Vehicle {
    /// A car with these parameters and tyre model.
    pub fn new(params: VehicleParams, tire_model: TireModel) -> Vehicle {
        let tp = |c: f64| TireParams {
            cornering_stiffness: c,
            longitudinal_stiffness: params.longitudinal_stiffness_n,
            mf_c: (params.mf_lateral_shape_c, params.mf_longitudinal_shape_c),
            mf_e: (
                params.mf_lateral_curvature_e,
                params.mf_longitudinal_curvature_e,
            ),
        };
        let front = tp(params.cornering_stiffness_front_n_per_rad);
        let rear = tp(params.cornering_stiffness_rear_n_per_rad);
        let (lf, lr, d2) = (params.lf_m, params.lr_m, params.track_m / 2.0);
        Vehicle {
            tires: [front, front, rear, rear],
            pos: [(lf, d2), (lf, -d2), (-lr, d2), (-lr, -d2)],
            inv_inertia: [
                1.0 / params.wheel_inertia_front_kgm2,
                1.0 / params.wheel_inertia_front_kgm2,
                1.0 / params.wheel_inertia_rear_kgm2,
                1.0 / params.wheel_inertia_rear_kgm2,
            ],
            inv_mass: 1.0 / params.mass_kg,
            inv_yaw_inertia: 1.0 / params.yaw_inertia_kgm2,
            inv_tau: 1.0 / params.load_transfer_time_constant_s,
            inv_static_fz: {
                let (f, r) = params.static_loads();
                [1.0 / f, 1.0 / f, 1.0 / r, 1.0 / r]
            },
            params,
            tire_model,
        }
    }

    /// A state driving straight at `v` m/s with free-rolling wheels and static loads.
    pub fn straight_state(&self, v: f64) -> State {
        let mut x = State::zeros();
        x[idx::VX] = v;
        for i in 0..4 {
            x[idx::OMEGA + i] = v / self.params.wheel_radius_m;
        }
        x
    }

    /// Normal loads from eq. 6 (static, longitudinal and lateral transfer with the
    /// roll-stiffness split), driven by the lagged accelerations; clamped at 0 (lift-off).
    pub fn normal_loads(&self, ax: f64, ay: f64) -> [f64; 4] {
        let p = &self.params;
        let l = p.wheelbase_m();
        let m = p.mass_kg;
        let h = p.cg_height_m;
        let kf = p.roll_stiffness_front_share;
        let kr = 1.0 - kf;
        let front = m * G * p.lr_m / (2.0 * l) - m * ax * h / (2.0 * l);
        let rear = m * G * p.lf_m / (2.0 * l) + m * ax * h / (2.0 * l);
        let lat = m * ay * h / p.track_m;
        // ay > 0 (turning left) loads the right wheels (2, 4).
        [
            (front - kf * lat).max(0.0),
            (front + kf * lat).max(0.0),
            (rear - kr * lat).max(0.0),
            (rear + kr * lat).max(0.0),
        ]
    }

    /// Evaluates the model at state `x` under inputs `u`, with every detail.
    pub fn evaluate(&self, x: &State, u: &Inputs) -> Evaluation {
        let mut ev = Evaluation::default();
        let (deriv, ax, ay) = self.dynamics(x, u, u.delta.sin_cos(), Some(&mut ev));
        ev.deriv = deriv;
        ev.ax = ax;
        ev.ay = ay;
        ev
    }

    /// What a body-fixed accelerometer at the IMU position (`imu_x_m`, `imu_y_m`) reads,
    /// (ax, ay) in m/s², given the evaluation `ev` of state `x` on `road`. The lever arm
    /// adds the yaw acceleration and centripetal terms (a = a_cg + γ̇ × r + γ × (γ × r));
    /// the body rolls (left side up when turning left) and pitches (nose up when
    /// accelerating) with the lagged accelerations that drive the load transfer, so the
    /// road-normal specific force, g on a level road, leaks into both axes.
    pub fn imu_specific_force(&self, x: &State, ev: &Evaluation, road: &Road) -> (f64, f64) {
        let p = &self.params;
        let gamma = x[idx::GAMMA];
        let gamma_dot = ev.deriv[idx::GAMMA];
        let (rx, ry) = (p.imu_x_m, p.imu_y_m);
        let ax = ev.ax - gamma_dot * ry - gamma * gamma * rx;
        let ay = ev.ay + gamma_dot * rx - gamma * gamma * ry;
        let roll = (p.roll_gradient_deg_per_g * x[idx::AY_LOAD] / G).to_radians();
        let pitch = (p.pitch_gradient_deg_per_g * x[idx::AX_LOAD] / G).to_radians();
        let normal = G * road.bank_rad.cos() * road.grade_rad.cos();
        let (sr, cr) = roll.sin_cos();
        let (sp, cp) = pitch.sin_cos();
        (ax * cp + normal * sp, ay * cr + normal * sr)
    }

    /// The state derivative and body accelerations (ax, ay). `steer_sc` is
    /// (sin δ, cos δ), computed once per step; `details`, when given, receives the tyre
    /// forces, loads and slips (it costs nothing when None: the function is inlined).
    #[inline(always)]
    fn dynamics(
        &self,
        x: &State,
        u: &Inputs,
        steer_sc: (f64, f64),
        details: Option<&mut Evaluation>,
    ) -> (State, f64, f64) {
        let p = &self.params;
        let vx = x[idx::VX];
        let vy = x[idx::VY];
        let gamma = x[idx::GAMMA];
        let r = p.wheel_radius_m;
        let fz = self.normal_loads(x[idx::AX_LOAD], x[idx::AY_LOAD]);
        let mut deriv = State::zeros();
        // The four wheels are computed stage by stage over arrays, so the compiler can
        // vectorise the divisions and square roots (SSE2 does two at once).
        let (ss, cs) = steer_sc;
        let sin_d = [ss, ss, 0.0, 0.0];
        let cos_d = [cs, cs, 1.0, 1.0];
        let mut tan_alpha = [0.0; 4];
        let mut kappa = [0.0; 4];
        let mut mu = [0.0; 4];
        let mut omega = [0.0; 4];
        for i in 0..4 {
            let (xi, yi) = self.pos[i];
            // Wheel-centre velocity in body axes, then in the wheel's axes (eq. 7 generalised).
            let vcx = vx - gamma * yi;
            let vcy = vy + gamma * xi;
            let uw = vcx * cos_d[i] + vcy * sin_d[i];
            let vw = -vcx * sin_d[i] + vcy * cos_d[i];
            // α = δ − atan(v_y/v_x) in wheel axes (eq. 7); only tan α is needed.
            tan_alpha[i] = -vw / uw.abs().max(1e-3);
            omega[i] = x[idx::OMEGA + i];
            let wheel_v = r * omega[i];
            let denom = wheel_v.abs().max(uw.abs()).max(SLIP_SPEED_FLOOR);
            kappa[i] = ((wheel_v - uw) / denom).clamp(-1.0, 1.0);
            let dfz = fz[i] * self.inv_static_fz[i] - 1.0;
            mu[i] = u.mu * (1.0 + p.friction_load_sensitivity * dfz).max(0.1);
        }
        let forces = self
            .tire_model
            .forces(&self.tires, &kappa, &tan_alpha, &fz, &mu);
        let (mut fx_sum, mut fy_sum, mut mz) = (0.0, 0.0, 0.0);
        for i in 0..4 {
            let f = forces[i];
            let (xi, yi) = self.pos[i];
            let fxb = f.fx * cos_d[i] - f.fy * sin_d[i];
            let fyb = f.fx * sin_d[i] + f.fy * cos_d[i];
            fx_sum += fxb;
            fy_sum += fyb;
            mz += xi * fyb - yi * fxb;
            // Eq. 2 with rolling resistance and brake as torques opposing rotation.
            let fade = (omega[i] / OMEGA_SMOOTH).clamp(-1.0, 1.0);
            let resist = r * p.rolling_resistance_coefficient * fz[i] * fade;
            let brake = u.brake_torque[i].max(0.0) * fade;
            deriv[idx::OMEGA + i] =
                (u.drive_torque[i] - r * f.fx - resist - brake) * self.inv_inertia[i];
        }
        if let Some(d) = details {
            d.tire = forces;
            d.kappa = kappa;
            d.tan_alpha = tan_alpha;
            d.fz = fz;
        }
        let drag =
            0.5 * p.air_density_kg_per_m3 * p.drag_coefficient * p.frontal_area_m2 * vx * vx.abs();
        fx_sum -= drag;
        // ax, ay: the specific force (what an accelerometer in the road plane reads, and
        // what drives load transfer); gravity along the road's slopes adds to the motion.
        let ax = fx_sum * self.inv_mass;
        let ay = fy_sum * self.inv_mass;
        let (gx, gy) = u.road.gravity();
        // Eq. 1 in body axes: ax + gx = v̇x − γ·vy, ay + gy = v̇y + γ·vx.
        deriv[idx::VX] = ax + gx + gamma * vy;
        deriv[idx::VY] = ay + gy - gamma * vx;
        deriv[idx::GAMMA] = mz * self.inv_yaw_inertia;
        deriv[idx::AX_LOAD] = (ax - x[idx::AX_LOAD]) * self.inv_tau;
        deriv[idx::AY_LOAD] = (ay - x[idx::AY_LOAD]) * self.inv_tau;
        // X and Y feed nothing back into the dynamics; they are advanced once per step
        // outside RK4 (see step_rk4), which saves a sin_cos per stage.
        deriv[idx::PSI] = gamma;
        (deriv, ax, ay)
    }

    /// One classic fourth-order Runge–Kutta step of length `h` with inputs held.
    pub fn step_rk4(&self, x: &mut State, u: &Inputs, h: f64) {
        let sc = u.delta.sin_cos();
        let k1 = self.dynamics(x, u, sc, None).0;
        let k2 = self.dynamics(&(*x + k1 * (h / 2.0)), u, sc, None).0;
        let k3 = self.dynamics(&(*x + k2 * (h / 2.0)), u, sc, None).0;
        let k4 = self.dynamics(&(*x + k3 * h), u, sc, None).0;
        let before = *x;
        *x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
        // Ground position by the midpoint rule on the body velocity and heading.
        let vx = 0.5 * (before[idx::VX] + x[idx::VX]);
        let vy = 0.5 * (before[idx::VY] + x[idx::VY]);
        let (sp, cp) = (0.5 * (before[idx::PSI] + x[idx::PSI])).sin_cos();
        x[idx::X] += h * (vx * cp - vy * sp);
        x[idx::Y] += h * (vx * sp + vy * cp);
    }
}
