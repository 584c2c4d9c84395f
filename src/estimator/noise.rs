//! White noise measured on a signal, as the fused filter and the physical model both
//! need it: half the mean square of the tick-to-tick change.

/// Time constant over which white noise is measured ([`white_variance`]), s: long
/// against a tick, short against a change of road (a rough surface's vibration).
pub const NOISE_TIME_S: f64 = 1.0;

/// Measures the variance of the white noise on a signal: half the mean square of its
/// tick-to-tick change (a smooth signal's own change is small against it), low-passed
/// over [`NOISE_TIME_S`]. `last` is the signal's previous value (None after a restart).
pub fn white_variance(var: &mut f64, last: &mut Option<f64>, dt: f64, value: f64) {
    if let Some(prev) = *last {
        let a = 1.0 - (-dt / NOISE_TIME_S).exp();
        let d = value - prev;
        *var += a * (0.5 * d * d - *var);
    }
    *last = Some(value);
}
