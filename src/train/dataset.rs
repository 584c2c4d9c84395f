//! Datasets: simulator runs pushed through the estimator's own feature stage (sensor
//! noise, bias and DBC quantisation included), one row per reference frame, with the
//! true β at that frame's instant; and their CSV form (a header naming the inputs, then
//! `beta_deg`), so another trainer can be compared on the very same data.

use std::path::Path;

use anyhow::{Context, bail};

use super::config::TrainConfig;
use super::coverage::{Conditions, Coverage};
use crate::can::{Database, Frame, Timestamp};
use crate::estimator::FeatureStage;
use crate::estimator::features::{Channel, InputName, InputSpec};
use crate::recorded::degrade::Degrade;
use crate::recorded::{DriveFile, Window};
use crate::signals::SignalMap;
use crate::sim::{Scenario, SimSink, TruthRow};

/// Rows of features and targets.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Dataset {
    /// Input names, in column order.
    pub names: Vec<InputName>,
    /// Features, row-major, SI units.
    pub rows: Vec<f64>,
    /// True β, deg.
    pub targets: Vec<f64>,
    /// Where each row came from (empty for a CSV, which does not keep it).
    pub origins: Vec<Origin>,
}

/// Where a row came from: its drive (numbered from 0 in the dataset's order) and what
/// the car was doing.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct Origin {
    /// The drive.
    pub drive: u32,
    /// A recorded drive, not a simulated one.
    pub recorded: bool,
    /// Speed, accelerations, steering, friction.
    pub conditions: Conditions,
}

impl Dataset {
    /// An empty dataset with these columns.
    pub fn new(names: Vec<InputName>) -> Dataset {
        Dataset {
            names,
            ..Dataset::default()
        }
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.targets.len()
    }

    /// True without rows.
    pub fn is_empty(&self) -> bool {
        self.targets.is_empty()
    }

    /// Row `i`.
    pub fn row(&self, i: usize) -> &[f64] {
        let n = self.names.len();
        &self.rows[i * n..(i + 1) * n]
    }

    /// Appends the rows of `other` (same columns); its drives are numbered after this
    /// one's. Origins are kept only while every row has one.
    pub fn extend(&mut self, other: &Dataset) {
        assert_eq!(self.names, other.names, "datasets with different columns");
        if self.origins.len() == self.len() && other.origins.len() == other.len() {
            let first = self.drives() as u32;
            self.origins.extend(other.origins.iter().map(|o| Origin {
                drive: first + o.drive,
                ..*o
            }));
        } else {
            self.origins.clear();
        }
        self.rows.extend_from_slice(&other.rows);
        self.targets.extend_from_slice(&other.targets);
    }

    /// Number of drives the origins name (0 without origins).
    pub fn drives(&self) -> usize {
        self.origins
            .iter()
            .map(|o| o.drive as usize + 1)
            .max()
            .unwrap_or(0)
    }

    /// Where the rows are in the operating envelope; `None` without origins (a CSV).
    pub fn coverage(&self) -> Option<Coverage> {
        (!self.is_empty() && self.origins.len() == self.len()).then(|| {
            let c: Vec<Conditions> = self.origins.iter().map(|o| o.conditions).collect();
            Coverage::of(&c)
        })
    }

    /// Writes the CSV (atomically).
    pub fn write_csv(&self, path: &Path) -> anyhow::Result<()> {
        let file = crate::output::AtomicFile::create(path)?;
        {
            let mut w = csv::Writer::from_writer(file.writer()?);
            let mut header: Vec<String> = self.names.iter().map(|n| n.to_string()).collect();
            header.push("beta_deg".into());
            w.write_record(&header)?;
            let mut rec = Vec::with_capacity(header.len());
            for i in 0..self.len() {
                rec.clear();
                rec.extend(self.row(i).iter().map(|v| v.to_string()));
                rec.push(self.targets[i].to_string());
                w.write_record(&rec)
                    .with_context(|| format!("{}: write failed", path.display()))?;
            }
            w.flush()
                .with_context(|| format!("{}: write failed", path.display()))?;
        }
        file.commit()
    }

    /// Reads a CSV written by [`write_csv`](Dataset::write_csv) (or by anyone else with
    /// the same header); errors name the line and column.
    pub fn read_csv(path: &Path) -> anyhow::Result<Dataset> {
        let mut r = csv::Reader::from_path(path)
            .with_context(|| format!("{}: cannot open", path.display()))?;
        let header = r
            .headers()
            .with_context(|| format!("{}: cannot read the header", path.display()))?
            .clone();
        let cols: Vec<&str> = header.iter().collect();
        if cols.last() != Some(&"beta_deg") || cols.len() < 2 {
            bail!(
                "{}: line 1: the header must name the inputs, then beta_deg as the last column; found {}",
                path.display(),
                cols.join(",")
            );
        }
        let names = cols[..cols.len() - 1]
            .iter()
            .map(|c| c.parse::<InputName>())
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| anyhow::anyhow!("{}: line 1: {e}", path.display()))?;
        let mut d = Dataset::new(names);
        for (k, rec) in r.records().enumerate() {
            let line = k + 2;
            let rec = rec.with_context(|| format!("{}: line {line}", path.display()))?;
            if rec.len() != cols.len() {
                bail!(
                    "{}: line {line}: {} fields, the header has {}",
                    path.display(),
                    rec.len(),
                    cols.len()
                );
            }
            for (c, field) in rec.iter().enumerate() {
                let v: f64 = field
                    .trim()
                    .parse()
                    .ok()
                    .filter(|v: &f64| v.is_finite())
                    .with_context(|| {
                        format!(
                            "{}: line {line}, column {}: expected a finite number, found {field:?}",
                            path.display(),
                            cols[c]
                        )
                    })?;
                if c + 1 == cols.len() {
                    d.targets.push(v);
                } else {
                    d.rows.push(v);
                }
            }
        }
        if d.is_empty() {
            bail!("{}: no data rows", path.display());
        }
        Ok(d)
    }
}

/// Feeds the simulator's frames through the feature stage and pairs each reference
/// frame's features with the truth row of the same simulator step (the frames of a step
/// are sent before its truth row; truth must be at 1 kHz).
struct PairingSink<'a> {
    stage: FeatureStage,
    pending: Option<Vec<f64>>,
    out: &'a mut Dataset,
    every: usize,
    ticks: usize,
    /// Where the mu_hat input comes from: a reference model's pipeline on the same
    /// frames, its own friction estimate (its β the slip reference).
    mu_hat: Option<crate::estimator::Pipeline>,
}

impl SimSink for PairingSink<'_> {
    fn frame(&mut self, timestamp: Timestamp, frame: &Frame) -> anyhow::Result<()> {
        let reference = self.mu_hat.as_mut().and_then(|p| p.push(timestamp, frame));
        if let Some(tick) = self.stage.push(timestamp, frame) {
            if let Some(g) = reference.and_then(|e| e.grip) {
                self.stage.set_mu_hat(g.mu);
            }
            self.ticks += 1;
            // Rows with a stale input (the first frames of a run) would teach nothing.
            if !tick.stale && self.ticks.is_multiple_of(self.every) {
                self.pending = Some(self.stage.features().to_vec());
            }
        }
        Ok(())
    }

    fn truth(&mut self, row: &TruthRow) -> anyhow::Result<()> {
        if let Some(f) = self.pending.take() {
            self.out.rows.extend_from_slice(&f);
            self.out.targets.push(row.beta_deg);
            self.out.origins.push(Origin {
                drive: 0,
                recorded: false,
                conditions: Conditions {
                    speed_mps: row.vx_mps,
                    ax_mps2: row.ax_mps2,
                    ay_mps2: row.ay_mps2,
                    delta_deg: row.delta_deg,
                    mu: Some(row.mu),
                },
            });
        }
        Ok(())
    }
}

/// How a recorded drive becomes rows: its window, every how many scored instants a
/// row, the degradation its signals go through, the friction the user states for it.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct RecordedRows {
    /// The part of the drive.
    pub window: Window,
    /// Keep every n-th scored instant.
    pub every: usize,
    /// Rows below this speed are left out, m/s.
    pub min_speed_mps: f64,
    /// Worse sensors than the car had (measurement files only).
    pub degrade: Option<Degrade>,
    /// The road's friction, when the user knows it (for the coverage report only).
    pub mu: Option<f64>,
}

impl RecordedRows {
    /// Every scored instant of `window` at `min_speed_mps` or faster, as recorded.
    pub fn new(window: Window, min_speed_mps: f64) -> RecordedRows {
        RecordedRows {
            window,
            every: 1,
            min_speed_mps,
            degrade: None,
            mu: None,
        }
    }
}

/// A recorded drive through the feature stage: one row per `every`-th scored instant
/// (inside the window, reference β fresh, at least `min_speed_mps`) whose inputs are
/// not stale, with the reference β as the target and the measured conditions.
pub fn from_recorded(
    file: &DriveFile,
    how: &RecordedRows,
    specs: &[InputSpec],
    map: &SignalMap,
    db: &Database,
) -> anyhow::Result<Dataset> {
    let mut stage = FeatureStage::new(specs, map, db)?;
    let mut out = Dataset::new(specs.iter().map(|s| s.name).collect());
    let mut k = 0usize;
    crate::recorded::walk(
        file,
        map,
        how.window,
        how.min_speed_mps,
        how.degrade,
        &mut stage,
        |i| {
            if i.scored && !i.out.stale {
                if k.is_multiple_of(how.every.max(1)) {
                    out.rows.extend_from_slice(i.stage.features());
                    out.targets.push(i.beta_reference_deg);
                    out.origins.push(Origin {
                        drive: 0,
                        recorded: true,
                        conditions: Conditions {
                            speed_mps: i.stage.channel(Channel::Vx),
                            ax_mps2: i.stage.channel(Channel::Ax),
                            ay_mps2: i.stage.channel(Channel::Ay),
                            delta_deg: i.stage.channel(Channel::Delta).to_degrees(),
                            mu: how.mu,
                        },
                    });
                }
                k += 1;
            }
            Ok(())
        },
    )?;
    if out.is_empty() {
        bail!(
            "{}: no training rows: every scored instant has a stale input (are the model's inputs mapped, and their timeouts long enough?)",
            file.path().display()
        );
    }
    Ok(out)
}

/// Simulates `scenario` (truth forced to 1 kHz) and collects every `every`-th reference
/// frame's features for `specs` with the true β.
pub fn from_scenario(
    scenario: &Scenario,
    specs: &[InputSpec],
    map: &SignalMap,
    db: &Database,
    every: usize,
) -> anyhow::Result<Dataset> {
    from_scenario_with(scenario, specs, map, db, every, None)
}

/// [`from_scenario`], the mu_hat input (if any) from `mu_hat`: a reference model's
/// pipeline run on the same frames.
pub fn from_scenario_with(
    scenario: &Scenario,
    specs: &[InputSpec],
    map: &SignalMap,
    db: &Database,
    every: usize,
    mu_hat: Option<crate::estimator::Pipeline>,
) -> anyhow::Result<Dataset> {
    let mut sc = scenario.clone();
    sc.truth_rate_hz = 1000.0;
    let mut sim = sc.build()?;
    let mut out = Dataset::new(specs.iter().map(|s| s.name).collect());
    let mut sink = PairingSink {
        stage: FeatureStage::new(specs, map, db)?,
        pending: None,
        out: &mut out,
        every: every.max(1),
        ticks: 0,
        mu_hat,
    };
    sim.run(&mut sink)?;
    Ok(out)
}

/// Simulates the configured training drives on the bus of the config's car profile
/// (their frames read with `map` on `db`) and collects the dataset.
pub fn simulate_dataset(
    cfg: &TrainConfig,
    map: &SignalMap,
    db: &Database,
) -> anyhow::Result<Dataset> {
    let specs = cfg.specs();
    let mut all = Dataset::new(cfg.inputs.clone());
    let reference = mu_hat_reference(cfg, map, db)?;
    for k in 0..cfg.data.drives {
        let mut sc = Scenario::named(cfg.data.envelope.maneuver_name());
        sc.seed = cfg.data.first_seed + k as u64;
        sc.duration_s = Some(cfg.data.drive_duration_s);
        sc.tire = cfg.data.tires[k % cfg.data.tires.len()];
        sc.vehicle = cfg.vehicle.clone();
        sc.sensors = (!cfg.data.sensors.is_empty())
            .then(|| cfg.data.sensors[k % cfg.data.sensors.len()].clone());
        // The drives speak the car profile's bus (sideslip-sim --config), so a car's
        // model trains on its own DBC's quantisation.
        sc.car = cfg.car.clone();
        let d = from_scenario_with(&sc, &specs, map, db, cfg.data.every, reference.clone())
            .with_context(|| format!("training drive {k} (seed {})", sc.seed))?;
        if d.is_empty() {
            anyhow::bail!(
                "training drive {k} (seed {}) gave no rows: the car profile's signal map reads none of the simulated frames; set data.drives = 0 for a car known only from recorded drives",
                sc.seed
            );
        }
        all.extend(&d);
    }
    Ok(all)
}

/// The pipeline whose friction estimate fills the mu_hat input of the training rows:
/// `data.mu_hat_reference`'s model with the car profile's fusion (None: no mu_hat input).
/// Its β is that model's, not the one being trained: the best the car has before it.
fn mu_hat_reference(
    cfg: &TrainConfig,
    map: &SignalMap,
    db: &Database,
) -> anyhow::Result<Option<crate::estimator::Pipeline>> {
    let Some(path) = &cfg.data.mu_hat_reference else {
        return Ok(None);
    };
    let model = crate::estimator::Model::load(path)?;
    if model.grip.is_none() {
        bail!(
            "data.mu_hat_reference: {} has no grip parameters: it cannot estimate mu",
            path.display()
        );
    }
    let p = crate::estimator::Pipeline::new(model, map, db)
        .with_context(|| format!("data.mu_hat_reference: {}", path.display()))?
        .with_fusion(cfg.fusion()?, crate::estimator::Publish::Fused);
    Ok(Some(p))
}
