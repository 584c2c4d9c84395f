//! Real SocketCAN: scenarios run on vcan0 in a qemu VM (or natively where the kernel has
//! vcan) through tests/vm/run.sh, with the binaries of this build: all of them in one
//! boot (tests/vm/all.sh, each on a new vcan0), each test checking its own. A VM that cannot boot
//! fails these tests. A test binary of its own, so that no other test's load runs beside
//! a TCG guest whose pacing is measured.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::{Mutex, OnceLock};

// The suite's helpers (the venv's Python among them), shared rather than copied.
#[path = "../suite/util.rs"]
#[macro_use]
mod util;
use util::python3;

/// One guest at a time: a second TCG guest on two cores would distort the pacing
/// measurements.
static GUEST: Mutex<()> = Mutex::new(());

/// The scenarios time the daemon and the simulator's pacing: an unoptimised build would
/// measure the build, not the code. Under plain `cargo test` they say so and skip;
/// with SIDESLIP_REQUIRE_SETUP=1 (tests/run.sh, CI) that is a failure.
fn optimised() -> bool {
    if !cfg!(debug_assertions) {
        return true;
    }
    assert!(
        std::env::var_os("SIDESLIP_REQUIRE_SETUP").is_none_or(|v| v != "1"),
        "the VM scenarios need release binaries: cargo test --release"
    );
    // Straight to stderr, past the test harness's capture, so the skip shows in the run.
    let _ = std::io::Write::write_all(
        &mut std::io::stderr(),
        b"\nskipped: the VM scenarios need release binaries (cargo test --release, tests/run.sh)\n",
    );
    false
}

/// The outputs of every scenario, from one run of the VM: per scenario a folder (its
/// `$OUT`), its output (`NAME.output`) and exit status (`NAME.rc`). Err: the VM's own
/// output, when it did not run them.
static RUNS: OnceLock<Result<PathBuf, String>> = OnceLock::new();

/// Boots the VM once for all of tests/vm/scenarios/ (one guest at a time: a second TCG
/// guest on two cores would distort the pacing measurements).
fn run_all_scenarios() -> Result<PathBuf, String> {
    let _guest = GUEST.lock().unwrap_or_else(|e| e.into_inner());
    let out = Path::new(env!("CARGO_TARGET_TMPDIR")).join("vm-scenarios");
    let _ = std::fs::remove_dir_all(&out);
    std::fs::create_dir_all(&out).map_err(|e| format!("{}: {e}", out.display()))?;
    let mut scenarios: Vec<PathBuf> = std::fs::read_dir("tests/vm/scenarios")
        .map_err(|e| format!("tests/vm/scenarios: {e}"))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "sh"))
        .collect();
    scenarios.sort();
    let bins = Path::new(env!("CARGO_BIN_EXE_sideslip")).parent().unwrap();
    let o = Command::new("bash")
        .env("SIDESLIP_BIN_DIR", bins)
        .args(["tests/vm/run.sh", "--out"])
        .arg(&out)
        .arg("tests/vm/all.sh")
        .args(&scenarios)
        .output()
        .map_err(|e| format!("bash tests/vm/run.sh: {e}"))?;
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    eprintln!("{text}");
    if o.status.success() {
        Ok(out)
    } else {
        Err(text)
    }
}

/// What `scenario` wrote to `$OUT`, and its output; fails the test if it failed.
fn run_vm(scenario: &str) -> (PathBuf, String) {
    let runs = match RUNS.get_or_init(run_all_scenarios) {
        Ok(dir) => dir,
        Err(text) => panic!("the VM did not run the scenarios:\n{text}"),
    };
    let read = |ext: &str| std::fs::read_to_string(runs.join(format!("{scenario}.{ext}")));
    let text = read("output").unwrap_or_else(|e| panic!("{scenario}: no output ({e})"));
    let rc = read("rc").unwrap_or_else(|e| panic!("{scenario}: no exit status ({e})"));
    eprintln!("{text}");
    assert_eq!(rc.trim(), "0", "{scenario} failed in the VM:\n{text}");
    (runs.join(scenario), text)
}

/// `sideslip replay` of the input frames of `bus` (with `args`) into `out`: the
/// payloads of the SIDESLIP frames it writes.
fn replayed_payloads(bus: &Path, args: &[&str], out: &Path) -> Vec<Vec<u8>> {
    let o = Command::new(env!("CARGO_BIN_EXE_sideslip"))
        .arg("replay")
        .args(args)
        .arg("--log")
        .arg(bus)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut r = sideslip::logs::candump::LogReader::open(out).unwrap();
    let mut again = Vec::new();
    while let Some(f) = r.next_frame().unwrap() {
        again.push(f.frame.data().to_vec());
    }
    again
}

/// The `ID#DATA` field of every frame line.
fn frames(path: &Path) -> Vec<String> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .filter(|l| l.starts_with('('))
        .map(|l| l.split_whitespace().nth(2).unwrap().to_owned())
        .collect()
}

fn timestamps(path: &Path) -> Vec<f64> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .filter(|l| l.starts_with('('))
        .map(|l| l[1..l.find(')').unwrap()].parse().unwrap())
        .collect()
}

/// Decoded signals of every frame, without timestamps (`sideslip decode`).
fn decoded(path: &Path) -> Vec<serde_json::Value> {
    let o = Command::new(env!("CARGO_BIN_EXE_sideslip"))
        .args(["decode", "--dbc", "dbc/sideslip.dbc", "--log"])
        .arg(path)
        .output()
        .unwrap();
    assert!(o.status.success());
    String::from_utf8_lossy(&o.stdout)
        .lines()
        .map(|l| {
            let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
            v.as_object_mut().unwrap().remove("t");
            v
        })
        .collect()
}

#[test]
fn canplayer_replays_our_log_frame_for_frame() {
    if !optimised() {
        return;
    }
    let (out, _) = run_vm("canplayer_roundtrip");
    let sent = frames(&out.join("sim.log"));
    let got = frames(&out.join("capture.log"));
    // 3 s at 500 frames/s from t = 0, less the 4 still in flight (latency) at the end.
    assert_eq!(sent.len(), 1497);
    assert_eq!(
        got, sent,
        "candump -L did not capture exactly what canplayer replayed"
    );
}

#[test]
fn live_simulator_matches_its_offline_log() {
    if !optimised() {
        return;
    }
    let (out, text) = run_vm("live_vs_log");
    let capture = out.join("capture.log");
    assert_eq!(
        decoded(&capture),
        decoded(&out.join("offline.log")),
        "live frames differ from the offline run"
    );
    assert_eq!(
        frames(&capture),
        frames(&out.join("live.log")),
        "--log does not hold what was sent"
    );
    let ts = timestamps(&capture);
    let span = ts.last().unwrap() - ts.first().unwrap();
    assert!(
        (span - 8.0).abs() / 8.0 < 0.02,
        "capture spans {span:.4} s for 8 s simulated"
    );
    let line = text
        .lines()
        .find(|l| l.contains("pacing error"))
        .expect("pacing report");
    eprintln!("VM (TCG) live pacing: {line}\ncapture span {span:.4} s");
}

#[test]
fn live_simulator_survives_interface_down_and_deletion() {
    if !optimised() {
        return;
    }
    let (out, text) = run_vm("interface_faults");
    assert!(text.contains("simulator exit 0"), "{text}");
    let warnings = text.matches("frames not sent").count();
    assert!(
        warnings >= 2,
        "expected a warning for each outage (down, deleted):\n{text}"
    );
    assert!(text.matches("sending again").count() >= 2, "{text}");
    let report = text
        .lines()
        .find(|l| l.starts_with("sent "))
        .expect("report line");
    let unsent: u64 = report
        .split('(')
        .nth(1)
        .unwrap()
        .split_whitespace()
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!(
        unsent > 500,
        "about 4 s of 500 frames/s should be lost: {report}"
    );
    let after = frames(&out.join("after.log"));
    assert!(
        after.len() > 500,
        "frames after the interface was re-created: {}",
        after.len()
    );
}

#[test]
fn capture_filters_in_the_kernel_stamps_frames_and_survives_the_interface() {
    if !optimised() {
        return;
    }
    let (out, text) = run_vm("capture");
    let got = frames(&out.join("capture.log"));
    assert_eq!(
        got,
        ["0A0#0102", "130#04", "12345678#05", "0A0#07", "130#08"],
        "{text}"
    );
    assert!(text.contains("interface restored 2 times"), "{text}");
    // Kernel receive stamps: the same instants candump saw (before the interface went away).
    let ours = timestamps(&out.join("capture.log"));
    let theirs: Vec<f64> = {
        let all = std::fs::read_to_string(out.join("candump.log")).unwrap();
        all.lines()
            .filter(|l| {
                ["0A0#0102", "130#04", "12345678#05"]
                    .iter()
                    .any(|f| l.ends_with(f))
            })
            .map(|l| l[1..l.find(')').unwrap()].parse().unwrap())
            .collect()
    };
    assert_eq!(theirs.len(), 3);
    for (a, b) in ours.iter().zip(&theirs) {
        assert!((a - b).abs() < 1e-3, "capture stamp {a} vs candump {b}");
    }
    // The ASC, BLF and MF4 captures ran beside it: converted back to candump, their
    // frames are the same, and their stamps the same kernel instants (each socket has
    // its own stamp of a frame: within 1 ms).
    for f in ["capture.asc", "capture.blf", "capture.mf4"] {
        let back = out.join(format!("{f}.log"));
        let o = Command::new(env!("CARGO_BIN_EXE_sideslip"))
            .arg("convert")
            .arg(out.join(f))
            .arg(&back)
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "{f}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        assert_eq!(frames(&back), got, "{f}");
        for (a, b) in timestamps(&back).iter().zip(&ours) {
            assert!((a - b).abs() < 1e-3, "{f}: stamp {a} vs {b}");
        }
    }
    assert_eq!(
        text.matches("interface restored 2 times").count(),
        4,
        "{text}"
    );
}

/// Live β against the truth CSV of the same run: SIDESLIP frame k answers IMU frame k,
/// sent at simulated time 5 ms + k·10 ms (config/sensors.toml); truth is at 100 Hz.
fn live_rmse(betas: &[f64], truth_csv: &Path) -> (f64, usize) {
    let mut r = csv::Reader::from_path(truth_csv).unwrap();
    let h = r.headers().unwrap().clone();
    let (ti, bi) = (
        h.iter().position(|c| c == "t").unwrap(),
        h.iter().position(|c| c == "beta_deg").unwrap(),
    );
    let rows: Vec<(f64, f64)> = r
        .records()
        .map(|rec| {
            let rec = rec.unwrap();
            (rec[ti].parse().unwrap(), rec[bi].parse().unwrap())
        })
        .collect();
    let (mut s2, mut n) = (0.0, 0);
    for (k, b) in betas.iter().enumerate() {
        let t = 0.005 + 0.01 * k as f64;
        let i = (t / 0.01).floor() as usize;
        if t < sideslip::eval::WARM_UP_S || i + 1 >= rows.len() {
            continue;
        }
        let w = (t - rows[i].0) / (rows[i + 1].0 - rows[i].0);
        let truth = rows[i].1 + w * (rows[i + 1].1 - rows[i].1);
        s2 += (b - truth).powi(2);
        n += 1;
    }
    ((s2 / n as f64).sqrt(), n)
}

#[test]
fn daemon_estimates_live_reloads_safely_and_its_output_replays_exactly() {
    if !optimised() {
        return;
    }
    use sideslip::logs::candump::LogReader;
    let (out, text) = run_vm("daemon_live");
    assert!(
        text.contains("daemon exit 0"),
        "SIGTERM must exit 0:\n{text}"
    );
    assert!(
        text.contains("reload rejected; keeping the running config"),
        "{text}"
    );
    assert!(
        text.contains("bus reopened with the new filters"),
        "the reload that moved the IMU did not reopen the bus:\n{text}"
    );
    assert!(text.contains("stats"), "no stats line:\n{text}");
    // Resources over the 8 s run at the real rate, measured in the TCG guest (an
    // emulated CPU, several times slower than the host's).
    let res = std::fs::read_to_string(out.join("resources.txt")).unwrap();
    let field = |name: &str| -> Vec<f64> {
        res.lines()
            .find(|l| l.starts_with(name))
            .unwrap_or_else(|| panic!("no {name} in {res}"))
            .split_whitespace()
            .filter_map(|w| w.parse().ok())
            .collect()
    };
    let (ticks, wall) = (field("cpu_ticks")[0], field("cpu_ticks"));
    let cpu = ticks / 100.0 / (wall[2] - wall[1]);
    let (rss, hwm) = (field("VmRSS")[0], field("VmHWM")[0]);
    eprintln!(
        "sideslipd at 100 Hz in the VM: {:.2} % of a core ({ticks} ticks in {:.2} s), RSS {rss} kB, peak {hwm} kB",
        cpu * 100.0,
        wall[2] - wall[1]
    );
    assert!(hwm > 0.0 && wall[2] - wall[1] > 7.0, "{res}");
    // The Prometheus endpoint (metrics_listen in the scenario's config) served the
    // lane change's counts: 800 estimates, one per IMU frame.
    let metrics = std::fs::read_to_string(out.join("metrics.txt")).expect("metrics scraped");
    for line in [
        "sideslipd_estimates_total 800",
        "sideslipd_frames_sent_total 800",
        "sideslipd_frames_received_total{id=\"0x130\"} 800",
        "sideslipd_latency_us_count 800",
    ] {
        assert!(metrics.contains(line), "no `{line}` in\n{metrics}");
    }
    let bus = out.join("bus.log");
    // The emulation factor: the same five replays natively, timed the same way.
    let guest = field("replay_wall_s");
    let started = std::time::Instant::now();
    for _ in 0..5 {
        let st = Command::new(env!("CARGO_BIN_EXE_sideslip"))
            .args(["replay", "--log"])
            .arg(&bus)
            .args(["--out", "/dev/null"])
            .output()
            .unwrap();
        assert!(st.status.success());
    }
    let factor = (guest[1] - guest[0]) / started.elapsed().as_secs_f64();
    let latency: Vec<(f64, f64)> = text
        .lines()
        .filter(|l| l.contains(" stats ") && !l.contains("estimates=0 "))
        .filter_map(|l| {
            let v = |k: &str| l.split(k).nth(1)?.split_whitespace().next()?.parse().ok();
            Some((v("latency_p50_us=")?, v("latency_p99_us=")?))
        })
        .collect();
    eprintln!(
        "emulation factor (5 x sideslip replay, guest/host): {factor:.1}x; latency in the guest p50/p99 per stats line: {latency:?} us; scaled to the host: CPU {:.3} %, worst p99 {:.1} us",
        cpu * 100.0 / factor,
        latency.iter().map(|l| l.1).fold(0.0, f64::max) / factor
    );
    assert!(!latency.is_empty(), "no latency in the stats lines");
    let mut inputs = 0;
    let mut moved_imu = 0;
    let mut captured = Vec::new();
    let mut r = LogReader::open(&bus).unwrap();
    while let Some(f) = r.next_frame().unwrap() {
        match f.frame.id().raw() {
            0x2B0 => captured.push(f.frame.data().to_vec()),
            0x131 => {
                moved_imu += 1;
                inputs += 1
            }
            _ => inputs += 1,
        }
    }
    // 8 s single lane change + 3 s step steer, and 3 s more after the reload that moved
    // the IMU: IMU frames sampled at 5 ms + k·10 ms, on the bus 5 ms later; of the other
    // messages the last samples are still in flight (latency) when a run ends.
    assert_eq!(moved_imu, 300);
    assert_eq!(
        captured.len(),
        800 + 300 + 300,
        "one SIDESLIP frame per IMU frame, also on the IMU's new ID"
    );
    assert_eq!(inputs, 3997 + 1497 + 1497);
    // Up to the reload the bus log replays with the shipped DBC; after it the IMU is at
    // 0x131, which the shipped DBC does not map.
    let captured = &captured[..1100];
    // The same input frames through `sideslip replay`: the same payloads, byte for byte.
    let again = replayed_payloads(&bus, &[], &out.join("replayed.log"));
    assert_eq!(again.len(), captured.len());
    let differing = captured.iter().zip(&again).filter(|(a, b)| a != b).count();
    assert_eq!(
        differing, 0,
        "{differing} SIDESLIP payloads differ from the replay"
    );
    // cantools decodes our frames; its BETA gives the live RMSE of the lane change.
    let side = out.join("sideslip-only.log");
    let text_log = std::fs::read_to_string(&bus).unwrap();
    std::fs::write(
        &side,
        text_log
            .lines()
            .filter(|l| l.contains(" 2B0#"))
            .map(|l| format!("{l}\n"))
            .collect::<String>(),
    )
    .unwrap();
    let e2e = python3()
        .args(["tests/cantools/check_e2e.py", "dbc/sideslip.dbc"])
        .arg(&side)
        .output()
        .unwrap();
    assert!(
        e2e.status.success(),
        "{}",
        String::from_utf8_lossy(&e2e.stdout)
    );
    let o = python3()
        .args(["tests/cantools/sideslip_frames.py", "dbc/sideslip.dbc"])
        .arg(&side)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rows: Vec<Vec<f64>> = String::from_utf8_lossy(&o.stdout)
        .lines()
        .map(|l| l.split_whitespace().map(|v| v.parse().unwrap()).collect())
        .collect();
    // (check_e2e.py above checked the COUNTER of all 1,400: it goes on across the
    // reload that rebuilt the pipeline.)
    assert_eq!(rows.len(), 1400);
    let after_reload = &rows[1100..];
    let first_valid = after_reload
        .iter()
        .position(|r| r[2] == 1.0)
        .expect("VALID after the reload");
    eprintln!("after the reload that moved the IMU: first VALID at #{first_valid} of 300");
    assert!(after_reload[first_valid..].iter().all(|r| r[2] == 1.0));
    let betas: Vec<f64> = rows[..800].iter().map(|r| r[0]).collect();
    let valid = rows[..800].iter().filter(|r| r[2] == 1.0).count();
    let (live, n) = live_rmse(&betas, &out.join("truth.csv"));
    let case = sideslip::eval::paper_cases().remove(0);
    assert_eq!(case.maneuver, "single-lane-change");
    let model = sideslip::estimator::Model::load(Path::new("models/default.json")).unwrap();
    let db = sideslip::can::Database::load("dbc/sideslip.dbc").unwrap();
    let params = sideslip::vehicle::VehicleParams::default_sedan();
    let map = sideslip::signals::SignalMap::sideslip_dbc(params.steering_ratio);
    let est = sideslip::eval::Estimator {
        car: None,
        model: &model,
        map: &map,
        db: &db,
        fusion: &sideslip::estimator::FusionConfig::default(),
    };
    let (offline, _) = sideslip::eval::run_case(&case, est, &params, None, 1).unwrap();
    eprintln!(
        "live RMSE {live:.4} deg over {n} frames ({valid} of 800 VALID) vs offline eval {:.4} deg",
        offline.rmse_deg[0]
    );
    assert!(
        (live - offline.rmse_deg[0]).abs() <= 0.1 * offline.rmse_deg[0],
        "live {live} vs offline {}",
        offline.rmse_deg[0]
    );
}

#[test]
fn daemon_survives_bus_trouble_silenced_and_corrupt_inputs_and_a_flood() {
    if !optimised() {
        return;
    }
    use sideslip::estimator::pipeline::status;
    use sideslip::logs::candump::LogReader;
    let (out, text) = run_vm("daemon_faults");
    assert!(text.contains("daemon exit 0"), "{text}");
    assert!(text.matches("interface lost").count() >= 2, "{text}");
    // (time s, id, payload) of everything captured.
    let mut all = Vec::new();
    let mut r = LogReader::open(out.join("bus.log")).unwrap();
    while let Some(f) = r.next_frame().unwrap() {
        all.push((
            f.timestamp.as_secs_f64(),
            f.frame.id().raw(),
            f.frame.data().to_vec(),
        ));
    }
    // Markers: 7F0#0m before the flood, 7F0#A50m from its end on: one random flood
    // frame in about a hundred runs is a 7F0#0m, one in tens of thousands a 7F0#A50m.
    let marker = |m: u8| {
        let want = if m <= 2 { vec![m] } else { vec![0xA5, m] };
        all.iter()
            .position(|(_, id, d)| *id == 0x7F0 && d[..] == want[..])
            .unwrap_or_else(|| panic!("marker {m} not captured"))
    };
    let (b, c, end) = (marker(1), marker(2), marker(3));
    let is_input = |id: u32| [0x0A0, 0x0C0, 0x130, 0x1A1, 0x1A2].contains(&id);
    let out_frames = |range: std::ops::Range<usize>| -> Vec<(f64, bool, u8)> {
        all[range]
            .iter()
            // (the flood of phase C may also hit ID 2B0, with any length)
            .filter(|(_, id, d)| *id == 0x2B0 && d.len() == 8)
            .map(|(t, _, d)| (*t, d[3] & 0x10 != 0, d[4]))
            .collect()
    };
    // A: two gaps in the inputs (down, deleted); no output during them; after each, the
    // first estimate is flagged stale and VALID is back within 1 s of inputs returning.
    let a: Vec<&(f64, u32, Vec<u8>)> = all[..b].iter().filter(|(_, id, _)| is_input(*id)).collect();
    let gaps: Vec<(f64, f64)> = a
        .windows(2)
        .filter(|w| w[1].0 - w[0].0 > 1.0)
        .map(|w| (w[0].0, w[1].0))
        .collect();
    assert_eq!(
        gaps.len(),
        2,
        "expected the down and the delete gaps: {gaps:?}"
    );
    let outs = out_frames(0..b);
    for (from, to) in &gaps {
        // The capture reopens the interface on its own timer, so it may come back between
        // an input and the daemon's answer to it: that answer is then captured just
        // before the first captured input (within one 10 ms period). Anything earlier is
        // output without inputs.
        let during: Vec<f64> = outs
            .iter()
            .map(|(t, _, _)| *t)
            .filter(|t| *t > from + 0.05 && *t < to - 0.02)
            .collect();
        assert!(
            during.is_empty(),
            "output during the gap {from}..{to}: {during:?}"
        );
        let after: Vec<_> = outs.iter().filter(|(t, _, _)| t >= to).collect();
        assert!(
            !after[0].1 && after[0].2 & status::STALE != 0,
            "first estimate after the gap: {:?}",
            after[0]
        );
        let back = after
            .iter()
            .find(|(_, valid, _)| *valid)
            .expect("VALID again");
        eprintln!(
            "gap of {:.2} s: VALID again {:.3} s after inputs returned",
            to - from,
            back.0 - to
        );
        assert!(
            back.0 - to <= 1.0,
            "VALID only {:.3} s after inputs returned",
            back.0 - to
        );
    }
    // B: INVERTER_RR silent 2..3 s into the log: STALE within its 50 ms timeout (plus one
    // IMU period); corrupted IMU CRCs 4..5 s: INTEGRITY on every estimate there.
    let t0 = all[b..c].iter().find(|(_, id, _)| is_input(*id)).unwrap().0;
    let outs = out_frames(b..c);
    let first_stale = outs
        .iter()
        .find(|(t, _, s)| *t > t0 + 1.99 && s & status::STALE != 0)
        .expect("stale after silencing");
    eprintln!(
        "INVERTER_RR silenced: STALE after {:.1} ms",
        (first_stale.0 - t0 - 2.0) * 1e3
    );
    assert!(
        first_stale.0 - (t0 + 2.0) <= 0.065,
        "STALE after {:.3} s",
        first_stale.0 - t0 - 2.0
    );
    assert!(
        outs.iter()
            .filter(|(t, _, _)| *t > t0 + 2.1 && *t < t0 + 2.95)
            .all(|(_, valid, s)| !valid && s & status::STALE != 0)
    );
    let corrupt: Vec<_> = outs
        .iter()
        .filter(|(t, _, _)| *t > t0 + 4.02 && *t < t0 + 4.98)
        .collect();
    assert!(
        corrupt.len() > 80,
        "{} estimates in the corrupt window",
        corrupt.len()
    );
    assert!(corrupt.iter().all(|(_, _, s)| s & status::INTEGRITY != 0));
    let clean: Vec<_> = outs.iter().filter(|(t, _, _)| *t > t0 + 5.3).collect();
    assert!(
        clean.iter().any(|(_, valid, s)| *valid && *s == 0),
        "VALID after the corruption ends"
    );
    // C: flood of random frames: estimates keep coming, the daemon counts the junk.
    let flood = all[c..end]
        .iter()
        .filter(|(_, id, _)| !is_input(*id) && *id != 0x2B0)
        .count();
    let outs = out_frames(c..end);
    eprintln!(
        "flood: {flood} other frames captured, {} estimates",
        outs.len()
    );
    // The capture itself cannot keep up with cangen under TCG (its socket overflows), so
    // this is a sample of the 50,000; the daemon's counts below show what reached it.
    assert!(flood > 1_000, "flood too small: {flood}");
    assert!(
        outs.len() > 250,
        "only {} estimates during the flood",
        outs.len()
    );
    // D: error frames (error-passive, bus-off, restarted): one warning for the episode,
    // one line summing it up when frames flow again, VALID within 1 s of the inputs.
    let (d, e, f) = (marker(4), marker(5), marker(6));
    let warned: Vec<&str> = text
        .lines()
        .filter(|l| l.contains("WARN") && l.contains("bus fault"))
        .collect();
    assert_eq!(warned.len(), 1, "one warning per episode: {warned:?}");
    let over = text
        .lines()
        .find(|l| l.contains("bus fault episode over"))
        .expect("episode summed up");
    eprintln!("{}\n{over}", warned[0]);
    for want in ["error_frames=5", "ErrorPassive", "BusOff", "Restarted"] {
        assert!(over.contains(want), "no {want} in {over}");
    }
    let first_in = all[d..e].iter().find(|(_, id, _)| is_input(*id)).unwrap().0;
    let back = out_frames(d..e)
        .into_iter()
        .find(|(_, valid, _)| *valid)
        .expect("VALID after the bus fault");
    eprintln!(
        "after bus-off: VALID {:.3} s after inputs returned",
        back.0 - first_in
    );
    assert!(back.0 - first_in <= 1.0);
    // E: inputs at ten times their rate: every IMU frame still gets its estimate.
    let imu = all[e..f].iter().filter(|(_, id, _)| *id == 0x130).count();
    let outs = out_frames(e..f).len();
    eprintln!("10x burst: {imu} IMU frames, {outs} estimates");
    // The guest's emulated CPU is the limit here (5,000 frames/s into one TCG core),
    // not the daemon: the bound is 85 %, and docs/TESTING.md quotes it with what was measured.
    assert!(
        imu == 500 && outs as f64 >= 0.85 * imu as f64,
        "10x burst: {imu} IMU frames, {outs} estimates"
    );
    // F: the receive stamps stepped back 1 h and forward 2 h: the daemon re-bases its
    // clock, and every estimate after each step is VALID.
    let (back_step, fwd_step, f_end) = (marker(7), marker(8), marker(9));
    for (what, range) in [("back", back_step..fwd_step), ("forward", fwd_step..f_end)] {
        let outs = out_frames(range);
        assert!(
            outs.len() > 100,
            "{} estimates after the step {what}",
            outs.len()
        );
        let k = outs
            .iter()
            .position(|(_, valid, _)| *valid)
            .expect("VALID after the step");
        let invalid = outs.iter().filter(|(_, valid, _)| !valid).count();
        eprintln!(
            "clock stepped {what}: {} estimates, first VALID is #{k}, {invalid} not VALID",
            outs.len()
        );
        assert_eq!(
            (k, invalid),
            (0, 0),
            "after the step {what}: first VALID #{k}, {invalid} not VALID"
        );
    }
    let stopped = text
        .lines()
        .find(|l| l.contains(" stopped "))
        .expect("final counts");
    let steps: u64 = stopped
        .split("clock_steps=")
        .nth(1)
        .and_then(|s| s.split_whitespace().next())
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("no clock_steps in {stopped}"));
    assert!(steps >= 2, "clock_steps={steps}: both steps must be seen");
    eprintln!("{stopped}");
    // Unrelated IDs never reach the daemon (kernel filters: the markers, the flood's
    // other IDs): only the five inputs are in its per-ID counts, none ignored. Flood
    // frames that hit a mapped ID with a wrong length or CRC, and phase B's corrupt
    // CRCs, are counted.
    let per_id = stopped
        .split(" frames=")
        .nth(1)
        .expect("per-ID counts in the stopped line");
    let ids: Vec<&str> = per_id
        .split_whitespace()
        .take_while(|e| !e.contains('='))
        .map(|e| e.split(':').next().unwrap())
        .collect();
    assert_eq!(ids, ["0A0", "0C0", "130", "1A1", "1A2"], "{stopped}");
    assert!(stopped.contains(" ignored=0 "), "{stopped}");
    for field in ["wrong_length=", "crc_errors="] {
        let n: u64 = stopped
            .split(field)
            .nth(1)
            .and_then(|s| s.split_whitespace().next())
            .and_then(|s| s.parse().ok())
            .unwrap_or_else(|| panic!("no {field} in {stopped}"));
        assert!(
            n > 0,
            "{field}{n}: the flood and the corrupt CRCs must be counted"
        );
    }
}

#[test]
fn a_can_fd_car_runs_end_to_end_on_vcan0() {
    if !optimised() {
        return;
    }
    use sideslip::logs::candump::LogReader;
    let (out, text) = run_vm("daemon_canfd");
    assert!(
        text.contains("mtu 72"),
        "vcan0 is not a CAN FD interface:\n{text}"
    );
    assert!(text.contains("daemon exit 0"), "{text}");
    let bus = out.join("bus.log");
    let log = std::fs::read_to_string(&bus).unwrap();
    // The car's CAN FD frames on the wire, as candump shows them.
    for (id, len) in [("04A", 32), ("0A0", 24), ("125", 16)] {
        let line = log
            .lines()
            .find(|l| l.contains(&format!(" {id}##")))
            .unwrap_or_else(|| panic!("no CAN FD frame {id} in the capture"));
        let data = line.split("##").nth(1).unwrap();
        assert_eq!(data.len(), 1 + 2 * len, "{line}");
    }
    let (mut captured, mut imu) = (Vec::new(), 0);
    let mut r = LogReader::open(&bus).unwrap();
    while let Some(f) = r.next_frame().unwrap() {
        match f.frame.id().raw() {
            0x2B0 => captured.push(f.frame.data().to_vec()),
            0x04A => imu += 1,
            _ => {}
        }
    }
    assert_eq!(imu, 800);
    assert_eq!(captured.len(), 800, "one SIDESLIP frame per IMU frame");
    // The daemon read every frame: no CRC or counter error on the car's profile, and the
    // same inputs through `sideslip replay --config` give its very frames.
    assert!(
        text.contains("crc_errors=0") && text.contains("counter_errors=0"),
        "{text}"
    );
    let again = replayed_payloads(
        &bus,
        &["--config", "config/cars/hyundai-egmp/profile.toml"],
        &out.join("replayed.log"),
    );
    assert_eq!(again.len(), captured.len());
    let differing = captured.iter().zip(&again).filter(|(a, b)| a != b).count();
    eprintln!(
        "CAN FD car in the VM: {} estimates, {differing} differ from the replay",
        captured.len()
    );
    assert_eq!(differing, 0, "the daemon's frames differ from the replay's");
    let valid = captured.iter().filter(|d| d[3] & 0x10 != 0).count();
    assert!(valid > 700, "VALID on {valid} of 800");
}

/// The `arch` package built by packaging/build.sh (tests/run.sh builds it before the
/// suite). Without it, plain `cargo test` says so and skips; with
/// SIDESLIP_REQUIRE_SETUP=1 (tests/run.sh, CI) that is a failure.
fn package(arch: &str) -> Option<PathBuf> {
    let deb = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!(
        "target/debian/sideslip_{}-1_{arch}.deb",
        env!("CARGO_PKG_VERSION")
    ));
    if deb.is_file() {
        return Some(deb);
    }
    assert!(
        std::env::var_os("SIDESLIP_REQUIRE_SETUP").is_none_or(|v| v != "1"),
        "no {}: packaging/build.sh {arch} (tests/run.sh) builds it",
        deb.display()
    );
    let _ = std::io::Write::write_all(
        &mut std::io::stderr(),
        format!("\nskipped: the {arch} package scenario needs bash packaging/build.sh {arch}\n")
            .as_bytes(),
    );
    None
}

/// cantools' BETA, BETA_SIGMA, VALID and STATUS of every SIDESLIP frame of a log.
fn sideslip_rows(log: &Path) -> Vec<[f64; 4]> {
    let o = python3()
        .args(["tests/cantools/sideslip_frames.py", "dbc/sideslip.dbc"])
        .arg(log)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout)
        .lines()
        .map(|l| {
            let v: Vec<f64> = l.split_whitespace().map(|v| v.parse().unwrap()).collect();
            [v[0], v[1], v[2], v[3]]
        })
        .collect()
}

/// The `arch` package booted with vcan (`uname -m` says `machine`): its conffile
/// pointed at vcan0 passes --check-config, its sideslipd estimates what its sideslip-sim
/// sends, and the x86 replay of the captured input gives the same frames to the last
/// digit of BETA; SIGTERM exits 0.
fn installed_package_matches_the_x86_replay(arch: &str, machine: &str) {
    if !optimised() {
        return;
    }
    let Some(deb) = package(arch) else { return };
    let out = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("vm-{arch}-package"));
    let _ = std::fs::remove_dir_all(&out);
    std::fs::create_dir_all(&out).unwrap();
    let o = {
        let _guest = GUEST.lock().unwrap_or_else(|e| e.into_inner());
        Command::new("bash")
            .env("SIDESLIP_VM_ARCH", arch)
            .env("SIDESLIP_VM_DEB", &deb)
            // Never the host's own vcan: the package's files must be at /.
            .env("SIDESLIP_VM", "qemu")
            .args(["tests/vm/run.sh", "--out"])
            .arg(&out)
            .arg("tests/vm/package/installed.sh")
            .output()
            .unwrap()
    };
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    eprintln!("{text}");
    assert!(
        o.status.success(),
        "the {arch} package scenario failed:\n{text}"
    );
    assert!(
        text.lines().any(|l| l == machine),
        "not an {machine} guest:\n{text}"
    );
    assert!(
        text.contains("/etc/sideslip/sideslipd.toml: ok (interface vcan0, model /usr/share/sideslip/models/default.json"),
        "{text}"
    );
    assert!(
        text.contains("daemon exit 0"),
        "SIGTERM must exit 0:\n{text}"
    );
    // amd64: the guest has man-db (run.sh); the installed page is the daemon's.
    if arch == "amd64" {
        assert!(text.contains("man sideslipd exit 0"), "{text}");
        let page = std::fs::read_to_string(out.join("man.txt")).unwrap();
        for want in ["sideslipd(8)", "--check-config", "SIGHUP"] {
            assert!(page.contains(want), "man sideslipd lacks {want}:\n{page}");
        }
    }
    let (same, beta, sigma, valid) = compare_with_x86_replay(&out.join("bus.log"), arch);
    let res = std::fs::read_to_string(out.join("resources.txt")).unwrap();
    eprintln!(
        "{arch} package in the VM (TCG): 800 frames, {same} identical to the x86 replay, max |dBETA| {beta:.3} deg, max |dBETA_SIGMA| {sigma:.3} deg, VALID on {valid}; {}",
        res.replace('\n', "; ")
    );
}

/// The SIDESLIP frames of `bus` against the x86 build's replay of its input frames with
/// the source tree's bench config (the conffile is that config on can0 with absolute
/// paths: tests/suite/packaging.rs): the same count (800), VALID and STATUS equal, BETA
/// and BETA_SIGMA each within its LSB. Returns how many frames are identical, the largest BETA and
/// BETA_SIGMA differences and the VALID count.
fn compare_with_x86_replay(bus: &Path, arch: &str) -> (usize, f64, f64, usize) {
    let replayed = bus.with_file_name("replayed.log");
    let o = Command::new(env!("CARGO_BIN_EXE_sideslip"))
        .args(["replay", "--config", "config/sideslipd.toml", "--log"])
        .arg(bus)
        .arg("--out")
        .arg(&replayed)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (live, x86) = (sideslip_rows(bus), sideslip_rows(&replayed));
    assert_eq!(
        live.len(),
        800,
        "one SIDESLIP frame per IMU frame of the 8 s lane change"
    );
    assert_eq!(
        live.len(),
        x86.len(),
        "the {arch} daemon and the x86 replay sent other counts"
    );
    let (mut beta, mut sigma, mut same) = (0.0f64, 0.0f64, 0);
    for (i, (a, x)) in live.iter().zip(&x86).enumerate() {
        assert_eq!(
            (a[2], a[3]),
            (x[2], x[3]),
            "frame {i}: VALID, STATUS differ: {arch} {a:?}, x86 {x:?}"
        );
        beta = beta.max((a[0] - x[0]).abs());
        sigma = sigma.max((a[1] - x[1]).abs());
        same += usize::from(a == x);
    }
    // One LSB of each (dbc/sideslip.dbc, SIDESLIP: BETA 0.005 deg, BETA_SIGMA 0.01 deg),
    // with the float's slack: the published sigma is part of the estimate too.
    let (beta_lsb, sigma_lsb) = (0.005, 0.01);
    assert!(
        beta <= beta_lsb + 1e-9,
        "BETA differs by {beta} deg, more than 1 LSB ({beta_lsb} deg)"
    );
    assert!(
        sigma <= sigma_lsb + 1e-9,
        "BETA_SIGMA differs by {sigma} deg, more than 1 LSB ({sigma_lsb} deg)"
    );
    let valid = live.iter().filter(|r| r[2] == 1.0).count();
    (same, beta, sigma, valid)
}

/// The arm64 package on an emulated ARM board: Debian's arm64 kernel on
/// qemu-system-aarch64 -M virt, a Cortex-A53 under TCG.
#[test]
fn arm64_package_on_an_arm_board_matches_the_x86_replay() {
    installed_package_matches_the_x86_replay("arm64", "aarch64");
}

/// The amd64 package the same way, in the x86 VM.
#[test]
fn amd64_package_in_the_x86_vm_matches_the_replay() {
    installed_package_matches_the_x86_replay("amd64", "x86_64");
}
