//! `sideslip`'s command line: the offline tools' subcommands and their arguments
//! ([`crate::tools::run`] runs them).

use std::path::PathBuf;

use clap::{Parser, Subcommand};

use crate::can::frame::CanId;
use crate::logs::any::LogFormat;
use crate::recorded::{DriveFile, MIN_SPEED_MPS, Window};

/// `sideslip`'s arguments.
#[derive(Parser, Debug)]
#[command(version, about = "Offline tools of the sideslip soft sensor")]
pub struct Args {
    /// The subcommand.
    #[command(subcommand)]
    pub command: Command,
}

/// A subcommand with its arguments.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Fit BETA_SIGMA per situation to a model's residuals on its training config's
    /// [published_sigma] drives and write the model with it (the members untouched);
    /// `train` does this too.
    Calibrate(CalibrateArgs),
    /// Capture frames from a SocketCAN interface to a candump, ASC, BLF or MF4 log (stdout, or
    /// --out), surviving the interface going down or being re-created.
    Capture(CaptureArgs),
    /// Convert a bus log (candump, Vector ASC or BLF, or ASAM MDF 4, recognised by
    /// content) to the format OUT's extension names: .asc, .blf, .mf4, else candump.
    Convert(ConvertArgs),
    /// Decode a bus log (candump, Vector ASC or BLF, or ASAM MDF 4) with a DBC: one JSON object per frame on stdout.
    Decode(DecodeArgs),
    /// Simulate the configured training drives through the feature pipeline and write
    /// the dataset as CSV (the inputs, then beta_deg).
    Dataset(DatasetArgs),
    /// Train the NNLI ensemble (Levenberg-Marquardt) and write a model file.
    Train(TrainArgs),
    /// Evaluate a model and the baselines on the test maneuvers, or on recorded drives
    /// against their reference beta (--log/--csv): table, targets, plots.
    Eval(EvalArgs),
    /// Run the estimator over a bus log as sideslipd would; write its output frames as a
    /// candump log, or ASC when OUT ends in .asc.
    Replay(ReplayArgs),
    /// Fit the single-track model's axle cornering stiffnesses and the yaw inertia to
    /// recorded drives with a reference beta; write a vehicle file.
    Identify(IdentifyArgs),
    /// Choose the derivative inputs by greedy forward selection (README: ablation).
    Ablation(AblationArgs),
    /// Write the man pages (troff) of sideslip and each subcommand, sideslip-sim and
    /// sideslipd into a folder (the packages install them).
    Man(ManArgs),
}

/// `sideslip man`.
#[derive(clap::Args, Debug)]
pub struct ManArgs {
    /// Folder to write the pages into (made if missing).
    #[arg(long)]
    pub out: PathBuf,
}

/// `sideslip calibrate`.
#[derive(clap::Args, Debug)]
pub struct CalibrateArgs {
    /// Training config (its [published_sigma] drives, car profile and vehicle file).
    #[arg(long, default_value = "config/train.toml")]
    pub config: PathBuf,
    /// Model file to calibrate.
    #[arg(long)]
    pub model: PathBuf,
    /// Model file to write (may be --model).
    #[arg(long)]
    pub out: PathBuf,
    /// Print the report as JSON on standard output.
    #[arg(long)]
    pub json: bool,
}

/// `sideslip capture`.
#[derive(clap::Args, Debug)]
pub struct CaptureArgs {
    /// Output format: candump, asc, blf or mf4 (default: from --out's extension, else
    /// candump). BLF and MF4 need --out: their headers are completed at the end.
    #[arg(long, value_parser = parse_log_format)]
    pub format: Option<LogFormat>,
    /// Write the log to this file as frames arrive (default: standard output).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Interface, e.g. vcan0.
    #[arg(long)]
    pub interface: String,
    /// Only these identifiers (hex, e.g. 0A0,130; 8 digits for extended), filtered in the kernel.
    #[arg(long, value_delimiter = ',', value_parser = parse_id)]
    pub ids: Vec<CanId>,
    /// Stop after this many seconds.
    #[arg(long, value_parser = parse_seconds)]
    pub duration: Option<f64>,
    /// Stop after this many frames.
    #[arg(long)]
    pub count: Option<u64>,
}

/// `sideslip convert`.
#[derive(clap::Args, Debug)]
pub struct ConvertArgs {
    /// Input log.
    pub input: PathBuf,
    /// Output log (written whole or not at all).
    pub output: PathBuf,
}

/// `sideslip decode`.
#[derive(clap::Args, Debug)]
pub struct DecodeArgs {
    /// DBC file.
    #[arg(long)]
    pub dbc: PathBuf,
    /// Bus log: candump, Vector ASC or BLF, or ASAM MDF 4 (`-` or absent: a candump log on standard input).
    #[arg(long)]
    pub log: Option<PathBuf>,
}

/// `sideslip dataset`.
#[derive(clap::Args, Debug)]
pub struct DatasetArgs {
    /// Training config.
    #[arg(long, default_value = "config/train.toml")]
    pub config: PathBuf,
    /// Vehicle file of the simulated drives (default: the training config's `vehicle`).
    #[arg(long)]
    pub vehicle: Option<PathBuf>,
    /// Output CSV.
    #[arg(long)]
    pub out: PathBuf,
    /// Print the report (rows, coverage) as JSON on standard output.
    #[arg(long)]
    pub json: bool,
}

/// `sideslip train`.
#[derive(clap::Args, Debug)]
pub struct TrainArgs {
    /// Training config.
    #[arg(long, default_value = "config/train.toml")]
    pub config: PathBuf,
    /// Vehicle file of the simulated drives (default: the training config's `vehicle`).
    #[arg(long)]
    pub vehicle: Option<PathBuf>,
    /// Train on this CSV (from `sideslip dataset`) instead of simulating.
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Override lm.max_epochs.
    #[arg(long)]
    pub epochs: Option<usize>,
    /// Override hidden.
    #[arg(long)]
    pub hidden: Option<usize>,
    /// Override nets.
    #[arg(long)]
    pub nets: Option<usize>,
    /// Override seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Worker threads (default: one per core; the model is the same for any count).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Model file to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Print the report (data, folds, members, coverage) as JSON on standard output.
    #[arg(long)]
    pub json: bool,
}

/// `sideslip eval`.
#[derive(clap::Args, Debug)]
pub struct EvalArgs {
    /// Model file (default: the car profile's model, else models/default.json).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Car profile (sideslipd config) whose DBC and signal map read the drives
    /// (default: the simulated car).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Vehicle file: the simulated car, and the linear KF's and EKF's parameters
    /// (for recorded drives they run only when it is given).
    #[arg(long)]
    pub vehicle: Option<PathBuf>,
    /// Recorded drives: scored against beta_reference instead of the simulated maneuvers.
    #[command(flatten)]
    pub drives: DriveArgs,
    /// Recorded drives: instants below this speed are not scored, m/s.
    #[arg(long, default_value_t = MIN_SPEED_MPS)]
    pub min_speed: f64,
    /// Recorded drives (--csv): read the signals through worse sensors, e.g.
    /// ay-noise=4,vx-lowpass=2,vx-delay=0.1,vx-scale=1.01 (keys: ay-noise m/s2 RMS,
    /// vx-lowpass Hz, vx-delay s, vx-scale, seed).
    #[arg(long, value_parser = clap::value_parser!(crate::recorded::degrade::Degrade))]
    pub degrade: Option<crate::recorded::degrade::Degrade>,
    /// Only the paper's two maneuvers (90 km/h, mu 0.4), both tyre models.
    #[arg(long, conflicts_with_all = ["generalization", "friction"])]
    pub paper: bool,
    /// The generalization suite instead of the test maneuvers: other cars (mass, CG,
    /// tyres), worse sensors, low-speed tight turns, braking in a turn; on sensor seeds
    /// 201-220 unless --first-seed says otherwise.
    #[arg(long, conflicts_with = "friction")]
    pub generalization: bool,
    /// The friction suite instead of the test maneuvers: the road turning wet and dry
    /// in a slalom, circles on mu 0.2-1.0, lane changes, a mixed drive; mu-hat against
    /// the truth; on sensor seeds 301-320 unless --first-seed says otherwise.
    #[arg(long)]
    pub friction: bool,
    /// Print JSON instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Directory for the plots (SVG, and PNG when a font is found).
    #[arg(long, default_value = "out/eval")]
    pub plots: PathBuf,
    /// Sensor seeds: every simulated case runs once per seed, first-seed to
    /// first-seed + seeds - 1 (training drives use seeds 1000 and up).
    #[arg(long, default_value_t = 20)]
    pub seeds: u64,
    /// First sensor seed (default: 1; with --generalization 201; with --friction 301).
    #[arg(long)]
    pub first_seed: Option<u64>,
}

/// `sideslip replay`.
#[derive(clap::Args, Debug)]
pub struct ReplayArgs {
    /// Input bus log: candump, Vector ASC or BLF, or ASAM MDF 4.
    #[arg(long)]
    pub log: PathBuf,
    /// Car profile (sideslipd config): DBC, signal map, output message, model.
    #[arg(long, default_value = "config/sideslipd.toml")]
    pub config: PathBuf,
    /// Model file (default: the car profile's).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Output candump log (`-`: standard output).
    #[arg(long)]
    pub out: PathBuf,
}

/// `sideslip identify`.
#[derive(clap::Args, Debug)]
pub struct IdentifyArgs {
    /// Car profile whose signal map reads the drives.
    #[arg(long)]
    pub config: PathBuf,
    /// Base vehicle file: mass and CG position (kept), and every other parameter.
    #[arg(long)]
    pub vehicle: PathBuf,
    /// The drives, with a reference beta.
    #[command(flatten)]
    pub drives: DriveArgs,
    /// Instants with |ay| above this (m/s^2) are outside the tyres' linear range.
    #[arg(long, default_value_t = 4.0)]
    pub max_ay: f64,
    /// Print the fit as JSON.
    #[arg(long)]
    pub json: bool,
    /// Vehicle file to write.
    #[arg(long)]
    pub out: PathBuf,
}

/// `sideslip ablation`.
#[derive(clap::Args, Debug)]
pub struct AblationArgs {
    /// Training config (its data, seed, hidden, differentiator).
    #[arg(long, default_value = "config/train.toml")]
    pub config: PathBuf,
    /// Vehicle file of the simulated drives (default: the training config's `vehicle`).
    #[arg(long)]
    pub vehicle: Option<PathBuf>,
    /// Override lm.max_epochs (each candidate's training).
    #[arg(long)]
    pub epochs: Option<usize>,
    /// Derivatives to choose.
    #[arg(long, default_value_t = 4)]
    pub rounds: usize,
}

/// Recorded drives on the command line: logs and CSVs, and the window of each.
#[derive(clap::Args, Debug)]
pub struct DriveArgs {
    /// Recorded drive, a bus log: candump, Vector ASC or BLF, or ASAM MDF 4 (repeatable).
    #[arg(long)]
    pub log: Vec<PathBuf>,
    /// Recorded drive, a measurement CSV, gzip allowed (repeatable).
    #[arg(long)]
    pub csv: Vec<PathBuf>,
    /// Window start, s after each drive's first sample.
    #[arg(long)]
    pub from: Option<f64>,
    /// Window end, s after each drive's first sample.
    #[arg(long)]
    pub to: Option<f64>,
}

impl DriveArgs {
    /// The drives: the logs, then the CSVs.
    pub fn files(&self) -> Vec<DriveFile> {
        self.log
            .iter()
            .cloned()
            .map(DriveFile::Log)
            .chain(self.csv.iter().cloned().map(DriveFile::Csv))
            .collect()
    }

    /// The window of each drive, checked.
    pub fn window(&self) -> anyhow::Result<Window> {
        Window::new(self.from, self.to).map_err(anyhow::Error::msg)
    }
}

/// `--format`: a log format's name.
pub fn parse_log_format(s: &str) -> Result<LogFormat, String> {
    match s {
        "candump" => Ok(LogFormat::Candump),
        "asc" => Ok(LogFormat::Asc),
        "blf" => Ok(LogFormat::Blf),
        "mf4" => Ok(LogFormat::Mf4),
        _ => Err(format!("`{s}`: expected candump, asc, blf or mf4")),
    }
}

/// `--ids`: a CAN identifier in hex, 3 digits (standard) or 8 (extended).
pub fn parse_id(s: &str) -> Result<CanId, String> {
    let v = u32::from_str_radix(s, 16).map_err(|_| format!("`{s}` is not a hex CAN identifier"))?;
    match s.len() {
        1..=3 => CanId::standard(v).ok_or_else(|| format!("{s} exceeds 0x7FF")),
        8 => CanId::extended(v).ok_or_else(|| format!("{s} exceeds 29 bits")),
        _ => Err(format!(
            "`{s}`: give 3 hex digits (standard) or 8 (extended)"
        )),
    }
}

/// `--duration`: a positive, finite number of seconds.
pub fn parse_seconds(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(d) if d > 0.0 && d.is_finite() => Ok(d),
        _ => Err(format!("`{s}`: expected a positive number of seconds")),
    }
}
