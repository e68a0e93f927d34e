//! The trainer: model on an autodiff flex device, Adam (torch settings) or SGD, exponential lr decay per
//! epoch-equivalent, one pair per step (batch size 1, as the paper). Every random choice of step s is seeded
//! by (seed, s), so a resumed run repeats the uninterrupted one.

use crate::augment::prepare_pair;
use crate::config::{OptimizerKind, TrainConfig};
use crate::data::PairSource;
use crate::error::TrainError;
use crate::loss::scalar;
use crate::step::{StepInputs, build_inputs, forward_loss};
use burn::optim::decay::WeightDecayConfig;
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer, SgdConfig};
use burn::prelude::*;
use cofinet_network::CoFiNet;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::time::Instant;

/// Attempts per step before giving up on finding a usable pair.
const MAX_ATTEMPTS: u64 = 8;

/// What one step did.
#[derive(Debug, Clone, PartialEq)]
pub struct StepReport {
    /// Step index (0-based) that was just taken.
    pub step: u64,
    /// Total loss before the update.
    pub loss: f32,
    /// L_c.
    pub coarse: f32,
    /// L_f.
    pub fine: Option<f32>,
    /// Learning rate used.
    pub lr: f64,
    /// Wall time of the step (data + forward + backward + update).
    pub secs: f64,
    /// Pair used.
    pub pair: String,
    /// Points per cloud after preparation.
    pub points: [usize; 2],
    /// Coarse nodes per cloud.
    pub nodes: [usize; 2],
    /// Pairs skipped before a usable one was found.
    pub skipped: u64,
}

/// Model, optimiser, data and step counter.
pub struct Trainer {
    /// Configuration.
    pub cfg: TrainConfig,
    pub(crate) model: CoFiNet,
    pub(crate) optim: ModuleOptimizer,
    pub(crate) step: u64,
    device: Device,
    source: Box<dyn PairSource>,
}

impl std::fmt::Debug for Trainer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Trainer").field("step", &self.step).field("source", &self.source.describe()).finish()
    }
}

/// The optimiser of `cfg`.
pub(crate) fn make_optimizer(cfg: &TrainConfig) -> ModuleOptimizer {
    let wd = (cfg.weight_decay > 0.0).then(|| WeightDecayConfig::new(cfg.weight_decay));
    match cfg.optimizer {
        OptimizerKind::Adam => AdamConfig::new()
            .with_beta_1(cfg.beta1)
            .with_beta_2(cfg.beta2)
            .with_epsilon(cfg.epsilon)
            .with_weight_decay(wd)
            .init(),
        OptimizerKind::Sgd => SgdConfig::new().with_weight_decay(wd).init(),
    }
}

impl Trainer {
    /// A fresh model (seeded) on `Device::flex().autodiff()`.
    pub fn new(cfg: TrainConfig, source: Box<dyn PairSource>) -> Result<Self, TrainError> {
        cfg.validate()?;
        let device = Device::flex().autodiff();
        let model = CoFiNet::new(&cfg.model_config(), cfg.seed, &device);
        let optim = make_optimizer(&cfg);
        Ok(Self { cfg, model, optim, step: 0, device, source })
    }

    /// Assembles a trainer from restored parts (see [`crate::checkpoint`]).
    pub(crate) fn from_parts(
        cfg: TrainConfig,
        model: CoFiNet,
        optim: ModuleOptimizer,
        step: u64,
        source: Box<dyn PairSource>,
    ) -> Self {
        Self { cfg, model, optim, step, device: Device::flex().autodiff(), source }
    }

    /// Moves the model to `device` (a non-autodiff device is wrapped in autodiff) and trains there from now
    /// on; the optimiser's state follows its parameters at the next update. `fork` makes the moved
    /// parameters leaves of the new device's graph (a plain move would chain them to the old one).
    pub fn on_device(mut self, device: &Device) -> Self {
        let device = if device.is_autodiff() { device.clone() } else { device.clone().autodiff() };
        self.model = self.model.fork(&device);
        self.device = device;
        self
    }

    /// The autodiff device.
    pub fn device(&self) -> &Device {
        &self.device
    }

    /// Steps taken so far.
    pub fn step(&self) -> u64 {
        self.step
    }

    /// The model being trained.
    pub fn model(&self) -> &CoFiNet {
        &self.model
    }

    /// The data source.
    pub fn source(&self) -> &dyn PairSource {
        self.source.as_ref()
    }

    /// Inputs of step `step`: pair index, augmentation and sampling all seeded by (seed, step, attempt);
    /// unusable pairs (too few nodes, no overlap) are replaced by the next candidate.
    pub fn inputs_for(&self, step: u64) -> Result<(StepInputs, String, u64), TrainError> {
        let mut last = None;
        for attempt in 0..MAX_ATTEMPTS {
            let mut rng = ChaCha8Rng::seed_from_u64(
                self.cfg.seed
                    ^ step.wrapping_add(1).wrapping_mul(0x9E37_79B9_7F4A_7C15)
                    ^ attempt.wrapping_mul(0xD1B5_4A32_D192_ED03),
            );
            let index = step.wrapping_add(attempt.wrapping_mul(1_000_003));
            let pair = prepare_pair(&self.source.pair(index)?, &self.cfg, &mut rng);
            match build_inputs(&pair, &self.cfg, &mut rng) {
                Ok(inputs) => return Ok((inputs, pair.name, attempt)),
                Err(TrainError::Skip(why)) => last = Some(why),
                Err(e) => return Err(e),
            }
        }
        Err(TrainError::Skip(format!(
            "no usable pair in {MAX_ATTEMPTS} attempts at step {step}: {}",
            last.unwrap_or_default()
        )))
    }

    /// Loss on `inputs` without updating (total, coarse, fine).
    pub fn evaluate_on(&self, inputs: &StepInputs) -> Result<(f32, f32, Option<f32>), TrainError> {
        let l = forward_loss(&self.model, inputs, &self.cfg, &self.device)?;
        Ok((scalar(&l.total), l.coarse, l.fine))
    }

    /// One optimiser update on `inputs` at learning rate `lr`; returns the loss before the update.
    pub fn update_on(&mut self, inputs: &StepInputs, lr: f64) -> Result<(f32, f32, Option<f32>), TrainError> {
        let l = forward_loss(&self.model, inputs, &self.cfg, &self.device)?;
        let value = scalar(&l.total);
        if !value.is_finite() {
            return Err(TrainError::Skip(format!("non-finite loss {value}")));
        }
        let grads = GradientsParams::from_grads(l.total.backward(), &self.model);
        self.model = self.optim.step(lr, self.model.clone(), grads);
        Ok((value, l.coarse, l.fine))
    }

    /// Takes the next step.
    pub fn train_step(&mut self) -> Result<StepReport, TrainError> {
        let t = Instant::now();
        let step = self.step;
        let lr = self.cfg.lr_at(step);
        // Step 1: inputs of this step.
        let (inputs, pair, skipped) = self.inputs_for(step)?;
        let l0 = &inputs.pyramid.levels[0];
        let points = l0.lengths;
        let nodes = inputs.pyramid.nodes().lengths;
        // Step 2: forward, backward, update.
        let (loss, coarse, fine) = self.update_on(&inputs, lr)?;
        self.step += 1;
        Ok(StepReport { step, loss, coarse, fine, lr, secs: t.elapsed().as_secs_f64(), pair, points, nodes, skipped })
    }
}
