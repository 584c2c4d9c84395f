//! Differentiators: the "series of differentiators" in front of the NNLI network.
//!
//! Both take samples with their own timestamps (time comes only from the frames), so dt
//! varies and may be bad: a non-positive or absurd dt (a timestamp that jumped, e.g. an
//! NTP step on CLOCK_REALTIME) re-seeds the state instead of producing a spike.

use serde::{Deserialize, Serialize};

/// Largest gap between samples that is still differentiated across by default, s (the
/// pipeline sets each differentiator's gap to its signal's staleness timeout instead).
pub const MAX_DT_S: f64 = 0.5;

/// Which differentiator, with its settings (stored in the model file).
#[derive(Copy, Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum DifferentiatorSpec {
    /// Difference quotient through a first-order low-pass of time constant `tau_s`.
    FilteredDifference {
        /// Time constant, s.
        tau_s: f64,
    },
    /// Levant's robust exact differentiator (first order, super-twisting form) for signals
    /// whose derivative changes at most `lipschitz` units/s² (Levant 2003, λ1 = 1.5,
    /// λ2 = 1.1).
    Levant {
        /// Bound on |second derivative| of the signal.
        lipschitz: f64,
    },
}

/// A running differentiator.
#[derive(Clone, Debug)]
pub struct Differentiator {
    spec: DifferentiatorSpec,
    last_t: Option<f64>,
    /// Filtered difference: previous input. Levant: z0, the signal estimate.
    x: f64,
    /// The derivative estimate.
    d: f64,
    /// Levant: the previous input sample (the input is interpolated between samples).
    u: f64,
    /// Time differentiated since the last (re-)seed, s.
    since_seed: f64,
    /// A longer gap between samples re-seeds, s.
    max_gap_s: f64,
}

impl Differentiator {
    /// A fresh differentiator.
    pub fn new(spec: DifferentiatorSpec) -> Differentiator {
        Differentiator {
            spec,
            last_t: None,
            x: 0.0,
            d: 0.0,
            u: 0.0,
            since_seed: 0.0,
            max_gap_s: MAX_DT_S,
        }
    }

    /// The same, re-seeding after gaps longer than `max_gap_s`: a slope taken across a
    /// gap in which the signal was stale is not the signal's derivative.
    pub fn with_max_gap(mut self, max_gap_s: f64) -> Differentiator {
        self.max_gap_s = max_gap_s;
        self
    }

    /// Time after a (re-)seed until the estimate has converged: 2τ for the filtered
    /// difference (86 % of a step), 50 ms for Levant's (finite-time convergence).
    pub fn settle_time(&self) -> f64 {
        match self.spec {
            DifferentiatorSpec::FilteredDifference { tau_s } => 2.0 * tau_s,
            DifferentiatorSpec::Levant { .. } => 0.05,
        }
    }

    /// True once the estimate has converged since the last (re-)seed: before, it still
    /// holds the slope from before a gap (or none), and must not be trusted.
    pub fn settled(&self) -> bool {
        self.last_t.is_some() && self.since_seed >= self.settle_time()
    }

    /// The settings.
    pub fn spec(&self) -> DifferentiatorSpec {
        self.spec
    }

    /// Feeds sample `x` taken at `t` seconds; returns the derivative estimate.
    pub fn update(&mut self, t: f64, x: f64) -> f64 {
        let dt = match self.last_t {
            Some(t0) => t - t0,
            None => f64::NAN,
        };
        if !(dt > 0.0 && dt <= self.max_gap_s && x.is_finite()) {
            // First sample, a gap, or time going backwards: re-seed, keep the last slope.
            if x.is_finite() {
                self.x = x;
                self.u = x;
                self.last_t = Some(t);
                self.since_seed = 0.0;
            }
            return self.d;
        }
        self.last_t = Some(t);
        self.since_seed += dt;
        match self.spec {
            DifferentiatorSpec::FilteredDifference { tau_s } => {
                let raw = (x - self.x) / dt;
                self.x = x;
                self.d += dt / (tau_s + dt) * (raw - self.d);
            }
            DifferentiatorSpec::Levant { lipschitz } => {
                // Sub-steps of at most 1 ms keep the explicit discretisation stable; the
                // input is interpolated linearly across them, since a held (staircase)
                // input would bias the slope low at every sample instant.
                let n = (dt / 1e-3 - 1e-9).ceil().max(1.0);
                let h = dt / n;
                let u0 = self.u;
                self.u = x;
                for k in 1..=n as usize {
                    let f = u0 + (x - u0) * (k as f64 / n);
                    let e = self.x - f;
                    let s = e.signum();
                    self.x += h * (-1.5 * lipschitz.sqrt() * e.abs().sqrt() * s + self.d);
                    self.d += h * (-1.1 * lipschitz * s);
                }
            }
        }
        self.d
    }

    /// The current derivative estimate.
    pub fn value(&self) -> f64 {
        self.d
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    /// Gain and phase lag (deg) of a differentiator at `f_hz`, from projecting its output
    /// onto the true derivative's sine and cosine over whole periods after settling; and
    /// the RMS of its output for white noise of RMS 1 (noise gain, 1/s).
    fn characterise(spec: DifferentiatorSpec, f_hz: f64, noise_rms: f64) -> (f64, f64, f64) {
        let dt = 0.01;
        let w = 2.0 * std::f64::consts::PI * f_hz;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let noise = Normal::new(0.0, 1.0).unwrap();
        let mut d = Differentiator::new(spec);
        let (mut c, mut s, mut n) = (0.0, 0.0, 0);
        let settle = 500;
        let periods = 10.0;
        let samples = settle + (periods / f_hz / dt) as usize;
        for k in 0..samples {
            let t = k as f64 * dt;
            let y = d.update(t, (w * t).sin() + noise_rms * noise.sample(&mut rng));
            if k >= settle {
                // True derivative is w·cos(wt); project the estimate on cos and sin.
                c += y * (w * t).cos();
                s += y * (w * t).sin();
                n += 1;
            }
        }
        let (c, s) = (2.0 * c / n as f64 / w, 2.0 * s / n as f64 / w);
        let gain = c.hypot(s);
        let lag = s.atan2(c).to_degrees();
        let mut d = Differentiator::new(spec);
        let mut sum2 = 0.0;
        for k in 0..20_000 {
            let y = d.update(k as f64 * dt, noise.sample(&mut rng));
            if k > 500 {
                sum2 += y * y;
            }
        }
        (gain, lag, (sum2 / 19_499.0).sqrt())
    }

    /// The figures the README quotes (gain, phase lag in degrees, noise gain /s, at
    /// 0.5, 1 and 2 Hz), held to their last quoted digit.
    #[test]
    fn phase_lag_and_noise_gain_on_a_noisy_sine() {
        let filtered = DifferentiatorSpec::FilteredDifference { tau_s: 0.03 };
        // L must bound |f''|: 1.5 × (2π·2 Hz)² for a unit sine up to 2 Hz.
        let levant = DifferentiatorSpec::Levant { lipschitz: 240.0 };
        // The slow filter the shipped model uses on quantised/noisy signals.
        let slow = DifferentiatorSpec::FilteredDifference { tau_s: 0.3 };
        type Quoted = [(f64, f64, f64); 3];
        let table: [(&str, DifferentiatorSpec, Quoted); 3] = [
            (
                "filtered difference tau 30 ms",
                filtered,
                [(0.99, 6.3, 26.8), (0.98, 12.4, 26.7), (0.92, 23.8, 26.7)],
            ),
            (
                "Levant L 240",
                levant,
                [(1.0, 1.3, 4.5), (1.0, 2.7, 4.5), (1.0, 5.1, 4.5)],
            ),
            (
                "filtered difference tau 300 ms",
                slow,
                [(0.72, 44.0, 3.3), (0.46, 62.0, 3.3), (0.25, 75.0, 3.2)],
            ),
        ];
        for (name, spec, quoted) in table {
            for (f, (q_gain, q_lag, q_noise)) in [0.5, 1.0, 2.0].into_iter().zip(quoted) {
                let (gain, lag, noise_gain) = characterise(spec, f, 0.01);
                eprintln!(
                    "{name}: {f} Hz: gain {gain:.3}, phase lag {lag:.1} deg; noise gain {noise_gain:.1} /s"
                );
                // Lags quoted to 0.1° (the slow filter's to 1°), gains to 0.01.
                let lag_tol = if q_lag >= 40.0 { 0.6 } else { 0.06 };
                assert!(
                    (gain - q_gain).abs() <= 0.006,
                    "{name} at {f} Hz: gain {gain}"
                );
                assert!(
                    (lag - q_lag).abs() <= lag_tol,
                    "{name} at {f} Hz: lag {lag}"
                );
                assert!(
                    (noise_gain - q_noise).abs() <= 0.11,
                    "{name} at {f} Hz: noise gain {noise_gain}"
                );
            }
        }
        // The slow filter's lag is its first-order lag atan(ωτ).
        for f in [0.5, 1.0, 2.0] {
            let w = 2.0 * std::f64::consts::PI * f * 0.3;
            let (_, lag, _) = characterise(slow, f, 0.01);
            assert!(
                (lag - w.atan().to_degrees()).abs() < 2.0,
                "lag {lag} at {f} Hz"
            );
        }
    }

    #[test]
    fn bad_time_steps_reseed_instead_of_spiking() {
        for spec in [
            DifferentiatorSpec::FilteredDifference { tau_s: 0.03 },
            DifferentiatorSpec::Levant { lipschitz: 240.0 },
        ] {
            let mut d = Differentiator::new(spec);
            for k in 0..200 {
                d.update(k as f64 * 0.01, 2.0 * k as f64 * 0.01);
            }
            let before = d.value();
            // Levant chatters by about L·h (0.24 here) around the true slope.
            assert!((before - 2.0).abs() < 0.2, "{spec:?}: slope {before}");
            // Time jumps back 10 s, then forward an hour, then a NaN sample.
            assert_eq!(d.update(-8.0, 4.0), before);
            assert_eq!(d.update(3600.0, 4.0), before);
            assert_eq!(d.update(3600.01, f64::NAN), before);
            assert!(
                !d.settled(),
                "a re-seeded differentiator holds an old slope"
            );
            let after = d.update(3600.02, 4.0 + 0.02 * 2.0);
            let mut t = 3600.02;
            while !d.settled() {
                t += 0.01;
                d.update(t, 4.0 + (t - 3600.0) * 2.0);
                assert!(t < 3601.0, "{spec:?} never settles");
            }
            assert!(
                after.is_finite() && (after - before).abs() < 5.0,
                "{spec:?}: {after}"
            );
        }
    }
}
