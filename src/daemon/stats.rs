//! What the daemon counts: frames, estimates, sends, reloads, faults, outages, clock
//! steps, and the latency of each estimate (a bounded sketch, however long it runs).

use metrics_util::storage::Summary;
use rustc_hash::FxHashMap;

use crate::bus::BusFault;
use crate::can::CanId;

/// Reloads on SIGHUP.
#[derive(Copy, Clone, Debug, Default, PartialEq, Eq)]
pub struct Reloads {
    /// Applied.
    pub applied: u64,
    /// Rejected (a bad new config; the old one kept running).
    pub rejected: u64,
    /// Applied ones that kept the pipeline's state (model, DBC and signal map unchanged).
    pub kept_state: u64,
}

/// GRIP frames (sent only with a `grip_message`).
#[derive(Copy, Clone, Debug, Default, PartialEq)]
pub struct GripCounts {
    /// Handed to the bus.
    pub sent: u64,
    /// That could not be sent.
    pub unsent: u64,
    /// The estimate of the last GRIP frame.
    pub last: Option<crate::estimator::grip::GripEstimate>,
}

/// Counts since the start (the stats line, the metrics, the tests).
#[derive(Clone, Debug, Default)]
pub struct RunStats {
    /// Frames received, per ID.
    pub frames: FxHashMap<CanId, u64>,
    /// Estimates made.
    pub estimates: u64,
    /// Of which VALID.
    pub valid: u64,
    /// Restarts of the fused filter by the kinematics-only path's time bound: each a
    /// run-away stopped.
    pub fusion_restarts: u64,
    /// Output frames handed to the bus.
    pub sent: u64,
    /// Output frames that could not be sent.
    pub unsent: u64,
    /// GRIP frames.
    pub grip: GripCounts,
    /// Bus fault episodes (error frames) seen.
    pub faults: u64,
    /// Times the interface was lost.
    pub outages: u64,
    /// Reloads.
    pub reloads: Reloads,
    /// Clock steps of the receive stamps.
    pub clock_steps: u64,
}

/// Error frames since the last data frame: logged when the first arrives and summed up
/// when frames flow again, so a controller stuck in bus-off does not flood the journal.
#[derive(Debug, Default)]
pub struct FaultEpisode {
    /// Error frames in the episode.
    pub frames: u64,
    /// Every distinct fault seen.
    pub faults: Vec<BusFault>,
}

impl FaultEpisode {
    /// Adds one error frame's faults.
    pub fn add(&mut self, faults: Vec<BusFault>) {
        self.frames += 1;
        for f in faults {
            if !self.faults.contains(&f) {
                self.faults.push(f);
            }
        }
    }
}

/// Latency percentiles, µs.
#[derive(Copy, Clone, Debug, Default, PartialEq)]
pub struct Percentiles {
    /// Samples.
    pub count: usize,
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
}

/// Reference frame in → output frame handed to the bus, µs, since the last stats line:
/// a DDSketch (metrics-util's `Summary`: 0.5 % relative error, at most 4,096 buckets of
/// 8 bytes), so memory stays bounded when no stats line ever drains it.
pub struct Latency(Summary);

impl Default for Latency {
    fn default() -> Self {
        Latency(Summary::new(0.005, 4096, 1e-3))
    }
}

impl std::fmt::Debug for Latency {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Latency({} samples)", self.0.count())
    }
}

impl Latency {
    /// Records one sample.
    pub fn record(&mut self, us: f64) {
        self.0.add(us);
    }

    /// The sketch's size in bytes (bounded by its bucket limit).
    pub fn size_bytes(&self) -> usize {
        self.0.estimated_size()
    }

    /// The percentiles so far, and a fresh start.
    pub fn take(&mut self) -> Percentiles {
        let s = std::mem::take(self).0;
        Percentiles {
            count: s.count(),
            p50: s.quantile(0.5).unwrap_or(0.0),
            p99: s.quantile(0.99).unwrap_or(0.0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn latency_stays_bounded_and_its_percentiles_are_within_the_sketch_error() {
        let mut l = Latency::default();
        // Two million samples spread over twelve decades (1 ns to 1000 s, in µs).
        let mut values: Vec<f64> = (0..2_000_000u32)
            .map(|i| {
                1e-3 * 10f64.powf(12.0 * f64::from(i.wrapping_mul(2_654_435_761) % 1_000_000) / 1e6)
            })
            .collect();
        for v in &values {
            l.record(*v);
        }
        assert!(
            l.size_bytes() <= 4096 * 8 + 1024,
            "{} bytes",
            l.size_bytes()
        );
        values.sort_by(f64::total_cmp);
        let truth = |q: f64| values[((values.len() - 1) as f64 * q).round() as usize];
        let p = l.take();
        assert_eq!(p.count, 2_000_000);
        for (got, q) in [(p.p50, 0.5), (p.p99, 0.99)] {
            let rel = (got / truth(q) - 1.0).abs();
            assert!(rel < 0.006, "q {q}: {got} vs {} ({rel:.2e})", truth(q));
        }
        assert_eq!(l.take().count, 0);
    }
}
