//! The PPO update's tests: GAE by hand, the burn forward against the plain one, the clipped
//! objective, the output gain, the std floor, the adaptive rate, minibatch order, sampling σ.

use super::*;
use crate::rl::ppo_config::SamplingStd;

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
fn updated_after_a_tiny_rollout(cfg: &PpoConfig, seed: u64, update_rng: &mut Rng) -> LearnerState {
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
