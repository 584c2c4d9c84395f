//! BETA_SIGMA per situation: `sideslip calibrate` fits it without touching the members,
//! reproducibly, on drives no member trained on; the pipeline publishes it while the
//! filter keeps its own σ, and β does not move.

use std::path::Path;

use sideslip::can::Database;
use sideslip::estimator::{FusionConfig, Model, Pipeline, Publish};
use sideslip::signals::SignalMap;
use sideslip::sim::{MemorySink, Scenario};
use sideslip::vehicle::VehicleParams;

use sideslip::tools::calibrate;
use sideslip::train::config::TrainConfig;
use sideslip::train::sigma::SigmaConfig;

use crate::util::{root, sideslip};

/// config/train.toml with its car and vehicle as absolute paths and `[published_sigma]`
/// replaced by `section`, in `dir`.
fn train_config(dir: &Path, section: &str) -> std::path::PathBuf {
    let text = std::fs::read_to_string(root().join("config/train.toml")).unwrap();
    let cut = text
        .find("[published_sigma]")
        .expect("config/train.toml has a [published_sigma] section");
    let abs = |f: &str| root().join("config").join(f).display().to_string();
    let body = text[..cut]
        .replace(
            "car = \"sideslipd.toml\"",
            &format!("car = \"{}\"", abs("sideslipd.toml")),
        )
        .replace(
            "vehicle = \"vehicle.toml\"",
            &format!("vehicle = \"{}\"", abs("vehicle.toml")),
        );
    let path = dir.join("train.toml");
    std::fs::write(&path, format!("{body}{section}")).unwrap();
    path
}

/// What ±2σ and ±3σ cover on two drives the σ model was not fitted on, overall and
/// in the lower and upper half of the σ published (a σ that ignores the situation
/// over-covers one half and under-covers the other).
#[derive(Debug)]
struct Coverage {
    two: f64,
    three: f64,
    two_low_half: f64,
    two_high_half: f64,
}

/// Bounds on a [`Coverage`]: ±2σ overall within `two`, each half within `half`, ±3σ
/// at least `three`.
struct CoverageBounds {
    two: (f64, f64),
    half: (f64, f64),
    three: f64,
}

impl Coverage {
    fn check(&self, b: CoverageBounds) {
        let inside = |x: f64, (lo, hi): (f64, f64)| (lo..=hi).contains(&x);
        assert!(inside(self.two, b.two), "±2σ: {self:?}");
        assert!(inside(self.two_low_half, b.half), "±2σ, low σ: {self:?}");
        assert!(inside(self.two_high_half, b.half), "±2σ, high σ: {self:?}");
        assert!(self.three >= b.three, "±3σ: {self:?}");
    }
}

/// The coverage of `model`'s σ model on two 30 s drives of `config`'s generator that
/// neither it nor its members saw (seeds 62001-62002).
fn held_out_coverage(config: &Path, model: &Model) -> Coverage {
    let s = model.published_sigma.as_ref().expect("a sigma model");
    let held_out = SigmaConfig {
        drives: 2,
        drive_duration_s: 30.0,
        first_seed: 62001,
        sensor_draws: 1,
    };
    let cfg = TrainConfig::load(config).unwrap();
    let res = calibrate::residuals(&cfg, &held_out, model).unwrap();
    assert!(res.errors_deg.len() > 5_000, "{}", res.errors_deg.len());
    let mut rows: Vec<(f64, f64)> = res
        .errors_deg
        .iter()
        .zip(&res.situations)
        .map(|(e, sit)| (e.abs(), s.sigma_deg(sit)))
        .collect();
    rows.sort_by(|a, b| a.1.total_cmp(&b.1));
    let share = |rows: &[(f64, f64)], k: f64| {
        rows.iter().filter(|(e, sd)| *e <= k * sd).count() as f64 / rows.len() as f64
    };
    let (low, high) = rows.split_at(rows.len() / 2);
    Coverage {
        two: share(&rows, 2.0),
        three: share(&rows, 3.0),
        two_low_half: share(low, 2.0),
        two_high_half: share(high, 2.0),
    }
}

/// The small fit below (2 drives of 30 s) on the held-out drives. Measured: ±2σ 95.1 %
/// (88.5 % before the physical model joined the fused filter: its error is smaller
/// where the σ model's two drives had not taught it), 92.9 % / 97.3 % in the low /
/// high half, ±3σ 98.7 %.
const SMALL_FIT_HELD_OUT: CoverageBounds = CoverageBounds {
    two: (0.93, 0.97),
    half: (0.90, 0.99),
    three: 0.98,
};

/// The shipped σ model (16 drives of 100 s) on the held-out drives. Measured: ±2σ
/// 99.2 % (cautious: the 90–98 % target is missed on that side, as on the race car),
/// 99.9 % / 98.5 % in the low / high half, ±3σ 99.7 %.
const SHIPPED_HELD_OUT: CoverageBounds = CoverageBounds {
    two: (0.985, 0.997),
    half: (0.98, 1.0),
    three: 0.995,
};

const SMALL: &str = "[published_sigma]\ndrives = 2\ndrive_duration_s = 30.0\nfirst_seed = 60001\nsensor_draws = 1\n";

#[test]
fn calibrate_fits_the_sigma_model_and_leaves_the_members() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = train_config(dir.path(), SMALL);
    let shipped = Model::load(&root().join("models/default.json")).unwrap();
    let outs = ["a.json", "b.json"].map(|f| dir.path().join(f));
    for out in &outs {
        let mut args = vec!["calibrate".into(), "--config".into(), cfg.clone()];
        args.extend(["--model".into(), root().join("models/default.json")]);
        args.extend(["--out".into(), out.clone()]);
        sideslip(&args)
            .ok()
            .stderr_has("published sigma: fitted on");
    }
    let m = Model::load(&outs[0]).unwrap();
    assert_eq!(m.nets, shipped.nets, "the members are untouched");
    assert_eq!(m.fallback, shipped.fallback);
    let s = m.published_sigma.as_ref().expect("a sigma model");
    // 2 drives × 30 s at 100 Hz, the 0.5 s warm-up off.
    assert!(
        (5_000..=6_000).contains(&s.calibration.samples),
        "{}",
        s.calibration.samples
    );
    // What it was fitted on is covered by construction (the scale is set so); what
    // holds it is drives it never saw.
    let cov = held_out_coverage(&cfg, &m);
    eprintln!(
        "small fit, held out: {cov:?}; fitted on: {:?}",
        s.calibration
    );
    cov.check(SMALL_FIT_HELD_OUT);
    assert_eq!(
        std::fs::read(&outs[0]).unwrap(),
        std::fs::read(&outs[1]).unwrap(),
        "calibrating twice writes the same file"
    );
}

/// The shipped model's BETA_SIGMA on drives no part of it was fitted on.
#[test]
fn the_shipped_sigma_covers_drives_it_was_not_fitted_on() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = train_config(dir.path(), SMALL);
    let shipped = Model::load(&root().join("models/default.json")).unwrap();
    let cov = held_out_coverage(&cfg, &shipped);
    eprintln!("shipped, held out: {cov:?}");
    cov.check(SHIPPED_HELD_OUT);
}

#[test]
fn calibrate_refuses_a_config_it_cannot_use() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("m.json");
    let model = root().join("models/default.json");
    let run = |cfg: &Path| {
        sideslip(&[
            "calibrate".as_ref(),
            "--config".as_ref(),
            cfg.as_os_str(),
            "--model".as_ref(),
            model.as_os_str(),
            "--out".as_ref(),
            out.as_os_str(),
        ])
    };
    let none = train_config(dir.path(), "");
    run(&none)
        .code(1)
        .stderr_has("no [published_sigma] section");
    // The shipped training drives are seeds 1000..1036.
    let overlap = train_config(dir.path(), &SMALL.replace("60001", "1010"));
    run(&overlap)
        .code(1)
        .stderr_has("overlap the training drives' 1000..1036");
    assert!(!out.exists(), "nothing is written on an error");
}

/// The shipped model publishes its σ model's σ; its β, the filter's σ and every flag
/// are those of the same model without it, and the network published alone keeps its
/// own σ.
#[test]
fn the_published_sigma_changes_nothing_but_beta_sigma() {
    let model = Model::load(&root().join("models/default.json")).unwrap();
    let sigma_model = model
        .published_sigma
        .clone()
        .expect("the shipped model has a published sigma model");
    let mut bare = model.clone();
    bare.published_sigma = None;
    let db = Database::parse(sideslip::assets::SIDESLIP_DBC, "dbc/sideslip.dbc").unwrap();
    let map = SignalMap::sideslip_dbc(VehicleParams::default_sedan().steering_ratio);
    let mut sc = Scenario::named("double-lane-change");
    sc.duration_s = Some(8.0);
    let mut sink = MemorySink::default();
    sc.build().unwrap().run(&mut sink).unwrap();
    let pipe = |m: &Model, publish| {
        Pipeline::new(m.clone(), &map, &db)
            .unwrap()
            .with_fusion(FusionConfig::default(), publish)
    };
    let (mut with, mut without) = (pipe(&model, Publish::Fused), pipe(&bare, Publish::Fused));
    let (mut nnli, mut nnli_bare) = (pipe(&model, Publish::Nnli), pipe(&bare, Publish::Nnli));
    let (mut n, mut differ) = (0, 0);
    for (t, f) in &sink.frames {
        let (Some(a), Some(b)) = (with.push(*t, f), without.push(*t, f)) else {
            continue;
        };
        n += 1;
        assert_eq!(a.beta_deg, b.beta_deg);
        assert_eq!((a.status, a.valid), (b.status, b.valid));
        assert_eq!(a.fused_sigma_deg, b.fused_sigma_deg, "the filter's σ");
        assert_eq!(a.grip, b.grip, "the friction estimate reads the filter's σ");
        assert_eq!(b.sigma_deg, b.fused_sigma_deg);
        // The situation the σ model reads is the pipeline's own outputs: the filter's
        // published σ (the bare model's), the network's correction of the prior, and
        // its disagreement with the filter.
        let sit = &a.situation;
        assert_eq!(sit.filter_sigma_deg, b.sigma_deg, "the filter's σ");
        assert_eq!(sit.correction_deg, a.nnli_beta_deg - a.prior_beta_deg);
        assert_eq!(sit.disagreement_deg, a.fused_beta_deg - a.nnli_beta_deg);
        let bits = |g: Option<f64>| g.unwrap_or(f64::NAN).to_bits();
        assert_eq!(sit.mu_sigma.to_bits(), bits(a.grip.map(|g| g.mu_sigma)));
        assert_eq!(
            sit.utilisation.to_bits(),
            bits(a.grip.map(|g| g.utilisation))
        );
        // And BETA_SIGMA is the σ model of that situation.
        assert_eq!(a.sigma_deg, sigma_model.sigma_deg(sit));
        differ += usize::from(a.sigma_deg != b.sigma_deg);
        let (c, d) = (nnli.push(*t, f).unwrap(), nnli_bare.push(*t, f).unwrap());
        assert_eq!(c.sigma_deg, d.sigma_deg, "NNLI published alone");
    }
    assert!(n > 700, "{n} estimates");
    assert!(differ > n / 2, "the σ model changed σ on {differ} of {n}");
}
