//! Behaviour cloning: the actor's mean regressed onto a teacher's actions and the critic onto
//! the returns of the teacher's rollout, over the flat networks, minibatches, gradient clip and
//! Adam of PPO ([`crate::rl::ppo`], [`crate::rl::optimizer`]), so that PPO can continue from where the teacher left the
//! networks. Knows nothing about hands.

use crate::rl::network::{mlp, NetworkLeaves};
use crate::rl::optimizer::{adam_step, clip_global_norm, LearnerState};
use crate::rl::ppo::{epoch_minibatches, gather_rows, Rollout, UpdateStats};
use crate::rl::ppo_config::PpoConfig;
use crate::rng::Rng;
use burn::tensor::{Device, Tensor, TensorData};

/// One cloning update on a rollout whose actions are the teacher's ([`Rollout::follow`]):
/// `cfg.epochs` passes of `cfg.minibatches` minibatches (in `cfg.minibatch_order`), each an Adam
/// step at the learner's learning rate (not adapted) on the loss
/// `mean((μ(s) − a)²) + value_coef · mean((V(s) − R)²)`, with `R` the rollout's GAE(γ, λ)
/// returns bootstrapped from `last_values`, after the global gradient-norm clip. σ is left as
/// it is. The stats' `surrogate_loss` holds the action loss `mean((μ(s) − a)²)` (in units of
/// the action scale, squared), `kl` is 0.
pub fn imitation_update(
    learner: &mut LearnerState,
    rollout: &Rollout,
    last_values: &[f32],
    cfg: &PpoConfig,
    rng: &mut Rng,
) -> UpdateStats {
    let (returns, _) = rollout.gae(last_values, cfg);
    let (od, ad) = (learner.layout.obs_dim, learner.layout.act_dim);
    let total = rollout.values.len();
    let mut stats = UpdateStats::default();
    let mut count = 0.0;
    for _ in 0..cfg.epochs {
        for idx in epoch_minibatches(total, cfg.minibatches, cfg.minibatch_order, rng) {
            let (action_loss, value_loss, mut grads) = imitation_gradients(
                learner,
                &gather_rows(&rollout.obs, &idx, od),
                &gather_rows(&rollout.actions, &idx, ad),
                &gather_rows(&returns, &idx, 1),
                cfg.value_coef,
            );
            stats.surrogate_loss += action_loss;
            stats.value_loss += value_loss;
            stats.grad_norm += clip_global_norm(&mut grads, cfg.max_grad_norm);
            adam_step(learner, &grads, cfg);
            count += 1.0;
        }
    }
    stats.averaged(count, learner)
}

/// The action loss, value loss and flat gradient of the cloning loss on one minibatch.
fn imitation_gradients(
    learner: &LearnerState,
    obs: &[f32],
    actions: &[f32],
    returns: &[f32],
    value_coef: f64,
) -> (f64, f64, Vec<f32>) {
    let device = Device::flex().autodiff();
    let l = &learner.layout;
    let n = returns.len();
    let leaves = NetworkLeaves::new(learner, &device);
    let t2 =
        |v: &[f32], w: usize| Tensor::<2>::from_data(TensorData::new(v.to_vec(), [n, w]), &device);
    let obs = t2(obs, l.obs_dim);
    let action_loss = (mlp(obs.clone(), &leaves.actor) - t2(actions, l.act_dim))
        .powf_scalar(2.0)
        .mean();
    let value_loss = (mlp(obs, &leaves.critic) - t2(returns, 1))
        .powf_scalar(2.0)
        .mean();
    let loss = action_loss.clone() + value_loss.clone().mul_scalar(value_coef);
    let grads = leaves.flat_gradients(l, &loss.backward());
    let scalar = |t: Tensor<1>| f64::from(t.into_data().try_to_vec::<f32>().expect("f32")[0]);
    (scalar(action_loss), scalar(value_loss), grads)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rl::policy::{action_std, evaluate};

    /// A fixed teacher, a = (x₀ − x₁, 2·x₂), on a tiny fixed dataset: the action loss falls
    /// tenfold over the updates, the critic moves toward the returns, and σ stays where it was.
    #[test]
    fn cloning_fits_a_fixed_teacher_and_leaves_the_std_alone() {
        let cfg = PpoConfig {
            hidden: vec![16],
            minibatches: 2,
            epochs: 4,
            learning_rate: 3e-3,
            ..PpoConfig::default()
        };
        let mut rng = Rng::new(5);
        let mut learner = LearnerState::new(3, 2, &cfg, &mut rng);
        let std_before = action_std(&learner.params, &learner.layout).to_vec();
        let mut rollout = Rollout::new(4, std_before.clone());
        for step in 0..8 {
            let obs: Vec<f32> = (0..12)
                .map(|i| ((i * 7 + step * 3) % 11) as f32 / 11.0 - 0.5)
                .collect();
            let actions: Vec<f32> = obs
                .chunks(3)
                .flat_map(|x| [x[0] - x[1], 2.0 * x[2]])
                .collect();
            rollout.follow(&learner, &obs, &actions);
            rollout.record(&[1.0; 4], &[false; 4]);
        }
        let mse = |l: &LearnerState| {
            let (mean, _) = evaluate(&l.params, &l.layout, &rollout.obs, rollout.obs.len() / 3);
            mean.iter()
                .zip(&rollout.actions)
                .map(|(m, a)| f64::from((m - a).powi(2)))
                .sum::<f64>()
                / mean.len() as f64
        };
        let before = mse(&learner);
        let first = imitation_update(&mut learner, &rollout, &[0.0; 4], &cfg, &mut rng);
        for _ in 0..40 {
            imitation_update(&mut learner, &rollout, &[0.0; 4], &cfg, &mut rng);
        }
        let after = mse(&learner);
        assert!(after < before / 10.0, "action MSE {before} → {after}");
        let last = imitation_update(&mut learner, &rollout, &[0.0; 4], &cfg, &mut rng);
        assert!(last.surrogate_loss < first.surrogate_loss / 10.0);
        assert!(last.value_loss < first.value_loss, "{first:?} → {last:?}");
        assert_eq!(
            action_std(&learner.params, &learner.layout),
            &std_before[..]
        );
    }
}
