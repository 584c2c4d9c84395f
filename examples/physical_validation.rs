//! The adaptive physical model on validation drives: random drives of the training
//! generator on seeds 60001-60004 (the σ model's calibration seeds: no member trained
//! on them, no eval or generalization row runs them), both tyre models, sensor seed 1.
//! Prints the RMSE of the physical model alone, of the fused estimate and of the
//! network, and the learned axles at the end. What the identifier's settings are
//! chosen on (issue 37: tune on training and validation drives only).
//!
//! `cargo run --release --example physical_validation`

use std::path::Path;

use sideslip::can::Database;
use sideslip::estimator::{FusionConfig, Model};
use sideslip::eval::{Case, Estimator, WARM_UP_S, run_case};
use sideslip::signals::SignalMap;
use sideslip::vehicle::{TireModel, VehicleParams};

fn rmse(truth: &[f64], est: &[f64], scored: &[bool]) -> f64 {
    let (mut s, mut n) = (0.0, 0.0);
    for ((t, e), ok) in truth.iter().zip(est).zip(scored) {
        if *ok && e.is_finite() {
            s += (t - e).powi(2);
            n += 1.0;
        }
    }
    (s / n).sqrt()
}

fn main() -> anyhow::Result<()> {
    let model = Model::load(Path::new("models/default.json"))?;
    let params = VehicleParams::default_sedan();
    let map = SignalMap::sideslip_dbc(params.steering_ratio);
    let db = Database::load(Path::new("dbc/sideslip.dbc"))?;
    let fusion = FusionConfig::default();
    let without = FusionConfig {
        physical_model: false,
        ..FusionConfig::default()
    };
    let est = Estimator {
        model: &model,
        map: &map,
        db: &db,
        fusion: &fusion,
        car: None,
    };
    let est_without = Estimator {
        fusion: &without,
        ..est
    };
    println!(
        "drive (120 s, scored after {WARM_UP_S} s)   physical   fused    NNLI  fused without physical (RMSE, deg)"
    );
    let mut sums = [0.0; 4];
    let mut n = 0.0;
    for seed in 60001..=60004 {
        for tire in [TireModel::Dugoff, TireModel::MagicFormula] {
            let case = Case::drive(seed, 120.0, tire);
            let (_, tr) = run_case(&case, est, &params, None, 1)?;
            let (_, off) = run_case(&case, est_without, &params, None, 1)?;
            let r = [
                rmse(&tr.truth, &tr.physical, &tr.scored),
                rmse(&tr.truth, &tr.estimates[0], &tr.scored),
                rmse(&tr.truth, &tr.estimates[1], &tr.scored),
                rmse(&off.truth, &off.estimates[0], &off.scored),
            ];
            for (s, x) in sums.iter_mut().zip(r) {
                *s += x;
            }
            n += 1.0;
            println!(
                "{:40} {:8.3} {:8.3} {:8.3} {:8.3}",
                case.label(),
                r[0],
                r[1],
                r[2],
                r[3]
            );
        }
    }
    println!(
        "{:40} {:8.3} {:8.3} {:8.3} {:8.3}",
        "mean",
        sums[0] / n,
        sums[1] / n,
        sums[2] / n,
        sums[3] / n
    );
    Ok(())
}
