//! BETA_SIGMA per situation: `sideslip calibrate` fits it without touching the members,
//! reproducibly, on drives no member trained on; the pipeline publishes it while the
//! filter keeps its own σ, and β does not move.

use std::path::Path;

use sideslip::can::Database;
use sideslip::estimator::{FusionConfig, Model, Pipeline, Publish};
use sideslip::signals::SignalMap;
use sideslip::sim::{MemorySink, Scenario};
use sideslip::vehicle::VehicleParams;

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
    // The scale is set so that ±2σ covers at least 95 % and ±3σ 99.5 % of what it
    // was fitted on.
    assert!(s.calibration.within_2_sigma >= 0.95, "{:?}", s.calibration);
    assert!(s.calibration.within_3_sigma >= 0.995, "{:?}", s.calibration);
    assert_eq!(
        std::fs::read(&outs[0]).unwrap(),
        std::fs::read(&outs[1]).unwrap(),
        "calibrating twice writes the same file"
    );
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
        assert_eq!(a.sigma_deg, sigma_model.sigma_deg(&a.situation));
        differ += usize::from(a.sigma_deg != b.sigma_deg);
        let (c, d) = (nnli.push(*t, f).unwrap(), nnli_bare.push(*t, f).unwrap());
        assert_eq!(c.sigma_deg, d.sigma_deg, "NNLI published alone");
    }
    assert!(n > 700, "{n} estimates");
    assert!(differ > n / 2, "the σ model changed σ on {differ} of {n}");
}
