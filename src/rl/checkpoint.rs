//! What a training run writes: the policy alone (small, committed for pretrained policies) and
//! full checkpoints (policy + optimiser + generators, for bit-for-bit resume). JSON, written
//! atomically (temporary file, then rename), with the parameter and moment vectors packed as
//! base64 ([`crate::io::packed_f32`]; files with plain number arrays still read).

use crate::rl::normalizer::ObsNormalizer;
use crate::rl::optimizer::LearnerState;
use crate::rl::policy::{evaluate, PolicyLayout};
use crate::rng::Rng;
use serde::{Deserialize, Serialize};

/// A trained policy: the networks, their std, and the observation statistics if used.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PolicySnapshot {
    /// Parameter layout.
    pub layout: PolicyLayout,
    /// Flat parameters (actor, critic, std).
    #[serde(with = "crate::io::packed_f32")]
    pub params: Vec<f32>,
    /// Observation normaliser (None: raw observations, the reference's default).
    pub normalizer: Option<ObsNormalizer>,
}

impl PolicySnapshot {
    /// Checks a loaded policy: layout and parameters ([`PolicyLayout::validate`]) and a
    /// normaliser, if any, of the observation length.
    pub fn validate(&self) -> Result<(), String> {
        self.layout.validate(&self.params)?;
        if let Some(n) = &self.normalizer {
            if n.mean.len() != self.layout.obs_dim || n.var.len() != self.layout.obs_dim {
                return Err(format!(
                    "the observation normaliser has {} means and {} variances for {} observations",
                    n.mean.len(),
                    n.var.len(),
                    self.layout.obs_dim
                ));
            }
            n.validate()?;
        }
        Ok(())
    }

    /// Deterministic actions (the Gaussian mean) for a batch of raw observations.
    pub fn act_mean(&self, obs: &[f32], batch: usize) -> Vec<f32> {
        let mut o = obs.to_vec();
        if let Some(n) = &self.normalizer {
            n.apply(&mut o);
        }
        evaluate(&self.params, &self.layout, &o, batch).0
    }
}

/// A full training checkpoint.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Checkpoint<E> {
    /// Iterations completed.
    pub iteration: usize,
    /// Networks, optimiser, learning rate.
    pub learner: LearnerState,
    /// Observation normaliser.
    pub normalizer: Option<ObsNormalizer>,
    /// The learner's generator (action noise, shuffling).
    pub rng: Rng,
    /// The environments' generators (reset noise), opaque here.
    pub env_rngs: E,
    /// Environment steps taken so far.
    pub env_steps: u64,
}

impl<E> Checkpoint<E> {
    /// The policy part.
    pub fn policy(&self) -> PolicySnapshot {
        PolicySnapshot {
            layout: self.learner.layout.clone(),
            params: self.learner.params.clone(),
            normalizer: self.normalizer.clone(),
        }
    }
}
