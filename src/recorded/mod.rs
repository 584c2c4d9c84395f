//! Recorded drives: a car's bus logs or measurement files (CSV, MDF 4) with a reference
//! sensor's β, walked through the one feature stage (or the whole pipeline) exactly as
//! the daemon would see them, for training (`[[data.recorded]]`), `sideslip eval` and
//! `sideslip identify`.
//!
//! Every sample of the file is fed, from its first on, so filters and differentiators
//! are warm when a window (`from_s`, `to_s`, seconds after the first sample) starts;
//! only instants inside the window, with a fresh reference β and above the minimum
//! speed (β is undefined near standstill), are scored or kept as rows.

pub mod degrade;
pub mod measurement;
pub mod mf4_measurement;

use std::path::{Path, PathBuf};

use anyhow::bail;
use serde::Deserialize;

use crate::can::{Frame, Timestamp};
use crate::estimator::features::Channel;
use crate::estimator::pipeline::{Estimate, Tick};
use crate::estimator::{FeatureStage, Pipeline};
use crate::logs::any::LogFileReader;
use crate::signals::SignalMap;
use crate::signals::map::Quantity;

pub use crate::signals::quantity::Values;
pub use measurement::MeasurementReader;

/// Default minimum speed of scored instants and training rows, m/s.
pub const MIN_SPEED_MPS: f64 = 5.0;

/// A recorded drive as the training config lists it (`[[data.recorded]]`).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecordedDrive {
    /// Car profile (default: the training config's `car`); `beta_reference` gives the
    /// target.
    #[serde(default)]
    pub car: Option<PathBuf>,
    /// candump log.
    #[serde(default)]
    pub log: Option<PathBuf>,
    /// Measurement file with the car profile's columns: CSV (gzip allowed) or MDF 4
    /// (`measurement = "..."` is the same key).
    #[serde(default, alias = "measurement")]
    pub csv: Option<PathBuf>,
    /// Window start, s after the first sample.
    #[serde(default)]
    pub from_s: Option<f64>,
    /// Window end, s after the first sample.
    #[serde(default)]
    pub to_s: Option<f64>,
    /// Keep every n-th instant (default 1).
    #[serde(default)]
    pub every: Option<usize>,
    /// Train on worse sensors than the car had, e.g. `"ay-noise=4,vx-lowpass=2"` (the
    /// keys of `sideslip eval --degrade`; measurement files only).
    #[serde(default)]
    pub degrade: Option<String>,
    /// The road's friction on this drive, when known (dry asphalt about 1.0): the
    /// coverage report's μ band for its rows; without it their μ is unknown.
    #[serde(default)]
    pub mu: Option<f64>,
}

/// A drive file and what kind it is.
#[derive(Clone, Debug, PartialEq)]
pub enum DriveFile {
    /// candump log.
    Log(PathBuf),
    /// Measurement CSV.
    Csv(PathBuf),
}

impl DriveFile {
    /// The path.
    pub fn path(&self) -> &Path {
        match self {
            DriveFile::Log(p) | DriveFile::Csv(p) => p,
        }
    }
}

impl RecordedDrive {
    /// The file, checked to be exactly one of `log` and `csv`.
    pub fn file(&self) -> Result<DriveFile, String> {
        match (&self.log, &self.csv) {
            (Some(l), None) => Ok(DriveFile::Log(l.clone())),
            (None, Some(c)) => Ok(DriveFile::Csv(c.clone())),
            _ => {
                Err("a recorded drive needs exactly one of log = \"...\" and csv = \"...\"".into())
            }
        }
    }

    /// The window.
    pub fn window(&self) -> Result<Window, String> {
        Window::new(self.from_s, self.to_s)
    }

    /// The degradation, parsed and checked against the file's kind.
    pub fn degrade(&self) -> Result<Option<degrade::Degrade>, String> {
        let Some(spec) = &self.degrade else {
            return Ok(None);
        };
        let d = spec
            .parse()
            .map_err(|e| format!("degrade = {spec:?}: {e}"))?;
        if self.log.is_some() {
            return Err("degrade works on measurement files (csv = ...), not on bus logs".into());
        }
        Ok(Some(d))
    }

    /// The stated friction, checked to be a friction coefficient.
    pub fn mu(&self) -> Result<Option<f64>, String> {
        match self.mu {
            Some(m) if !(m > 0.0 && m <= 1.5) => Err(format!(
                "mu = {m}: expected a friction coefficient in (0, 1.5]"
            )),
            m => Ok(m),
        }
    }

    /// Every setting checked: the file, the window, the degradation, the friction.
    pub fn check(&self) -> Result<(), String> {
        self.file()?;
        self.window()?;
        self.degrade()?;
        self.mu()?;
        Ok(())
    }
}

/// Which part of a drive is scored: seconds after its first sample.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct Window {
    /// Start, s.
    pub from_s: f64,
    /// End, s (infinite: to the end).
    pub to_s: f64,
}

impl Window {
    /// A window; `from < to`, both ≥ 0.
    pub fn new(from_s: Option<f64>, to_s: Option<f64>) -> Result<Window, String> {
        let w = Window {
            from_s: from_s.unwrap_or(0.0),
            to_s: to_s.unwrap_or(f64::INFINITY),
        };
        if !(w.from_s >= 0.0 && w.from_s.is_finite() && w.to_s > w.from_s) {
            return Err(format!(
                "window from_s = {}, to_s = {}: expected 0 <= from_s < to_s",
                w.from_s, w.to_s
            ));
        }
        Ok(w)
    }

    /// The whole drive.
    pub fn all() -> Window {
        Window {
            from_s: 0.0,
            to_s: f64::INFINITY,
        }
    }
}

/// Something that takes a drive's samples: the feature stage (datasets) or the whole
/// pipeline (eval).
pub trait Feed {
    /// What a reference instant gives.
    type Out;
    /// A frame of a log.
    fn frame(&mut self, t: Timestamp, frame: &Frame) -> Option<Self::Out>;
    /// A row of a measurement file (every row is a reference instant).
    fn row(&mut self, t: Timestamp, values: &Values) -> Self::Out;
    /// The feature stage (latest values, the reference β).
    fn stage(&self) -> &FeatureStage;
}

impl Feed for FeatureStage {
    type Out = Tick;
    fn frame(&mut self, t: Timestamp, frame: &Frame) -> Option<Tick> {
        self.push(t, frame)
    }
    fn row(&mut self, t: Timestamp, values: &Values) -> Tick {
        self.push_values(t, values)
    }
    fn stage(&self) -> &FeatureStage {
        self
    }
}

impl Feed for Pipeline {
    type Out = Estimate;
    fn frame(&mut self, t: Timestamp, frame: &Frame) -> Option<Estimate> {
        self.push(t, frame)
    }
    fn row(&mut self, t: Timestamp, values: &Values) -> Estimate {
        self.push_values(t, values)
    }
    fn stage(&self) -> &FeatureStage {
        Pipeline::stage(self)
    }
}

/// One reference instant of a drive.
pub struct Instant<'a, O> {
    /// Seconds since the drive's first sample.
    pub t: f64,
    /// What the feed gave.
    pub out: O,
    /// The feature stage after it.
    pub stage: &'a FeatureStage,
    /// Inside the window, reference β fresh, speed at least the minimum: to be scored.
    pub scored: bool,
    /// The reference β, deg (meaningful when `scored`).
    pub beta_reference_deg: f64,
}

/// What a walk saw.
#[derive(Copy, Clone, Debug, Default, PartialEq)]
pub struct WalkStats {
    /// Reference instants in all.
    pub instants: usize,
    /// Of them, scored.
    pub scored: usize,
    /// Instants inside the window.
    pub in_window: usize,
    /// Instants inside the window with a fresh reference β.
    pub with_reference: usize,
    /// Time from the first to the last sample, s.
    pub span_s: f64,
}

/// Walks `file` through `feed`, calling `f` at every reference instant (scored or not,
/// so observers that integrate see every step), its signals through `degrade` when
/// given (measurement files only). Errors name the file; a drive whose window holds no
/// instant, or no reference β, is an error.
pub fn walk<F: Feed>(
    file: &DriveFile,
    map: &SignalMap,
    window: Window,
    min_speed_mps: f64,
    degrade: Option<degrade::Degrade>,
    feed: &mut F,
    mut f: impl FnMut(Instant<'_, F::Out>) -> anyhow::Result<()>,
) -> anyhow::Result<WalkStats> {
    let mut degrader = degrade.map(degrade::Degrader::new);
    if degrader.is_some() && matches!(file, DriveFile::Log(_)) {
        bail!(
            "{}: --degrade works on measurement files (--csv), not on bus logs",
            file.path().display()
        );
    }
    if map.beta_reference.is_none() {
        bail!(
            "{}: the car profile has no signals.beta_reference: a recorded drive needs the reference sensor's beta as its target",
            file.path().display()
        );
    }
    let mut stats = WalkStats::default();
    // The first sample of any kind (not only reference instants) is time 0.
    let t0: std::cell::Cell<Option<i64>> = std::cell::Cell::new(None);
    let mut last = 0.0;
    let mut visit = |t: Timestamp, out: F::Out, stage: &FeatureStage| -> anyhow::Result<bool> {
        let rel = (t.0 - t0.get().unwrap_or(t.0)) as f64 * 1e-9;
        last = rel;
        if rel > window.to_s {
            return Ok(false);
        }
        stats.instants += 1;
        let in_window = rel >= window.from_s;
        let a = stage.assembler();
        let fresh = a.stale(t.0) & Quantity::BetaReference.bit() == 0;
        let speed_ok = stage.channel(Channel::Vx) >= min_speed_mps;
        stats.in_window += in_window as usize;
        stats.with_reference += (in_window && fresh) as usize;
        let scored = in_window && fresh && speed_ok;
        stats.scored += scored as usize;
        f(Instant {
            t: rel,
            out,
            stage,
            scored,
            beta_reference_deg: a.value(Quantity::BetaReference),
        })?;
        Ok(true)
    };
    match file {
        DriveFile::Log(p) => {
            let mut r = LogFileReader::open(p)?;
            while let Some(tf) = r.next_frame()? {
                if t0.get().is_none() {
                    t0.set(Some(tf.timestamp.0));
                }
                if let Some(out) = feed.frame(tf.timestamp, &tf.frame)
                    && !visit(tf.timestamp, out, feed.stage())?
                {
                    break;
                }
            }
        }
        DriveFile::Csv(p) => {
            let mut r = MeasurementReader::open(p, map)?;
            while let Some((t, mut values)) = r.next_row()? {
                if t0.get().is_none() {
                    t0.set(Some(t.0));
                }
                if let Some(d) = &mut degrader {
                    d.apply(t, &mut values);
                }
                let out = feed.row(t, &values);
                if !visit(t, out, feed.stage())? {
                    break;
                }
            }
        }
    }
    stats.span_s = last;
    let at = file.path().display();
    if stats.in_window == 0 {
        bail!(
            "{at}: the window {}..{} s is outside the drive (its reference instants span 0..{:.2} s)",
            window.from_s,
            window.to_s,
            stats.span_s
        );
    }
    if stats.with_reference == 0 {
        bail!(
            "{at}: no reference beta in the window: signals.beta_reference ({}) never arrived within its timeout",
            map.beta_reference
                .as_ref()
                .and_then(|s| s.signal.clone().or(s.column.clone()))
                .unwrap_or_default()
        );
    }
    Ok(stats)
}
