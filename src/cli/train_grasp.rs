//! `dgrasp train-grasp` and `dgrasp train-motion`: PPO on the D-Grasp task (the loop is
//! [`crate::run::train`]); writes the run dir (config, checkpoints, policy, metrics, TensorBoard
//! events) and prints one line per iteration.

use crate::cli::label_source::LabelSource;
use crate::cli::progress::Progress;
use crate::cli::threads::Threads;
use crate::run::config::{Recipe, TrainConfig};
use crate::run::labels::load_labels;
use crate::run::metrics::IterationMetrics;
use crate::run::run_dir::{
    create_run_dir, default_run_dir, read_run_dir, ExistingRun, RunInputs, RunLock,
};
use crate::run::train::{Start, Trainer};
use crate::run::zoo::{object_runs, start_or_resume, warm_start_policy};
use crate::shard::{Shard, ShardOrder};
use std::path::{Path, PathBuf};

/// Arguments of `dgrasp train-grasp`.
#[derive(clap::Args, Debug)]
pub struct TrainGraspArgs {
    #[command(flatten)]
    source: LabelSource,
    /// PPO iterations (overrides the config; 0 to 10,000,000).
    #[arg(long, value_parser = crate::cli::count_in(0, 10000000))]
    iterations: Option<usize>,
    /// Environments per label (overrides the config; 1 to 10,000; labels × environments must fit in memory).
    #[arg(long, value_parser = crate::cli::count_in(1, 10000))]
    envs_per_label: Option<usize>,
    #[command(flatten)]
    threads: Threads,
    /// Random seed (overrides the config; any 64-bit whole number).
    #[arg(long)]
    seed: Option<u64>,
    /// The recipe of a fresh run without `--config`. `label-search` (train-grasp's default,
    /// `configs/train-grasp-label-search.json`) searches each training label its own base
    /// controller in the simulator, starting from a controller that drives the wrist to the
    /// label, a mesh object with the convex hull and with the triangle mesh (the run keeps the
    /// collider that held more), and serves an unseen label that start with the fingers opened
    /// 0.15 rad for the approach (no PPO; 3–7 minutes a primitive object at 2 threads, 9–20 a
    /// mesh object; the committed MC zoo: 0.574 of the training labels against GT+PD's 0.343,
    /// 0.392 of the unseen ones against 0.368; on the SYN labels, whose hands start inside the
    /// table, add `--set task.base_residual.base.translation_gain=0 --set
    /// task.base_residual.unseen=base`, as the committed SYN zoo; on the IMG labels `--set
    /// task.initial_fingers=flat`, as the committed IMG zoo). `reference` (train-motion's
    /// default, `configs/train-grasp.json`) is the reference's PPO recipe (the paper's figures
    /// took it about 1.2 × 10⁸ env steps an object, 30 minutes here are 1.1–1.9 M; its MC zoo
    /// `dexycb-mc` holds 0.316 / 0.176). `--iterations N` trains PPO for N iterations after
    /// either.
    #[arg(long, value_enum, conflicts_with = "config")]
    recipe: Option<Recipe>,
    /// A JSON config (same shape as the run dir's `config.json`) instead of a recipe's. Presets
    /// beside the two recipes': `configs/train-grasp-anchored.json` fits one base controller to
    /// the object and trains PPO on a bounded residual around it (`docs/RESULTS.md`, "The
    /// label-search recipe").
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
    /// Start afresh in an `--out` that holds a run: its files (config, checkpoints, metrics,
    /// events, policy) are removed first. Without it such a directory is refused.
    #[arg(long)]
    overwrite: bool,
    /// Start from this policy's networks and std (a run or policy directory, or a
    /// `policy.json`/checkpoint file) instead of a fresh initialisation; the optimiser starts
    /// fresh. The observation statistics come along when the policy has them. A zoo
    /// directory: each object starts from its own entry (with `--object` or `--shard`).
    #[arg(long)]
    from: Option<PathBuf>,
    /// Train one shard of the label file's objects, each object its own run in
    /// `--out ROOT/<id>_<name>/`: `I/N` (0-based I) or `slurm` (the Slurm array task). A run
    /// directory that already holds a checkpoint is resumed (so a requeued task continues), with
    /// its settings checked against this command's.
    #[arg(long)]
    shard: Option<String>,
    /// How objects (ascending id) are dealt to shards: `contiguous` blocks or `strided`.
    #[arg(long, value_enum, default_value_t = ShardOrder::Contiguous)]
    shard_order: ShardOrder,
}

/// Runs `dgrasp train-grasp`.
pub fn run(args: TrainGraspArgs) -> anyhow::Result<()> {
    train(args, "train-grasp", Recipe::LabelSearch, &[])
}

/// Runs `dgrasp train-motion`: `train-grasp` with the motion phase on (240 steps after the
/// grasp phase toward targets sampled in the easy ranges, unless `--set task.motion.…` says
/// otherwise), usually continuing a grasp policy given by `--from`.
pub fn run_motion(args: TrainGraspArgs) -> anyhow::Result<()> {
    train(
        args,
        "train-motion",
        Recipe::Reference,
        &["task.motion.steps=240"],
    )
}

/// `--resume` continues a run with its own settings: options that would change them are
/// refused rather than ignored (`--iterations` and `--threads` may change).
fn refuse_resume_conflicts(args: &TrainGraspArgs) -> anyhow::Result<()> {
    let conflicts: Vec<&str> = [
        ("--set", !args.sets.is_empty()),
        ("--config", args.config.is_some()),
        ("--recipe", args.recipe.is_some()),
        ("--seed", args.seed.is_some()),
        ("--envs-per-label", args.envs_per_label.is_some()),
        ("--labels", args.source.labels.is_some()),
        ("--object", args.source.object.is_some()),
        ("--data", args.source.data.is_some()),
        ("--objects", args.source.objects.is_some()),
        ("--out", args.out.is_some()),
        ("--from", args.from.is_some()),
        ("--overwrite", args.overwrite),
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

/// A run to train: its directory (locked for this process), config, inputs and start.
struct Prepared {
    dir: PathBuf,
    lock: RunLock,
    cfg: TrainConfig,
    inputs: RunInputs,
    start: Start,
}

/// The run directory, config and inputs of a new run (created on disk) or of the run to resume.
fn prepare(args: &TrainGraspArgs, recipe: Recipe, preset: &[&str]) -> anyhow::Result<Prepared> {
    if let Some(dir) = &args.resume {
        refuse_resume_conflicts(args)?;
        let lock = RunLock::acquire(dir)?;
        let (mut cfg, inputs) = read_run_dir(dir)?;
        if let Some(n) = args.iterations {
            cfg.iterations = n;
        }
        return Ok(Prepared {
            dir: dir.clone(),
            lock,
            cfg,
            inputs,
            start: Start::Resume,
        });
    }
    let cfg = fresh_config(args, recipe, preset)?;
    let dir = args.out.clone().unwrap_or_else(default_run_dir);
    let labels = args.source.label_file()?;
    // Labels that do not load make no run directory.
    load_labels(&labels, args.source.object, args.source.objects.as_deref())?;
    let inputs = RunInputs::new(
        Some(&labels),
        args.source.object,
        args.source.data.as_deref(),
        args.source.objects.as_deref(),
    );
    let existing = if args.overwrite {
        ExistingRun::Overwrite
    } else {
        ExistingRun::Refuse
    };
    let start = Start::Fresh {
        from: warm_start_policy(args.from.as_deref(), args.source.object)?,
    };
    let lock = create_run_dir(&dir, &cfg, &inputs, existing)?;
    Ok(Prepared {
        dir,
        lock,
        cfg,
        inputs,
        start,
    })
}

/// The config of a new run: `--config` or the recipe's (`--recipe`, else the command's
/// `recipe`), the preset and `--set` overrides, then `--iterations`, `--envs-per-label` and
/// `--seed`, range-checked.
fn fresh_config(
    args: &TrainGraspArgs,
    recipe: Recipe,
    preset: &[&str],
) -> anyhow::Result<TrainConfig> {
    let sets: Vec<&str> = preset
        .iter()
        .copied()
        .chain(args.sets.iter().map(String::as_str))
        .collect();
    let recipe = args.recipe.unwrap_or(recipe);
    let mut cfg = TrainConfig::resolve(args.config.as_deref(), recipe, &sets)?;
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
    Ok(cfg)
}

/// Trains `args` as `command`, whose recipe without `--recipe` or `--config` is `recipe`.
fn train(
    args: TrainGraspArgs,
    command: &str,
    recipe: Recipe,
    preset: &[&str],
) -> anyhow::Result<()> {
    if let Some(spec) = &args.shard {
        return train_shard(&args, spec, command, recipe, preset);
    }
    let p = prepare(&args, recipe, preset)?;
    let threads = args.threads.count()?;
    train_run(&p.dir, p.lock, p.cfg, &p.inputs, threads, p.start, command)
}

/// `--shard`: the shard's objects one after another, each in its own run directory under
/// `--out`, resumed where a checkpoint exists.
fn train_shard(
    args: &TrainGraspArgs,
    spec: &str,
    command: &str,
    recipe: Recipe,
    preset: &[&str],
) -> anyhow::Result<()> {
    for (flag, given) in [
        ("--resume", args.resume.is_some()),
        ("--object", args.source.object.is_some()),
    ] {
        anyhow::ensure!(
            !given,
            "--shard trains whole objects in run directories under --out (and resumes them \
             itself); {flag} cannot be given with it"
        );
    }
    let root = args.out.as_deref().ok_or_else(|| {
        anyhow::anyhow!(
            "--shard: give the zoo's root directory with --out (one run per object in it)"
        )
    })?;
    let shard = Shard::parse(spec, args.shard_order, |k| std::env::var(k).ok())?;
    let cfg = fresh_config(args, recipe, preset)?;
    let labels = args.source.label_file()?;
    let runs = object_runs(&labels, args.source.objects.as_deref(), root, &shard)?;
    eprintln!(
        "{command}: shard {}/{} ({}) of the objects of {}: {}",
        shard.index,
        shard.count,
        shard.order.name(),
        labels.display(),
        if runs.is_empty() {
            "none (more shards than objects)".to_string()
        } else {
            runs.iter()
                .map(|r| r.dir.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        }
    );
    let threads = args.threads.count()?;
    for run in runs {
        let inputs = RunInputs::new(
            Some(&labels),
            Some(run.object),
            args.source.data.as_deref(),
            args.source.objects.as_deref(),
        );
        let from = warm_start_policy(args.from.as_deref(), Some(run.object))?;
        let (lock, cfg, start) = start_or_resume(&run.dir, &cfg, &inputs, from)?;
        train_run(&run.dir, lock, cfg, &inputs, threads, start, command)?;
    }
    Ok(())
}

/// Trains the run in `dir` to its configured iterations, printing a progress line each.
fn train_run(
    dir: &Path,
    lock: RunLock,
    cfg: TrainConfig,
    inputs: &RunInputs,
    threads: usize,
    start: Start,
    command: &str,
) -> anyhow::Result<()> {
    let resumed = matches!(start, Start::Resume);
    let mut trainer = Trainer::open(dir, lock, cfg, inputs, threads, start)?;
    let cfg = trainer.config();
    eprintln!(
        "{command}: {} labels × {} = {} envs, {} steps/episode, {threads} threads, run dir {}",
        trainer.labels(),
        cfg.envs_per_label,
        trainer.envs(),
        cfg.task.episode_steps(),
        dir.display()
    );
    if resumed {
        eprintln!("resuming at iteration {}", trainer.iteration());
    }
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
