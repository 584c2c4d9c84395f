//! The NNLI estimator end to end: reproducible training, the shipped model, replay
//! determinism, status bits on bad input, and clear errors on bad model files.

use std::path::Path;
use std::process::Command;

use sideslip::can::candump::{LogReader, LogWriter};
use sideslip::can::e2e::Protection;
use sideslip::can::{Database, Frame, Timestamp};
use sideslip::estimator::output_frame::OutputEncoder;
use sideslip::estimator::pipeline::status;
use sideslip::estimator::{Model, Pipeline, SignalMap};
use sideslip::eval;
use sideslip::sim::{MemorySink, Scenario};
use sideslip::train::dataset::Dataset;
use sideslip::train::ensemble::{self, TrainConfig, simulate_dataset};
use sideslip::vehicle::VehicleParams;

fn db() -> Database {
    Database::parse(sideslip::assets::SIDESLIP_DBC, "dbc/sideslip.dbc").unwrap()
}

fn map() -> SignalMap {
    SignalMap::sideslip_dbc(VehicleParams::default_sedan().steering_ratio)
}

fn shipped() -> Model {
    Model::load(Path::new("models/default.json")).expect("the shipped model loads")
}

fn small_config() -> TrainConfig {
    let mut c = TrainConfig::shipped();
    c.nets = 2;
    c.hidden = 6;
    c.lm.max_epochs = 8;
    c.data.drives = 2;
    c.data.drive_duration_s = 20.0;
    c
}

#[test]
fn a_short_training_run_is_bit_identical_on_any_number_of_threads() {
    let cfg = small_config();
    let d = simulate_dataset(&cfg, &map(), &db()).unwrap();
    let run = |threads: usize| {
        sideslip::train::lm::set_threads(threads);
        let m = ensemble::train(&cfg, &d, "test", |_, _, _, _| {})
            .unwrap()
            .model
            .to_json();
        sideslip::train::lm::set_threads(0);
        m
    };
    let one = run(1);
    assert!(one.len() > 1000);
    for threads in [2, 3, 7, 16] {
        assert_eq!(run(threads), one, "{threads} threads differ from 1");
    }
    // And the data: two simulations of the same drives are identical.
    let again = simulate_dataset(&cfg, &map(), &db()).unwrap();
    assert_eq!(again, d);
}

#[test]
fn dataset_csv_round_trips_and_train_rejects_mismatched_columns() {
    let cfg = small_config();
    let d = simulate_dataset(&cfg, &map(), &db()).unwrap();
    assert!(d.len() > 1500, "{} rows", d.len());
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("d.csv");
    d.write_csv(&p).unwrap();
    let back = Dataset::read_csv(&p).unwrap();
    assert_eq!(back, d, "CSV does not round-trip exactly");
    let mut other = cfg.clone();
    other.inputs.pop();
    let e = ensemble::train(&other, &back, "x", |_, _, _, _| {})
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("not the config's inputs"), "{e}");
    // A damaged CSV names the line and column.
    let text = std::fs::read_to_string(&p).unwrap();
    let bad: String = text.lines().enumerate().map(|(i, l)| if i == 3 { l.replacen(',', ",x", 1) } else { l.to_owned() } + "\n").collect();
    std::fs::write(&p, bad).unwrap();
    let e = Dataset::read_csv(&p).unwrap_err().to_string();
    assert!(e.contains("line 4, column ax"), "{e}");
}

#[test]
fn shipped_model_matches_the_shipped_config() {
    let m = shipped();
    let cfg = TrainConfig::shipped();
    let names: Vec<String> = cfg.inputs.iter().map(|n| n.to_string()).collect();
    assert_eq!(m.input_names(), names);
    assert_eq!(m.inputs.len(), 13);
    assert_eq!(m.nets.len(), cfg.nets);
    assert!(m.nets.iter().all(|n| n.n_hidden == 18));
}

fn frames(maneuver: &str, seconds: f64) -> Vec<(i64, Frame)> {
    let mut sc = Scenario::named(maneuver);
    sc.duration_s = Some(seconds);
    let mut sink = MemorySink::default();
    sc.build().unwrap().run(&mut sink).unwrap();
    sink.frames.into_iter().map(|(t, f)| (t.0, f)).collect()
}

#[test]
fn replay_reproduces_the_pipeline_byte_for_byte() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("in.log");
    let mut w = LogWriter::new(std::fs::File::create(&log).unwrap());
    let input = frames("single-lane-change", 6.0);
    for (t, f) in &input {
        w.write(sideslip::can::Timestamp(*t), "vcan0", f).unwrap();
    }
    w.finish().unwrap();
    let replay = |out: &str| {
        let o = Command::new(env!("CARGO_BIN_EXE_sideslip"))
            .args(["replay", "--log", log.to_str().unwrap(), "--out"])
            .arg(dir.path().join(out))
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        std::fs::read_to_string(dir.path().join(out)).unwrap()
    };
    let (a, b) = (replay("a.log"), replay("b.log"));
    assert_eq!(a, b);
    // The same frames through the library pipeline, encoded by the output encoder, give
    // the same frames: every byte (BETA, BETA_SIGMA, VALID, STATUS, COUNTER, CRC).
    let db = db();
    let mut p = Pipeline::new(shipped(), &map(), &db).unwrap();
    let mut encoder = OutputEncoder::new(&db, "SIDESLIP").unwrap();
    let beta = db
        .message_by_name("SIDESLIP")
        .unwrap()
        .signal("BETA")
        .unwrap()
        .clone();
    let mut r = LogReader::new(a.as_bytes(), "a.log");
    let mut n = 0;
    for (t, f) in &input {
        if let Some(e) = p.push(Timestamp(*t), f) {
            let out = r
                .next_frame()
                .unwrap()
                .expect("one output per reference frame");
            assert_eq!(
                out.timestamp.0, *t,
                "stamped with the reference frame's time"
            );
            assert_eq!(out.frame, encoder.encode(&e), "output frame {n} differs");
            assert_eq!(out.interface, "vcan0");
            let decoded = beta.decode(out.frame.data()).unwrap();
            assert!(
                (decoded - e.beta_deg).abs() <= 0.0025 + 1e-9,
                "{decoded} vs {}",
                e.beta_deg
            );
            n += 1;
        }
    }
    assert_eq!(n, 600, "one estimate per IMU frame");
    assert!(r.next_frame().unwrap().is_none());
}

fn reseal(db: &Database, f: &Frame, edit: impl Fn(&mut [u8])) -> Frame {
    let m = db.message(f.id()).unwrap();
    let mut data = f.data().to_vec();
    edit(&mut data);
    let p = Protection::find(m, "COUNTER", "CRC").unwrap();
    let counter = m.signal("COUNTER").unwrap().decode(&data).unwrap() as u64;
    p.seal(m, &mut data, counter);
    Frame::new(f.id(), &data).unwrap()
}

#[test]
fn stale_out_of_domain_and_corrupt_inputs_are_flagged() {
    let db = db();
    let imu = db.message_by_name("IMU").unwrap().clone();
    let mut p = Pipeline::new(shipped(), &map(), &db).unwrap();
    let input = frames("single-lane-change", 4.0);
    let mut last = None;
    for (t, f) in &input[..input.len() / 2] {
        if let Some(e) = p.push(Timestamp(*t), f) {
            last = Some(e);
        }
    }
    let e = last.unwrap();
    assert!(e.valid && e.status == 0, "{e:?}");
    let rest = &input[input.len() / 2..];
    // Wheel speeds silenced: stale within their 50 ms timeout, VALID cleared.
    let mut statuses = Vec::new();
    for (t, f) in rest.iter().filter(|(_, f)| f.id().raw() != 0x0A0).take(60) {
        if let Some(e) = p.push(Timestamp(*t), f) {
            statuses.push((*t, e));
        }
    }
    let t0 = rest[0].0;
    let stale: Vec<_> = statuses
        .iter()
        .filter(|(_, e)| e.status & status::STALE != 0)
        .collect();
    assert!(!stale.is_empty());
    assert!(
        stale[0].0 - t0 <= 60_000_000,
        "stale after {} ms",
        (stale[0].0 - t0) / 1_000_000
    );
    assert!(stale.iter().all(|(_, e)| !e.valid));
    // An absurd lateral acceleration (25 m/s², still CRC-correct): out of domain.
    let mut p = Pipeline::new(shipped(), &map(), &db).unwrap();
    let ay = imu.signal("AY").unwrap().clone();
    let mut flagged = 0;
    for (t, f) in &input {
        let f = if f.id() == imu.id && *t > input[input.len() / 2].0 {
            reseal(&db, f, |d| ay.encode(d, 25.0).unwrap())
        } else {
            *f
        };
        if let Some(e) = p.push(Timestamp(*t), &f)
            && e.status & status::OUT_OF_DOMAIN != 0
        {
            assert!(!e.valid && e.beta_deg.is_finite());
            flagged += 1;
        }
    }
    assert!(flagged > 150, "{flagged} out-of-domain estimates");
    // A corrupted CRC on one IMU frame: flagged in that estimate, values dropped.
    let mut p = Pipeline::new(shipped(), &map(), &db).unwrap();
    let (mut integrity, mut imu_frames) = (0, 0);
    for (t, f) in &input {
        let mut f = *f;
        imu_frames += usize::from(f.id() == imu.id);
        if f.id() == imu.id && imu_frames % 50 == 0 {
            let mut d = f.data().to_vec();
            d[2] ^= 0x10;
            f = Frame::new(f.id(), &d).unwrap();
        }
        if let Some(e) = p.push(Timestamp(*t), &f)
            && e.status & status::INTEGRITY != 0
        {
            integrity += 1;
        }
    }
    let c = p.stage().assembler().counts();
    assert_eq!(c.crc_errors as usize, integrity);
    assert!(integrity >= 8, "{integrity}");
}

#[test]
fn bad_model_files_are_refused_with_the_reason() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string("models/default.json").unwrap();
    let run = |name: &str, content: &str| {
        let p = dir.path().join(name);
        std::fs::write(&p, content).unwrap();
        let o = Command::new(env!("CARGO_BIN_EXE_sideslip"))
            .args(["eval", "--paper", "--model"])
            .arg(&p)
            .output()
            .unwrap();
        assert!(!o.status.success());
        String::from_utf8_lossy(&o.stderr).into_owned()
    };
    let e = run("trunc.json", &text[..text.len() / 3]);
    assert!(
        e.contains("trunc.json") && e.contains("not valid JSON"),
        "{e}"
    );
    let i = text.find("\"params\": [").unwrap() + 30;
    let mut edited = text.clone();
    edited.replace_range(i..i + 1, if &text[i..i + 1] == "1" { "2" } else { "1" });
    let e = run("edited.json", &edited);
    assert!(e.contains("SHA-256 mismatch"), "{e}");
    let e = run("other.json", "{\"format\": \"something\"}");
    assert!(e.contains("expected \"sideslip-model\""), "{e}");
}

/// On the paper's maneuvers with realistic sensors the fused estimate does what the
/// filter is for: it is smoother than the network alone and beats the integration it
/// is built on.
#[test]
fn eval_on_the_paper_maneuvers_fused_is_smoother_than_the_network_and_beats_the_integrator() {
    let m = shipped();
    let params = VehicleParams::default_sedan();
    let (map, db) = (map(), db());
    let est = eval::Estimator {
        model: &m,
        map: &map,
        db: &db,
        fusion: &sideslip::estimator::FusionConfig::default(),
    };
    for case in eval::paper_cases() {
        let (r, tr) = eval::run_case(&case, est, &params, None, 7).unwrap();
        eprintln!(
            "{}: fused {:.3} deg (jitter {:.4}), NNLI {:.3} (jitter {:.4}), integrator {:.3}, linear KF {:.3}, EKF {:.3}",
            case.label(),
            r.rmse_deg[0],
            r.jitter_deg[0],
            r.rmse_deg[1],
            r.jitter_deg[1],
            r.rmse_deg[2],
            r.rmse_deg[3],
            r.rmse_deg[4]
        );
        assert_eq!(tr.t.len(), 800, "one estimate per IMU frame over 8 s");
        assert!(
            r.peak_beta_deg > 1.0,
            "the maneuver excites beta: {}",
            r.peak_beta_deg
        );
        assert!(
            r.jitter_deg[0] < 0.9 * r.jitter_deg[1],
            "{}: jitter fused {} vs NNLI {}",
            case.label(),
            r.jitter_deg[0],
            r.jitter_deg[1]
        );
        assert!(
            r.rmse_deg[0] < r.rmse_deg[2],
            "{}: fused {} vs integrator {}",
            case.label(),
            r.rmse_deg[0],
            r.rmse_deg[2]
        );
        assert!(r.rmse_deg.iter().all(|v| v.is_finite()));
    }
}

#[test]
fn values_that_overflow_after_scaling_are_dropped_counted_and_flagged() {
    // A legal map (factor finite and non-zero) whose factor overflows any |AX| > 1 to
    // infinity: those values must not reach the features.
    let db = db();
    let imu = db.message_by_name("IMU").unwrap().clone();
    let ax = imu.signal("AX").unwrap().clone();
    let mut m = map();
    m.ax.as_mut().unwrap().factor = f64::MAX;
    assert!(m.problems(&db).is_empty(), "{:?}", m.problems(&db));
    let mut p = Pipeline::new(shipped(), &m, &db).unwrap();
    let input = frames("single-lane-change", 3.0);
    let (mut overflowing, mut flagged) = (0, 0);
    for (k, (t, f)) in input.iter().enumerate() {
        let f = if f.id() == imu.id && k % 7 == 0 {
            overflowing += 1;
            reseal(&db, f, |d| ax.encode(d, 5.0).unwrap())
        } else if f.id() == imu.id {
            reseal(&db, f, |d| ax.encode(d, 0.0).unwrap())
        } else {
            *f
        };
        if let Some(e) = p.push(Timestamp(*t), &f) {
            assert!(e.beta_deg.is_finite(), "{e:?}");
            // INTEGRITY flags the estimate; the last good AX is held meanwhile.
            flagged += usize::from(e.status & status::INTEGRITY != 0);
        }
        assert!(
            p.features().iter().all(|x| x.is_finite()),
            "{:?}",
            p.features()
        );
    }
    let c = p.stage().assembler().counts();
    assert!(overflowing > 20, "{overflowing}");
    assert_eq!(c.not_finite as usize, overflowing);
    assert_eq!(flagged, overflowing);
}
