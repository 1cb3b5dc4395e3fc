//! What an update changes — the flat parameters, Adam's moments, the learning rate — and the
//! step that changes them: PyTorch's Adam and its global gradient-norm clip.

use crate::rl::policy::PolicyLayout;
use crate::rl::ppo_config::PpoConfig;
use crate::rng::Rng;
use serde::{Deserialize, Serialize};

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
        if !(self.learning_rate.is_finite()
            && self.learning_rate > 0.0
            && self.learning_rate <= 1.0)
        {
            return Err(format!(
                "learning_rate = {}: expected a rate above 0 and at most 1",
                self.learning_rate
            ));
        }
        for (name, moments, least) in [
            ("m", &self.adam.m, f32::NEG_INFINITY),
            ("v", &self.adam.v, 0.0),
        ] {
            if let Some(i) = moments.iter().position(|x| !(x.is_finite() && *x >= least)) {
                return Err(format!(
                    "adam.{name}[{i}] = {}: expected a finite moment{}",
                    moments[i],
                    if least == 0.0 { " ≥ 0" } else { "" }
                ));
            }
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

#[cfg(test)]
mod tests {
    use super::*;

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
