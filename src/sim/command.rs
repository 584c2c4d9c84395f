//! `sideslip-sim` run from its arguments: the maneuver listing, the vehicle's JSON, or a
//! simulation to files (with a progress bar) or live on a SocketCAN interface, and the
//! report of it.

use std::fmt::Write as _;

use super::live::run_live;
use super::{FileSink, ManeuverSource, Scenario, Simulation};
use crate::bus::SocketCanBus;
use crate::cli::Summary;
use crate::cli::sim::Args;
use crate::maneuver::LIST;
use crate::vehicle::VehicleParams;

/// Runs `sideslip-sim` as `args` ask: what it prints when done.
pub fn run(args: Args) -> anyhow::Result<Summary> {
    if args.list_maneuvers {
        return Ok(Summary::Stdout(maneuver_list()));
    }
    if args.print_vehicle {
        let p = match &args.vehicle {
            Some(f) => VehicleParams::load(f)?,
            None => VehicleParams::default_sedan(),
        };
        return Summary::json(&p);
    }
    if args.log.is_none() && args.truth.is_none() && args.interface.is_none() {
        anyhow::bail!("nothing to do: give --interface NAME, --log OUT.log and/or --truth OUT.csv");
    }
    if !(args.speedup > 0.0 && args.speedup.is_finite()) {
        anyhow::bail!("--speedup {}: must be a positive number", args.speedup);
    }
    let mut sim = scenario(&args).build()?;
    tracing::info!(maneuver = %sim.describe(), tire = %args.tire, seed = args.seed, "simulating");
    let log_interface = args
        .log_interface
        .clone()
        .or_else(|| args.interface.clone())
        .unwrap_or_else(|| "vcan0".into());
    let sink = FileSink::create(args.log.as_deref(), args.truth.as_deref(), &log_interface)?;
    let report = match &args.interface {
        Some(name) => live(&mut sim, sink, name, args.speedup)?,
        None => to_files(&mut sim, sink)?,
    };
    Ok(Summary::Stderr(report))
}

/// The simulation `args` describe.
fn scenario(args: &Args) -> Scenario {
    Scenario {
        maneuver: match (&args.maneuver, &args.maneuver_file) {
            (Some(n), _) => ManeuverSource::Named(n.clone()),
            (None, Some(f)) => ManeuverSource::File(f.clone()),
            (None, None) => unreachable!("clap requires one"),
        },
        speed_kmh: args.speed,
        mu: args.mu,
        tire: args.tire,
        seed: args.seed,
        sensor_seed: args.sensor_seed,
        duration_s: args.duration,
        vehicle: args.vehicle.clone(),
        sensors: args.sensors.clone(),
        dbc: args.dbc.clone(),
        car: args.config.clone(),
        reference_sensor: args.reference_sensor,
        truth_rate_hz: 100.0,
        variation: crate::sim::Variation::Nominal,
    }
}

/// `--list-maneuvers`: the built-in maneuvers, how they are sized, and their defaults.
pub fn maneuver_list() -> String {
    const HEADER: &str = "\
Built-in maneuvers. Their size (steering amplitude, or the double lane change's lane offset)
is set from the speed and mu so the peak lateral acceleration reaches about 75-90 % of mu*g,
the nonlinear tyre region: a first guess from the steady-state bicycle model with Dugoff
tyres, refined by simulating this car and tyre model to 85 % of mu*g without the car spinning
(|beta| <= 8 deg). A run prints the size chosen. --speed and --mu override the defaults.
";
    let mut out = format!("{HEADER}\n");
    let _ = writeln!(
        out,
        "{:<20} {:>6} {:>5} {:>6}  description",
        "name", "km/h", "mu", "s"
    );
    for e in LIST {
        let _ = writeln!(
            out,
            "{:<20} {:>6.0} {:>5.2} {:>6.0}  {}",
            e.name, e.speed_kmh, e.mu, e.duration_s, e.description
        );
    }
    out
}

/// Sends `sim`'s frames live on the interface `name`, each at its simulated time over
/// `speedup`, the sent frames and the truth to `sink`; the report line.
fn live(
    sim: &mut Simulation,
    mut sink: FileSink,
    name: &str,
    speedup: f64,
) -> anyhow::Result<String> {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    // The socket registers with the runtime's reactor, so it is opened inside it.
    let report = rt.block_on(async {
        let mut bus = SocketCanBus::open(name)?;
        eprintln!(
            "sideslip-sim: sending {} on {name} at {speedup}x real time",
            sim.describe(),
        );
        anyhow::Ok(run_live(sim, &mut bus, speedup, &mut sink).await?)
    })?;
    sink.commit()?;
    if let Some(why) = sim.stopped_early() {
        eprintln!("sideslip-sim: warning: {why}");
    }
    let (p50, p99, max) = report.pacing_us;
    Ok(format!(
        "sent {} frames on {name} ({} not sent in {} outages) over {:.3} s wall for {:.3} s simulated; pacing error p50 {p50:.0} us, p99 {p99:.0} us, max {max:.0} us",
        report.sent, report.unsent, report.outages, report.wall_s, report.sim_s
    ))
}

/// Runs `sim` to its end as fast as it goes into `sink`, with a progress bar on runs of
/// 30 s and more; the report line.
fn to_files(sim: &mut Simulation, mut sink: FileSink) -> anyhow::Result<String> {
    let total_ms = (sim.duration_s() * 1000.0) as u64;
    let bar = indicatif::ProgressBar::new(total_ms);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} ms simulated, {eta} left")
            .expect("valid template"),
    );
    if total_ms < 30_000 {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    let started = std::time::Instant::now();
    let mut n = 0u64;
    while !sim.finished() {
        sim.step(&mut sink)?;
        n += 1;
        if n.is_multiple_of(1000) {
            bar.set_position((sim.time_s() * 1000.0) as u64);
        }
    }
    bar.finish_and_clear();
    if let Some(why) = sim.stopped_early() {
        eprintln!("sideslip-sim: warning: {why}");
    }
    let (frames, rows) = (sink.frames, sink.rows);
    sink.commit()?;
    let wall = started.elapsed().as_secs_f64();
    Ok(format!(
        "simulated {:.1} s ({}): {frames} frames, {rows} truth rows in {wall:.2} s wall ({:.0}x real time)",
        sim.time_s(),
        sim.describe(),
        sim.time_s() / wall.max(1e-9)
    ))
}
