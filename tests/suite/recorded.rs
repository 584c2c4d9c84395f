//! Recorded drives and car profiles: a simulated drive logged with its reference sensor
//! is the same dataset as the drive itself; measurement CSVs with bad cells, windows
//! outside the drive and drives without a reference fail with the file, line and
//! column; and the race car's results (docs/RESULTS.md, "Results on a real car") are
//! what eval computes, and beat the figures the issue measured for a linear map.

use std::path::{Path, PathBuf};
use std::process::Command;

use nalgebra::{DMatrix, DVector};
use sideslip::car::Car;
use sideslip::recorded::{DriveFile, MIN_SPEED_MPS, Window};
use sideslip::sim::Scenario;
use sideslip::tools::eval::{EvalOptions, evaluate};
use sideslip::train::dataset;
use sideslip::train::ensemble::TrainConfig;

use crate::util::{root, sideslip};

/// The shipped car profile with its paths absolute, plus `extra` under [signals] and
/// `e2e` entries, written to `dir/car.toml`.
fn car_profile(dir: &Path, signals_extra: &str, e2e_extra: &str) -> PathBuf {
    let text = std::fs::read_to_string(root().join("config/sideslipd.toml"))
        .unwrap()
        .replace("\"../", &format!("\"{}/", root().display()))
        .replace("[signals]\n", &format!("[signals]\n{signals_extra}\n"))
        .replace("[signals.e2e]\n", &format!("[signals.e2e]\n{e2e_extra}\n"));
    let p = dir.join("car.toml");
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn a_simulated_drive_logged_with_its_reference_sensor_is_the_same_dataset_as_the_drive() {
    let d = tempfile::tempdir().unwrap();
    // A noise-free reference sensor: the log's β is the truth, quantised to 0.01 deg.
    let sensors = d.path().join("sensors.toml");
    std::fs::write(
        &sensors,
        sideslip::assets::SENSORS_TOML
            .replace("reference_noise_deg = 0.1", "reference_noise_deg = 0.0"),
    )
    .unwrap();
    let log = d.path().join("drive.log");
    let o = Command::new(env!("CARGO_BIN_EXE_sideslip-sim"))
        .args([
            "--maneuver",
            "training",
            "--seed",
            "1003",
            "--duration",
            "20",
        ])
        .args(["--reference-sensor", "--sensors"])
        .arg(&sensors)
        .arg("--log")
        .arg(&log)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let car = Car::load(&car_profile(
        d.path(),
        "beta_reference = { signal = \"REF_SENSOR.BETA\" }",
        "REF_SENSOR = { profile = \"crc8-sae-j1850\", counter = \"COUNTER\", crc = \"CRC\" }",
    ))
    .unwrap();
    let cfg = TrainConfig::shipped();
    let specs = cfg.specs();
    let recorded = dataset::from_recorded(
        &DriveFile::Log(log),
        &dataset::RecordedRows::new(Window::all(), 0.0),
        &specs,
        car.map(),
        &car.db,
    )
    .unwrap();
    // The same drive, simulated straight into the feature stage with the true β (no
    // reference sensor: its frames change no other reading).
    let mut sc = Scenario::named("training");
    sc.seed = 1003;
    sc.duration_s = Some(20.0);
    sc.sensors = Some(sensors);
    let direct = dataset::from_scenario(
        &sc,
        &specs,
        &sideslip::signals::SignalMap::sideslip_dbc(16.0),
        &sideslip::assets::sideslip_db(),
        1,
    )
    .unwrap();
    assert_eq!(recorded.len(), direct.len());
    assert!(recorded.len() > 1900, "{} rows", recorded.len());
    assert_eq!(recorded.rows, direct.rows, "the features are the same");
    let worst = recorded
        .targets
        .iter()
        .zip(&direct.targets)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(worst <= 0.005 + 1e-9, "targets differ by up to {worst} deg");
    assert!(
        worst > 0.0,
        "the reference passes through the DBC's 0.01 deg steps"
    );
}

/// A car profile for a small measurement CSV.
fn csv_car(dir: &Path) -> PathBuf {
    let p = dir.join("csv-car.toml");
    std::fs::write(
        &p,
        r#"interface = "can0"
dbc = []
[signals]
steering_ratio = 1.0
time_column = "time"
vx = { column = "speed_kmh", factor = 0.2777777777777778 }
ax = { column = "ax" }
ay = { column = "ay" }
yaw_rate = { column = "yaw" }
steering_wheel = { column = "delta" }
beta_reference = { column = "beta" }
"#,
    )
    .unwrap();
    p
}

fn csv_rows(n: usize, bad: Option<(usize, &str)>) -> String {
    let mut s = String::from("time,speed_kmh,ax,ay,yaw,delta,beta\n");
    for k in 0..n {
        let t = k as f64 * 0.01;
        let ay = (t * 2.0).sin();
        let cell = match bad {
            Some((row, v)) if row == k => v.to_string(),
            _ => format!("{ay:.4}"),
        };
        s += &format!(
            "{t:.2},72.0,0.1,{cell},{:.5},{:.5},{:.4}\n",
            ay / 20.0,
            ay / 200.0,
            ay
        );
    }
    s
}

fn eval_csv(
    car: &Path,
    csv: &Path,
    from: Option<f64>,
    to: Option<f64>,
) -> anyhow::Result<sideslip::tools::eval::EvalReport> {
    let plots = tempfile::tempdir().unwrap();
    evaluate(&EvalOptions {
        model: Some(root().join("models/race-car.json")),
        config: Some(car.to_owned()),
        vehicle: None,
        drives: vec![DriveFile::Csv(csv.to_owned())],
        window: Window::new(from, to).unwrap(),
        min_speed_mps: MIN_SPEED_MPS,
        degrade: None,
        paper: false,
        generalization: false,
        friction: false,
        plots: plots.path().to_owned(),
        seeds: Vec::new(),
    })
}

#[test]
fn measurement_csvs_read_gzip_or_plain_and_bad_input_names_file_line_and_column() {
    let d = tempfile::tempdir().unwrap();
    let car = csv_car(d.path());
    let plain = d.path().join("ok.csv");
    std::fs::write(&plain, csv_rows(300, None)).unwrap();
    let gz = d.path().join("ok.csv.gz");
    {
        use std::io::Write;
        let mut e = flate2::write::GzEncoder::new(
            std::fs::File::create(&gz).unwrap(),
            flate2::Compression::default(),
        );
        e.write_all(csv_rows(300, None).as_bytes()).unwrap();
        e.finish().unwrap();
    }
    let a = eval_csv(&car, &plain, None, None).unwrap();
    let b = eval_csv(&car, &gz, None, None).unwrap();
    let (a, b) = (&a.results[0].runs[0], &b.results[0].runs[0]);
    assert_eq!(a.samples, 300);
    assert_eq!(a.rmse_deg[0], b.rmse_deg[0]);
    assert_eq!(a.rmse_deg[1], b.rmse_deg[1]);
    // Without vehicle parameters the linear KF and EKF do not run.
    assert!(a.rmse_deg[3].is_nan() && a.rmse_deg[4].is_nan());
    let bad = d.path().join("bad.csv");
    std::fs::write(&bad, csv_rows(300, Some((41, "n/a")))).unwrap();
    let e = format!("{:#}", eval_csv(&car, &bad, None, None).unwrap_err());
    assert!(
        e.contains("bad.csv: line 43, column ay: expected a finite number, found \"n/a\""),
        "{e}"
    );
    let e = format!(
        "{:#}",
        eval_csv(&car, &plain, Some(10.0), None).unwrap_err()
    );
    assert!(
        e.contains(
            "the window 10..inf s is outside the drive (its reference instants span 0..2.99 s)"
        ),
        "{e}"
    );
    let nobeta = std::fs::read_to_string(&car)
        .unwrap()
        .replace("beta_reference = { column = \"beta\" }\n", "");
    std::fs::write(&car, nobeta).unwrap();
    let e = format!("{:#}", eval_csv(&car, &plain, None, None).unwrap_err());
    assert!(
        e.contains("ok.csv: the car profile has no signals.beta_reference"),
        "{e}"
    );
    let renamed = std::fs::read_to_string(&car)
        .unwrap()
        .replace("\"speed_kmh\"", "\"v_kmh\"")
        + "beta_reference = { column = \"beta\" }\n";
    std::fs::write(&car, renamed).unwrap();
    let e = format!("{:#}", eval_csv(&car, &plain, None, None).unwrap_err());
    assert!(
        e.contains("ok.csv: line 1: no column \"v_kmh\" (signals.vx)"),
        "{e}"
    );
    // A profile without bus signals is not a daemon config.
    let o = Command::new(env!("CARGO_BIN_EXE_sideslipd"))
        .arg("--check-config")
        .arg(root().join("config/cars/race-car/profile.toml"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(78));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("signals.vx: only a measurement-file column: the daemon needs signal"),
        "{err}"
    );
}

/// The race car's measurement file: (t, vx, ax, ay, yaw rate, delta, beta deg).
fn race_car_rows() -> Vec<[f64; 7]> {
    use std::io::Read;
    let mut text = String::new();
    flate2::read::GzDecoder::new(
        std::fs::File::open(root().join("data/race-car/drive.csv.gz")).unwrap(),
    )
    .read_to_string(&mut text)
    .unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| header.iter().position(|h| *h == n).unwrap();
    let cols = [
        "t_s",
        "vx_mps",
        "ax_mps2",
        "ay_mps2",
        "yaw_rate_radps",
        "delta_rad",
        "beta_rad",
    ]
    .map(col);
    lines
        .map(|l| {
            let f: Vec<f64> = l.split(',').map(|c| c.parse().unwrap()).collect();
            let mut r = cols.map(|c| f[c]);
            r[6] = r[6].to_degrees();
            r
        })
        .collect()
}

/// RMSE on t >= 330 s of a least-squares linear map [1, vx, ax, ay, γ, δ] → β fitted on
/// t < 330 s (instants above 5 m/s): the static baseline the issue measured (0.52 deg).
fn linear_map_rmse(rows: &[[f64; 7]]) -> f64 {
    let feats = |r: &[f64; 7]| [1.0, r[1], r[2], r[3], r[4], r[5]];
    let train: Vec<&[f64; 7]> = rows
        .iter()
        .filter(|r| r[0] < 330.0 && r[1] >= 5.0)
        .collect();
    let a = DMatrix::from_fn(train.len(), 6, |i, j| feats(train[i])[j]);
    let b = DVector::from_iterator(train.len(), train.iter().map(|r| r[6]));
    let x = a.svd(true, true).solve(&b, 1e-12).unwrap();
    let test: Vec<&[f64; 7]> = rows
        .iter()
        .filter(|r| r[0] >= 330.0 && r[1] >= 5.0)
        .collect();
    let s2: f64 = test
        .iter()
        .map(|r| {
            let f = feats(r);
            let y: f64 = (0..6).map(|j| f[j] * x[j]).sum();
            (y - r[6]).powi(2)
        })
        .sum();
    (s2 / test.len() as f64).sqrt()
}

/// The race-car row of docs/RESULTS.md: fused, NNLI, integrator, linear KF, EKF as (rmse, max),
/// in ±2σ %, VALID %, the linear map's RMSE.
fn results_race_car_row() -> ([(f64, f64); 5], f64, f64, f64) {
    let text = std::fs::read_to_string(root().join("docs/RESULTS.md")).unwrap();
    let line = text
        .lines()
        .find(|l| l.starts_with("| race car, test part"))
        .expect("docs/RESULTS.md has the race-car row");
    let cells: Vec<&str> = line.trim_matches('|').split('|').map(str::trim).collect();
    let pair = |c: &str| {
        let (a, b) = c.split_once(" / ").unwrap();
        (a.parse::<f64>().unwrap(), b.parse::<f64>().unwrap())
    };
    let est = [2, 3, 4, 5, 6].map(|k| pair(cells[k]));
    let pct = |c: &str| -> f64 { c.trim_end_matches(" %").parse().unwrap() };
    let linear: f64 = cells[9].parse().unwrap();
    (est, pct(cells[7]), pct(cells[8]), linear)
}

#[test]
fn race_car_test_part_meets_its_targets_and_is_what_the_readme_says() {
    let plots = tempfile::tempdir().unwrap();
    let report = evaluate(&EvalOptions {
        model: None, // the car profile's: models/race-car.json
        config: Some(root().join("config/cars/race-car/profile.toml")),
        vehicle: Some(root().join("config/cars/race-car/vehicle.toml")),
        drives: vec![DriveFile::Csv(root().join("data/race-car/drive.csv.gz"))],
        window: Window::new(Some(330.0), None).unwrap(),
        min_speed_mps: MIN_SPEED_MPS,
        degrade: None,
        paper: false,
        generalization: false,
        friction: false,
        plots: plots.path().to_owned(),
        seeds: Vec::new(),
    })
    .unwrap();
    let r = &report.results[0].runs[0];
    let linear = linear_map_rmse(&race_car_rows());
    eprintln!("{report}\nlinear map RMSE {linear:.3} deg");
    // The targets: the recorded-drives issue's for the network, the fused estimate's.
    assert!(r.rmse_deg[1] <= 0.39, "NNLI RMSE {}", r.rmse_deg[1]);
    assert!(
        r.rmse_deg[1] <= 0.75 * linear,
        "NNLI {} vs linear map {linear}",
        r.rmse_deg[1]
    );
    assert!(r.rmse_deg[0] <= 0.30, "fused RMSE {}", r.rmse_deg[0]);
    let met = |name: &str| {
        report
            .targets
            .iter()
            .find(|t| t.name.contains(name))
            .unwrap_or_else(|| panic!("no target {name}"))
            .met
    };
    assert!(met("fused RMSE <= 0.30"), "{report}");
    assert!(met("below every baseline"), "{report}");
    assert!(met("VALID on >= 95 %"), "{report}");
    // The figures of docs/RESULTS.md, each to its printed rounding.
    let (est, within, valid, quoted_linear) = results_race_car_row();
    for (k, (rmse, max)) in est.iter().enumerate() {
        assert!(
            (r.rmse_deg[k] - rmse).abs() <= 0.0005 + 1e-9,
            "estimator {k}: rmse {} vs docs/RESULTS.md {rmse}",
            r.rmse_deg[k]
        );
        assert!(
            (r.max_error_deg[k] - max).abs() <= 0.005 + 1e-9,
            "estimator {k}: max {} vs docs/RESULTS.md {max}",
            r.max_error_deg[k]
        );
    }
    assert_eq!(
        r.samples as f64,
        crate::util::quoted("docs/RESULTS.md", "Test part, {} instants above 5 m/s")[0],
        "docs/RESULTS.md's count of test instants"
    );
    assert!(
        (100.0 * r.within_2_sigma - within).abs() <= 0.05 + 1e-9,
        "docs/RESULTS.md's {within} % within 2 sigma: {}",
        100.0 * r.within_2_sigma
    );
    assert!(
        (100.0 * r.valid_fraction - valid).abs() <= 0.005 + 1e-9,
        "VALID {} %",
        100.0 * r.valid_fraction
    );
    assert!(
        (linear - quoted_linear).abs() <= 0.005 + 1e-9,
        "linear map {linear} vs docs/RESULTS.md {quoted_linear}"
    );
    // The README's headline table quotes the same row.
    let readme = |pattern: &str| crate::util::quoted("README.md", pattern);
    let rows = [
        ("| fused estimate (published) | {} / {} |", est[0]),
        ("| NNLI alone | {} / {} |", est[1]),
        ("| best classic observer (linear KF) | {} / {} |", est[3]),
    ];
    for (pattern, (rmse, max)) in rows {
        assert_eq!(readme(pattern), [rmse, max], "README.md: {pattern}");
    }
    assert_eq!(
        readme("| truth within ±2σ of the fused estimate | {} % |"),
        [within],
        "README.md: within 2 sigma"
    );
    assert_eq!(readme("| VALID | {} % |"), [valid], "README.md: VALID");
}

#[test]
fn race_car_training_reproduces_the_shipped_race_car_model() {
    let report = sideslip::tools::train::train(
        &root().join("config/cars/race-car/train.toml"),
        None,
        &Default::default(),
        |_| {},
    )
    .unwrap();
    let shipped = sideslip::estimator::Model::load(&root().join("models/race-car.json")).unwrap();
    assert_eq!(
        report.samples as f64,
        crate::util::quoted(
            "docs/RESULTS.md",
            "Training on the {} rows of the training part"
        )[0],
        "RESULTS.md's count of training rows"
    );
    assert_eq!(report.model.inputs, shipped.inputs);
    assert_eq!(
        report.model.nets, shipped.nets,
        "retrain and commit models/race-car.json"
    );
}

#[test]
fn identify_recovers_the_simulated_cars_cornering_stiffness_and_yaw_inertia() {
    let d = tempfile::tempdir().unwrap();
    let mut logs = Vec::new();
    for m in ["circle", "double-lane-change"] {
        let log = d.path().join(format!("{m}.log"));
        let o = Command::new(env!("CARGO_BIN_EXE_sideslip-sim"))
            .args([
                "--maneuver",
                m,
                "--speed",
                "80",
                "--mu",
                "1.0",
                "--reference-sensor",
                "--log",
            ])
            .arg(&log)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        logs.push(DriveFile::Log(log));
    }
    let car = Car::load(&car_profile(
        d.path(),
        "beta_reference = { signal = \"REF_SENSOR.BETA\" }",
        "REF_SENSOR = { profile = \"crc8-sae-j1850\", counter = \"COUNTER\", crc = \"CRC\" }",
    ))
    .unwrap();
    let sedan = sideslip::vehicle::VehicleParams::default_sedan();
    let opts = sideslip::tools::identify::IdentifyOptions {
        max_ay_mps2: 4.0,
        min_speed_mps: MIN_SPEED_MPS,
        window: Window::all(),
    };
    let r = sideslip::tools::identify::identify(&car, &logs, &sedan, &opts).unwrap();
    eprintln!("{r}");
    let (cf, cr) = sedan.axle_cornering_stiffness();
    let rel = |got: f64, want: f64| (got - want).abs() / want;
    assert!(
        rel(r.axle_cornering_stiffness_n_per_rad[0], cf) < 0.05,
        "{r}"
    );
    assert!(
        rel(r.axle_cornering_stiffness_n_per_rad[1], cr) < 0.12,
        "{r}"
    );
    assert!(
        rel(r.yaw_inertia_kgm2, sedan.yaw_inertia_kgm2) < 0.13,
        "{r}"
    );
    // The figures of docs/GUIDE.md ("Bring your own car"), to the N/rad and kg m² it prints.
    let quoted = crate::util::quoted("docs/GUIDE.md", "kg m² as {} / {} N/rad and {} kg m²");
    let got = [
        r.axle_cornering_stiffness_n_per_rad[0],
        r.axle_cornering_stiffness_n_per_rad[1],
        r.yaw_inertia_kgm2,
    ];
    for (g, q) in got.iter().zip(quoted.iter().copied()) {
        assert!((g - q).abs() <= 0.5, "{g} vs docs/GUIDE.md's {q}");
    }
    // The vehicle file it writes is one the simulator and the baselines load.
    let out = d.path().join("identified.toml");
    sideslip::tools::identify::write_vehicle(&r, Path::new("config/vehicle.toml"), &out).unwrap();
    let back = sideslip::vehicle::VehicleParams::load(&out).unwrap();
    assert_eq!(back, r.params);
    assert_eq!(back.mass_kg, sedan.mass_kg);
}

#[test]
fn simulated_drives_on_a_car_profile_that_cannot_read_them_are_an_error_not_an_empty_dataset() {
    let mut cfg = TrainConfig::load(&root().join("config/cars/race-car/train.toml")).unwrap();
    cfg.data.drives = 1;
    cfg.data.drive_duration_s = 5.0;
    let e = format!(
        "{:#}",
        sideslip::tools::train::training_data(&cfg).unwrap_err()
    );
    assert!(
        e.contains("training drive 0 (seed 1000)")
            && e.contains(
                "race-car/profile.toml: the car profile maps no bus signal, so there is nothing to send"
            ),
        "{e}"
    );
}

#[test]
fn a_logged_drive_trains_and_evaluates_from_the_command_line_with_paths_beside_the_config() {
    let d = tempfile::tempdir().unwrap();
    let sim = |args: &[&str], log: &str| {
        let o = Command::new(env!("CARGO_BIN_EXE_sideslip-sim"))
            .args(args)
            .args(["--reference-sensor", "--log"])
            .arg(d.path().join(log))
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    sim(
        &[
            "--maneuver",
            "training",
            "--seed",
            "1001",
            "--duration",
            "30",
        ],
        "train.log",
    );
    sim(
        &["--maneuver", "step-steer", "--speed", "90", "--mu", "0.4"],
        "test.log",
    );
    car_profile(
        d.path(),
        "beta_reference = { signal = \"REF_SENSOR.BETA\" }",
        "REF_SENSOR = { profile = \"crc8-sae-j1850\", counter = \"COUNTER\", crc = \"CRC\" }",
    );
    // A training config with relative paths: the car and the log beside it.
    let shipped = sideslip::assets::TRAIN_TOML;
    let body = &shipped[shipped.find("seed = 1").unwrap()..shipped.find("[data]").unwrap()];
    let cfg = d.path().join("train.toml");
    std::fs::write(
        &cfg,
        format!(
            "car = \"car.toml\"\n{body}[data]\ndrives = 0\n[[data.recorded]]\nlog = \"train.log\"\nfrom_s = 1.0\n"
        )
        .replace("max_epochs = 300", "max_epochs = 20")
        .replace("nets = 5 ", "nets = 2 "),
    )
    .unwrap();
    let tool = |args: &[&str]| {
        let o = Command::new(env!("CARGO_BIN_EXE_sideslip"))
            .args(args)
            .current_dir("/")
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr).into_owned();
        assert!(o.status.success(), "{args:?}: {err}");
        (String::from_utf8_lossy(&o.stdout).into_owned(), err)
    };
    let model = d.path().join("car.json");
    let (_, err) = tool(&[
        "train",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        model.to_str().unwrap(),
    ]);
    assert!(
        err.contains("rows of ") && err.contains("train.log (1..inf s)"),
        "{err}"
    );
    let car = d.path().join("car.toml");
    let test_log = d.path().join("test.log");
    let plots = d.path().join("plots");
    let (json, _) = tool(&[
        "eval",
        "--config",
        car.to_str().unwrap(),
        "--model",
        model.to_str().unwrap(),
        "--log",
        test_log.to_str().unwrap(),
        "--vehicle",
        root().join("config/vehicle.toml").to_str().unwrap(),
        "--json",
        "--plots",
        plots.to_str().unwrap(),
    ]);
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    let r = &v["results"][0];
    assert!(
        r["label"].as_str().unwrap().starts_with("test.log 0-"),
        "{r}"
    );
    let r = &r["runs"][0];
    assert!(r["samples"].as_u64().unwrap() > 700, "{r}");
    // Every estimator ran and scored against the logged reference.
    for k in 0..5 {
        let rmse = r["rmse_deg"][k].as_f64().unwrap();
        assert!(rmse.is_finite() && rmse > 0.0, "{r}");
    }
}

/// An MDF 4 file of decoded signals (written by asammdf: two channel groups, one
/// channel stored as integers with a linear conversion) evaluates exactly as the CSV
/// it was made from; a channel the profile names but the file lacks is named, and a
/// bus log is not a measurement.
#[test]
fn an_mf4_measurement_file_reads_as_its_csv() {
    require!(Asammdf);
    let d = tempfile::tempdir().unwrap();
    let car = csv_car(d.path());
    let csv = d.path().join("ok.csv");
    std::fs::write(&csv, csv_rows(300, None)).unwrap();
    let mf4 = d.path().join("ok.mf4");
    let o = crate::util::python3()
        .arg(root().join("tests/log_formats/asam.py"))
        .args(["signals".as_ref(), csv.as_os_str(), mf4.as_os_str()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let a = eval_csv(&car, &csv, None, None).unwrap();
    let b = eval_csv(&car, &mf4, None, None).unwrap();
    let (a, b) = (&a.results[0].runs[0], &b.results[0].runs[0]);
    assert_eq!(a.samples, 300);
    assert_eq!(b.samples, a.samples);
    assert_eq!(a.rmse_deg[0], b.rmse_deg[0]);
    assert_eq!(a.rmse_deg[1], b.rmse_deg[1]);
    let renamed = std::fs::read_to_string(&car)
        .unwrap()
        .replace("\"yaw\"", "\"yaw_rate\"");
    std::fs::write(&car, renamed).unwrap();
    let e = format!("{:#}", eval_csv(&car, &mf4, None, None).unwrap_err());
    assert!(
        e.contains("ok.mf4: no channel \"yaw_rate\" (signals.yaw_rate); the file has ax, ay, beta, delta, speed_kmh, time, yaw"),
        "{e}"
    );
}

/// `sideslip eval --degrade` (issue 23's degraded race car): the test part read through
/// a raw accelerometer and a speed signal of other dynamics scores worse than the clean
/// one, says so in its label, and a bad spec or a bus log is refused by name.
#[test]
fn the_race_car_degraded_scores_worse_and_bad_degrade_specs_are_refused() {
    let eval = |degrade: Option<&str>| {
        let plots = tempfile::tempdir().unwrap();
        evaluate(&EvalOptions {
            model: None,
            config: Some(root().join("config/cars/race-car/profile.toml")),
            vehicle: None,
            drives: vec![DriveFile::Csv(root().join("data/race-car/drive.csv.gz"))],
            window: Window::new(Some(330.0), None).unwrap(),
            min_speed_mps: MIN_SPEED_MPS,
            degrade: degrade.map(|s| s.parse().unwrap()),
            paper: false,
            generalization: false,
            friction: false,
            plots: plots.path().to_owned(),
            seeds: Vec::new(),
        })
        .unwrap()
    };
    let clean = eval(None);
    let noisy = eval(Some("ay-noise=4"));
    let r = &noisy.results[0];
    assert!(r.label.ends_with(", degraded"), "{}", r.label);
    assert!(!clean.results[0].label.contains("degraded"));
    // Both the network and the fused estimate see the noise.
    for k in [0, 1] {
        assert!(
            r.rmse_deg[k].median > clean.results[0].rmse_deg[k].median + 0.03,
            "estimator {k}: {} vs {}",
            r.rmse_deg[k].median,
            clean.results[0].rmse_deg[k].median
        );
    }
    sideslip(&[
        "eval",
        "--csv",
        "data/race-car/drive.csv.gz",
        "--degrade",
        "ay-nois=4",
    ])
    .code(2)
    .stderr_has("`ay-nois`: unknown key");
    let d = tempfile::tempdir().unwrap();
    let log = d.path().join("x.log");
    std::fs::write(&log, "(0.000000) vcan0 0A0#00\n").unwrap();
    sideslip(&[
        "eval",
        "--config",
        "config/cars/race-car/profile.toml",
        "--log",
        log.to_str().unwrap(),
        "--degrade",
        "ay-noise=1",
    ])
    .code(1)
    .stderr_has("--degrade works on measurement files (--csv), not on bus logs");
}

/// A recorded drive unlike the training drives: `sideslip eval` warns, naming the input
/// and the share of the drive it spends outside its training range (issue 23: the
/// hatchback's `d_vx` was out of range on 38 % of its test drive and nothing said so).
#[test]
fn eval_warns_when_a_drive_leaves_the_training_range() {
    let plots = tempfile::tempdir().unwrap();
    let eval = |degrade: &str| {
        let mut args = vec![
            "eval",
            "--config",
            "config/cars/race-car/profile.toml",
            "--csv",
            "data/race-car/drive.csv.gz",
            "--from",
            "330",
            "--plots",
            plots.path().to_str().unwrap(),
        ];
        if !degrade.is_empty() {
            args.extend(["--degrade", degrade]);
        }
        sideslip(&args).ok().stdout()
    };
    let warned = |out: &str, input: &str| {
        out.lines().any(|l| {
            l.starts_with("warning: drive.csv.gz")
                && l.contains(&format!(": {input} is outside its training range on "))
        })
    };
    // A speed read 60 % high is far above anything the car drove in training.
    let fast = eval("vx-scale=1.6");
    assert!(warned(&fast, "vx"), "{fast}");
    let clean = eval("");
    assert!(!warned(&clean, "vx"), "{clean}");
    // The joint domain says so too, and on more of the drive than the speed's range
    // alone: a speed in range with the yaw rate and ay of a slower car is no training
    // row either. The clean test part stays inside it.
    let share = |out: &str, what: &str| -> Option<f64> {
        let l = out
            .lines()
            .find(|l| l.starts_with("warning: drive.csv.gz") && l.contains(what))?;
        let at = l.rfind(" on ")? + 4;
        l[at..].split(" %").next()?.parse().ok()
    };
    let joint = "farther from every training row than the model's flag distance";
    let novel = share(&fast, joint).unwrap_or_else(|| panic!("{fast}"));
    let vx = share(&fast, ": vx is outside").unwrap();
    assert!(novel > vx, "novel on {novel} %, vx out of range on {vx} %");
    assert!(share(&clean, joint).is_none(), "{clean}");
}

/// The race car's training config with its paths absolute and `recorded` in place of
/// its one `[[data.recorded]]` drive, written to `dir/train.toml`.
fn race_car_training(dir: &Path, recorded: &str) -> PathBuf {
    let cars = root().join("config/cars/race-car");
    let text = std::fs::read_to_string(cars.join("train.toml")).unwrap();
    let head = &text[..text.find("[[data.recorded]]").unwrap()];
    let text =
        head.replace(
            "\"profile.toml\"",
            &format!("{:?}", cars.join("profile.toml")),
        )
        .replace(
            "\"vehicle.toml\"",
            &format!("{:?}", cars.join("vehicle.toml")),
        ) + &recorded.replace(
            "DRIVE",
            &root()
                .join("data/race-car/drive.csv.gz")
                .display()
                .to_string(),
        );
    let p = dir.join("train.toml");
    std::fs::write(&p, text).unwrap();
    p
}

/// The column `name` of a dataset CSV.
fn csv_column(path: &Path, name: &str) -> Vec<f64> {
    let mut r = csv::Reader::from_path(path).unwrap();
    let c = r.headers().unwrap().iter().position(|h| h == name).unwrap();
    r.records()
        .map(|x| x.unwrap()[c].parse().unwrap())
        .collect()
}

#[test]
fn two_recorded_drives_fold_by_drive_train_degraded_and_report_their_coverage() {
    let d = tempfile::tempdir().unwrap();
    let first = "[[data.recorded]]\ncsv = \"DRIVE\"\nfrom_s = 0.0\nto_s = 165.0\nmu = 1.0\n";
    let second = "[[data.recorded]]\ncsv = \"DRIVE\"\nfrom_s = 165.0\nto_s = 330.0\n";
    let clean = race_car_training(d.path(), &format!("{first}{second}"));
    let clean_csv = d.path().join("clean.csv");
    let a = sideslip(&[
        "dataset".as_ref(),
        "--config".as_ref(),
        clean.as_os_str(),
        "--out".as_ref(),
        clean_csv.as_os_str(),
    ])
    .ok();
    // No friction stated for the second drive: the report says how many rows that is.
    a.stderr_has("documented operating cells with rows:");
    let config = race_car_training(
        d.path(),
        &format!("{first}{second}degrade = \"ay-noise=4,seed=2\"\n"),
    );
    let (model, csv) = (d.path().join("m.json"), d.path().join("d.csv"));
    let ds = sideslip(&[
        "dataset".as_ref(),
        "--json".as_ref(),
        "--config".as_ref(),
        config.as_os_str(),
        "--out".as_ref(),
        csv.as_os_str(),
    ])
    .ok();
    let ds: serde_json::Value = serde_json::from_str(&ds.stdout()).unwrap();
    let rows = ds["rows"].as_u64().unwrap() as usize;
    let cov = &ds["coverage"];
    assert_eq!(cov["rows"].as_u64().unwrap() as usize, rows);
    let unknown = cov["rows_mu_unknown"].as_u64().unwrap() as usize;
    assert!(unknown > rows / 3 && unknown < 2 * rows / 3, "{cov}");
    assert!(
        cov["operating_cells_covered"].as_u64().unwrap() > 0,
        "{cov}"
    );
    assert_eq!(
        cov["empty_operating_cells"].as_array().unwrap().len()
            + cov["operating_cells_covered"].as_u64().unwrap() as usize,
        cov["operating_cells"].as_u64().unwrap() as usize
    );
    // The degradation reaches the second drive's ay, and only it: white noise of 4 m/s².
    let (ay, ay_clean) = (csv_column(&csv, "ay"), csv_column(&clean_csv, "ay"));
    assert_eq!(ay.len(), ay_clean.len());
    let split = rows - unknown;
    assert_eq!(ay[..split], ay_clean[..split]);
    let rms = (ay[split..]
        .iter()
        .zip(&ay_clean[split..])
        .map(|(a, b)| (a - b).powi(2))
        .sum::<f64>()
        / (rows - split) as f64)
        .sqrt();
    assert!((rms - 4.0).abs() < 0.2, "ay noise RMS {rms}");
    let tr = sideslip(&[
        "train".as_ref(),
        "--json".as_ref(),
        "--config".as_ref(),
        config.as_os_str(),
        "--out".as_ref(),
        model.as_os_str(),
        "--nets".as_ref(),
        "3".as_ref(),
        "--epochs".as_ref(),
        "3".as_ref(),
    ])
    .ok();
    let tr: serde_json::Value = serde_json::from_str(&tr.stdout()).unwrap();
    assert_eq!(
        tr["folds"],
        serde_json::json!({"by": "drives", "folds": 2, "drives": 2})
    );
    assert_eq!(tr["nets"].as_array().unwrap().len(), 3);
    assert_eq!(tr["coverage"], ds["coverage"]);
    assert!(
        tr["data"]
            .as_str()
            .unwrap()
            .contains("degraded ay-noise=4,seed=2"),
        "{}",
        tr["data"]
    );
    // The model's record: each member validated on one whole drive, about half the rows.
    let m = sideslip::estimator::Model::load(&model).unwrap();
    let share = m.training.validation_fraction;
    assert!((share - 0.5).abs() < 0.1, "{share}");
}

#[test]
fn a_recorded_drives_degradation_or_friction_that_cannot_be_is_an_error_naming_it() {
    let d = tempfile::tempdir().unwrap();
    for (entry, want) in [
        (
            "[[data.recorded]]\nlog = \"drive.log\"\ndegrade = \"ay-noise=4\"\n",
            "data.recorded[0]: degrade works on measurement files (csv = ...), not on bus logs",
        ),
        (
            "[[data.recorded]]\ncsv = \"DRIVE\"\ndegrade = \"ay-nois=4\"\n",
            "data.recorded[0]: degrade = \"ay-nois=4\": `ay-nois`: unknown key",
        ),
        (
            "[[data.recorded]]\ncsv = \"DRIVE\"\nmu = 3.0\n",
            "data.recorded[0]: mu = 3: expected a friction coefficient in (0, 1.5]",
        ),
    ] {
        let config = race_car_training(d.path(), entry);
        let out = d.path().join("x.csv");
        sideslip(&[
            "dataset".as_ref(),
            "--config".as_ref(),
            config.as_os_str(),
            "--out".as_ref(),
            out.as_os_str(),
        ])
        .code(1)
        .stderr_has(want);
        assert!(!out.exists());
    }
}

/// One car, one answer (issue 37): the race car's test part through its bus
/// (data/race-car/bus/: the candump log a logger on the car would record, decoded with
/// the logger's DBC through config/cars/race-car-bus/profile.toml, as sideslipd meets
/// it) scores what it scores through its measurement file, clean and degraded, within
/// 5 %. It was 20 % worse clean (0.289° against 0.240°) while the fused filter, started
/// cold on the log's first frame, integrated from a network β it did not trust yet.
#[test]
fn the_race_car_through_its_bus_scores_what_its_measurement_file_does() {
    crate::require!(Cantools, Numpy);
    let dir = tempfile::tempdir().unwrap();
    let drive = root().join("data/race-car/drive.csv.gz");
    let eval = |config: &str, file: DriveFile, from_s: Option<f64>, degrade: Option<&str>| {
        let report = evaluate(&EvalOptions {
            model: None, // both profiles': models/race-car.json
            config: Some(root().join(config)),
            vehicle: None,
            drives: vec![file],
            window: Window::new(from_s, None).unwrap(),
            min_speed_mps: MIN_SPEED_MPS,
            degrade: degrade.map(|s| s.parse().unwrap()),
            paper: false,
            generalization: false,
            friction: false,
            plots: dir.path().join("plots"),
            seeds: Vec::new(),
        })
        .unwrap();
        report.results[0].rmse_deg[0].median
    };
    let csv = "config/cars/race-car/profile.toml";
    let bus = "config/cars/race-car-bus/profile.toml";
    // to_candump.py's --degrade is eval's ay-noise=4 and other vx (another noise draw).
    let degraded = "ay-noise=4,vx-lowpass=2,vx-delay=0.1,vx-scale=1.01";
    for (extra, spec) in [(None, None), (Some("--degrade"), Some(degraded))] {
        let log = dir.path().join("test.log");
        let mut args = vec![drive.as_os_str(), log.as_os_str()];
        let truth = dir.path().join("truth.csv");
        args.extend([truth.as_os_str(), "--from".as_ref(), "330".as_ref()]);
        args.extend(extra.map(std::ffi::OsStr::new));
        crate::util::python("data/race-car/bus/to_candump.py", &args, &[]);
        let by_file = eval(csv, DriveFile::Csv(drive.clone()), Some(330.0), spec);
        let by_bus = eval(bus, DriveFile::Log(log), None, None);
        eprintln!("degrade {spec:?}: measurement file {by_file:.4}, bus {by_bus:.4}");
        assert!(
            (by_bus - by_file).abs() <= 0.05 * by_file,
            "degrade {spec:?}: the bus {by_bus:.4} deg against the measurement file {by_file:.4}"
        );
    }
}
