//! A recorded drive read through worse sensors than the car had (`sideslip eval
//! --degrade`): white noise on ay (a raw, vibrating accelerometer) and a speed signal of
//! other dynamics (low-passed, late, mis-scaled), to see how the estimate holds up on
//! real data it was not trained for.

use std::collections::VecDeque;
use std::str::FromStr;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::can::Timestamp;
use crate::signals::quantity::{Quantity, Values};

/// What to do to the signals, e.g. `ay-noise=4,vx-lowpass=2,vx-delay=0.1,vx-scale=1.01`.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct Degrade {
    /// RMS white noise added to ay, m/s².
    pub ay_noise_mps2: f64,
    /// Corner frequency of a first-order low-pass on vx, Hz (0: none).
    pub vx_lowpass_hz: f64,
    /// vx arrives this much later, s.
    pub vx_delay_s: f64,
    /// vx is read times this.
    pub vx_scale: f64,
    /// Seed of the noise.
    pub seed: u64,
}

impl Default for Degrade {
    fn default() -> Self {
        Degrade {
            ay_noise_mps2: 0.0,
            vx_lowpass_hz: 0.0,
            vx_delay_s: 0.0,
            vx_scale: 1.0,
            seed: 1,
        }
    }
}

const KEYS: &str = "ay-noise (m/s2), vx-lowpass (Hz), vx-delay (s), vx-scale, seed";

impl FromStr for Degrade {
    type Err = String;

    fn from_str(spec: &str) -> Result<Degrade, String> {
        let mut d = Degrade::default();
        for part in spec.split(',').map(str::trim).filter(|p| !p.is_empty()) {
            let (key, value) = part
                .split_once('=')
                .ok_or_else(|| format!("`{part}`: expected KEY=VALUE, keys: {KEYS}"))?;
            let number = |ok: fn(f64) -> bool, what: &str| -> Result<f64, String> {
                match value.trim().parse::<f64>() {
                    Ok(v) if v.is_finite() && ok(v) => Ok(v),
                    _ => Err(format!("`{part}`: {key} must be {what}")),
                }
            };
            let at_least_0 = |v: f64| v >= 0.0;
            let least = "a number of at least 0";
            match key.trim() {
                "ay-noise" => d.ay_noise_mps2 = number(at_least_0, least)?,
                "vx-lowpass" => d.vx_lowpass_hz = number(at_least_0, least)?,
                "vx-delay" => d.vx_delay_s = number(at_least_0, least)?,
                "vx-scale" => d.vx_scale = number(|v| v > 0.0, "a number above 0")?,
                "seed" => {
                    d.seed = value
                        .trim()
                        .parse()
                        .map_err(|_| format!("`{part}`: seed must be a whole number"))?
                }
                other => return Err(format!("`{other}`: unknown key; keys: {KEYS}")),
            }
        }
        Ok(d)
    }
}

/// [`Degrade`] applied row by row.
#[derive(Clone, Debug)]
pub struct Degrader {
    cfg: Degrade,
    rng: ChaCha8Rng,
    /// The ay noise (None: none).
    ay_noise: Option<Normal<f64>>,
    /// The low-passed vx and when it was last updated, ns.
    vx_lp: Option<(i64, f64)>,
    /// Low-passed vx values waiting out the delay.
    late: VecDeque<(i64, f64)>,
    vx_out: Option<f64>,
}

impl Degrader {
    /// A degrader for `cfg`.
    pub fn new(cfg: Degrade) -> Degrader {
        Degrader {
            rng: ChaCha8Rng::seed_from_u64(cfg.seed),
            ay_noise: (cfg.ay_noise_mps2 > 0.0)
                .then(|| Normal::new(0.0, cfg.ay_noise_mps2).expect("checked at parse")),
            cfg,
            vx_lp: None,
            late: VecDeque::new(),
            vx_out: None,
        }
    }

    /// Degrades one row at `t` in place.
    pub fn apply(&mut self, t: Timestamp, v: &mut Values) {
        if let (Some(ay), Some(noise)) = (&mut v[Quantity::Ay.index()], &self.ay_noise) {
            *ay += noise.sample(&mut self.rng);
        }
        if let Some(vx) = v[Quantity::Vx.index()] {
            let lp = match self.vx_lp {
                Some((t0, y)) if self.cfg.vx_lowpass_hz > 0.0 => {
                    let dt = (t.0 - t0).max(0) as f64 * 1e-9;
                    let tau = 1.0 / (2.0 * std::f64::consts::PI * self.cfg.vx_lowpass_hz);
                    y + (1.0 - (-dt / tau).exp()) * (vx - y)
                }
                _ => vx,
            };
            self.vx_lp = Some((t.0, lp));
            self.late.push_back((t.0, lp));
        }
        // The newest value that has waited out the delay (the first one until then).
        let due = t.0 - (self.cfg.vx_delay_s * 1e9) as i64;
        while let Some(&(tq, y)) = self.late.front() {
            if tq > due && self.vx_out.is_some() {
                break;
            }
            self.vx_out = Some(y);
            self.late.pop_front();
            if tq > due {
                break;
            }
        }
        if v[Quantity::Vx.index()].is_some() {
            v[Quantity::Vx.index()] = self.vx_out.map(|y| y * self.cfg.vx_scale);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(vx: f64, ay: f64) -> Values {
        let mut v: Values = [None; crate::signals::quantity::QUANTITIES.len()];
        v[Quantity::Vx.index()] = Some(vx);
        v[Quantity::Ay.index()] = Some(ay);
        v
    }

    #[test]
    fn specs_parse_and_bad_ones_name_the_key() {
        let d: Degrade = "ay-noise=4, vx-lowpass=2,vx-delay=0.1,vx-scale=1.01"
            .parse()
            .unwrap();
        assert_eq!((d.ay_noise_mps2, d.vx_lowpass_hz), (4.0, 2.0));
        assert_eq!((d.vx_delay_s, d.vx_scale, d.seed), (0.1, 1.01, 1));
        let e = "ay-nois=4".parse::<Degrade>().unwrap_err();
        assert!(e.contains("`ay-nois`: unknown key"), "{e}");
        let e = "vx-delay=-1".parse::<Degrade>().unwrap_err();
        assert!(e.contains("vx-delay must be a number of at least 0"), "{e}");
        assert!(
            "vx-scale"
                .parse::<Degrade>()
                .unwrap_err()
                .contains("KEY=VALUE")
        );
    }

    #[test]
    fn speed_is_late_low_passed_and_scaled_and_ay_gets_its_noise() {
        let d: Degrade = "ay-noise=4,vx-lowpass=2,vx-delay=0.1,vx-scale=1.01"
            .parse()
            .unwrap();
        let mut g = Degrader::new(d);
        let (mut vx, mut ay2) = (Vec::new(), 0.0);
        for k in 0..2000 {
            // A step from 10 to 20 m/s at 1 s; 100 Hz.
            let mut v = row(if k < 100 { 10.0 } else { 20.0 }, 0.0);
            g.apply(Timestamp(k * 10_000_000), &mut v);
            vx.push(v[Quantity::Vx.index()].unwrap());
            ay2 += v[Quantity::Ay.index()].unwrap().powi(2);
        }
        let rms = (ay2 / 2000.0).sqrt();
        assert!((rms - 4.0).abs() < 0.2, "{rms}");
        // Before the step and for 100 ms after it: the old speed, scaled.
        assert!((vx[100] - 10.1).abs() < 1e-9 && (vx[109] - 10.1).abs() < 1e-9);
        assert!(vx[110] > 10.1);
        // A 2 Hz first-order low-pass reaches 63 % after τ = 80 ms (plus the delay).
        let at = |k: usize| (vx[k] / 1.01 - 10.0) / 10.0;
        assert!(at(116) < 0.63 && at(121) > 0.63, "{} {}", at(116), at(121));
        assert!((vx[1999] - 20.2).abs() < 1e-6);
    }
}
