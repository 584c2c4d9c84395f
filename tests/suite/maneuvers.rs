//! Maneuvers as a user runs them: default sizing, the training drive, determinism.

use sideslip::sim::{MemorySink, Scenario};
use sideslip::vehicle::{G, TireModel};

fn run(s: &Scenario) -> MemorySink {
    let mut sim = s.build().unwrap();
    let mut sink = MemorySink::default();
    sim.run(&mut sink).unwrap();
    assert!(
        sim.stopped_early().is_none(),
        "{}: {:?}",
        sim.describe(),
        sim.stopped_early()
    );
    sink
}

fn peak(sink: &MemorySink, f: impl Fn(&sideslip::sim::TruthRow) -> f64) -> f64 {
    sink.truth.iter().map(|r| f(r).abs()).fold(0.0, f64::max)
}

#[test]
fn default_amplitudes_reach_the_nonlinear_region() {
    for tire in [TireModel::Dugoff, TireModel::MagicFormula] {
        for name in [
            "single-lane-change",
            "step-steer",
            "sine-with-dwell",
            "circle",
            "sweep",
            "double-lane-change",
        ] {
            let mut s = Scenario::named(name);
            s.tire = tire;
            let sink = run(&s);
            let mu = sink.truth[0].mu;
            let ay = peak(&sink, |r| r.ay_mps2) / (mu * G);
            let beta = peak(&sink, |r| r.beta_deg);
            eprintln!("{name} {tire}: peak ay {ay:.3} mu*g, peak beta {beta:.2} deg");
            // The ISO 3888-1 offset is capped at 3.5 m, which at 80 km/h on mu 1 gives less.
            let floor = if name == "double-lane-change" {
                0.6
            } else {
                0.72
            };
            assert!(
                ay >= floor && ay <= 0.9,
                "{name} {tire}: peak ay {ay:.3} mu*g"
            );
            assert!(beta <= 8.0 + 1e-9, "{name} {tire}: spins, beta {beta}");
        }
    }
}

#[test]
fn paper_maneuvers_default_to_90_kmh_on_mu_0_4() {
    for name in ["single-lane-change", "step-steer"] {
        let sink = run(&Scenario::named(name));
        assert_eq!(sink.truth[0].mu, 0.4);
        assert!((sink.truth[0].v_mps * 3.6 - 90.0).abs() < 1e-9);
    }
}

#[test]
fn training_drive_covers_speed_friction_steering_and_torques() {
    let mut s = Scenario::named("training");
    s.duration_s = Some(300.0);
    s.seed = 7;
    let sink = run(&s);
    let t = &sink.truth;
    let speeds: Vec<f64> = t.iter().map(|r| r.v_mps * 3.6).collect();
    let min_v = speeds.iter().cloned().fold(f64::INFINITY, f64::min);
    let max_v = speeds.iter().cloned().fold(0.0, f64::max);
    assert!(
        min_v < 50.0 && max_v > 120.0,
        "speed range {min_v:.0}..{max_v:.0} km/h"
    );
    let min_mu = t.iter().map(|r| r.mu).fold(f64::INFINITY, f64::min);
    let max_mu = t.iter().map(|r| r.mu).fold(0.0, f64::max);
    assert!(
        min_mu < 0.35 && max_mu > 0.85,
        "mu range {min_mu}..{max_mu}"
    );
    let regen = t
        .iter()
        .map(|r| r.torque_rl_nm + r.torque_rr_nm)
        .fold(0.0, f64::min);
    let drive = t
        .iter()
        .map(|r| r.torque_rl_nm + r.torque_rr_nm)
        .fold(0.0, f64::max);
    let split = peak(&sink, |r| r.torque_rr_nm - r.torque_rl_nm);
    assert!(
        regen < -200.0 && drive > 400.0 && split > 200.0,
        "torques: regen {regen}, drive {drive}, split {split}"
    );
    let ay_frac = t
        .iter()
        .map(|r| r.ay_mps2.abs() / (r.mu * G))
        .fold(0.0, f64::max);
    assert!(ay_frac > 0.8, "never near the limit: {ay_frac}");
    // Steering content up to about 2 Hz: count sign changes of the steering rate.
    let sw: Vec<f64> = t.iter().map(|r| r.steering_wheel_deg).collect();
    let rate: Vec<f64> = sw.windows(2).map(|w| w[1] - w[0]).collect();
    let turns = rate
        .windows(2)
        .filter(|w| w[0].signum() != w[1].signum() && w[0].abs() > 1e-3)
        .count();
    assert!(
        turns as f64 / 300.0 > 1.0,
        "steering too slow: {turns} reversals in 300 s"
    );
}

#[test]
fn runs_are_deterministic_and_seeds_matter() {
    let mut s = Scenario::named("training");
    s.duration_s = Some(20.0);
    let a = run(&s);
    let b = run(&s);
    assert_eq!(a.frames, b.frames);
    s.seed = 2;
    let c = run(&s);
    assert_ne!(a.frames, c.frames);
}

#[test]
fn sensor_defaults_are_esc_grade() {
    // The yaw-rate noise and bias of the IMU frames at standstill-equivalent straight driving.
    let mut s = Scenario::named("step-steer");
    s.duration_s = Some(1.0);
    let sink = run(&s);
    let db = sideslip::sim::FrameEncoder::builtin();
    let imu = db.database().message_by_name("IMU").unwrap();
    let yaw = imu.signal("YAW_RATE").unwrap();
    let vals: Vec<f64> = sink
        .frames
        .iter()
        .filter(|(_, f)| f.id() == imu.id)
        .map(|(_, f)| yaw.decode(f.data()).unwrap())
        .collect();
    assert_eq!(vals.len(), 100, "IMU at 100 Hz");
    let mean = vals.iter().sum::<f64>() / vals.len() as f64;
    let sd =
        (vals.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (vals.len() - 1) as f64).sqrt();
    assert!((0.07..0.13).contains(&sd), "yaw-rate noise {sd} deg/s RMS");
    assert!(mean.abs() <= 0.2 + 0.04, "bias {mean}");
}

/// `brake-in-turn` (ISO 7975): a steady turn, then the car slows down with the steering
/// held: a real deceleration (not coasting) while it still turns.
#[test]
fn brake_in_turn_brakes_in_the_turn() {
    for tire in [TireModel::Dugoff, TireModel::MagicFormula] {
        let mut sc = Scenario::named("brake-in-turn");
        sc.tire = tire;
        let sink = run(&sc);
        let at = |t: f64| {
            sink.truth
                .iter()
                .find(|r| r.t >= t)
                .unwrap_or_else(|| panic!("no truth at {t} s"))
        };
        let (before, after) = (at(4.9), at(6.5));
        let decel = (before.v_mps - after.v_mps) / 1.6;
        // The rear motors brake within what the traction control leaves over by the turn
        // (about 1.5 m/s² here, of the 3.1 m/s² asked); coasting loses under 0.4 m/s².
        assert!(decel > 1.0, "{tire}: {decel} m/s²");
        assert!(
            before.steering_wheel_deg.abs() > 5.0
                && (after.steering_wheel_deg - before.steering_wheel_deg).abs() < 1e-9,
            "{tire}: steering held"
        );
        assert!(after.yaw_rate_dps.abs() > 5.0, "{tire}: still turning");
        let end = sink.truth.last().unwrap();
        assert!(
            end.v_mps < 0.75 * 80.0 / 3.6 && end.v_mps >= 0.5 * 80.0 / 3.6 - 0.5,
            "{tire}: slows toward half the speed, not below: {}",
            end.v_mps
        );
    }
}
