//! Our DBC loader and decoder checked against Python cantools, on our own DBC and
//! simulator frames and on the 115 production DBCs of opendbc 0.3.1. Needs what
//! `tests/setup.sh` installs (run by `.ci/run`); without it these tests fail, they do
//! not skip.

use std::path::{Path, PathBuf};
use std::process::Command;

use sideslip::can::Timestamp;
use sideslip::estimator::grip::GripEstimate;
use sideslip::logs::candump::LogReader;

fn opendbc_dir() -> PathBuf {
    crate::util::opendbc().join("opendbc/dbc")
}

fn dbc_files(dir: &std::path::Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            dbc_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "dbc") {
            out.push(p);
        }
    }
}

fn python(args: &[&str]) -> String {
    let out = crate::util::python3()
        .args(args)
        .output()
        .expect("python3 runs");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "python3 {args:?} failed:\n{text}");
    text
}

#[test]
fn every_opendbc_file_loads() {
    require!(Cantools, Opendbc);
    let mut files = Vec::new();
    dbc_files(&opendbc_dir(), &mut files);
    assert_eq!(files.len(), 115, "opendbc 0.3.1 ships 115 DBC files");
    let (mut messages, mut signals, mut motorola, mut wide) = (0, 0, 0, 0);
    for f in &files {
        let db = sideslip::can::Database::load(f).unwrap_or_else(|e| panic!("{e}"));
        for m in db.messages() {
            messages += 1;
            wide += usize::from(m.id.is_extended());
            for s in &m.signals {
                signals += 1;
                motorola +=
                    usize::from(s.layout.order() == sideslip::can::bits::ByteOrder::BigEndian);
            }
        }
    }
    eprintln!(
        "{} files, {messages} messages, {signals} signals ({motorola} Motorola), {wide} 29-bit IDs",
        files.len()
    );
    assert!(motorola > 20_000, "{motorola} Motorola signals");
}

#[test]
fn opendbc_frames_decode_exactly_as_cantools_does() {
    require!(Cantools, Opendbc);
    let dir = opendbc_dir();
    let text = python(&[
        "tests/cantools/diff_decode.py",
        "--sideslip",
        env!("CARGO_BIN_EXE_sideslip"),
        "--dbc-dir",
        dir.to_str().unwrap(),
        "--frames",
        "20",
    ]);
    eprintln!("{text}");
    assert!(text.contains(" 0 mismatches"), "{text}");
}

#[test]
fn simulator_frames_decode_as_cantools_does() {
    require!(Cantools, Opendbc);
    let tmp = tempfile::tempdir().unwrap();
    for (maneuver, tire) in [("sine-with-dwell", "dugoff"), ("training", "magic-formula")] {
        let log = tmp.path().join(format!("{maneuver}.log"));
        let st = Command::new(env!("CARGO_BIN_EXE_sideslip-sim"))
            .args([
                "--maneuver",
                maneuver,
                "--tire",
                tire,
                "--duration",
                "6",
                "--log",
            ])
            .arg(&log)
            .status()
            .unwrap();
        assert!(st.success());
        let text = python(&[
            "tests/cantools/diff_decode.py",
            "--sideslip",
            env!("CARGO_BIN_EXE_sideslip"),
            "--dbc",
            "dbc/sideslip.dbc",
            "--log",
            log.to_str().unwrap(),
        ]);
        eprintln!("{text}");
        // 6 s at 500 frames/s from t = 0, less the 4 still in flight (latency) at the end.
        assert!(text.contains("2997 frames agree, 0 mismatches"), "{text}");
    }
}

#[test]
fn simulator_counters_and_crcs_check_out_in_python() {
    require!(Cantools, Opendbc);
    // An independent CRC-8/SAE-J1850 and counter check, in Python, of what the simulator sends.
    let tmp = tempfile::tempdir().unwrap();
    let log = tmp.path().join("s.log");
    assert!(
        Command::new(env!("CARGO_BIN_EXE_sideslip-sim"))
            .args(["--maneuver", "step-steer", "--duration", "3", "--log"])
            .arg(&log)
            .status()
            .unwrap()
            .success()
    );
    let text = python(&[
        "tests/cantools/check_e2e.py",
        "dbc/sideslip.dbc",
        log.to_str().unwrap(),
    ]);
    eprintln!("{text}");
    assert!(
        text.contains("1497 frames: all CRCs and counters correct"),
        "{text}"
    );
}

/// `text` with each `(from, to)` replaced; a `from` that is not there fails the test (the
/// shipped file changed under it).
fn edited(text: &str, edits: &[(&str, &str)]) -> String {
    let mut t = text.to_owned();
    for (from, to) in edits {
        assert!(t.contains(from), "no `{from}` in\n{t}");
        t = t.replace(from, to);
    }
    t
}

/// `sideslip train` of a small model (six drives of 60 s, two small members, a few
/// epochs: 2.5 s) with the shipped vehicle file, so it carries `grip`: `dir/grip.json`.
fn train_grip_model(dir: &Path) -> PathBuf {
    let shipped = |name: &str| format!("{:?}", crate::util::root().join(name));
    let train = edited(
        sideslip::assets::TRAIN_TOML,
        &[
            (
                "car = \"sideslipd.toml\"",
                &format!("car = {}", shipped("config/sideslipd.toml")),
            ),
            (
                "vehicle = \"vehicle.toml\"",
                &format!("vehicle = {}", shipped("config/vehicle.toml")),
            ),
            ("nets = 5 ", "nets = 2 "),
            ("hidden = 18 ", "hidden = 6 "),
            ("max_epochs = 300", "max_epochs = 20"),
            ("drives = 36 ", "drives = 6 "),
            ("drive_duration_s = 100.0", "drive_duration_s = 60.0"),
        ],
    );
    let config = dir.join("train.toml");
    std::fs::write(&config, train).unwrap();
    let model = dir.join("grip.json");
    crate::util::sideslip(&[
        "train".as_ref(),
        "--config".as_ref(),
        config.as_os_str(),
        "--out".as_ref(),
        model.as_os_str(),
    ])
    .ok();
    model
}

/// The bench profile (config/sideslipd.toml) with `model` and `grip_message = "GRIP"`:
/// `dir/car.toml`.
fn grip_profile(dir: &Path, model: &Path) -> PathBuf {
    let root = crate::util::root();
    let text = std::fs::read_to_string(root.join("config/sideslipd.toml")).unwrap();
    let text = edited(
        &text,
        &[
            ("\"../", &format!("\"{}/", root.display())),
            (
                &format!("model = {:?}", root.join("models/default.json")),
                &format!("model = {model:?}"),
            ),
        ],
    );
    let profile = dir.join("car.toml");
    std::fs::write(&profile, crate::util::with_grip_message(&text, "GRIP")).unwrap();
    profile
}

/// The pipeline's fresh grip estimates for the candump log `log` on `profile` with
/// `model`, at their instants: one GRIP frame each.
fn fresh_grip_estimates(
    profile: &Path,
    model: &Path,
    log: &Path,
) -> Vec<(Timestamp, GripEstimate)> {
    let car = sideslip::car::Car::load(profile).unwrap();
    let model = sideslip::estimator::Model::load(model).unwrap();
    let mut pipeline = car.profile.pipeline(model, &car.db).unwrap();
    let input = std::fs::read(log).unwrap();
    let mut fresh = Vec::new();
    for r in LogReader::new(&input[..], log) {
        let f = r.unwrap();
        if let Some(g) = pipeline
            .push(f.timestamp, &f.frame)
            .and_then(|e| e.grip)
            .filter(|g| g.fresh)
        {
            fresh.push((f.timestamp, g));
        }
    }
    fresh
}

/// The GRIP frames `sideslip replay` writes, for a small model trained with a vehicle
/// file (so it carries the friction estimator's parameters) and a profile naming
/// `grip_message = "GRIP"`: cantools decodes them to the pipeline's own grip estimates
/// (each signal within one step, VALID and STATUS exact), the independent Python check
/// finds their CRCs and counters right, and each follows the SIDESLIP frame of its
/// instant, every 50 ms.
#[test]
fn replayed_grip_frames_decode_in_cantools_to_the_grip_estimates() {
    require!(Cantools);
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let model = train_grip_model(d);
    assert!(
        sideslip::estimator::Model::load(&model)
            .unwrap()
            .grip
            .is_some(),
        "training with a vehicle file stores grip"
    );
    let profile = grip_profile(d, &model);
    // A circle on a road of μ 0.6 (the tyres worked near their limit), replayed.
    let (input, output) = (d.join("in.log"), d.join("out.log"));
    crate::util::sim(&[
        "--maneuver".as_ref(),
        "circle".as_ref(),
        "--mu".as_ref(),
        "0.6".as_ref(),
        "--duration".as_ref(),
        "8".as_ref(),
        "--log".as_ref(),
        input.as_os_str(),
    ])
    .ok();
    crate::util::sideslip(&[
        "replay".as_ref(),
        "--config".as_ref(),
        profile.as_os_str(),
        "--log".as_ref(),
        input.as_os_str(),
        "--out".as_ref(),
        output.as_os_str(),
    ])
    .ok()
    .stderr_has("160 GRIP frames");
    let want = fresh_grip_estimates(&profile, &model, &input);
    assert_eq!(want.len(), 160, "20 Hz over 8 s");
    // Time order, by our own reader: each GRIP frame right after its instant's SIDESLIP.
    let out = std::fs::read(&output).unwrap();
    let frames: Vec<_> = LogReader::new(&out[..], "out.log")
        .map(|r| r.unwrap())
        .collect();
    assert!(frames.windows(2).all(|w| w[0].timestamp <= w[1].timestamp));
    let mut grip_stamps = Vec::new();
    for (k, f) in frames.iter().enumerate() {
        if f.frame.id().raw() == 0x2B1 {
            let before = &frames[k - 1];
            assert_eq!(before.frame.id().raw(), 0x2B0, "#{k}");
            assert_eq!(before.timestamp, f.timestamp, "#{k}");
            grip_stamps.push(f.timestamp);
        }
    }
    assert_eq!(
        grip_stamps,
        want.iter().map(|(t, _)| *t).collect::<Vec<_>>()
    );
    // cantools' values.
    let out_log = output.to_str().unwrap();
    let text = python(&[
        "tests/cantools/sideslip_frames.py",
        "dbc/sideslip.dbc",
        out_log,
        "GRIP",
        "MU",
        "MU_SIGMA",
        "UTILISATION",
        "VALID",
        "STATUS",
    ]);
    let rows: Vec<Vec<f64>> = text
        .lines()
        .map(|l| l.split_whitespace().map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), want.len());
    let mut valid = 0;
    for (row, (t, g)) in rows.iter().zip(&want) {
        let expect = [
            (g.mu.clamp(0.0, 2.046), 0.002),
            (g.mu_sigma.clamp(0.0, 1.023), 0.001),
            (g.utilisation.clamp(0.0, 1.275), 0.005),
        ];
        for (k, (v, lsb)) in expect.iter().enumerate() {
            assert!((row[k] - v).abs() <= lsb + 1e-9, "{t:?}: {row:?} vs {g:?}");
        }
        let flags = [f64::from(u8::from(g.valid)), f64::from(g.status)];
        assert_eq!(row[3..], flags, "{t:?}: {row:?} vs {g:?}");
        valid += usize::from(g.valid);
    }
    // A circle near the limit works the tyres: μ is observed on part of it.
    assert!(valid > 0, "{} GRIP frames, none VALID", rows.len());
    // The CRCs and counters of every output frame, SIDESLIP and GRIP, in Python.
    let text = python(&["tests/cantools/check_e2e.py", "dbc/sideslip.dbc", out_log]);
    assert!(
        text.contains(&format!(
            "{} frames: all CRCs and counters correct",
            frames.len()
        )),
        "{text}"
    );
}
