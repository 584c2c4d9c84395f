//! The pipeline's clock for live frames. Kernel receive stamps are CLOCK_REALTIME: an
//! NTP step moves them back or jumps them ahead. Stamps are used as they are while they
//! go forward by no more than the monotonic clock says has passed (plus [`MAX_STEP_NS`]);
//! a stamp that goes back, or jumps further ahead, is a clock step, and across it the
//! clock is re-based on the monotonic clock, so the differentiators always see the true
//! interval, never a negative or absurd dt. (A stamp may advance *less* than the
//! monotonic clock: frames wait in the socket while the process is busy; that is not a
//! step, and the stamps stay exact, which keeps replays of captures bit-identical.)

use std::time::Instant;

/// How much further than the monotonic clock a stamp may advance before it counts as a
/// forward clock step, ns (chrony and ntpd step only beyond 1 s and 128 ms by default;
/// smaller errors are slewed).
pub const MAX_STEP_NS: i64 = 100_000_000;

/// Maps kernel stamps to a continuous pipeline time.
#[derive(Clone, Debug, Default)]
pub struct StampClock {
    last: Option<(i64, i64, Instant)>,
    /// Clock steps seen.
    pub steps: u64,
}

impl StampClock {
    /// Pipeline time for a frame stamped `kernel_ns`, received at `now`.
    pub fn map(&mut self, kernel_ns: i64, now: Instant) -> i64 {
        let t = match self.last {
            None => kernel_ns,
            Some((k0, p0, m0)) => {
                let mono = now.saturating_duration_since(m0).as_nanos() as i64;
                let dk = kernel_ns - k0;
                if dk >= 0 && dk - mono <= MAX_STEP_NS {
                    p0 + dk
                } else {
                    self.steps += 1;
                    p0 + mono.max(1)
                }
            }
        };
        self.last = Some((kernel_ns, t, now));
        t
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn clock_steps_back_and_forward_become_the_true_interval() {
        let mut c = StampClock::default();
        let m0 = Instant::now();
        let at = |ms: u64| m0 + Duration::from_millis(ms);
        let base = 1_700_000_000_000_000_000i64;
        assert_eq!(c.map(base, at(0)), base);
        assert_eq!(c.map(base + 10_000_000, at(10)), base + 10_000_000);
        // NTP steps the realtime clock back an hour: 10 ms still pass.
        let back = base - 3_600_000_000_000;
        assert_eq!(c.map(back + 20_000_000, at(20)), base + 20_000_000);
        assert_eq!(c.map(back + 30_000_000, at(30)), base + 30_000_000);
        // And forward a day.
        let fwd = base + 86_400_000_000_000;
        assert_eq!(c.map(fwd, at(40)), base + 40_000_000);
        assert_eq!(c.steps, 2);
        // Ordinary receive jitter is kept as stamped.
        assert_eq!(c.map(fwd + 10_000_000, at(52)), base + 50_000_000);
        // Frames that waited 300 ms in the socket are not a step either.
        assert_eq!(c.map(fwd + 20_000_000, at(352)), base + 60_000_000);
        assert_eq!(c.steps, 2);
    }
}
