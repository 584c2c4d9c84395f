//! The daemon's loop in-process, on a memory bus under tokio's paused clock: outputs
//! equal to `sideslip replay`'s, reloads on a real SIGHUP (new IDs reopen the bus with
//! new filters; the output counter goes on; an unchanged pipeline keeps its state), a
//! real SIGTERM, stale inputs, dropouts, clock steps, bus events, and the interface
//! waited for or refused. The VM tests (tests/vm/main.rs) run the same loop on real vcan0.

use std::path::{Path, PathBuf};
use std::time::Duration;

use sideslip::bus::memory::{self, Link, MemoryTap};
use sideslip::bus::{BusEvent, BusFault, OpenError};
use sideslip::can::{CanId, Database, Frame, Timestamp};
use sideslip::daemon::stats::Reloads;
use sideslip::daemon::{Control, Loaded, RunStats, control, serve};
use sideslip::estimator::pipeline::status;
use sideslip::estimator::{Model, Pipeline};
use sideslip::logs::candump::{LogReader, LogWriter};
use sideslip::signals::SignalMap;
use sideslip::sim::{MemorySink, Scenario};
use sideslip::tools::replay::replay;
use sideslip::vehicle::VehicleParams;
use tokio::time::Instant;

const IMU: u32 = 0x130;
const WHEELS: u32 = 0x0A0;
const INVERTER_RR: u32 = 0x1A2;

fn drive(maneuver: &str, seconds: f64) -> Vec<(i64, Frame)> {
    let mut sc = Scenario::named(maneuver);
    sc.duration_s = Some(seconds);
    let mut sink = MemorySink::default();
    sc.build().unwrap().run(&mut sink).unwrap();
    sink.frames.into_iter().map(|(t, f)| (t.0, f)).collect()
}

/// The shipped bench config, with its paths made absolute into a temp folder (so a test
/// can edit the DBC and the config and reload them).
struct Setup {
    dir: tempfile::TempDir,
    config: PathBuf,
    dbc: PathBuf,
}

fn setup(edit: impl Fn(String) -> String) -> Setup {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = tempfile::tempdir().unwrap();
    let dbc = dir.path().join("car.dbc");
    std::fs::copy(root.join("dbc/sideslip.dbc"), &dbc).unwrap();
    let text = std::fs::read_to_string(root.join("config/sideslipd.toml"))
        .unwrap()
        .replace("dbc = \"../dbc/sideslip.dbc\"", &format!("dbc = {:?}", dbc))
        .replace(
            "model = \"../models/default.json\"",
            &format!("model = {:?}", root.join("models/default.json")),
        );
    let config = dir.path().join("sideslipd.toml");
    std::fs::write(&config, edit(text)).unwrap();
    Setup { dir, config, dbc }
}

fn loaded(s: &Setup) -> Loaded {
    Loaded::load(&s.config).expect("the test config loads")
}

/// Sends `frames` on the tap, each at its stamp's offset from the first on tokio's
/// clock (paused: instant, and the daemon sees the true intervals).
async fn feed(tap: &MemoryTap, frames: &[(i64, Frame)], start: Instant, t0: i64) {
    for (t, f) in frames {
        tokio::time::sleep_until(start + Duration::from_nanos((t - t0) as u64)).await;
        tap.frame(*t, f);
    }
    // Let the daemon take the last frames.
    tokio::time::sleep(Duration::from_millis(1)).await;
}

fn drain(tap: &mut MemoryTap) -> Vec<Frame> {
    std::iter::from_fn(|| tap.try_sent()).collect()
}

struct Decoded {
    valid: bool,
    status: u8,
    counter: u64,
}

fn decode(db: &Database, f: &Frame) -> Decoded {
    let m = db.message(f.id()).expect("an output frame");
    let get = |s: &str| m.signal(s).unwrap().decode(f.data()).unwrap();
    Decoded {
        valid: get("VALID") == 1.0,
        status: get("STATUS") as u8,
        counter: get("COUNTER") as u64,
    }
}

/// Starts the daemon on a memory net; returns the tap, the remote and the task.
async fn start(
    l: Loaded,
) -> (
    MemoryTap,
    control::Remote,
    tokio::task::JoinHandle<Result<RunStats, OpenError>>,
) {
    let (net, tap) = memory::network("vcan0");
    let (remote, ctl) = control::channel();
    let task = tokio::spawn(serve(l, net, ctl));
    tap.wait_opened(1).await;
    (tap, remote, task)
}

/// `sideslip replay`'s output frames for `input`.
fn replayed(s: &Setup, input: &[(i64, Frame)]) -> Vec<Frame> {
    let model = Model::load(Path::new("models/default.json")).unwrap();
    replayed_with(s, input, model, None)
}

/// `sideslip replay`'s output frames for `input` with `model`, GRIP in message `grip`.
fn replayed_with(
    s: &Setup,
    input: &[(i64, Frame)],
    model: Model,
    grip: Option<&str>,
) -> Vec<Frame> {
    let mut log = Vec::new();
    let mut w = LogWriter::new(&mut log);
    for (t, f) in input {
        w.write(Timestamp(*t), "vcan0", f).unwrap();
    }
    w.finish().unwrap();
    let db = Database::load(&s.dbc).unwrap();
    let map = SignalMap::sideslip_dbc(VehicleParams::default_sedan().steering_ratio);
    let (stats, out) = replay(
        LogReader::new(&log[..], "in.log"),
        Pipeline::new(model, &map, &db).unwrap(),
        &db,
        ("SIDESLIP", grip),
        std::io::Cursor::new(Vec::new()),
        sideslip::logs::any::LogFormat::Candump,
    )
    .unwrap();
    let out = out.into_inner();
    let frames: Vec<Frame> = LogReader::new(&out[..], "out.log")
        .map(|r| r.unwrap().frame)
        .collect();
    assert_eq!(
        (stats.estimates + stats.grip.unwrap_or(0)) as usize,
        frames.len()
    );
    frames
}

#[tokio::test(flavor = "current_thread", start_paused = true)]
async fn the_loop_publishes_what_replay_writes_frame_for_frame() {
    let s = setup(|t| t);
    let input = drive("single-lane-change", 6.0);
    let expected = replayed(&s, &input);
    assert_eq!(expected.len(), 600);

    let (mut tap, remote, task) = start(loaded(&s)).await;
    let mut opened = tap.opened();
    assert_eq!(opened.len(), 1);
    opened[0].sort();
    assert_eq!(
        opened[0],
        [WHEELS, 0x0C0, IMU, 0x1A1, INVERTER_RR].map(|v| CanId::standard(v).unwrap()),
        "kernel filters: the five input messages"
    );
    // Unrelated IDs on the wire are filtered out before the loop.
    let stray = Frame::new(CanId::standard(0x7DF).unwrap(), &[2, 1, 0]).unwrap();
    tap.frame(input[0].0, &stray);
    feed(&tap, &input, Instant::now(), input[0].0).await;
    let got = drain(&mut tap);
    assert_eq!(got.len(), 600, "one output frame per IMU frame");
    assert_eq!(got, expected, "the daemon's frames differ from replay's");
    remote.shutdown.cancel();
    let stats = task.await.unwrap().unwrap();
    assert_eq!((stats.estimates, stats.sent, stats.unsent), (600, 600, 0));
    assert_eq!(
        stats.frames.get(&CanId::standard(0x7DF).unwrap()),
        None,
        "a filtered ID reached the loop"
    );
    assert_eq!(stats.frames[&CanId::standard(IMU).unwrap()], 600);
    assert_eq!(stats.clock_steps, 0);
}

/// The shipped model (trained with config/vehicle.toml, so it carries the friction
/// estimator's parameters) and a setup whose config names `grip_message = "GRIP"`.
fn grip_setup() -> (Setup, Model) {
    let model = Model::load(Path::new("models/default.json")).unwrap();
    assert_eq!(
        model.grip,
        Some(sideslip::estimator::grip::GripParams::for_vehicle(
            &VehicleParams::load(Path::new("config/vehicle.toml")).unwrap()
        )),
        "the shipped model carries the shipped car's grip parameters"
    );
    let s = setup(|t| t);
    let text = std::fs::read_to_string(&s.config).unwrap();
    std::fs::write(&s.config, crate::util::with_grip_message(&text, "GRIP")).unwrap();
    (s, model)
}

/// What a reload halfway through a 6 s circle with GRIP gives (the shipped model).
struct MidReload {
    s: Setup,
    /// `sideslip replay`'s frames of the whole drive, without a reload.
    expected: Vec<Frame>,
    /// The daemon's frames, and how many of them came before the reload.
    got: Vec<Frame>,
    before: usize,
    reloads: Reloads,
    stats: RunStats,
}

/// Starts the daemon with GRIP, feeds the first half of a circle, lets `edit` change
/// the files, reloads, feeds the rest and stops.
async fn reload_mid_circle(edit: impl FnOnce(&Setup)) -> MidReload {
    let (s, model) = grip_setup();
    let input = drive("circle", 6.0);
    let expected = replayed_with(&s, &input, model, Some("GRIP"));
    let (mut tap, remote, task) = start(loaded(&s)).await;
    let half = input.len() / 2;
    let start_at = Instant::now();
    feed(&tap, &input[..half], start_at, input[0].0).await;
    let mut got = drain(&mut tap);
    let before = got.len();
    edit(&s);
    let mut watch = remote.reloads();
    remote.reload();
    watch.changed().await.unwrap();
    let reloads = *watch.borrow();
    feed(&tap, &input[half..], start_at, input[0].0).await;
    got.extend(drain(&mut tap));
    remote.shutdown.cancel();
    let stats = task.await.unwrap().unwrap();
    MidReload {
        s,
        expected,
        got,
        before,
        reloads,
        stats,
    }
}

/// With `grip_message`, a GRIP frame follows the SIDESLIP frame of every 5th IMU frame
/// (50 ms), the same frames as replay writes; the counts and the last μ are kept; a
/// reload (of the same config: the pipeline kept) goes on with GRIP's counter.
#[tokio::test(flavor = "current_thread", start_paused = true)]
async fn with_grip_message_the_loop_publishes_grip_frames_as_replay_writes_them() {
    let r = reload_mid_circle(|_| {}).await;
    let (got, stats) = (&r.got, &r.stats);
    let db = Database::load(&r.s.dbc).unwrap();
    assert_eq!(r.reloads.kept_state, 1);
    assert_eq!(*got, r.expected, "the daemon's frames differ from replay's");
    let ids: Vec<u32> = got.iter().map(|f| f.id().raw()).collect();
    let grip: Vec<usize> = (0..ids.len()).filter(|&k| ids[k] == 0x2B1).collect();
    assert_eq!(grip.len(), 120, "20 Hz over 6 s");
    assert!(
        grip.iter().all(|&k| ids[k - 1] == 0x2B0),
        "GRIP after SIDESLIP"
    );
    assert!(
        grip.windows(2).all(|w| w[1] - w[0] == 6),
        "every 5th estimate"
    );
    let counters: Vec<u64> = grip.iter().map(|&k| decode(&db, &got[k]).counter).collect();
    assert!(
        counters
            .iter()
            .enumerate()
            .all(|(k, c)| *c == k as u64 % 16),
        "{counters:?}"
    );
    assert_eq!(
        (stats.sent, stats.grip.sent, stats.grip.unsent),
        (600, 120, 0)
    );
    let m = db.message_by_name("GRIP").unwrap();
    let last = stats.grip.last.expect("the last GRIP estimate");
    let mu = m
        .signal("MU")
        .unwrap()
        .decode(got[*grip.last().unwrap()].data())
        .unwrap();
    assert!((mu - last.mu).abs() <= 0.002, "{mu} vs {last:?}");
}

/// A reload that moves only the output messages (`output_id`, `grip_id`) keeps the
/// estimator's state: the frames after it carry the new IDs and, but for the CRC (its
/// data ID is the message's), the same bytes as an unbroken replay: BETA, BETA_SIGMA,
/// VALID, STATUS and the counters go on; no warm-up, no VALID drop.
#[tokio::test(flavor = "current_thread", start_paused = true)]
async fn a_reload_that_moves_only_the_output_ids_keeps_the_estimators_state() {
    let r = reload_mid_circle(|s| {
        let text = std::fs::read_to_string(&s.config).unwrap();
        let moved = format!("output_id = 0x2C0\ngrip_id = 0x2C1\n{text}");
        std::fs::write(&s.config, moved).unwrap();
    })
    .await;
    assert_eq!(
        r.reloads,
        Reloads {
            applied: 1,
            rejected: 0,
            kept_state: 1
        },
        "moving the output IDs rebuilt the pipeline"
    );
    assert_eq!(r.got.len(), r.expected.len());
    for (k, (g, e)) in r.got.iter().zip(&r.expected).enumerate() {
        let moved = match e.id().raw() {
            0x2B0 => 0x2C0,
            0x2B1 => 0x2C1,
            other => panic!("output frame {k} at {other:#x}"),
        };
        let id = if k < r.before { e.id().raw() } else { moved };
        assert_eq!(g.id().raw(), id, "frame {k}");
        assert_eq!(g.data()[..7], e.data()[..7], "frame {k} ({id:#x})");
    }
}

/// `frames` with the IMU's moved to ID 0x131.
fn imu_moved(frames: &[(i64, Frame)]) -> Vec<(i64, Frame)> {
    frames
        .iter()
        .map(|(t, f)| match f.id().raw() {
            IMU => (
                *t,
                Frame::new(CanId::standard(0x131).unwrap(), f.data()).unwrap(),
            ),
            _ => (*t, *f),
        })
        .collect()
}

/// Real signals: SIGHUP reloads (a DBC whose reference message moved to a new ID, then a
/// config whose only change is the log level), SIGTERM stops.
#[tokio::test(flavor = "current_thread", start_paused = true)]
async fn sighup_reloads_new_ids_and_keeps_state_and_counter_and_sigterm_stops() {
    let s = setup(|t| t);
    let db = Database::load(&s.dbc).unwrap();
    let (net, mut tap) = memory::network("vcan0");
    let (remote, ctl): (control::Remote, Control) = Control::from_signals().unwrap();
    let mut reloads = remote.reloads();
    let task = tokio::spawn(serve(loaded(&s), net, ctl));
    tap.wait_opened(1).await;
    let input = drive("step-steer", 9.0);
    let third = input.len() / 3;
    let t0 = input[0].0;
    let start = Instant::now();
    feed(&tap, &input[..third], start, t0).await;
    let first = drain(&mut tap);
    assert_eq!(first.len(), 300);
    let last_counter = decode(&db, first.last().unwrap()).counter;

    // The IMU moves to 0x131: the old filters would never pass it.
    let text = std::fs::read_to_string(&s.dbc).unwrap();
    std::fs::write(&s.dbc, text.replace(" 304", " 305")).unwrap();
    let pid = std::process::id() as i32;
    unsafe { libc::kill(pid, libc::SIGHUP) };
    reloads.changed().await.unwrap();
    assert_eq!(
        *reloads.borrow(),
        Reloads {
            applied: 1,
            rejected: 0,
            kept_state: 0
        }
    );
    let opened = tap.opened();
    assert_eq!(opened.len(), 2, "the bus was not reopened");
    assert!(opened[1].contains(&CanId::standard(0x131).unwrap()));
    assert!(!opened[1].contains(&CanId::standard(IMU).unwrap()));
    feed(&tap, &imu_moved(&input[third..2 * third]), start, t0).await;
    let second = drain(&mut tap);
    assert_eq!(
        second.len(),
        300,
        "estimates did not continue on the new ID"
    );
    let d: Vec<Decoded> = second.iter().map(|f| decode(&db, f)).collect();
    assert_eq!(
        d[0].counter,
        (last_counter + 1) % 16,
        "the output COUNTER restarted on reload"
    );
    // A new DBC means a new pipeline: it settles again (2τ = 0.6 s), then VALID.
    let first_valid = d.iter().position(|x| x.valid).expect("VALID again");
    assert!(
        (59..=61).contains(&first_valid),
        "VALID after {first_valid} frames"
    );
    assert!(
        d[..first_valid]
            .iter()
            .all(|x| x.status & status::STALE != 0)
    );

    // Only the log level changes: the pipeline keeps its state, VALID never drops.
    let cfg = std::fs::read_to_string(&s.config).unwrap();
    std::fs::write(
        &s.config,
        cfg.replace("log_level = \"info\"", "log_level = \"debug\""),
    )
    .unwrap();
    unsafe { libc::kill(pid, libc::SIGHUP) };
    reloads.changed().await.unwrap();
    assert_eq!(
        *reloads.borrow(),
        Reloads {
            applied: 2,
            rejected: 0,
            kept_state: 1
        }
    );
    assert_eq!(tap.opened().len(), 2, "same IDs: the bus is kept");
    feed(&tap, &imu_moved(&input[2 * third..]), start, t0).await;
    let third_part: Vec<Decoded> = drain(&mut tap).iter().map(|f| decode(&db, f)).collect();
    assert!(third_part.len() >= 299);
    assert_eq!(third_part[0].counter, (d.last().unwrap().counter + 1) % 16);
    assert!(
        third_part.iter().all(|x| x.valid),
        "VALID dropped on a reload that changed nothing the pipeline uses"
    );

    // A broken config is rejected; the old one keeps running.
    std::fs::write(&s.config, "interface = 7\n").unwrap();
    unsafe { libc::kill(pid, libc::SIGHUP) };
    reloads.changed().await.unwrap();
    assert_eq!(reloads.borrow().rejected, 1);

    unsafe { libc::kill(pid, libc::SIGTERM) };
    // Waited for in real time: the paused clock would run a timeout out at once.
    let deadline = std::time::Instant::now() + Duration::from_secs(10);
    while !task.is_finished() {
        assert!(
            std::time::Instant::now() < deadline,
            "SIGTERM did not stop the loop"
        );
        tokio::task::yield_now().await;
    }
    let stats = task.await.unwrap().unwrap();
    assert_eq!(stats.reloads.applied, 2);
    assert_eq!(stats.estimates, stats.sent);
    drop(s.dir);
}

/// Sends `input` with the frames of `id` left out over `[from, to)` (ns from the start).
fn without(input: &[(i64, Frame)], id: u32, from: i64, to: i64) -> Vec<(i64, Frame)> {
    let t0 = input[0].0;
    input
        .iter()
        .filter(|(t, f)| !(f.id().raw() == id && (from..to).contains(&(t - t0))))
        .copied()
        .collect()
}

#[tokio::test(flavor = "current_thread", start_paused = true)]
async fn a_silent_input_is_stale_within_its_timeout_and_a_dropout_re_settles() {
    let s = setup(|t| t);
    let db = Database::load(&s.dbc).unwrap();
    let (mut tap, remote, task) = start(loaded(&s)).await;
    let input = drive("step-steer", 8.0);
    let t0 = input[0].0;
    // INVERTER_RR silent 3.0–3.5 s; wheel speeds silent 5.0–5.2 s (a 200 ms dropout:
    // longer than their 50 ms timeout, shorter than the old global 0.5 s re-seed gap).
    let cut = without(&input, INVERTER_RR, 3_000_000_000, 3_500_000_000);
    let cut = without(&cut, WHEELS, 5_000_000_000, 5_200_000_000);
    feed(&tap, &cut, Instant::now(), t0).await;
    let out: Vec<Decoded> = drain(&mut tap).iter().map(|f| decode(&db, f)).collect();
    let ms = |t: i64| (t - t0) as f64 * 1e-6;
    let imu: Vec<f64> = input
        .iter()
        .filter(|(_, f)| f.id().raw() == IMU)
        .map(|(t, _)| ms(*t))
        .collect();
    assert_eq!(out.len(), imu.len());
    let first_after = |t_ms: f64| imu.iter().position(|t| *t > t_ms).unwrap();
    let last_before = |id: u32, t_ms: f64| {
        cut.iter()
            .rev()
            .find(|(t, f)| f.id().raw() == id && ms(*t) < t_ms)
            .map(|(t, _)| ms(*t))
            .unwrap()
    };
    let first_from = |id: u32, t_ms: f64| {
        cut.iter()
            .find(|(t, f)| f.id().raw() == id && ms(*t) >= t_ms)
            .map(|(t, _)| ms(*t))
            .unwrap()
    };
    for (id, from, to) in [(INVERTER_RR, 3000.0, 3500.0), (WHEELS, 5000.0, 5200.0)] {
        let (last, back) = (last_before(id, from), first_from(id, to));
        let before = first_after(last);
        assert!(out[before - 1].valid, "{id:#x}: not VALID before the gap");
        // Stale at the first estimate more than the 50 ms timeout after the last frame.
        let stale = (before..)
            .find(|&k| out[k].status & status::STALE != 0)
            .unwrap();
        assert_eq!(
            stale,
            first_after(last + 50.0),
            "{id:#x}: stale at {} ms",
            imu[stale]
        );
        // The derivative re-seeds at the signal's return and settles 2τ = 0.6 s later
        // (300 ms filters): VALID only then, not with a slope taken across the gap.
        let valid = (stale..).find(|&k| out[k].valid).unwrap();
        let settled = first_after(back + 600.0 - 1e-6);
        assert!(
            valid == settled || valid == settled + 1,
            "{id:#x}: VALID again at {} ms, expected {} ms (back at {back} ms)",
            imu[valid],
            imu[settled]
        );
        assert!(out[stale..valid].iter().all(|x| !x.valid));
    }
    assert!(out[first_after(5900.0)..].iter().all(|x| x.valid));
    remote.shutdown.cancel();
    task.await.unwrap().unwrap();
}

#[tokio::test(flavor = "current_thread", start_paused = true)]
async fn clock_steps_bus_faults_and_outages_leave_the_estimates_as_they_were() {
    let s = setup(|t| t);
    let input = drive("circle", 6.0);
    let expected = replayed(&s, &input);
    let (mut tap, remote, task) = start(loaded(&s)).await;
    let t0 = input[0].0;
    let start = Instant::now();
    // Steps between two instants of the drive (not inside one).
    let split = |at: usize| (at..).find(|&k| input[k].0 != input[k - 1].0).unwrap();
    let (back, forward) = (split(input.len() / 3), split(2 * input.len() / 3));
    let hour = 3_600_000_000_000i64;
    for (k, (t, f)) in input.iter().enumerate() {
        tokio::time::sleep_until(start + Duration::from_nanos((t - t0) as u64)).await;
        if k == back {
            // Bus trouble between two frames.
            tap.event(BusEvent::Fault(
                Timestamp(0),
                vec![BusFault::ErrorPassive, BusFault::BusOff],
            ));
            tap.event(BusEvent::Fault(Timestamp(0), vec![BusFault::Restarted]));
            tap.event(BusEvent::Lost("vcan0 is down".into()));
            tap.event(BusEvent::Restored);
        }
        // The realtime clock steps back an hour (NTP), later forward two.
        let stamp = match k {
            k if k >= forward => t + hour,
            k if k >= back => t - hour,
            _ => *t,
        };
        tap.frame(stamp, f);
    }
    tokio::time::sleep(Duration::from_millis(1)).await;
    let got = drain(&mut tap);
    assert_eq!(got.len(), 600);
    assert_eq!(
        got, expected,
        "across the clock steps the estimates differ from the unstepped replay"
    );
    remote.shutdown.cancel();
    let stats = task.await.unwrap().unwrap();
    assert_eq!(stats.clock_steps, 2);
    assert_eq!(stats.faults, 1, "two error frames are one episode");
    assert_eq!(stats.outages, 1);
}

#[tokio::test(flavor = "current_thread", start_paused = true)]
async fn a_missing_interface_is_waited_for_and_a_non_can_one_refused() {
    let s = setup(|t| t);
    let (net, tap) = memory::network("vcan0");
    tap.set_link(Link::Missing);
    let (remote, ctl) = control::channel();
    let task = tokio::spawn(serve(loaded(&s), net, ctl));
    tokio::time::sleep(Duration::from_secs(5)).await;
    assert!(tap.opened().is_empty());
    tap.set_link(Link::Can);
    tokio::time::sleep(Duration::from_millis(1001)).await;
    assert_eq!(tap.opened().len(), 1, "opened within a second of appearing");
    remote.shutdown.cancel();
    task.await.unwrap().unwrap();

    let (net, tap) = memory::network("vcan0");
    tap.set_link(Link::NotCan);
    let (_remote, ctl) = control::channel();
    let e = serve(loaded(&s), net, ctl).await.unwrap_err();
    assert!(e.is_permanent());
    assert!(e.to_string().contains("not a CAN interface"), "{e}");
}

/// One run of the loop on `input` with config `s`, stopped at its end.
async fn run_through(s: &Setup, input: &[(i64, Frame)]) -> RunStats {
    let (tap, remote, task) = start(loaded(s)).await;
    feed(&tap, input, Instant::now(), input[0].0).await;
    remote.shutdown.cancel();
    task.await.unwrap().unwrap()
}

/// What the physical model learned of the car survives a restart through
/// `state_file`: written at stop, read at start; a file of another car is not used.
#[tokio::test(flavor = "current_thread", start_paused = true)]
async fn the_learned_axles_are_saved_at_stop_and_restored_at_start() {
    let state = tempfile::tempdir().unwrap();
    let path = state.path().join("state.json");
    let line = "# state_file = \"/var/lib/sideslip/state.json\"";
    let s = setup(|t| {
        assert!(
            t.contains(line),
            "config/sideslipd.toml has the state_file line"
        );
        t.replace(line, &format!("state_file = {:?}", path))
    });
    let read = || -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap()
    };
    let input = drive("single-lane-change", 6.0);
    run_through(&s, &input).await;
    let first = read();
    let prior = first["car"]["c_front_n_per_rad"].as_f64().unwrap();
    assert!(
        first["axles"]["c_front_n_per_rad"].as_f64().unwrap() > 0.0,
        "{first}"
    );
    // What a long drive would have taught: a front axle 20 % softer than the file's.
    let mut taught = first.clone();
    taught["axles"]["c_front_n_per_rad"] = (0.8 * prior).into();
    taught["axles"]["updates"] = 5000.into();
    std::fs::write(&path, taught.to_string()).unwrap();
    run_through(&s, &input).await;
    let second = read();
    let c = second["axles"]["c_front_n_per_rad"].as_f64().unwrap();
    assert!(
        (c / (0.8 * prior) - 1.0).abs() < 0.02,
        "restored, not relearned: {second}"
    );
    assert!(
        second["axles"]["updates"].as_u64().unwrap() >= 5000,
        "{second}"
    );
    // Learned on another car (another model's prior): the car file's values again.
    let mut other = second.clone();
    other["car"]["mass_kg"] = 2500.0.into();
    std::fs::write(&path, other.to_string()).unwrap();
    run_through(&s, &input).await;
    let third = read();
    let c = third["axles"]["c_front_n_per_rad"].as_f64().unwrap();
    assert!((c / prior - 1.0).abs() < 0.1, "{third}");
    assert_eq!(third["car"], first["car"]);
}
