//! The time series of one run at its reference frames ([`Trace`]), and the estimators'
//! columns in it ([`ESTIMATORS`], in table order).

use serde::Serialize;

use crate::estimator::Estimate;

/// Seconds at the start of a run that are not scored.
pub const WARM_UP_S: f64 = 0.5;

/// Estimators in table order: the published (fused) estimate, the network alone, the
/// three baselines.
pub const ESTIMATORS: [&str; 5] = ["fused", "NNLI", "integrator", "linear KF", "two-track EKF"];
/// Index of the fused estimate and of the network alone in [`ESTIMATORS`].
pub const FUSED: usize = 0;
/// See [`FUSED`].
pub const NNLI: usize = 1;
/// Index of the first baseline.
pub const BASELINES: usize = 2;

/// Time series of one run, at the reference frames.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Trace {
    /// What the truth is, for the plot's legend.
    pub reference_label: String,
    /// Scored instants (after the warm-up; for recorded drives also: reference fresh,
    /// above the minimum speed).
    pub scored: Vec<bool>,
    /// Time since the first frame, s.
    pub t: Vec<f64>,
    /// True β, deg.
    pub truth: Vec<f64>,
    /// Estimates, deg, in [`ESTIMATORS`] order.
    pub estimates: [Vec<f64>; 5],
    /// The published σ (BETA_SIGMA), deg.
    pub sigma: Vec<f64>,
    /// What the published σ was computed from (for fitting it: `sideslip calibrate`).
    #[serde(skip)]
    pub situation: Vec<crate::estimator::published_sigma::Situation>,
    /// The ensemble's spread, deg.
    pub nnli_sigma: Vec<f64>,
    /// VALID bit.
    pub valid: Vec<bool>,
    /// The STATUS byte.
    pub status: Vec<u8>,
    /// The physical prior the network corrects, deg (NaN: none).
    pub prior: Vec<f64>,
    /// The adaptive physical model's β and σ, deg (NaN: none).
    pub physical: Vec<f64>,
    /// See `physical`.
    pub physical_sigma: Vec<f64>,
    /// Steering-wheel angle (truth), deg.
    pub steering_wheel_deg: Vec<f64>,
    /// The fused filter restarted from the network (a bound was reached).
    pub restarted: Vec<bool>,
    /// The novelty score of the operating point (NaN: the model has no joint domain).
    pub novelty: Vec<f64>,
    /// The road's friction, estimated and true (empty: the model has no grip estimate).
    pub friction: FrictionTrace,
}

/// The friction estimate's time series beside the truth's, at the same instants as the
/// [`Trace`] (empty when the model has no grip estimate).
#[derive(Clone, Debug, Default, Serialize)]
pub struct FrictionTrace {
    /// True μ (NaN: a recorded drive, whose μ is unknown).
    pub truth: Vec<f64>,
    /// The share of the true μ·g the car uses: √(a_x² + a_y²)/(μ·g) (NaN: unknown).
    pub true_utilisation: Vec<f64>,
    /// μ̂.
    pub mu: Vec<f64>,
    /// MU_SIGMA.
    pub sigma: Vec<f64>,
    /// The GRIP frame's VALID.
    pub valid: Vec<bool>,
    /// The published utilisation (of μ̂).
    pub utilisation: Vec<f64>,
}

impl FrictionTrace {
    /// Adds the instant of `e` with the true `mu` and accelerations (NaN: unknown).
    pub(super) fn push(&mut self, e: &Estimate, mu: f64, ax: f64, ay: f64) {
        let Some(g) = e.grip else {
            return;
        };
        self.truth.push(mu);
        self.true_utilisation
            .push(ax.hypot(ay) / (mu * crate::vehicle::G));
        self.mu.push(g.mu);
        self.sigma.push(g.mu_sigma);
        self.valid.push(g.valid);
        self.utilisation.push(g.utilisation);
    }
}

impl Trace {
    /// Writes the time series as CSV to `path`: time, truth, each estimator, σ, VALID,
    /// STATUS, the prior and the physical model (for plotting or checking elsewhere).
    pub fn write_csv(&self, path: &std::path::Path) -> anyhow::Result<()> {
        let mut w = csv::Writer::from_path(path)
            .map_err(|e| anyhow::anyhow!("{}: cannot write: {e}", path.display()))?;
        let mut head = vec!["t_s", "scored", "truth_deg"];
        head.extend(ESTIMATORS);
        head.extend([
            "sigma_deg",
            "valid",
            "status",
            "prior_deg",
            "physical_deg",
            "physical_sigma_deg",
        ]);
        w.write_record(&head)?;
        let at = |v: &Vec<f64>, k: usize| v.get(k).copied().unwrap_or(f64::NAN).to_string();
        for k in 0..self.t.len() {
            let mut row = vec![
                self.t[k].to_string(),
                u8::from(self.scored[k]).to_string(),
                at(&self.truth, k),
            ];
            row.extend(self.estimates.iter().map(|e| at(e, k)));
            row.extend([
                at(&self.sigma, k),
                u8::from(self.valid.get(k).copied().unwrap_or(false)).to_string(),
                self.status.get(k).copied().unwrap_or(0).to_string(),
                at(&self.prior, k),
                at(&self.physical, k),
                at(&self.physical_sigma, k),
            ]);
            w.write_record(&row)?;
        }
        w.flush()
            .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        Ok(())
    }

    pub(super) fn push(
        &mut self,
        scored: bool,
        t: f64,
        truth: f64,
        est: [f64; 5],
        e: &Estimate,
        sw_deg: f64,
    ) {
        self.scored.push(scored);
        self.t.push(t);
        self.truth.push(truth);
        for (v, x) in self.estimates.iter_mut().zip(est) {
            v.push(x);
        }
        self.sigma.push(e.sigma_deg);
        self.situation.push(e.situation);
        self.nnli_sigma.push(e.nnli_sigma_deg);
        self.valid.push(e.valid);
        self.status.push(e.status);
        self.prior.push(e.prior_beta_deg);
        self.physical.push(e.physical_beta_deg);
        self.physical_sigma.push(e.physical_sigma_deg);
        self.steering_wheel_deg.push(sw_deg);
        self.restarted.push(e.fusion_restarted);
        self.novelty.push(e.novelty);
    }
}
