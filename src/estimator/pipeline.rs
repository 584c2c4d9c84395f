//! The one feature pipeline: frames → sample assembler → differentiators → features →
//! normalisation → ensemble → β, σ, status → the fused estimate. Dataset generation, `sideslip replay`,
//! `sideslip eval` and the daemon all run this code; time comes only from the frames'
//! timestamps, so a replay is bit-for-bit reproducible.

use crate::can::{Database, Frame, Timestamp};

use super::assembler::{Accepted, Assembler, InputFlags};
use super::baselines::Measurements;
use super::features::{Channel, FeatureBuilder, InputSpec};
use super::fusion::{Fusion, FusionConfig, Kinematics, NetworkBeta};
use super::grip::{GripEstimate, GripEstimator, GripInputs};
use super::mlp::{MinMax, Mlp};
use super::model_file::Model;
use super::novelty;
use super::physical::{Friction, PhysicalBeta, PhysicalModel};
use super::prior::Prior;
use super::published_sigma::Situation;
use crate::signals::map::{MapError, QUANTITIES, SignalMap};

/// STATUS bits of the SIDESLIP frame (see dbc/sideslip.dbc).
pub mod status {
    /// An input signal is older than its timeout, or a derivative input has not yet
    /// converged after the start or a gap in its signal.
    pub const STALE: u8 = 1 << 0;
    /// The inputs are outside the model's training domain: one outside its range
    /// (clamped to its edge), or their combination far from every training row (the
    /// novelty score past its flag; σ grows with it).
    pub const OUT_OF_DOMAIN: u8 = 1 << 1;
    /// The estimate is outside the model's output range.
    pub const SATURATED: u8 = 1 << 2;
    /// An input frame's rolling counter did not advance by one.
    pub const COUNTER: u8 = 1 << 3;
    /// An input frame was dropped: wrong CRC, wrong length, or a value not a number.
    pub const INTEGRITY: u8 = 1 << 4;
    /// The grip is lost (the kinematics and the network disagree on how β changes: a
    /// spin); β follows the kinematics alone.
    pub const LOST_GRIP: u8 = 1 << 5;
    /// An input's source ECU says its value is not valid (its quality signal: failure,
    /// initialising) or not available (a raw "not available" value); STALE is set too.
    pub const SOURCE_INVALID: u8 = 1 << 6;
    /// A derivative input has been outside its training domain for
    /// [`super::FALLBACK_AFTER_S`] while every value input is inside: β is the model's
    /// fallback members' (they read no derivative), with their own σ. Does not clear
    /// VALID.
    pub const FALLBACK: u8 = 1 << 7;
    /// Bits that clear VALID.
    pub const INVALIDATING: u8 = STALE | OUT_OF_DOMAIN | SATURATED | LOST_GRIP | SOURCE_INVALID;
    /// Every defined bit.
    pub const ALL: u8 = STALE
        | OUT_OF_DOMAIN
        | SATURATED
        | COUNTER
        | INTEGRITY
        | LOST_GRIP
        | SOURCE_INVALID
        | FALLBACK;
}

/// The pipeline cannot be built.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// The signal map does not fit the DBC.
    #[error("the signal map does not fit the DBC:\n  {}", .0.iter().map(|e| e.to_string()).collect::<Vec<_>>().join("\n  "))]
    Map(Vec<MapError>),
    /// The input list is inconsistent.
    #[error("model inputs: {0}")]
    Inputs(String),
}

/// A reference frame arrived: the features are ready.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct Tick {
    /// Its timestamp.
    pub t: Timestamp,
    /// Some input's quantity is stale, or a derivative has not converged since a gap.
    pub stale: bool,
    /// Integrity flags since the previous tick.
    pub flags: InputFlags,
    /// Some input's source says its latest value is invalid or not available.
    pub source_invalid: bool,
}

/// Frames → feature vectors at each reference frame (no network).
#[derive(Clone, Debug)]
pub struct FeatureStage {
    assembler: Assembler,
    /// Quantities the map has a source for (bit per quantity).
    mapped: u16,
    builder: FeatureBuilder,
    needed: u16,
    features: Vec<f64>,
}

impl FeatureStage {
    /// A stage computing `specs` from the signals `map` points at in `db`.
    pub fn new(
        specs: &[InputSpec],
        map: &SignalMap,
        db: &Database,
    ) -> Result<FeatureStage, PipelineError> {
        let assembler = Assembler::new(map, db).map_err(PipelineError::Map)?;
        let builder = FeatureBuilder::new(specs, map).map_err(PipelineError::Inputs)?;
        let mapped = QUANTITIES
            .iter()
            .filter(|q| map.source(**q).is_some())
            .fold(0, |m, q| m | q.bit());
        Ok(FeatureStage {
            mapped,
            needed: builder.all_sources(),
            features: vec![0.0; builder.len()],
            assembler,
            builder,
        })
    }

    /// Takes one frame; at a reference frame, computes the features and returns a tick.
    pub fn push(&mut self, t: Timestamp, frame: &Frame) -> Option<Tick> {
        let accepted = self.assembler.accept(t.0, frame);
        self.after(t, accepted)
    }

    /// Takes one measurement-file row (SI values by quantity index, None where the row
    /// has no sample); every row is a tick.
    pub fn push_values(&mut self, t: Timestamp, values: &[Option<f64>; QUANTITIES.len()]) -> Tick {
        let accepted = self.assembler.accept_values(t.0, values);
        self.after(t, accepted)
            .expect("a row is a reference instant")
    }

    fn after(&mut self, t: Timestamp, accepted: Accepted) -> Option<Tick> {
        let t_ns = t.0;
        self.builder.on_frame(t_ns, &accepted, &self.assembler);
        if !accepted.reference {
            return None;
        }
        self.builder.features(&self.assembler, &mut self.features);
        Some(Tick {
            t,
            stale: self.assembler.stale(t_ns) & self.needed != 0 || self.builder.settling(),
            flags: self.assembler.take_flags(),
            source_invalid: self.assembler.invalid() & self.needed != 0,
        })
    }

    /// The features of the last tick (SI units, model input order).
    pub fn features(&self) -> &[f64] {
        &self.features
    }

    /// True when an input is μ̂ (the pipeline sets it from its friction estimate).
    pub fn reads_mu_hat(&self) -> bool {
        self.builder.reads_mu_hat()
    }

    /// Sets μ̂ in the features of this tick (and the next, until set again).
    pub fn set_mu_hat(&mut self, mu: f64) {
        self.builder.set_mu_hat(mu, &mut self.features);
    }

    /// The current value of a channel, computed as for the features.
    pub fn channel(&self, channel: Channel) -> f64 {
        self.builder.channel(channel, &self.assembler)
    }

    /// True when the signal map has a source for `q`.
    pub fn is_mapped(&self, q: crate::signals::map::Quantity) -> bool {
        self.mapped & q.bit() != 0
    }

    /// The assembler (latest values, counts).
    pub fn assembler(&self) -> &Assembler {
        &self.assembler
    }

    /// The latest values at `t` seconds as the baselines and the physical model see
    /// them: the channels exactly as the network inputs are computed, plus the raw
    /// wheel speeds. A car without wheel speeds in its map gets vx at every wheel (free
    /// rolling), one without motor torques zero torque.
    pub fn measurements(&self, t: f64) -> Measurements {
        use crate::signals::map::Quantity;
        let a = &self.assembler;
        let vx = self.channel(Channel::Vx);
        let wheel = |q: Quantity| {
            if self.is_mapped(q) { a.value(q) } else { vx }
        };
        Measurements {
            t,
            vx,
            ax: self.channel(Channel::Ax),
            ay: self.channel(Channel::Ay),
            yaw_rate: self.channel(Channel::YawRate),
            delta: self.channel(Channel::Delta),
            torque: [
                self.channel(Channel::TorqueRl),
                self.channel(Channel::TorqueRr),
            ],
            wheel: [
                wheel(Quantity::WheelFl),
                wheel(Quantity::WheelFr),
                wheel(Quantity::WheelRl),
                wheel(Quantity::WheelRr),
            ],
        }
    }
}

/// Which estimate is published (BETA, BETA_SIGMA): a car profile's `estimate`.
#[derive(Copy, Clone, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Publish {
    /// The kinematic observer aided by the network ([`super::fusion`]).
    #[default]
    Fused,
    /// The network ensemble's mean and spread.
    Nnli,
}

/// One estimate.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct Estimate {
    /// Timestamp of the reference frame.
    pub t: Timestamp,
    /// The published β, deg: `fused_beta_deg` or `nnli_beta_deg` (see [`Publish`]).
    pub beta_deg: f64,
    /// Its standard deviation, deg.
    pub sigma_deg: f64,
    /// [`status`] bits.
    pub status: u8,
    /// No invalidating status bit.
    pub valid: bool,
    /// The network ensemble's mean, deg.
    pub nnli_beta_deg: f64,
    /// Ensemble spread (sample standard deviation × the model's sigma_scale), deg.
    pub nnli_sigma_deg: f64,
    /// The physical prior the network corrects, deg (NaN: the model has none).
    pub prior_beta_deg: f64,
    /// The adaptive physical model's β, deg ([`super::physical`]; NaN: the model file
    /// has no car parameters or the map no steering angle).
    pub physical_beta_deg: f64,
    /// Its standard deviation, deg.
    pub physical_sigma_deg: f64,
    /// The fused β, deg (the network's where the map lacks vx, ay or the yaw rate).
    pub fused_beta_deg: f64,
    /// Its standard deviation, deg.
    pub fused_sigma_deg: f64,
    /// The fused filter restarted from the network at this tick: the kinematics-only
    /// path reached its time bound.
    pub fusion_restarted: bool,
    /// How far the operating point is from every training row ([`super::novelty`];
    /// NaN: the model has no novelty).
    pub novelty: f64,
    /// The road's friction ([`super::grip`]; None: the model has no grip parameters).
    pub grip: Option<GripEstimate>,
    /// What the published σ was computed from ([`super::published_sigma`]).
    pub situation: Situation,
}

/// The novelty check of one tick.
#[derive(Copy, Clone, Debug)]
struct NoveltyCheck {
    score: f64,
    novel: bool,
    /// What σ is multiplied by: the score when novel, else 1.
    growth: f64,
}

/// How long a derivative input must stay out of its domain (every value input in)
/// before the fallback members take over, s. Shorter, a noisy accelerometer's `d_ay`
/// blipping past its edge handed the estimate to members that see no derivative at all,
/// where the main members on the clamped edge were better (the generalization suite's
/// raw accelerometer 1.16° → 2.16° with no hold); a derivative that stays out for half a
/// second (the filter's loss-of-grip window) is a signal unlike the training drives'.
pub const FALLBACK_AFTER_S: f64 = 0.5;

/// Whether the inputs of one kind are all inside their domains.
#[derive(Copy, Clone, Debug)]
struct Inside {
    values: bool,
    derivatives: bool,
}

/// The STATUS bits the tick's inputs set.
fn input_status(tick: &Tick) -> u8 {
    let mut st = 0u8;
    for (set, bit) in [
        (tick.stale, status::STALE),
        (tick.flags.counter_error, status::COUNTER),
        (tick.flags.integrity_error, status::INTEGRITY),
        (tick.source_invalid, status::SOURCE_INVALID),
    ] {
        if set {
            st |= bit;
        }
    }
    st
}

/// The mean of `nets` on the normalised inputs `x`, deg, and their spread (sample
/// standard deviation) times `sigma_scale` (0 for one net).
fn ensemble(nets: &[Mlp], x: &[f64], output: &MinMax, sigma_scale: f64) -> (f64, f64) {
    let n = nets.len() as f64;
    let (mut sum, mut sum2) = (0.0, 0.0);
    for net in nets {
        let y = output.reverse(0, net.forward(x));
        sum += y;
        sum2 += y * y;
    }
    let mean = sum / n;
    let spread = if n > 1.0 {
        sigma_scale * ((sum2 - n * mean * mean) / (n - 1.0)).max(0.0).sqrt()
    } else {
        0.0
    };
    (mean, spread)
}

/// An input's accepted range: the training domain widened by the model's margin.
#[derive(Copy, Clone, Debug, PartialEq)]
struct Domain {
    lo: f64,
    hi: f64,
}

/// The whole pipeline with a model.
#[derive(Clone, Debug)]
pub struct Pipeline {
    stage: FeatureStage,
    model: Model,
    /// mapminmax of the inputs and of β: the trainer's own [`MinMax`].
    input_norm: MinMax,
    output_norm: MinMax,
    /// Per input: the values accepted as inside the training domain.
    accept: Vec<Domain>,
    normalised: Vec<f64>,
    /// The model's joint domain, scoring the operating point.
    tracker: Option<novelty::Tracker>,
    /// The physical model the network corrects, with the feature index of each of its
    /// inputs, and the features as the network sees them (clamped to the domain).
    prior: Option<(Prior, super::prior::PriorAt)>,
    seen: Vec<f64>,
    /// The normalised inputs of the model's fallback members.
    fallback_in: Vec<f64>,
    /// Since when a derivative input has been out of its domain (every value in).
    derivative_out_since: Option<i64>,
    /// The kinematic observer; None when the map lacks vx, ay or the yaw rate.
    fusion: Option<Fusion>,
    publish: Publish,
    /// The friction estimator, fed the previous tick's published β as its slip
    /// reference; None when the model has no grip parameters.
    grip: Option<GripEstimator>,
    /// The published β, the filter's σ and VALID of the previous tick.
    last_published: (f64, f64, bool),
    /// The adaptive physical model; None without car parameters or a steering angle.
    physical: Option<PhysicalModel>,
}

impl Pipeline {
    /// The pipeline for `model` reading the signals `map` points at in `db`.
    pub fn new(model: Model, map: &SignalMap, db: &Database) -> Result<Pipeline, PipelineError> {
        model.check().map_err(PipelineError::Inputs)?;
        let specs: Vec<InputSpec> = model.inputs.iter().map(|i| i.spec).collect();
        let stage = FeatureStage::new(&specs, map, db)?;
        let m = model.domain_margin;
        let accept = model
            .inputs
            .iter()
            .map(|i| Domain {
                lo: i.min - m * (i.max - i.min),
                hi: i.max + m * (i.max - i.min),
            })
            .collect();
        let prior = match &model.prior {
            None => None,
            Some(p) => {
                let names: Vec<_> = specs.iter().map(|s| s.name).collect();
                let at = Prior::locate_for(p.kind, &names)
                    .map_err(|n| PipelineError::Inputs(format!("the prior needs {n}")))?;
                Some((p.clone(), at))
            }
        };
        Ok(Pipeline {
            derivative_out_since: None,
            fallback_in: vec![0.0; model.fallback.as_ref().map_or(0, |f| f.inputs.len())],
            normalised: vec![0.0; specs.len()],
            tracker: model.novelty.as_ref().map(novelty::Tracker::new),
            seen: vec![0.0; specs.len()],
            prior,
            input_norm: MinMax {
                min: model.inputs.iter().map(|i| i.min).collect(),
                max: model.inputs.iter().map(|i| i.max).collect(),
            },
            output_norm: MinMax {
                min: vec![model.output.min],
                max: vec![model.output.max],
            },
            fusion: None,
            publish: Publish::Fused,
            grip: model.grip.clone().map(GripEstimator::new),
            physical: model
                .grip
                .as_ref()
                .filter(|_| {
                    stage.is_mapped(crate::signals::map::Quantity::SteeringWheel)
                        && stage.is_mapped(crate::signals::map::Quantity::Ay)
                        && stage.is_mapped(crate::signals::map::Quantity::YawRate)
                })
                .map(PhysicalModel::new),
            last_published: (f64::NAN, f64::NAN, false),
            stage,
            model,
            accept,
        }
        .with_fusion(FusionConfig::default(), Publish::Fused))
    }

    /// The same pipeline with fusion settings `cfg`, publishing `publish`.
    pub fn with_fusion(mut self, cfg: FusionConfig, publish: Publish) -> Pipeline {
        use crate::signals::map::Quantity;
        let kinematics = self.stage.is_mapped(Quantity::Ay)
            && self.stage.is_mapped(Quantity::YawRate)
            && self.stage.builder.has_vx();
        let limit = match &self.model.prior {
            Some(p) => p.beta_min_deg.abs().max(p.beta_max_deg.abs()),
            None => self.model.output.min.abs().max(self.model.output.max.abs()),
        };
        if !cfg.physical_model {
            self.physical = None;
        }
        self.fusion = kinematics.then(|| Fusion::new(cfg, limit));
        self.publish = publish;
        self
    }

    /// The adaptive physical model's learned axles (None: the pipeline has none).
    pub fn axles(&self) -> Option<super::physical::identify::Axles> {
        self.physical.as_ref().map(PhysicalModel::axles)
    }

    /// The car the physical model learns the axles of (None: the pipeline has none).
    pub fn axle_car(&self) -> Option<&super::physical::identify::AxleCar> {
        self.physical.as_ref().map(PhysicalModel::car)
    }

    /// Restores learned axles (a state file's); nothing without a physical model.
    pub fn restore_axles(&mut self, a: &super::physical::identify::Axles) {
        if let Some(p) = &mut self.physical {
            p.restore(a);
        }
    }

    /// Which estimate is published.
    pub fn publish(&self) -> Publish {
        self.publish
    }

    /// Takes one frame; returns an estimate at each reference frame.
    pub fn push(&mut self, t: Timestamp, frame: &Frame) -> Option<Estimate> {
        let tick = self.stage.push(t, frame)?;
        Some(self.estimate(&tick))
    }

    /// Takes one measurement-file row (see [`FeatureStage::push_values`]).
    pub fn push_values(
        &mut self,
        t: Timestamp,
        values: &[Option<f64>; QUANTITIES.len()],
    ) -> Estimate {
        let tick = self.stage.push_values(t, values);
        self.estimate(&tick)
    }

    /// The features as the network sees them (`seen`, clamped to the domain) and
    /// normalised; whether every value input, and every derivative input, is inside
    /// the domain (and a number).
    fn normalise_features(&mut self) -> Inside {
        let mut inside = Inside {
            values: true,
            derivatives: true,
        };
        for (k, (x, &Domain { lo, hi })) in self.stage.features.iter().zip(&self.accept).enumerate()
        {
            let kind = if self.model.inputs[k].spec.name.derivative {
                &mut inside.derivatives
            } else {
                &mut inside.values
            };
            if x.is_nan() {
                // Flagged, and the network sees the middle of the domain.
                *kind = false;
                self.seen[k] = 0.5 * (self.input_norm.min[k] + self.input_norm.max[k]);
                self.normalised[k] = 0.0;
            } else {
                if !(*x >= lo && *x <= hi) {
                    // Outside the domain: flagged, and the network sees the edge.
                    *kind = false;
                }
                self.seen[k] = x.clamp(lo, hi);
                self.normalised[k] = self.input_norm.apply(k, self.seen[k]);
            }
        }
        inside
    }

    fn estimate(&mut self, tick: &Tick) -> Estimate {
        let mut st = input_status(tick);
        let grip = self.grip_step(tick);
        if let Some(g) = grip.filter(|_| self.stage.reads_mu_hat()) {
            self.stage.set_mu_hat(g.mu);
        }
        let (raw, spread) = self.members(tick.t.0, &mut st);
        let out = &self.model.output;
        let margin = self.model.domain_margin;
        let saturated = |y: f64, lo: f64, hi: f64| {
            let m = margin * (hi - lo);
            !(y >= lo - m && y <= hi + m)
        };
        if saturated(raw, out.min, out.max) {
            st |= status::SATURATED;
        }
        // What the fusion may use is decided before novelty, and it gets the spread as
        // it was: a novel operating point is for the published flags and σ only. Fed
        // to the filter, the grown σ made it lean on a noisy accelerometer (the race
        // car with 4 m/s² on ay: 11 % worse, docs/RESULTS.md).
        let trusted = st & status::INVALIDATING == 0;
        let (residual, sigma, novelty) = self.lean_on_prior(tick.t, raw, spread);
        if novelty.is_some_and(|nv| nv.novel) {
            st |= status::OUT_OF_DOMAIN;
        }
        // The network's output is β itself, or its correction of the prior.
        let (mean, own, prior_beta_deg) = match &self.prior {
            None => (residual, raw, f64::NAN),
            Some((p, at)) => {
                let prior = p.of_row(&self.seen, at);
                let beta = residual + prior;
                if saturated(beta, p.beta_min_deg, p.beta_max_deg) {
                    st |= status::SATURATED;
                }
                (beta, raw + prior, prior)
            }
        };
        let growth = novelty.map_or(1.0, |nv| nv.growth);
        let physical = self.physical_step(tick, grip);
        let network = NetworkBeta {
            beta_deg: mean,
            own_beta_deg: own,
            sigma_deg: spread,
            prior_deg: prior_beta_deg,
            trusted,
            physical: None,
        };
        let (fused_beta_deg, fused_sigma_deg, fusion_restarted) =
            match self.fuse(tick, &network, physical, growth, &mut st) {
                Some(f) => f,
                None => (mean, sigma, false),
            };
        let (beta_deg, filter_sigma_deg) = match self.publish {
            Publish::Fused => (fused_beta_deg, fused_sigma_deg),
            Publish::Nnli => (mean, sigma),
        };
        let situation = Situation {
            filter_sigma_deg,
            utilisation: grip.map_or(f64::NAN, |g| g.utilisation),
            mu_sigma: grip.map_or(f64::NAN, |g| g.mu_sigma),
            novelty_growth: growth,
            correction_deg: mean - prior_beta_deg,
            disagreement_deg: fused_beta_deg - mean,
            ..self.kinematic_situation()
        };
        // The σ model was fitted on the fused estimate's residuals: the network
        // published alone keeps its own σ.
        let sigma_deg = match (&self.model.published_sigma, self.publish) {
            (Some(m), Publish::Fused) => m.sigma_deg(&situation),
            _ => filter_sigma_deg,
        };
        let valid = st & status::INVALIDATING == 0;
        // The friction estimator's slip reference keeps the filter's σ: fed the
        // published one, which reads μ̂'s own utilisation, the two would chase each other.
        self.last_published = (beta_deg, filter_sigma_deg, valid);
        Estimate {
            t: tick.t,
            beta_deg,
            sigma_deg,
            status: st,
            valid,
            nnli_beta_deg: mean,
            nnli_sigma_deg: sigma,
            prior_beta_deg,
            physical_beta_deg: physical.map_or(f64::NAN, |p| p.beta_deg),
            physical_sigma_deg: physical.map_or(f64::NAN, |p| p.sigma_deg),
            fused_beta_deg,
            fused_sigma_deg,
            fusion_restarted,
            novelty: novelty.map_or(f64::NAN, |nv| nv.score),
            grip,
            situation,
        }
    }

    /// The speed and the kinematic β rate a_y/v_x − γ̇ of the published σ's situation.
    fn kinematic_situation(&self) -> Situation {
        let vx = self.stage.channel(Channel::Vx);
        let rate =
            self.stage.channel(Channel::Ay) / vx.max(1.0) - self.stage.channel(Channel::YawRate);
        Situation {
            vx,
            kinematic_rate_dps: rate.to_degrees(),
            ..Situation::default()
        }
    }

    /// The fused filter's step (None: the map lacks what it integrates): the network's
    /// β and, where this tick's inputs are usable, the physical model's; sets LOST_GRIP
    /// in `st` when the fused estimate is published. Returns β, σ (grown by `growth`,
    /// with the floor) and whether the filter restarted.
    fn fuse(
        &mut self,
        tick: &Tick,
        network: &NetworkBeta,
        physical: Option<PhysicalBeta>,
        growth: f64,
        st: &mut u8,
    ) -> Option<(f64, f64, bool)> {
        let inputs_ok = *st & (status::STALE | status::SOURCE_INVALID) == 0;
        let f = self.fusion.as_mut()?;
        let k = Kinematics {
            vx: self.stage.channel(Channel::Vx),
            ax: self.stage.channel(Channel::Ax),
            ay: self.stage.channel(Channel::Ay),
            yaw_rate: self.stage.channel(Channel::YawRate),
        };
        let nn = match physical.filter(|_| inputs_ok) {
            Some(ph) => f.with_physical(network, &ph),
            None => *network,
        };
        let fused = f.update(tick.t.0, &k, &nn);
        // Published alone, the network carries its own flags: the fusion's cannot
        // clear its VALID.
        if fused.lost_grip && self.publish == Publish::Fused {
            *st |= status::LOST_GRIP;
        }
        let floor = f.config().published_sigma_floor_deg;
        Some((
            fused.beta_deg,
            growth * fused.sigma_deg.hypot(floor),
            fused.restarted,
        ))
    }

    /// The physical model's step on this tick's signals, its tyres limited by `grip`.
    fn physical_step(&mut self, tick: &Tick, grip: Option<GripEstimate>) -> Option<PhysicalBeta> {
        let model = self.physical.as_mut()?;
        let m = self.stage.measurements(0.0);
        let friction = Friction {
            mu: grip.map_or(f64::NAN, |g| g.mu),
            mu_sigma: grip.map_or(f64::NAN, |g| g.mu_sigma),
        };
        Some(model.update(tick.t.0, &m, friction))
    }

    /// The friction estimator's step: this tick's signals, the previous tick's β.
    fn grip_step(&mut self, tick: &Tick) -> Option<GripEstimate> {
        use crate::signals::map::Quantity;
        let g = self.grip.as_mut()?;
        let stage = &self.stage;
        let torque = |c: Channel, q: Quantity| {
            if stage.is_mapped(q) {
                stage.channel(c)
            } else {
                f64::NAN
            }
        };
        let (beta_deg, beta_sigma_deg, beta_valid) = self.last_published;
        let x = GripInputs {
            vx: stage.channel(Channel::Vx),
            ax: stage.channel(Channel::Ax),
            ay: stage.channel(Channel::Ay),
            yaw_rate: stage.channel(Channel::YawRate),
            delta: if stage.is_mapped(Quantity::SteeringWheel) {
                stage.channel(Channel::Delta)
            } else {
                f64::NAN
            },
            torque_rl: torque(Channel::TorqueRl, Quantity::TorqueRl),
            torque_rr: torque(Channel::TorqueRr, Quantity::TorqueRr),
            stale: tick.stale || tick.source_invalid,
            beta_deg,
            beta_sigma_deg,
            beta_valid,
        };
        Some(g.update(tick.t.0, &x))
    }

    /// The members' mean and spread on the features: the main members', or the
    /// fallback's once a derivative input has been out of its domain for
    /// [`FALLBACK_AFTER_S`] with every value input in; sets OUT_OF_DOMAIN or FALLBACK
    /// in `st`.
    fn members(&mut self, t_ns: i64, st: &mut u8) -> (f64, f64) {
        let inside = self.normalise_features();
        let out_now = inside.values && !inside.derivatives;
        if out_now {
            self.derivative_out_since.get_or_insert(t_ns);
        } else {
            self.derivative_out_since = None;
        }
        let held = self
            .derivative_out_since
            .is_some_and(|t0| (t_ns - t0) as f64 * 1e-9 >= FALLBACK_AFTER_S);
        let fallback = self.model.fallback.as_ref().filter(|_| out_now && held);
        match fallback {
            Some(fb) => {
                *st |= status::FALLBACK;
                for (x, &c) in self.fallback_in.iter_mut().zip(&fb.inputs) {
                    *x = self.normalised[c];
                }
                ensemble(
                    &fb.nets,
                    &self.fallback_in,
                    &self.output_norm,
                    fb.sigma_scale,
                )
            }
            None => {
                if !(inside.values && inside.derivatives) {
                    *st |= status::OUT_OF_DOMAIN;
                }
                let m = &self.model;
                ensemble(&m.nets, &self.normalised, &self.output_norm, m.sigma_scale)
            }
        }
    }

    /// The ensemble's `mean` output and `spread` (σ) as published after the novelty
    /// check: at a novel operating point σ grows in proportion to the score (the check's
    /// `growth`, applied to the fused σ too) and, with a prior and the novelty's
    /// `prior_at`, the network's correction fades toward zero, its size joining σ (what
    /// the prior alone may miss).
    fn lean_on_prior(
        &mut self,
        t: Timestamp,
        mean: f64,
        spread: f64,
    ) -> (f64, f64, Option<NoveltyCheck>) {
        let (Some(nov), Some(tracker)) = (&self.model.novelty, self.tracker.as_mut()) else {
            return (mean, spread, None);
        };
        let score = tracker.update(t.0, &self.normalised);
        let novel = nov.novel(score);
        let check = NoveltyCheck {
            score,
            novel,
            growth: if novel { score.min(1e3) } else { 1.0 },
        };
        if !novel {
            return (mean, spread, Some(check));
        }
        let grown = spread * check.growth;
        if self.prior.is_none() {
            return (mean, grown, Some(check));
        }
        let w = nov.weight(score);
        (w * mean, grown.hypot((1.0 - w) * mean), Some(check))
    }

    /// The features of the last estimate.
    pub fn features(&self) -> &[f64] {
        self.stage.features()
    }

    /// The feature stage (assembler values, counts).
    pub fn stage(&self) -> &FeatureStage {
        &self.stage
    }

    /// The model.
    pub fn model(&self) -> &Model {
        &self.model
    }
}
