//! Baseline (a): integration of the kinematic relation β̇ = ay/v − γ. Exact with
//! perfect sensors, it integrates every sensor bias into a drift.

use super::{MIN_SPEED_MPS, Measurements, Observer, step};

/// β from integrating β̇ = ay/v − γ from 0.
#[derive(Clone, Debug, Default)]
pub struct KinematicIntegrator {
    beta: f64,
    last_t: Option<f64>,
}

impl KinematicIntegrator {
    /// Sets β (deg), e.g. to a reference at the start of a scored window.
    pub fn reset(&mut self, beta_deg: f64) {
        self.beta = beta_deg.to_radians();
    }
}

impl Observer for KinematicIntegrator {
    fn name(&self) -> &'static str {
        "integrator"
    }

    fn update(&mut self, m: &Measurements) -> f64 {
        if let Some(dt) = step(&mut self.last_t, m.t)
            && m.vx > MIN_SPEED_MPS
        {
            self.beta += (m.ay / m.vx - m.yaw_rate) * dt;
        }
        self.beta.to_degrees()
    }
}
