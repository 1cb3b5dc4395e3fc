//! The one episode loop. Training, the stability test, motion evaluation and `generate` all run
//! their episodes through [`run_episodes`]: every environment of a [`VecEnv`] from one reset to
//! the last step of its episode's schedule, an [`Agent`] choosing the actions from the
//! observations and seeing each step's outcome. What differs between them is the agent.

use crate::env::grasp_env::{Episode, Phase, Start};
use crate::env::vec_env::{VecEnv, VecStep};
use crate::env::ACTION_DIM;
use crate::sim::world::SimError;

/// Wrist actions of each row: the base's translation and rotation.
pub const WRIST_ACTIONS: usize = 6;

/// What acts in an episode, and watches it.
pub trait Agent {
    /// After the reset, before the first step (the start state is in `venv`).
    fn started(&mut self, _venv: &VecEnv) {}

    /// The actions (N × 51, row-major, in units of the action scale) of the step of index `k`
    /// (0-based), given the observations `observations` (N × observation length).
    fn act(&mut self, venv: &VecEnv, observations: &[f32], k: usize) -> Vec<f32>;

    /// After the step of index `k`, with its outcome (`venv` holds the state after it).
    fn stepped(&mut self, _venv: &VecEnv, _outcome: &VecStep, _k: usize) {}
}

/// Runs one episode in every environment of `venv`: resets them from `start` (environment i
/// with kind `episode(i)`; all kinds of one call must have the same length), then steps them
/// through the episode's schedule with `agent`'s actions (which see each step's outcome).
pub fn run_episodes(
    venv: &mut VecEnv,
    start: Start,
    episode: impl Fn(usize) -> Episode + Sync,
    agent: &mut impl Agent,
) -> Result<(), SimError> {
    let initial = venv.reset(start, episode)?;
    agent.started(venv);
    let mut last: Option<VecStep> = None;
    for k in 0..venv.episode_steps() {
        let observations = last.as_ref().map_or(&initial, |o| &o.observations);
        let actions = agent.act(venv, observations, k);
        if let Some(i) = actions.iter().position(|a| !a.is_finite()) {
            return Err(SimError::NonFiniteInput {
                what: "action of the policy (its weights, observation normaliser or action scale \
                       task.*_action_std are at fault)",
                index: i,
                value: f64::from(actions[i]),
            });
        }
        let outcome = venv.step(&actions)?;
        agent.stepped(venv, &outcome, k);
        last = Some(outcome);
    }
    Ok(())
}

/// In the motion phase (the step of index `k` of `venv`'s schedule), the wrist actions of
/// every row of `actions` (N × 51) are replaced by `wrist`'s (N × 6), which it computes from
/// the motion observations (φ and the target features): a learned ψ beside a grasp controller.
/// Returns whether it did.
pub fn wrist_takes_over(
    venv: &VecEnv,
    k: usize,
    actions: &mut [f32],
    wrist: impl FnOnce(&mut Vec<f32>) -> Vec<f32>,
) -> bool {
    if venv.phase_at(k) != Phase::Motion {
        return false;
    }
    let mut motion_obs = Vec::new();
    venv.observe_motion(&mut motion_obs);
    let w = wrist(&mut motion_obs);
    for (row, w) in actions.chunks_mut(ACTION_DIM).zip(w.chunks(WRIST_ACTIONS)) {
        row[..WRIST_ACTIONS].copy_from_slice(w);
    }
    true
}
