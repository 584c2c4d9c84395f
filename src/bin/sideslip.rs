//! `sideslip`: offline tools of the sideslip soft sensor.

use std::io::{BufReader, BufWriter};
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use sideslip::can::{CanId, Database};
use sideslip::estimator::features::{CHANNELS, InputName, MEASURED};
use sideslip::estimator::{Model, SignalMap};
use sideslip::eval;
use sideslip::output::AtomicFile;
use sideslip::tools::capture::capture;
use sideslip::tools::decode::decode_log;
use sideslip::tools::replay::replay;
use sideslip::train::dataset::Dataset;
use sideslip::train::ensemble::{self, TrainConfig, simulate_dataset};
use sideslip::vehicle::VehicleParams;
use std::time::Instant;

fn shipped_db() -> Database {
    Database::parse(sideslip::sim::frames::SIDESLIP_DBC, "dbc/sideslip.dbc")
        .expect("shipped DBC is valid")
}

#[derive(Parser, Debug)]
#[command(version, about = "Offline tools of the sideslip soft sensor")]
struct Args {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Capture frames from a SocketCAN interface to a candump log (stdout), surviving the
    /// interface going down or being re-created.
    Capture {
        /// Interface, e.g. vcan0.
        #[arg(long)]
        interface: String,
        /// Only these identifiers (hex, e.g. 0A0,130; 8 digits for extended), filtered in the kernel.
        #[arg(long, value_delimiter = ',')]
        ids: Vec<String>,
        /// Stop after this many seconds.
        #[arg(long)]
        duration: Option<f64>,
        /// Stop after this many frames.
        #[arg(long)]
        count: Option<u64>,
    },
    /// Decode a candump log with a DBC: one JSON object per frame on stdout.
    Decode {
        /// DBC file.
        #[arg(long)]
        dbc: PathBuf,
        /// candump log (`-` or absent: standard input).
        #[arg(long)]
        log: Option<PathBuf>,
    },
    /// Simulate the configured training drives through the feature pipeline and write
    /// the dataset as CSV (the inputs, then beta_deg).
    Dataset {
        /// Training config.
        #[arg(long, default_value = "config/train.toml")]
        config: PathBuf,
        /// Output CSV.
        #[arg(long)]
        out: PathBuf,
    },
    /// Train the NNLI ensemble (Levenberg-Marquardt) and write a model file.
    Train {
        /// Training config.
        #[arg(long, default_value = "config/train.toml")]
        config: PathBuf,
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
        /// Model file to write.
        #[arg(long)]
        out: PathBuf,
    },
    /// Evaluate a model and the baselines on the test maneuvers: table, targets, plots.
    Eval {
        /// Model file.
        #[arg(long, default_value = DEFAULT_MODEL)]
        model: PathBuf,
        /// Only the paper's two maneuvers (90 km/h, mu 0.4), both tyre models.
        #[arg(long)]
        paper: bool,
        /// Print JSON instead of the table.
        #[arg(long)]
        json: bool,
        /// Directory for the plots (SVG, and PNG when a font is found).
        #[arg(long, default_value = "out/eval")]
        plots: PathBuf,
        /// Sensor-noise seed.
        #[arg(long, default_value_t = 7)]
        seed: u64,
    },
    /// Run the estimator over a candump log; write its SIDESLIP frames as a candump log.
    Replay {
        /// Input candump log.
        #[arg(long)]
        log: PathBuf,
        /// Model file.
        #[arg(long, default_value = DEFAULT_MODEL)]
        model: PathBuf,
        /// DBC of the input and output frames.
        #[arg(long, default_value = "dbc/sideslip.dbc")]
        dbc: PathBuf,
        /// Output candump log.
        #[arg(long)]
        out: PathBuf,
    },
    /// Choose the derivative inputs by greedy forward selection (README: ablation).
    Ablation {
        /// Training config (its data, seed, hidden, differentiator).
        #[arg(long, default_value = "config/train.toml")]
        config: PathBuf,
        /// Override lm.max_epochs.
        #[arg(long, default_value_t = 100)]
        epochs: usize,
        /// Derivatives to choose.
        #[arg(long, default_value_t = 4)]
        rounds: usize,
    },
}

const DEFAULT_MODEL: &str = "models/default.json";

fn parse_id(s: &str) -> anyhow::Result<CanId> {
    let v = u32::from_str_radix(s, 16)
        .map_err(|_| anyhow::anyhow!("--ids: `{s}` is not a hex CAN identifier"))?;
    match s.len() {
        1..=3 => CanId::standard(v).ok_or_else(|| anyhow::anyhow!("--ids: {s} exceeds 0x7FF")),
        8 => CanId::extended(v).ok_or_else(|| anyhow::anyhow!("--ids: {s} exceeds 29 bits")),
        _ => anyhow::bail!("--ids: `{s}`: give 3 hex digits (standard) or 8 (extended)"),
    }
}

fn run(args: Args) -> anyhow::Result<()> {
    match args.command {
        Command::Dataset { config, out } => {
            let cfg = TrainConfig::load(&config)?;
            let t = Instant::now();
            let d = simulate_dataset(&cfg, &VehicleParams::default_sedan(), &shipped_db())?;
            d.write_csv(&out)?;
            eprintln!(
                "{} rows of {} inputs written to {} in {:.1} s",
                d.len(),
                d.names.len(),
                out.display(),
                t.elapsed().as_secs_f64()
            );
            Ok(())
        }
        Command::Train {
            config,
            data,
            epochs,
            hidden,
            nets,
            seed,
            out,
        } => {
            let mut cfg = TrainConfig::load(&config)?;
            if let Some(e) = epochs {
                cfg.lm.max_epochs = e;
            }
            if let Some(h) = hidden {
                cfg.hidden = h;
            }
            if let Some(n) = nets {
                cfg.nets = n;
            }
            if let Some(s) = seed {
                cfg.seed = s;
            }
            let t = Instant::now();
            let (d, what) = match &data {
                Some(p) => (Dataset::read_csv(p)?, format!("CSV {}", p.display())),
                None => (
                    simulate_dataset(&cfg, &VehicleParams::default_sedan(), &shipped_db())?,
                    format!(
                        "{} training drives of {} s, seeds {}.., tyres {:?}, every {} IMU frame(s)",
                        cfg.data.drives,
                        cfg.data.drive_duration_s,
                        cfg.data.first_seed,
                        cfg.data.tires,
                        cfg.data.every
                    ),
                ),
            };
            eprintln!(
                "{} samples ({what}) in {:.1} s",
                d.len(),
                t.elapsed().as_secs_f64()
            );
            let bar = ProgressBar::new((cfg.nets * cfg.lm.max_epochs) as u64);
            bar.set_style(
                ProgressStyle::with_template(
                    "{elapsed_precise} [{bar:30}] {pos}/{len} epochs {msg}",
                )?
                .progress_chars("=> "),
            );
            let max_epochs = cfg.lm.max_epochs as u64;
            let trained = ensemble::train(&cfg, &d, &what, |k, e, mse, mu| {
                bar.set_position(k as u64 * max_epochs + e as u64);
                bar.set_message(format!(
                    "net {}/{}: epoch {e}, mse {mse:.3e}, mu {mu:.0e}",
                    k + 1,
                    cfg.nets
                ));
            })?;
            bar.finish_and_clear();
            for (k, r) in trained.model.training.nets.iter().enumerate() {
                eprintln!(
                    "net {}: {} epochs ({:?}, best {}), training MSE {:.4e}, validation MSE {:.4e} (RMSE {:.3} deg)",
                    k + 1,
                    r.epochs,
                    r.stop,
                    r.best_epoch,
                    r.train_mse,
                    r.val_mse,
                    r.val_rmse_deg
                );
            }
            trained.model.save(&out)?;
            eprintln!(
                "wrote {} in {:.1} s wall time",
                out.display(),
                t.elapsed().as_secs_f64()
            );
            Ok(())
        }
        Command::Eval {
            model,
            paper,
            json,
            plots,
            seed,
        } => {
            let m = Model::load(&model)?;
            let params = VehicleParams::default_sedan();
            let db = shipped_db();
            let cases = if paper {
                eval::paper_cases()
            } else {
                eval::all_cases()
            };
            let mut results = Vec::new();
            let mut files = Vec::new();
            for case in &cases {
                let (r, trace) = eval::run_case(case, &m, &params, &db, seed)?;
                files.extend(eval::plots::write(
                    &plots,
                    &case.stem(),
                    &trace,
                    &case.label(),
                )?);
                results.push(r);
            }
            let targets = eval::report::targets(&results);
            if json {
                let v =
                    serde_json::json!({ "model": model, "results": results, "targets": targets });
                println!("{}", serde_json::to_string_pretty(&v)?);
            } else {
                print!("{}", eval::report::table(&results));
                println!();
                for t in &targets {
                    println!(
                        "[{}] {}{}",
                        if t.met { "met" } else { "MISSED" },
                        t.name,
                        if t.met {
                            String::new()
                        } else {
                            format!(": {}", t.detail)
                        }
                    );
                }
                println!("\nplots: {} files in {}", files.len(), plots.display());
            }
            Ok(())
        }
        Command::Replay {
            log,
            model,
            dbc,
            out,
        } => {
            let m = Model::load(&model)?;
            let db = Database::load(&dbc)?;
            let map = SignalMap::sideslip_dbc(VehicleParams::default_sedan().steering_ratio);
            let file = AtomicFile::create(&out)?;
            let stats = replay(&log, m, &map, &db, "SIDESLIP", file.writer()?)?;
            file.commit()?;
            let c = stats.inputs;
            eprintln!(
                "{} frames in, {} SIDESLIP frames out ({} valid); inputs: {} used, {} ignored, {} wrong length, {} CRC errors, {} counter errors",
                stats.frames,
                stats.estimates,
                stats.valid,
                c.accepted,
                c.ignored,
                c.wrong_length,
                c.crc_errors,
                c.counter_errors
            );
            Ok(())
        }
        Command::Ablation {
            config,
            epochs,
            rounds,
        } => {
            let mut cfg = TrainConfig::load(&config)?;
            cfg.lm.max_epochs = epochs;
            cfg.inputs = MEASURED
                .iter()
                .copied()
                .chain(CHANNELS.iter().map(|c| InputName::rate(*c)))
                .collect();
            let all = simulate_dataset(&cfg, &VehicleParams::default_sedan(), &shipped_db())?;
            eprintln!(
                "{} samples; one member per candidate, {epochs} epochs, fold 0 validation",
                all.len()
            );
            sideslip::train::ablation::forward_selection(&cfg, &all, rounds, |t| {
                println!(
                    "round {}: val RMSE {:.4} deg with +{}",
                    t.round,
                    t.val_rmse_deg,
                    t.inputs.last().map(String::as_str).unwrap_or("")
                );
            })?;
            Ok(())
        }
        Command::Capture {
            interface,
            ids,
            duration,
            count,
        } => {
            let ids = ids
                .iter()
                .map(|s| parse_id(s))
                .collect::<anyhow::Result<Vec<_>>>()?;
            if let Some(d) = duration
                && !(d > 0.0 && d.is_finite())
            {
                anyhow::bail!("--duration {d}: must be a positive number of seconds");
            }
            let rt = tokio::runtime::Builder::new_current_thread()
                .enable_all()
                .build()?;
            let stdout = std::io::stdout();
            let out = BufWriter::new(stdout.lock());
            let stats = rt.block_on(capture(
                &interface,
                &ids,
                duration.map(std::time::Duration::from_secs_f64),
                count,
                out,
            ))?;
            eprintln!(
                "captured {} frames on {interface}; {} error frames; interface restored {} times",
                stats.frames, stats.faults, stats.restored
            );
            Ok(())
        }
        Command::Decode { dbc, log } => {
            let db = Database::load(&dbc)?;
            let stdout = std::io::stdout();
            let mut out = BufWriter::with_capacity(1 << 16, stdout.lock());
            let stats: sideslip::tools::decode::DecodeStats = match log.as_deref() {
                None => decode_log(&db, std::io::stdin().lock(), "-", &mut out)?,
                Some(p) if p.as_os_str() == "-" => {
                    decode_log(&db, std::io::stdin().lock(), "-", &mut out)?
                }
                Some(p) => {
                    let f = std::fs::File::open(p)
                        .with_context(|| format!("{}: cannot open log", p.display()))?;
                    decode_log(
                        &db,
                        BufReader::with_capacity(1 << 16, f),
                        &p.display().to_string(),
                        &mut out,
                    )?
                }
            };
            std::io::Write::flush(&mut out).context("cannot write output")?;
            eprintln!(
                "decoded {} frames; skipped {} with IDs not in {}, {} remote/error frames, {} shorter than their message",
                stats.decoded,
                stats.unknown_id,
                dbc.display(),
                stats.not_data,
                stats.too_short
            );
            Ok(())
        }
    }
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
