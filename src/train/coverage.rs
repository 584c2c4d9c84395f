//! Where in the operating envelope the training rows are: each row's conditions
//! (speed, |ay|/μg, road-wheel steering, friction, braking or accelerating) put in
//! cells, and the envelope's documented operating cells ([`operating_cells`]) that no
//! row reaches named. A network is only known where it was trained; this is the
//! report that says where that is, before a drive finds out.
//!
//! Simulated rows carry the truth's conditions (μ included); recorded rows carry the
//! measured ones and the friction the training config states for the drive
//! (`[[data.recorded]] mu`), else μ is unknown and such rows fall in no μ band.

use std::collections::BTreeMap;
use std::fmt;

use serde::Serialize;

use crate::vehicle::G;

/// What the car was doing at one training row.
#[derive(Copy, Clone, Debug, PartialEq, Serialize)]
pub struct Conditions {
    /// Speed, m/s.
    pub speed_mps: f64,
    /// Longitudinal acceleration, m/s².
    pub ax_mps2: f64,
    /// Lateral acceleration, m/s².
    pub ay_mps2: f64,
    /// Road-wheel steering angle, deg.
    pub delta_deg: f64,
    /// Road friction, when known.
    pub mu: Option<f64>,
}

/// One dimension of the cells: its name, unit and band edges (a value `v` is in band
/// `k` when `edges[k-1] <= v < edges[k]`; below the first edge is band 0).
struct Axis {
    name: &'static str,
    unit: &'static str,
    edges: &'static [f64],
}

/// Speed, km/h: the envelope is 15–160 km/h (parking lots and hairpins to motorways);
/// the outer bands hold what lies beyond.
const SPEED: Axis = Axis {
    name: "speed",
    unit: " km/h",
    edges: &[15.0, 30.0, 60.0, 100.0, 140.0, 160.0],
};
/// The speed bands of the envelope.
const ENVELOPE: (u8, u8) = (1, 5);
/// |ay| / (μ g): straight, mild, brisk and near-limit cornering.
const AY: Axis = Axis {
    name: "|ay|/mu g",
    unit: "",
    edges: &[0.1, 0.4, 0.7],
};
/// |road-wheel steering angle|, deg: a tight turn at low speed needs 8° and more.
const STEER: Axis = Axis {
    name: "|delta|",
    unit: " deg",
    edges: &[1.0, 3.0, 8.0],
};
/// Friction: low (snow, ice), medium (wet), high (dry).
const MU: Axis = Axis {
    name: "mu",
    unit: "",
    edges: &[0.45, 0.75],
};
/// ax / (μ g): braking, steady, accelerating.
const LONG: Axis = Axis {
    name: "ax/mu g",
    unit: "",
    edges: &[-0.15, 0.15],
};

impl Axis {
    fn band(&self, v: f64) -> u8 {
        self.edges.partition_point(|&e| e <= v) as u8
    }

    /// The band's range as text, e.g. "15–40 km/h", "0.7+", "below 15 km/h".
    fn label(&self, band: u8) -> String {
        let k = band as usize;
        let n = self.edges.len();
        let lo = k.checked_sub(1).map(|i| self.edges[i]);
        let hi = (k < n).then(|| self.edges[k]);
        match (lo, hi) {
            (None, Some(h)) => format!("below {h}{}", self.unit),
            (Some(l), None) => format!("{l}+{}", self.unit),
            (Some(l), Some(h)) => format!("{l}–{h}{}", self.unit),
            (None, None) => "any".into(),
        }
    }
}

/// A row's cell: the band on each axis (`mu` is `None` when not known).
#[derive(Copy, Clone, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Cell {
    speed: u8,
    ay: u8,
    steer: u8,
    mu: Option<u8>,
    long: u8,
}

impl Cell {
    /// The cell of `c`; with μ unknown, |ay| and ax are taken relative to g.
    pub fn of(c: &Conditions) -> Cell {
        let mu_g = c.mu.unwrap_or(1.0).max(0.05) * G;
        Cell {
            speed: SPEED.band(c.speed_mps.abs() * 3.6),
            ay: AY.band(c.ay_mps2.abs() / mu_g),
            steer: STEER.band(c.delta_deg.abs()),
            mu: c.mu.map(|m| MU.band(m)),
            long: LONG.band(c.ax_mps2 / mu_g),
        }
    }
}

/// A band range on one axis, inclusive; `None` is any band.
type Bands = Option<(u8, u8)>;

/// A documented operating cell: a box of bands the envelope promises training covers.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct OperatingCell {
    /// What it is, in words and ranges.
    pub name: String,
    #[serde(skip)]
    speed: Bands,
    #[serde(skip)]
    ay: Bands,
    #[serde(skip)]
    steer: Bands,
    #[serde(skip)]
    mu: u8,
    #[serde(skip)]
    long: Bands,
}

impl OperatingCell {
    fn holds(&self, c: &Cell) -> bool {
        let within = |b: Bands, v: u8| b.is_none_or(|(lo, hi)| (lo..=hi).contains(&v));
        c.mu == Some(self.mu)
            && within(self.speed, c.speed)
            && within(self.ay, c.ay)
            && within(self.steer, c.steer)
            && within(self.long, c.long)
    }
}

/// The envelope's documented operating cells (docs/GUIDE.md, "Training coverage"):
/// - every speed band of 15–160 km/h × every |ay|/μg band × every μ band;
/// - low-speed tight turns: 15–30 km/h with |δ| ≥ 8°, in every μ band;
/// - braking and accelerating in a turn (|ax| ≥ 0.15 μg with |ay| ≥ 0.4 μg, 15–160
///   km/h), in every μ band.
pub fn operating_cells() -> Vec<OperatingCell> {
    let mut cells = Vec::new();
    for mu in 0..=2u8 {
        let mu_text = MU.label(mu);
        for speed in ENVELOPE.0..=ENVELOPE.1 {
            for ay in 0..=3u8 {
                cells.push(OperatingCell {
                    name: format!(
                        "{}, |ay|/mu g {}, mu {mu_text}",
                        SPEED.label(speed),
                        AY.label(ay)
                    ),
                    speed: Some((speed, speed)),
                    ay: Some((ay, ay)),
                    steer: None,
                    mu,
                    long: None,
                });
            }
        }
        cells.push(OperatingCell {
            name: format!("low-speed tight turn (15–30 km/h, |delta| 8+ deg), mu {mu_text}"),
            speed: Some((1, 1)),
            ay: None,
            steer: Some((3, 3)),
            mu,
            long: None,
        });
        for (what, long) in [("braking", 0u8), ("accelerating", 2)] {
            cells.push(OperatingCell {
                name: format!(
                    "{what} in a turn (|ax| 0.15+ mu g, |ay| 0.4+ mu g, 15–160 km/h), mu {mu_text}"
                ),
                speed: Some(ENVELOPE),
                ay: Some((2, 3)),
                steer: None,
                mu,
                long: Some((long, long)),
            });
        }
    }
    cells
}

/// One non-empty cell of the report.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CellCount {
    /// Speed band.
    pub speed: String,
    /// |ay|/μg band.
    pub ay_per_mu_g: String,
    /// |δ| band.
    pub steering: String,
    /// μ band ("unknown" without a stated friction).
    pub mu: String,
    /// ax/μg band.
    pub ax_per_mu_g: String,
    /// Rows in it.
    pub rows: usize,
}

/// The coverage of a dataset's rows.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Coverage {
    /// Rows with conditions.
    pub rows: usize,
    /// Of them, rows whose μ is not known (recorded drives without `mu`).
    pub rows_mu_unknown: usize,
    /// Rows outside 15–160 km/h.
    pub rows_outside_speed_envelope: usize,
    /// Every cell with rows.
    pub cells: Vec<CellCount>,
    /// Documented operating cells with rows.
    pub operating_cells_covered: usize,
    /// Documented operating cells in all.
    pub operating_cells: usize,
    /// The documented operating cells no row reaches.
    pub empty_operating_cells: Vec<String>,
    /// Rows per μ band (rows) × speed band (columns), |ay|/μg ≥ 0.4 only: the
    /// cornering part of the table the report prints.
    #[serde(skip)]
    table: Vec<(String, Vec<usize>)>,
}

impl Coverage {
    /// The coverage of rows with these conditions.
    pub fn of(conditions: &[Conditions]) -> Coverage {
        let mut counts: BTreeMap<Cell, usize> = BTreeMap::new();
        for c in conditions {
            *counts.entry(Cell::of(c)).or_default() += 1;
        }
        let documented = operating_cells();
        let empty: Vec<String> = documented
            .iter()
            .filter(|o| !counts.keys().any(|c| o.holds(c)))
            .map(|o| o.name.clone())
            .collect();
        let speeds = SPEED.edges.len() + 1;
        let mut table: Vec<(String, Vec<usize>)> = (0..=MU.edges.len() as u8)
            .map(|m| (MU.label(m), vec![0; speeds]))
            .chain([("unknown".to_string(), vec![0; speeds])])
            .collect();
        for (c, n) in &counts {
            if c.ay >= 2 {
                let row = c.mu.map_or(table.len() - 1, usize::from);
                table[row].1[c.speed as usize] += n;
            }
        }
        Coverage {
            rows: conditions.len(),
            rows_mu_unknown: conditions.iter().filter(|c| c.mu.is_none()).count(),
            rows_outside_speed_envelope: counts
                .iter()
                .filter(|(c, _)| !(ENVELOPE.0..=ENVELOPE.1).contains(&c.speed))
                .map(|(_, n)| n)
                .sum(),
            cells: counts
                .iter()
                .map(|(c, &rows)| CellCount {
                    speed: SPEED.label(c.speed),
                    ay_per_mu_g: AY.label(c.ay),
                    steering: STEER.label(c.steer),
                    mu: c.mu.map_or("unknown".into(), |m| MU.label(m)),
                    ax_per_mu_g: LONG.label(c.long),
                    rows,
                })
                .collect(),
            operating_cells_covered: documented.len() - empty.len(),
            operating_cells: documented.len(),
            empty_operating_cells: empty,
            table,
        }
    }
}

impl fmt::Display for Coverage {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "coverage: {} rows in {} cells ({} x {} x {} x {} x {}); {} rows outside 15–160 km/h, {} with mu unknown",
            self.rows,
            self.cells.len(),
            SPEED.name,
            AY.name,
            STEER.name,
            MU.name,
            LONG.name,
            self.rows_outside_speed_envelope,
            self.rows_mu_unknown
        )?;
        let bands = SPEED.edges.len() + 1;
        write!(f, "  rows with |ay|/mu g 0.4+ by {:<8}", "mu")?;
        for b in 0..bands {
            write!(f, " {:>14}", SPEED.label(b as u8))?;
        }
        for (mu, counts) in self.table.iter().filter(|(_, c)| c.iter().any(|&n| n > 0)) {
            write!(f, "\n  {:>32}", mu)?;
            for n in counts {
                write!(f, " {n:>14}")?;
            }
        }
        write!(
            f,
            "\n  documented operating cells with rows: {} of {}",
            self.operating_cells_covered, self.operating_cells
        )?;
        if self.rows > 0 && self.rows_mu_unknown == self.rows {
            // Naming all of them would bury the one thing to say.
            return write!(
                f,
                " (no row's friction is known: state mu = ... of each [[data.recorded]] drive)"
            );
        }
        for name in &self.empty_operating_cells {
            write!(f, "\n  no rows: {name}")?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(speed_kmh: f64, ax: f64, ay: f64, delta_deg: f64, mu: Option<f64>) -> Conditions {
        Conditions {
            speed_mps: speed_kmh / 3.6,
            ax_mps2: ax,
            ay_mps2: ay,
            delta_deg,
            mu,
        }
    }

    #[test]
    fn bands_take_their_lower_edge_and_name_their_range() {
        assert_eq!(SPEED.band(14.9), 0);
        assert_eq!(SPEED.band(15.0), 1);
        assert_eq!(SPEED.band(160.0), 6);
        assert_eq!(SPEED.label(0), "below 15 km/h");
        assert_eq!(SPEED.label(1), "15–30 km/h");
        assert_eq!(SPEED.label(6), "160+ km/h");
        // ay relative to the row's own friction: 3 m/s² is near the limit on snow.
        let c = Cell::of(&at(50.0, 0.0, 3.0, 2.0, Some(0.35)));
        assert_eq!((c.ay, c.mu, c.speed, c.steer), (3, Some(0), 2, 1));
        // Braking past 0.15 μg, on that friction.
        assert_eq!(Cell::of(&at(50.0, -0.6, 0.0, 0.0, Some(0.35))).long, 0);
        assert_eq!(Cell::of(&at(50.0, -0.6, 0.0, 0.0, Some(1.0))).long, 1);
    }

    #[test]
    fn every_documented_cell_is_named_until_a_row_reaches_it() {
        let all = operating_cells();
        assert_eq!(all.len(), 3 * (5 * 4 + 1 + 2));
        let none = Coverage::of(&[]);
        assert_eq!(none.empty_operating_cells.len(), all.len());
        // A low-speed tight turn on a dry road, braking: it fills that μ band's tight
        // turn, its speed × |ay| cell, and braking in a turn; nothing else.
        let cov = Coverage::of(&[at(25.0, -2.0, 6.0, 15.0, Some(0.9))]);
        assert_eq!(cov.operating_cells_covered, 3);
        for filled in [
            "low-speed tight turn (15–30 km/h, |delta| 8+ deg), mu 0.75+",
            "15–30 km/h, |ay|/mu g 0.4–0.7, mu 0.75+",
            "braking in a turn (|ax| 0.15+ mu g, |ay| 0.4+ mu g, 15–160 km/h), mu 0.75+",
        ] {
            assert!(
                !cov.empty_operating_cells.iter().any(|n| n == filled),
                "{filled}"
            );
            assert!(
                none.empty_operating_cells.iter().any(|n| n == filled),
                "{filled}"
            );
        }
        assert!(
            cov.to_string()
                .contains("documented operating cells with rows: 3 of 69")
        );
    }

    #[test]
    fn rows_of_unknown_friction_fill_no_documented_cell() {
        let cov = Coverage::of(&[at(60.0, 0.0, 5.0, 3.0, None), at(5.0, 0.0, 0.0, 0.0, None)]);
        assert_eq!(cov.rows_mu_unknown, 2);
        assert_eq!(cov.rows_outside_speed_envelope, 1);
        assert_eq!(cov.operating_cells_covered, 0);
        assert_eq!(cov.cells.len(), 2);
        assert_eq!(cov.cells[0].mu, "unknown");
        assert!(cov.to_string().contains("no row's friction is known"));
        assert!(!cov.to_string().contains("no rows:"));
    }
}
