//! Network inputs: the measured channels (vx, ax, ay, γ, δ, T3, T4) and time derivatives
//! of some of them, computed from the assembler's latest values; and μ̂, the friction
//! estimator's, which the pipeline sets at each tick ([`FeatureBuilder::set_mu_hat`]).
//!
//! A derivative is updated when its channel's own frame arrives, at that frame's
//! timestamp (the true sample instant), not at the reference frame: differentiating a
//! held value at another ECU's instants would add a staircase of zero and spiky slopes.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use super::assembler::{Accepted, Assembler};
use super::differentiator::{Differentiator, DifferentiatorSpec};
use crate::signals::map::{QUANTITIES, Quantity, SignalMap};

/// A measured channel, SI units.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash)]
pub enum Channel {
    /// Longitudinal speed: the vx signal or the mean of the vx wheels, m/s.
    Vx,
    /// Longitudinal acceleration, m/s².
    Ax,
    /// Lateral acceleration, m/s².
    Ay,
    /// Yaw rate, rad/s.
    YawRate,
    /// Road-wheel steering angle (steering-wheel angle / ratio), rad.
    Delta,
    /// Rear-left motor torque (T3), N·m.
    TorqueRl,
    /// Rear-right motor torque (T4), N·m.
    TorqueRr,
    /// The kinematic increment: ∫(ay/vx − γ) dt over the last
    /// [`INCREMENT_WINDOW_S`], rad — the change of β the IMU alone sees, as history
    /// for the static network (biases enter as bias × window only).
    KinematicIncrement,
    /// The road's friction as the pipeline's own friction estimator has it (μ̂, the
    /// posterior mean; [`super::grip`]): not a bus signal, set by the pipeline at each
    /// tick before the network runs, and never differentiated.
    MuHat,
}

/// Window of the kinematic increment, s.
pub const INCREMENT_WINDOW_S: f64 = 1.0;

/// Every channel.
pub const CHANNELS: [Channel; 9] = [
    Channel::Vx,
    Channel::Ax,
    Channel::Ay,
    Channel::YawRate,
    Channel::Delta,
    Channel::TorqueRl,
    Channel::TorqueRr,
    Channel::KinematicIncrement,
    Channel::MuHat,
];

impl Channel {
    /// Name in input lists and CSV headers.
    pub fn name(self) -> &'static str {
        match self {
            Channel::Vx => "vx",
            Channel::Ax => "ax",
            Channel::Ay => "ay",
            Channel::YawRate => "yaw_rate",
            Channel::Delta => "delta",
            Channel::TorqueRl => "torque_rl",
            Channel::TorqueRr => "torque_rr",
            Channel::KinematicIncrement => "kin_increment",
            Channel::MuHat => "mu_hat",
        }
    }

    /// SI unit.
    pub fn unit(self) -> &'static str {
        match self {
            Channel::Vx => "m/s",
            Channel::Ax | Channel::Ay => "m/s^2",
            Channel::YawRate => "rad/s",
            Channel::Delta | Channel::KinematicIncrement => "rad",
            Channel::TorqueRl | Channel::TorqueRr => "N m",
            Channel::MuHat => "1",
        }
    }
}

/// One network input: a channel, or its time derivative (`d_` prefix).
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct InputName {
    /// The channel.
    pub channel: Channel,
    /// Its time derivative instead of its value.
    pub derivative: bool,
}

impl InputName {
    /// The channel's value.
    pub const fn value(channel: Channel) -> InputName {
        InputName {
            channel,
            derivative: false,
        }
    }

    /// The channel's time derivative.
    pub const fn rate(channel: Channel) -> InputName {
        InputName {
            channel,
            derivative: true,
        }
    }

    /// Unit of the input.
    pub fn unit(self) -> String {
        if self.derivative {
            format!("{}/s", self.channel.unit())
        } else {
            self.channel.unit().to_owned()
        }
    }
}

impl fmt::Display for InputName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.derivative {
            write!(f, "d_{}", self.channel.name())
        } else {
            f.write_str(self.channel.name())
        }
    }
}

impl FromStr for InputName {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let (derivative, base) = match s.strip_prefix("d_") {
            Some(b) => (true, b),
            None => (false, s),
        };
        CHANNELS
            .iter()
            .find(|c| c.name() == base)
            .map(|&channel| InputName {
                channel,
                derivative,
            })
            .ok_or_else(|| {
                let names: Vec<&str> = CHANNELS.iter().map(|c| c.name()).collect();
                format!(
                    "unknown input {s:?}: expected one of {} or d_ followed by one of them",
                    names.join(", ")
                )
            })
    }
}

impl TryFrom<String> for InputName {
    type Error = String;
    fn try_from(s: String) -> Result<Self, Self::Error> {
        s.parse()
    }
}

impl From<InputName> for String {
    fn from(n: InputName) -> String {
        n.to_string()
    }
}

/// The paper's seven measured inputs, in its order.
pub const MEASURED: [InputName; 7] = [
    InputName::value(Channel::Vx),
    InputName::value(Channel::Ax),
    InputName::value(Channel::Ay),
    InputName::value(Channel::YawRate),
    InputName::value(Channel::Delta),
    InputName::value(Channel::TorqueRl),
    InputName::value(Channel::TorqueRr),
];

/// An input and, for a derivative, how it is differentiated.
#[derive(Copy, Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InputSpec {
    /// Which input.
    pub name: InputName,
    /// The differentiator (derivatives only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub differentiator: Option<DifferentiatorSpec>,
}

/// Computes the feature vector.
#[derive(Clone, Debug)]
pub struct FeatureBuilder {
    inputs: Vec<(InputName, Option<Differentiator>)>,
    /// The quantities vx is the mean of: the vx signal, or the vx wheels.
    vx_wheels: Vec<Quantity>,
    steering_ratio: f64,
    /// First timestamp seen: differentiator time is relative to it (f64 seconds since
    /// 1970 would keep only ~0.2 µs of resolution).
    epoch_ns: Option<i64>,
    /// The kinematic increment, when an input needs it.
    increment: Option<Increment>,
    /// The quantities any input depends on (bit mask), fixed at construction.
    needed: u16,
    /// μ̂ as the pipeline last set it (NaN until then).
    mu_hat: f64,
    /// An input is μ̂ (fixed at construction: asked at every tick).
    reads_mu_hat: bool,
}

/// ∫(ay/vx − γ) dt over a sliding window, updated at the IMU's frames.
#[derive(Clone, Debug, Default)]
struct Increment {
    /// (t ns, this step's part), oldest first.
    steps: std::collections::VecDeque<(i64, f64)>,
    sum: f64,
    last_ns: Option<i64>,
}

impl Increment {
    /// Below this speed the increment is not integrated (÷ vx), m/s.
    const MIN_SPEED_MPS: f64 = 3.0;

    fn update(&mut self, t_ns: i64, vx: f64, ay: f64, yaw_rate: f64) {
        let window_ns = (INCREMENT_WINDOW_S * 1e9) as i64;
        let dt = self.last_ns.map(|t0| (t_ns - t0) as f64 * 1e-9);
        self.last_ns = Some(t_ns);
        match dt {
            // A gap: start again.
            Some(dt) if dt > 0.0 && dt <= 0.5 => {
                let part = if vx > Self::MIN_SPEED_MPS && ay.is_finite() && yaw_rate.is_finite() {
                    (ay / vx - yaw_rate) * dt
                } else {
                    0.0
                };
                self.steps.push_back((t_ns, part));
                self.sum += part;
            }
            Some(dt) if dt <= 0.0 => {}
            _ => {
                self.steps.clear();
                self.sum = 0.0;
            }
        }
        while self
            .steps
            .front()
            .is_some_and(|(t, _)| t_ns - t >= window_ns)
        {
            let (_, part) = self.steps.pop_front().expect("checked");
            self.sum -= part;
        }
    }
}

impl FeatureBuilder {
    /// A builder for `specs` with the channel definitions of `map`. A derivative without
    /// a differentiator, or a value with one, is an error naming the input.
    pub fn new(specs: &[InputSpec], map: &SignalMap) -> Result<FeatureBuilder, String> {
        let inputs = specs
            .iter()
            .map(|s| match (s.name.derivative, s.differentiator) {
                (true, _) if s.name.channel == Channel::MuHat => Err(format!(
                    "input {}: mu_hat is the friction estimate, not a signal: it has no derivative input",
                    s.name
                )),
                (true, Some(d)) => Ok((s.name, Some(Differentiator::new(d)))),
                (false, None) => Ok((s.name, None)),
                (true, None) => Err(format!("input {} needs a differentiator", s.name)),
                (false, Some(_)) => Err(format!(
                    "input {} is not a derivative but has a differentiator",
                    s.name
                )),
            })
            .collect::<Result<_, _>>()?;
        let mut b = FeatureBuilder {
            inputs,
            vx_wheels: map.vx_sources(),
            steering_ratio: map.steering_ratio,
            epoch_ns: None,
            increment: None,
            needed: 0,
            mu_hat: f64::NAN,
            reads_mu_hat: specs.iter().any(|s| s.name.channel == Channel::MuHat),
        };
        if b.inputs
            .iter()
            .any(|(n, _)| n.channel == Channel::KinematicIncrement)
        {
            b.increment = Some(Increment::default());
        }
        b.needed = b
            .inputs
            .iter()
            .fold(0, |m, (n, _)| m | b.sources(n.channel));
        // A derivative re-seeds after a gap longer than its signal's timeout: once the
        // signal was stale, the slope across the gap is not its derivative, and VALID
        // must wait until the differentiator has settled again.
        for k in 0..b.inputs.len() {
            let sources = b.sources(b.inputs[k].0.channel);
            let name = b.inputs[k].0;
            if name.channel == Channel::MuHat {
                continue;
            }
            let unmapped: Vec<&str> = QUANTITIES
                .iter()
                .filter(|q| sources & q.bit() != 0 && map.source(**q).is_none())
                .map(|q| q.key())
                .collect();
            if sources == 0 || !unmapped.is_empty() {
                return Err(match name.channel {
                    Channel::Vx if sources == 0 => format!(
                        "input {name} needs signals.vx or signals.vx_wheels in the signal map"
                    ),
                    _ => format!(
                        "input {name} needs signals.{} in the signal map",
                        unmapped.join(", signals.")
                    ),
                });
            }
            let gap_s = QUANTITIES
                .iter()
                .filter(|q| sources & q.bit() != 0)
                .filter_map(|q| map.source(*q))
                .map(|s| s.timeout_ms * 1e-3)
                .fold(0.0, f64::max);
            if let Some(d) = b.inputs[k].1.take() {
                b.inputs[k].1 = Some(d.with_max_gap(gap_s));
            }
        }
        Ok(b)
    }

    /// Number of inputs.
    pub fn len(&self) -> usize {
        self.inputs.len()
    }

    /// True without inputs.
    pub fn is_empty(&self) -> bool {
        self.inputs.is_empty()
    }

    /// The quantities `channel` is computed from, as a bit mask.
    pub fn sources(&self, channel: Channel) -> u16 {
        let bit = |q: Quantity| 1u16 << q.index();
        match channel {
            Channel::Vx => self.vx_wheels.iter().fold(0, |m, q| m | bit(*q)),
            Channel::Ax => bit(Quantity::Ax),
            Channel::Ay => bit(Quantity::Ay),
            Channel::YawRate => bit(Quantity::YawRate),
            Channel::Delta => bit(Quantity::SteeringWheel),
            Channel::TorqueRl => bit(Quantity::TorqueRl),
            Channel::TorqueRr => bit(Quantity::TorqueRr),
            Channel::KinematicIncrement => {
                self.sources(Channel::Vx) | bit(Quantity::Ay) | bit(Quantity::YawRate)
            }
            Channel::MuHat => 0,
        }
    }

    /// The quantities any input depends on.
    pub fn all_sources(&self) -> u16 {
        self.needed
    }

    /// The current value of `channel`.
    pub fn channel(&self, channel: Channel, a: &Assembler) -> f64 {
        match channel {
            // A map with no speed at all (no model input needs it) reads 0.
            Channel::Vx if self.vx_wheels.is_empty() => 0.0,
            Channel::Vx => {
                self.vx_wheels.iter().map(|q| a.value(*q)).sum::<f64>()
                    / self.vx_wheels.len() as f64
            }
            Channel::Ax => a.value(Quantity::Ax),
            Channel::Ay => a.value(Quantity::Ay),
            Channel::YawRate => a.value(Quantity::YawRate),
            Channel::Delta => a.value(Quantity::SteeringWheel) / self.steering_ratio,
            Channel::TorqueRl => a.value(Quantity::TorqueRl),
            Channel::TorqueRr => a.value(Quantity::TorqueRr),
            Channel::KinematicIncrement => self.increment.as_ref().map_or(0.0, |i| i.sum),
            Channel::MuHat => self.mu_hat,
        }
    }

    /// True when an input is μ̂.
    pub fn reads_mu_hat(&self) -> bool {
        self.reads_mu_hat
    }

    /// Sets μ̂, and in `out` (the features) the inputs that are it.
    pub fn set_mu_hat(&mut self, mu: f64, out: &mut [f64]) {
        self.mu_hat = mu;
        for (o, (name, _)) in out.iter_mut().zip(&self.inputs) {
            if name.channel == Channel::MuHat {
                *o = mu;
            }
        }
    }

    /// True when the map gives a longitudinal speed.
    pub fn has_vx(&self) -> bool {
        !self.vx_wheels.is_empty()
    }

    /// Feeds the differentiators whose channel the frame at `t_ns` updated.
    pub fn on_frame(&mut self, t_ns: i64, accepted: &Accepted, a: &Assembler) {
        // Only frames an input depends on start the time base: a frame of another
        // message (a reference sensor's) must not change the features' rounding.
        if accepted.updated & self.needed == 0 {
            return;
        }
        let epoch = *self.epoch_ns.get_or_insert(t_ns);
        let t = (t_ns - epoch) as f64 * 1e-9;
        if accepted.updated & (1 << Quantity::YawRate.index()) != 0 && self.increment.is_some() {
            let vx = self.channel(Channel::Vx, a);
            let (ay, yaw_rate) = (a.value(Quantity::Ay), a.value(Quantity::YawRate));
            if let Some(i) = self.increment.as_mut() {
                i.update(t_ns, vx, ay, yaw_rate);
            }
        }
        for k in 0..self.inputs.len() {
            let channel = self.inputs[k].0.channel;
            if self.inputs[k].1.is_some() && self.sources(channel) & accepted.updated != 0 {
                let x = self.channel(channel, a);
                if let Some(d) = self.inputs[k].1.as_mut() {
                    d.update(t, x);
                }
            }
        }
    }

    /// True while some derivative has not converged since its last (re-)seed (the start,
    /// or a gap in its signal): its value is not yet to be trusted.
    pub fn settling(&self) -> bool {
        self.inputs
            .iter()
            .any(|(_, d)| d.as_ref().is_some_and(|d| !d.settled()))
    }

    /// Writes the raw (un-normalised) features into `out`.
    pub fn features(&self, a: &Assembler, out: &mut [f64]) {
        for (o, (name, d)) in out.iter_mut().zip(&self.inputs) {
            *o = match d {
                Some(d) => d.value(),
                None => self.channel(name.channel, a),
            };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn input_names_round_trip_and_reject_unknowns() {
        for c in CHANNELS {
            for n in [InputName::value(c), InputName::rate(c)] {
                assert_eq!(n.to_string().parse::<InputName>(), Ok(n));
            }
        }
        let e = "d_beta".parse::<InputName>().unwrap_err();
        assert!(e.contains("unknown input \"d_beta\""), "{e}");
    }

    #[test]
    fn mu_hat_is_set_by_the_pipeline_and_never_differentiated() {
        let map = SignalMap::sideslip_dbc(16.0);
        let spec = |name: &str, d| InputSpec {
            name: name.parse().unwrap(),
            differentiator: d,
        };
        let fd = Some(DifferentiatorSpec::FilteredDifference { tau_s: 0.1 });
        let e = FeatureBuilder::new(&[spec("d_mu_hat", fd)], &map).unwrap_err();
        assert!(e.contains("has no derivative input"), "{e}");
        let mut b = FeatureBuilder::new(&[spec("vx", None), spec("mu_hat", None)], &map).unwrap();
        assert!(b.reads_mu_hat());
        let mut out = [1.0, f64::NAN];
        b.set_mu_hat(0.7, &mut out);
        assert_eq!(out, [1.0, 0.7]);
    }

    /// A steady ay/vx − γ of 0.01 rad/s sums to 0.01 rad over the 1 s window, and a gap
    /// starts the sum again.
    #[test]
    fn kinematic_increment_sums_over_its_window_and_restarts_after_a_gap() {
        let mut i = Increment::default();
        let (vx, yaw_rate) = (20.0, 0.1);
        let ay = vx * (yaw_rate + 0.01);
        for k in 0..300 {
            i.update(k * 10_000_000, vx, ay, yaw_rate);
        }
        assert!((i.sum - 0.01).abs() < 1e-9, "{}", i.sum);
        i.update(300 * 10_000_000 + 2_000_000_000, vx, ay, yaw_rate);
        assert_eq!(i.sum, 0.0);
    }
}
