//! The fused estimate: a kinematic observer aided by the network.
//!
//! The NNLI has no drift but no history: it jitters from frame to frame and is wrong,
//! for seconds at a time, where the training data left it unsure. Integrating the
//! kinematic relation β̇ = cos β·(ay·cos β − ax·sin β)/vx − γ (ay, γ corrected for their
//! biases; ≈ ay/vx − γ − β·ax/vx at small β) has history and
//! smoothness but drifts with every sensor bias. This (extended) Kalman filter uses the
//! first as the drift-free measurement of the second.
//!
//! State: β at the IMU (rad), the network's error e (rad), the ay bias b_ay (m/s²), the
//! yaw-rate bias b_γ (rad/s), the ay gain error and the IMU's distance ahead of the CG
//! (m; the network gives β at the CG, β_cg = β_imu − x·γ/vx). The network's error is not white — it is the same for as long as
//! the car stays in the same corner of the training domain — so it is a state of its
//! own, a first-order Gauss–Markov process with time constant τ and the ensemble's
//! spread (BETA_SIGMA) as its standard deviation: the measurement is z = β + e. A white
//! measurement noise of that size, the textbook choice, would average a correlated error
//! as if it were independent and publish a σ far too small. The biases are random walks:
//! they absorb the IMU's biases, gravity through road bank and body roll, and scale
//! errors, as far as they look like slowly varying offsets.
//!
//! Loss of grip: over the last `lost_grip_window_s` the kinematics and the network must
//! tell the same change of β. In a spin the kinematics see β run away within a fraction
//! of a second while the network, outside anything it was trained on, stays near its
//! training range. When the two changes differ by more than `lost_grip_deg` (grown with
//! the noise measured: the network's jitter and the accelerometer's white noise, see
//! below) and the kinematics make at least half of the difference, the filter
//! marks the estimate (LOST_GRIP, VALID clear), restarts β on the kinematic path from the
//! window's start and follows the kinematics alone until the network agrees again, or
//! until the car runs straight (|ay| and |γ| small for `regain_s`): a car that neither
//! turns nor pushes sideways has its tyres at zero slip, so β is near zero and the
//! network, back in its domain, is the estimate again. Without that, a false alarm on a
//! long drive left the filter on the drifting kinematics for the rest of the drive.
//!
//! The kinematics-only path is bounded in time and in distance: it lasts at most
//! `max_lost_s` (a real slide is over by then: stopped, spun out or caught) and goes at
//! most `max_lost_deg` beyond max(|network|, |prior|) (in a spin β is then bounded, not
//! followed round), after which the filter restarts
//! from the network (a counted restart, [`Fusion::restarts`]); if the car still slides,
//! the loss-of-grip check finds it again within its window. LOST_GRIP stays set after
//! such a restart until the network has been trusted for `regain_s` on end: a filter
//! that had to give up on its kinematics does not vouch for β on the strength of one
//! in-domain instant of the network. Without it, a false alarm on
//! a raw, vibrating accelerometer (whose noise the bias and gain states take in) left
//! the estimate on the kinematics for the rest of the drive, hundreds of degrees off. A
//! bound on how far the fused β may leave max(|network|, |prior|) outside a loss of grip
//! was tried and left out: on a slowly building slide it threw away the kinematics'
//! evidence and published the network's β with VALID set.
//!
//! Noise measured, not assumed: the filter measures the white noise of the network's β
//! (its jitter, tick to tick, against the kinematic integral) and of the accelerometer
//! (tick to tick), each over about a second. The jitter is measurement noise, the
//! accelerometer's noise is process noise of β, and both widen the loss-of-grip
//! threshold. On clean sensors they are negligible; on a raw, vibrating accelerometer
//! they kept the bias states from taking the noise for signal and ended the false
//! alarms (a network swinging off kinematics that hold still is the network's error,
//! not a slide).

use std::collections::VecDeque;

use nalgebra::{SMatrix, SVector};

use super::noise::white_variance;
use serde::{Deserialize, Serialize};

type V = SVector<f64, 6>;
type M = SMatrix<f64, 6, 6>;

/// State indices.
const BETA: usize = 0;
const ERR: usize = 1;
const B_AY: usize = 2;
const B_GAMMA: usize = 3;
/// Gain error of the measured ay: body roll (gravity in proportion to ay) and the
/// accelerometer's scale factor.
const K_AY: usize = 4;
/// How far ahead of the CG the IMU sits, m: the kinematics there give the sideslip of
/// that point, β_imu = β + x·γ/vx, not the CG's the network is trained on.
const LEVER: usize = 5;

/// What the filter assumes (the `[fusion]` table of a car profile; every key optional).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FusionConfig {
    /// Correlation time of the network's error, s.
    pub nn_error_time_s: f64,
    /// The network error's standard deviation is BETA_SIGMA times this, but at least
    /// `nn_sigma_floor_deg`.
    pub nn_sigma_scale: f64,
    /// See `nn_sigma_scale`, deg.
    pub nn_sigma_floor_deg: f64,
    /// White noise on β̇ for what the kinematic relation leaves out (noise, latency,
    /// lever arm, roll), deg/√s.
    pub beta_walk_deg_per_sqrt_s: f64,
    /// Random walk of the ay bias (sensor drift, bank, roll), m/s²/√s.
    pub ay_bias_walk_mps2_per_sqrt_s: f64,
    /// Random walk of the yaw-rate bias, deg/s/√s.
    pub yaw_rate_bias_walk_dps_per_sqrt_s: f64,
    /// Initial standard deviation of the ay bias, m/s².
    pub ay_bias_initial_mps2: f64,
    /// Initial standard deviation of the yaw-rate bias, deg/s.
    pub yaw_rate_bias_initial_dps: f64,
    /// Initial standard deviation of the ay gain error (body roll makes a body-fixed
    /// accelerometer read g·sin(roll) more: about 7 % at 4°/g).
    pub ay_gain_initial: f64,
    /// Random walk of the ay gain error, 1/√s.
    pub ay_gain_walk_per_sqrt_s: f64,
    /// Initial standard deviation of the IMU's distance ahead of the CG, m.
    pub imu_x_initial_m: f64,
    /// Window over which the kinematic and the network's change of β are compared, s.
    pub lost_grip_window_s: f64,
    /// Difference of the two changes that means the grip is lost, deg.
    pub lost_grip_deg: f64,
    /// How long the network must agree with the kinematic β (or the car run straight)
    /// before it is trusted again, s.
    pub regain_s: f64,
    /// Running straight, after a loss of grip: |ay| below this, m/s²...
    pub straight_ay_mps2: f64,
    /// ...and |γ| below this, deg/s.
    pub straight_yaw_rate_dps: f64,
    /// Below this speed the kinematic relation (÷ vx) is not integrated: β is the
    /// network's, m/s.
    pub min_speed_mps: f64,
    /// The kinematics-only path after a loss of grip lasts at most this long, s...
    pub max_lost_s: f64,
    /// ...and goes at most this far beyond max(|network|, |prior|), deg.
    pub max_lost_deg: f64,
    /// The published σ is the filter's combined in quadrature with this, deg: the error
    /// the network and the filter share (the same training gap, the same sensors),
    /// which neither's variance sees.
    pub published_sigma_floor_deg: f64,
    /// Time constant of the IMU's low-pass (ay and γ): the ay gain error's regressor
    /// and what the "runs straight" release reads, s.
    pub imu_lowpass_s: f64,
    /// The adaptive physical model ([`super::physical`]) is a measurement too: the
    /// network's β and the model's enter as one, each weighted by its σ.
    pub physical_model: bool,
}

impl Default for FusionConfig {
    fn default() -> Self {
        FusionConfig {
            nn_error_time_s: 0.3,
            nn_sigma_scale: 1.0,
            nn_sigma_floor_deg: 0.1,
            beta_walk_deg_per_sqrt_s: 1.0,
            ay_bias_walk_mps2_per_sqrt_s: 0.1,
            yaw_rate_bias_walk_dps_per_sqrt_s: 0.01,
            ay_bias_initial_mps2: 0.2,
            yaw_rate_bias_initial_dps: 0.3,
            ay_gain_initial: 0.1,
            ay_gain_walk_per_sqrt_s: 0.001,
            imu_x_initial_m: 0.5,
            lost_grip_window_s: 0.5,
            lost_grip_deg: 4.0,
            regain_s: 0.5,
            straight_ay_mps2: 1.0,
            straight_yaw_rate_dps: 2.0,
            min_speed_mps: 3.0,
            max_lost_s: 10.0,
            max_lost_deg: 30.0,
            published_sigma_floor_deg: 0.3,
            imu_lowpass_s: 0.2,
            physical_model: true,
        }
    }
}

impl FusionConfig {
    /// Every value that cannot be used, as (key, what is expected).
    pub fn problems(&self) -> Vec<(&'static str, &'static str)> {
        let mut bad = Vec::new();
        let positive = [
            ("nn_error_time_s", self.nn_error_time_s),
            ("nn_sigma_scale", self.nn_sigma_scale),
            ("nn_sigma_floor_deg", self.nn_sigma_floor_deg),
            ("lost_grip_window_s", self.lost_grip_window_s),
            ("lost_grip_deg", self.lost_grip_deg),
            ("max_lost_s", self.max_lost_s),
            ("max_lost_deg", self.max_lost_deg),
            ("imu_lowpass_s", self.imu_lowpass_s),
        ];
        for (k, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                bad.push((k, "a finite number above 0"));
            }
        }
        let non_negative = [
            ("beta_walk_deg_per_sqrt_s", self.beta_walk_deg_per_sqrt_s),
            (
                "ay_bias_walk_mps2_per_sqrt_s",
                self.ay_bias_walk_mps2_per_sqrt_s,
            ),
            (
                "yaw_rate_bias_walk_dps_per_sqrt_s",
                self.yaw_rate_bias_walk_dps_per_sqrt_s,
            ),
            ("ay_bias_initial_mps2", self.ay_bias_initial_mps2),
            ("yaw_rate_bias_initial_dps", self.yaw_rate_bias_initial_dps),
            ("ay_gain_initial", self.ay_gain_initial),
            ("ay_gain_walk_per_sqrt_s", self.ay_gain_walk_per_sqrt_s),
            ("imu_x_initial_m", self.imu_x_initial_m),
            ("regain_s", self.regain_s),
            ("straight_ay_mps2", self.straight_ay_mps2),
            ("straight_yaw_rate_dps", self.straight_yaw_rate_dps),
            ("min_speed_mps", self.min_speed_mps),
            ("published_sigma_floor_deg", self.published_sigma_floor_deg),
        ];
        for (k, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                bad.push((k, "a finite number, 0 or more"));
            }
        }
        bad
    }
}

/// The IMU and speed at one tick, SI units.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct Kinematics {
    /// Longitudinal speed, m/s.
    pub vx: f64,
    /// Longitudinal acceleration (specific force), m/s².
    pub ax: f64,
    /// Lateral acceleration (specific force), m/s².
    pub ay: f64,
    /// Yaw rate, rad/s.
    pub yaw_rate: f64,
}

/// The network's estimate at one tick.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct NetworkBeta {
    /// β, deg.
    pub beta_deg: f64,
    /// The network's own β, deg: `beta_deg` before a novel operating point leans it on
    /// the prior. The loss-of-grip check follows this one: a correction fading out is
    /// not a change of the car's β.
    pub own_beta_deg: f64,
    /// Ensemble spread, deg.
    pub sigma_deg: f64,
    /// The physical prior the network corrects, deg (NaN: the model has none).
    pub prior_deg: f64,
    /// Usable as a measurement (no invalidating status bit): else only the loss-of-grip
    /// check reads it.
    pub trusted: bool,
    /// Where the network is not trusted: the physical model's β, the measurement then
    /// ([`Fusion::with_physical`]).
    pub physical: Option<super::physical::PhysicalBeta>,
}

/// The fused estimate at one tick.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct Fused {
    /// β, deg.
    pub beta_deg: f64,
    /// One standard deviation, deg.
    pub sigma_deg: f64,
    /// The grip is lost: β follows the kinematics alone.
    pub lost_grip: bool,
    /// This tick restarted the filter from the network: the kinematics-only path ran
    /// past one of its bounds (time, distance).
    pub restarted: bool,
}

/// One entry of the loss-of-grip window.
#[derive(Copy, Clone, Debug)]
struct Past {
    t_ns: i64,
    /// The network's β, rad.
    network: f64,
    /// The kinematic β̇ integrated since the filter started, rad.
    kinematic: f64,
    /// The state then (its biases are what the kinematics go on with after a loss of
    /// grip: the slide's first moments have already pulled the newer ones).
    x: V,
}

/// The filter.
#[derive(Clone, Debug)]
pub struct Fusion {
    cfg: FusionConfig,
    x: V,
    p: M,
    last_t_ns: Option<i64>,
    window: VecDeque<Past>,
    kinematic: f64,
    lost: bool,
    agree_since_ns: Option<i64>,
    /// Since when the car runs straight while the grip is lost.
    straight_since_ns: Option<i64>,
    /// Largest |β| the network was trained on, rad.
    beta_limit: f64,
    /// γ/vx of the last tick (β_cg = β_imu − x·γ/vx), 1/m.
    last_lever: f64,
    /// Since when the grip is lost.
    lost_since_ns: Option<i64>,
    /// Restarts by the kinematics-only path's bounds, since the filter was made.
    restarts: u64,
    /// After a time-bound restart, until the network has been trusted for `regain_s`:
    /// since when it has been trusted (None: not now), inside Some.
    settling: Option<Option<i64>>,
    /// ay (m/s², the gain error's regressor) and γ (rad/s) low-passed; None before the
    /// first tick.
    imu_smooth: Option<(f64, f64)>,
    /// The network's white jitter, variance, rad² ([`white_variance`]): measurement
    /// noise, and part of the loss-of-grip threshold.
    jitter_var: f64,
    /// The last network β less kinematic integral, rad.
    last_gap: Option<f64>,
    /// The measured ay's white noise, variance, (m/s²)²: process noise of β.
    ay_noise_var: f64,
    /// The last measured ay, m/s².
    last_ay: Option<f64>,
    /// The filter started from a trusted network β (or has had one since): else it
    /// follows the network, having nothing to integrate from.
    anchored: bool,
}

/// The loss-of-grip threshold grows to this many standard deviations of what the
/// noise measured makes of the gap without a slide.
const NOISE_SIGMAS: f64 = 4.0;

/// Correlation time of the physical model's error, s (a model that does not fit the car
/// here stays off for as long as the car stays in that corner).
const PHYSICAL_ERROR_TIME_S: f64 = 0.5;

/// A gap in the ticks longer than this restarts the filter, s.
const RESTART_GAP_S: f64 = 0.5;

impl Fusion {
    /// A filter with settings `cfg` (checked with [`FusionConfig::problems`]) for a
    /// network trained on |β| up to `beta_limit_deg`.
    pub fn new(cfg: FusionConfig, beta_limit_deg: f64) -> Fusion {
        Fusion {
            beta_limit: beta_limit_deg.to_radians(),
            last_lever: 0.0,
            cfg,
            x: V::zeros(),
            p: M::zeros(),
            last_t_ns: None,
            window: VecDeque::with_capacity(64),
            kinematic: 0.0,
            lost: false,
            agree_since_ns: None,
            straight_since_ns: None,
            lost_since_ns: None,
            restarts: 0,
            settling: None,
            imu_smooth: None,
            jitter_var: 0.0,
            last_gap: None,
            ay_noise_var: 0.0,
            last_ay: None,
            anchored: false,
        }
    }

    /// Restarts by the kinematics-only path's bounds ([`FusionConfig::max_lost_s`],
    /// [`FusionConfig::max_lost_deg`])
    /// since the filter was made.
    pub fn restarts(&self) -> u64 {
        self.restarts
    }

    /// The settings.
    pub fn config(&self) -> &FusionConfig {
        &self.cfg
    }

    /// Standard deviation of the network's error for a BETA_SIGMA of `sigma_deg`, rad.
    fn nn_sigma(&self, sigma_deg: f64) -> f64 {
        (self.cfg.nn_sigma_scale * sigma_deg)
            .max(self.cfg.nn_sigma_floor_deg)
            .to_radians()
    }

    /// The measurement of β that the network's `nn` (with its spread, as the filter
    /// takes it alone: not grown at a novel operating point, see the pipeline) and the
    /// physical model's `ph` make together:
    /// their mean weighted by the inverse variances, with the combined σ. Where the
    /// network is not trusted the physical model is the measurement alone, as white
    /// noise of its σ grown by its correlation time: through the network's error
    /// state, one untrusted tick with the model's σ near the limit (tens of degrees)
    /// blew that state's variance up for the next second (the race car with a noisy
    /// accelerometer: 0.28° → 0.88°). The loss-of-grip check keeps reading the
    /// network's own β.
    pub fn with_physical(
        &self,
        nn: &NetworkBeta,
        ph: &super::physical::PhysicalBeta,
    ) -> NetworkBeta {
        let sp = ph.sigma_deg;
        if !(ph.beta_deg.is_finite() && sp.is_finite() && sp > 0.0) {
            return *nn;
        }
        if !(nn.trusted && nn.beta_deg.is_finite()) {
            return NetworkBeta {
                physical: Some(*ph),
                ..*nn
            };
        }
        let sn = self.nn_sigma(nn.sigma_deg).to_degrees();
        let (wn, wp) = (sn.powi(-2), sp.powi(-2));
        NetworkBeta {
            beta_deg: (wn * nn.beta_deg + wp * ph.beta_deg) / (wn + wp),
            sigma_deg: (wn + wp).sqrt().recip() / self.cfg.nn_sigma_scale,
            ..*nn
        }
    }

    fn start(&mut self, t_ns: i64, nn: &NetworkBeta) {
        let s = self.nn_sigma(nn.sigma_deg);
        self.last_lever = 0.0;
        self.x = V::from_column_slice(&[nn.beta_deg.to_radians(), 0.0, 0.0, 0.0, 0.0, 0.0]);
        // β + e is what the network says: β and e start with opposite errors.
        self.p = M::from_diagonal(&V::from_column_slice(&[
            s * s,
            s * s,
            self.cfg.ay_bias_initial_mps2.powi(2),
            self.cfg.yaw_rate_bias_initial_dps.to_radians().powi(2),
            self.cfg.ay_gain_initial.powi(2),
            self.cfg.imu_x_initial_m.powi(2),
        ]));
        self.p[(BETA, ERR)] = -s * s;
        self.p[(ERR, BETA)] = -s * s;
        self.window.clear();
        self.kinematic = 0.0;
        self.lost = false;
        self.agree_since_ns = None;
        self.straight_since_ns = None;
        self.lost_since_ns = None;
        self.settling = None;
        self.imu_smooth = None;
        self.last_gap = None;
        self.last_ay = None;
        self.last_t_ns = Some(t_ns);
        self.anchored = nn.trusted;
    }

    /// After a time-bound restart: settled once the network has been trusted for
    /// `regain_s` on end.
    fn settle(&mut self, t_ns: i64, nn: &NetworkBeta) {
        let Some(since) = &mut self.settling else {
            return;
        };
        if !nn.trusted {
            *since = None;
        } else if (t_ns - *since.get_or_insert(t_ns)) as f64 * 1e-9 >= self.cfg.regain_s {
            self.settling = None;
        }
    }

    /// On the kinematics-only path for longer than its time bound.
    fn past_time_bound(&self, t_ns: i64) -> bool {
        self.lost_since_ns
            .is_some_and(|since| (t_ns - since) as f64 * 1e-9 > self.cfg.max_lost_s)
    }

    /// On the kinematics-only path further than `max_lost_deg` beyond both the network
    /// and the physical prior.
    fn past_distance_bound(&self, nn: &NetworkBeta) -> bool {
        let envelope = nn.beta_deg.abs().max(nn.prior_deg.abs());
        // A NaN prior (a model without one) leaves the network's |β|.
        let envelope = if envelope.is_nan() {
            nn.beta_deg.abs()
        } else {
            envelope
        };
        self.lost && self.x[BETA].to_degrees().abs() > envelope + self.cfg.max_lost_deg
    }

    /// One tick at `t_ns`: predict with `k` since the last tick, check the grip, then
    /// correct with the network's `nn` when it is trusted.
    pub fn update(&mut self, t_ns: i64, k: &Kinematics, nn: &NetworkBeta) -> Fused {
        let finite = k.vx.is_finite()
            && k.ax.is_finite()
            && k.ay.is_finite()
            && k.yaw_rate.is_finite()
            && nn.beta_deg.is_finite()
            && nn.own_beta_deg.is_finite()
            && nn.sigma_deg.is_finite();
        let dt = self.last_t_ns.map(|t0| (t_ns - t0) as f64 * 1e-9);
        let restart = match dt {
            None => true,
            Some(dt) => !(dt > 0.0 && dt <= RESTART_GAP_S),
        };
        if !finite {
            // Nothing to go on: hold the state, say so through σ.
            return self.output();
        }
        if restart {
            self.start(t_ns, nn);
            return self.output();
        }
        let dt = dt.unwrap_or(0.0);
        self.last_t_ns = Some(t_ns);
        if k.vx < self.cfg.min_speed_mps {
            // Too slow for β̇ = …/vx: the network's β, uncertain as the network is.
            self.start(t_ns, nn);
            return self.output();
        }
        if !self.anchored {
            // Started on a network β that was not trusted (the first frame, before a
            // signal arrived or a derivative settled, or after a gap): integrating the
            // kinematics from it carried its error for as long as the inputs took to
            // settle (the race car's test log from cold: 2.5–3.7° for 0.7 s). The
            // network's β until it is trusted, then the filter starts from that.
            self.start(t_ns, nn);
            return self.output();
        }
        let beta_dot = self.predict(dt, k, self.nn_sigma(nn.sigma_deg));
        self.check_grip(t_ns, dt, k.vx, beta_dot, nn);
        if self.lost {
            self.lost_since_ns.get_or_insert(t_ns);
        } else {
            self.lost_since_ns = None;
        }
        self.settle(t_ns, nn);
        if self.past_time_bound(t_ns) || self.past_distance_bound(nn) {
            self.restarts += 1;
            self.start(t_ns, nn);
            // From here the kinematics, as after any loss of grip, whether or not the
            // network is trusted yet.
            self.anchored = true;
            self.settling = Some(None);
            self.settle(t_ns, nn);
            return Fused {
                restarted: true,
                ..self.output()
            };
        }
        if self.lost && self.runs_straight(t_ns, k) && nn.trusted {
            // The slide is over (or never was): the network's β again, from the start.
            self.start(t_ns, nn);
            return self.output();
        }
        if !self.lost {
            match (nn.trusted, nn.physical) {
                (true, _) => self.correct(nn, k),
                (false, Some(ph)) => self.correct_physical(&ph, k, dt),
                (false, None) => {}
            }
        }
        self.last_lever = k.yaw_rate / k.vx;
        self.output()
    }

    /// Time update, the network's error tending to a standard deviation of `nn_sigma`;
    /// returns the kinematic β̇ used, rad/s.
    fn predict(&mut self, dt: f64, k: &Kinematics, nn_sigma: f64) -> f64 {
        let c = &self.cfg;
        // The gain error multiplies the true ay: its regressor is ay low-passed. With
        // the raw sample, noise in the regressor (errors in variables) ran the gain
        // error to 0.6–1.2 on a raw vibrating accelerometer (the generalization suite):
        // the kinematics lost ay and drifted with γ at degrees a second.
        let a = 1.0 - (-dt / c.imu_lowpass_s).exp();
        let (smooth, yaw_smooth) = match self.imu_smooth {
            Some((ay, yaw)) => (ay + a * (k.ay - ay), yaw + a * (k.yaw_rate - yaw)),
            None => (k.ay, k.yaw_rate),
        };
        self.imu_smooth = Some((smooth, yaw_smooth));
        white_variance(&mut self.ay_noise_var, &mut self.last_ay, dt, k.ay);
        let ay_noise_var = self.ay_noise_var;
        let x = &mut self.x;
        // β̇ = (vx·ay − vy·ax)/v² − γ with vx = v·cos β, exact at any β (a slide is
        // where the small-angle form ay/vx − γ − β·ax/vx goes wrong by degrees a second).
        let ay = k.ay - smooth * x[K_AY] - x[B_AY];
        let (sb, cb) = x[BETA].sin_cos();
        let beta_dot = cb * (ay * cb - k.ax * sb) / k.vx - (k.yaw_rate - x[B_GAMMA]);
        let phi = (-dt / c.nn_error_time_s).exp();
        x[BETA] += dt * beta_dot;
        x[ERR] *= phi;
        let (s2, c2) = (2.0 * (x[BETA] - dt * beta_dot)).sin_cos();
        // F is the identity but for β's row and e's decay: F·P·Fᵀ touches only β's and
        // e's rows and columns (O(n²) instead of two dense products).
        let mut f_beta = V::zeros();
        f_beta[BETA] = 1.0 + dt * (-ay * s2 - k.ax * c2) / k.vx;
        f_beta[B_AY] = -dt * cb * cb / k.vx;
        f_beta[B_GAMMA] = dt;
        f_beta[K_AY] = -dt * smooth * cb * cb / k.vx;
        let q = V::from_column_slice(&[
            // What the kinematic relation leaves out, and the accelerometer's white
            // noise as measured, integrated for one tick.
            c.beta_walk_deg_per_sqrt_s.to_radians().powi(2) * dt
                + ay_noise_var * (dt * cb * cb / k.vx).powi(2),
            // The Gauss–Markov process whose stationary deviation is the spread.
            nn_sigma * nn_sigma * (1.0 - phi * phi),
            c.ay_bias_walk_mps2_per_sqrt_s.powi(2) * dt,
            c.yaw_rate_bias_walk_dps_per_sqrt_s.to_radians().powi(2) * dt,
            c.ay_gain_walk_per_sqrt_s.powi(2) * dt,
            0.0,
        ]);
        let p = &mut self.p;
        // F·P: β's row is f_beta·P, e's row scales by φ.
        let row = f_beta.transpose() * *p;
        p.set_row(BETA, &row);
        p.row_mut(ERR).scale_mut(phi);
        // (F·P)·Fᵀ: the same on the columns.
        let col = *p * f_beta;
        p.set_column(BETA, &col);
        p.column_mut(ERR).scale_mut(phi);
        for i in 0..q.len() {
            p[(i, i)] += q[i];
        }
        beta_dot
    }

    /// True once the car has run straight for `regain_s` (see the module doc).
    fn runs_straight(&mut self, t_ns: i64, k: &Kinematics) -> bool {
        // On the IMU low-passed: a raw, vibrating accelerometer has no run of raw
        // samples below the threshold for `regain_s`, however straight the car.
        let (ay, yaw_rate) = self.imu_smooth.unwrap_or((k.ay, k.yaw_rate));
        let straight = ay.abs() < self.cfg.straight_ay_mps2
            && yaw_rate.abs() < self.cfg.straight_yaw_rate_dps.to_radians();
        if !straight {
            self.straight_since_ns = None;
            return false;
        }
        let since = *self.straight_since_ns.get_or_insert(t_ns);
        (t_ns - since) as f64 * 1e-9 >= self.cfg.regain_s
    }

    fn check_grip(&mut self, t_ns: i64, dt: f64, vx: f64, beta_dot: f64, nn: &NetworkBeta) {
        self.kinematic += dt * beta_dot;
        let network = nn.own_beta_deg.to_radians();
        // The network's β less the kinematic integral: the car's own change of β
        // cancels there, what is left tick to tick is the network's jitter.
        white_variance(
            &mut self.jitter_var,
            &mut self.last_gap,
            dt,
            network - self.kinematic,
        );
        self.window.push_back(Past {
            t_ns,
            network,
            kinematic: self.kinematic,
            x: self.x,
        });
        let span_ns = (self.cfg.lost_grip_window_s * 1e9) as i64;
        while self.window.front().is_some_and(|p| t_ns - p.t_ns > span_ns) {
            self.window.pop_front();
        }
        let first = *self.window.front().expect("just pushed");
        if !self.lost {
            let kinematic_change = self.kinematic - first.kinematic;
            let network_change = network - first.network;
            // Without a slide the two changes differ by the network's jitter at both
            // ends of the window and by the accelerometer's noise integrated over it.
            let noise_var = 2.0 * self.jitter_var
                + self.cfg.lost_grip_window_s * dt * self.ay_noise_var / (vx * vx);
            let threshold = self
                .cfg
                .lost_grip_deg
                .to_radians()
                .hypot(NOISE_SIGMAS * noise_var.sqrt());
            let gap = kinematic_change - network_change;
            // A slide is the kinematics running off while the network stays: they make
            // at least half the gap. A network swinging off kinematics that hold still
            // is the network's error (the filter's correction weighs it), not a slide.
            let kinematics_led = gap.signum() * kinematic_change >= 0.5 * gap.abs();
            if gap.abs() > threshold && kinematics_led {
                self.lost = true;
                self.agree_since_ns = None;
                self.straight_since_ns = None;
                // The kinematic path from before the slide takes over, with the biases
                // of then.
                self.x = first.x;
                self.x[BETA] = first.network + kinematic_change;
                self.x[ERR] = 0.0;
                let s = self.nn_sigma(nn.sigma_deg);
                self.p[(BETA, BETA)] += s * s;
            }
        } else {
            // Back on the road when the network says the β the kinematics say, or when
            // the two tell the same change again and are no further apart than a false
            // alarm's drift could take them (the network then takes over at once: β's
            // variance has grown). A car still sliding is further off than that.
            let s = self.nn_sigma(nn.sigma_deg);
            let same_beta = (self.x[BETA] - network).abs() < (3.0 * s).max(1f64.to_radians());
            let same_change = ((self.kinematic - first.kinematic) - (network - first.network))
                .abs()
                < self.cfg.lost_grip_deg.to_radians() / 3.0;
            let near = (self.x[BETA] - network).abs() < 2.0 * self.cfg.lost_grip_deg.to_radians();
            let agree = same_beta || (same_change && near && self.x[BETA].abs() < self.beta_limit);
            if !agree {
                self.agree_since_ns = None;
            } else {
                let since = *self.agree_since_ns.get_or_insert(t_ns);
                if (t_ns - since) as f64 * 1e-9 >= self.cfg.regain_s {
                    self.lost = false;
                    self.agree_since_ns = None;
                }
            }
        }
    }

    /// Measurement update with z = β_imu − x·γ/vx + e.
    fn correct(&mut self, nn: &NetworkBeta, k: &Kinematics) {
        let lever = k.yaw_rate / k.vx;
        let h = V::from_column_slice(&[1.0, 1.0, 0.0, 0.0, 0.0, -lever]);
        let ph = self.p * h;
        // White noise on top: the quantisation of the network's inputs, and the jitter
        // measured (large where a raw accelerometer's noise reaches the network's
        // inputs: taken as signal, it pulled the bias states off).
        let r_white = (0.02f64).to_radians().powi(2) + self.jitter_var;
        let innovation_var = h.dot(&ph) + r_white;
        let gain = ph / innovation_var;
        let predicted = self.x[BETA] + self.x[ERR] - lever * self.x[LEVER];
        let innovation = nn.beta_deg.to_radians() - predicted;
        self.x += gain * innovation;
        self.p -= gain * ph.transpose();
        self.p = (self.p + self.p.transpose()) * 0.5;
    }

    /// Measurement update with the physical model's β alone, z = β_imu − x·γ/vx + w:
    /// its error is correlated over [`PHYSICAL_ERROR_TIME_S`], so each tick's white
    /// noise is its variance times 2τ/dt (the information one tick of such an error
    /// carries).
    fn correct_physical(&mut self, ph: &super::physical::PhysicalBeta, k: &Kinematics, dt: f64) {
        let lever = k.yaw_rate / k.vx;
        let h = V::from_column_slice(&[1.0, 0.0, 0.0, 0.0, 0.0, -lever]);
        let ph_vec = self.p * h;
        let r = ph.sigma_deg.to_radians().powi(2) * 2.0 * PHYSICAL_ERROR_TIME_S / dt.max(1e-3);
        let innovation_var = h.dot(&ph_vec) + r;
        let gain = ph_vec / innovation_var;
        let predicted = self.x[BETA] - lever * self.x[LEVER];
        self.x += gain * (ph.beta_deg.to_radians() - predicted);
        self.p -= gain * ph_vec.transpose();
        self.p = (self.p + self.p.transpose()) * 0.5;
    }

    fn output(&self) -> Fused {
        // β at the CG: β_imu − x·γ/vx, and its variance.
        let l = self.last_lever;
        let beta = self.x[BETA] - l * self.x[LEVER];
        let var =
            self.p[(BETA, BETA)] - 2.0 * l * self.p[(BETA, LEVER)] + l * l * self.p[(LEVER, LEVER)];
        Fused {
            beta_deg: beta.to_degrees(),
            sigma_deg: var.max(0.0).sqrt().to_degrees(),
            lost_grip: self.lost || self.settling.is_some(),
            restarted: false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn nn(beta_deg: f64) -> NetworkBeta {
        NetworkBeta {
            beta_deg,
            own_beta_deg: beta_deg,
            sigma_deg: 0.2,
            prior_deg: f64::NAN,
            trusted: true,
            physical: None,
        }
    }

    /// Constant β, constant biases: the filter settles on the network's β and learns
    /// the bias combination the kinematics need.
    #[test]
    fn steady_turn_with_biased_imu_settles_on_the_truth() {
        let mut f = Fusion::new(FusionConfig::default(), 8.0);
        let (vx, r) = (20.0, 0.2);
        let beta: f64 = -0.02;
        // ay = vx·γ in a steady turn; the IMU reads it 0.15 m/s² high.
        let k = Kinematics {
            vx,
            ax: 0.0,
            ay: vx * r + 0.15,
            yaw_rate: r,
        };
        let mut out = f.update(0, &k, &nn(beta.to_degrees()));
        for i in 1..=3000 {
            out = f.update(i * 10_000_000, &k, &nn(beta.to_degrees()));
        }
        assert!((out.beta_deg - beta.to_degrees()).abs() < 0.02, "{out:?}");
        assert!(!out.lost_grip);
        // The ay bias and gain, and vx times the yaw-rate bias, carry the 0.15 m/s².
        let seen = f.x[B_AY] + f.x[K_AY] * k.ay - vx * f.x[B_GAMMA];
        assert!((seen - 0.15).abs() < 0.01, "{seen}");
    }

    /// A cold start in a turn whose first network β is wrong and untrusted (its inputs
    /// not settled): the filter follows the network until it is trusted, instead of
    /// integrating the kinematics from that first value; then it starts from the
    /// trusted β.
    #[test]
    fn a_cold_start_on_an_untrusted_network_waits_for_a_trusted_one() {
        let mut f = Fusion::new(FusionConfig::default(), 8.0);
        let (vx, r) = (25.0, 0.1);
        // The car's β grows at 1°/s: ay = vx·(β̇ + γ).
        let rate = 1f64.to_radians();
        let k = Kinematics {
            vx,
            ax: 0.0,
            ay: vx * (rate + r),
            yaw_rate: r,
        };
        let truth = |i: i64| (i as f64 * 0.01 * rate).to_degrees();
        let untrusted = |b: f64| NetworkBeta {
            trusted: false,
            ..nn(b)
        };
        // Tick 0: the network on an unsettled input, 2.5° off.
        f.update(0, &k, &untrusted(2.5));
        for i in 1..70 {
            let out = f.update(i * 10_000_000, &k, &untrusted(truth(i)));
            assert!((out.beta_deg - truth(i)).abs() < 1e-9, "tick {i}: {out:?}");
        }
        let out = f.update(700_000_000, &k, &nn(truth(70)));
        assert!((out.beta_deg - truth(70)).abs() < 1e-9, "{out:?}");
        // From the trusted start on, the kinematics carry β between measurements.
        let out = f.update(710_000_000, &k, &untrusted(-5.0));
        assert!((out.beta_deg - truth(71)).abs() < 0.01, "{out:?}");
        assert!(!out.lost_grip);
    }

    /// The kinematics run away while the network stays put: flagged within the window,
    /// and β follows the kinematics.
    #[test]
    fn a_spin_is_flagged_and_followed() {
        let mut f = Fusion::new(FusionConfig::default(), 8.0);
        let vx = 14.0;
        let steady = Kinematics {
            vx,
            ax: 0.0,
            ay: vx * 0.3,
            yaw_rate: 0.3,
        };
        for i in 0..300 {
            let o = f.update(i * 10_000_000, &steady, &nn(-3.0));
            assert!(!o.lost_grip);
        }
        // Spin: the rear lets go, γ jumps while ay falls: β̇ = ay/vx − γ ≈ −40 °/s.
        let spin = Kinematics {
            vx,
            ax: 0.0,
            ay: 3.0,
            yaw_rate: 3.0 / vx + 40f64.to_radians(),
        };
        let mut first_lost = None;
        let (mut deepest, mut restarted_at) = (0f64, None);
        for i in 300..400 {
            let o = f.update(i * 10_000_000, &spin, &nn(-4.0));
            if o.lost_grip && first_lost.is_none() {
                first_lost = Some(i);
            }
            if o.restarted {
                restarted_at = Some(i);
                // Back on the network's β, still flagged.
                assert!(o.lost_grip && (o.beta_deg + 4.0).abs() < 1e-9, "{o:?}");
                break;
            }
            deepest = deepest.min(o.beta_deg);
        }
        let first = first_lost.expect("the spin is flagged");
        // 4° (lost_grip_deg) at about 40 °/s: within 0.13 s.
        assert!(first - 300 <= 13, "flagged after {} ticks", first - 300);
        // Followed at about −40 °/s until 30° (max_lost_deg) beyond the network's −4°,
        // then back to the network: a counted restart.
        let bound = -4.0 - FusionConfig::default().max_lost_deg;
        assert!(deepest < bound + 0.5 && deepest >= bound - 0.5, "{deepest}");
        assert!(restarted_at.is_some() && f.restarts() == 1);
    }

    /// A filter settled over 3 s of a steady turn at `vx` (γ 0.2 rad/s, the network at
    /// −1°), never flagged; with the turn's kinematics.
    fn settled_in_a_turn(cfg: &FusionConfig, vx: f64) -> (Fusion, Kinematics) {
        let mut f = Fusion::new(cfg.clone(), 8.0);
        let turn = Kinematics {
            vx,
            ax: 0.0,
            ay: vx * 0.2,
            yaw_rate: 0.2,
        };
        for i in 0..300 {
            assert!(!f.update(i * 10_000_000, &turn, &nn(-1.0)).lost_grip);
        }
        (f, turn)
    }

    /// A filter settled in a turn at `vx`, then the accelerometer glitching 10 m/s² high
    /// (a knock on its mount): the kinematics run off while the network stays, a false
    /// alarm; with the tick it was raised at.
    fn knocked_in_a_turn(cfg: &FusionConfig, vx: f64) -> (Fusion, i64) {
        let (mut f, turn) = settled_in_a_turn(cfg, vx);
        let knock = Kinematics {
            ay: turn.ay + 10.0,
            ..turn
        };
        let mut i = 300;
        while !f.update(i * 10_000_000, &knock, &nn(-1.0)).lost_grip {
            i += 1;
            assert!(i < 400, "never flagged");
        }
        (f, i)
    }

    /// A false alarm, then the kinematics drift with an ay bias the filter has not
    /// learnt: back on the network once the car has run straight for `regain_s`, not
    /// before.
    #[test]
    fn a_false_alarm_ends_when_the_car_runs_straight() {
        let cfg = FusionConfig::default();
        let vx = 25.0;
        let (mut f, i) = knocked_in_a_turn(&cfg, vx);
        // Straight on, with the IMU reading −0.5 m/s² (bias, bank): the kinematics drift
        // away from the network's 0 at about 1.1 °/s, so they never agree again.
        let straight = Kinematics {
            vx,
            ax: 0.0,
            ay: -0.5,
            yaw_rate: 0.0,
        };
        let start = i + 1;
        let mut regained = None;
        for j in start..start + 300 {
            let o = f.update(j * 10_000_000, &straight, &nn(0.0));
            if !o.lost_grip {
                regained = Some((j - start, o));
                break;
            }
        }
        let (ticks, o) = regained.expect("the straight run ends the loss of grip");
        // regain_s after the low-passed yaw rate falls below straight_yaw_rate_dps
        // (from the turn's 0.2 rad/s; ay, from 5 m/s² to −0.5, is below 1 m/s² sooner).
        let settle = cfg.imu_lowpass_s * (0.2 / cfg.straight_yaw_rate_dps.to_radians()).ln();
        let want = ((cfg.regain_s + settle) * 100.0).ceil() as i64;
        assert!(
            (want..=want + 6).contains(&ticks),
            "after {ticks} ticks, want {want}"
        );
        assert!(o.beta_deg.abs() < 0.5, "{o:?}");
        // A slide with ay at the friction limit does not end this way.
        let (mut f, _) = settled_in_a_turn(&cfg, vx);
        let slide = Kinematics {
            vx,
            ax: 0.0,
            ay: 3.0,
            yaw_rate: 3.0 / vx + 30f64.to_radians(),
        };
        for i in 300..600 {
            let o = f.update(i * 10_000_000, &slide, &nn(-2.0));
            if i > 350 {
                assert!(o.lost_grip, "tick {i}");
            }
        }
    }

    /// The network swings by 6° within the window while the kinematics hold still: the
    /// network's error, no slide. The filter weighs it (β moves less than the swing)
    /// and raises no LOST_GRIP.
    #[test]
    fn a_network_swinging_off_still_kinematics_is_no_loss_of_grip() {
        let cfg = FusionConfig::default();
        let (mut f, turn) = settled_in_a_turn(&cfg, 25.0);
        for i in 300..400 {
            let o = f.update(i * 10_000_000, &turn, &nn(5.0));
            assert!(!o.lost_grip, "tick {i}: {o:?}");
        }
    }

    /// Standard normal draws (Box–Muller on a 64-bit LCG): test noise, reproducible.
    fn normals(seed: u64) -> impl FnMut() -> f64 {
        let mut state = seed;
        let mut uniform = move || {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            ((state >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        move || (-2.0 * uniform().ln()).sqrt() * (std::f64::consts::TAU * uniform()).cos()
    }

    /// A raw, vibrating accelerometer (2 m/s² RMS white noise on ay, no bias, no gain
    /// error) in a slalom, and a network whose inputs carry that noise (1.5° white
    /// jitter on the true β): no false alarm over a minute, the gain error stays near
    /// its true 0, and the fused β is far closer to the truth than the network (the
    /// jitter measured is measurement noise; taken as signal, it was passed on).
    #[test]
    fn a_raw_accelerometer_neither_trips_the_grip_check_nor_pulls_the_gain() {
        let mut f = Fusion::new(FusionConfig::default(), 8.0);
        let mut noise = normals(7);
        let vx = 20.0;
        let (mut sq_fused, mut sq_network) = (0.0, 0.0);
        for i in 0..6000 {
            let t = i as f64 * 0.01;
            // β = 2°·sin(ωt) with γ = 0.2·sin(ωt): ay = vx·(γ + β̇).
            let w = 2.0 * std::f64::consts::PI / 4.0;
            let beta = 2f64.to_radians() * (w * t).sin();
            let beta_dot = 2f64.to_radians() * w * (w * t).cos();
            let yaw_rate = 0.2 * (w * t).sin();
            let k = Kinematics {
                vx,
                ax: 0.0,
                ay: vx * (yaw_rate + beta_dot) + 2.0 * noise(),
                yaw_rate,
            };
            let network = beta.to_degrees() + 1.5 * noise();
            let o = f.update(i * 10_000_000, &k, &nn(network));
            assert!(!o.lost_grip, "t = {t:.2} s: {o:?}");
            if t > 10.0 {
                sq_fused += (o.beta_deg - beta.to_degrees()).powi(2);
                sq_network += (network - beta.to_degrees()).powi(2);
            }
        }
        assert!(f.x[K_AY].abs() < 0.05, "gain error {}", f.x[K_AY]);
        assert!(
            sq_fused < 0.25 * sq_network,
            "{sq_fused} against {sq_network}"
        );
    }

    /// A false alarm on a raw, vibrating accelerometer (2 m/s² RMS): running straight
    /// ends it although no raw sample of ay stays below `straight_ay_mps2` for
    /// `regain_s` (the release reads the IMU low-passed).
    #[test]
    fn the_straight_run_release_reads_a_noisy_accelerometer_low_passed() {
        let cfg = FusionConfig::default();
        let vx = 8.0;
        let (mut f, i) = knocked_in_a_turn(&cfg, vx);
        // Straight on, the IMU reading 0.6 m/s² (the kinematics drift at 4 °/s, too
        // fast to agree with the network's steady 0) plus its vibration.
        let mut noise = normals(11);
        let start = i + 1;
        let released = (start..start + 300).find(|&j| {
            let straight = Kinematics {
                vx,
                ax: 0.0,
                ay: 0.6 + 2.0 * noise(),
                yaw_rate: 0.0,
            };
            !f.update(j * 10_000_000, &straight, &nn(0.0)).lost_grip
        });
        let j = released.expect("the straight run ends the false alarm");
        assert!(j - start < 200, "after {} ticks", j - start);
    }

    /// After a loss of grip the kinematics-only path ends at `max_lost_s`, however far
    /// it has gone: back on the network, a counted restart.
    #[test]
    fn the_kinematics_only_path_is_bounded_in_time() {
        // The distance bound out of the way (a_spin_is_flagged_and_followed holds it).
        let cfg = FusionConfig {
            max_lost_deg: 1e3,
            ..FusionConfig::default()
        };
        let vx = 20.0;
        let (mut f, turn) = settled_in_a_turn(&cfg, vx);
        // A slide that never ends: ay at the limit, the yaw rate far past ay/vx.
        let slide = Kinematics {
            ay: 3.0,
            yaw_rate: 3.0 / vx + 30f64.to_radians(),
            ..turn
        };
        let (mut lost_at, mut restarted_at) = (None, None);
        for i in 300..2000 {
            let o = f.update(i * 10_000_000, &slide, &nn(-2.0));
            if o.lost_grip && lost_at.is_none() {
                lost_at = Some(i);
            }
            if o.restarted {
                restarted_at = Some(i);
                // On the network's β, still flagged: it has not yet been trusted for
                // regain_s since.
                assert!(o.lost_grip && (o.beta_deg + 2.0).abs() < 1e-9, "{o:?}");
                break;
            }
        }
        let (lost, restarted) = (lost_at.unwrap(), restarted_at.expect("restarted"));
        let lasted = (restarted - lost) as f64 * 0.01;
        assert!((lasted - cfg.max_lost_s).abs() <= 0.011, "{lasted} s");
        assert_eq!(f.restarts(), 1);
        // Straight on with a network it cannot trust: flagged throughout; then trusted,
        // and the flag clears after regain_s.
        let straight = Kinematics {
            ay: 0.0,
            yaw_rate: 0.0,
            ..turn
        };
        let untrusted = NetworkBeta {
            trusted: false,
            ..nn(0.0)
        };
        let t0 = restarted + 1;
        for i in t0..t0 + 200 {
            assert!(
                f.update(i * 10_000_000, &straight, &untrusted).lost_grip,
                "tick {i}"
            );
        }
        let t1 = t0 + 200;
        let cleared = (t1..t1 + 200)
            .find(|&i| !f.update(i * 10_000_000, &straight, &nn(0.0)).lost_grip)
            .expect("settled");
        let want = (cfg.regain_s * 100.0) as i64;
        assert!(
            (want..=want + 1).contains(&(cleared - t1)),
            "{} ticks",
            cleared - t1
        );
    }

    #[test]
    fn bad_settings_are_named() {
        let c = FusionConfig {
            nn_error_time_s: 0.0,
            regain_s: -1.0,
            ..FusionConfig::default()
        };
        let keys: Vec<&str> = c.problems().iter().map(|p| p.0).collect();
        assert_eq!(keys, ["nn_error_time_s", "regain_s"]);
        assert!(FusionConfig::default().problems().is_empty());
    }
}
