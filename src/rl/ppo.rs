//! PPO as the reference implements it (`raisimGymTorch/algo/ppo/ppo.py`, `storage.py`), every
//! step visible here: rollout storage, GAE, advantage normalisation, the adaptive-KL learning
//! rate, the clipped surrogate and clipped value losses, the global gradient-norm clip, Adam
//! (PyTorch's form and epsilon), and the std floor. Gradients come from burn's autodiff on the
//! `flex` CPU backend; everything else is plain Rust on the flat parameter vector of
//! [`crate::rl::policy`]. Knows nothing about hands.

use crate::rl::policy::{action_std, evaluate, gaussian_log_prob, LayerShape, PolicyLayout};
use crate::rng::Rng;
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor, TensorData};
use serde::{Deserialize, Serialize};

/// PPO hyper-parameters (reference values as defaults).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PpoConfig {
    /// Discount γ.
    pub gamma: f64,
    /// GAE λ.
    pub lambda: f64,
    /// Passes over the rollout per update.
    pub epochs: usize,
    /// Minibatches per pass.
    pub minibatches: usize,
    /// Ratio clip ε (also the value clip).
    pub clip: f64,
    /// Value loss coefficient.
    pub value_coef: f64,
    /// Entropy coefficient.
    pub entropy_coef: f64,
    /// Initial Adam learning rate.
    pub learning_rate: f64,
    /// Target KL of the adaptive schedule (`None`: fixed learning rate).
    pub desired_kl: Option<f64>,
    /// Learning-rate bounds of the adaptive schedule.
    pub learning_rate_bounds: [f64; 2],
    /// Global gradient-norm clip.
    pub max_grad_norm: f64,
    /// Floor of the action std after every update.
    pub min_std: f64,
    /// Initial action std.
    pub init_std: f64,
    /// Gain of the actor's output layer at initialisation (the reference's √2 as every layer;
    /// small, e.g. 0.01, makes the untrained policy's mean ≈ 0: for a residual around a base
    /// controller, the base controller itself).
    #[serde(default = "reference_output_gain")]
    pub actor_output_gain: f64,
    /// Adam β₁, β₂.
    pub adam_betas: [f64; 2],
    /// Adam ε (PyTorch's default 1e-8; burn's is 1e-5).
    pub adam_eps: f64,
    /// Hidden widths of both networks.
    pub hidden: Vec<usize>,
    /// How each epoch splits the rollout into minibatches. The reference's runner builds its PPO
    /// with `shuffle_batch=False` (contiguous slices of the step-major rollout), which is the
    /// default here; configs written before this setting existed were trained shuffled, so a
    /// config without it reads as `shuffled`.
    #[serde(default = "MinibatchOrder::shuffled")]
    pub minibatch_order: MinibatchOrder,
    /// Which σ the rollout samples its actions with (and stores as the old σ of the KL):
    /// `initial` (the default: the reference's effective behaviour, at least as good as the
    /// learned σ on the three objects of `docs/RESULTS.md`, time-to-hold) or `learned`. Configs
    /// written before this setting existed were trained with the learned σ, so a config without
    /// it reads as `learned`.
    #[serde(default = "SamplingStd::learned")]
    pub sampling_std: SamplingStd,
}

/// The reference's initialisation gain of every layer, √2 (`module.py`'s `init_weights`).
fn reference_output_gain() -> f64 {
    std::f64::consts::SQRT_2
}

/// The σ that actions are sampled with during a rollout.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SamplingStd {
    /// The policy's learned σ (floored at `min_std` after each update).
    Learned,
    /// `init_std` for the whole run, as the reference's code does: its
    /// `MultivariateGaussianDiagonalCovariance` copies σ to `std_np` once in `__init__`
    /// (christsa/dgrasp `raisimGymTorch/algo/ppo/module.py:110`), samples and computes the
    /// rollout's log-probabilities with `std_np` (`module.py:116`), stores it as the old σ
    /// (`algo/ppo/ppo.py:83`), and `Actor.update()`, the only refresh (`module.py:41-42`), is
    /// never called. The learned σ enters only the new log-probability, the entropy and the KL.
    Initial,
}

impl SamplingStd {
    /// What a config without `sampling_std` was trained with.
    fn learned() -> Self {
        Self::Learned
    }
}

impl PpoConfig {
    /// The σ (per action) a rollout samples with, for the learner's current parameters.
    pub fn sampling_std(&self, learner: &LearnerState) -> Vec<f32> {
        match self.sampling_std {
            SamplingStd::Learned => action_std(&learner.params, &learner.layout).to_vec(),
            SamplingStd::Initial => vec![self.init_std as f32; learner.layout.act_dim],
        }
    }
}

/// Order of the transitions an update epoch splits into minibatches.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MinibatchOrder {
    /// Contiguous slices of the rollout in recording order (step-major: minibatch k holds the
    /// k-th quarter of the steps of every environment), as the reference's
    /// `mini_batch_generator_inorder`.
    InOrder,
    /// A fresh random permutation every epoch, as the reference's `mini_batch_generator_shuffle`
    /// (`BatchSampler(SubsetRandomSampler, drop_last=True)`).
    Shuffled,
}

impl MinibatchOrder {
    fn shuffled() -> Self {
        Self::Shuffled
    }
}

impl PpoConfig {
    /// Checks every setting against its meaningful range; the error names the key (`ppo.…`).
    pub fn validate(&self) -> Result<(), String> {
        let within = |key: &str, v: f64, lo: f64, hi: f64| {
            if v >= lo && v <= hi {
                Ok(())
            } else {
                Err(format!("ppo.{key}: expected {lo} to {hi}, got {v}"))
            }
        };
        let positive = |key: &str, v: f64, hi: f64| {
            if v > 0.0 && v <= hi {
                Ok(())
            } else {
                Err(format!(
                    "ppo.{key}: expected a positive value up to {hi}, got {v}"
                ))
            }
        };
        let count = |key: &str, v: usize, hi: usize| {
            if (1..=hi).contains(&v) {
                Ok(())
            } else {
                Err(format!(
                    "ppo.{key}: expected a whole number from 1 to {hi}, got {v}"
                ))
            }
        };
        within("gamma", self.gamma, 0.0, 1.0)?;
        within("lambda", self.lambda, 0.0, 1.0)?;
        count("epochs", self.epochs, 1000)?;
        count("minibatches", self.minibatches, 100_000)?;
        positive("clip", self.clip, 10.0)?;
        within("value_coef", self.value_coef, 0.0, 1e3)?;
        within("entropy_coef", self.entropy_coef, -1e3, 1e3)?;
        positive("learning_rate", self.learning_rate, 1.0)?;
        if let Some(kl) = self.desired_kl {
            positive("desired_kl", kl, 10.0)?;
        }
        let [lo, hi] = self.learning_rate_bounds;
        positive("learning_rate_bounds[0]", lo, 1.0)?;
        within("learning_rate_bounds[1]", hi, lo, 1.0)?;
        positive("max_grad_norm", self.max_grad_norm, 1e6)?;
        within("min_std", self.min_std, 0.0, 1e3)?;
        positive("init_std", self.init_std, 1e3)?;
        within("actor_output_gain", self.actor_output_gain, 0.0, 10.0)?;
        within("adam_betas[0]", self.adam_betas[0], 0.0, 0.999_999)?;
        within("adam_betas[1]", self.adam_betas[1], 0.0, 0.999_999)?;
        positive("adam_eps", self.adam_eps, 1.0)?;
        if self.hidden.is_empty() || self.hidden.len() > 16 {
            return Err(format!(
                "ppo.hidden: expected 1 to 16 layer widths, got {}",
                self.hidden.len()
            ));
        }
        for &w in &self.hidden {
            count("hidden", w, 4096)?;
        }
        Ok(())
    }
}

impl Default for PpoConfig {
    fn default() -> Self {
        Self {
            gamma: 0.996,
            lambda: 0.95,
            epochs: 4,
            minibatches: 4,
            clip: 0.2,
            value_coef: 0.5,
            entropy_coef: 0.0,
            learning_rate: 5e-4,
            desired_kl: Some(0.01),
            learning_rate_bounds: [1e-5, 1e-2],
            max_grad_norm: 0.5,
            min_std: 0.2,
            init_std: 1.0,
            actor_output_gain: reference_output_gain(),
            adam_betas: [0.9, 0.999],
            adam_eps: 1e-8,
            hidden: vec![128, 128],
            minibatch_order: MinibatchOrder::InOrder,
            sampling_std: SamplingStd::Initial,
        }
    }
}

/// Adam moments over the flat parameter vector.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AdamState {
    /// First moments.
    #[serde(with = "crate::io::packed_f32")]
    pub m: Vec<f32>,
    /// Second moments.
    #[serde(with = "crate::io::packed_f32")]
    pub v: Vec<f32>,
    /// Steps taken.
    pub t: u64,
}

/// Everything an update changes: parameters, optimiser, learning rate.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LearnerState {
    /// Where the parameters sit.
    pub layout: PolicyLayout,
    /// Flat parameters.
    #[serde(with = "crate::io::packed_f32")]
    pub params: Vec<f32>,
    /// Adam state.
    pub adam: AdamState,
    /// Current learning rate.
    pub learning_rate: f64,
}

impl LearnerState {
    /// Checks a loaded learner: its layout and parameters ([`PolicyLayout::validate`]) and
    /// Adam moments of the same length.
    pub fn validate(&self) -> Result<(), String> {
        self.layout.validate(&self.params)?;
        if self.adam.m.len() != self.params.len() || self.adam.v.len() != self.params.len() {
            return Err(format!(
                "the optimiser state holds {} and {} moments for {} parameters",
                self.adam.m.len(),
                self.adam.v.len(),
                self.params.len()
            ));
        }
        Ok(())
    }

    /// Fresh networks for the given sizes.
    pub fn new(obs_dim: usize, act_dim: usize, cfg: &PpoConfig, rng: &mut Rng) -> Self {
        let layout = PolicyLayout::new(obs_dim, act_dim, &cfg.hidden);
        let params = layout.init(rng, cfg.init_std as f32, cfg.actor_output_gain);
        let n = params.len();
        Self {
            layout,
            params,
            adam: AdamState {
                m: vec![0.0; n],
                v: vec![0.0; n],
                t: 0,
            },
            learning_rate: cfg.learning_rate,
        }
    }
}

/// One iteration's transitions, time-major (`steps × envs`).
#[derive(Clone, Debug, Default)]
pub struct Rollout {
    /// Environments.
    pub envs: usize,
    /// Steps per environment.
    pub steps: usize,
    /// Observations (steps × envs × obs_dim).
    pub obs: Vec<f32>,
    /// Actions taken (steps × envs × act_dim).
    pub actions: Vec<f32>,
    /// Actor means when acting.
    pub means: Vec<f32>,
    /// log π(a|s) when acting.
    pub log_probs: Vec<f32>,
    /// Critic values when acting.
    pub values: Vec<f32>,
    /// Rewards.
    pub rewards: Vec<f32>,
    /// Episode ended after this step.
    pub dones: Vec<bool>,
    /// The std used for the whole rollout.
    pub std: Vec<f32>,
}

impl Rollout {
    /// An empty rollout for `envs` environments.
    pub fn new(envs: usize, std: Vec<f32>) -> Self {
        Self {
            envs,
            std,
            ..Default::default()
        }
    }

    /// Samples actions for a batch of observations (envs × obs_dim): a = μ + σ·ε with the
    /// rollout's σ ([`PpoConfig::sampling_std`]). Stores the observation, action, mean,
    /// log-prob (under that σ) and value; returns the actions.
    pub fn act(&mut self, learner: &LearnerState, obs: &[f32], rng: &mut Rng) -> Vec<f32> {
        let l = &learner.layout;
        let (mean, value) = evaluate(&learner.params, l, obs, self.envs);
        let mut actions = mean.clone();
        for (i, a) in actions.iter_mut().enumerate() {
            *a += self.std[i % l.act_dim] * rng.normal() as f32;
        }
        self.store(l.act_dim, obs, &actions, mean, value);
        actions
    }

    /// Stores a batch of observations (envs × obs_dim) with actions chosen elsewhere (a
    /// teacher's), and the learner's mean, log-prob (under the rollout's σ) and value there.
    pub fn follow(&mut self, learner: &LearnerState, obs: &[f32], actions: &[f32]) {
        let (mean, value) = evaluate(&learner.params, &learner.layout, obs, self.envs);
        self.store(learner.layout.act_dim, obs, actions, mean, value);
    }

    /// Appends one step: observations, actions, the learner's means and values, and the
    /// actions' log-probs under the rollout's σ.
    fn store(
        &mut self,
        act_dim: usize,
        obs: &[f32],
        actions: &[f32],
        mean: Vec<f32>,
        value: Vec<f32>,
    ) {
        for e in 0..self.envs {
            let r = e * act_dim..(e + 1) * act_dim;
            let lp = gaussian_log_prob(&actions[r.clone()], &mean[r], &self.std);
            self.log_probs.push(lp);
        }
        self.obs.extend_from_slice(obs);
        self.actions.extend_from_slice(actions);
        self.means.extend_from_slice(&mean);
        self.values.extend_from_slice(&value);
    }

    /// GAE(γ, λ) returns and normalised advantages of this rollout ([`compute_gae`]), its last
    /// observations valued `last_values`.
    pub fn gae(&self, last_values: &[f32], cfg: &PpoConfig) -> (Vec<f32>, Vec<f32>) {
        compute_gae(
            &self.rewards,
            &self.values,
            &self.dones,
            last_values,
            self.envs,
            cfg.gamma,
            cfg.lambda,
        )
    }

    /// Records the rewards and dones of the step just taken.
    pub fn record(&mut self, rewards: &[f64], dones: &[bool]) {
        self.rewards.extend(rewards.iter().map(|&r| r as f32));
        self.dones.extend_from_slice(dones);
        self.steps += 1;
    }
}

/// GAE(γ, λ) returns and normalised advantages (the reference's `compute_returns`: a done at
/// step t cuts the bootstrap from t + 1).
pub fn compute_gae(
    rewards: &[f32],
    values: &[f32],
    dones: &[bool],
    last_values: &[f32],
    envs: usize,
    gamma: f64,
    lambda: f64,
) -> (Vec<f32>, Vec<f32>) {
    let steps = rewards.len() / envs;
    let mut returns = vec![0.0f32; rewards.len()];
    let mut adv = vec![0.0f64; envs];
    for t in (0..steps).rev() {
        for e in 0..envs {
            let i = t * envs + e;
            let next_v = if t + 1 == steps {
                last_values[e]
            } else {
                values[i + envs]
            } as f64;
            let not_done = if dones[i] { 0.0 } else { 1.0 };
            let delta = rewards[i] as f64 + not_done * gamma * next_v - values[i] as f64;
            adv[e] = delta + not_done * gamma * lambda * adv[e];
            returns[i] = (adv[e] + values[i] as f64) as f32;
        }
    }
    let raw: Vec<f64> = returns
        .iter()
        .zip(values)
        .map(|(r, v)| (*r - *v) as f64)
        .collect();
    let n = raw.len() as f64;
    let mean = raw.iter().sum::<f64>() / n;
    let std = (raw.iter().map(|a| (a - mean).powi(2)).sum::<f64>() / n).sqrt();
    let advantages = raw
        .iter()
        .map(|a| ((a - mean) / (std + 1e-8)) as f32)
        .collect();
    (returns, advantages)
}

/// Statistics of one update (means over its minibatches).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct UpdateStats {
    /// Clipped surrogate loss (after a cloning update, [`crate::rl::imitation`], the action
    /// loss).
    pub surrogate_loss: f64,
    /// Clipped value loss.
    pub value_loss: f64,
    /// KL(old ‖ new) before each step.
    pub kl: f64,
    /// Global gradient norm before clipping.
    pub grad_norm: f64,
    /// Learning rate after the update.
    pub learning_rate: f64,
    /// Mean action std after the floor.
    pub mean_std: f64,
}

impl UpdateStats {
    /// These sums over `count` minibatches as their means, with the learner's learning rate and
    /// mean σ after the update.
    pub(crate) fn averaged(mut self, count: f64, learner: &LearnerState) -> Self {
        if count > 0.0 {
            self.surrogate_loss /= count;
            self.value_loss /= count;
            self.kl /= count;
            self.grad_norm /= count;
        }
        let std = action_std(&learner.params, &learner.layout);
        self.learning_rate = learner.learning_rate;
        self.mean_std = std.iter().map(|&s| s as f64).sum::<f64>() / std.len() as f64;
        self
    }
}

/// One minibatch, gathered from the rollout.
struct Minibatch {
    size: usize,
    obs: Vec<f32>,
    actions: Vec<f32>,
    means: Vec<f32>,
    log_probs: Vec<f32>,
    values: Vec<f32>,
    returns: Vec<f32>,
    advantages: Vec<f32>,
}

/// The PPO update on a full rollout; `last_values` are the critic's values of the observations
/// after the last step.
pub fn update(
    learner: &mut LearnerState,
    rollout: &Rollout,
    last_values: &[f32],
    cfg: &PpoConfig,
    rng: &mut Rng,
) -> UpdateStats {
    let (returns, advantages) = rollout.gae(last_values, cfg);
    let (od, ad) = (learner.layout.obs_dim, learner.layout.act_dim);
    let total = rollout.values.len();
    let mut stats = UpdateStats::default();
    let mut count = 0.0;
    for _ in 0..cfg.epochs {
        for idx in epoch_minibatches(total, cfg.minibatches, cfg.minibatch_order, rng) {
            let idx = idx.as_slice();
            let gather = |src: &[f32], w: usize| gather_rows(src, idx, w);
            let mb = Minibatch {
                size: idx.len(),
                obs: gather(&rollout.obs, od),
                actions: gather(&rollout.actions, ad),
                means: gather(&rollout.means, ad),
                log_probs: gather(&rollout.log_probs, 1),
                values: gather(&rollout.values, 1),
                returns: gather(&returns, 1),
                advantages: gather(&advantages, 1),
            };
            let g = minibatch_gradients(learner, &mb, &rollout.std, cfg);
            // Adaptive KL schedule, before the step (as the reference sets the group lr first).
            if let Some(target) = cfg.desired_kl {
                let [lo, hi] = cfg.learning_rate_bounds;
                if g.kl > target * 2.0 {
                    learner.learning_rate = (learner.learning_rate / 1.2).max(lo);
                } else if g.kl < target / 2.0 && g.kl > 0.0 {
                    learner.learning_rate = (learner.learning_rate * 1.2).min(hi);
                }
            }
            stats.surrogate_loss += g.surrogate_loss;
            stats.value_loss += g.value_loss;
            stats.kl += g.kl;
            let mut grads = g.grads;
            stats.grad_norm += clip_global_norm(&mut grads, cfg.max_grad_norm);
            adam_step(learner, &grads, cfg);
            count += 1.0;
        }
    }
    let so = learner.layout.std_offset;
    for s in &mut learner.params[so..so + ad] {
        *s = s.max(cfg.min_std as f32);
    }
    stats.averaged(count, learner)
}

/// The rows `idx` (each `w` wide) of the row-major `src`, in that order.
pub(crate) fn gather_rows(src: &[f32], idx: &[usize], w: usize) -> Vec<f32> {
    let mut out = Vec::with_capacity(idx.len() * w);
    for &i in idx {
        out.extend_from_slice(&src[i * w..(i + 1) * w]);
    }
    out
}

/// The transitions of one epoch in minibatches of `total / minibatches`, in `order` (a last
/// incomplete minibatch is dropped, as both reference generators do).
pub(crate) fn epoch_minibatches(
    total: usize,
    minibatches: usize,
    order: MinibatchOrder,
    rng: &mut Rng,
) -> Vec<Vec<usize>> {
    let order: Vec<usize> = match order {
        MinibatchOrder::InOrder => (0..total).collect(),
        MinibatchOrder::Shuffled => rng.permutation(total),
    };
    order
        .chunks_exact((total / minibatches).max(1))
        .map(<[usize]>::to_vec)
        .collect()
}

/// Scales `grads` so their global L2 norm is at most `max_norm` (PyTorch's `clip_grad_norm_`:
/// factor max_norm / (norm + 1e-6) when below 1). Returns the norm before clipping.
pub fn clip_global_norm(grads: &mut [f32], max_norm: f64) -> f64 {
    let norm = grads
        .iter()
        .map(|&g| (g as f64) * (g as f64))
        .sum::<f64>()
        .sqrt();
    let coef = max_norm / (norm + 1e-6);
    if coef < 1.0 {
        grads
            .iter_mut()
            .for_each(|g| *g = (*g as f64 * coef) as f32);
    }
    norm
}

/// One Adam step in PyTorch's form: p −= lr / (1 − β₁ᵗ) · m / (√v / √(1 − β₂ᵗ) + ε).
pub(crate) fn adam_step(learner: &mut LearnerState, grads: &[f32], cfg: &PpoConfig) {
    let [b1, b2] = cfg.adam_betas;
    let a = &mut learner.adam;
    a.t += 1;
    let bc1 = 1.0 - b1.powi(a.t as i32);
    let bc2 = 1.0 - b2.powi(a.t as i32);
    let step = learner.learning_rate / bc1;
    for (i, &g) in grads.iter().enumerate() {
        let g = g as f64;
        let m = b1 * a.m[i] as f64 + (1.0 - b1) * g;
        let v = b2 * a.v[i] as f64 + (1.0 - b2) * g * g;
        a.m[i] = m as f32;
        a.v[i] = v as f32;
        let denom = (v.sqrt() / bc2.sqrt()) + cfg.adam_eps;
        learner.params[i] = (learner.params[i] as f64 - step * m / denom) as f32;
    }
}

/// Gradients and losses of one minibatch.
struct MinibatchGradients {
    grads: Vec<f32>,
    surrogate_loss: f64,
    value_loss: f64,
    kl: f64,
}

/// LeakyReLU written as s·x + (1 − s)·relu(x): burn's own LeakyRelu backward takes a slow path
/// (measured in the design notes: 2.5 s against 1.7 s per reference-size update).
fn leaky_relu(x: Tensor<2>) -> Tensor<2> {
    let s = crate::rl::policy::LEAKY_SLOPE;
    x.clone().mul_scalar(s) + relu(x).mul_scalar(1.0 - s)
}

/// The MLP of `layers` (LeakyReLU between them, none after the last) on a batch `x`.
pub(crate) fn mlp(x: Tensor<2>, layers: &[(Tensor<2>, Tensor<1>)]) -> Tensor<2> {
    let mut h = x;
    for (i, (w, b)) in layers.iter().enumerate() {
        h = h.matmul(w.clone()) + b.clone().unsqueeze::<2>();
        if i + 1 < layers.len() {
            h = leaky_relu(h);
        }
    }
    h
}

/// The learner's networks as autodiff leaves: actor and critic layers (weight, bias) and σ.
pub(crate) struct NetworkLeaves {
    /// Actor layers.
    pub actor: Vec<(Tensor<2>, Tensor<1>)>,
    /// Critic layers.
    pub critic: Vec<(Tensor<2>, Tensor<1>)>,
    /// Action σ.
    pub std: Tensor<1>,
}

impl NetworkLeaves {
    /// The learner's parameters as tensors that record gradients, on `device`.
    pub fn new(learner: &LearnerState, device: &Device) -> Self {
        let l = &learner.layout;
        let p = &learner.params;
        let leaf = |ls: &LayerShape| {
            let w = Tensor::<2>::from_data(
                TensorData::new(
                    p[ls.offset..ls.bias_offset()].to_vec(),
                    [ls.inputs, ls.outputs],
                ),
                device,
            )
            .require_grad();
            let b = Tensor::<1>::from_data(
                TensorData::new(
                    p[ls.bias_offset()..ls.bias_offset() + ls.outputs].to_vec(),
                    [ls.outputs],
                ),
                device,
            )
            .require_grad();
            (w, b)
        };
        let std = Tensor::<1>::from_data(
            TensorData::new(
                p[l.std_offset..l.std_offset + l.act_dim].to_vec(),
                [l.act_dim],
            ),
            device,
        )
        .require_grad();
        Self {
            actor: l.actor.iter().map(leaf).collect(),
            critic: l.critic.iter().map(leaf).collect(),
            std,
        }
    }

    /// The gradients of `grads` on these leaves as one flat vector in the layout's order
    /// (zero where a leaf got none).
    pub fn flat_gradients(
        &self,
        layout: &PolicyLayout,
        grads: &burn::tensor::Gradients,
    ) -> Vec<f32> {
        let mut flat = vec![0.0f32; layout.len];
        let mut put = |offset: usize, g: Option<Vec<f32>>| {
            if let Some(g) = g {
                flat[offset..offset + g.len()].copy_from_slice(&g);
            }
        };
        let data1 =
            |t: Option<Tensor<1>>| t.map(|t| t.into_data().try_to_vec::<f32>().expect("f32"));
        let data2 =
            |t: Option<Tensor<2>>| t.map(|t| t.into_data().try_to_vec::<f32>().expect("f32"));
        for (ls, (w, b)) in layout
            .actor
            .iter()
            .zip(&self.actor)
            .chain(layout.critic.iter().zip(&self.critic))
        {
            put(ls.offset, data2(w.grad(grads)));
            put(ls.bias_offset(), data1(b.grad(grads)));
        }
        put(layout.std_offset, data1(self.std.grad(grads)));
        flat
    }
}

fn minibatch_gradients(
    learner: &LearnerState,
    mb: &Minibatch,
    old_std: &[f32],
    cfg: &PpoConfig,
) -> MinibatchGradients {
    let device = Device::flex().autodiff();
    let l = &learner.layout;
    let p = &learner.params;
    let leaves = NetworkLeaves::new(learner, &device);
    let (actor, critic, std) = (&leaves.actor, &leaves.critic, leaves.std.clone());
    let n = mb.size;
    let t2 =
        |v: &[f32], w: usize| Tensor::<2>::from_data(TensorData::new(v.to_vec(), [n, w]), &device);
    let obs = t2(&mb.obs, l.obs_dim);
    let actions = t2(&mb.actions, l.act_dim);

    let mu = mlp(obs.clone(), actor);
    let value = mlp(obs, critic);
    let std2 = std.clone().unsqueeze::<2>();
    let z = (actions - mu.clone()) / std2.clone();
    let half_log_2pi = 0.5 * (2.0 * std::f64::consts::PI).ln();
    let log_prob = (z.powf_scalar(2.0).mul_scalar(-0.5) - std2.clone().log())
        .sum_dim(1)
        .sub_scalar(half_log_2pi * l.act_dim as f64);
    let old_lp = t2(&mb.log_probs, 1);
    let adv = t2(&mb.advantages, 1);
    let ratio = (log_prob - old_lp).exp();
    let surrogate = adv.clone().neg() * ratio.clone();
    let surrogate_clipped = adv.neg() * ratio.clamp(1.0 - cfg.clip, 1.0 + cfg.clip);
    let surrogate_loss = surrogate.max_pair(surrogate_clipped).mean();

    let old_v = t2(&mb.values, 1);
    let returns = t2(&mb.returns, 1);
    let v_clipped = old_v.clone() + (value.clone() - old_v).clamp(-cfg.clip, cfg.clip);
    let value_loss = (value - returns.clone())
        .powf_scalar(2.0)
        .max_pair((v_clipped - returns).powf_scalar(2.0))
        .mean();
    // Entropy of the diagonal Gaussian: Σ (ln σ + ½ ln 2πe).
    let entropy = std
        .clone()
        .log()
        .sum()
        .add_scalar((half_log_2pi + 0.5) * l.act_dim as f64);
    let loss = surrogate_loss.clone() + value_loss.clone().mul_scalar(cfg.value_coef)
        - entropy.mul_scalar(cfg.entropy_coef);
    let flat = leaves.flat_gradients(l, &loss.backward());

    // KL(old ‖ new) per sample, summed over dimensions (the reference's formula).
    let mu_new: Vec<f32> = mu.into_data().try_to_vec().expect("f32");
    let std_new = &p[l.std_offset..l.std_offset + l.act_dim];
    let mut kl = 0.0f64;
    for i in 0..n {
        for k in 0..l.act_dim {
            let (s, so) = (std_new[k] as f64, old_std[k] as f64);
            let dm = mb.means[i * l.act_dim + k] as f64 - mu_new[i * l.act_dim + k] as f64;
            kl += (s / so + 1e-5).ln() + (so * so + dm * dm) / (2.0 * s * s) - 0.5;
        }
    }
    let scalar = |t: Tensor<1>| t.into_data().try_to_vec::<f32>().expect("f32")[0] as f64;
    MinibatchGradients {
        grads: flat,
        surrogate_loss: scalar(surrogate_loss),
        value_loss: scalar(value_loss),
        kl: kl / n as f64,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gae_matches_a_hand_computed_case() {
        // One env, three steps, γ = 0.5, λ = 0.5, rewards 1, 0, 2, values 0.5, 1, 0, last 4.
        let (ret, adv) = compute_gae(
            &[1.0, 0.0, 2.0],
            &[0.5, 1.0, 0.0],
            &[false, false, false],
            &[4.0],
            1,
            0.5,
            0.5,
        );
        // δ₂ = 2 + 0.5·4 − 0 = 4, A₂ = 4; δ₁ = 0 + 0.5·0 − 1 = −1, A₁ = −1 + 0.25·4 = 0;
        // δ₀ = 1 + 0.5·1 − 0.5 = 1, A₀ = 1 + 0.25·0 = 1. Returns = A + V.
        assert_eq!(ret, vec![1.5, 1.0, 4.0]);
        let mean = (1.0 + 0.0 + 4.0) / 3.0;
        let std = (((1.0f64 - mean).powi(2) + mean * mean + (4.0 - mean).powi(2)) / 3.0).sqrt();
        assert!((adv[0] as f64 - (1.0 - mean) / std).abs() < 1e-6);
        // A done at step 1 cuts the bootstrap: A₁ = r₁ − V₁ = −1.
        let (ret, _) = compute_gae(
            &[1.0, 0.0, 2.0],
            &[0.5, 1.0, 0.0],
            &[false, true, false],
            &[4.0],
            1,
            0.5,
            0.5,
        );
        assert_eq!(ret[1], 0.0);
    }

    #[test]
    fn global_norm_clip_scales_all_gradients_together() {
        let mut g = vec![3.0, 4.0];
        let n = clip_global_norm(&mut g, 0.5);
        assert!((n - 5.0).abs() < 1e-9);
        let after = (g[0] * g[0] + g[1] * g[1]).sqrt();
        assert!((after - 0.5).abs() < 1e-5);
        assert!((g[0] / g[1] - 0.75).abs() < 1e-6);
    }
}

#[cfg(test)]
mod gradient_tests {
    use super::*;

    fn tiny() -> (LearnerState, PpoConfig) {
        let cfg = PpoConfig {
            hidden: vec![4],
            ..PpoConfig::default()
        };
        let mut rng = Rng::new(9);
        (LearnerState::new(2, 1, &cfg, &mut rng), cfg)
    }

    /// A learner of 2 observations and 1 action (initialised and acting from `seed`) after one
    /// `update`, drawing from `update_rng`, on a 4-step rollout of 2 environments.
    fn updated_after_a_tiny_rollout(
        cfg: &PpoConfig,
        seed: u64,
        update_rng: &mut Rng,
    ) -> LearnerState {
        let mut rng = Rng::new(seed);
        let mut l = LearnerState::new(2, 1, cfg, &mut rng);
        let mut r = Rollout::new(2, action_std(&l.params, &l.layout).to_vec());
        for step in 0..4 {
            let x = step as f32 * 0.1;
            r.act(&l, &[x, 0.2, -0.3, x], &mut rng);
            r.record(&[step as f64, -1.0], &[false, false]);
        }
        update(&mut l, &r, &[0.0, 0.0], cfg, update_rng);
        l
    }

    fn batch(l: &LearnerState, action: f32, advantage: f32, log_prob_shift: f32) -> Minibatch {
        let obs = vec![0.3, -0.2];
        let (mean, value) = evaluate(&l.params, &l.layout, &obs, 1);
        let std = action_std(&l.params, &l.layout);
        Minibatch {
            size: 1,
            log_probs: vec![gaussian_log_prob(&[action], &mean, std) + log_prob_shift],
            obs,
            actions: vec![action],
            means: mean,
            values: value.clone(),
            returns: value,
            advantages: vec![advantage],
        }
    }

    #[test]
    fn burn_forward_equals_the_plain_rust_forward() {
        let (l, cfg) = tiny();
        let mb = batch(&l, 0.5, 1.0, 0.0);
        let g = minibatch_gradients(&l, &mb, action_std(&l.params, &l.layout), &cfg);
        // At ratio 1 with the stored mean, KL(old ‖ new) is 0 (up to the 1e-5 guard).
        assert!(g.kl.abs() < 1e-4, "kl {}", g.kl);
        // The surrogate at ratio 1 is −A.
        assert!(
            (g.surrogate_loss + 1.0).abs() < 1e-5,
            "{}",
            g.surrogate_loss
        );
    }

    #[test]
    fn the_clipped_objective_pushes_toward_good_actions_and_stops_past_the_clip() {
        let (l, cfg) = tiny();
        let out_bias = l.layout.actor.last().unwrap().bias_offset();
        let mean = evaluate(&l.params, &l.layout, &[0.3, -0.2], 1).0[0];
        // A positive advantage for an action above the mean: descending the loss raises the
        // mean, so the loss gradient on the output bias is negative.
        let g = minibatch_gradients(&l, &batch(&l, mean + 0.5, 1.0, 0.0), &[1.0], &cfg);
        assert!(g.grads[out_bias] < 0.0, "{}", g.grads[out_bias]);
        // A negative advantage: the opposite sign.
        let g = minibatch_gradients(&l, &batch(&l, mean + 0.5, -1.0, 0.0), &[1.0], &cfg);
        assert!(g.grads[out_bias] > 0.0);
        // Ratio already above 1 + ε with a positive advantage: clipped, no actor gradient.
        let g = minibatch_gradients(&l, &batch(&l, mean + 0.5, 1.0, -1.0), &[1.0], &cfg);
        assert_eq!(g.grads[out_bias], 0.0);
    }

    #[test]
    fn the_actor_output_gain_scales_only_the_last_actor_layer() {
        let reference = PpoConfig {
            hidden: vec![8, 8],
            ..PpoConfig::default()
        };
        let small = PpoConfig {
            actor_output_gain: 0.01,
            ..reference.clone()
        };
        let zero = PpoConfig {
            actor_output_gain: 0.0,
            ..reference.clone()
        };
        let a = LearnerState::new(5, 3, &reference, &mut Rng::new(4));
        let b = LearnerState::new(5, 3, &small, &mut Rng::new(4));
        let c = LearnerState::new(5, 3, &zero, &mut Rng::new(4));
        let last = *a.layout.actor.last().unwrap();
        for (k, (x, y)) in a.params.iter().zip(&b.params).enumerate() {
            if (last.offset..last.bias_offset()).contains(&k) {
                let want = x * (0.01 / std::f64::consts::SQRT_2) as f32;
                assert!((y - want).abs() < 1e-7, "parameter {k}: {y} vs {want}");
            } else {
                assert_eq!(x, y, "parameter {k} outside the output layer");
            }
        }
        // Gain 0: the untrained policy's mean is exactly 0 for any observation.
        let obs = [0.5, -1.0, 2.0, 0.1, -0.3];
        assert!(evaluate(&c.params, &c.layout, &obs, 1)
            .0
            .iter()
            .all(|&m| m == 0.0));
        assert!(evaluate(&a.params, &a.layout, &obs, 1)
            .0
            .iter()
            .any(|&m| m != 0.0));
    }

    #[test]
    fn the_std_is_floored_after_an_update() {
        let cfg = PpoConfig {
            hidden: vec![4],
            init_std: 0.05,
            minibatches: 1,
            epochs: 1,
            ..PpoConfig::default()
        };
        let mut rng = Rng::new(1);
        let mut l = LearnerState::new(2, 1, &cfg, &mut rng);
        let mut r = Rollout::new(2, action_std(&l.params, &l.layout).to_vec());
        for _ in 0..3 {
            let a = r.act(&l, &[0.1, 0.2, -0.3, 0.4], &mut rng);
            assert_eq!(a.len(), 2);
            r.record(&[1.0, -1.0], &[false, false]);
        }
        let stats = update(&mut l, &r, &[0.0, 0.0], &cfg, &mut rng);
        assert_eq!(action_std(&l.params, &l.layout), &[0.2]);
        assert!((stats.mean_std - 0.2).abs() < 1e-6);
        assert_eq!(l.adam.t, 1);
    }

    #[test]
    fn the_adaptive_rate_follows_the_kl_against_its_target_minibatch_by_minibatch() {
        // Two epochs of two minibatches: four steps of the schedule, each before its Adam step.
        let rate_after = |desired_kl: Option<f64>, hi: f64| {
            let cfg = PpoConfig {
                hidden: vec![4],
                minibatches: 2,
                epochs: 2,
                learning_rate: 5e-4,
                learning_rate_bounds: [1e-5, hi],
                desired_kl,
                ..PpoConfig::default()
            };
            // In-order minibatches (the default): the update draws nothing from its RNG.
            updated_after_a_tiny_rollout(&cfg, 5, &mut Rng::new(5)).learning_rate
        };
        let close = |a: f64, b: f64| (a - b).abs() < 1e-12 * b;
        // No target: the rate stays.
        assert_eq!(rate_after(None, 1e-2), 5e-4);
        // Every KL far below half the target: ×1.2 four times (5e-4 · 1.2⁴ = 1.0368e-3) ...
        assert!(close(rate_after(Some(5.0), 1e-2), 1.0368e-3));
        // ... up to the upper bound: 6e-4, 7.2e-4, then 8e-4 twice.
        assert!(close(rate_after(Some(5.0), 8e-4), 8e-4));
        // Every KL above twice the target (the KL's 1e-5 guard inside its log keeps it at least
        // ln(1 + 1e-5) > 0): ÷1.2 four times.
        assert!(close(rate_after(Some(1e-9), 1e-2), 5e-4 / 1.2f64.powi(4)));
    }

    #[test]
    fn in_order_minibatches_ignore_the_rng_and_shuffled_ones_follow_it() {
        let run = |order: MinibatchOrder, seed: u64| {
            let cfg = PpoConfig {
                hidden: vec![4],
                minibatches: 2,
                epochs: 2,
                minibatch_order: order,
                ..PpoConfig::default()
            };
            updated_after_a_tiny_rollout(&cfg, 7, &mut Rng::new(seed)).params
        };
        assert_eq!(
            run(MinibatchOrder::InOrder, 1),
            run(MinibatchOrder::InOrder, 2)
        );
        assert_ne!(
            run(MinibatchOrder::Shuffled, 1),
            run(MinibatchOrder::Shuffled, 2)
        );
        assert_ne!(
            run(MinibatchOrder::InOrder, 1),
            run(MinibatchOrder::Shuffled, 1)
        );
    }

    #[test]
    fn initial_sampling_std_stays_at_init_std_while_the_learned_std_moves() {
        for mode in [SamplingStd::Learned, SamplingStd::Initial] {
            let cfg = PpoConfig {
                hidden: vec![4],
                init_std: 1.0,
                min_std: 0.2,
                minibatches: 1,
                epochs: 2,
                sampling_std: mode,
                ..PpoConfig::default()
            };
            let mut rng = Rng::new(3);
            let mut l = LearnerState::new(2, 1, &cfg, &mut rng);
            let mut sampled = Vec::new();
            for it in 0..4 {
                let std = cfg.sampling_std(&l);
                sampled.push(std[0]);
                let mut r = Rollout::new(2, std);
                for step in 0..4 {
                    let x = (step + it) as f32 * 0.1;
                    let a = r.act(&l, &[x, 0.2, -0.3, x], &mut rng);
                    // Reward the actions near the mean: σ shrinks.
                    let means = evaluate(&l.params, &l.layout, &[x, 0.2, -0.3, x], 2).0;
                    let rewards: Vec<f64> = a
                        .iter()
                        .zip(&means)
                        .map(|(a, m)| -((a - m).abs() as f64))
                        .collect();
                    r.record(&rewards, &[false, false]);
                }
                update(&mut l, &r, &[0.0, 0.0], &cfg, &mut rng);
            }
            let learned = action_std(&l.params, &l.layout)[0];
            assert!(learned < 0.999, "{mode:?}: the learned σ moved ({learned})");
            match mode {
                SamplingStd::Initial => assert!(sampled.iter().all(|&s| s == 1.0), "{sampled:?}"),
                SamplingStd::Learned => assert!(sampled[3] < 1.0, "{sampled:?}"),
            }
        }
        // Configs without the setting read as the learned σ they were trained with.
        let mut json = serde_json::to_value(PpoConfig::default()).unwrap();
        json.as_object_mut().unwrap().remove("sampling_std");
        let old: PpoConfig = serde_json::from_value(json).unwrap();
        assert_eq!(old.sampling_std, SamplingStd::Learned);
    }

    #[test]
    fn configs_without_a_minibatch_order_read_as_shuffled_and_new_ones_are_in_order() {
        let mut json = serde_json::to_value(PpoConfig::default()).unwrap();
        assert_eq!(json["minibatch_order"], "in_order");
        json.as_object_mut().unwrap().remove("minibatch_order");
        let old: PpoConfig = serde_json::from_value(json).unwrap();
        assert_eq!(old.minibatch_order, MinibatchOrder::Shuffled);
    }
}
