//! The binaries as users run them: outputs, listings, and clear errors on bad input.

use std::path::Path;
use std::process::{Command, Output};

fn sim(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_sideslip-sim"))
        .args(args)
        .output()
        .unwrap()
}

fn tool(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_sideslip"))
        .args(args)
        .output()
        .unwrap()
}

/// A 2 s step steer simulated to `dir/in.log`.
fn step_steer_log(dir: &Path) -> std::path::PathBuf {
    let log = dir.join("in.log");
    let o = sim(&[
        "--maneuver",
        "step-steer",
        "--duration",
        "2",
        "--log",
        log.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    log
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn write(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.to_str().unwrap().to_owned()
}

#[test]
fn simulates_to_log_and_truth_csv() {
    let d = tempfile::tempdir().unwrap();
    let log = d.path().join("o.log");
    let truth = d.path().join("o.csv");
    let o = sim(&[
        "--maneuver",
        "step-steer",
        "--duration",
        "2",
        "--log",
        log.to_str().unwrap(),
        "--truth",
        truth.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(&log).unwrap();
    assert_eq!(
        text.lines().count(),
        997,
        "5 messages at 100 Hz for 2 s, plus t = 2 s, less the 4 still in flight (latency) at the end"
    );
    // The first frame: the wheel speeds sampled at t = 0, on the bus 10 ms later.
    assert!(
        text.starts_with("(1700000000.010000) vcan0 0A0#"),
        "{}",
        &text[..60]
    );
    let csv = std::fs::read_to_string(&truth).unwrap();
    let header = csv.lines().next().unwrap();
    for col in [
        "t",
        "beta_deg",
        "yaw_rate_dps",
        "vx_mps",
        "vy_mps",
        "ax_mps2",
        "ay_mps2",
        "delta_deg",
        "torque_rl_nm",
        "torque_rr_nm",
        "mu",
    ] {
        assert!(
            header.split(',').any(|h| h == col),
            "truth header lacks {col}: {header}"
        );
    }
    assert_eq!(csv.lines().count(), 202);
}

#[test]
fn lists_maneuvers_and_prints_vehicle() {
    let o = sim(&["--list-maneuvers"]);
    let out = String::from_utf8_lossy(&o.stdout);
    for name in [
        "single-lane-change",
        "step-steer",
        "double-lane-change",
        "sine-with-dwell",
        "ramp-steer",
        "circle",
        "sweep",
        "training",
    ] {
        assert!(out.contains(name), "{name} missing:\n{out}");
    }
    assert!(out.contains("75-90 % of mu*g"), "{out}");
    let o = sim(&["--print-vehicle"]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for key in [
        "mass_kg",
        "yaw_inertia_kgm2",
        "lf_m",
        "lr_m",
        "track_m",
        "cg_height_m",
        "cornering_stiffness_front_n_per_rad",
        "cornering_stiffness_rear_n_per_rad",
        "wheel_radius_m",
        "steering_ratio",
    ] {
        assert!(
            v[key].as_f64().is_some_and(|x| x > 0.0),
            "{key} missing or not positive"
        );
    }
}

#[test]
fn csv_maneuver_runs_and_bad_csv_names_the_line() {
    let d = tempfile::tempdir().unwrap();
    let good = write(
        d.path(),
        "m.csv",
        "t_s,steering_wheel_deg,torque_rl_nm,torque_rr_nm,mu\n0,0,100,100,1.0\n3,30,100,-100,1.0\n3,30,100,-100,0.3\n6,0,0,0,0.3\n",
    );
    let truth = d.path().join("t.csv");
    let o = sim(&[
        "--maneuver-file",
        &good,
        "--speed",
        "70",
        "--truth",
        truth.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = std::fs::read_to_string(&truth).unwrap();
    assert!(
        csv.lines()
            .any(|l| l.ends_with(",0.3") || l.contains(",0.3,")),
        "mu jump missing"
    );
    let bad = write(
        d.path(),
        "bad.csv",
        "t_s,steering_wheel_deg,speed_kmh\n0,0,80\n1,x,80\n",
    );
    let o = sim(&["--maneuver-file", &bad, "--truth", truth.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("bad.csv:3: column steering_wheel_deg: `x` is not a finite number"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn bad_vehicle_toml_and_dbc_are_reported_with_file_and_line() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("x.log");
    let toml = write(
        d.path(),
        "v.toml",
        &sideslip::vehicle::params::DEFAULT_TOML.replace("mass_kg = 1610.0", "mass_kg = 1610.0.0"),
    );
    let o = sim(&[
        "--maneuver",
        "circle",
        "--vehicle",
        &toml,
        "--log",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    let e = stderr(&o);
    assert!(e.contains("v.toml") && e.contains("line"), "{e}");
    assert!(!out.exists(), "no output on failure");
    let dbc = write(
        d.path(),
        "bad.dbc",
        "VERSION \"\"\nBO_ 1 X: 8 A\n SG_ S : 0|8@1+ (1,0) [0|0] \"\" A\n SG_ : oops\n",
    );
    let o = tool(&["decode", "--dbc", &dbc, "--log", "/dev/null"]);
    assert_eq!(o.status.code(), Some(1));
    let e = stderr(&o);
    assert!(e.contains("bad.dbc") && e.contains("4"), "{e}");
    let o = sim(&["--maneuver", "warp-drive", "--log", out.to_str().unwrap()]);
    assert!(
        stderr(&o).contains("unknown maneuver `warp-drive`; expected one of: single-lane-change"),
        "{}",
        stderr(&o)
    );
    let o = sim(&[
        "--maneuver",
        "circle",
        "--mu",
        "-1",
        "--log",
        out.to_str().unwrap(),
    ]);
    assert!(stderr(&o).contains("--mu -1"), "{}", stderr(&o));
}

#[test]
fn a_failed_run_leaves_earlier_output_intact() {
    let d = tempfile::tempdir().unwrap();
    let log = d.path().join("keep.log");
    std::fs::write(&log, "precious\n").unwrap();
    let bad = write(d.path(), "s.toml", "imu_rate_hz = 100.0\n");
    let o = sim(&[
        "--maneuver",
        "circle",
        "--sensors",
        &bad,
        "--log",
        log.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("s.toml"), "{}", stderr(&o));
    assert_eq!(std::fs::read_to_string(&log).unwrap(), "precious\n");
}

#[test]
fn decode_skips_and_counts_unknown_ids_and_reports_bad_lines() {
    let d = tempfile::tempdir().unwrap();
    let log = write(
        d.path(),
        "in.log",
        "(1.000000) vcan0 130#1027E8030000A1B2\n(1.000100) vcan0 7AB#00\nDROPCOUNT 1\n(1.000200) vcan0 1A1#R\n(1.000300) vcan0 130#1027\n(1.000400) vcan0 130#1027E8030000A1B2\n",
    );
    let o = tool(&["decode", "--dbc", "dbc/sideslip.dbc", "--log", &log]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    let lines: Vec<serde_json::Value> = out
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 2);
    assert_eq!(lines[0]["name"], "IMU");
    assert_eq!(lines[0]["t"].as_f64(), Some(1.0));
    assert_eq!(lines[0]["signals"]["YAW_RATE"].as_f64(), Some(100.0));
    assert_eq!(lines[0]["signals"]["AX"].as_f64(), Some(1.0));
    assert!(stderr(&o).contains("skipped 1 with IDs not in dbc/sideslip.dbc, 1 remote/error frames, 1 shorter than their message"), "{}", stderr(&o));
    let bad = write(
        d.path(),
        "bad.log",
        "(1.000000) vcan0 130#00\n(1.000000) vcan0 130#0\n",
    );
    let o = tool(&["decode", "--dbc", "dbc/sideslip.dbc", "--log", &bad]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("bad.log:2: data in `130#0` is not pairs of hex digits"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn decode_reads_standard_input() {
    use std::io::Write;
    let mut child = Command::new(env!("CARGO_BIN_EXE_sideslip"))
        .args(["decode", "--dbc", "dbc/sideslip.dbc", "--log", "-"])
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    child
        .stdin
        .take()
        .unwrap()
        .write_all(b"(2.5) vcan0 2B0#C8001E1000000000\n")
        .unwrap();
    let o = child.wait_with_output().unwrap();
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["name"], "SIDESLIP");
    assert_eq!(v["signals"]["BETA"].as_f64(), Some(1.0));
    assert_eq!(v["signals"]["VALID"].as_f64(), Some(1.0));
    assert_eq!(v["labels"]["VALID"], "usable");
}

#[test]
fn missing_or_non_can_interfaces_are_refused() {
    for (iface, want) in [
        ("nosuchcan3", "no such network interface"),
        ("lo", "not a CAN interface"),
    ] {
        let o = sim(&["--maneuver", "step-steer", "--interface", iface]);
        assert_eq!(o.status.code(), Some(1), "{iface}");
        assert!(stderr(&o).contains(want), "{}", stderr(&o));
        let o = tool(&["capture", "--interface", iface, "--duration", "1"]);
        assert_eq!(o.status.code(), Some(1), "{iface}");
        assert!(stderr(&o).contains(want), "{}", stderr(&o));
    }
}

fn daemon(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_sideslipd"))
        .args(args)
        .output()
        .unwrap()
}

/// config/sideslipd.toml for a copy elsewhere: its relative paths (against its own
/// folder, config/) made absolute.
fn shipped_config_text() -> String {
    let root = env!("CARGO_MANIFEST_DIR");
    std::fs::read_to_string("config/sideslipd.toml")
        .unwrap()
        .replace("\"../", &format!("\"{root}/"))
}

/// The shipped config on `interface`, written to `dir/d.toml`.
fn shipped_config_on(dir: &Path, interface: &str) -> String {
    let text = shipped_config_text().replace(
        "interface = \"vcan0\"",
        &format!("interface = \"{interface}\""),
    );
    write(dir, "d.toml", &text)
}

#[test]
fn config_paths_resolve_against_the_config_folder_not_the_working_directory() {
    // The shipped config from another working directory: its ../dbc and ../models are
    // found next to it.
    let abs = format!("{}/config/sideslipd.toml", env!("CARGO_MANIFEST_DIR"));
    let o = Command::new(env!("CARGO_BIN_EXE_sideslipd"))
        .args(["--check-config", &abs])
        .current_dir("/")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    // A config with a DBC list, the car's DBC beside it given relative to it.
    let d = tempfile::tempdir().unwrap();
    let dbc = std::fs::read_to_string("dbc/sideslip.dbc").unwrap();
    let (car, ours): (String, String) = {
        // The car's messages in one file, the SIDESLIP output in another.
        let at = dbc.find("BO_ 688 SIDESLIP").unwrap();
        let end = dbc[at..].find("\n\n").map_or(dbc.len(), |e| at + e);
        let head_end = dbc.find("BO_ ").unwrap();
        (
            format!("{}{}", &dbc[..at], &dbc[end..]),
            format!("{}{}", &dbc[..head_end], &dbc[at..end]),
        )
    };
    write(d.path(), "car.dbc", &car);
    write(d.path(), "out.dbc", &ours);
    let text = shipped_config_text().replace(
        &format!("dbc = \"{}/dbc/sideslip.dbc\"", env!("CARGO_MANIFEST_DIR")),
        "dbc = [\"car.dbc\", \"out.dbc\"]",
    );
    let cfg = write(d.path(), "car.toml", &text);
    let o = daemon(&["--check-config", &cfg]);
    assert!(o.status.success(), "{}", stderr(&o));
    // `replay --config` runs that profile: the same frames as the shipped one gives.
    let log = step_steer_log(d.path());
    let replay = |config: &str| {
        let o = tool(&[
            "replay",
            "--config",
            config,
            "--log",
            log.to_str().unwrap(),
            "--out",
            "-",
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        o.stdout
    };
    let ours = replay(&cfg);
    assert_eq!(
        ours.split(|b| *b == b'\n')
            .filter(|l| !l.is_empty())
            .count(),
        200
    );
    assert_eq!(ours, replay("config/sideslipd.toml"));
    // The same message in both files is refused, naming both.
    write(d.path(), "out.dbc", &dbc);
    let o = daemon(&["--check-config", &cfg]);
    assert_eq!(o.status.code(), Some(78));
    let err = stderr(&o);
    assert!(
        err.contains("out.dbc: message")
            && err.contains("is also defined in")
            && err.contains("car.dbc"),
        "{err}"
    );
}

/// `grip_message` naming a message the DBC lacks, or with a model without `grip`: both
/// problems from `sideslipd --check-config` (exit 78) and from `sideslip replay`.
#[test]
fn grip_message_without_its_message_or_a_grip_model_is_refused_naming_the_key() {
    let d = tempfile::tempdir().unwrap();
    let mut model = sideslip::estimator::Model::load(Path::new("models/default.json")).unwrap();
    model.grip = None;
    let plain = write(d.path(), "plain.json", &model.to_json());
    let text = shipped_config_text().replace(
        &format!("{}/models/default.json", env!("CARGO_MANIFEST_DIR")),
        &plain,
    );
    let cfg = write(
        d.path(),
        "grip.toml",
        &crate::util::with_grip_message(&text, "FRICTION"),
    );
    let missing =
        format!("{cfg}: grip_message = \"FRICTION\": output message FRICTION is not in the DBC");
    let no_grip = format!(
        "{cfg}: grip_message = \"FRICTION\": the model {plain} has no `grip` section (the friction estimator's car parameters): retrain it with a `vehicle` file in the training config"
    );
    let o = daemon(&["--check-config", &cfg]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(78), "{err}");
    assert!(err.contains(&missing) && err.contains(&no_grip), "{err}");
    let log = step_steer_log(d.path());
    let o = tool(&[
        "replay",
        "--config",
        &cfg,
        "--log",
        log.to_str().unwrap(),
        "--out",
        "-",
    ]);
    let err = stderr(&o);
    assert!(!o.status.success());
    assert!(err.contains(&missing) && err.contains(&no_grip), "{err}");
}

#[test]
fn sideslipd_check_config_exits_0_or_78_listing_every_problem() {
    let o = daemon(&["--check-config", "config/sideslipd.toml"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("config/sideslipd.toml: ok"));
    let d = tempfile::tempdir().unwrap();
    let text = shipped_config_text();
    let bad = write(
        d.path(),
        "bad.toml",
        &text
            .replace("models/default.json", "models/nope.json")
            .replace("IMU.YAW_RATE", "IMU.YAW")
            .replace("timeout_ms = 50.0 }  # km/h", "timeout_ms = -1.0 }  # km/h")
            .replace("lost_grip_deg = 4.0", "lost_grip_deg = -4.0"),
    );
    // --check-config and a start refuse it alike, with every problem and EX_CONFIG.
    for args in [["--check-config", &bad], ["--config", &bad]] {
        let o = daemon(&args);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(78), "{args:?}: {err}");
        for want in [
            "/models/nope.json: No such file",
            "signals.yaw_rate: message IMU has no signal YAW",
            "timeout_ms must be positive, got -1",
            "bad.toml: fusion.lost_grip_deg: expected a finite number above 0",
        ] {
            assert!(err.contains(want), "{args:?}: no `{want}` in\n{err}");
        }
    }
    let o = daemon(&["--check-config", "/nonexistent/sideslipd.toml"]);
    assert_eq!(o.status.code(), Some(78));
    assert!(
        stderr(&o).contains("/nonexistent/sideslipd.toml: cannot read"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn sideslipd_waits_for_a_missing_interface_and_stops_on_sigterm() {
    // No such interface here (this kernel has no CAN at all): the daemon must wait for
    // it, not exit, and SIGTERM must still stop it with exit 0.
    let d = tempfile::tempdir().unwrap();
    let cfg = shipped_config_on(d.path(), "vcan9");
    let mut child = Command::new(env!("CARGO_BIN_EXE_sideslipd"))
        .args(["--config", &cfg])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Wait for the warning (however loaded the machine), then for two more attempts
    // (one a second), which must not warn again.
    let mut lines = std::io::BufRead::lines(std::io::BufReader::new(child.stderr.take().unwrap()));
    let mut err = String::new();
    for line in lines.by_ref() {
        let line = line.unwrap();
        err.push_str(&line);
        err.push('\n');
        if line.contains("cannot open the interface; retrying") {
            break;
        }
    }
    assert!(
        err.contains("retrying"),
        "the daemon ended without the warning:\n{err}"
    );
    let rest = std::thread::spawn(move || {
        let mut t = String::new();
        for l in lines {
            t.push_str(&l.unwrap());
            t.push('\n');
        }
        t
    });
    std::thread::sleep(std::time::Duration::from_millis(2500));
    assert!(
        Command::new("kill")
            .args(["-TERM", &child.id().to_string()])
            .status()
            .unwrap()
            .success()
    );
    let status = child.wait().unwrap();
    err.push_str(&rest.join().unwrap());
    assert_eq!(status.code(), Some(0), "{err}");
    assert_eq!(
        err.matches("cannot open the interface; retrying").count(),
        1,
        "one warning while waiting:\n{err}"
    );
}

#[test]
fn sideslipd_refuses_an_interface_that_is_not_can_with_exit_78() {
    // Waiting cannot help an Ethernet port: exit at once with EX_CONFIG, no retry loop.
    let d = tempfile::tempdir().unwrap();
    let cfg = shipped_config_on(d.path(), "lo");
    let o = daemon(&["--config", &cfg]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(78), "{err}");
    assert!(
        err.contains("lo: not a CAN interface (link type 772"),
        "{err}"
    );
    assert!(!err.contains("retrying"), "{err}");
}

#[test]
fn replay_writes_to_standard_output_with_out_dash() {
    let d = tempfile::tempdir().unwrap();
    let log = step_steer_log(d.path());
    let file = d.path().join("out.log");
    let a = tool(&[
        "replay",
        "--log",
        log.to_str().unwrap(),
        "--out",
        file.to_str().unwrap(),
    ]);
    assert!(a.status.success(), "{}", stderr(&a));
    let b = tool(&["replay", "--log", log.to_str().unwrap(), "--out", "-"]);
    assert!(b.status.success(), "{}", stderr(&b));
    let written = std::fs::read(&file).unwrap();
    assert_eq!(written.iter().filter(|c| **c == b'\n').count(), 200);
    assert_eq!(b.stdout, written);
    assert!(
        stderr(&b).contains("200 SIDESLIP frames out"),
        "{}",
        stderr(&b)
    );
    // Identifiers are checked by the argument parser.
    let c = tool(&["capture", "--interface", "vcan0", "--ids", "0A0,12345"]);
    assert_eq!(c.status.code(), Some(2));
    assert!(
        stderr(&c).contains("`12345`: give 3 hex digits (standard) or 8 (extended)"),
        "{}",
        stderr(&c)
    );
}

/// An error's causes are printed once each: a missing file's OS error used to appear
/// twice ("No such file or directory (os error 2): No such file or directory (os error 2)").
#[test]
fn a_missing_file_names_its_cause_once() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("missing.log");
    for run in [
        crate::util::sideslip(&[
            "decode",
            "--dbc",
            "dbc/sideslip.dbc",
            "--log",
            log.to_str().unwrap(),
        ]),
        crate::util::sim(&[
            "--maneuver-file",
            log.to_str().unwrap(),
            "--log",
            "/dev/null",
        ]),
    ] {
        let err = run.code(1).stderr();
        assert_eq!(
            err.matches("No such file or directory").count(),
            1,
            "the cause once:\n{err}"
        );
        assert!(err.contains("missing.log"), "{err}");
    }
}

/// `output_id` and `grip_id` move the output messages to identifiers free on the car's
/// bus (the frames `replay` writes carry them); an output identifier that a DBC message
/// also has is a warning naming both and the key (that message is then not decoded);
/// one beyond 29 bits is a config error.
#[test]
fn output_ids_move_per_car_and_a_shared_id_is_a_warning() {
    let d = tempfile::tempdir().unwrap();
    let with = |keys: &str| {
        shipped_config_text().replace(
            "output_message = \"SIDESLIP\"",
            &format!("output_message = \"SIDESLIP\"\n{keys}"),
        )
    };
    let moved = write(
        d.path(),
        "moved.toml",
        &with("output_id = 0x3A0\ngrip_message = \"GRIP\"\ngrip_id = 0x3A1"),
    );
    let o = daemon(&["--check-config", &moved]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!stderr(&o).contains("warning"), "{}", stderr(&o));
    let log = step_steer_log(d.path());
    let o = tool(&[
        "replay",
        "--config",
        &moved,
        "--log",
        log.to_str().unwrap(),
        "--out",
        "-",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8(o.stdout).unwrap();
    let count = |id: &str| {
        out.lines()
            .filter(|l| l.contains(&format!(" {id}#")))
            .count()
    };
    assert!(
        count("3A0") > 150,
        "{} SIDESLIP frames at 0x3A0",
        count("3A0")
    );
    assert!(count("3A1") > 30, "{} GRIP frames at 0x3A1", count("3A1"));
    assert_eq!(count("2B0") + count("2B1"), 0, "nothing at the DBC's IDs");

    let shared = write(d.path(), "shared.toml", &with("output_id = 0x500"));
    let o = daemon(&["--check-config", &shared]);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("sideslipd: warning: ")
            && err.contains("output_message SIDESLIP is sent as 0x500, which ")
            && err.contains("defines as REF_SENSOR")
            && err.contains("set output_id"),
        "{err}"
    );

    let wide = write(d.path(), "wide.toml", &with("output_id = 0x20000000"));
    let o = daemon(&["--check-config", &wide]);
    assert_eq!(o.status.code(), Some(78), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("output_id = 0x20000000: 0x20000000 is beyond a 29-bit CAN identifier"),
        "{}",
        stderr(&o)
    );
}

/// A reader that goes away before the output (`sideslip eval --json | head -c0`) ends
/// the command quietly, exit 0: it panicked on the broken pipe before.
#[test]
fn a_closed_standard_output_is_no_panic() {
    let plots = tempfile::tempdir().unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_sideslip"))
        .args(["eval", "--paper", "--seeds", "1", "--json", "--plots"])
        .arg(plots.path())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    let err = stderr(&o);
    assert!(!err.contains("panicked"), "{err}");
    assert!(o.status.success(), "{:?}: {err}", o.status);
}
