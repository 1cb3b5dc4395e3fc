//! `dgrasp train-grasp` and `dgrasp train-motion`: PPO on the D-Grasp task (the loop is
//! [`crate::run::train`]); writes the run dir (config, checkpoints, policy, metrics, TensorBoard
//! events) and prints one line per iteration.

use crate::cli::progress::Progress;
use crate::run::config::TrainConfig;
use crate::run::metrics::IterationMetrics;
use crate::run::run_dir::{create_run_dir, default_run_dir, read_run_dir, RunInputs};
use crate::run::train::{Start, Trainer};
use std::path::PathBuf;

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

/// Runs `dgrasp train-grasp`.
pub fn run(args: TrainGraspArgs) -> anyhow::Result<()> {
    train(args, "train-grasp", &[])
}

/// Runs `dgrasp train-motion`: `train-grasp` with the motion phase on (240 steps after the
/// grasp phase toward targets sampled in the easy ranges, unless `--set task.motion.…` says
/// otherwise), usually continuing a grasp policy given by `--from`.
pub fn run_motion(args: TrainGraspArgs) -> anyhow::Result<()> {
    train(args, "train-motion", &["task.motion.steps=240"])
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

/// The run directory, config and inputs of a new run (created on disk) or of the run to resume.
fn prepare(
    args: &TrainGraspArgs,
    preset: &[&str],
) -> anyhow::Result<(PathBuf, TrainConfig, RunInputs, Start)> {
    if let Some(dir) = &args.resume {
        refuse_resume_conflicts(args)?;
        let (mut cfg, inputs) = read_run_dir(dir)?;
        if let Some(n) = args.iterations {
            cfg.iterations = n;
        }
        return Ok((dir.clone(), cfg, inputs, Start::Resume));
    }
    let sets: Vec<&str> = preset
        .iter()
        .copied()
        .chain(args.sets.iter().map(String::as_str))
        .collect();
    let mut cfg = TrainConfig::resolve(args.config.as_deref(), &sets)?;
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
    let dir = args.out.clone().unwrap_or_else(default_run_dir);
    let inputs = RunInputs::new(args.labels.as_deref(), args.object, args.data.as_deref());
    create_run_dir(&dir, &cfg, &inputs)?;
    let start = Start::Fresh {
        from: args.from.clone(),
    };
    Ok((dir, cfg, inputs, start))
}

fn train(args: TrainGraspArgs, command: &str, preset: &[&str]) -> anyhow::Result<()> {
    let (dir, cfg, inputs, start) = prepare(&args, preset)?;
    let threads = crate::cli::threads_or_all(args.threads);
    let mut trainer = Trainer::open(&dir, cfg, &inputs, threads, start)?;
    let cfg = trainer.config();
    eprintln!(
        "{command}: {} labels × {} = {} envs, {} steps/episode, {threads} threads, run dir {}",
        trainer.labels(),
        cfg.envs_per_label,
        trainer.envs(),
        cfg.task.episode_steps(),
        dir.display()
    );
    let progress = Progress::new("iter", cfg.iterations, trainer.iteration());
    while !trainer.done() {
        let m = trainer.iterate()?;
        progress.report(trainer.iteration(), &progress_line(&m));
    }
    Ok(())
}

/// The progress line of one iteration.
fn progress_line(m: &IterationMetrics) -> String {
    let mut line = format!(
        "reward {:.4} contact {:.3} impulse {:.3} std {:.3} lr {:.2e} kl {:.4} {:.0} steps/s",
        m.mean_reward,
        m.terms.contact,
        m.terms.impulse,
        m.update.mean_std,
        m.update.learning_rate,
        m.update.kl,
        m.env_steps_per_s,
    );
    if !m.test_success.is_nan() {
        line += &format!(" test success {:.3}", m.test_success);
    }
    if !m.motion_mpe_m.is_nan() {
        line += &format!(
            " MPE {:.3} m geodesic {:.3} rad",
            m.motion_mpe_m, m.motion_geodesic_rad
        );
    }
    line
}
