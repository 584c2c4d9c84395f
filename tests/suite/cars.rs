//! The shipped car profiles (config/cars/: Hyundai/Kia E-GMP, VW MEB, Toyota TSS2) on
//! opendbc's DBC files: clean under `sideslipd --check-config` with the copies in
//! dbc/opendbc/ and with the files tests/setup.sh installs; the simulator speaking each
//! car's bus (frames that opendbc's own checksum functions accept); simulate → log →
//! `replay --config` per car; and docs/RESULTS.md's table of what each car's bus costs,
//! recomputed cell by cell. Bad car profiles: exit 78 naming the file and the key.
//! Needs what tests/setup.sh installs; without it these tests fail, they do not skip.

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::util::{installed, opendbc};

use sideslip::can::Database;
use sideslip::eval::DEFAULT_SEEDS;
use sideslip::recorded::{MIN_SPEED_MPS, Window};
use sideslip::tools::eval::{EvalOptions, evaluate};

const CARS: [(&str, &str); 3] = [
    ("hyundai-egmp", "hyundai_canfd_generated"),
    ("vw-meb", "vw_meb"),
    ("toyota-tss2", "toyota_nodsu_pt_generated"),
];

fn run(bin: &str, args: &[&str]) -> std::process::Output {
    Command::new(bin).args(args).output().expect("runs")
}

fn ok(out: &std::process::Output) -> String {
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "{text}");
    text
}

#[test]
fn the_dbc_copies_are_what_setup_installs() {
    require!(Opendbc);
    for (_, dbc) in CARS {
        let ours = std::fs::read(format!("dbc/opendbc/{dbc}.dbc")).unwrap();
        let theirs = std::fs::read(installed(dbc)).unwrap();
        assert!(
            ours == theirs,
            "dbc/opendbc/{dbc}.dbc differs from opendbc's"
        );
    }
    // sideslip-output.dbc holds sideslip.dbc's own output and reference messages.
    let full = Database::parse(sideslip::assets::SIDESLIP_DBC, "sideslip.dbc").unwrap();
    let out = Database::load("dbc/sideslip-output.dbc").unwrap();
    let shared = ["SIDESLIP", "GRIP", "REF_SENSOR"];
    assert_eq!(out.messages().len(), shared.len());
    for name in shared {
        assert_eq!(
            out.message_by_name(name),
            full.message_by_name(name),
            "{name}"
        );
    }
}

/// Every folder of config/cars/ is a car with a profile.toml; a profile that maps bus
/// signals passes `sideslipd --check-config`, one of measurement files alone (the race
/// car's measurement file) is refused for having no bus. A new car folder is checked without a list here.
#[test]
fn every_car_profile_in_config_cars_is_clean_under_check_config() {
    let mut seen = Vec::new();
    for entry in std::fs::read_dir("config/cars").unwrap() {
        let dir = entry.unwrap().path();
        assert!(
            dir.is_dir(),
            "{}: config/cars/ holds one folder per car",
            dir.display()
        );
        let profile = dir.join("profile.toml");
        assert!(profile.is_file(), "{}: no profile.toml", dir.display());
        let text = std::fs::read_to_string(&profile).unwrap();
        let out = run(
            env!("CARGO_BIN_EXE_sideslipd"),
            &["--check-config", profile.to_str().unwrap()],
        );
        let said = String::from_utf8_lossy(&out.stderr);
        if text.lines().any(|l| l.trim() == "dbc = []") {
            assert_eq!(out.status.code(), Some(78), "{said}");
            assert!(
                said.contains("dbc = []: the daemon needs the DBC file(s)"),
                "{said}"
            );
        } else {
            assert!(ok(&out).contains(": ok"), "{said}");
        }
        seen.push(dir.file_name().unwrap().to_string_lossy().into_owned());
    }
    seen.sort();
    let mut expected: Vec<String> = CARS.iter().map(|(c, _)| c.to_string()).collect();
    // The race car: by its measurement file, and through its own logger's bus (its
    // DBC is config/cars/race-car-bus/car.dbc, not opendbc's).
    expected.push("race-car".into());
    expected.push("race-car-bus".into());
    expected.sort();
    assert_eq!(
        seen, expected,
        "each bus car also needs its opendbc DBC in CARS"
    );
}

/// The bus cars' profiles on the DBC files tests/setup.sh installed from opendbc's wheel.
#[test]
fn every_bus_car_profile_is_clean_on_opendbcs_own_dbc_files() {
    require!(Opendbc);
    let dir = tempfile::tempdir().unwrap();
    for (car, dbc) in CARS {
        let path = format!("config/cars/{car}/profile.toml");
        // The same profile on the DBC file tests/setup.sh installed.
        let profile = std::fs::read_to_string(&path).unwrap();
        let root = std::env::current_dir().unwrap();
        let moved = profile
            .replace(
                &format!("\"../../../dbc/opendbc/{dbc}.dbc\""),
                &format!("{:?}", installed(dbc)),
            )
            .replace(
                "\"../../../dbc/sideslip-output.dbc\"",
                &format!("{:?}", root.join("dbc/sideslip-output.dbc")),
            )
            .replace(
                "\"../../../models/no-torque.json\"",
                &format!("{:?}", root.join("models/no-torque.json")),
            );
        assert_ne!(moved, profile);
        let p = dir.path().join(format!("{car}.toml"));
        std::fs::write(&p, moved).unwrap();
        ok(&run(
            env!("CARGO_BIN_EXE_sideslipd"),
            &["--check-config", p.to_str().unwrap()],
        ));
    }
}

/// `car`'s profile with `from` replaced by `to`, written to `dir`.
fn broken(dir: &Path, car: &str, from: &str, to: &str) -> PathBuf {
    let text = std::fs::read_to_string(format!("config/cars/{car}/profile.toml")).unwrap();
    assert!(text.contains(from), "{from}");
    let root = std::env::current_dir().unwrap();
    let text = text
        .replace(from, to)
        .replace("\"../../../", &format!("\"{}/", root.display()));
    let p = dir.join(format!("{car}.toml"));
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn a_bad_car_profile_is_exit_78_naming_the_file_and_key() {
    let dir = tempfile::tempdir().unwrap();
    for (car, from, to, want) in [
        (
            "vw-meb",
            "sign = \"ESC_50.Yaw_Rate_Sign\"",
            "sign = \"ESC_50.Lateral_Accel\"",
            "signals.yaw_rate.sign: a sign signal must be one bit; Lateral_Accel is 8 bits",
        ),
        (
            "vw-meb",
            "ESC_50.Yaw_Rate_Sign",
            "ESC_50.Yaw_Sign",
            "signals.yaw_rate.sign: message ESC_50 has no signal Yaw_Sign",
        ),
        (
            "vw-meb",
            "not_available = [\"Init\", \"Fehler\"]",
            "not_available = [\"Init\", \"Error\"]",
            "signals.steering_wheel.not_available: LWI_01.LWI_Lenkradwinkel has no value labelled \"Error\"",
        ),
        (
            "hyundai-egmp",
            "signal = \"IMU_01_10ms.IMU_YawSigSta\"",
            "signal = \"IMU_01_10ms.IMU_YawStatus\"",
            "signals.yaw_rate.quality: message IMU_01_10ms has no signal IMU_YawStatus",
        ),
        (
            "hyundai-egmp",
            "signal = \"IMU_01_10ms.IMU_YawSigSta\"",
            "signal = \"WHEEL_SPEEDS.COUNTER\"",
            "signals.yaw_rate.quality: WHEEL_SPEEDS.COUNTER is in message WHEEL_SPEEDS, not in IMU_01_10ms with the value",
        ),
        (
            "toyota-tss2",
            "plus = \"STEER_ANGLE_SENSOR.STEER_FRACTION\"",
            "plus = \"STEER_ANGLE_SENSOR.STEER_FRACT\"",
            "signals.steering_wheel.plus: message STEER_ANGLE_SENSOR has no signal STEER_FRACT",
        ),
        (
            "hyundai-egmp",
            "IMU_01_10ms = { profile = \"counter\", counter = \"IMU_AlvCnt1Val\" }",
            "IMU_01_10ms = { profile = \"hyundai-canfd-crc16\", counter = \"IMU_AlvCnt1Val\", crc = \"IMU_AlvCnt1Val\" }",
            "signals.e2e.IMU_01_10ms: message IMU_01_10ms: profile \"hyundai-canfd-crc16\": checksum signal IMU_AlvCnt1Val must be 16 bits in bytes 0-1",
        ),
        (
            "vw-meb",
            "LWI_01 = { profile = \"vw-mqb-meb\", counter = \"COUNTER\", crc = \"CHECKSUM\", data_ids = [0x86] }",
            "LWI_01 = { profile = \"vw-mqb-meb\", counter = \"COUNTER\", crc = \"CHECKSUM\" }",
            "signals.e2e.LWI_01: message LWI_01: profile \"vw-mqb-meb\" needs data_ids",
        ),
    ] {
        let p = broken(dir.path(), car, from, to);
        let out = run(
            env!("CARGO_BIN_EXE_sideslipd"),
            &["--check-config", p.to_str().unwrap()],
        );
        let text = String::from_utf8_lossy(&out.stderr).to_string();
        assert_eq!(out.status.code(), Some(78), "{to}: {text}");
        assert!(
            text.contains(&format!("{}: {want}", p.display())),
            "{to}: expected {want:?} in:\n{text}"
        );
    }
}

#[test]
fn the_simulated_cars_send_what_opendbcs_checksums_accept() {
    require!(OpendbcPython);
    let dir = tempfile::tempdir().unwrap();
    // docs/GUIDE.md's counts: every frame of the lane change that opendbc checksums.
    let q = crate::util::quoted(
        "docs/GUIDE.md",
        "accept every simulated VW and Hyundai frame they check ({} and {} on a single lane change",
    );
    for ((car, dbc), n) in CARS[..2].iter().zip([q[1] as usize, q[0] as usize]) {
        let log = dir.path().join(format!("{car}.log"));
        ok(&run(
            env!("CARGO_BIN_EXE_sideslip-sim"),
            &[
                "--config",
                &format!("config/cars/{car}/profile.toml"),
                "--maneuver",
                "single-lane-change",
                "--log",
                log.to_str().unwrap(),
            ],
        ));
        let out = crate::util::python3()
            .arg("tests/opendbc/e2e.py")
            .args(["verify", dbc, log.to_str().unwrap()])
            .env("PYTHONPATH", opendbc())
            .output()
            .unwrap();
        let text = ok(&out);
        println!("{car}: {text}");
        assert!(
            text.contains(&format!("{n} frames with an opendbc checksum: all agree")),
            "{text}"
        );
        // CAN FD frames are candump's `##` lines.
        let log_text = std::fs::read_to_string(&log).unwrap();
        assert!(log_text.lines().any(|l| l.contains("##")), "{car}");
    }
}

/// RMSE of the SIDESLIP frames of `est` against the truth CSV, over instants above
/// 5 m/s after the first 0.5 s.
fn replay_rmse(est: &Path, truth: &Path) -> (f64, usize) {
    let db = Database::load("dbc/sideslip-output.dbc").unwrap();
    let m = db.message_by_name("SIDESLIP").unwrap();
    let beta = m.signal("BETA").unwrap();
    let text = std::fs::read_to_string(truth).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| head.iter().position(|h| *h == n).unwrap();
    let (t, b, v) = (col("log_time_s"), col("beta_deg"), col("v_mps"));
    let rows: Vec<(f64, f64, f64)> = lines
        .map(|l| {
            let c: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            (c[t], c[b], c[v])
        })
        .collect();
    let t0 = rows[0].0;
    let (mut se, mut n) = (0.0, 0);
    for line in std::fs::read_to_string(est).unwrap().lines() {
        let Some(f) = sideslip::logs::candump::parse_line(line).unwrap() else {
            continue;
        };
        let ts = f.timestamp.as_secs_f64();
        let Some(r) = rows.iter().find(|r| (r.0 - ts).abs() < 5e-4) else {
            continue;
        };
        if ts - t0 < 0.5 || r.2 < MIN_SPEED_MPS {
            continue;
        }
        let e = beta.decode(f.frame.data()).unwrap() - r.1;
        se += e * e;
        n += 1;
    }
    ((se / n as f64).sqrt(), n)
}

#[test]
fn simulate_log_replay_on_each_cars_bus() {
    let dir = tempfile::tempdir().unwrap();
    let sim = |args: &[&str], name: &str| -> (PathBuf, PathBuf) {
        let log = dir.path().join(format!("{name}.log"));
        let truth = dir.path().join(format!("{name}.csv"));
        let mut a = vec![
            "--maneuver",
            "double-lane-change",
            "--log",
            log.to_str().unwrap(),
            "--truth",
            truth.to_str().unwrap(),
        ];
        a.extend_from_slice(args);
        ok(&run(env!("CARGO_BIN_EXE_sideslip-sim"), &a));
        (log, truth)
    };
    let replay = |log: &Path, args: &[&str]| -> PathBuf {
        let out = log.with_extension("est.log");
        let mut a = vec![
            "replay",
            "--log",
            log.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ];
        a.extend_from_slice(args);
        let text = ok(&run(env!("CARGO_BIN_EXE_sideslip"), &a));
        assert!(text.contains(" 0 CRC errors, 0 counter errors"), "{text}");
        out
    };
    let (log, truth) = sim(&[], "own");
    let own = replay_rmse(
        &replay(
            &log,
            &[
                "--config",
                "config/sideslipd.toml",
                "--model",
                "models/no-torque.json",
            ],
        ),
        &truth,
    );
    println!("own DBC: RMSE {:.3} deg over {} frames", own.0, own.1);
    for (car, _) in CARS {
        let profile = format!("config/cars/{car}/profile.toml");
        let (log, truth) = sim(&["--config", &profile], car);
        let got = replay_rmse(&replay(&log, &["--config", &profile]), &truth);
        println!("{car}: RMSE {:.3} deg over {} frames", got.0, got.1);
        assert_eq!(
            got.1, own.1,
            "{car}: as many scored estimates as on our DBC"
        );
        // The same drive, the same model: only the car's bus differs.
        assert!(
            (got.0 - own.0).abs() < 0.03,
            "{car}: {:.3} vs {:.3} on our DBC",
            got.0,
            own.0
        );
    }
}

/// docs/RESULTS.md, "Real cars' buses": the fused / NNLI RMSE medians over the 20 sensor
/// seeds of the paper's four maneuvers, per bus, each cell to its printed 0.001°.
#[test]
fn the_readme_table_of_the_cars_buses_is_what_eval_computes() {
    let results = std::fs::read_to_string("docs/RESULTS.md").unwrap();
    let mut checked = 0;
    for line in results.lines().filter(|l| l.starts_with("| bus: ")) {
        let cells: Vec<&str> = line.trim_matches('|').split('|').map(str::trim).collect();
        assert_eq!(cells.len(), 5, "{line}");
        let (config, model) = match cells[0] {
            "bus: dbc/sideslip.dbc" => (None, Some(PathBuf::from("models/no-torque.json"))),
            c => (Some(PathBuf::from(c.trim_start_matches("bus: "))), None),
        };
        let plots = tempfile::tempdir().unwrap();
        let report = evaluate(&EvalOptions {
            model,
            config,
            vehicle: None,
            drives: Vec::new(),
            window: Window::all(),
            min_speed_mps: MIN_SPEED_MPS,
            degrade: None,
            paper: true,
            generalization: false,
            friction: false,
            plots: plots.path().to_owned(),
            seeds: DEFAULT_SEEDS.collect(),
        })
        .unwrap();
        assert_eq!(report.results.len(), 4);
        for (k, r) in report.results.iter().enumerate() {
            let got = format!("{:.3} / {:.3}", r.rmse_deg[0].median, r.rmse_deg[1].median);
            assert_eq!(cells[1 + k], got, "{}: {}", cells[0], r.label);
        }
        checked += 1;
    }
    assert_eq!(checked, 4, "docs/RESULTS.md rows: our DBC and three cars");
}

/// Truth rows (log time, column) of a truth CSV.
fn truth_column(truth: &Path, name: &str) -> Vec<(f64, f64)> {
    let text = std::fs::read_to_string(truth).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let (t, c) = (
        head.iter().position(|h| *h == "log_time_s").unwrap(),
        head.iter().position(|h| *h == name).unwrap(),
    );
    lines
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            (v[t], v[c])
        })
        .collect()
}

/// opendbc's parser decodes `message` of `log`: (time, signal → value) per frame.
fn opendbc_values(dbc: &str, log: &Path, message: &str) -> Vec<(f64, Vec<(String, f64)>)> {
    let out = crate::util::python3()
        .args([
            "tests/opendbc/values.py",
            dbc,
            log.to_str().unwrap(),
            message,
        ])
        .env("PYTHONPATH", opendbc())
        .output()
        .unwrap();
    ok(&out)
        .lines()
        .map(|l| {
            let mut it = l.split(' ');
            let t = it.next().unwrap().parse().unwrap();
            let kv = it
                .map(|p| {
                    let (k, v) = p.split_once('=').unwrap();
                    (k.to_owned(), v.parse().unwrap())
                })
                .collect();
            (t, kv)
        })
        .collect()
}

/// The simulated car's signs, magnitudes and coarse/fine pairs, decoded by opendbc's
/// parser and combined as opendbc's car code combines them, follow the simulated
/// sensors: the simulator's encoding is checked by a decoder that is not ours.
#[test]
fn opendbc_reads_the_simulated_cars_signs_and_pairs_as_the_truth() {
    require!(OpendbcPython);
    let dir = tempfile::tempdir().unwrap();
    let sim = |car: &str| -> (PathBuf, PathBuf) {
        let log = dir.path().join(format!("{car}.log"));
        let truth = dir.path().join(format!("{car}.csv"));
        ok(&run(
            env!("CARGO_BIN_EXE_sideslip-sim"),
            &[
                "--config",
                &format!("config/cars/{car}/profile.toml"),
                "--maneuver",
                "sine-with-dwell",
                "--log",
                log.to_str().unwrap(),
                "--truth",
                truth.to_str().unwrap(),
            ],
        ));
        (log, truth)
    };
    // RMS difference and the truth's own RMS, at the frames' instants (nearest row).
    let compare = |truth: &[(f64, f64)], got: &[(f64, f64)]| -> (f64, f64) {
        let (mut d, mut s, mut n) = (0.0, 0.0, 0.0);
        for &(t, v) in got {
            let k = truth.partition_point(|r| r.0 < t).min(truth.len() - 1);
            d += (v - truth[k].1).powi(2);
            s += truth[k].1.powi(2);
            n += 1.0;
        }
        ((d / n).sqrt(), (s / n).sqrt())
    };
    let get = |kv: &[(String, f64)], k: &str| kv.iter().find(|(n, _)| n == k).unwrap().1;
    // VW: magnitude and sign bit, for the yaw rate and the steering angle.
    let (log, truth) = sim("vw-meb");
    let esc = opendbc_values("vw_meb", &log, "ESC_50");
    let yaw: Vec<(f64, f64)> = esc
        .iter()
        .map(|(t, kv)| {
            let s = if get(kv, "Yaw_Rate_Sign") == 1.0 {
                -1.0
            } else {
                1.0
            };
            (*t, s * get(kv, "Yaw_Rate"))
        })
        .collect();
    let (d, s) = compare(&truth_column(&truth, "yaw_rate_dps"), &yaw);
    println!("VW yaw rate: RMS difference {d:.3} deg/s, truth RMS {s:.3}");
    assert!(s > 5.0 && d < 0.1 * s, "VW yaw rate {d} vs {s}");
    let lwi = opendbc_values("vw_meb", &log, "LWI_01");
    let sw: Vec<(f64, f64)> = lwi
        .iter()
        .map(|(t, kv)| {
            let s = if get(kv, "LWI_VZ_Lenkradwinkel") == 1.0 {
                -1.0
            } else {
                1.0
            };
            (*t, s * get(kv, "LWI_Lenkradwinkel"))
        })
        .collect();
    let vw_sw = sw.clone();
    let (d, s) = compare(&truth_column(&truth, "steering_wheel_deg"), &sw);
    println!("VW steering: RMS difference {d:.3} deg, truth RMS {s:.3}");
    // A wrong sign would give about 2 s; the rest is the sensor's latency and noise.
    assert!(s > 20.0 && d < 0.1 * s, "VW steering {d} vs {s}");
    // Toyota: the steering angle as STEER_ANGLE + STEER_FRACTION (opendbc's carstate).
    let (log, truth) = sim("toyota-tss2");
    let sas = opendbc_values("toyota_nodsu_pt_generated", &log, "STEER_ANGLE_SENSOR");
    let sw: Vec<(f64, f64)> = sas
        .iter()
        .map(|(t, kv)| (*t, get(kv, "STEER_ANGLE") + get(kv, "STEER_FRACTION")))
        .collect();
    let coarse: Vec<(f64, f64)> = sas
        .iter()
        .map(|(t, kv)| (*t, get(kv, "STEER_ANGLE")))
        .collect();
    let truth_sw = truth_column(&truth, "steering_wheel_deg");
    let (d, s) = compare(&truth_sw, &sw);
    let (dc, _) = compare(&truth_sw, &coarse);
    println!("Toyota steering: RMS difference {d:.3} deg (coarse alone {dc:.3}), truth RMS {s:.3}");
    assert!(s > 20.0 && d < 0.1 * s, "Toyota steering {d} vs {s}");
    // Against the same drive's VW steering frames (the same sensor reading, in VW's
    // 0.0843 deg steps): coarse + fine is within the 0.1 deg fine step, the coarse part
    // alone is not.
    assert_eq!(sw.len(), vw_sw.len());
    let rms = |a: &[(f64, f64)]| -> f64 {
        let s: f64 = a.iter().zip(&vw_sw).map(|(x, y)| (x.1 - y.1).powi(2)).sum();
        (s / a.len() as f64).sqrt()
    };
    let (fine, coarse) = (rms(&sw), rms(&coarse));
    println!("Toyota vs VW steering frames: RMS {fine:.3} deg, coarse alone {coarse:.3}");
    assert!(
        fine < 0.06 && coarse > 4.0 * fine,
        "{fine} {coarse} (dc {dc})"
    );
}

/// A frame whose source says "failure" (Hyundai's IMU status) or "not available" (VW's
/// steering "Fehler") makes the estimate for that very frame STALE with STATUS bit 6,
/// VALID clear; the bit goes with the first good frame.
#[test]
fn a_failing_source_makes_the_estimate_stale_at_that_frame() {
    use sideslip::can::e2e::Protection;
    use sideslip::estimator::Model;
    use sideslip::estimator::pipeline::status;
    use sideslip::sim::{MemorySink, Scenario};
    for (car, message, signal, bad) in [
        ("hyundai-egmp", "IMU_01_10ms", "IMU_YawSigSta", 1u64),
        ("hyundai-egmp", "IMU_01_10ms", "IMU_LatAccelSigSta", 2),
        ("vw-meb", "LWI_01", "LWI_Lenkradwinkel", 8191),
        ("vw-meb", "LWI_01", "LWI_QBit_Lenkradwinkel", 1),
    ] {
        let path = PathBuf::from(format!("config/cars/{car}/profile.toml"));
        let c = sideslip::car::Car::load(&path).unwrap();
        let mut p = c
            .profile
            .pipeline(Model::load(&c.profile.model).unwrap(), &c.db)
            .unwrap();
        let mut sc = Scenario::named("step-steer");
        sc.car = Some(path.clone());
        let mut sink = MemorySink::default();
        sc.build().unwrap().run(&mut sink).unwrap();
        let m = c.db.message_by_name(message).unwrap();
        let sig = m.signal(signal).unwrap();
        let prot = Protection::from_spec(m, &c.map().e2e[message]).unwrap();
        let t0 = sink.frames[0].0.as_secs_f64();
        let (mut first_bad, mut seen_bad, mut after) = (None, false, None);
        for (ts, frame) in &sink.frames {
            let t = ts.as_secs_f64() - t0;
            let mut f = *frame;
            let broken = frame.id() == m.id && (3.0..3.1).contains(&t);
            if broken {
                let mut data = frame.data().to_vec();
                sig.layout.insert(&mut data, bad);
                if let Some(p) = &prot {
                    // Resealed: the source sends "failure" in a well-formed frame.
                    let ctr = p
                        .counter
                        .map_or(0, |ci| m.signals[ci].layout.extract(&data).unwrap());
                    p.seal(m, &mut data, ctr);
                }
                f = if data.len() > 8 {
                    sideslip::can::Frame::new_fd(frame.id(), 0, &data).unwrap()
                } else {
                    sideslip::can::Frame::new(frame.id(), &data).unwrap()
                };
                seen_bad = true;
            }
            let Some(e) = p.push(*ts, &f) else { continue };
            if seen_bad && first_bad.is_none() {
                first_bad = Some((t, e.status, e.valid));
            }
            if t > 3.2 && after.is_none() {
                after = Some(e.status);
            }
            if t > 2.5 && t < 3.0 {
                assert!(
                    e.valid,
                    "{car} {signal}: valid before, at {t:.3} s: {:#x}",
                    e.status
                );
            }
        }
        let (t, st, valid) = first_bad.unwrap();
        println!("{car} {signal}={bad}: first estimate after it at {t:.3} s, STATUS {st:#04x}");
        assert!(t < 3.011, "{car} {signal}: within one frame, at {t:.3} s");
        assert_eq!(
            st & (status::STALE | status::SOURCE_INVALID),
            status::STALE | status::SOURCE_INVALID,
            "{car} {signal}"
        );
        assert!(!valid, "{car} {signal}");
        let after = after.unwrap();
        assert_eq!(
            after & status::SOURCE_INVALID,
            0,
            "{car} {signal}: cleared after"
        );
        assert_eq!(
            p.stage().assembler().counts().crc_errors,
            0,
            "{car} {signal}"
        );
    }
}

/// Simulated training drives speak the car profile's bus. On our own profile
/// (config/sideslipd.toml) that encoder gives the built-in encoder's dataset exactly,
/// so the shipped model's training is unchanged by it.
#[test]
fn our_own_profile_through_the_car_encoder_gives_the_builtin_dataset() {
    use sideslip::estimator::features::InputSpec;
    use sideslip::sim::Scenario;
    use sideslip::train::dataset::from_scenario;
    let car = sideslip::car::Car::load(Path::new("config/sideslipd.toml")).unwrap();
    let cfg = sideslip::train::ensemble::TrainConfig::shipped();
    let specs: Vec<InputSpec> = cfg.specs();
    let mut sc = Scenario::named("training");
    sc.seed = 1000;
    sc.duration_s = Some(20.0);
    let builtin = from_scenario(&sc, &specs, car.map(), &car.db, 1).unwrap();
    sc.car = Some(PathBuf::from("config/sideslipd.toml"));
    let through_map = from_scenario(&sc, &specs, car.map(), &car.db, 1).unwrap();
    assert!(builtin.rows.len() > 10_000);
    assert_eq!(builtin.rows, through_map.rows);
    assert_eq!(builtin.targets, through_map.targets);
}

/// A car's own DBC (opendbc's, in the repository) defining the identifier the output is
/// moved to: `--check-config` passes with a warning naming the car's DBC, its message
/// and `output_id`; moved to a free identifier, no warning.
#[test]
fn an_output_id_the_cars_dbc_also_defines_is_a_warning_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let line = "output_message = \"SIDESLIP\"";
    // 0x180 is CAM_0x180 in hyundai_canfd_generated.dbc, a message the profile does not read.
    let shared = broken(
        dir.path(),
        "hyundai-egmp",
        line,
        &format!("{line}\noutput_id = 0x180"),
    );
    let o = run(
        env!("CARGO_BIN_EXE_sideslipd"),
        &["--check-config", shared.to_str().unwrap()],
    );
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("output_message SIDESLIP is sent as 0x180, which ")
            && err.contains("hyundai_canfd_generated.dbc defines as CAM_0x180")
            && err.contains("set output_id"),
        "{err}"
    );
    let free = broken(
        dir.path(),
        "hyundai-egmp",
        line,
        &format!("{line}\noutput_id = 0x7F0"),
    );
    let o = run(
        env!("CARGO_BIN_EXE_sideslipd"),
        &["--check-config", free.to_str().unwrap()],
    );
    assert!(o.status.success());
    assert!(!String::from_utf8_lossy(&o.stderr).contains("warning"));
}
