//! sideslipd's configuration: the interface, the DBC, the model, the signal map and the
//! output message, loaded and cross-checked as a whole so `--check-config` and a start
//! or reload report every problem at once.

use std::path::Path;

use crate::can::Database;
use crate::estimator::output_frame::{GripEncoder, OutputEncoder};
use crate::estimator::{Model, Pipeline};
use crate::signals::map::QUANTITIES;

pub use crate::car::CarProfile as DaemonConfig;

/// Default config path of the installed service.
pub const DEFAULT_PATH: &str = "/etc/sideslip/sideslipd.toml";

/// A config with its DBC and model loaded and checked against each other.
#[derive(Clone, Debug)]
pub struct Loaded {
    /// The config.
    pub config: DaemonConfig,
    /// Its DBC.
    pub db: Database,
    /// Its model.
    pub model: Model,
    /// The file it came from.
    pub path: std::path::PathBuf,
    /// What loading it warns of (an output identifier a DBC message also has).
    pub warnings: Vec<String>,
}

impl Loaded {
    /// A fresh pipeline and output encoder for this config.
    pub fn pipeline(&self) -> (Pipeline, OutputEncoder) {
        let p = self
            .config
            .pipeline(self.model.clone(), &self.db)
            .expect("checked by Loaded::load");
        let e = OutputEncoder::new(&self.db, &self.config.output_message)
            .expect("checked by Loaded::load");
        (p, e)
    }

    /// A fresh GRIP encoder when the config names a `grip_message`.
    pub fn grip_encoder(&self) -> Option<GripEncoder> {
        self.config
            .grip_encoder(&self.db)
            .expect("checked by Loaded::load")
    }

    /// The IDs the pipeline reads (the kernel-side filters).
    pub fn filter_ids(&self) -> Vec<crate::can::CanId> {
        crate::estimator::assembler::Assembler::new(&self.config.signals, &self.db)
            .expect("checked by Loaded::load")
            .ids()
    }

    /// The definitions of the messages the pipeline reads, by identifier: what of the
    /// DBC a pipeline depends on (the output messages are the encoders').
    pub fn input_messages(&self) -> Vec<(crate::can::CanId, Option<&crate::can::dbc::Message>)> {
        self.filter_ids()
            .into_iter()
            .map(|id| (id, self.db.message(id)))
            .collect()
    }

    /// Loads `path` and everything it names; every problem found, each naming its file
    /// and key.
    pub fn load(path: &Path) -> Result<Loaded, Vec<String>> {
        let config = DaemonConfig::read(path).map_err(|e| vec![e.to_string()])?;
        let (db, warnings) = match config.database_and_warnings() {
            Ok((db, w)) => (Ok(db), w),
            Err(e) => (Err(e.to_string()), Vec::new()),
        };
        let model = Model::load(&config.model).map_err(|e| e.to_string());
        let at = path.display();
        Self::check(config, path, db, model).map(|mut l| {
            l.warnings = warnings.into_iter().map(|w| format!("{at}: {w}")).collect();
            l
        })
    }

    /// Cross-checks a parsed config with the outcome of loading its DBC and model
    /// (split from [`Loaded::load`] so the fuzz target skips the file reads).
    pub fn check(
        config: DaemonConfig,
        path: &Path,
        db: Result<Database, String>,
        model: Result<Model, String>,
    ) -> Result<Loaded, Vec<String>> {
        let at = path.display().to_string();
        let mut problems = Vec::new();
        if config.interface.is_empty() || config.interface.len() > 15 {
            problems.push(format!(
                "{at}: interface = {:?}: expected a network interface name (1 to 15 characters)",
                config.interface
            ));
        }
        if !(config.stats_interval_s >= 0.0 && config.stats_interval_s.is_finite()) {
            problems.push(format!(
                "{at}: stats_interval_s = {}: expected >= 0",
                config.stats_interval_s
            ));
        }
        if let Some(addr) = config.metrics_listen
            && !addr.ip().is_loopback()
        {
            problems.push(format!(
                "{at}: metrics_listen = \"{addr}\": expected a loopback address such as 127.0.0.1:9464 (the endpoint has no authentication)"
            ));
        }
        if let Err(e) = tracing_subscriber::EnvFilter::try_new(&config.log_level) {
            problems.push(format!("{at}: log_level = {:?}: {e}", config.log_level));
        }
        problems.extend(config.fusion_problems(path));
        problems.extend(config.id_problems(path));
        let db = db
            .map_err(|e| problems.push(format!("{at}: dbc: {e}")))
            .ok();
        let model = model
            .map_err(|e| problems.push(format!("{at}: model: {e}")))
            .ok();
        if config.dbc.is_empty() {
            problems.push(format!(
                "{at}: dbc = []: the daemon needs the DBC file(s) of the car's bus and of the output message"
            ));
        }
        if config.signals.reference.is_none() {
            problems.push(format!(
                "{at}: signals.reference: missing: the message whose arrival triggers an estimate"
            ));
        }
        for q in QUANTITIES {
            if let Some(s) = config.signals.source(q)
                && s.signal.is_none()
                && s.column.is_some()
            {
                problems.push(format!(
                    "{at}: signals.{}: only a measurement-file column: the daemon needs signal = \"MESSAGE.SIGNAL\"",
                    q.key()
                ));
            }
        }
        if let Some(db) = &db {
            for p in config.signals.problems(db) {
                problems.push(format!("{at}: signals.{p}"));
            }
            if let Err(e) = OutputEncoder::new(db, &config.output_message) {
                problems.push(format!("{at}: output_message: {e}"));
            }
        }
        problems.extend(config.grip_problems(
            path,
            db.as_ref(),
            model.as_ref().map(|m| (config.model.as_path(), m)),
        ));
        if problems.is_empty()
            && let (Some(db), Some(model)) = (&db, &model)
            && let Err(e) = config.pipeline(model.clone(), db)
        {
            problems.push(format!("{at}: the model does not fit the signal map: {e}"));
        }
        match (problems.is_empty(), db, model) {
            (true, Some(db), Some(model)) => Ok(Loaded {
                config,
                db,
                model,
                path: path.to_owned(),
                warnings: Vec::new(),
            }),
            _ => Err(problems),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_bench_config_loads_and_bad_ones_list_every_problem() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let ok = Loaded::load(&root.join("config/sideslipd.toml")).expect("shipped config");
        assert_eq!(ok.config.interface, "vcan0");
        // Copies live elsewhere: the shipped relative paths made absolute.
        let text = std::fs::read_to_string(root.join("config/sideslipd.toml"))
            .unwrap()
            .replace("\"../", &format!("\"{}/", root.display()));
        let dir = tempfile::tempdir().unwrap();
        let bad = text
            .replace(
                &format!("{}/models/default.json", root.display()),
                "/nonexistent/missing.json",
            )
            .replace("IMU.AY", "IMU.LATERAL")
            .replace(
                "output_message = \"SIDESLIP\"",
                "output_message = \"BETA_OUT\"",
            );
        let p = dir.path().join("bad.toml");
        std::fs::write(&p, bad).unwrap();
        let problems = Loaded::load(&p).unwrap_err();
        let all = problems.join("\n");
        assert!(
            all.contains("model: cannot read model file /nonexistent/missing.json"),
            "{all}"
        );
        assert!(
            all.contains("signals.ay: message IMU has no signal LATERAL"),
            "{all}"
        );
        assert!(
            all.contains("output_message: output message BETA_OUT is not in the DBC"),
            "{all}"
        );
        let exposed = format!("metrics_listen = \"0.0.0.0:9464\"\n{text}");
        std::fs::write(&p, exposed).unwrap();
        let all = Loaded::load(&p).unwrap_err().join("\n");
        assert!(
            all.contains("metrics_listen = \"0.0.0.0:9464\": expected a loopback address"),
            "{all}"
        );
        let local = format!("metrics_listen = \"[::1]:9464\"\n{text}");
        std::fs::write(&p, local).unwrap();
        assert!(Loaded::load(&p).is_ok());
        // An output message longer than a classic frame is refused, not sent broken.
        let dbc = std::fs::read_to_string(root.join("dbc/sideslip.dbc"))
            .unwrap()
            .replace("BO_ 688 SIDESLIP: 8", "BO_ 688 SIDESLIP: 12");
        std::fs::write(dir.path().join("fd.dbc"), dbc).unwrap();
        let fd = text.replace(
            &format!("dbc = \"{}/dbc/sideslip.dbc\"", root.display()),
            &format!("dbc = {:?}", dir.path().join("fd.dbc")),
        );
        std::fs::write(&p, fd).unwrap();
        let all = Loaded::load(&p).unwrap_err().join("\n");
        assert!(
            all.contains("output message SIDESLIP is 12 bytes: expected at most 8"),
            "{all}"
        );
        std::fs::write(&p, format!("surprise = 1\n{text}")).unwrap();
        let all = Loaded::load(&p).unwrap_err().join("\n");
        assert!(all.contains("unknown field `surprise`"), "{all}");
    }

    /// `grip_message`: absent, no GRIP encoder; a message not in the DBC, or a model
    /// without grip parameters, is a problem naming the key, the message and the model.
    #[test]
    fn grip_message_needs_its_message_in_the_dbc_and_a_model_with_grip() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let dir = tempfile::tempdir().unwrap();
        // The shipped model with and without the friction estimator's parameters.
        let mut model = Model::load(&root.join("models/default.json")).unwrap();
        model.grip = Some(crate::estimator::grip::GripParams::for_vehicle(
            &crate::vehicle::VehicleParams::default_sedan(),
        ));
        let with = dir.path().join("with-grip.json");
        std::fs::write(&with, model.to_json()).unwrap();
        model.grip = None;
        let without = dir.path().join("without-grip.json");
        std::fs::write(&without, model.to_json()).unwrap();
        let text = std::fs::read_to_string(root.join("config/sideslipd.toml"))
            .unwrap()
            .replace("\"../", &format!("\"{}/", root.display()));
        let commented = "# grip_message = \"GRIP\"";
        assert!(
            text.contains(commented),
            "config/sideslipd.toml lists grip_message"
        );
        let p = dir.path().join("grip.toml");
        let config = |model: &Path, grip: &str| {
            let t = text
                .replace(
                    &format!("{}/models/default.json", root.display()),
                    model.to_str().unwrap(),
                )
                .replace(commented, grip);
            std::fs::write(&p, t).unwrap();
            Loaded::load(&p)
        };
        let off = config(&with, "").expect("no grip_message");
        assert!(off.grip_encoder().is_none());
        let on = config(&with, "grip_message = \"GRIP\"").expect("GRIP and a grip model");
        assert!(on.grip_encoder().is_some());
        let all = config(&without, "grip_message = \"GRIPX\"")
            .unwrap_err()
            .join("\n");
        let at = p.display();
        assert!(
            all.contains(&format!(
                "{at}: grip_message = \"GRIPX\": output message GRIPX is not in the DBC"
            )),
            "{all}"
        );
        assert!(
            all.contains(&format!(
                "{at}: grip_message = \"GRIPX\": the model {} has no `grip` section",
                without.display()
            )) && all.contains("retrain it with a `vehicle` file"),
            "{all}"
        );
        // A model without grip is no problem while GRIP is not asked for.
        assert!(config(&without, "").is_ok());
    }
}
