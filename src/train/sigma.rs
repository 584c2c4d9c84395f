//! Fitting the published σ per situation ([`crate::estimator::published_sigma`]) to the
//! residuals of the published estimate: maximum likelihood of a zero-mean normal error
//! whose log σ is linear in the situation, by Newton's method (the negative
//! log-likelihood is convex in the weights), then one scale so that ±2σ covers 95 % and
//! ±3σ 99 % of the residuals (the fit's normal tails are too thin for what the network
//! misses). Written here: a nine-weight Newton iteration is shorter than any crate's
//! setup for it.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::estimator::published_sigma::{Calibration, INPUTS, SigmaInput, SigmaModel, Situation};

/// A training config's `[published_sigma]`: the drives the σ model is fitted on. They
/// are the training generator's, on seeds no member trained on (and, by convention,
/// none of the eval's: the shipped 60001.. are unused elsewhere).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SigmaConfig {
    /// Drives (the training generator's).
    pub drives: usize,
    /// Length of each, s.
    pub drive_duration_s: f64,
    /// Drive k uses seed first_seed + k.
    pub first_seed: u64,
    /// Sensor draws per drive: sensor seeds first_seed … first_seed + sensor_draws − 1,
    /// the same draws on every drive.
    #[serde(default = "one")]
    pub sensor_draws: usize,
}

fn one() -> usize {
    1
}

impl SigmaConfig {
    /// Range checks, and no drive seed among the training drives' `training_seeds`.
    pub fn check(&self, training_seeds: std::ops::Range<u64>) -> Result<(), String> {
        if self.drives == 0 || self.sensor_draws == 0 {
            return Err("published_sigma: drives and sensor_draws must be >= 1".into());
        }
        if !(self.drive_duration_s > 0.0 && self.drive_duration_s.is_finite()) {
            return Err(format!(
                "published_sigma: drive_duration_s = {}: expected > 0",
                self.drive_duration_s
            ));
        }
        let mine = self.first_seed..self.first_seed + self.drives as u64;
        if mine.start < training_seeds.end && training_seeds.start < mine.end {
            return Err(format!(
                "published_sigma: drive seeds {}..{} overlap the training drives' {}..{}: \
                 the σ must be fitted on drives no member trained on",
                mine.start, mine.end, training_seeds.start, training_seeds.end
            ));
        }
        Ok(())
    }
}

/// Residuals of the published estimate with their situations.
#[derive(Clone, Debug, Default)]
pub struct Residuals {
    /// Where each was made.
    pub situations: Vec<Situation>,
    /// Published β − true β, deg.
    pub errors_deg: Vec<f64>,
}

/// Below this error the residual is quantisation, deg: it keeps a perfect instant from
/// pulling σ to zero.
const ERROR_FLOOR_DEG: f64 = 0.01;
/// The scale makes ±2σ cover at least this share of the fitted residuals...
pub const COVER_2_SIGMA: f64 = 0.95;
/// ...and ±3σ at least this one: VALID promises 99 % within 3σ on every drive, and a
/// drive's errors are correlated, so the pooled share is set above it.
pub const COVER_3_SIGMA: f64 = 0.995;
/// Newton iterations at most.
const MAX_ITER: usize = 100;

/// The σ model of `res` over the inputs of [`INPUTS`] that vary in the data, described
/// as `drives`. An input whose weight comes out negative (other than the filter σ's)
/// is dropped and the rest refitted, the most negative first, until none is.
pub fn fit(res: &Residuals, drives: &str) -> Result<SigmaModel, String> {
    let n = res.errors_deg.len();
    if n < 100 {
        return Err(format!(
            "published_sigma: {n} residuals are too few to fit the σ model"
        ));
    }
    // Inputs that do not vary (no grip estimate, no prior) stay out.
    let mut cols: Vec<Column> = INPUTS
        .iter()
        .filter_map(|&input| Column::of(res, input))
        .collect();
    let r2: Vec<f64> = res
        .errors_deg
        .iter()
        .map(|e| e * e + ERROR_FLOOR_DEG * ERROR_FLOOR_DEG)
        .collect();
    let w = loop {
        let w = newton(&cols, &r2)?;
        let worst = (0..cols.len())
            .filter(|&j| cols[j].input != SigmaInput::LnFilterSigma && w[j + 1] < 0.0)
            .min_by(|&a, &b| w[a + 1].total_cmp(&w[b + 1]));
        match worst {
            Some(j) => {
                cols.remove(j);
            }
            None => break w,
        }
    };
    // Back to the raw inputs: w₀ absorbs the centres.
    let mut weights = vec![w[0]];
    for (j, c) in cols.iter().enumerate() {
        weights.push(w[j + 1] / c.scale);
        weights[0] -= w[j + 1] * c.centre / c.scale;
    }
    let mut model = SigmaModel {
        inputs: cols.iter().map(|c| c.input).collect(),
        weights,
        calibration: Calibration {
            drives: drives.to_owned(),
            samples: n,
            within_2_sigma: 0.0,
            within_3_sigma: 0.0,
            filter_within_2_sigma: 0.0,
            filter_within_3_sigma: 0.0,
        },
    };
    let z: Vec<f64> = res
        .situations
        .iter()
        .zip(&res.errors_deg)
        .map(|(s, e)| e.abs() / model.sigma_deg(s))
        .collect();
    let c = (quantile(&z, COVER_2_SIGMA) / 2.0).max(quantile(&z, COVER_3_SIGMA) / 3.0);
    model.weights[0] += c.ln();
    let within = |sigma: &dyn Fn(&Situation) -> f64, k: f64| {
        res.situations
            .iter()
            .zip(&res.errors_deg)
            .filter(|(s, e)| e.abs() <= k * sigma(s))
            .count() as f64
            / n as f64
    };
    let filter = |s: &Situation| s.filter_sigma_deg;
    let fitted = |s: &Situation| model.sigma_deg(s);
    let cal = Calibration {
        within_2_sigma: within(&fitted, 2.0),
        within_3_sigma: within(&fitted, 3.0),
        filter_within_2_sigma: within(&filter, 2.0),
        filter_within_3_sigma: within(&filter, 3.0),
        ..model.calibration.clone()
    };
    model.calibration = cal;
    model.check()?;
    Ok(model)
}

/// One input's values over the residuals, standardised (the Newton steps are then
/// well scaled).
struct Column {
    input: SigmaInput,
    centre: f64,
    scale: f64,
    values: Vec<f64>,
}

impl Column {
    /// None when the input does not vary.
    fn of(res: &Residuals, input: SigmaInput) -> Option<Column> {
        let v: Vec<f64> = res.situations.iter().map(|s| s.value(input)).collect();
        let n = v.len() as f64;
        let centre = v.iter().sum::<f64>() / n;
        let scale = (v.iter().map(|x| (x - centre).powi(2)).sum::<f64>() / n).sqrt();
        (scale > 1e-9).then(|| Column {
            input,
            values: v.iter().map(|x| (x - centre) / scale).collect(),
            centre,
            scale,
        })
    }
}

/// The standardised weights (constant first) minimising −log L = Σ η + r²·e^(−2η)/2,
/// η = ln σ = w₀ + Σ wⱼ·xⱼ, by Newton's method with backtracking.
fn newton(cols: &[Column], r2: &[f64]) -> Result<DVector<f64>, String> {
    let n = r2.len();
    let p = cols.len() + 1;
    let x = DMatrix::from_fn(
        n,
        p,
        |i, j| if j == 0 { 1.0 } else { cols[j - 1].values[i] },
    );
    let nll = |w: &DVector<f64>| -> f64 {
        let eta = &x * w;
        eta.iter()
            .zip(r2)
            .map(|(e, r)| e + 0.5 * r * (-2.0 * e).exp())
            .sum()
    };
    let mut w = DVector::zeros(p);
    w[0] = 0.5 * (r2.iter().sum::<f64>() / n as f64).ln();
    let mut f = nll(&w);
    for _ in 0..MAX_ITER {
        let eta = &x * &w;
        let q: Vec<f64> = eta
            .iter()
            .zip(r2)
            .map(|(e, r)| r * (-2.0 * e).exp())
            .collect();
        let g = x.transpose() * DVector::from_iterator(n, q.iter().map(|q| 1.0 - q));
        let mut h = x.transpose() * DMatrix::from_fn(n, p, |i, j| 2.0 * q[i] * x[(i, j)]);
        for j in 0..p {
            h[(j, j)] += 1e-9 * n as f64;
        }
        let Some(step) = h.cholesky().map(|c| c.solve(&g)) else {
            return Err("published_sigma: the fit's Hessian is singular".into());
        };
        // A Newton step on a convex function, halved until it helps.
        let mut t = 1.0;
        let mut improved = false;
        while t > 1e-6 {
            let cand = &w - t * &step;
            let fc = nll(&cand);
            if fc <= f {
                improved = f - fc > 1e-12 * f.abs().max(1.0);
                w = cand;
                f = fc;
                break;
            }
            t *= 0.5;
        }
        if !improved {
            break;
        }
    }
    Ok(w)
}

fn quantile(v: &[f64], q: f64) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    s[((s.len() - 1) as f64 * q).round() as usize]
}

/// The inputs a fitted model reads, for reports.
pub fn describe(m: &SigmaModel) -> String {
    m.inputs
        .iter()
        .zip(&m.weights[1..])
        .map(|(i, w)| format!("{}={w:+.3}", name(*i)))
        .collect::<Vec<_>>()
        .join(" ")
}

fn name(i: SigmaInput) -> String {
    serde_json::to_value(i)
        .ok()
        .and_then(|v| v.as_str().map(str::to_owned))
        .unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_distr::{Distribution, Normal};

    /// Errors drawn with σ = 0.2·e^(2u) on a utilisation u: the fit finds the law, and
    /// the scale covers 95 % within ±2σ.
    #[test]
    fn recovers_a_known_heteroscedastic_law() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut res = Residuals::default();
        for _ in 0..20_000 {
            let u: f64 = rng.random_range(0.0..1.0);
            let sigma = 0.2 * (2.0 * u).exp();
            res.situations.push(Situation {
                filter_sigma_deg: 0.3,
                novelty_growth: 1.0,
                utilisation: u,
                ..Situation::default()
            });
            res.errors_deg
                .push(Normal::new(0.0, sigma).unwrap().sample(&mut rng));
        }
        let m = fit(&res, "test").unwrap();
        let at = |u: f64| {
            m.sigma_deg(&Situation {
                filter_sigma_deg: 0.3,
                novelty_growth: 1.0,
                utilisation: u,
                ..Situation::default()
            })
        };
        // σ(1)/σ(0) = e² ≈ 7.39 (the squared term may share the slope).
        let ratio = at(1.0) / at(0.0);
        assert!((ratio - 2f64.exp()).abs() < 0.8, "ratio {ratio}");
        assert!((at(0.0) - 0.2).abs() < 0.03, "σ(0) {}", at(0.0));
        let c = &m.calibration;
        assert!((c.within_2_sigma - 0.95).abs() < 0.01, "{c:?}");
        assert!(c.within_3_sigma >= 0.99, "{c:?}");
    }

    #[test]
    fn too_few_residuals_is_an_error() {
        let res = Residuals {
            situations: vec![Situation::default(); 10],
            errors_deg: vec![0.1; 10],
        };
        assert!(fit(&res, "x").unwrap_err().contains("too few"));
    }

    #[test]
    fn calibration_drives_may_not_be_training_drives() {
        let c = SigmaConfig {
            drives: 8,
            drive_duration_s: 100.0,
            first_seed: 1030,
            sensor_draws: 1,
        };
        assert!(c.check(1000..1036).unwrap_err().contains("overlap"));
        assert!(c.check(1000..1030).is_ok());
    }
}
