//! Novelty: how far the car's operating point is from every training row, jointly.
//!
//! Each input inside its training range says nothing of their combination: a low-speed
//! turn at full lock has its speed, its steering and its lateral acceleration each
//! inside the ranges of the training drives, but no training row combines them. The
//! network extrapolates there, and its members, trained on the same rows, extrapolate
//! alike, so their spread stays small.
//!
//! The model file stores a covering of the training rows: points (training rows
//! themselves, normalised) such that every training row lies within `radius` of one.
//! How far is far is measured at training on drives the covering did not see: the
//! training drives are split (every fifth drive held out, or, with fewer than five
//! drives, the first of the members' folds), the held-out rows' distances to a covering
//! of the others taken, and their `quantile` is the model's `flag_distance`. The score
//! of an operating point is its distance to the nearest point over that distance: above
//! 1 it is farther from the training rows than all but 1 − `quantile` of a new drive of
//! the same kind: the estimate stops vouching for the network (OUT_OF_DOMAIN, VALID
//! clear) and its published σ grows with the score. Optionally (`prior_at`) the
//! network's correction also fades toward nothing, β becoming the physical prior's;
//! not in the shipped model: it failed the regression guard (docs/RESULTS.md, "The
//! joint training domain").
//!
//! The pipeline scores its inputs low-passed ([`SMOOTHING_S`]). Only the inputs without
//! a derivative span the operating point (speed, accelerations,
//! yaw rate, steering, torques). The derivatives say how fast it moves; their noise
//! would make every noisy instant novel. Hand-written: a nearest-neighbour scan over a
//! thousand points in seven dimensions needs no index structure (a k-d tree crate would
//! add a dependency for no measurable gain at this size).

use rand::SeedableRng;
use rand::seq::SliceRandom;
use serde::{Deserialize, Serialize};

/// How novelty is built at training (the `[novelty]` table of config/train.toml).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NoveltyConfig {
    /// Most covering points stored (0: no novelty in the model).
    pub points: usize,
    /// Share of the held-out rows inside the flag distance.
    pub quantile: f64,
    /// Score (distance over the flag distance) at which the network's correction has
    /// faded to zero; absent: it is kept whole.
    pub prior_at: Option<f64>,
}

impl Default for NoveltyConfig {
    fn default() -> Self {
        NoveltyConfig {
            points: 2048,
            quantile: 0.99,
            prior_at: None,
        }
    }
}

impl NoveltyConfig {
    /// Range checks; the first problem.
    pub fn check(&self) -> Result<(), String> {
        if self.points > MAX_POINTS {
            return Err(format!(
                "novelty.points = {}: expected 0..={MAX_POINTS}",
                self.points
            ));
        }
        if !(self.quantile > 0.0 && self.quantile <= 1.0) {
            return Err(format!(
                "novelty.quantile = {}: expected 0 < quantile <= 1",
                self.quantile
            ));
        }
        check_prior_at(self.prior_at)
    }
}

fn check_prior_at(prior_at: Option<f64>) -> Result<(), String> {
    match prior_at {
        Some(p) if !(p > 1.0 && p.is_finite()) => {
            Err(format!("novelty.prior_at = {p}: expected > 1"))
        }
        _ => Ok(()),
    }
}

/// Time constant of the low-pass on the inputs the pipeline scores, s: the 0.3 s of the
/// shipped differentiators of the noisy signals (config/train.toml), so that a noisy
/// sample does not make an operating point novel while a regime that lasts does.
pub const SMOOTHING_S: f64 = 0.3;

/// A gap between ticks longer than this restarts the low-pass, s.
pub const RESTART_GAP_S: f64 = 0.5;

/// The low-passed point is scored at most this often, s (held in between): it moves
/// little in a sixth of its time constant, and the scan is most of a tick's cost.
pub const SCORE_PERIOD_S: f64 = 0.05;

/// Most covering points a model may hold (the daemon scans them every 50 ms).
pub const MAX_POINTS: usize = 8192;

/// The covering of the training rows, as stored in the model file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Novelty {
    /// The model inputs it reads (indices into the input list).
    pub inputs: Vec<usize>,
    /// The covering points, normalised like the network's inputs, `inputs.len()` each.
    pub points: Vec<f64>,
    /// Every training row is within this distance of a point (normalised units).
    pub radius: f64,
    /// Distance past which an operating point is novel: the held-out rows' quantile.
    pub flag_distance: f64,
    /// See [`NoveltyConfig::prior_at`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub prior_at: Option<f64>,
}

impl Novelty {
    /// Covers the normalised rows `x` (`n_in` values each) on the `inputs` columns with
    /// at most `cfg.points` points, and sets the flag distance from the rows marked
    /// `held_out` against a covering of the others (module doc); the rows are visited in
    /// an order shuffled on `seed`. None when `cfg.points` is 0 or a side is empty.
    pub fn build(
        x: &[f64],
        n_in: usize,
        inputs: Vec<usize>,
        held_out: &[bool],
        cfg: &NoveltyConfig,
        seed: u64,
    ) -> Option<Novelty> {
        let rows = x.len() / n_in;
        if cfg.points == 0 || rows == 0 || inputs.is_empty() {
            return None;
        }
        let d = inputs.len();
        let mut order: Vec<usize> = (0..rows).collect();
        order.shuffle(&mut rand_chacha::ChaCha8Rng::seed_from_u64(seed));
        let pick = |keep: &dyn Fn(usize) -> bool| -> Vec<f64> {
            order
                .iter()
                .filter(|&&i| keep(i))
                .flat_map(|&i| inputs.iter().map(move |&c| x[i * n_in + c]))
                .collect()
        };
        let (seen, unseen) = (pick(&|i| !held_out[i]), pick(&|i| held_out[i]));
        if seen.is_empty() || unseen.is_empty() {
            return None;
        }
        let (probe, _) = smallest_cover(&seen, d, cfg.points);
        let mut dist: Vec<f64> = unseen
            .chunks_exact(d)
            .map(|row| nearest(&probe, row).sqrt())
            .collect();
        dist.sort_by(f64::total_cmp);
        let q = dist[((dist.len() - 1) as f64 * cfg.quantile).round() as usize];
        let (points, radius) = smallest_cover(&pick(&|_| true), d, cfg.points);
        Some(Novelty {
            inputs,
            points,
            radius,
            // Never tighter than the covering itself: a training row is not novel.
            flag_distance: q.max(radius),
            prior_at: cfg.prior_at,
        })
    }

    /// Consistent with a model of `n_in` inputs; the first problem.
    pub fn check(&self, n_in: usize) -> Result<(), String> {
        let d = self.inputs.len();
        if d == 0 || d > MAX_INPUTS || self.inputs.iter().any(|&c| c >= n_in) {
            return Err(format!(
                "novelty.inputs {:?}: expected indices of the {n_in} inputs",
                self.inputs
            ));
        }
        if self.points.is_empty()
            || !self.points.len().is_multiple_of(d)
            || self.points.len() / d > MAX_POINTS
        {
            return Err(format!(
                "novelty.points: {} values, expected a multiple of {d}, at most {MAX_POINTS} points",
                self.points.len()
            ));
        }
        if self.points.iter().any(|v| !v.is_finite()) {
            return Err("novelty.points: a value is not a number".into());
        }
        if !(self.radius > 0.0
            && self.flag_distance >= self.radius
            && self.flag_distance.is_finite())
        {
            return Err(format!(
                "novelty: expected 0 < radius <= flag_distance, got {} and {}",
                self.radius, self.flag_distance
            ));
        }
        check_prior_at(self.prior_at)
    }

    /// The scorer of this covering, for the pipeline (its points sorted for the scan).
    pub fn scorer(&self) -> Scorer {
        let d = self.inputs.len();
        let n = self.points.len() / d;
        // Sort along the coordinate the points spread most over: the scan then stops
        // once that coordinate alone is farther than the nearest point found.
        let spread = |k: usize| {
            let (lo, hi) = self
                .points
                .chunks_exact(d)
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
                    (a.min(p[k]), b.max(p[k]))
                });
            hi - lo
        };
        let axis = (0..d)
            .max_by(|&a, &b| spread(a).total_cmp(&spread(b)))
            .unwrap_or(0);
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by(|&a, &b| self.points[a * d + axis].total_cmp(&self.points[b * d + axis]));
        Scorer {
            inputs: self.inputs.clone(),
            axis,
            keys: order.iter().map(|&i| self.points[i * d + axis]).collect(),
            points: order
                .iter()
                .flat_map(|&i| self.points[i * d..(i + 1) * d].iter().copied())
                .collect(),
            flag_distance: self.flag_distance,
            last: 0,
        }
    }

    /// How much of the network's correction to keep at `score`: 1 up to 1, fading
    /// linearly to 0 at `prior_at` (0 for NaN); always 1 without `prior_at`.
    pub fn weight(&self, score: f64) -> f64 {
        let Some(prior_at) = self.prior_at else {
            return 1.0;
        };
        if score.is_nan() {
            return 0.0;
        }
        ((prior_at - score) / (prior_at - 1.0)).clamp(0.0, 1.0)
    }

    /// The score is past the flag (or not a number).
    pub fn novel(&self, score: f64) -> bool {
        score.is_nan() || score > 1.0
    }
}

/// Scores operating points against a covering ([`Novelty::scorer`]).
#[derive(Clone, Debug)]
pub struct Scorer {
    inputs: Vec<usize>,
    /// The coordinate (position in `inputs`) the points are sorted by.
    axis: usize,
    /// Each point's `axis` coordinate, ascending.
    keys: Vec<f64>,
    /// The points in that order.
    points: Vec<f64>,
    flag_distance: f64,
    /// The nearest point of the last score: the operating point moves little from one
    /// tick to the next, so its distance is a tight first bound.
    last: usize,
}

impl Scorer {
    /// Distance of the normalised input vector `x` (all the model's inputs) to the
    /// nearest point, over the flag distance (NaN where an input it reads is NaN).
    pub fn score(&mut self, x: &[f64]) -> f64 {
        let d = self.inputs.len().min(MAX_INPUTS);
        let mut row = [0.0; MAX_INPUTS];
        for (k, &c) in self.inputs.iter().take(d).enumerate() {
            row[k] = x[c];
        }
        let row = &row[..d];
        if row.iter().any(|v| v.is_nan()) {
            return f64::NAN;
        }
        let q = row[self.axis];
        let dist2 = |i: usize, best: f64| dist2(row, &self.points[i * d..(i + 1) * d], best);
        // Outward from q along the sorted axis, nearer side first, until the axis
        // alone is farther than the best so far on both sides.
        let n = self.keys.len();
        let mut hi = self.keys.partition_point(|k| *k < q);
        let mut lo = hi;
        let mut best = if self.last < n {
            dist2(self.last, f64::INFINITY)
        } else {
            f64::INFINITY
        };
        let mut nearest_at = self.last;
        loop {
            let below = if lo > 0 {
                q - self.keys[lo - 1]
            } else {
                f64::INFINITY
            };
            let above = if hi < n {
                self.keys[hi] - q
            } else {
                f64::INFINITY
            };
            if below.min(above).powi(2) >= best || (lo == 0 && hi == n) {
                break;
            }
            let i = if below <= above {
                lo -= 1;
                lo
            } else {
                hi += 1;
                hi - 1
            };
            let s = dist2(i, best);
            if s < best {
                best = s;
                nearest_at = i;
            }
        }
        self.last = nearest_at;
        best.sqrt() / self.flag_distance
    }
}

/// The pipeline's novelty state: its inputs low-passed ([`SMOOTHING_S`]: an operating
/// point lasts, a noisy sample does not, and noise only ever adds distance), scored
/// every [`SCORE_PERIOD_S`].
#[derive(Clone, Debug)]
pub struct Tracker {
    scorer: Scorer,
    smoothed: Vec<f64>,
    last_ns: Option<i64>,
    /// When the held score was computed, and the score.
    scored: Option<(i64, f64)>,
}

impl Tracker {
    /// The tracker of `novelty`, with nothing seen yet.
    pub fn new(novelty: &Novelty) -> Tracker {
        Tracker {
            scorer: novelty.scorer(),
            smoothed: Vec::new(),
            last_ns: None,
            scored: None,
        }
    }

    /// Takes the normalised features `x` of the tick at `t_ns`; returns the score.
    pub fn update(&mut self, t_ns: i64, x: &[f64]) -> f64 {
        let dt = self.last_ns.map(|t0| (t_ns - t0) as f64 * 1e-9);
        self.last_ns = Some(t_ns);
        match dt {
            Some(dt) if dt > 0.0 && dt <= RESTART_GAP_S && self.smoothed.len() == x.len() => {
                let a = 1.0 - (-dt / SMOOTHING_S).exp();
                for (s, v) in self.smoothed.iter_mut().zip(x) {
                    *s += a * (v - *s);
                }
            }
            // A start, a gap or a step back in time: start over from this sample.
            _ => {
                self.smoothed.clear();
                self.smoothed.extend_from_slice(x);
                self.scored = None;
            }
        }
        match self.scored {
            Some((at, score)) if (t_ns - at) as f64 * 1e-9 < SCORE_PERIOD_S => score,
            _ => {
                let score = self.scorer.score(&self.smoothed);
                self.scored = Some((t_ns, score));
                score
            }
        }
    }
}

/// Most inputs a novelty reads (a model has far fewer values than this).
const MAX_INPUTS: usize = 32;

/// Squared distance of `row` to the nearest of `points` (each `row.len()` values).
fn nearest(points: &[f64], row: &[f64]) -> f64 {
    points
        .chunks_exact(row.len())
        .fold(f64::INFINITY, |best, p| best.min(dist2(row, p, best)))
}

/// Squared distance of `a` and `b`, summed only until it reaches `best` (then some
/// value at least `best`: the point is not nearer).
fn dist2(a: &[f64], b: &[f64], best: f64) -> f64 {
    let mut s = 0.0;
    for (x, y) in a.iter().zip(b) {
        s += (x - y) * (x - y);
        if s >= best {
            break;
        }
    }
    s
}

/// The leader covering of `rows` with at most `cap` points and the smallest radius a
/// bisection finds for it.
fn smallest_cover(rows: &[f64], d: usize, cap: usize) -> (Vec<f64>, f64) {
    // Normalised rows span [-1, 1]: one point covers everything at 2·√d.
    let (mut lo, mut hi) = (0.0, 2.0 * (d as f64).sqrt());
    let mut best = cover(rows, d, hi, usize::MAX).expect("no cap");
    for _ in 0..14 {
        let r = 0.5 * (lo + hi);
        match cover(rows, d, r, cap) {
            Some(p) => {
                hi = r;
                best = p;
            }
            None => lo = r,
        }
    }
    (best, hi)
}

/// Leader covering of `rows` (`d` values each) with radius `r`: a row farther than `r`
/// from every point so far becomes a point. None once more than `cap` are needed.
fn cover(rows: &[f64], d: usize, r: f64, cap: usize) -> Option<Vec<f64>> {
    let r2 = r * r;
    let mut points: Vec<f64> = Vec::new();
    'rows: for row in rows.chunks_exact(d) {
        for p in points.chunks_exact(d) {
            let mut s = 0.0;
            for k in 0..d {
                let e = row[k] - p[k];
                s += e * e;
            }
            if s <= r2 {
                continue 'rows;
            }
        }
        if points.len() / d >= cap {
            return None;
        }
        points.extend_from_slice(row);
    }
    Some(points)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rows on a curve y = x² in 2-D (with a third, unread column).
    fn curve(n: usize) -> Vec<f64> {
        (0..n)
            .flat_map(|i| {
                let x = -1.0 + 2.0 * i as f64 / (n - 1) as f64;
                [x, x * x, 0.3]
            })
            .collect()
    }

    /// Every fifth row held out.
    fn fifths(n: usize) -> Vec<bool> {
        (0..n).map(|i| i % 5 == 0).collect()
    }

    #[test]
    fn every_training_row_is_within_the_radius_and_the_cap_holds() {
        let x = curve(5000);
        let cfg = NoveltyConfig {
            points: 40,
            ..NoveltyConfig::default()
        };
        let nov = Novelty::build(&x, 3, vec![0, 1], &fifths(5000), &cfg, 7).unwrap();
        assert!(nov.points.len() / 2 <= 40);
        nov.check(3).unwrap();
        let worst = x
            .chunks_exact(3)
            .map(|r| nearest(&nov.points, &r[..2]).sqrt())
            .fold(0.0, f64::max);
        assert!(worst <= nov.radius, "a training row is {worst} away");
        // The radius is tight. The curve is 2.96 long: 40 points cover it only with
        // r ≥ 2.96/80, and leader points lie more than r apart along it, so r = 2.96/39
        // needs at most 40.
        assert!(
            nov.radius > 2.95 / 80.0 && nov.radius < 2.97 / 39.0 + 1e-3,
            "radius {}",
            nov.radius
        );
        assert!(nov.flag_distance >= nov.radius);
    }

    #[test]
    fn a_point_off_the_curve_is_novel_though_each_coordinate_is_in_range() {
        let x = curve(5000);
        let cfg = NoveltyConfig {
            prior_at: Some(2.0),
            ..NoveltyConfig::default()
        };
        let nov = Novelty::build(&x, 3, vec![0, 1], &fifths(5000), &cfg, 7).unwrap();
        // x = 0 and y = 0.8: both inside their training ranges, far from y = x².
        let s = nov.scorer().score(&[0.0, 0.8, 0.3]);
        assert!(nov.novel(s), "score {s}");
        assert_eq!(nov.weight(s), 0.0);
        let on = nov.scorer().score(&[0.5, 0.25, -0.9]);
        assert!(!nov.novel(on) && nov.weight(on) == 1.0, "score {on}");
        assert!(nov.novel(f64::NAN) && nov.weight(f64::NAN) == 0.0);
    }

    #[test]
    fn the_flag_distance_is_what_held_out_rows_need() {
        // The held-out rows are the curve's right end, x > 0.8, which the others do
        // not reach: the flag distance must stretch to them.
        let x = curve(5000);
        let held: Vec<bool> = x.chunks_exact(3).map(|r| r[0] > 0.8).collect();
        let nov = Novelty::build(&x, 3, vec![0, 1], &held, &NoveltyConfig::default(), 7).unwrap();
        // (1, 1) is about 0.28 from (0.8, 0.64), the others' nearest row.
        assert!(
            nov.flag_distance > 0.25,
            "flag distance {}",
            nov.flag_distance
        );
        let none = vec![false; 5000];
        assert!(Novelty::build(&x, 3, vec![0, 1], &none, &NoveltyConfig::default(), 7).is_none());
    }

    #[test]
    fn the_sorted_scan_finds_the_nearest_point_of_the_plain_one() {
        use rand::RngExt;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let points: Vec<f64> = (0..3000).map(|_| rng.random_range(-1.0..1.0)).collect();
        let nov = Novelty {
            inputs: vec![0, 2, 3],
            points,
            radius: 0.1,
            flag_distance: 0.2,
            prior_at: None,
        };
        let mut scorer = nov.scorer();
        for _ in 0..500 {
            let x: Vec<f64> = (0..4).map(|_| rng.random_range(-1.5..1.5)).collect();
            let row = [x[0], x[2], x[3]];
            let plain = nearest(&nov.points, &row).sqrt() / 0.2;
            assert!((scorer.score(&x) - plain).abs() < 1e-12, "{x:?}");
        }
        assert!(scorer.score(&[0.0, 0.0, f64::NAN, 0.0]).is_nan());
    }

    #[test]
    fn the_weight_fades_between_the_flag_and_the_prior() {
        let mut nov = Novelty {
            inputs: vec![0],
            points: vec![0.0],
            radius: 0.05,
            flag_distance: 0.1,
            prior_at: Some(2.0),
        };
        assert_eq!(nov.weight(1.0), 1.0);
        assert!((nov.weight(1.5) - 0.5).abs() < 1e-12);
        assert_eq!(nov.weight(3.0), 0.0);
        assert!((nov.scorer().score(&[0.25]) - 2.5).abs() < 1e-12);
        nov.prior_at = None;
        assert_eq!(nov.weight(3.0), 1.0);
    }

    #[test]
    fn bad_settings_and_files_are_refused() {
        let bad = NoveltyConfig {
            prior_at: Some(1.0),
            ..NoveltyConfig::default()
        };
        assert!(bad.check().unwrap_err().contains("prior_at"));
        let mut nov = Novelty {
            inputs: vec![0, 4],
            points: vec![0.0, 0.0],
            radius: 0.1,
            flag_distance: 0.2,
            prior_at: None,
        };
        assert!(nov.check(3).unwrap_err().contains("indices"));
        nov.inputs = vec![0, 1];
        nov.points.push(1.0);
        assert!(nov.check(3).unwrap_err().contains("multiple of 2"));
        nov.points.pop();
        nov.flag_distance = 0.05;
        assert!(
            nov.check(3)
                .unwrap_err()
                .contains("radius <= flag_distance")
        );
    }
}
