//! PPO as the reference implements it (`raisimGymTorch/algo/ppo/ppo.py`, `storage.py`), the
//! whole update in this file: rollout storage, GAE, advantage normalisation, the adaptive-KL
//! learning rate, the clipped surrogate and clipped value losses, the global gradient-norm
//! clip and the step, and the std floor. The hyper-parameters are in [`crate::rl::ppo_config`],
//! Adam and the learner's state in [`crate::rl::optimizer`], the networks as burn autodiff
//! tensors in [`crate::rl::network`]. Knows nothing about hands.

use crate::rl::network::{mlp, NetworkLeaves};
use crate::rl::optimizer::{adam_step, clip_global_norm, LearnerState};
use crate::rl::policy::{action_std, evaluate, gaussian_log_prob};
use crate::rl::ppo_config::{MinibatchOrder, PpoConfig};
use crate::rng::Rng;
use burn::tensor::{Device, Tensor, TensorData};
use serde::Serialize;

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

/// Gradients and losses of one minibatch.
struct MinibatchGradients {
    grads: Vec<f32>,
    surrogate_loss: f64,
    value_loss: f64,
    kl: f64,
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
#[path = "ppo_tests.rs"]
mod tests;
