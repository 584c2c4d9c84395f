//! The published σ per situation: BETA_SIGMA from what predicts the published
//! estimate's error, not from one global scale.
//!
//! The filter's σ (the fused covariance, the network spread scaled once at training) is
//! right on average and wrong both ways: ±2σ covered 100 % on the paper's rows and
//! 12 % on the 60 km/h μ 0.8 circle, where the network is off by 3° and its members
//! agree. So the published σ is a log-linear model of the situation,
//!
//!   ln σ = w₀ + Σ wⱼ·sⱼ,
//!
//! over [`Situation`] inputs (the filter's σ, the tyre utilisation, μ̂'s σ, speed, the
//! kinematic β rate, the network's correction and its disagreement with the filter),
//! fitted at training by maximum likelihood on the residuals of the published estimate
//! on drives no member trained on, then scaled so that ±2σ covers 95 % and ±3σ 99 % of
//! them ([`crate::train::sigma`]). Every weight but the filter σ's is ≥ 0: more of a
//! risk never buys a smaller σ, whatever the fitting drives happened to show.
//!
//! Novelty stays outside the fit: its growth multiplies the result as it multiplies the
//! filter's σ. The fitting drives are the training generator's, so they are hardly ever
//! novel, and a weight fitted there would say nothing about a car that is (the first
//! fit gave novelty a negative weight). The filter keeps weighting with its own σ: only
//! the published one changes.

use serde::{Deserialize, Serialize};

/// The published σ never goes below this, deg (the SIDESLIP frame's BETA_SIGMA LSB is
/// 0.01°).
pub const FLOOR_DEG: f64 = 0.02;
/// Nor above this, deg: beyond it the estimate says nothing anyway (and BETA_SIGMA's
/// range ends at 40.95°).
pub const CEILING_DEG: f64 = 40.0;

/// One input of the σ model, as stored in the model file.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SigmaInput {
    /// ln of the filter's σ (deg) as it would be published without this model.
    LnFilterSigma,
    /// The tyre utilisation of μ̂ (0–1.5).
    Utilisation,
    /// Its square.
    UtilisationSquared,
    /// ln of μ̂'s σ (≥ 0.01).
    LnMuSigma,
    /// 10 m/s over the speed (≥ 3 m/s).
    InverseSpeed,
    /// ln(0.1 + |a_y/v_x − γ̇|), the kinematic β rate in deg/s.
    LnKinematicRate,
    /// ln(0.05 + |network − prior|), the size of the network's correction, deg.
    LnCorrection,
    /// ln(0.05 + |fused − network|), deg.
    LnDisagreement,
}

/// Every input, in the order the fit uses them.
pub const INPUTS: [SigmaInput; 8] = [
    SigmaInput::LnFilterSigma,
    SigmaInput::Utilisation,
    SigmaInput::UtilisationSquared,
    SigmaInput::LnMuSigma,
    SigmaInput::InverseSpeed,
    SigmaInput::LnKinematicRate,
    SigmaInput::LnCorrection,
    SigmaInput::LnDisagreement,
];

/// What the σ model reads at one tick (NaN where unknown).
#[derive(Copy, Clone, Debug, Default, PartialEq)]
pub struct Situation {
    /// The σ the filter (or the network, when it is published alone) gives, deg,
    /// novelty's growth included.
    pub filter_sigma_deg: f64,
    /// What novelty multiplies σ by (1: not novel).
    pub novelty_growth: f64,
    /// The friction estimator's utilisation (NaN: no grip estimate).
    pub utilisation: f64,
    /// μ̂'s σ (NaN: no grip estimate).
    pub mu_sigma: f64,
    /// Longitudinal speed, m/s.
    pub vx: f64,
    /// a_y/v_x − γ̇, deg/s.
    pub kinematic_rate_dps: f64,
    /// The network's β minus the prior's, deg (NaN: no prior).
    pub correction_deg: f64,
    /// The fused β minus the network's, deg.
    pub disagreement_deg: f64,
}

impl Situation {
    /// Novelty's growth, ≥ 1.
    pub fn growth(&self) -> f64 {
        if self.novelty_growth >= 1.0 {
            self.novelty_growth
        } else {
            1.0
        }
    }

    /// The value of `input` here, bounded so that no input can run the σ away.
    pub fn value(&self, input: SigmaInput) -> f64 {
        let or = |x: f64, d: f64| if x.is_finite() { x } else { d };
        match input {
            SigmaInput::LnFilterSigma => (or(self.filter_sigma_deg, 1.0) / self.growth())
                .clamp(FLOOR_DEG, CEILING_DEG)
                .ln(),
            SigmaInput::Utilisation => or(self.utilisation, 0.0).clamp(0.0, 1.5),
            SigmaInput::UtilisationSquared => or(self.utilisation, 0.0).clamp(0.0, 1.5).powi(2),
            SigmaInput::LnMuSigma => or(self.mu_sigma, 1.0).clamp(0.01, 1.0).ln(),
            SigmaInput::InverseSpeed => 10.0 / or(self.vx, 3.0).max(3.0),
            SigmaInput::LnKinematicRate => {
                (0.1 + or(self.kinematic_rate_dps, 0.0).abs().min(100.0)).ln()
            }
            SigmaInput::LnCorrection => (0.05 + or(self.correction_deg, 0.0).abs().min(30.0)).ln(),
            SigmaInput::LnDisagreement => {
                (0.05 + or(self.disagreement_deg, 0.0).abs().min(30.0)).ln()
            }
        }
    }
}

/// The σ model of a model file (`published_sigma`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SigmaModel {
    /// The inputs, in weight order.
    pub inputs: Vec<SigmaInput>,
    /// w₀, then one weight per input.
    pub weights: Vec<f64>,
    /// How it was fitted.
    pub calibration: Calibration,
}

/// Where a σ model came from, and how it covered its data.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Calibration {
    /// The drives, e.g. `16 drives of 100 s, seeds 60001..`.
    pub drives: String,
    /// Instants fitted.
    pub samples: usize,
    /// Share of them within ±2σ, and within ±3σ, after the scale.
    pub within_2_sigma: f64,
    /// See `within_2_sigma`.
    pub within_3_sigma: f64,
    /// The same shares with the filter's σ, for comparison.
    pub filter_within_2_sigma: f64,
    /// See `filter_within_2_sigma`.
    pub filter_within_3_sigma: f64,
}

impl SigmaModel {
    /// The published σ in `s`, deg.
    pub fn sigma_deg(&self, s: &Situation) -> f64 {
        let eta = self
            .inputs
            .iter()
            .zip(&self.weights[1..])
            .fold(self.weights[0], |acc, (&i, w)| acc + w * s.value(i));
        (eta.exp() * s.growth()).clamp(FLOOR_DEG, CEILING_DEG)
    }

    /// Why the model cannot be used, if it cannot.
    pub fn check(&self) -> Result<(), String> {
        if self.weights.len() != self.inputs.len() + 1 {
            return Err(format!(
                "published_sigma: {} weights for {} inputs (expected one more than inputs)",
                self.weights.len(),
                self.inputs.len()
            ));
        }
        if let Some(w) = self.weights.iter().find(|w| !w.is_finite()) {
            return Err(format!("published_sigma: weight {w} is not a number"));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model(weights: Vec<f64>) -> SigmaModel {
        SigmaModel {
            inputs: vec![SigmaInput::LnFilterSigma, SigmaInput::Utilisation],
            weights,
            calibration: Calibration {
                drives: String::new(),
                samples: 0,
                within_2_sigma: 0.0,
                within_3_sigma: 0.0,
                filter_within_2_sigma: 0.0,
                filter_within_3_sigma: 0.0,
            },
        }
    }

    #[test]
    fn log_linear_in_the_inputs_and_bounded() {
        let s = Situation {
            filter_sigma_deg: 0.5,
            novelty_growth: 1.0,
            utilisation: 0.8,
            ..Situation::default()
        };
        // ln σ = 0.1 + 1·ln 0.5 + 2·0.8
        let m = model(vec![0.1, 1.0, 2.0]);
        let want = (0.1 + 0.5f64.ln() + 1.6).exp();
        assert!((m.sigma_deg(&s) - want).abs() < 1e-12);
        assert_eq!(model(vec![100.0, 0.0, 0.0]).sigma_deg(&s), CEILING_DEG);
        assert_eq!(model(vec![-100.0, 0.0, 0.0]).sigma_deg(&s), FLOOR_DEG);
        // Unknown inputs take their neutral value, not NaN.
        let unknown = Situation {
            filter_sigma_deg: f64::NAN,
            utilisation: f64::NAN,
            ..Situation::default()
        };
        assert!(m.sigma_deg(&unknown).is_finite());
        // Novelty's growth multiplies the filter's σ and the result alike: the model
        // reads the σ before it.
        let novel = Situation {
            filter_sigma_deg: 1.5,
            novelty_growth: 3.0,
            ..s
        };
        assert!((m.sigma_deg(&novel) - 3.0 * want).abs() < 1e-12);
    }

    #[test]
    fn check_names_the_problem() {
        assert!(
            model(vec![0.0, 1.0])
                .check()
                .unwrap_err()
                .contains("2 weights for 2 inputs")
        );
        assert!(
            model(vec![0.0, f64::NAN, 1.0])
                .check()
                .unwrap_err()
                .contains("not a number")
        );
        assert!(model(vec![0.0, 1.0, 1.0]).check().is_ok());
    }
}
