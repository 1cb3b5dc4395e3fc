//! N grasp environments stepped in parallel with rayon: one label per environment, each label
//! repeated `envs_per_label` times. Deterministic for a given seed whatever the thread count:
//! every environment owns its noise generator.

use crate::data::labels::GraspLabel;
use crate::data::mesh::{object_spec, MeshCollision};
use crate::env::config::GraspTaskConfig;
use crate::env::grasp_env::{Episode, GraspEnv, Phase, Start};
use crate::env::reward::RewardTerms;
use crate::env::ACTION_DIM;
use crate::rng::Xorshift;
use crate::sim::config::SimConfig;
use crate::sim::hand_model::HandModel;
use crate::sim::world::{HandWorld, SimError};
use rayon::prelude::*;
use std::path::Path;

/// The vectorised environments.
pub struct VecEnv {
    envs: Vec<GraspEnv>,
    pool: rayon::ThreadPool,
    /// Episodes reset because the simulation became non-finite, since creation.
    pub nan_resets: usize,
}

/// The result of one vectorised step.
#[derive(Clone, Debug, Default)]
pub struct VecStep {
    /// Reward per environment.
    pub rewards: Vec<f64>,
    /// Per environment: the episode ended early, restarted after a non-finite state (an
    /// episode's last step is not marked: its return is bootstrapped).
    pub dones: Vec<bool>,
    /// Per environment: the phase the step was taken in.
    pub phases: Vec<Phase>,
    /// The observations after the step, row-major (N × [`VecEnv::observation_dim`]).
    pub observations: Vec<f32>,
    /// Per environment: the reward terms.
    pub terms: Vec<RewardTerms>,
    /// Per environment: the motion reward (0 outside the motion phase).
    pub motion_rewards: Vec<f64>,
}

impl VecEnv {
    /// Builds `labels.len() × envs_per_label` environments; meshes are read from `data_dir`.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        model: &HandModel,
        sim: &SimConfig,
        task: &GraspTaskConfig,
        labels: &[GraspLabel],
        envs_per_label: usize,
        data_dir: Option<&Path>,
        mesh_collision: MeshCollision,
        threads: usize,
        seed: u64,
    ) -> anyhow::Result<Self> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads.max(1))
            .build()?;
        let mut jobs = Vec::new();
        for l in labels {
            let spec = object_spec(&l.object, data_dir, mesh_collision, sim.object_inertia)
                .map_err(|e| anyhow::anyhow!("{}: {}", e.file, e.message))?;
            for _ in 0..envs_per_label {
                jobs.push((l.clone(), spec.clone()));
            }
        }
        let limits = model.dof_limits();
        let envs = pool.install(|| {
            jobs.into_par_iter()
                .enumerate()
                .map(|(i, (label, spec))| {
                    let world = HandWorld::new(model, sim.clone())?;
                    let rng =
                        Xorshift::new(seed.wrapping_mul(0x9E37_79B9).wrapping_add(1 + i as u64));
                    GraspEnv::new(world, label, &spec, task.clone(), limits.clone(), rng)
                })
                .collect::<Result<Vec<_>, SimError>>()
        })?;
        Ok(Self {
            envs,
            pool,
            nan_resets: 0,
        })
    }

    /// Number of environments.
    pub fn len(&self) -> usize {
        self.envs.len()
    }

    /// Whether there are no environments.
    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }

    /// Observation length.
    pub fn observation_dim(&self) -> usize {
        self.envs.first().map_or(0, |e| e.observation_dim())
    }

    /// Observation length of the learned motion controller.
    pub fn motion_observation_dim(&self) -> usize {
        self.envs.first().map_or(0, |e| e.motion_observation_dim())
    }

    /// The environments.
    pub fn envs(&self) -> &[GraspEnv] {
        &self.envs
    }

    /// The per-environment generators (saved in checkpoints).
    pub fn rng_states(&self) -> Vec<Xorshift> {
        self.envs.iter().map(GraspEnv::rng_state).collect()
    }

    /// Restores the generators saved by [`Self::rng_states`].
    pub fn set_rng_states(&mut self, states: Vec<Xorshift>) -> anyhow::Result<()> {
        anyhow::ensure!(
            states.len() == self.envs.len(),
            "checkpoint has {} environment generators, this run {}",
            states.len(),
            self.envs.len()
        );
        for (e, r) in self.envs.iter_mut().zip(states) {
            e.set_rng_state(r);
        }
        Ok(())
    }

    /// Starts an episode in every environment from `start`, of kind `episode(i)` for
    /// environment i, and returns the observations (N × [`Self::observation_dim`]).
    pub fn reset(
        &mut self,
        start: Start,
        episode: impl Fn(usize) -> Episode + Sync,
    ) -> Result<Vec<f32>, SimError> {
        let envs = &mut self.envs;
        self.pool.install(|| {
            envs.par_iter_mut()
                .enumerate()
                .try_for_each(|(i, e)| e.reset(start, episode(i)))
        })?;
        let mut obs = Vec::new();
        self.observe(&mut obs);
        Ok(obs)
    }

    /// Control steps of the current episode (every environment's kind has the same length).
    pub fn episode_steps(&self) -> usize {
        self.envs
            .first()
            .map_or(0, |e| e.episode().steps(e.config()))
    }

    /// The phase the step of index `k` (0-based) of the current episode is taken in, by the
    /// schedule of its kind (shared by every environment; one restarted after a non-finite
    /// state may lag behind it).
    pub fn phase_at(&self, k: usize) -> Phase {
        self.envs
            .first()
            .map_or(Phase::Grasp, |e| e.episode().phase_at(k, e.config()))
    }

    /// Writes all observations, row-major (N × observation_dim).
    pub fn observe(&self, out: &mut Vec<f32>) {
        self.observe_rows(self.observation_dim(), out, GraspEnv::observe);
    }

    /// Writes the learned motion controller's observations, row-major.
    pub fn observe_motion(&self, out: &mut Vec<f32>) {
        self.observe_rows(self.motion_observation_dim(), out, GraspEnv::observe_motion);
    }

    fn observe_rows(
        &self,
        dim: usize,
        out: &mut Vec<f32>,
        write: impl Fn(&GraspEnv, &mut Vec<f32>) + Sync,
    ) {
        out.resize(self.envs.len() * dim, 0.0);
        let envs = &self.envs;
        self.pool.install(|| {
            out.par_chunks_mut(dim)
                .zip(envs.par_iter())
                .for_each_init(Vec::new, |buf, (row, e)| {
                    write(e, buf);
                    row.copy_from_slice(buf);
                })
        });
    }

    /// Every environment's scripted-expert action, row-major (N × 51).
    pub fn expert_actions(&self) -> Vec<f32> {
        self.envs.iter().flat_map(GraspEnv::expert_action).collect()
    }

    /// Steps every environment with its action row (N × 51); the outcome carries the
    /// observations after the step.
    pub fn step(&mut self, actions: &[f32]) -> Result<VecStep, SimError> {
        // Never 0 where there are environments; `max` keeps an empty set's chunking valid.
        let dim = self.observation_dim().max(1);
        let mut observations = vec![0.0; self.envs.len() * dim];
        let envs = &mut self.envs;
        let outcomes = self.pool.install(|| {
            envs.par_iter_mut()
                .zip(actions.par_chunks(ACTION_DIM))
                .zip(observations.par_chunks_mut(dim))
                .map_init(Vec::new, |buf, ((e, a), row)| {
                    let o = e.step(a)?;
                    e.observe(buf);
                    row.copy_from_slice(buf);
                    Ok(o)
                })
                .collect::<Result<Vec<_>, SimError>>()
        })?;
        let mut out = VecStep {
            observations,
            ..Default::default()
        };
        for o in outcomes {
            self.nan_resets += usize::from(o.reset_after_nan);
            out.rewards.push(o.reward.total);
            out.dones.push(o.reset_after_nan);
            out.phases.push(o.phase);
            out.terms.push(o.reward);
            out.motion_rewards.push(o.motion_reward);
        }
        Ok(out)
    }
}
