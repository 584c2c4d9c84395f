//! The car profile: one file that describes a car's bus (its DBC files, which signal
//! feeds each quantity, the output message) and is read by every command, so training,
//! eval, replay and the daemon cannot disagree about the car. It is sideslipd's config
//! file: the daemon adds only its runtime keys (interface, logging, metrics).
//!
//! Relative paths in it resolve against the folder of the file itself, never the
//! working directory, so `sideslipd --check-config` from a shell and the unit agree.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::can::Database;
use crate::estimator::output_frame::{GripEncoder, OutputError};
use crate::estimator::{FusionConfig, Publish};
use crate::signals::SignalMap;

/// config/sideslipd.toml.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CarProfile {
    /// CAN interface, e.g. can0.
    pub interface: String,
    /// DBC file(s) of the input and output frames: the car's own and the one holding
    /// the output message. Empty for a car known only from measurement files.
    #[serde(deserialize_with = "one_or_many")]
    pub dbc: Vec<PathBuf>,
    /// Model file.
    #[serde(default = "default_model")]
    pub model: PathBuf,
    /// Message the estimates are sent in.
    #[serde(default = "default_output")]
    pub output_message: String,
    /// Message the road-friction estimate is sent in every 50 ms (GRIP in
    /// dbc/sideslip.dbc); absent: none is sent. The model must carry `grip` parameters.
    #[serde(default)]
    pub grip_message: Option<String>,
    /// The identifier `output_message` is sent with on this bus (e.g. 0x3A0), instead
    /// of its DBC's: for a bus where another ECU already sends on 0x2B0. Absent: the
    /// DBC's.
    #[serde(default)]
    pub output_id: Option<u32>,
    /// The same for `grip_message`.
    #[serde(default)]
    pub grip_id: Option<u32>,
    /// tracing filter, e.g. `info` or `sideslip=debug`.
    #[serde(default = "default_log_level")]
    pub log_level: String,
    /// Seconds between stats lines (0: none).
    #[serde(default = "default_stats")]
    pub stats_interval_s: f64,
    /// Prometheus scrape endpoint, e.g. `127.0.0.1:9464`; loopback only; absent: off.
    #[serde(default)]
    pub metrics_listen: Option<SocketAddr>,
    /// Where sideslipd keeps what it learned of the car across restarts (the physical
    /// model's axles: [`crate::daemon::state`]), e.g. `/var/lib/sideslip/state.json`;
    /// absent: relearned from the car file at every start.
    #[serde(default)]
    pub state_file: Option<PathBuf>,
    /// Which signals feed the estimator.
    pub signals: SignalMap,
    /// Which estimate BETA and BETA_SIGMA carry: `fused` (default) or `nnli`.
    #[serde(default)]
    pub estimate: Publish,
    /// Settings of the fused estimate (`[fusion]`, every key optional).
    #[serde(default)]
    pub fusion: FusionConfig,
}

fn one_or_many<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Vec<PathBuf>, D::Error> {
    #[derive(Deserialize)]
    #[serde(untagged, expecting = "a DBC path or a list of DBC paths")]
    enum OneOrMany {
        One(PathBuf),
        Many(Vec<PathBuf>),
    }
    Ok(match OneOrMany::deserialize(d)? {
        OneOrMany::One(p) => vec![p],
        OneOrMany::Many(v) => v,
    })
}

fn default_model() -> PathBuf {
    "models/default.json".into()
}
fn default_output() -> String {
    "SIDESLIP".into()
}
fn default_log_level() -> String {
    "info".into()
}
fn default_stats() -> f64 {
    10.0
}

/// `p` against the folder of the config file `config` (absolute paths unchanged).
pub fn resolve(config: &Path, p: &Path) -> PathBuf {
    if p.is_absolute() {
        return p.to_owned();
    }
    match config.parent() {
        Some(dir) if !dir.as_os_str().is_empty() => dir.join(p),
        _ => p.to_owned(),
    }
}

impl CarProfile {
    /// Reads `path` with its relative paths resolved against its folder.
    pub fn read(path: &Path) -> Result<CarProfile, crate::config_file::ConfigError> {
        let (mut c, _): (CarProfile, _) = crate::config_file::read_toml(path)?;
        c.resolve_paths(path);
        Ok(c)
    }

    /// Resolves the DBC and model paths against the folder of `path`.
    pub fn resolve_paths(&mut self, path: &Path) {
        for d in &mut self.dbc {
            *d = resolve(path, d);
        }
        self.model = resolve(path, &self.model);
        if let Some(s) = &mut self.state_file {
            *s = resolve(path, s);
        }
    }

    /// The estimator pipeline for `model` on this car's map and `db`, with its fusion
    /// settings and published estimate.
    pub fn pipeline(
        &self,
        model: crate::estimator::Model,
        db: &Database,
    ) -> Result<crate::estimator::Pipeline, crate::estimator::pipeline::PipelineError> {
        Ok(crate::estimator::Pipeline::new(model, &self.signals, db)?
            .with_fusion(self.fusion.clone(), self.estimate))
    }

    /// Every problem of the `[fusion]` table, each naming `path` and the key.
    pub fn fusion_problems(&self, path: &Path) -> Vec<String> {
        self.fusion
            .problems()
            .into_iter()
            .map(|(k, what)| format!("{}: fusion.{k}: expected {what}", path.display()))
            .collect()
    }

    /// Every problem of `grip_message` (none when it is absent), each naming `path` and
    /// the key: its message must be in `db` with the GRIP signals, and the model (loaded
    /// from `model_path`) must carry the friction estimator's parameters. A `None` was
    /// not loaded (its own problem is reported elsewhere).
    pub fn grip_problems(
        &self,
        path: &Path,
        db: Option<&Database>,
        model: Option<(&Path, &crate::estimator::Model)>,
    ) -> Vec<String> {
        let Some(name) = &self.grip_message else {
            return Vec::new();
        };
        let at = path.display();
        let mut problems = Vec::new();
        if let Some(db) = db
            && let Err(e) = GripEncoder::new(db, name)
        {
            problems.push(format!("{at}: grip_message = {name:?}: {e}"));
        }
        if let Some((model_path, model)) = model
            && model.grip.is_none()
        {
            problems.push(format!(
                "{at}: grip_message = {name:?}: the model {} has no `grip` section (the friction estimator's car parameters): retrain it with a `vehicle` file in the training config (sideslip train), or remove grip_message",
                model_path.display()
            ));
        }
        problems
    }

    /// The GRIP encoder `grip_message` asks for (None when absent), for a profile whose
    /// [`CarProfile::grip_problems`] are none.
    pub fn grip_encoder(&self, db: &Database) -> Result<Option<GripEncoder>, OutputError> {
        self.grip_message
            .as_deref()
            .map(|name| GripEncoder::new(db, name))
            .transpose()
    }

    /// Loads and merges its DBC files (none: an empty database).
    pub fn database(&self) -> Result<Database, crate::can::DbcError> {
        self.database_and_warnings().map(|(db, _)| db)
    }

    /// `output_id` or `grip_id` beyond a 29-bit identifier, each naming the file and key.
    pub fn id_problems(&self, path: &Path) -> Vec<String> {
        [("output_id", self.output_id), ("grip_id", self.grip_id)]
            .into_iter()
            .filter_map(|(key, id)| {
                let raw = id?;
                output_can_id(raw)
                    .err()
                    .map(|e| format!("{}: {key} = {raw:#x}: {e}", path.display()))
            })
            .collect()
    }

    /// [`CarProfile::database`] with the output messages at `output_id`/`grip_id`, and a
    /// warning for each message of the DBCs whose identifier an output message shares:
    /// that message is dropped (a frame with the identifier is ours), and if another
    /// ECU sends it on this bus, the output needs another identifier.
    pub fn database_and_warnings(&self) -> Result<(Database, Vec<String>), crate::can::DbcError> {
        let mut parts = self
            .dbc
            .iter()
            .map(Database::load)
            .collect::<Result<Vec<_>, _>>()?;
        // (message key, message, identifier key, identifier)
        let outputs: Vec<(&str, &str, &str, Option<u32>)> = [
            Some((
                "output_message",
                self.output_message.as_str(),
                "output_id",
                self.output_id,
            )),
            self.grip_message
                .as_deref()
                .map(|m| ("grip_message", m, "grip_id", self.grip_id)),
        ]
        .into_iter()
        .flatten()
        .collect();
        let mut warnings = Vec::new();
        for (key, name, id_key, id) in outputs {
            // An identifier out of range is [`CarProfile::id_problems`]'.
            if let Some(id) = id.and_then(|raw| output_can_id(raw).ok()) {
                for p in &mut parts {
                    p.relocate(name, id);
                }
            }
            let Some(id) = parts
                .iter()
                .find_map(|p| p.message_by_name(name).map(|m| m.id))
            else {
                continue;
            };
            for p in &mut parts {
                let clash: Vec<String> = p
                    .messages()
                    .iter()
                    .filter(|m| m.id == id && m.name != name)
                    .map(|m| m.name.clone())
                    .collect();
                for other in clash {
                    warnings.push(format!(
                        "{key} {name} is sent as 0x{id}, which {} defines as {other}: {other} is not decoded; if an ECU sends it on this bus, set {id_key} to an identifier free there",
                        p.path.display(),
                    ));
                    p.drop_message(&other);
                }
            }
        }
        Ok((Database::merge(parts)?, warnings))
    }
}

/// An output identifier from a profile: standard up to 0x7FF, else extended up to
/// 0x1FFFFFFF.
fn output_can_id(raw: u32) -> Result<crate::can::CanId, String> {
    match raw {
        0..=0x7FF => Ok(crate::can::CanId::Standard(raw as u16)),
        0x800..=0x1FFF_FFFF => Ok(crate::can::CanId::Extended(raw)),
        _ => Err(format!("{raw:#x} is beyond a 29-bit CAN identifier")),
    }
}

/// A car profile with its DBC files loaded and its signal map checked against them:
/// what the offline commands need (the model is theirs to choose).
#[derive(Clone, Debug)]
pub struct Car {
    /// The profile (paths resolved).
    pub profile: CarProfile,
    /// Its DBC files, merged.
    pub db: Database,
    /// The file it came from.
    pub path: PathBuf,
    /// What loading it warns of (an output identifier a DBC message also has).
    pub warnings: Vec<String>,
}

impl Car {
    /// Loads `path` and its DBC files; every problem of the signal map, each naming the
    /// file and key.
    pub fn load(path: &Path) -> anyhow::Result<Car> {
        let profile = CarProfile::read(path)?;
        let at = path.display();
        let (db, warnings) = profile
            .database_and_warnings()
            .map_err(|e| anyhow::anyhow!("{at}: dbc: {e}"))?;
        let warnings = warnings.into_iter().map(|w| format!("{at}: {w}")).collect();
        let mut list: Vec<String> = profile
            .signals
            .problems(&db)
            .iter()
            .map(|p| format!("{at}: signals.{p}"))
            .collect();
        list.extend(profile.fusion_problems(path));
        list.extend(profile.id_problems(path));
        if !list.is_empty() {
            anyhow::bail!("{}", list.join("\n"));
        }
        Ok(Car {
            profile,
            db,
            path: path.to_owned(),
            warnings,
        })
    }

    /// The signal map.
    pub fn map(&self) -> &SignalMap {
        &self.profile.signals
    }
}
