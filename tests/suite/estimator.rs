//! The NNLI estimator end to end: reproducible training, the shipped model, replay
//! determinism, status bits on bad input, and clear errors on bad model files.

use std::path::Path;
use std::process::Command;

use sideslip::can::e2e::Protection;
use sideslip::can::{Database, Frame, Timestamp};
use sideslip::estimator::mlp::MinMax;
use sideslip::estimator::output_frame::OutputEncoder;
use sideslip::estimator::pipeline::status;
use sideslip::estimator::{FusionConfig, Model, Pipeline, Publish};
use sideslip::eval;
use sideslip::logs::candump::{LogReader, LogWriter};
use sideslip::signals::SignalMap;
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
        let mut cfg = cfg.clone();
        cfg.lm.threads = threads;
        ensemble::train(&cfg, &d, "test", |_, _, _, _| {})
            .unwrap()
            .model
            .to_json()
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

/// `[data] sensors` drives the training drives through other sensor files in turn: a
/// raw vibrating accelerometer makes the second drive's ay rows rough, the first's stay
/// as the shipped sensors make them; a file that is not there is an error naming it.
#[test]
fn training_drives_take_their_sensor_files_in_turn() {
    let dir = tempfile::tempdir().unwrap();
    let raw = dir.path().join("raw.toml");
    let shipped = std::fs::read_to_string("config/sensors.toml").unwrap();
    let text = shipped.replace("accel_noise_mps2 = 0.03", "accel_noise_mps2 = 3.0");
    assert_ne!(
        text, shipped,
        "config/sensors.toml sets accel_noise_mps2 = 0.03"
    );
    std::fs::write(&raw, text).unwrap();
    let mut cfg = small_config();
    cfg.data.sensors = vec![Path::new("config/sensors.toml").into(), raw];
    let d = simulate_dataset(&cfg, &map(), &db()).unwrap();
    let ay = cfg
        .inputs
        .iter()
        .position(|n| n.to_string() == "ay")
        .unwrap();
    // Sample-to-sample RMS of ay, per drive.
    let rough = |drive: u32| {
        let rows: Vec<f64> = (0..d.len())
            .filter(|&i| d.origins[i].drive == drive)
            .map(|i| d.row(i)[ay])
            .collect();
        let n = rows.len() - 1;
        (rows.windows(2).map(|w| (w[1] - w[0]).powi(2)).sum::<f64>() / n as f64).sqrt()
    };
    let (clean, noisy) = (rough(0), rough(1));
    // White noise of 3 m/s² differences to 3·√2 ≈ 4.2 m/s² RMS; the car itself moves
    // ay by far less than 1 m/s² in a 20 ms row step.
    assert!(clean < 0.5 && noisy > 3.5, "clean {clean}, raw {noisy}");
    cfg.data.sensors = vec![dir.path().join("missing.toml")];
    let e = format!("{:#}", simulate_dataset(&cfg, &map(), &db()).unwrap_err());
    assert!(e.contains("missing.toml"), "{e}");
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
    assert!(d.origins.len() == d.len() && back.origins.is_empty());
    assert_eq!(
        (&back.names, &back.rows, &back.targets),
        (&d.names, &d.rows, &d.targets),
        "CSV does not round-trip exactly"
    );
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
fn the_shipped_trainings_coverage_is_what_results_md_says() {
    let d = simulate_dataset(&TrainConfig::shipped(), &map(), &db()).unwrap();
    let c = d.coverage().unwrap();
    let quoted = crate::util::quoted(
        "docs/RESULTS.md",
        "its {} rows fall in {} cells, and **{} of the {} documented",
    );
    let got = [
        c.rows,
        c.cells.len(),
        c.operating_cells_covered,
        c.operating_cells,
    ];
    assert_eq!(got.map(|n| n as f64).to_vec(), quoted);
    // The list of cells without a row: the fenced block after the count.
    let doc = std::fs::read_to_string(crate::util::root().join("docs/RESULTS.md")).unwrap();
    let at = doc.find("The cells without a row:").unwrap();
    let block: Vec<&str> = doc[at..]
        .split("```")
        .nth(1)
        .unwrap()
        .trim()
        .lines()
        .collect();
    assert_eq!(block, c.empty_operating_cells);
    assert_eq!(d.drives(), 36);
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
    assert_eq!(m.prior.as_ref().map(|p| p.kind), cfg.residual);
    assert!(
        cfg.residual.is_some(),
        "docs/RESULTS.md: the shipped model is trained on the residual"
    );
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

/// A speed signal whose derivative behaves unlike any training drive's: the wheel
/// speeds ramp up at 4 m/s² from 1 s on while the car holds its speed (a sensor drifting,
/// a wheel spinning up), so `d_vx` leaves its range and stays out while `vx` stays in
/// its own. Without the fallback that takes the whole estimate (OUT_OF_DOMAIN, VALID
/// clear); with it, after half a second out, β is the fallback members' (they read no
/// derivative), flagged FALLBACK, VALID set.
#[test]
fn a_derivative_out_of_its_domain_hands_the_estimate_to_the_fallback() {
    let db = db();
    let model = shipped();
    let fb = model
        .fallback
        .clone()
        .expect("the shipped model has its fallback members");
    let wheels = db.message_by_name("WHEEL_SPEEDS").unwrap().clone();
    let signals: Vec<_> = ["WS_FL", "WS_FR", "WS_RL", "WS_RR"]
        .iter()
        .map(|n| wheels.signal(n).unwrap().clone())
        .collect();
    let input = frames("single-lane-change", 4.0);
    let bare = Model {
        fallback: None,
        ..model.clone()
    };
    let (mut p, mut q) = (
        Pipeline::new(model.clone(), &map(), &db).unwrap(),
        Pipeline::new(bare, &map(), &db).unwrap(),
    );
    let from = input[0].0 + 1_000_000_000;
    let d_vx = model
        .inputs
        .iter()
        .position(|i| i.spec.name.to_string() == "d_vx")
        .unwrap();
    let norm = MinMax {
        min: model.inputs.iter().map(|i| i.min).collect(),
        max: model.inputs.iter().map(|i| i.max).collect(),
    };
    let out = MinMax {
        min: vec![model.output.min],
        max: vec![model.output.max],
    };
    // d_vx's accepted range: its training domain widened by the margin.
    let span = model.inputs[d_vx].max - model.inputs[d_vx].min;
    let (lo, hi) = (
        model.inputs[d_vx].min - model.domain_margin * span,
        model.inputs[d_vx].max + model.domain_margin * span,
    );
    let (mut handed, mut out_before) = (0, 0);
    for (t, f) in &input {
        let ramped = if f.id() == wheels.id && *t > from {
            let add_kmh = 3.6 * 4.0 * (*t - from) as f64 * 1e-9;
            reseal(&db, f, |d| {
                for s in &signals {
                    let v = s.decode(d).unwrap();
                    s.encode(d, v + add_kmh).unwrap();
                }
            })
        } else {
            *f
        };
        let (Some(e), Some(b)) = (
            p.push(Timestamp(*t), &ramped),
            q.push(Timestamp(*t), &ramped),
        ) else {
            continue;
        };
        if *t < from {
            assert_eq!(e, b, "no derivative out yet: the same estimate");
            assert_eq!(e.status & status::FALLBACK, 0, "{e:?}");
            continue;
        }
        let x = p.features();
        if !(x[d_vx] >= lo && x[d_vx] <= hi) {
            // The main members alone: out of their domain, VALID clear.
            assert!(b.status & status::OUT_OF_DOMAIN != 0 && !b.valid, "{b:?}");
        }
        if e.status & status::FALLBACK == 0 {
            out_before += (b.status & status::OUT_OF_DOMAIN != 0) as usize;
            continue;
        }
        handed += 1;
        // The fallback members' mean on the value inputs, plus the prior.
        let xs: Vec<f64> = fb.inputs.iter().map(|&c| norm.apply(c, x[c])).collect();
        let mean = fb
            .nets
            .iter()
            .map(|n| out.reverse(0, n.forward(&xs)))
            .sum::<f64>()
            / fb.nets.len() as f64;
        assert!(
            (e.nnli_beta_deg - (e.prior_beta_deg + mean)).abs() < 1e-9,
            "{e:?} against {mean}"
        );
        assert_eq!(e.status & status::OUT_OF_DOMAIN, 0, "{e:?}");
        if !model.novelty.as_ref().unwrap().novel(e.novelty) {
            assert!(e.valid, "{e:?}");
        }
    }
    // d_vx settles past its edge within about 0.6 s, then half a second of hold: the
    // fallback has about 1.9 s of the 3 s ramp.
    assert!(handed >= 150, "fallback on {handed} ticks");
    assert!(out_before >= 40, "held {out_before} ticks");
}

/// BETA_SIGMA is the fused filter's σ combined in quadrature with the profile's
/// `published_sigma_floor_deg`; β is not moved by it but for the friction estimate's
/// slip reference, which reads the filter's σ: μ̂ limits the physical model's tyres, so
/// the floor reaches β and the filter's σ, by less than 0.001° over the 3 s.
#[test]
fn the_published_sigma_has_its_floor() {
    let db = db();
    let floorless = FusionConfig {
        published_sigma_floor_deg: 0.0,
        ..FusionConfig::default()
    };
    let floor = FusionConfig::default().published_sigma_floor_deg;
    assert!(floor > 0.0);
    let mut p = Pipeline::new(shipped(), &map(), &db).unwrap();
    let mut q = Pipeline::new(shipped(), &map(), &db)
        .unwrap()
        .with_fusion(floorless, Publish::Fused);
    let mut moved = 0.0f64;
    let mut n = 0;
    for (t, f) in frames("single-lane-change", 3.0) {
        let (Some(e), Some(b)) = (p.push(Timestamp(t), &f), q.push(Timestamp(t), &f)) else {
            continue;
        };
        moved = moved.max((e.beta_deg - b.beta_deg).abs());
        // The filter's published σ; BETA_SIGMA is the σ model's of it
        // (tests/suite/published_sigma.rs).
        assert!(
            (e.fused_sigma_deg - b.fused_sigma_deg.hypot(floor)).abs() < 1e-3 * floor,
            "{e:?} {b:?}"
        );
        n += 1;
    }
    assert!(n > 200, "{n} estimates");
    eprintln!("the floor moved beta by at most {moved:e} deg");
    assert!(moved < 1e-3, "the floor moved beta by {moved} deg");
}

/// Straight on at 90 km/h with the steering wheel held at 340°: speed, steering and
/// every other input inside its own training range, but no training row steers that
/// far without turning. The joint domain flags it: OUT_OF_DOMAIN, VALID clear, σ grown.
#[test]
fn a_combination_no_training_row_has_is_out_of_domain() {
    let db = db();
    let model = shipped();
    let novelty = model
        .novelty
        .clone()
        .expect("the shipped model has its joint domain");
    let steering = db.message_by_name("STEERING").unwrap().clone();
    let angle = steering.signal("STEER_ANGLE").unwrap().clone();
    let input = frames("single-lane-change", 6.0);
    let ok = |m: &Model, x: &[f64]| {
        m.inputs
            .iter()
            .zip(x)
            .all(|(i, v)| *v >= i.min && *v <= i.max)
    };
    // The same model without its joint domain, on the same frames.
    let bare = Model {
        novelty: None,
        ..model.clone()
    };
    let (mut p, mut q) = (
        Pipeline::new(model.clone(), &map(), &db).unwrap(),
        Pipeline::new(bare, &map(), &db).unwrap(),
    );
    // The held wheel from 0.2 s, before the maneuver's first steer (at 1 s).
    let (from, to) = (input[0].0 + 200_000_000, input[0].0 + 1_000_000_000);
    let (mut novel, mut in_box) = (0, 0);
    for (t, f) in &input {
        if *t > to {
            break;
        }
        let held = if f.id() == steering.id && *t > from {
            reseal(&db, f, |d| angle.encode(d, 340.0).unwrap())
        } else {
            *f
        };
        let (Some(e), Some(b)) = (p.push(Timestamp(*t), &held), q.push(Timestamp(*t), &held))
        else {
            continue;
        };
        if *t < from {
            assert!(e.novelty <= 1.0, "{e:?}");
        } else if *t > from + 300_000_000 && ok(&model, p.features()) {
            in_box += 1;
            // Each input alone is in range: the per-input check lets it through.
            assert_eq!(b.status & status::OUT_OF_DOMAIN, 0, "{b:?}");
            if novelty.novel(e.novelty) {
                novel += 1;
                assert!(!e.valid && e.status & status::OUT_OF_DOMAIN != 0, "{e:?}");
                // σ grown by the score; β the network's own (no prior_at shipped).
                let grown = e.novelty * b.nnli_sigma_deg;
                assert!((e.nnli_sigma_deg - grown).abs() < 1e-9, "{e:?} {b:?}");
                assert_eq!(e.nnli_beta_deg, b.nnli_beta_deg);
                // The fused filter is not moved, only its published σ grown alike.
                assert_eq!(e.fused_beta_deg, b.fused_beta_deg);
                let fused = e.novelty * b.fused_sigma_deg;
                assert!((e.fused_sigma_deg - fused).abs() < 1e-9, "{e:?} {b:?}");
            }
        }
    }
    assert!(in_box >= 40, "{in_box} estimates with every input in range");
    assert_eq!(novel, in_box, "all of them novel");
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
        car: None,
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

/// A 10 s sine steer of `amplitude_deg` at the steering wheel, 0.5 Hz, 80 km/h, μ 1,
/// as a maneuver CSV in `dir`.
fn sine_steer(dir: &Path, amplitude_deg: f64) -> Scenario {
    let csv = dir.join(format!("sine-{amplitude_deg}.csv"));
    let mut text = String::from("t_s,steering_wheel_deg,speed_kmh\n");
    for k in 0..=1000 {
        let t = k as f64 * 0.01;
        let sw = if t < 1.0 {
            0.0
        } else {
            amplitude_deg * (std::f64::consts::PI * (t - 1.0)).sin()
        };
        text.push_str(&format!("{t},{sw},80\n"));
    }
    std::fs::write(&csv, text).unwrap();
    let mut sc = Scenario::named("step-steer");
    sc.maneuver = sideslip::sim::ManeuverSource::File(csv);
    sc.mu = Some(1.0);
    sc
}

/// RMSE of the rear-axle prior against the simulated β, and the RMS of β, on
/// [`sine_steer`].
fn prior_fit(amplitude_deg: f64) -> (f64, f64) {
    use sideslip::estimator::prior::{Prior, PriorKind};
    let dir = tempfile::tempdir().unwrap();
    let sc = sine_steer(dir.path(), amplitude_deg);
    let cfg = TrainConfig::shipped();
    let d = sideslip::train::dataset::from_scenario(&sc, &cfg.specs(), &map(), &db(), 1).unwrap();
    let p = Prior::for_vehicle(PriorKind::RearAxle, &VehicleParams::default_sedan());
    let at = Prior::locate(&d.names).unwrap();
    let n = d.len() as f64;
    let (mut e2, mut b2) = (0.0, 0.0);
    for i in 0..d.len() {
        e2 += (p.of_row(d.row(i), &at) - d.targets[i]).powi(2);
        b2 += d.targets[i].powi(2);
    }
    ((e2 / n).sqrt(), (b2 / n).sqrt())
}

#[test]
fn rear_axle_prior_follows_the_simulated_car() {
    // In the linear range the single-track relation is what the car does, through the
    // realistic sensors (biases, latency, roll); at 85 % of μg the rear tyre saturates
    // and the prior misses most of β: that is what the network learns.
    let (rmse, rms) = prior_fit(20.0);
    eprintln!("20 deg: prior RMSE {rmse:.4} of beta RMS {rms:.4}");
    assert!(
        rmse < 0.06 && rms > 0.45,
        "20 deg: prior RMSE {rmse:.3} of beta RMS {rms:.3}"
    );
    let (rmse, rms) = prior_fit(80.0);
    assert!(
        rmse > 0.5 * rms,
        "80 deg: prior RMSE {rmse:.3} of beta RMS {rms:.3}"
    );
}

#[test]
fn a_residual_model_publishes_the_prior_plus_the_network() {
    use sideslip::estimator::prior::PriorKind;
    let mut cfg = small_config();
    cfg.residual = Some(PriorKind::RearAxle);
    let d = simulate_dataset(&cfg, &map(), &db()).unwrap();
    let mut model = ensemble::train(&cfg, &d, "test", |_, _, _, _| {})
        .unwrap()
        .model;
    let prior = model
        .prior
        .clone()
        .expect("a residual model stores its prior");
    assert_eq!(model.output.name, "beta_residual_deg");
    let (lo, hi) = d
        .targets
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &y| {
            (a.min(y), b.max(y))
        });
    assert_eq!((prior.beta_min_deg, prior.beta_max_deg), (lo, hi));
    assert_eq!(
        prior.c_rear_axle_n_per_rad,
        2.0 * VehicleParams::default_sedan().cornering_stiffness_rear_n_per_rad
    );
    // Members that output a residual of zero: the pipeline's β is then the prior
    // alone, which in the linear range is the car's β (rear_axle_prior_follows_...).
    let zero = {
        let o = &model.output;
        -1.0 - 2.0 * o.min / (o.max - o.min)
    };
    for net in &mut model.nets {
        let (n, h) = (net.n_in, net.n_hidden);
        net.params[h * n + h..].fill(0.0);
        *net.params.last_mut().unwrap() = zero;
    }
    // And a domain no sample leaves (the two short drives do not span the sine): the
    // prior sees the features as they are.
    for i in &mut model.inputs {
        (i.min, i.max) = (-1e4, 1e4);
    }
    let text = model.to_json();
    let model = Model::parse(&text, Path::new("residual.json")).expect("round trip");
    let dir = tempfile::tempdir().unwrap();
    let mut sc = sine_steer(dir.path(), 20.0);
    sc.truth_rate_hz = 1000.0;
    let mut sink = MemorySink::default();
    sc.build().unwrap().run(&mut sink).unwrap();
    let mut p = Pipeline::new(model, &map(), &db()).unwrap();
    let (mut e2, mut n) = (0.0, 0usize);
    for (t, f) in &sink.frames {
        let Some(e) = p.push(*t, f) else { continue };
        if !e.valid {
            continue;
        }
        let ts = t.0 as f64 * 1e-9;
        let k = sink.truth.partition_point(|r| r.log_time_s < ts - 5e-4);
        let truth = &sink.truth[k];
        assert!((truth.log_time_s - ts).abs() < 5e-4);
        e2 += (e.nnli_beta_deg - truth.beta_deg).powi(2);
        n += 1;
    }
    let rmse = (e2 / n as f64).sqrt();
    assert!(n > 800, "{n} valid estimates");
    eprintln!("prior alone through the pipeline: RMSE {rmse:.4} deg over {n}");
    assert!(
        rmse < 0.06,
        "prior alone through the pipeline: RMSE {rmse:.3} deg"
    );
}

#[test]
fn a_residual_needs_the_inputs_of_its_prior() {
    let mut cfg = TrainConfig::shipped();
    cfg.residual = Some(sideslip::estimator::prior::PriorKind::RearAxle);
    assert_eq!(cfg.check(), Ok(()));
    cfg.inputs.retain(|n| n.to_string() != "d_yaw_rate");
    let e = cfg.check().unwrap_err();
    assert!(e.contains("d_yaw_rate") && e.contains("residual"), "{e}");
}

/// Issue 23: with `estimate = "nnli"` the network's own flags are published. In a spin
/// the fused estimate raises LOST_GRIP; the network published alone does not take the
/// fusion's flag, and its VALID is what its own status bits say.
#[test]
fn published_alone_the_network_carries_its_own_flags() {
    use sideslip::estimator::{FusionConfig, Publish};
    let db = db();
    let input = frames("mu-drop", 12.0);
    let run = |publish| {
        let mut p = Pipeline::new(shipped(), &map(), &db)
            .unwrap()
            .with_fusion(FusionConfig::default(), publish);
        input
            .iter()
            .filter_map(|(t, f)| p.push(Timestamp(*t), f))
            .collect::<Vec<_>>()
    };
    let (fused, nnli) = (run(Publish::Fused), run(Publish::Nnli));
    assert_eq!(fused.len(), nnli.len());
    let lost = fused
        .iter()
        .filter(|e| e.status & status::LOST_GRIP != 0)
        .count();
    assert!(lost > 100, "the spin raises LOST_GRIP: {lost} estimates");
    for (f, n) in fused.iter().zip(&nnli) {
        assert_eq!(n.status & status::LOST_GRIP, 0, "{n:?}");
        assert_eq!(n.status, f.status & !status::LOST_GRIP);
        assert_eq!(n.valid, n.status & status::INVALIDATING == 0);
        assert_eq!(n.beta_deg, f.nnli_beta_deg);
    }
}
