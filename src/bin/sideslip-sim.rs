//! `sideslip-sim`: simulate a drive of the EV and write the CAN frames its sensors send
//! (candump log) and the truth (CSV).

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{ArgGroup, Parser};
use sideslip::bus::SocketCanBus;
use sideslip::maneuver::LIST;
use sideslip::sim::live::run_live;
use sideslip::sim::{FileSink, ManeuverSource, Scenario};
use sideslip::vehicle::{TireModel, VehicleParams};

#[derive(Parser, Debug)]
#[command(
    version,
    about = "Simulate the two-track EV and write its CAN frames (candump log) and truth (CSV)"
)]
#[command(allow_negative_numbers = true)]
#[command(group(ArgGroup::new("what").args(["maneuver", "maneuver_file", "list_maneuvers", "print_vehicle"]).required(true)))]
struct Args {
    /// Built-in maneuver (see --list-maneuvers).
    #[arg(long)]
    maneuver: Option<String>,
    /// Maneuver from CSV: t_s,steering_wheel_deg plus speed_kmh or torque_rl_nm,torque_rr_nm, optional mu.
    #[arg(long, value_name = "FILE")]
    maneuver_file: Option<PathBuf>,
    /// Speed, km/h (default: the maneuver's).
    #[arg(long, value_name = "KMH")]
    speed: Option<f64>,
    /// Tyre-road friction coefficient (default: the maneuver's).
    #[arg(long)]
    mu: Option<f64>,
    /// Tyre model of the truth.
    #[arg(long, value_enum, default_value_t = TireModel::Dugoff)]
    tire: TireModel,
    /// Seed for sensor noise/bias and the training drive.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Seed of the sensor errors alone (default: --seed), to drive one random drive
    /// with many draws of biases, scale factors and wheel radii
    #[arg(long)]
    sensor_seed: Option<u64>,
    /// Length, s (default: the maneuver's).
    #[arg(long, value_name = "S")]
    duration: Option<f64>,
    /// Vehicle parameters (default: the shipped config/vehicle.toml).
    #[arg(long, value_name = "FILE")]
    vehicle: Option<PathBuf>,
    /// Sensor settings (default: the shipped config/sensors.toml).
    #[arg(long, value_name = "FILE")]
    sensors: Option<PathBuf>,
    /// Also send a reference slip-angle sensor's frames (REF_SENSOR, 100 Hz, with that
    /// sensor's noise; config/sensors.toml): the log is then a recorded drive with a
    /// measured beta.
    #[arg(long)]
    reference_sensor: bool,
    /// DBC to encode frames with (default: the shipped dbc/sideslip.dbc).
    #[arg(long, value_name = "FILE", conflicts_with = "config")]
    dbc: Option<PathBuf>,
    /// Speak a real car's bus: encode the sensors through this car profile's DBC files
    /// and signal map (units, quantisation, signs, quality values, counters, checksums).
    #[arg(long, value_name = "CAR.toml")]
    config: Option<PathBuf>,
    /// Send the frames live on this SocketCAN interface (e.g. vcan0), each at its simulated time.
    #[arg(long, value_name = "NAME")]
    interface: Option<String>,
    /// With --interface: run this many times faster than real time.
    #[arg(long, default_value_t = 1.0, value_name = "N")]
    speedup: f64,
    /// Interface name written in the log lines (default: --interface, else vcan0).
    #[arg(long, value_name = "NAME")]
    log_interface: Option<String>,
    /// Write the frames as a log here: Vector ASC when it ends in .asc, else candump.
    #[arg(long, value_name = "OUT.log")]
    log: Option<PathBuf>,
    /// Write the truth as CSV here.
    #[arg(long, value_name = "OUT.csv")]
    truth: Option<PathBuf>,
    /// List the built-in maneuvers and exit.
    #[arg(long)]
    list_maneuvers: bool,
    /// Print the vehicle parameters as JSON and exit.
    #[arg(long)]
    print_vehicle: bool,
}

fn list_maneuvers() {
    const HEADER: &str = "\
Built-in maneuvers. Their size (steering amplitude, or the double lane change's lane offset)
is set from the speed and mu so the peak lateral acceleration reaches about 75-90 % of mu*g,
the nonlinear tyre region: a first guess from the steady-state bicycle model with Dugoff
tyres, refined by simulating this car and tyre model to 85 % of mu*g without the car spinning
(|beta| <= 8 deg). A run prints the size chosen. --speed and --mu override the defaults.
";
    println!("{HEADER}");
    println!(
        "{:<20} {:>6} {:>5} {:>6}  description",
        "name", "km/h", "mu", "s"
    );
    for e in LIST {
        println!(
            "{:<20} {:>6.0} {:>5.2} {:>6.0}  {}",
            e.name, e.speed_kmh, e.mu, e.duration_s, e.description
        );
    }
}

fn run(args: Args) -> anyhow::Result<()> {
    if args.list_maneuvers {
        list_maneuvers();
        return Ok(());
    }
    if args.print_vehicle {
        let p = match &args.vehicle {
            Some(f) => VehicleParams::load(f)?,
            None => VehicleParams::default_sedan(),
        };
        println!("{}", serde_json::to_string_pretty(&p)?);
        return Ok(());
    }
    if args.log.is_none() && args.truth.is_none() && args.interface.is_none() {
        anyhow::bail!("nothing to do: give --interface NAME, --log OUT.log and/or --truth OUT.csv");
    }
    if !(args.speedup > 0.0 && args.speedup.is_finite()) {
        anyhow::bail!("--speedup {}: must be a positive number", args.speedup);
    }
    let tire = args.tire;
    let scenario = Scenario {
        maneuver: match (&args.maneuver, &args.maneuver_file) {
            (Some(n), _) => ManeuverSource::Named(n.clone()),
            (None, Some(f)) => ManeuverSource::File(f.clone()),
            (None, None) => unreachable!("clap requires one"),
        },
        speed_kmh: args.speed,
        mu: args.mu,
        tire,
        seed: args.seed,
        sensor_seed: args.sensor_seed,
        duration_s: args.duration,
        vehicle: args.vehicle,
        sensors: args.sensors,
        dbc: args.dbc,
        car: args.config,
        reference_sensor: args.reference_sensor,
        truth_rate_hz: 100.0,
    };
    let mut sim = scenario.build()?;
    tracing::info!(maneuver = %sim.describe(), tire = %tire, seed = args.seed, "simulating");
    let log_interface = args
        .log_interface
        .clone()
        .or_else(|| args.interface.clone())
        .unwrap_or_else(|| "vcan0".into());
    if let Some(name) = &args.interface {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()?;
        let mut sink =
            FileSink::create(args.log.as_deref(), args.truth.as_deref(), &log_interface)?;
        // The socket registers with the runtime's reactor, so it is opened inside it.
        let report = rt.block_on(async {
            let mut bus = SocketCanBus::open(name)?;
            eprintln!(
                "sideslip-sim: sending {} on {name} at {}x real time",
                sim.describe(),
                args.speedup
            );
            anyhow::Ok(run_live(&mut sim, &mut bus, args.speedup, &mut sink).await?)
        })?;
        sink.commit()?;
        if let Some(why) = sim.stopped_early() {
            eprintln!("sideslip-sim: warning: {why}");
        }
        let (p50, p99, max) = report.pacing_us;
        eprintln!(
            "sent {} frames on {name} ({} not sent in {} outages) over {:.3} s wall for {:.3} s simulated; pacing error p50 {p50:.0} us, p99 {p99:.0} us, max {max:.0} us",
            report.sent, report.unsent, report.outages, report.wall_s, report.sim_s
        );
        return Ok(());
    }
    let mut sink = FileSink::create(args.log.as_deref(), args.truth.as_deref(), &log_interface)?;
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
    eprintln!(
        "simulated {:.1} s ({}): {frames} frames, {rows} truth rows in {wall:.2} s wall ({:.0}x real time)",
        sim.time_s(),
        sim.describe(),
        sim.time_s() / wall.max(1e-9)
    );
    Ok(())
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "warn".into()),
        )
        .init();
    match run(Args::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("sideslip-sim: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
