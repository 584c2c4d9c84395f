//! μ̂ as a network input (issue 24, item 3): the training rows get the μ̂ a reference
//! model's own pipeline estimates on the same drive, never the true μ; the pipeline
//! feeds its own μ̂ at every tick; a config that cannot do this says why.

use std::path::Path;

use sideslip::can::Database;
use sideslip::estimator::features::{Channel, InputName};
use sideslip::estimator::{FusionConfig, Model, Pipeline, Publish};
use sideslip::signals::SignalMap;
use sideslip::sim::{MemorySink, Scenario};
use sideslip::train::ensemble::{self, TrainConfig, simulate_dataset};
use sideslip::vehicle::VehicleParams;

use crate::util::root;

fn db() -> Database {
    Database::parse(sideslip::assets::SIDESLIP_DBC, "dbc/sideslip.dbc").unwrap()
}

fn map() -> SignalMap {
    SignalMap::sideslip_dbc(VehicleParams::default_sedan().steering_ratio)
}

/// The share of training rows whose μ̂ is more than 0.05 off the true μ, at least
/// (measured: 87.8 %).
const MIN_OFF_SHARE: f64 = 0.85;

const MU_HAT: InputName = InputName::value(Channel::MuHat);

/// A small training with μ̂ as the last input, filled by the shipped model.
fn config() -> TrainConfig {
    let mut c = TrainConfig::shipped();
    c.nets = 2;
    c.hidden = 6;
    c.lm.max_epochs = 5;
    c.data.drives = 2;
    c.data.drive_duration_s = 40.0;
    c.published_sigma = None;
    c.inputs.push(MU_HAT);
    c.data.mu_hat_reference = Some(root().join("models/default.json"));
    c
}

#[test]
fn training_rows_carry_the_reference_models_own_mu_hat_and_the_pipeline_its_own() {
    let cfg = config();
    cfg.check().unwrap();
    let d = simulate_dataset(&cfg, &map(), &db()).unwrap();
    let k = cfg.inputs.len() - 1;
    let column: Vec<f64> = (0..d.len()).map(|i| d.row(i)[k]).collect();
    // The friction grid spans 0.10-2.00; the true μ of these drives is 0.2-1.0 per
    // segment, so a column equal to it would be a leak of the truth.
    assert!(
        column.iter().all(|m| (0.1..=2.0).contains(m)),
        "μ̂ out of the grid"
    );
    let truth: Vec<f64> = d.origins.iter().map(|o| o.conditions.mu.unwrap()).collect();
    // Over whole drives, an estimate is far from the truth wherever the tyres are
    // not worked (μ is not observable there), so a column that is the truth, or the
    // truth on all but a few rows, fails this.
    let off = column
        .iter()
        .zip(&truth)
        .filter(|(a, b)| (*a - *b).abs() > 0.05)
        .count() as f64
        / column.len() as f64;
    assert!(
        off >= MIN_OFF_SHARE,
        "the column is the true μ on {:.1} % of the rows",
        100.0 * (1.0 - off)
    );
    let distinct = {
        let mut v = column.clone();
        v.sort_by(f64::total_cmp);
        v.dedup();
        v.len()
    };
    assert!(
        distinct > 100,
        "μ̂ moves over the drives ({distinct} values)"
    );
    // Trained on them, the model reads μ̂ from its own pipeline at every tick.
    let model = ensemble::train(&cfg, &d, "test", |_, _, _, _| {})
        .unwrap()
        .model;
    assert_eq!(model.inputs[k].spec.name, MU_HAT);
    let mut sc = Scenario::named("single-lane-change");
    sc.duration_s = Some(6.0);
    let mut sink = MemorySink::default();
    sc.build().unwrap().run(&mut sink).unwrap();
    let mut p = Pipeline::new(model, &map(), &db())
        .unwrap()
        .with_fusion(FusionConfig::default(), Publish::Fused);
    let mut n = 0;
    for (t, f) in &sink.frames {
        if let Some(e) = p.push(*t, f) {
            assert_eq!(p.features()[k], e.grip.expect("the model has grip").mu);
            n += 1;
        }
    }
    assert!(n > 500, "{n} estimates");
}

#[test]
fn a_config_that_cannot_fill_mu_hat_says_why() {
    let mut c = config();
    c.data.mu_hat_reference = None;
    assert!(
        c.check()
            .unwrap_err()
            .contains("mu_hat needs data.mu_hat_reference")
    );
    let mut c = TrainConfig::shipped();
    c.data.mu_hat_reference = Some("models/default.json".into());
    assert!(c.check().unwrap_err().contains("no input is mu_hat"));
    let mut bad = TrainConfig::shipped();
    bad.inputs.push("d_mu_hat".parse().unwrap());
    let specs = bad.specs();
    let err = sideslip::estimator::FeatureStage::new(&specs, &map(), &db()).unwrap_err();
    assert!(err.to_string().contains("has no derivative input"), "{err}");
    // A model without grip parameters cannot read μ̂.
    let mut m = Model::load(Path::new("models/default.json")).unwrap();
    m.grip = None;
    let last = m.inputs.len() - 1;
    m.inputs[last].spec = sideslip::estimator::features::InputSpec {
        name: MU_HAT,
        differentiator: None,
    };
    let err = m.check().unwrap_err();
    assert!(err.contains("no grip parameters"), "{err}");
}
