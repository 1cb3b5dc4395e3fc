//! `dgrasp train-grasp`: PPO on the D-Grasp task. Writes into the run dir the resolved config,
//! checkpoints (atomic, `--resume` continues bit for bit), `metrics.csv`, TensorBoard scalars
//! and the final `policy.json`.

use crate::cli::tensorboard::EventWriter;
use crate::data::labels::{GraspLabel, LabelSet};
use crate::data::mesh::MeshCollision;
use crate::data::objects::Catalogue;
use crate::env::config::{GraspTaskConfig, MotionController};
use crate::env::vec_env::VecEnv;
use crate::eval::grasp_test::{GraspTestTotals, StabilityProtocol};
use crate::eval::runner::{grasp_stability, Controller};
use crate::rl::checkpoint::{read_json, write_json_atomic, Checkpoint, PolicySnapshot};
use crate::rl::normalizer::ObsNormalizer;
use crate::rl::ppo::{update, LearnerState, PpoConfig, Rollout};
use crate::rl::random::Rng;
use crate::sim::hand_model::HandModel;
use crate::sim::scenarios::Xorshift;
use crate::sim::world::SimConfig;
use anyhow::Context;
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// File in a learned-ψ run dir holding the wrist (motion) policy; its `policy.json` is the
/// frozen grasp policy it was trained with.
pub const MOTION_POLICY_FILE: &str = "motion_policy.json";

/// Built-in demo labels (the README's main job trains and evaluates on them).
pub const DEMO_LABELS: &str = "assets/labels/demo_labels.npz";

/// Everything a run is configured by (written resolved into the run dir).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// Simulator.
    pub sim: SimConfig,
    /// Task (reward, actions, episode, ablations).
    pub task: GraspTaskConfig,
    /// PPO.
    pub ppo: PpoConfig,
    /// Environments per label (reference: 10).
    pub envs_per_label: usize,
    /// PPO iterations.
    pub iterations: usize,
    /// Checkpoint every K iterations (and at the end).
    pub checkpoint_every: usize,
    /// Run the stability test on the training labels every K iterations (0: only at the end).
    pub eval_every: usize,
    /// Normalise observations (off in the reference).
    pub obs_normalization: bool,
    /// Mesh objects as convex hulls (`hull`) or convex decompositions (`decomposition`).
    pub mesh_collision: String,
    /// Random seed.
    pub seed: u64,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            sim: SimConfig::default(),
            task: GraspTaskConfig::default(),
            ppo: PpoConfig::default(),
            envs_per_label: 10,
            iterations: 300,
            checkpoint_every: 10,
            eval_every: 50,
            obs_normalization: false,
            mesh_collision: "hull".into(),
            seed: 1,
        }
    }
}

impl TrainConfig {
    /// Checks every setting (simulator, task, PPO, run) against its meaningful range, once,
    /// where a config is built or loaded; the error names the key and what was expected.
    pub fn validate(&self) -> anyhow::Result<()> {
        use crate::sim::world::check_count;
        self.sim
            .validate()
            .and_then(|()| self.task.validate())
            .and_then(|()| self.ppo.validate())
            .and_then(|()| check_count("envs_per_label", self.envs_per_label, 1, 10_000))
            .and_then(|()| check_count("iterations", self.iterations, 0, 10_000_000))
            .map_err(anyhow::Error::msg)?;
        mesh_collision(&self.mesh_collision)?;
        Ok(())
    }

    /// The stability test's schedule for this config's episode and physics step.
    pub fn stability_protocol(&self) -> anyhow::Result<StabilityProtocol> {
        StabilityProtocol::new(
            self.task.grasp_steps,
            self.task.trail_steps,
            self.sim.dt,
            self.sim.substeps,
        )
    }

    /// Reads and validates a config file (a run dir's `config.json` or a `--config`).
    pub fn read(path: &Path) -> anyhow::Result<Self> {
        let cfg: Self = read_json(path)?;
        cfg.validate()
            .with_context(|| format!("{}: invalid config", path.display()))?;
        Ok(cfg)
    }
}

/// Arguments of `dgrasp train-grasp`.
#[derive(clap::Args, Debug)]
pub struct TrainGraspArgs {
    /// Label file (npz or pkl; default: the built-in demo set).
    #[arg(long)]
    labels: Option<PathBuf>,
    /// Reference data directory (meshes; default DGRASP_DATA or ../shared/data).
    #[arg(long)]
    data: Option<PathBuf>,
    /// Train on the labels of this object id only.
    #[arg(long)]
    object: Option<u32>,
    /// PPO iterations (overrides the config).
    #[arg(long)]
    iterations: Option<usize>,
    /// Environments per label (overrides the config).
    #[arg(long)]
    envs_per_label: Option<usize>,
    /// Threads for the environments (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Random seed (overrides the config).
    #[arg(long)]
    seed: Option<u64>,
    /// A JSON config (same shape as the run dir's `config.json`); default: built-in values.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Override one config value, e.g. `--set ppo.learning_rate=0.001` (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    sets: Vec<String>,
    /// Run directory (default: runs/grasp-<seconds since epoch>).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Continue the run in this directory from its last checkpoint.
    #[arg(long)]
    resume: Option<PathBuf>,
    /// Start from this policy's networks and std (a run or policy directory, or a
    /// `policy.json`/checkpoint file) instead of a fresh initialisation; the optimiser starts
    /// fresh. The observation statistics come along when the policy has them.
    #[arg(long)]
    from: Option<PathBuf>,
}

/// What the run dir's `run.json` records about its inputs.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct RunInputs {
    labels: PathBuf,
    object: Option<u32>,
    data: Option<PathBuf>,
    command: Vec<String>,
}

/// Applies `key.path=value` to a JSON value (the value parsed as JSON, else taken as a string).
pub fn apply_set(config: &mut serde_json::Value, set: &str) -> anyhow::Result<()> {
    let (key, raw) = set
        .split_once('=')
        .ok_or_else(|| anyhow::anyhow!("--set {set}: expected KEY=VALUE"))?;
    let value: serde_json::Value =
        serde_json::from_str(raw).unwrap_or_else(|_| serde_json::Value::String(raw.to_string()));
    let mut node = config;
    let parts: Vec<&str> = key.split('.').collect();
    for (i, part) in parts.iter().enumerate() {
        let obj = node
            .as_object_mut()
            .ok_or_else(|| anyhow::anyhow!("--set {key}: '{part}' is not inside an object"))?;
        if !obj.contains_key(*part) {
            anyhow::bail!(
                "--set {key}: unknown key '{part}', expected one of {:?}",
                obj.keys().collect::<Vec<_>>()
            );
        }
        if i + 1 == parts.len() {
            obj.insert(part.to_string(), value);
            return Ok(());
        }
        node = obj.get_mut(*part).expect("checked");
    }
    unreachable!("split yields at least one part")
}

/// One motion target per environment, sampled in the configured ranges around its label's
/// object grasp pose.
fn sample_motion_targets(
    venv: &VecEnv,
    m: &crate::env::config::MotionPhaseConfig,
    rng: &mut Rng,
) -> Vec<nalgebra::Isometry3<f64>> {
    venv.envs()
        .iter()
        .map(|e| {
            let mut u = |lo: f64, hi: f64| lo + (hi - lo) * rng.uniform();
            let t = crate::data::motion_targets::MotionTarget {
                displacement: std::array::from_fn(|k| u(m.position_min[k], m.position_max[k])),
                rotation_euler_xyz: std::array::from_fn(|_| u(m.angle_min, m.angle_max)),
            };
            t.target_pose(&e.label().object_grasp_pose).isometry()
        })
        .collect()
}

/// Loads the labels of a run (optionally one object).
pub fn load_labels(path: &Path, object: Option<u32>) -> anyhow::Result<Vec<GraspLabel>> {
    Ok(load_labels_indexed(path, object)?.1)
}

/// As [`load_labels`], with each label's index in the file.
pub fn load_labels_indexed(
    path: &Path,
    object: Option<u32>,
) -> anyhow::Result<(Vec<usize>, Vec<GraspLabel>)> {
    let set = LabelSet::load_with(path, &Catalogue::builtin())?;
    let (index, labels): (Vec<usize>, Vec<GraspLabel>) = set
        .labels
        .into_iter()
        .enumerate()
        .filter(|(_, l)| object.is_none_or(|o| l.object.id == o))
        .unzip();
    anyhow::ensure!(
        !labels.is_empty(),
        "{}: no labels{}",
        path.display(),
        object.map_or(String::new(), |o| format!(" for object {o}"))
    );
    Ok((index, labels))
}

/// Parses the mesh-collision setting.
pub fn mesh_collision(name: &str) -> anyhow::Result<MeshCollision> {
    match name {
        "hull" => Ok(MeshCollision::ConvexHull),
        "decomposition" => Ok(MeshCollision::ConvexDecomposition),
        other => anyhow::bail!("mesh_collision '{other}': expected 'hull' or 'decomposition'"),
    }
}

/// Per-iteration metrics (one CSV row; the same as TensorBoard scalars).
#[derive(Clone, Debug, Default, Serialize)]
struct IterationMetrics {
    iteration: usize,
    env_steps: u64,
    mean_reward: f64,
    position: f64,
    pose: f64,
    contact: f64,
    impulse: f64,
    object_velocity: f64,
    wrist_linear_velocity: f64,
    wrist_angular_velocity: f64,
    contact_ratio_end_of_grasp: f64,
    surrogate_loss: f64,
    value_loss: f64,
    kl: f64,
    grad_norm: f64,
    learning_rate: f64,
    mean_std: f64,
    env_steps_per_s: f64,
    update_s: f64,
    nan_resets: usize,
    test_success: f64,
    /// Mean object position error to the motion target at the episode's end (m; NaN without
    /// a motion phase).
    motion_mpe_m: f64,
    /// Mean geodesic orientation error to the motion target at the episode's end (rad).
    motion_geodesic_rad: f64,
}

/// Runs `dgrasp train-grasp`.
pub fn run(args: TrainGraspArgs) -> anyhow::Result<()> {
    train(args, "train-grasp", &[])
}

/// `--resume` continues a run with its own settings: options that would change them are
/// refused rather than ignored (`--iterations` and `--threads` may change).
fn refuse_resume_conflicts(args: &TrainGraspArgs) -> anyhow::Result<()> {
    let conflicts: Vec<&str> = [
        ("--set", !args.sets.is_empty()),
        ("--config", args.config.is_some()),
        ("--seed", args.seed.is_some()),
        ("--envs-per-label", args.envs_per_label.is_some()),
        ("--labels", args.labels.is_some()),
        ("--object", args.object.is_some()),
        ("--data", args.data.is_some()),
        ("--out", args.out.is_some()),
        ("--from", args.from.is_some()),
    ]
    .iter()
    .filter(|(_, given)| *given)
    .map(|(flag, _)| *flag)
    .collect();
    anyhow::ensure!(
        conflicts.is_empty(),
        "--resume continues the run with the settings in its config.json and run.json; {} would \
         change them (only --iterations and --threads may be given with --resume)",
        conflicts.join(", ")
    );
    Ok(())
}

/// The newest checkpoint of a run that reads and fits the run's networks: `latest.json`, else
/// (missing or damaged) the highest-numbered valid `iter_*.json`. No valid checkpoint is an
/// error naming what was tried: resuming must not start a fresh run over the old files.
fn newest_checkpoint(
    dir: &Path,
    obs_dim: usize,
    act_dim: usize,
) -> anyhow::Result<(PathBuf, Checkpoint<Vec<Xorshift>>)> {
    let mut candidates = vec![dir.join("latest.json")];
    let mut numbered: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("{}: cannot list the run's checkpoints", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("iter_") && n.ends_with(".json"))
        })
        .collect();
    numbered.sort();
    candidates.extend(numbered.into_iter().rev());
    let mut problems = Vec::new();
    for path in candidates {
        if !path.exists() {
            problems.push(format!("{}: missing", path.display()));
            continue;
        }
        let ck = match read_json::<Checkpoint<Vec<Xorshift>>>(&path) {
            Ok(ck) => ck,
            Err(e) => {
                problems.push(format!("{e:#}"));
                continue;
            }
        };
        let layout = &ck.learner.layout;
        if layout.obs_dim != obs_dim || layout.act_dim != act_dim {
            problems.push(format!(
                "{}: its networks take {} observations and give {} actions, this run {obs_dim} and {act_dim}",
                path.display(),
                layout.obs_dim,
                layout.act_dim
            ));
            continue;
        }
        if let Err(e) = ck.learner.validate() {
            problems.push(format!("{}: {e}", path.display()));
            continue;
        }
        if path.file_name().is_some_and(|n| n != "latest.json") {
            eprintln!("resume: {} (latest.json was not usable)", path.display());
        }
        return Ok((path, ck));
    }
    anyhow::bail!(
        "--resume: no usable checkpoint in {} ({}); start a new run with --out instead",
        dir.display(),
        problems.join("; ")
    )
}

/// Runs `dgrasp train-motion`: `train-grasp` with the motion phase on (240 steps after the
/// grasp phase toward targets sampled in the easy ranges, unless `--set task.motion.…` says
/// otherwise), usually continuing a grasp policy given by `--from`.
pub fn run_motion(args: TrainGraspArgs) -> anyhow::Result<()> {
    train(args, "train-motion", &["task.motion.steps=240"])
}

fn train(args: TrainGraspArgs, command: &str, preset: &[&str]) -> anyhow::Result<()> {
    let (run_dir, cfg, inputs) = if let Some(dir) = &args.resume {
        refuse_resume_conflicts(&args)?;
        let mut cfg = TrainConfig::read(&dir.join("config.json"))?;
        let inputs: RunInputs = read_json(&dir.join("run.json"))?;
        if let Some(n) = args.iterations {
            cfg.iterations = n;
        }
        (dir.clone(), cfg, inputs)
    } else {
        let mut value = match &args.config {
            Some(p) => {
                let v: serde_json::Value = read_json(p)?;
                let parsed: TrainConfig = serde_json::from_value(v)
                    .with_context(|| format!("{}: not a train-grasp config", p.display()))?;
                serde_json::to_value(parsed)?
            }
            None => serde_json::to_value(TrainConfig::default())?,
        };
        for s in preset
            .iter()
            .copied()
            .chain(args.sets.iter().map(String::as_str))
        {
            apply_set(&mut value, s)?;
        }
        let mut cfg: TrainConfig = serde_json::from_value(value).context("--set values")?;
        if let Some(n) = args.iterations {
            cfg.iterations = n;
        }
        if let Some(n) = args.envs_per_label {
            cfg.envs_per_label = n;
        }
        if let Some(s) = args.seed {
            cfg.seed = s;
        }
        cfg.validate()?;
        let dir = args.out.clone().unwrap_or_else(|| {
            let secs = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_secs());
            PathBuf::from(format!("runs/grasp-{secs}"))
        });
        std::fs::create_dir_all(dir.join("checkpoints"))
            .with_context(|| format!("creating {}", dir.display()))?;
        // Absolute paths, so that `--resume` works from any working directory.
        let absolute = |p: PathBuf| std::path::absolute(&p).unwrap_or(p);
        let inputs = RunInputs {
            labels: absolute(
                args.labels
                    .clone()
                    .unwrap_or_else(|| PathBuf::from(DEMO_LABELS)),
            ),
            object: args.object,
            data: args.data.clone().map(absolute),
            command: std::env::args().collect(),
        };
        write_json_atomic(&dir.join("config.json"), &cfg)?;
        write_json_atomic(&dir.join("run.json"), &inputs)?;
        (dir, cfg, inputs)
    };
    let threads = crate::cli::threads_or_all(args.threads);
    let data_dir = inputs.data.clone().or_else(crate::data::default_data_dir);
    let labels = load_labels(&inputs.labels, inputs.object)?;
    let model = HandModel::builtin_mano();
    let mut venv = VecEnv::new(
        &model,
        &cfg.sim,
        &cfg.task,
        &labels,
        cfg.envs_per_label,
        data_dir.as_deref(),
        mesh_collision(&cfg.mesh_collision)?,
        threads,
        cfg.seed,
    )?;
    let n_envs = venv.len();
    let steps = cfg.task.episode_steps();
    let protocol = cfg.stability_protocol()?;
    // Learned ψ: the learner is the wrist policy (6 actions); the grasp policy given by
    // `--from` stays frozen and is kept in the run dir as its `policy.json`.
    let learned_psi = cfg.task.motion.controller == MotionController::Learned;
    let (obs_dim, act_dim) = if learned_psi {
        anyhow::ensure!(
            cfg.task.motion.steps > 0,
            "task.motion.controller = learned needs a motion phase (task.motion.steps > 0)"
        );
        (venv.motion_observation_dim(), 6)
    } else {
        (venv.observation_dim(), 51)
    };
    let frozen_grasp = if learned_psi {
        let path = if args.resume.is_some() {
            run_dir.clone()
        } else {
            args.from.clone().ok_or_else(|| {
                anyhow::anyhow!(
                    "task.motion.controller = learned: give the grasp policy with --from"
                )
            })?
        };
        let (p, _) = crate::cli::eval::load_policy(&path)?;
        anyhow::ensure!(
            p.layout.obs_dim == venv.observation_dim(),
            "{}: the grasp policy observes {} values, this task {}",
            path.display(),
            p.layout.obs_dim,
            venv.observation_dim()
        );
        write_json_atomic(&run_dir.join("policy.json"), &p)?;
        Some(p)
    } else {
        None
    };

    // Fresh or resumed learner.
    let latest = run_dir.join("checkpoints/latest.json");
    let (mut learner, mut normalizer, mut rng, mut start, mut env_steps) = if args.resume.is_some()
    {
        let (path, ck) = newest_checkpoint(&run_dir.join("checkpoints"), obs_dim, act_dim)?;
        venv.set_rng_states(ck.env_rngs)
            .with_context(|| format!("{}: environment states", path.display()))?;
        // Only now, with the checkpoint validated, does the run dir change.
        write_json_atomic(&run_dir.join("config.json"), &cfg)?;
        (
            ck.learner,
            ck.normalizer,
            ck.rng,
            ck.iteration,
            ck.env_steps,
        )
    } else {
        let mut rng = Rng::new(cfg.seed);
        let mut learner = LearnerState::new(obs_dim, act_dim, &cfg.ppo, &mut rng);
        let mut norm = cfg.obs_normalization.then(|| ObsNormalizer::new(obs_dim));
        if let (Some(from), false) = (&args.from, learned_psi) {
            let (p, _) = crate::cli::eval::load_policy(from)?;
            anyhow::ensure!(
                    p.layout == learner.layout,
                    "{}: its networks ({} observations, {} parameters) differ from this run's ({obs_dim}, {})",
                    from.display(),
                    p.layout.obs_dim,
                    p.layout.len,
                    learner.layout.len
                );
            learner.params = p.params;
            if p.normalizer.is_some() {
                norm = p.normalizer;
            }
        }
        (learner, norm, rng, 0, 0u64)
    };
    let metrics_path = run_dir.join("metrics.csv");
    truncate_metrics(&metrics_path, start)?;
    let mut events = EventWriter::open(&run_dir.join("events"), start)?;
    eprintln!(
        "{command}: {} labels × {} = {n_envs} envs, {steps} steps/episode, {threads} threads, run dir {}",
        labels.len(),
        cfg.envs_per_label,
        run_dir.display()
    );
    let progress = crate::cli::progress::Progress::new("iter", cfg.iterations, start);
    let label_of = |i: usize| i / cfg.envs_per_label;
    let mut obs = Vec::new();
    while start < cfg.iterations {
        let it = start;
        let t0 = Instant::now();
        venv.reset(true)?;
        let mut rollout = Rollout::new(n_envs, cfg.ppo.sampling_std(&learner));
        let mut m = IterationMetrics {
            iteration: it + 1,
            ..Default::default()
        };
        let nan_before = venv.nan_resets;
        // Flat-RL and learned ψ observe the target from the first step: sample it up front.
        let mut targets = None;
        if cfg.task.motion.steps > 0 && cfg.task.motion.controller != MotionController::Psi {
            let t = sample_motion_targets(&venv, &cfg.task.motion, &mut rng);
            venv.set_motion_targets(&t)?;
            targets = Some(t);
        }
        let mut motion_obs = Vec::new();
        for step in 0..steps {
            venv.observe(&mut obs);
            let motion_phase = step >= cfg.task.grasp_steps;
            let (actions, learner_obs) = match &frozen_grasp {
                // Learned ψ: the frozen grasp policy acts (its mean) throughout; in the motion
                // phase the learner's 6 actions replace its wrist actions.
                Some(grasp) => {
                    let mut a = grasp.act_mean(&obs, n_envs);
                    if motion_phase {
                        venv.observe_motion(&mut motion_obs);
                        if let Some(n) = &mut normalizer {
                            n.update(&motion_obs);
                            n.apply(&mut motion_obs);
                        }
                        let wrist = rollout.act(&learner, &motion_obs, &mut rng, false);
                        crate::env::vec_env::replace_wrist_actions(&mut a, &wrist);
                    }
                    (a, motion_phase)
                }
                None => {
                    if let Some(n) = &mut normalizer {
                        n.update(&obs);
                        n.apply(&mut obs);
                    }
                    (rollout.act(&learner, &obs, &mut rng, false), true)
                }
            };
            let out = venv.step(&actions)?;
            if learner_obs {
                let rewards = if learned_psi {
                    &out.motion_rewards
                } else {
                    &out.rewards
                };
                rollout.record(rewards, &out.dones);
            }
            for (t, mr) in out.terms.iter().zip(&out.motion_rewards) {
                m.mean_reward += if learned_psi { *mr } else { t.total };
                m.position += t.position;
                m.pose += t.pose;
                m.contact += t.contact;
                m.impulse += t.impulse;
                m.object_velocity += t.object_velocity;
                m.wrist_linear_velocity += t.wrist_linear_velocity;
                m.wrist_angular_velocity += t.wrist_angular_velocity;
            }
            if step + 1 == cfg.task.grasp_steps {
                m.contact_ratio_end_of_grasp =
                    out.terms.iter().map(|t| t.contact).sum::<f64>() / n_envs as f64;
                if cfg.task.motion.steps > 0 {
                    let t = match targets.take() {
                        Some(t) => t,
                        None => sample_motion_targets(&venv, &cfg.task.motion, &mut rng),
                    };
                    venv.enter_motion_mode(&t, cfg.task.motion.freeze_fingers)?;
                }
            }
        }
        (m.motion_mpe_m, m.motion_geodesic_rad) = if cfg.task.motion.steps > 0 {
            let errors: Vec<(f64, f64)> = venv
                .envs()
                .iter()
                .map(|e| crate::eval::motion::pose_error(&e.object_pose(), &e.motion_target()))
                .collect();
            let n = errors.len().max(1) as f64;
            (
                errors.iter().map(|e| e.0).sum::<f64>() / n,
                errors.iter().map(|e| e.1).sum::<f64>() / n,
            )
        } else {
            (f64::NAN, f64::NAN)
        };
        if learned_psi {
            venv.observe_motion(&mut obs);
        } else {
            venv.observe(&mut obs);
        }
        if let Some(n) = &normalizer {
            n.apply(&mut obs);
        }
        let last_values =
            crate::rl::policy::evaluate(&learner.params, &learner.layout, &obs, n_envs).1;
        let rollout_s = t0.elapsed().as_secs_f64();
        let t1 = Instant::now();
        let stats = update(&mut learner, &rollout, &last_values, &cfg.ppo, &mut rng);
        m.update_s = t1.elapsed().as_secs_f64();
        let total = (steps * n_envs) as f64;
        for v in [
            &mut m.mean_reward,
            &mut m.position,
            &mut m.pose,
            &mut m.contact,
            &mut m.impulse,
            &mut m.object_velocity,
            &mut m.wrist_linear_velocity,
            &mut m.wrist_angular_velocity,
        ] {
            *v /= total;
        }
        env_steps += total as u64;
        m.env_steps = env_steps;
        m.surrogate_loss = stats.surrogate_loss;
        m.value_loss = stats.value_loss;
        m.kl = stats.kl;
        m.grad_norm = stats.grad_norm;
        m.learning_rate = stats.learning_rate;
        m.mean_std = stats.mean_std;
        m.env_steps_per_s = total / rollout_s;
        m.nan_resets = venv.nan_resets - nan_before;
        start += 1;
        let policy = PolicySnapshot {
            layout: learner.layout.clone(),
            params: learner.params.clone(),
            normalizer: normalizer.clone(),
        };
        m.test_success = f64::NAN;
        let grasp_test_due =
            start == cfg.iterations || (cfg.eval_every > 0 && start % cfg.eval_every == 0);
        if grasp_test_due && !learned_psi {
            let results = grasp_stability(
                &mut venv,
                &Controller::Policy(&policy),
                &protocol,
                label_of,
                None,
                false,
            )?
            .0;
            m.test_success = GraspTestTotals::of(&results).success;
        }
        append_metrics(&metrics_path, &m)?;
        events.scalars(start, &metrics_scalars(&m))?;
        if start % cfg.checkpoint_every.max(1) == 0 || start == cfg.iterations {
            let ck = Checkpoint {
                iteration: start,
                learner: learner.clone(),
                normalizer: normalizer.clone(),
                rng: rng.clone(),
                env_rngs: venv.rng_states(),
                env_steps,
            };
            write_json_atomic(
                &run_dir.join(format!("checkpoints/iter_{start:05}.json")),
                &ck,
            )?;
            write_json_atomic(&latest, &ck)?;
            let policy_file = if learned_psi {
                MOTION_POLICY_FILE
            } else {
                "policy.json"
            };
            write_json_atomic(&run_dir.join(policy_file), &policy)?;
        }
        let line = format!(
            "reward {:.4} contact {:.3} impulse {:.3} std {:.3} lr {:.2e} kl {:.4} {:.0} steps/s{}",
            m.mean_reward,
            m.contact,
            m.impulse,
            m.mean_std,
            m.learning_rate,
            m.kl,
            m.env_steps_per_s,
            if m.test_success.is_nan() {
                String::new()
            } else {
                format!(" test success {:.3}", m.test_success)
            },
        );
        let line = if m.motion_mpe_m.is_nan() {
            line
        } else {
            format!(
                "{line} MPE {:.3} m geodesic {:.3} rad",
                m.motion_mpe_m, m.motion_geodesic_rad
            )
        };
        progress.report(start, &line);
    }
    Ok(())
}

fn metrics_scalars(m: &IterationMetrics) -> Vec<(String, f64)> {
    let v = serde_json::to_value(m).expect("metrics serialise");
    v.as_object()
        .expect("struct")
        .iter()
        .filter(|(k, _)| k.as_str() != "iteration")
        .filter_map(|(k, x)| x.as_f64().map(|f| (k.clone(), f)))
        .collect()
}

/// Keeps the header and the rows of the first `iterations` iterations (a resumed run rewrites
/// what came after its checkpoint).
fn truncate_metrics(path: &Path, iterations: usize) -> anyhow::Result<()> {
    if !path.exists() {
        return Ok(());
    }
    let text = std::fs::read_to_string(path)?;
    let kept: Vec<&str> = text.lines().take(iterations + 1).collect();
    std::fs::write(
        path,
        kept.join("\n") + if kept.is_empty() { "" } else { "\n" },
    )?;
    Ok(())
}

fn append_metrics(path: &Path, m: &IterationMetrics) -> anyhow::Result<()> {
    let v = serde_json::to_value(m)?;
    let obj = v.as_object().expect("struct");
    let new = !path.exists() || std::fs::metadata(path)?.len() == 0;
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .with_context(|| format!("opening {}", path.display()))?;
    if new {
        writeln!(f, "{}", obj.keys().cloned().collect::<Vec<_>>().join(","))?;
    }
    let row: Vec<String> = obj
        .values()
        .map(|x| match x.as_f64() {
            Some(f) => format!("{f}"),
            None => "nan".into(),
        })
        .collect();
    writeln!(f, "{}", row.join(","))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::TrainConfig;

    /// `configs/train-grasp.json` spells out the built-in defaults (the reference's reward
    /// weights, PPO and simulator settings): it must stay equal to them.
    #[test]
    fn the_shipped_default_config_equals_the_built_in_defaults() {
        let shipped: TrainConfig =
            serde_json::from_str(include_str!("../../configs/train-grasp.json"))
                .expect("configs/train-grasp.json parses as a train-grasp config");
        assert_eq!(shipped, TrainConfig::default());
    }
}
