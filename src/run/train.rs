//! The training loop of `train-grasp` and `train-motion`, one PPO iteration at a time:
//! [`Trainer::iterate`] collects a rollout of every environment's episode, updates the
//! learner, runs the stability test when due and writes the metrics and the checkpoint.
//!
//! The learner's role follows `task.motion.controller`: the grasp policy (51 actions; with a
//! motion phase driven by ψ, or by the grasp policy itself for Flat-RL), or a learned ψ (6 wrist
//! actions) acting beside a frozen grasp policy.

use crate::data::labels::GraspLabel;
use crate::data::perturb::{perturb_label, LabelPerturbation};
use crate::env::config::{MotionController, UnseenLabels};
use crate::env::driver::{run_episodes, wrist_takes_over, Agent};
use crate::env::grasp_env::{self, Episode};
use crate::env::reward::RewardTerms;
use crate::env::vec_env::{VecEnv, VecStep};
use crate::env::ACTION_DIM;
use crate::eval::grasp_test::{GraspTestTotals, StabilityProtocol};
use crate::eval::runner::{grasp_stability, Controller};
use crate::io::json::write_json_atomic;
use crate::rl::checkpoint::{Checkpoint, PolicySnapshot};
use crate::rl::imitation::imitation_update;
use crate::rl::normalizer::ObsNormalizer;
use crate::rl::optimizer::LearnerState;
use crate::rl::policy::evaluate;
use crate::rl::ppo::{update, Rollout};
use crate::rl::ppo_config::PpoConfig;
use crate::rng::{Rng, Xorshift};
use crate::run::config::{mesh_collision, TrainConfig};
use crate::run::labels::load_labels;
use crate::run::metrics::{truncate_csv, IterationMetrics};
use crate::run::policy::{load_policy, MOTION_POLICY_FILE};
use crate::run::run_dir::{newest_checkpoint, RunInputs, RunLock};
use crate::run::search::{
    fit_base_controller, fit_label_controllers_and_collider, pick_unseen_controller,
};
use crate::run::tensorboard::EventWriter;
use crate::sim::hand_model::HandModel;
use crate::sim::kinematics::Kinematics;
use anyhow::Context;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Wrist actions of a learned ψ (translation and rotation).
const WRIST_ACTIONS: usize = 6;

/// How a run starts: fresh (optionally from a policy's networks) or from its newest checkpoint.
#[derive(Clone, Debug)]
pub enum Start {
    /// A fresh learner; `from` names a policy whose networks, std and observation statistics
    /// it starts from (for a learned ψ: the frozen grasp policy).
    Fresh {
        /// Policy to start from (a run or policy directory, or a policy/checkpoint file).
        from: Option<PathBuf>,
    },
    /// Continue from the newest usable checkpoint of the run directory.
    Resume,
}

/// Which policy the learner is.
enum Role {
    /// The grasp policy (all 51 actions).
    Grasp,
    /// A learned ψ: 6 wrist actions in the motion phase, beside this frozen grasp policy.
    Wrist(PolicySnapshot),
}

/// A training run in progress.
pub struct Trainer {
    /// This process's right to write the run directory, held for the run's life.
    _lock: RunLock,
    cfg: TrainConfig,
    dir: PathBuf,
    venv: VecEnv,
    role: Role,
    learner: LearnerState,
    normalizer: Option<ObsNormalizer>,
    rng: Rng,
    protocol: StabilityProtocol,
    events: EventWriter,
    labels: usize,
    iteration: usize,
    env_steps: u64,
}

/// What one iteration's rollout gathered besides the rollout itself.
struct Collected {
    rollout: Rollout,
    metrics: IterationMetrics,
    collect_s: f64,
}

/// Memory one training environment takes (bytes, estimated): its world (measured about
/// 190 KiB for the MANO hand and one object) and its share of a rollout of `steps` steps
/// (observations of at most 512 values, actions, means and log-probabilities as f32, the
/// rollout and the update's minibatch and autodiff copies: about three of each).
fn env_bytes(steps: usize) -> f64 {
    const WORLD_BYTES: f64 = 192.0 * 1024.0;
    let per_step = (512 + 4 * crate::env::ACTION_DIM + 8) as f64 * 4.0 * 3.0;
    WORLD_BYTES + steps as f64 * per_step
}

impl Trainer {
    /// Opens the run in `dir` (created by [`crate::run::run_dir::create_run_dir`] for a fresh
    /// run), which `lock` holds for this process, with `cfg` and `inputs`, its environments on
    /// `threads` threads. A fresh run writes its start as checkpoint `iter_00000.json`.
    pub fn open(
        dir: &Path,
        lock: RunLock,
        cfg: TrainConfig,
        inputs: &RunInputs,
        threads: usize,
        start: Start,
    ) -> anyhow::Result<Self> {
        let data_dir = inputs.data.clone().or_else(crate::data::default_data_dir);
        let labels = load_labels(&inputs.labels, inputs.object, inputs.objects.as_deref())?;
        let envs = labels.len() as f64 * cfg.envs_per_label as f64;
        crate::memory::ensure_fits(
            &format!(
                "{} labels × envs_per_label {} = {envs} environments",
                labels.len(),
                cfg.envs_per_label
            ),
            envs * env_bytes(cfg.task.episode_steps()),
        )?;
        let mut cfg = cfg;
        let mut search_env_steps = 0;
        if matches!(start, Start::Fresh { .. }) && cfg.base_search.generations > 0 {
            let (search, data) = (cfg.base_search.clone(), data_dir.as_deref());
            let mut log = |line: &str| eprintln!("{line}");
            search_env_steps = if search.per_label {
                let (fit, collider) = fit_label_controllers_and_collider(
                    &cfg, &labels, data, threads, &search, &mut log,
                )?;
                eprintln!(
                    "base search: {}/{} labels held by their own controller ({collider} colliders), {:.2} M env steps, {:.0} s",
                    fit.held,
                    labels.len(),
                    fit.env_steps as f64 * 1e-6,
                    fit.seconds
                );
                cfg.mesh_collision = collider;
                let mut env_steps = fit.env_steps;
                if let Some(r) = &mut cfg.task.base_residual {
                    r.per_label = fit.per_label;
                }
                if search.pick_unseen {
                    let pick = pick_unseen_controller(&cfg, &labels, data, threads)?;
                    eprintln!(
                        "unseen labels: {} holds {}/{} training labels as one controller for \
                         all (the configured one {}), {:.2} M env steps, {:.0} s",
                        pick.from_label
                            .map_or("the configured controller".to_string(), |k| {
                                format!("label {k}'s controller")
                            }),
                        pick.held,
                        labels.len(),
                        pick.configured_held,
                        pick.env_steps as f64 * 1e-6,
                        pick.seconds
                    );
                    if let Some(r) = &mut cfg.task.base_residual {
                        r.unseen = UnseenLabels::Controller(pick.controller);
                    }
                    env_steps += pick.env_steps;
                }
                env_steps
            } else {
                let fit = fit_base_controller(&cfg, &labels, data, threads, &search, &mut log)?;
                if let Some(r) = &mut cfg.task.base_residual {
                    r.base = fit.controller;
                }
                fit.env_steps
            };
            // The run's config is the fitted one: evaluation and a resume use its bases.
            write_json_atomic(&dir.join("config.json"), &cfg)?;
        }
        let (env_labels, envs_per_label) = match &cfg.label_perturbation {
            Some(p) => (
                perturbed_copies(&labels, p, cfg.envs_per_label, cfg.seed),
                1,
            ),
            None => (labels.clone(), cfg.envs_per_label),
        };
        let mut venv = VecEnv::new(
            &HandModel::builtin_mano(),
            &cfg.sim,
            &cfg.task,
            &env_labels,
            envs_per_label,
            data_dir.as_deref(),
            mesh_collision(&cfg.mesh_collision)?,
            threads,
            cfg.seed,
        )?;
        let role = Self::role(dir, &cfg, &venv, &start)?;
        let (obs_dim, act_dim) = match role {
            Role::Grasp => (venv.observation_dim(), ACTION_DIM),
            Role::Wrist(_) => (venv.motion_observation_dim(), WRIST_ACTIONS),
        };
        let learner = match &start {
            Start::Resume => resume_learner(dir, &cfg, &mut venv, obs_dim, act_dim)?,
            Start::Fresh { from } => {
                let from = from.as_deref().filter(|_| matches!(role, Role::Grasp));
                let mut l = fresh_learner(&cfg, obs_dim, act_dim, from)?;
                // The search's episodes count toward the run's steps.
                l.env_steps = search_env_steps;
                l
            }
        };
        truncate_csv(&dir.join("metrics.csv"), learner.iteration)?;
        let trainer = Self {
            _lock: lock,
            protocol: cfg.stability_protocol()?,
            events: EventWriter::open(&dir.join("events"), learner.iteration)?,
            cfg,
            dir: dir.to_path_buf(),
            venv,
            role,
            learner: learner.state,
            normalizer: learner.normalizer,
            rng: learner.rng,
            labels: labels.len(),
            iteration: learner.iteration,
            env_steps: learner.env_steps,
        };
        if matches!(start, Start::Fresh { .. }) {
            // The start is a candidate too: `pick-checkpoint --best` weighs it against the
            // trained checkpoints (a warm start may hold more than what training made of it).
            trainer.checkpoint()?;
        }
        Ok(trainer)
    }

    /// The learner's role; for a learned ψ the frozen grasp policy is read (from `--from`, or
    /// the run's own `policy.json` when resuming) and kept as the run's `policy.json`.
    fn role(dir: &Path, cfg: &TrainConfig, venv: &VecEnv, start: &Start) -> anyhow::Result<Role> {
        if cfg.task.motion.controller != MotionController::Learned {
            return Ok(Role::Grasp);
        }
        anyhow::ensure!(
            cfg.imitation.iterations == 0,
            "imitation.iterations: the scripted expert acts for the grasp policy; a learned ψ \
             (task.motion.controller = learned) has no expert to clone, expected 0"
        );
        anyhow::ensure!(
            cfg.task.motion.steps > 0,
            "task.motion.controller = learned needs a motion phase (task.motion.steps > 0)"
        );
        let path = match start {
            Start::Resume => dir.to_path_buf(),
            Start::Fresh { from } => from.clone().ok_or_else(|| {
                anyhow::anyhow!(
                    "task.motion.controller = learned: give the grasp policy with --from"
                )
            })?,
        };
        let (p, _) = load_policy(&path)?;
        anyhow::ensure!(
            p.layout.obs_dim == venv.observation_dim(),
            "{}: the grasp policy observes {} values, this task {}",
            path.display(),
            p.layout.obs_dim,
            venv.observation_dim()
        );
        write_json_atomic(&dir.join("policy.json"), &p)?;
        Ok(Role::Wrist(p))
    }

    /// The run's config.
    pub fn config(&self) -> &TrainConfig {
        &self.cfg
    }

    /// Number of labels trained on.
    pub fn labels(&self) -> usize {
        self.labels
    }

    /// Number of environments.
    pub fn envs(&self) -> usize {
        self.venv.len()
    }

    /// Iterations completed.
    pub fn iteration(&self) -> usize {
        self.iteration
    }

    /// Whether the configured number of iterations is done.
    pub fn done(&self) -> bool {
        self.iteration >= self.cfg.iterations
    }

    /// One PPO iteration: collect, update, evaluate (when due), log and checkpoint (when due).
    pub fn iterate(&mut self) -> anyhow::Result<IterationMetrics> {
        let Collected {
            rollout,
            mut metrics,
            collect_s,
        } = self.collect()?;
        let total = (self.cfg.task.episode_steps() * self.venv.len()) as f64;
        metrics.env_steps_per_s = total / collect_s;
        self.env_steps += total as u64;
        metrics.env_steps = self.env_steps;
        self.update(&rollout, &mut metrics);
        // A diverged update is stopped here, before it is checkpointed, naming what sized it.
        if let Some(i) = self.learner.params.iter().position(|p| !p.is_finite()) {
            anyhow::bail!(
                "iteration {}: the update made network parameter {i} non-finite (learning rate {}, \
                 ppo.max_grad_norm {}): the run diverged; its last checkpoint is intact, resume it \
                 with a smaller ppo.learning_rate",
                self.iteration + 1,
                self.learner.learning_rate,
                self.cfg.ppo.max_grad_norm
            );
        }
        self.iteration += 1;
        metrics.test_success = self.evaluate()?;
        metrics.append_csv(&self.dir.join("metrics.csv"))?;
        self.events.scalars(self.iteration, &metrics.scalars())?;
        if self
            .iteration
            .is_multiple_of(self.cfg.checkpoint_every.max(1))
            || self.done()
        {
            self.checkpoint()?;
        }
        Ok(metrics)
    }

    /// Every environment's episode under the sampling policy: the rollout, the reward terms'
    /// means and the motion errors at the episode's end.
    fn collect(&mut self) -> anyhow::Result<Collected> {
        let t0 = Instant::now();
        let n_envs = self.venv.len();
        let imitating = self.imitating();
        let mut agent = Sampler {
            role: &self.role,
            learner: &self.learner,
            normalizer: &mut self.normalizer,
            rng: &mut self.rng,
            imitating,
            grasp_steps: self.cfg.task.grasp_steps,
            rollout: Rollout::new(n_envs, self.cfg.ppo.sampling_std(&self.learner)),
            learner_acted: false,
            sums: RewardTerms::default(),
            learner_reward: 0.0,
            contact_ratio_end_of_grasp: 0.0,
        };
        let nan_before = self.venv.nan_resets;
        let start = grasp_env::Start::Curriculum {
            label_share: self.cfg.curriculum.share_at(self.iteration + 1),
        };
        run_episodes(&mut self.venv, start, |_| Episode::Training, &mut agent)?;
        let total = (self.cfg.task.episode_steps() * n_envs) as f64;
        let mut metrics = IterationMetrics {
            iteration: self.iteration + 1,
            mean_reward: agent.learner_reward / total,
            terms: agent.sums.divided_by(total),
            contact_ratio_end_of_grasp: agent.contact_ratio_end_of_grasp,
            ..Default::default()
        };
        let rollout = agent.rollout;
        (metrics.motion_mpe_m, metrics.motion_geodesic_rad) = self.motion_errors();
        metrics.nan_resets = self.venv.nan_resets - nan_before;
        Ok(Collected {
            rollout,
            metrics,
            collect_s: t0.elapsed().as_secs_f64(),
        })
    }

    /// Mean position (m) and geodesic (rad) error of the objects to their motion targets
    /// (NaN without a motion phase).
    fn motion_errors(&self) -> (f64, f64) {
        if self.cfg.task.motion.steps == 0 {
            return (f64::NAN, f64::NAN);
        }
        let errors: Vec<(f64, f64)> = self.venv.envs().iter().map(|e| e.motion_error()).collect();
        let n = errors.len().max(1) as f64;
        (
            errors.iter().map(|e| e.0).sum::<f64>() / n,
            errors.iter().map(|e| e.1).sum::<f64>() / n,
        )
    }

    /// The PPO update on `rollout`, bootstrapped from the value of the final observation.
    fn update(&mut self, rollout: &Rollout, metrics: &mut IterationMetrics) {
        let mut obs = Vec::new();
        match self.role {
            Role::Wrist(_) => self.venv.observe_motion(&mut obs),
            Role::Grasp => self.venv.observe(&mut obs),
        }
        if let Some(n) = &self.normalizer {
            n.apply(&mut obs);
        }
        let last_values = evaluate(
            &self.learner.params,
            &self.learner.layout,
            &obs,
            self.venv.len(),
        )
        .1;
        let t = Instant::now();
        let stats = if self.imitating() {
            let cloning = PpoConfig {
                epochs: self.cfg.imitation.epochs,
                ..self.cfg.ppo.clone()
            };
            imitation_update(
                &mut self.learner,
                rollout,
                &last_values,
                &cloning,
                &mut self.rng,
            )
        } else {
            update(
                &mut self.learner,
                rollout,
                &last_values,
                &self.cfg.ppo,
                &mut self.rng,
            )
        };
        metrics.update_s = t.elapsed().as_secs_f64();
        metrics.update = stats;
    }

    /// Whether the current iteration clones the scripted expert (the first
    /// `imitation.iterations` of a grasp run) instead of running PPO.
    fn imitating(&self) -> bool {
        matches!(self.role, Role::Grasp) && self.iteration < self.cfg.imitation.iterations
    }

    /// The learner as a policy.
    fn policy(&self) -> PolicySnapshot {
        PolicySnapshot {
            layout: self.learner.layout.clone(),
            params: self.learner.params.clone(),
            normalizer: self.normalizer.clone(),
        }
    }

    /// Stability-test success on the training labels when due (every `eval_every` iterations
    /// and at the end; never for a learned ψ), else NaN.
    fn evaluate(&mut self) -> anyhow::Result<f64> {
        let due = self.done()
            || (self.cfg.eval_every > 0 && self.iteration.is_multiple_of(self.cfg.eval_every));
        if !due || matches!(self.role, Role::Wrist(_)) {
            return Ok(f64::NAN);
        }
        let per_label = self.cfg.envs_per_label;
        let policy = self.policy();
        let results = grasp_stability(
            &mut self.venv,
            &Controller::Policy(&policy),
            &self.protocol,
            |i| i / per_label,
            None,
            false,
        )?
        .0;
        // With perturbed copies, only each label's first environment holds the label itself.
        let scored: Vec<_> = match self.cfg.label_perturbation {
            Some(_) => results.into_iter().step_by(per_label.max(1)).collect(),
            None => results,
        };
        Ok(GraspTestTotals::of(&scored).success)
    }

    /// Writes `checkpoints/iter_NNNNN.json`, `checkpoints/latest.json` and the policy file.
    fn checkpoint(&self) -> anyhow::Result<()> {
        let ck = Checkpoint {
            iteration: self.iteration,
            learner: self.learner.clone(),
            normalizer: self.normalizer.clone(),
            rng: self.rng.clone(),
            env_rngs: self.venv.rng_states(),
            env_steps: self.env_steps,
        };
        let checkpoints = self.dir.join("checkpoints");
        write_json_atomic(
            &checkpoints.join(format!("iter_{:05}.json", self.iteration)),
            &ck,
        )?;
        write_json_atomic(&checkpoints.join("latest.json"), &ck)?;
        let policy_file = match self.role {
            Role::Wrist(_) => MOTION_POLICY_FILE,
            Role::Grasp => "policy.json",
        };
        write_json_atomic(&self.dir.join(policy_file), &self.policy())
    }
}

/// The learner sampling one training episode: it acts (or, cloning, follows the scripted
/// expert) and records the rollout; as a learned ψ it acts only in the motion phase, beside the
/// frozen grasp policy's mean.
struct Sampler<'a> {
    role: &'a Role,
    learner: &'a LearnerState,
    normalizer: &'a mut Option<ObsNormalizer>,
    rng: &'a mut Rng,
    imitating: bool,
    grasp_steps: usize,
    rollout: Rollout,
    /// Whether the learner chose the actions of the current step.
    learner_acted: bool,
    sums: RewardTerms,
    learner_reward: f64,
    contact_ratio_end_of_grasp: f64,
}

impl Sampler<'_> {
    /// The observations as the learner sees them (normalised, the statistics updated first).
    fn normalised(&mut self, obs: &mut [f32]) {
        if let Some(n) = self.normalizer.as_mut() {
            n.update(obs);
            n.apply(obs);
        }
    }
}

impl Agent for Sampler<'_> {
    fn act(&mut self, venv: &VecEnv, observations: &[f32], k: usize) -> Vec<f32> {
        let role = self.role;
        match role {
            Role::Wrist(grasp) => {
                let mut actions = grasp.act_mean(observations, venv.len());
                self.learner_acted = wrist_takes_over(venv, k, &mut actions, |motion_obs| {
                    self.normalised(motion_obs);
                    self.rollout.act(self.learner, motion_obs, self.rng)
                });
                actions
            }
            Role::Grasp => {
                let mut obs = observations.to_vec();
                self.normalised(&mut obs);
                self.learner_acted = true;
                if self.imitating {
                    let actions = venv.expert_actions();
                    self.rollout.follow(self.learner, &obs, &actions);
                    actions
                } else {
                    self.rollout.act(self.learner, &obs, self.rng)
                }
            }
        }
    }

    fn stepped(&mut self, venv: &VecEnv, out: &VecStep, k: usize) {
        let rewards = match self.role {
            Role::Wrist(_) => &out.motion_rewards,
            Role::Grasp => &out.rewards,
        };
        if self.learner_acted {
            self.rollout.record(rewards, &out.dones);
        }
        for (t, r) in out.terms.iter().zip(rewards) {
            self.learner_reward += r;
            self.sums.accumulate(t);
        }
        if k + 1 == self.grasp_steps {
            self.contact_ratio_end_of_grasp =
                out.terms.iter().map(|t| t.contact).sum::<f64>() / venv.len() as f64;
        }
    }
}

/// Each label then `copies − 1` perturbed copies of it (label-major, as [`VecEnv::new`] repeats
/// labels), drawn from `seed`.
fn perturbed_copies(
    labels: &[GraspLabel],
    p: &LabelPerturbation,
    copies: usize,
    seed: u64,
) -> Vec<GraspLabel> {
    let kin = Kinematics::new(&HandModel::builtin_mano());
    let mut rng = Xorshift::new(seed ^ 0x7065_7274_7572_6220);
    labels
        .iter()
        .flat_map(|l| {
            let mut out = vec![l.clone()];
            for _ in 1..copies {
                out.push(perturb_label(l, p, &kin, &mut rng));
            }
            out
        })
        .collect()
}

/// A learner with its generator and counters, fresh or from a checkpoint.
struct LearnerStart {
    state: LearnerState,
    normalizer: Option<ObsNormalizer>,
    rng: Rng,
    iteration: usize,
    env_steps: u64,
}

/// A fresh learner seeded by `cfg.seed`, its networks and observation statistics optionally
/// taken from the policy `from`.
fn fresh_learner(
    cfg: &TrainConfig,
    obs_dim: usize,
    act_dim: usize,
    from: Option<&Path>,
) -> anyhow::Result<LearnerStart> {
    let mut rng = Rng::new(cfg.seed);
    let mut state = LearnerState::new(obs_dim, act_dim, &cfg.ppo, &mut rng);
    let mut normalizer = cfg.obs_normalization.then(|| ObsNormalizer::new(obs_dim));
    if let Some(from) = from {
        let (p, _) = load_policy(from)?;
        anyhow::ensure!(
            p.layout == state.layout,
            "{}: its networks ({} observations, {} parameters) differ from this run's \
             ({obs_dim}, {})",
            from.display(),
            p.layout.obs_dim,
            p.layout.len,
            state.layout.len
        );
        state.params = p.params;
        if p.normalizer.is_some() {
            normalizer = p.normalizer;
        }
    }
    Ok(LearnerStart {
        state,
        normalizer,
        rng,
        iteration: 0,
        env_steps: 0,
    })
}

/// The learner of the run's newest usable checkpoint; the environments' generators are set
/// from it, and only then is the run's `config.json` rewritten (with the new iteration count).
fn resume_learner(
    dir: &Path,
    cfg: &TrainConfig,
    venv: &mut VecEnv,
    obs_dim: usize,
    act_dim: usize,
) -> anyhow::Result<LearnerStart> {
    let (path, ck) = newest_checkpoint(&dir.join("checkpoints"), obs_dim, act_dim)?;
    venv.set_rng_states(ck.env_rngs)
        .with_context(|| format!("{}: environment states", path.display()))?;
    write_json_atomic(&dir.join("config.json"), cfg)?;
    Ok(LearnerStart {
        state: ck.learner,
        normalizer: ck.normalizer,
        rng: ck.rng,
        iteration: ck.iteration,
        env_steps: ck.env_steps,
    })
}
