//! Which sensor error the estimate is sensitive to: the paper's step steer (90 km/h,
//! μ 0.4, Dugoff) over sensor seeds 1–20, each seed's drawn errors against the RMSE of
//! the network alone and of the fused estimate, and the correlation of each error with
//! them (docs/RESULTS.md, "Accuracy with real sensors").
//!
//! `cargo run --release --example bias_sensitivity`

use std::path::Path;

use sideslip::estimator::{FusionConfig, Model};
use sideslip::eval::{self, Estimator};
use sideslip::sensors::{SensorConfig, SensorSuite};
use sideslip::signals::SignalMap;
use sideslip::vehicle::VehicleParams;

fn correlation(x: &[f64], y: &[f64]) -> f64 {
    let n = x.len() as f64;
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (a, b) in x.iter().zip(y) {
        sxy += (a - mx) * (b - my);
        sxx += (a - mx).powi(2);
        syy += (b - my).powi(2);
    }
    sxy / (sxx * syy).sqrt()
}

fn main() -> anyhow::Result<()> {
    let model = Model::load(Path::new("models/default.json"))?;
    let params = VehicleParams::default_sedan();
    let map = SignalMap::sideslip_dbc(params.steering_ratio);
    let db = sideslip::assets::sideslip_db();
    let fusion = FusionConfig::default();
    let est = Estimator {
        car: None,
        model: &model,
        map: &map,
        db: &db,
        fusion: &fusion,
    };
    let case = eval::paper_cases().remove(1);
    let names = [
        "yaw-rate bias deg/s",
        "ax bias m/s2",
        "ay bias m/s2",
        "yaw-rate scale",
        "ay scale",
        "front wheel radius",
    ];
    let (mut errors, mut nnli, mut fused) = (vec![Vec::new(); names.len()], vec![], vec![]);
    println!(
        "{}: seed, drawn errors ({}), RMSE NNLI, fused",
        case.label(),
        names.join(", ")
    );
    for seed in eval::DEFAULT_SEEDS {
        // The errors the run's sensors start with (the biases then wander).
        let s = SensorSuite::new(SensorConfig::default(), seed);
        let drawn = [
            s.bias.0,
            s.bias.1,
            s.bias.2,
            s.scale.0 - 1.0,
            s.scale.2 - 1.0,
            0.5 * (s.wheel_radius[0] + s.wheel_radius[1]) - 1.0,
        ];
        let (r, _) = eval::run_case(&case, est, &params, None, seed)?;
        println!(
            "{seed:>3} {} {:.3} {:.3}",
            drawn.map(|d| format!("{d:+.4}")).join(" "),
            r.rmse_deg[eval::NNLI],
            r.rmse_deg[eval::FUSED]
        );
        for (e, d) in errors.iter_mut().zip(drawn) {
            e.push(d);
        }
        nnli.push(r.rmse_deg[eval::NNLI]);
        fused.push(r.rmse_deg[eval::FUSED]);
    }
    println!("correlation with the RMSE (NNLI, fused):");
    for (name, e) in names.iter().zip(&errors) {
        println!(
            "  {name:<22} {:+.2} {:+.2}",
            correlation(e, &nnli),
            correlation(e, &fused)
        );
    }
    Ok(())
}
