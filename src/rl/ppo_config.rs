//! PPO's hyper-parameters, the reference's values as defaults (`cfg.yaml`, `ppo.py`), and how
//! older configs without the newer keys read.

use crate::rl::optimizer::LearnerState;
use crate::rl::policy::action_std;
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
        // What an update costs grows with the weights: bound them (16 × 4096 would be 0.5 G
        // weights, minutes per forward pass of one rollout).
        let weights: usize = self.hidden.windows(2).map(|w| w[0] * w[1]).sum::<usize>()
            + self.hidden[0] * 512
            + self.hidden[self.hidden.len() - 1] * 64;
        if weights > MAX_NETWORK_WEIGHTS {
            return Err(format!(
                "ppo.hidden {:?}: about {weights} weights per network, expected at most \
                 {MAX_NETWORK_WEIGHTS} (the reference's [128, 128] has about 0.1 M)",
                self.hidden
            ));
        }
        Ok(())
    }
}

/// Most weights one network (actor or critic) may have, counting a 512-value observation and a
/// 64-value output: 8 M (e.g. three hidden layers of 1,600).
pub const MAX_NETWORK_WEIGHTS: usize = 8_000_000;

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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn configs_without_a_minibatch_order_read_as_shuffled_and_new_ones_are_in_order() {
        let mut json = serde_json::to_value(PpoConfig::default()).unwrap();
        assert_eq!(json["minibatch_order"], "in_order");
        json.as_object_mut().unwrap().remove("minibatch_order");
        let old: PpoConfig = serde_json::from_value(json).unwrap();
        assert_eq!(old.minibatch_order, MinibatchOrder::Shuffled);
    }
}
