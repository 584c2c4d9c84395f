//! `sideslip`: offline tools of the sideslip soft sensor. Arguments in, the library's
//! tools run, their reports printed, errors mapped to an exit code.

use std::io::{BufWriter, Write};
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use sideslip::bus::SocketCanBus;
use sideslip::can::{CanId, Database};
use sideslip::car::Car;
use sideslip::estimator::Model;
use sideslip::logs::Stream;
use sideslip::logs::any::{LogFileReader, LogFormat};
use sideslip::logs::candump::LogReader;
use sideslip::output::AtomicFile;
use sideslip::recorded::{DriveFile, Window};
use sideslip::tools::capture::capture;
use sideslip::tools::decode::decode_log;
use sideslip::tools::eval::{EvalOptions, evaluate};
use sideslip::tools::identify::{IdentifyOptions, identify, write_vehicle};
use sideslip::tools::replay::replay;
use sideslip::tools::train::{self, TrainOverrides};
use sideslip::vehicle::VehicleParams;

#[derive(Parser, Debug)]
#[command(version, about = "Offline tools of the sideslip soft sensor")]
struct Args {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Capture frames from a SocketCAN interface to a candump, ASC, BLF or MF4 log (stdout, or
    /// --out), surviving the interface going down or being re-created.
    Capture {
        /// Output format: candump, asc, blf or mf4 (default: from --out's extension, else
        /// candump). BLF and MF4 need --out: their headers are completed at the end.
        #[arg(long, value_parser = parse_log_format)]
        format: Option<LogFormat>,
        /// Write the log to this file as frames arrive (default: standard output).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Interface, e.g. vcan0.
        #[arg(long)]
        interface: String,
        /// Only these identifiers (hex, e.g. 0A0,130; 8 digits for extended), filtered in the kernel.
        #[arg(long, value_delimiter = ',', value_parser = parse_id)]
        ids: Vec<CanId>,
        /// Stop after this many seconds.
        #[arg(long, value_parser = parse_seconds)]
        duration: Option<f64>,
        /// Stop after this many frames.
        #[arg(long)]
        count: Option<u64>,
    },
    /// Convert a bus log (candump, Vector ASC or BLF, or ASAM MDF 4, recognised by
    /// content) to the format OUT's extension names: .asc, .blf, .mf4, else candump.
    Convert {
        /// Input log.
        input: PathBuf,
        /// Output log (written whole or not at all).
        output: PathBuf,
    },
    /// Decode a bus log (candump, Vector ASC or BLF, or ASAM MDF 4) with a DBC: one JSON object per frame on stdout.
    Decode {
        /// DBC file.
        #[arg(long)]
        dbc: PathBuf,
        /// Bus log: candump, Vector ASC or BLF, or ASAM MDF 4 (`-` or absent: a candump log on standard input).
        #[arg(long)]
        log: Option<PathBuf>,
    },
    /// Simulate the configured training drives through the feature pipeline and write
    /// the dataset as CSV (the inputs, then beta_deg).
    Dataset {
        /// Training config.
        #[arg(long, default_value = "config/train.toml")]
        config: PathBuf,
        /// Vehicle file of the simulated drives (default: the training config's `vehicle`).
        #[arg(long)]
        vehicle: Option<PathBuf>,
        /// Output CSV.
        #[arg(long)]
        out: PathBuf,
    },
    /// Train the NNLI ensemble (Levenberg-Marquardt) and write a model file.
    Train {
        /// Training config.
        #[arg(long, default_value = "config/train.toml")]
        config: PathBuf,
        /// Vehicle file of the simulated drives (default: the training config's `vehicle`).
        #[arg(long)]
        vehicle: Option<PathBuf>,
        /// Train on this CSV (from `sideslip dataset`) instead of simulating.
        #[arg(long)]
        data: Option<PathBuf>,
        /// Override lm.max_epochs.
        #[arg(long)]
        epochs: Option<usize>,
        /// Override hidden.
        #[arg(long)]
        hidden: Option<usize>,
        /// Override nets.
        #[arg(long)]
        nets: Option<usize>,
        /// Override seed.
        #[arg(long)]
        seed: Option<u64>,
        /// Worker threads (default: one per core; the model is the same for any count).
        #[arg(long)]
        threads: Option<usize>,
        /// Model file to write.
        #[arg(long)]
        out: PathBuf,
    },
    /// Evaluate a model and the baselines on the test maneuvers, or on recorded drives
    /// against their reference beta (--log/--csv): table, targets, plots.
    Eval {
        /// Model file (default: the car profile's model, else models/default.json).
        #[arg(long)]
        model: Option<PathBuf>,
        /// Car profile (sideslipd config) whose DBC and signal map read the drives
        /// (default: the simulated car).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Vehicle file: the simulated car, and the linear KF's and EKF's parameters
        /// (for recorded drives they run only when it is given).
        #[arg(long)]
        vehicle: Option<PathBuf>,
        /// Recorded drives: scored against beta_reference instead of the simulated maneuvers.
        #[command(flatten)]
        drives: DriveArgs,
        /// Recorded drives: instants below this speed are not scored, m/s.
        #[arg(long, default_value_t = sideslip::recorded::MIN_SPEED_MPS)]
        min_speed: f64,
        /// Only the paper's two maneuvers (90 km/h, mu 0.4), both tyre models.
        #[arg(long)]
        paper: bool,
        /// Print JSON instead of the table.
        #[arg(long)]
        json: bool,
        /// Directory for the plots (SVG, and PNG when a font is found).
        #[arg(long, default_value = "out/eval")]
        plots: PathBuf,
        /// Sensor seeds: every simulated case runs once per seed, first-seed to
        /// first-seed + seeds - 1 (training drives use seeds 1000 and up).
        #[arg(long, default_value_t = 20)]
        seeds: u64,
        /// First sensor seed.
        #[arg(long, default_value_t = 1)]
        first_seed: u64,
    },
    /// Run the estimator over a bus log as sideslipd would; write its output frames as a
    /// candump log, or ASC when OUT ends in .asc.
    Replay {
        /// Input bus log: candump, Vector ASC or BLF, or ASAM MDF 4.
        #[arg(long)]
        log: PathBuf,
        /// Car profile (sideslipd config): DBC, signal map, output message, model.
        #[arg(long, default_value = "config/sideslipd.toml")]
        config: PathBuf,
        /// Model file (default: the car profile's).
        #[arg(long)]
        model: Option<PathBuf>,
        /// Output candump log (`-`: standard output).
        #[arg(long)]
        out: PathBuf,
    },
    /// Fit the single-track model's axle cornering stiffnesses and the yaw inertia to
    /// recorded drives with a reference beta; write a vehicle file.
    Identify {
        /// Car profile whose signal map reads the drives.
        #[arg(long)]
        config: PathBuf,
        /// Base vehicle file: mass and CG position (kept), and every other parameter.
        #[arg(long)]
        vehicle: PathBuf,
        /// The drives, with a reference beta.
        #[command(flatten)]
        drives: DriveArgs,
        /// Instants with |ay| above this (m/s^2) are outside the tyres' linear range.
        #[arg(long, default_value_t = 4.0)]
        max_ay: f64,
        /// Print the fit as JSON.
        #[arg(long)]
        json: bool,
        /// Vehicle file to write.
        #[arg(long)]
        out: PathBuf,
    },
    /// Choose the derivative inputs by greedy forward selection (README: ablation).
    Ablation {
        /// Training config (its data, seed, hidden, differentiator).
        #[arg(long, default_value = "config/train.toml")]
        config: PathBuf,
        /// Vehicle file of the simulated drives (default: the training config's `vehicle`).
        #[arg(long)]
        vehicle: Option<PathBuf>,
        /// Override lm.max_epochs (each candidate's training).
        #[arg(long)]
        epochs: Option<usize>,
        /// Derivatives to choose.
        #[arg(long, default_value_t = 4)]
        rounds: usize,
    },
}

/// Recorded drives on the command line: logs and CSVs, and the window of each.
#[derive(clap::Args, Debug)]
struct DriveArgs {
    /// Recorded drive, a bus log: candump, Vector ASC or BLF, or ASAM MDF 4 (repeatable).
    #[arg(long)]
    log: Vec<PathBuf>,
    /// Recorded drive, a measurement CSV, gzip allowed (repeatable).
    #[arg(long)]
    csv: Vec<PathBuf>,
    /// Window start, s after each drive's first sample.
    #[arg(long)]
    from: Option<f64>,
    /// Window end, s after each drive's first sample.
    #[arg(long)]
    to: Option<f64>,
}

impl DriveArgs {
    fn files(&self) -> Vec<DriveFile> {
        self.log
            .iter()
            .cloned()
            .map(DriveFile::Log)
            .chain(self.csv.iter().cloned().map(DriveFile::Csv))
            .collect()
    }

    fn window(&self) -> anyhow::Result<Window> {
        Window::new(self.from, self.to).map_err(anyhow::Error::msg)
    }
}

fn parse_log_format(s: &str) -> Result<LogFormat, String> {
    match s {
        "candump" => Ok(LogFormat::Candump),
        "asc" => Ok(LogFormat::Asc),
        "blf" => Ok(LogFormat::Blf),
        "mf4" => Ok(LogFormat::Mf4),
        _ => Err(format!("`{s}`: expected candump, asc, blf or mf4")),
    }
}

fn parse_id(s: &str) -> Result<CanId, String> {
    let v = u32::from_str_radix(s, 16).map_err(|_| format!("`{s}` is not a hex CAN identifier"))?;
    match s.len() {
        1..=3 => CanId::standard(v).ok_or_else(|| format!("{s} exceeds 0x7FF")),
        8 => CanId::extended(v).ok_or_else(|| format!("{s} exceeds 29 bits")),
        _ => Err(format!(
            "`{s}`: give 3 hex digits (standard) or 8 (extended)"
        )),
    }
}

fn parse_seconds(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(d) if d > 0.0 && d.is_finite() => Ok(d),
        _ => Err(format!("`{s}`: expected a positive number of seconds")),
    }
}

fn run(args: Args) -> anyhow::Result<()> {
    match args.command {
        Command::Dataset {
            config,
            vehicle,
            out,
        } => {
            eprintln!("{}", train::dataset(&config, vehicle.as_deref(), &out)?);
        }
        Command::Train {
            config,
            vehicle,
            data,
            epochs,
            hidden,
            nets,
            seed,
            threads,
            out,
        } => {
            let bar = ProgressBar::new(0);
            bar.set_style(
                ProgressStyle::with_template(
                    "{elapsed_precise} [{bar:30}] {pos}/{len} epochs {msg}",
                )?
                .progress_chars("=> "),
            );
            let overrides = TrainOverrides {
                epochs,
                hidden,
                nets,
                seed,
                threads,
                vehicle,
            };
            let report = train::train(&config, data.as_deref(), &overrides, |p| {
                bar.set_length((p.nets * p.max_epochs) as u64);
                bar.set_position((p.net * p.max_epochs + p.epoch) as u64);
                bar.set_message(format!(
                    "net {}/{}: epoch {}, mse {:.3e}, mu {:.0e}",
                    p.net + 1,
                    p.nets,
                    p.epoch,
                    p.mse,
                    p.mu
                ));
            })?;
            bar.finish_and_clear();
            report.model.save(&out)?;
            eprintln!("{report}\nwrote {}", out.display());
        }
        Command::Eval {
            model,
            config,
            vehicle,
            drives,
            min_speed,
            paper,
            json,
            plots,
            seeds,
            first_seed,
        } => {
            let report = evaluate(&EvalOptions {
                model,
                config,
                vehicle,
                window: drives.window()?,
                drives: drives.files(),
                min_speed_mps: min_speed,
                paper,
                plots,
                seeds: (first_seed..first_seed.saturating_add(seeds)).collect(),
            })?;
            if json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                print!("{report}");
            }
        }
        Command::Replay {
            log,
            config,
            model,
            out,
        } => {
            let car = Car::load(&config)?;
            let m = Model::load(model.as_deref().unwrap_or(&car.profile.model))?;
            let (db, output) = (&car.db, &car.profile.output_message);
            let pipeline = car.profile.pipeline(m, db)?;
            let reader = LogFileReader::open(&log)?;
            let stats = if out.as_os_str() == "-" {
                let stdout = std::io::stdout();
                let w = BufWriter::with_capacity(1 << 16, stdout.lock());
                let (stats, w) =
                    replay(reader, pipeline, db, output, Stream(w), LogFormat::Candump)?;
                w.into_inner()
                    .flush()
                    .context("cannot write standard output")?;
                stats
            } else {
                let file = AtomicFile::create(&out)?;
                let format = LogFormat::for_output(&out);
                let (stats, _) = replay(reader, pipeline, db, output, file.writer()?, format)?;
                file.commit()?;
                stats
            };
            eprintln!("{stats}");
        }
        Command::Identify {
            config,
            vehicle,
            drives,
            max_ay,
            json,
            out,
        } => {
            let car = Car::load(&config)?;
            let base = VehicleParams::load(&vehicle)?;
            let files = drives.files();
            if files.is_empty() {
                anyhow::bail!("identify: give at least one --log or --csv drive");
            }
            let report = identify(
                &car,
                &files,
                &base,
                &IdentifyOptions {
                    max_ay_mps2: max_ay,
                    min_speed_mps: sideslip::recorded::MIN_SPEED_MPS,
                    window: drives.window()?,
                },
            )?;
            write_vehicle(&report, &vehicle, &out)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                eprintln!(
                    "{report}
wrote {}",
                    out.display()
                );
            }
        }
        Command::Ablation {
            config,
            vehicle,
            epochs,
            rounds,
        } => {
            let samples = train::ablation(&config, vehicle.as_deref(), epochs, rounds, |t| {
                println!(
                    "round {}: val RMSE {:.4} deg with +{}",
                    t.round,
                    t.val_rmse_deg,
                    t.inputs.last().map(String::as_str).unwrap_or("")
                );
            })?;
            eprintln!("{samples} samples; one member per candidate, fold 0 validation");
        }
        Command::Convert { input, output } => {
            let n = sideslip::tools::convert::convert(&input, &output)?;
            eprintln!(
                "{n} frames from {} to {}",
                input.display(),
                output.display()
            );
        }
        Command::Capture {
            format,
            out,
            interface,
            ids,
            duration,
            count,
        } => {
            let rt = tokio::runtime::Builder::new_current_thread()
                .enable_all()
                .build()?;
            let format = format.unwrap_or_else(|| {
                out.as_deref()
                    .map_or(LogFormat::Candump, LogFormat::for_output)
            });
            let d = duration.map(std::time::Duration::from_secs_f64);
            let bus = || SocketCanBus::open_filtered(&interface, &ids);
            let stats = match out.as_deref() {
                Some(p) => {
                    let f = std::fs::File::create(p)
                        .with_context(|| format!("{}: cannot create", p.display()))?;
                    let w = BufWriter::with_capacity(1 << 16, f);
                    rt.block_on(async { capture(bus()?, d, count, w, format).await })?
                }
                None => {
                    let w = Stream(BufWriter::new(std::io::stdout().lock()));
                    rt.block_on(async { capture(bus()?, d, count, w, format).await })?
                }
            };
            eprintln!("{stats}");
        }
        Command::Decode { dbc, log } => {
            let db = Database::load(&dbc)?;
            let stdout = std::io::stdout();
            let mut out = BufWriter::with_capacity(1 << 16, stdout.lock());
            let stats = match log.as_deref() {
                None => decode_log(&db, LogReader::new(std::io::stdin().lock(), "-"), &mut out)?,
                Some(p) if p.as_os_str() == "-" => {
                    decode_log(&db, LogReader::new(std::io::stdin().lock(), "-"), &mut out)?
                }
                Some(p) => decode_log(&db, LogFileReader::open(p)?, &mut out)?,
            };
            out.flush().context("cannot write output")?;
            eprintln!("{}", stats.summary(&dbc));
        }
    }
    Ok(())
}

fn main() -> ExitCode {
    match run(Args::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        // A closed pipe (`| head`) is the reader's choice, not an error.
        Err(e)
            if e.chain().any(|c| {
                c.downcast_ref::<std::io::Error>()
                    .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
            }) =>
        {
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("sideslip: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
