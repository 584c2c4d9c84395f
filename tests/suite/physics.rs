//! The vehicle model checked against closed forms and its own invariants.

use sideslip::can::{Frame, Timestamp};
use sideslip::maneuver::{Command, Drive, Maneuver, Road};
use sideslip::sim::{SimConfig, SimSink, Simulation, TruthRow};
use sideslip::vehicle::{G, State, TireModel, Vehicle, VehicleParams};

/// Constant steering-wheel angle (after a 1 s ramp), constant speed or torque.
struct Hold {
    sw_deg: f64,
    speed: f64,
    torque: Option<f64>,
    mu: f64,
    duration: f64,
}

impl Maneuver for Hold {
    fn command(&mut self, t: f64, _x: &State) -> Command {
        Command {
            steering_wheel_rad: (self.sw_deg * t.min(1.0)).to_radians(),
            drive: match self.torque {
                Some(t) => Drive::Torques { rl: t, rr: t },
                None => Drive::TargetSpeed {
                    speed_mps: self.speed,
                    yaw_torque_nm: 0.0,
                },
            },
            mu: self.mu,
            road: Road::FLAT,
        }
    }
    fn duration(&self) -> f64 {
        self.duration
    }
    fn initial_speed(&self) -> f64 {
        self.speed
    }
    fn describe(&self) -> String {
        "hold".into()
    }
}

#[derive(Default)]
struct Rows(Vec<TruthRow>);
impl SimSink for Rows {
    fn frame(&mut self, _: Timestamp, _: &Frame) -> anyhow::Result<()> {
        Ok(())
    }
    fn truth(&mut self, r: &TruthRow) -> anyhow::Result<()> {
        self.0.push(r.clone());
        Ok(())
    }
}

fn run(m: impl Maneuver + 'static, tire: TireModel, truth_hz: f64) -> Vec<TruthRow> {
    run_with(VehicleParams::default_sedan(), m, tire, truth_hz)
}

fn run_with(
    p: VehicleParams,
    m: impl Maneuver + 'static,
    tire: TireModel,
    truth_hz: f64,
) -> Vec<TruthRow> {
    let config = SimConfig {
        truth_rate_hz: truth_hz,
        ..SimConfig::default()
    };
    let mut sim = Simulation::truth_only(Vehicle::new(p, tire), Box::new(m), config);
    let mut rows = Rows::default();
    sim.run(&mut rows).unwrap();
    assert!(sim.stopped_early().is_none(), "{:?}", sim.stopped_early());
    rows.0
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

#[test]
fn linear_steady_state_matches_the_bicycle_closed_form() {
    // The closed form has no longitudinal forces, so neither may the two-track model:
    // no drag, no rolling resistance, no drive torque (the car then keeps its speed but
    // for the small drag of the steered front tyres, and the check uses the final speed).
    let mut p = VehicleParams::default_sedan();
    p.drag_coefficient = 0.0;
    p.rolling_resistance_coefficient = 0.0;
    let (_, cr) = p.axle_cornering_stiffness();
    let l = p.wheelbase_m();
    let k = p.understeer_gradient();
    for (v, sw_deg) in [(20.0, 10.0), (30.0, 6.0)] {
        let rows = run_with(
            p.clone(),
            Hold {
                sw_deg,
                speed: v,
                torque: Some(0.0),
                mu: 1.0,
                duration: 12.0,
            },
            TireModel::Dugoff,
            100.0,
        );
        let last = rows.last().unwrap();
        let delta = sw_deg.to_radians() / p.steering_ratio;
        let v = last.v_mps;
        let yaw = v * delta / (l + k * v * v);
        let beta = delta * (p.lr_m - p.lf_m * p.mass_kg * v * v / (cr * l)) / (l + k * v * v);
        assert!(
            last.ay_mps2 < 0.3 * G,
            "not in the linear region: ay {}",
            last.ay_mps2
        );
        let (e_yaw, e_beta) = (
            rel(last.yaw_rate_dps.to_radians(), yaw),
            rel(last.beta_deg.to_radians(), beta),
        );
        eprintln!(
            "v {v:.1} m/s: yaw rate error {:.2} %, beta error {:.2} %",
            100.0 * e_yaw,
            100.0 * e_beta
        );
        assert!(
            e_yaw < 0.0002,
            "yaw rate {} vs {}",
            last.yaw_rate_dps,
            yaw.to_degrees()
        );
        assert!(
            e_beta < 0.001,
            "beta {} vs {}",
            last.beta_deg,
            beta.to_degrees()
        );
    }
}

#[test]
fn lateral_acceleration_saturates_near_mu_g_on_a_slow_ramp() {
    for (tire, mu) in [
        (TireModel::Dugoff, 1.0),
        (TireModel::Dugoff, 0.4),
        (TireModel::MagicFormula, 0.6),
    ] {
        // 60 km/h, steering ramped at 6 deg/s of steering wheel for 25 s, speed held.
        struct Ramp(f64);
        impl Maneuver for Ramp {
            fn command(&mut self, t: f64, _: &State) -> Command {
                Command {
                    steering_wheel_rad: (6.0 * t).to_radians(),
                    drive: Drive::TargetSpeed {
                        speed_mps: 60.0 / 3.6,
                        yaw_torque_nm: 0.0,
                    },
                    mu: self.0,
                    road: Road::FLAT,
                }
            }
            fn duration(&self) -> f64 {
                25.0
            }
            fn initial_speed(&self) -> f64 {
                60.0 / 3.6
            }
            fn describe(&self) -> String {
                "ramp".into()
            }
        }
        let config = SimConfig {
            truth_rate_hz: 100.0,
            ..SimConfig::default()
        };
        let mut sim = Simulation::truth_only(
            Vehicle::new(VehicleParams::default_sedan(), tire),
            Box::new(Ramp(mu)),
            config,
        );
        let mut rows = Rows::default();
        sim.run(&mut rows).unwrap();
        let ay: Vec<f64> = rows.0.iter().map(|r| r.ay_mps2.abs() / (mu * G)).collect();
        let peak = ay.iter().cloned().fold(0.0, f64::max);
        assert!(peak <= 1.03, "{tire} mu {mu}: |ay| reached {peak:.3} mu*g");
        assert!(
            peak >= 0.78,
            "{tire} mu {mu}: |ay| only reached {peak:.3} mu*g"
        );
        // Saturation: over the last third of the ramp (or before a spin ends the run)
        // steering grows by half again, ay by under 5 %.
        let n = ay.len();
        let (a, b) = (ay[n * 2 / 3], ay[n - 1]);
        assert!(
            (b - a).abs() < 0.05,
            "{tire} mu {mu}: ay still changing {a:.3} -> {b:.3}"
        );
    }
}

#[test]
fn reported_accelerations_and_beta_follow_the_trajectory() {
    use sideslip::maneuver::{BuiltinKind, BuiltinManeuver};
    let p = VehicleParams::default_sedan();
    for tire in [TireModel::Dugoff, TireModel::MagicFormula] {
        let m = BuiltinManeuver::new(BuiltinKind::SineWithDwell, None, None, &p);
        let rows = run(m, tire, 1000.0);
        let h = 1e-3;
        let mut worst: f64 = 0.0;
        for w in rows.windows(3) {
            let (a, b, c) = (&w[0], &w[1], &w[2]);
            let vx_dot = (c.vx_mps - a.vx_mps) / (2.0 * h);
            let vy_dot = (c.vy_mps - a.vy_mps) / (2.0 * h);
            let gamma = b.yaw_rate_dps.to_radians();
            worst = worst.max((b.ay_mps2 - (vy_dot + gamma * b.vx_mps)).abs());
            worst = worst.max((b.ax_mps2 - (vx_dot - gamma * b.vy_mps)).abs());
            let beta = b.vy_mps.atan2(b.vx_mps).to_degrees();
            assert!((beta - b.beta_deg).abs() < 1e-9);
            assert!((b.v_mps - b.vx_mps.hypot(b.vy_mps)).abs() < 1e-9);
        }
        // Inputs are held over each 1 ms step, so the central difference sees a small
        // jump at steering changes; 0.02 m/s² is 0.2 % of the peak ay.
        assert!(worst < 0.02, "{tire}: worst mismatch {worst} m/s²");
    }
}

#[test]
fn mirrored_steering_gives_mirrored_motion() {
    for tire in [TireModel::Dugoff, TireModel::MagicFormula] {
        let hold = |sw_deg| Hold {
            sw_deg,
            speed: 22.0,
            torque: None,
            mu: 0.7,
            duration: 6.0,
        };
        let left = run(hold(60.0), tire, 100.0);
        let right = run(hold(-60.0), tire, 100.0);
        let peak = left.iter().map(|r| r.beta_deg.abs()).fold(0.0, f64::max);
        assert!(peak > 1.0, "maneuver too gentle to test: beta {peak}");
        for (l, r) in left.iter().zip(&right) {
            assert!(
                (l.beta_deg + r.beta_deg).abs() < 1e-9 * peak.max(1.0),
                "{} vs {}",
                l.beta_deg,
                r.beta_deg
            );
            assert!((l.yaw_rate_dps + r.yaw_rate_dps).abs() < 1e-8);
            assert!((l.ay_mps2 + r.ay_mps2).abs() < 1e-9);
            assert!((l.vx_mps - r.vx_mps).abs() < 1e-9);
            assert!((l.fz_fl_n - r.fz_fr_n).abs() < 1e-6);
        }
    }
}

#[test]
fn straight_coast_down_loses_speed_only_to_drag_and_rolling_resistance() {
    let p = VehicleParams::default_sedan();
    let v0 = 100.0 / 3.6;
    let rows = run(
        Hold {
            sw_deg: 0.0,
            speed: v0,
            torque: Some(0.0),
            mu: 1.0,
            duration: 20.0,
        },
        TireModel::Dugoff,
        100.0,
    );
    // m_eff·v̇ = −(½ρCdA v² + f_r·m·g): wheel inertia adds J/R² per wheel.
    let inertia = 2.0 * (p.wheel_inertia_front_kgm2 + p.wheel_inertia_rear_kgm2);
    let m_eff = p.mass_kg + inertia / p.wheel_radius_m.powi(2);
    let a = p.rolling_resistance_coefficient * p.mass_kg * G / m_eff;
    let b = 0.5 * p.air_density_kg_per_m3 * p.drag_coefficient * p.frontal_area_m2 / m_eff;
    // Closed form of v̇ = −a − b v².
    let v_at = |t: f64| (a / b).sqrt() * ((v0 * (b / a).sqrt()).atan() - (a * b).sqrt() * t).tan();
    for r in rows.iter().step_by(200).skip(1) {
        let want = v_at(r.t);
        assert!(
            rel(r.v_mps, want) < 0.002,
            "t {}: v {} vs {}",
            r.t,
            r.v_mps,
            want
        );
        assert!(r.beta_deg.abs() < 1e-9 && r.yaw_rate_dps.abs() < 1e-9);
    }
    let last = rows.last().unwrap();
    assert!(last.v_mps < v0 - 2.0, "coasted too little: {}", last.v_mps);
}

/// Many sensor clusters on one drive (what eval runs its seeds on) give each sink what
/// a run of its own gives: the same frames, at the same instants, and the same truth;
/// a car braked out of the model's range ends both at the same step.
#[test]
fn lockstep_sensor_clusters_are_separate_runs_sharing_one_drive() {
    use sideslip::sim::{ManeuverSource, MemorySink, Scenario};
    let dir = tempfile::tempdir().unwrap();
    let braking = dir.path().join("braking.csv");
    std::fs::write(
        &braking,
        "t_s,steering_wheel_deg,torque_rl_nm,torque_rr_nm\n0,0,-600,-600\n30,0,-600,-600\n",
    )
    .unwrap();
    for (maneuver, speed, mu) in [
        ("step-steer", 90.0, 0.4),
        ("power-oversteer", 60.0, 0.3),
        ("braking", 40.0, 1.0),
    ] {
        let mut sc = Scenario::named(maneuver);
        if maneuver == "braking" {
            sc.maneuver = ManeuverSource::File(braking.clone());
        }
        sc.speed_kmh = Some(speed);
        sc.mu = Some(mu);
        sc.duration_s = Some(12.0);
        let seeds = [3, 11, 12];
        let mut lockstep: Vec<MemorySink> = seeds.iter().map(|_| MemorySink::default()).collect();
        let mut refs: Vec<&mut dyn SimSink> =
            lockstep.iter_mut().map(|s| s as &mut dyn SimSink).collect();
        let mut sim = sc.build_for_sensor_seeds(&seeds).unwrap();
        sim.run_each(&mut refs).unwrap();
        // Regenerative braking to a stop ends the run early, below the model's range.
        assert_eq!(
            sim.stopped_early().is_some(),
            maneuver == "braking",
            "{maneuver}"
        );
        for (seed, together) in seeds.iter().zip(&lockstep) {
            let mut alone = MemorySink::default();
            sc.sensor_seed = Some(*seed);
            sc.build().unwrap().run(&mut alone).unwrap();
            assert!(!alone.frames.is_empty() && !alone.truth.is_empty());
            assert_eq!(together.frames, alone.frames, "{maneuver}, seed {seed}");
            assert_eq!(together.truth, alone.truth, "{maneuver}, seed {seed}");
        }
        // The seeds draw different sensors: the frames differ between clusters.
        assert_ne!(lockstep[0].frames, lockstep[1].frames, "{maneuver}");
    }
}

/// The road course (docs/GUIDE.md, "Using the simulator"): a driver that keeps the car
/// on its grip on every road, and brakes into bends and accelerates out of them while
/// cornering. Road seeds 1–5 of the 20 the guide quotes, both tyre models.
#[test]
fn the_road_course_driver_keeps_its_grip_and_brakes_and_accelerates_in_bends() {
    let (mut braking, mut accelerating) = (0, 0);
    for seed in 1..=5 {
        let m = sideslip::maneuver::CourseDrive::new(
            seed,
            120.0,
            None,
            None,
            &VehicleParams::default_sedan(),
        );
        let what = m.describe();
        for tire in [TireModel::Dugoff, TireModel::MagicFormula] {
            let truth = run(m.clone(), tire, 100.0);
            assert!(truth.len() > 11_990, "{what}, {tire}: {} rows", truth.len());
            let max_beta = truth.iter().map(|r| r.beta_deg.abs()).fold(0.0, f64::max);
            assert!(max_beta <= 4.0, "{what}, {tire}: |beta| up to {max_beta}");
            let (lo, hi) = truth.iter().fold((f64::MAX, 0.0f64), |(lo, hi), r| {
                (lo.min(r.vx_mps * 3.6), hi.max(r.vx_mps * 3.6))
            });
            assert!(lo >= 19.0 && hi <= 125.5, "{what}, {tire}: {lo}-{hi} km/h");
            // Braking and accelerating while cornering (|ay| above 0.4 μg).
            for r in truth.iter().filter(|r| r.ay_mps2.abs() > 0.4 * r.mu * G) {
                braking += (r.ax_mps2 < -0.05 * r.mu * G) as usize;
                accelerating += (r.ax_mps2 > 0.05 * r.mu * G) as usize;
            }
        }
    }
    // At 100 Hz: at least 10 s of each over the ten runs.
    assert!(
        braking > 1000 && accelerating > 1000,
        "{braking} / {accelerating} rows"
    );
}
