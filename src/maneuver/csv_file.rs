//! User maneuvers from CSV (`--maneuver-file`).
//!
//! Header: `t_s,steering_wheel_deg` plus either `speed_kmh` (a target speed for the
//! speed controller) or `torque_rl_nm,torque_rr_nm` (rear motor torques), and
//! optionally `mu`, `bank_deg` (cross slope, positive with the road's left edge higher)
//! and `grade_deg` (positive uphill). Values are interpolated linearly in time; two rows with the same
//! time make a jump (e.g. a μ step from dry to ice).

use std::path::{Path, PathBuf};

use super::{Command, Drive, Maneuver};
use crate::vehicle::{Road, State};

/// Steepest bank or grade a CSV may give, deg (a 36 % slope: beyond any public road).
const MAX_SLOPE_DEG: f64 = 20.0;

/// A CSV maneuver that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum CsvManeuverError {
    /// Unreadable file.
    #[error("{path}: {source}")]
    Io {
        /// File.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// Bad header, a bad value or bad time order.
    #[error("{path}:{line}: {what}")]
    Content {
        /// File.
        path: PathBuf,
        /// 1-based line.
        line: u64,
        /// What is wrong and what was expected.
        what: String,
    },
}

#[derive(Clone, Debug)]
enum Mode {
    Speed(Vec<f64>),
    Torque(Vec<f64>, Vec<f64>),
}

/// A maneuver read from CSV.
#[derive(Clone, Debug)]
pub struct CsvManeuver {
    path: PathBuf,
    t: Vec<f64>,
    steer_deg: Vec<f64>,
    mode: Mode,
    mu: Option<Vec<f64>>,
    /// Bank and grade, rad (None: level).
    bank: Option<Vec<f64>>,
    grade: Option<Vec<f64>>,
    default_mu: f64,
    initial_speed_mps: f64,
}

/// Linear interpolation in a non-decreasing table, clamped at both ends; at repeated
/// times the later row wins.
fn interp(t: &[f64], y: &[f64], at: f64) -> f64 {
    let i = t.partition_point(|&ti| ti <= at);
    if i == 0 {
        return y[0];
    }
    if i == t.len() {
        return y[t.len() - 1];
    }
    let (t0, t1) = (t[i - 1], t[i]);
    let w = (at - t0) / (t1 - t0);
    y[i - 1] + w * (y[i] - y[i - 1])
}

impl CsvManeuver {
    /// Reads a file. `default_mu` applies without a `mu` column; `initial_speed_kmh` is
    /// the start speed in torque mode (speed mode starts at the first `speed_kmh`).
    pub fn load(
        path: impl AsRef<Path>,
        default_mu: f64,
        initial_speed_kmh: f64,
    ) -> Result<CsvManeuver, CsvManeuverError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| CsvManeuverError::Io {
            path: path.to_owned(),
            source,
        })?;
        Self::parse(&text, path, default_mu, initial_speed_kmh)
    }

    /// Parses CSV text; `path` names it in errors.
    pub fn parse(
        text: &str,
        path: impl AsRef<Path>,
        default_mu: f64,
        initial_speed_kmh: f64,
    ) -> Result<CsvManeuver, CsvManeuverError> {
        let path = path.as_ref().to_owned();
        let err = |line: u64, what: String| CsvManeuverError::Content {
            path: path.clone(),
            line,
            what,
        };
        let mut rdr = csv::ReaderBuilder::new()
            .trim(csv::Trim::All)
            .from_reader(text.as_bytes());
        let headers = rdr
            .headers()
            .map_err(|e| err(1, format!("cannot read header: {e}")))?
            .clone();
        let cols = Columns::find(&headers, &err)?;
        let mut rows = Rows::default();
        for rec in rdr.records() {
            let rec = rec.map_err(|e| {
                let line = e.position().map(|p| p.line()).unwrap_or(0);
                err(line, format!("malformed row: {e}"))
            })?;
            rows.push(&rec, &cols, &err)?;
        }
        if rows.t.is_empty() {
            return Err(err(1, "no data rows".into()));
        }
        let initial_speed_mps = if cols.torque_mode {
            initial_speed_kmh / 3.6
        } else {
            rows.a[0]
        };
        Ok(CsvManeuver {
            path,
            mode: if cols.torque_mode {
                Mode::Torque(rows.a, rows.b)
            } else {
                Mode::Speed(rows.a)
            },
            t: rows.t,
            steer_deg: rows.steer,
            mu: cols.mu.map(|_| rows.mu),
            bank: cols.bank.map(|_| rows.bank),
            grade: cols.grade.map(|_| rows.grade),
            default_mu,
            initial_speed_mps,
        })
    }
}

/// The columns a CSV header names, checked.
struct Columns {
    t: usize,
    steer: usize,
    speed: Option<usize>,
    torques: (Option<usize>, Option<usize>),
    /// Rear torques given rather than a target speed.
    torque_mode: bool,
    mu: Option<usize>,
    bank: Option<usize>,
    grade: Option<usize>,
}

impl Columns {
    fn find(
        headers: &csv::StringRecord,
        err: &impl Fn(u64, String) -> CsvManeuverError,
    ) -> Result<Columns, CsvManeuverError> {
        let col = |name: &str| headers.iter().position(|h| h == name);
        let known = [
            "t_s",
            "steering_wheel_deg",
            "speed_kmh",
            "torque_rl_nm",
            "torque_rr_nm",
            "mu",
            "bank_deg",
            "grade_deg",
        ];
        if let Some(h) = headers.iter().find(|h| !known.contains(h)) {
            return Err(err(
                1,
                format!(
                    "unknown column `{h}`; expected t_s, steering_wheel_deg, then speed_kmh or torque_rl_nm,torque_rr_nm, optionally mu, bank_deg, grade_deg"
                ),
            ));
        }
        let (Some(ct), Some(cs)) = (col("t_s"), col("steering_wheel_deg")) else {
            return Err(err(
                1,
                "header must contain t_s and steering_wheel_deg".into(),
            ));
        };
        let speed = col("speed_kmh");
        let torques = (col("torque_rl_nm"), col("torque_rr_nm"));
        let torque_mode = match (speed, torques) {
            (Some(_), (None, None)) => false,
            (None, (Some(_), Some(_))) => true,
            _ => {
                return Err(err(1, "header must have either speed_kmh or both torque_rl_nm and torque_rr_nm (not both kinds)".into()));
            }
        };
        Ok(Columns {
            t: ct,
            steer: cs,
            speed,
            torques,
            torque_mode,
            mu: col("mu"),
            bank: col("bank_deg"),
            grade: col("grade_deg"),
        })
    }
}

/// The values read so far, by column; `a` is the speed (m/s) or the left torque.
#[derive(Default)]
struct Rows {
    t: Vec<f64>,
    steer: Vec<f64>,
    a: Vec<f64>,
    b: Vec<f64>,
    mu: Vec<f64>,
    bank: Vec<f64>,
    grade: Vec<f64>,
}

impl Rows {
    /// Checks and appends one row.
    fn push(
        &mut self,
        rec: &csv::StringRecord,
        cols: &Columns,
        err: &impl Fn(u64, String) -> CsvManeuverError,
    ) -> Result<(), CsvManeuverError> {
        let line = rec.position().map(|p| p.line()).unwrap_or(0);
        let get = |c: usize, name: &str| -> Result<f64, CsvManeuverError> {
            let s = rec.get(c).unwrap_or("");
            s.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| err(line, format!("column {name}: `{s}` is not a finite number")))
        };
        let ti = get(cols.t, "t_s")?;
        if ti < 0.0 {
            return Err(err(line, format!("t_s = {ti} is negative")));
        }
        if let Some(&prev) = self.t.last()
            && ti < prev
        {
            return Err(err(
                line,
                format!("t_s = {ti} goes back in time (previous row {prev})"),
            ));
        }
        self.t.push(ti);
        self.steer.push(get(cols.steer, "steering_wheel_deg")?);
        if cols.torque_mode {
            self.a
                .push(get(cols.torques.0.unwrap_or(0), "torque_rl_nm")?);
            self.b
                .push(get(cols.torques.1.unwrap_or(0), "torque_rr_nm")?);
        } else {
            let v = get(cols.speed.unwrap_or(0), "speed_kmh")?;
            if v <= 0.0 {
                return Err(err(line, format!("speed_kmh = {v} must be above 0")));
            }
            self.a.push(v / 3.6);
        }
        if let Some(c) = cols.mu {
            let m = get(c, "mu")?;
            if !(0.0..=2.0).contains(&m) || m == 0.0 {
                return Err(err(line, format!("mu = {m} must be in (0, 2]")));
            }
            self.mu.push(m);
        }
        for (c, name, out) in [
            (cols.bank, "bank_deg", &mut self.bank),
            (cols.grade, "grade_deg", &mut self.grade),
        ] {
            if let Some(c) = c {
                let v = get(c, name)?;
                if v.abs() > MAX_SLOPE_DEG {
                    return Err(err(
                        line,
                        format!("{name} = {v} must be within ±{MAX_SLOPE_DEG} deg"),
                    ));
                }
                out.push(v.to_radians());
            }
        }
        Ok(())
    }
}

impl Maneuver for CsvManeuver {
    fn command(&mut self, t: f64, _x: &State) -> Command {
        let drive = match &self.mode {
            Mode::Speed(v) => Drive::TargetSpeed {
                speed_mps: interp(&self.t, v, t),
                yaw_torque_nm: 0.0,
            },
            Mode::Torque(l, r) => Drive::Torques {
                rl: interp(&self.t, l, t),
                rr: interp(&self.t, r, t),
            },
        };
        Command {
            steering_wheel_rad: interp(&self.t, &self.steer_deg, t).to_radians(),
            drive,
            mu: self
                .mu
                .as_ref()
                .map_or(self.default_mu, |m| interp(&self.t, m, t)),
            road: Road {
                bank_rad: self.bank.as_ref().map_or(0.0, |v| interp(&self.t, v, t)),
                grade_rad: self.grade.as_ref().map_or(0.0, |v| interp(&self.t, v, t)),
            },
        }
    }

    fn duration(&self) -> f64 {
        *self.t.last().unwrap_or(&0.0)
    }

    fn initial_speed(&self) -> f64 {
        self.initial_speed_mps
    }

    fn describe(&self) -> String {
        format!(
            "maneuver file {} ({} rows, {:.1} s)",
            self.path.display(),
            self.t.len(),
            self.duration()
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolates_and_jumps() {
        let m = CsvManeuver::parse("t_s,steering_wheel_deg,speed_kmh,mu\n0,0,72,1.0\n2,20,72,1.0\n2,20,72,0.2\n4,0,36,0.2\n", "m.csv", 1.0, 0.0).unwrap();
        let mut m = m;
        let x = State::zeros();
        let c = m.command(1.0, &x);
        assert!((c.steering_wheel_rad.to_degrees() - 10.0).abs() < 1e-9);
        assert_eq!(c.mu, 1.0);
        assert_eq!(m.command(2.0, &x).mu, 0.2);
        match m.command(3.0, &x).drive {
            Drive::TargetSpeed { speed_mps, .. } => assert!((speed_mps - 15.0).abs() < 1e-9),
            d => panic!("{d:?}"),
        }
        assert_eq!(m.initial_speed(), 20.0);
        assert_eq!(m.duration(), 4.0);
    }

    #[test]
    fn errors_name_line_and_field() {
        let cases = [
            ("t_s,steering_wheel_deg\n0,0\n", ":1:", "either speed_kmh"),
            (
                "t_s,steering_wheel_deg,speed_kmh\n0,0,50\n1,abc,50\n",
                ":3:",
                "steering_wheel_deg",
            ),
            (
                "t_s,steering_wheel_deg,speed_kmh\n1,0,50\n0,0,50\n",
                ":3:",
                "back in time",
            ),
            (
                "t_s,steering_wheel_deg,speed_kmh,yaw\n0,0,50,1\n",
                ":1:",
                "unknown column `yaw`",
            ),
            (
                "t_s,steering_wheel_deg,torque_rl_nm\n0,0,50\n",
                ":1:",
                "torque_rr_nm",
            ),
            (
                "t_s,steering_wheel_deg,speed_kmh\n0,0\n",
                ":2:",
                "malformed",
            ),
        ];
        for (text, line, what) in cases {
            let e = CsvManeuver::parse(text, "m.csv", 1.0, 50.0)
                .unwrap_err()
                .to_string();
            assert!(
                e.contains(&format!("m.csv{line}")) && e.contains(what),
                "{text:?}: {e}"
            );
        }
    }
}
