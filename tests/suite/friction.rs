//! The friction estimate on simulated drives, through the same eval code the friction
//! suite runs: it follows the road turning wet and dry, and where the tyres have not
//! told μ it says so.

use std::path::Path;

use sideslip::can::Database;
use sideslip::estimator::{FusionConfig, Model};
use sideslip::eval::{self, Case};
use sideslip::signals::SignalMap;
use sideslip::vehicle::{TireModel, VehicleParams};

/// The shipped model's friction scores of `case` on `seeds`.
fn scores(case: &Case, seeds: &[u64]) -> Vec<eval::friction::FrictionScore> {
    let model = Model::load(Path::new("models/default.json")).unwrap();
    assert!(model.grip.is_some(), "the shipped model carries grip");
    let db = Database::parse(sideslip::assets::SIDESLIP_DBC, "dbc/sideslip.dbc").unwrap();
    let params = VehicleParams::default_sedan();
    let map = SignalMap::sideslip_dbc(params.steering_ratio);
    let est = eval::Estimator {
        car: None,
        model: &model,
        map: &map,
        db: &db,
        fusion: &FusionConfig::default(),
    };
    eval::run_case_seeds(case, est, &params, None, seeds)
        .unwrap()
        .into_iter()
        .map(|(r, _)| r.friction.expect("a model with grip is scored"))
        .collect()
}

/// The slalom whose road turns wet at 11 s and dry at 21 s: after each change μ̂ is
/// back within 0.1 less than a second after the tyres are worked again (the suite
/// measures 0.56 s at worst over 20 seeds), and where worked it is within 0.1 most of
/// the time.
#[test]
fn the_estimate_follows_the_road_turning_wet_and_dry() {
    let case = Case::maneuver("mu-steps", 60.0, 0.9, TireModel::MagicFormula);
    for (k, s) in scores(&case, &[301, 302, 303]).iter().enumerate() {
        eprintln!("seed {}: {s:?}", 301 + k);
        assert_eq!(
            s.reconverge_s.len(),
            2,
            "two road changes, both followed by a worked stretch"
        );
        for r in &s.reconverge_s {
            assert!(r.is_some_and(|r| r <= 1.0), "{:?}", s.reconverge_s);
        }
        assert!(
            s.worked_within >= 0.7,
            "within 0.1 on {:.3} of the worked instants",
            s.worked_within
        );
        assert!(
            s.valid_wrong <= 0.05,
            "VALID and wrong on {:.3}",
            s.valid_wrong
        );
    }
}

/// A lane change works the tyres for less than a second: GRIP VALID is never set, and
/// MU_SIGMA covers the dry road's μ.
#[test]
fn a_short_maneuver_does_not_claim_to_know_mu() {
    let case = Case::maneuver("double-lane-change", 80.0, 1.0, TireModel::MagicFormula);
    for s in scores(&case, &[301, 302]) {
        assert_eq!(s.observable_share, 0.0, "{s:?}");
        assert!(s.unobservable_in_2_sigma >= 0.99, "{s:?}");
    }
}
