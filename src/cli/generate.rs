//! `dgrasp generate`: a motion dataset from a policy (or a zoo) and labels
//! ([`crate::run::generate`]): K targets per label from a goal space, each run as grasp + ψ and
//! written as a sequence (episode npz, GraspXL's layout, JSON), resumable and shardable, with
//! an index.

use crate::cli::label_source::LabelSource;
use crate::cli::progress::Progress;
use crate::data::data_dir::resolve_motion_targets;
use crate::data::labels::GraspLabel;
use crate::data::motion_targets::MotionTarget;
use crate::env::config::{MotionController, MotionPhaseConfig};
use crate::eval::motion::{motion_episodes, MOTION_EVAL_STEPS};
use crate::eval::runner::Controller;
use crate::rl::checkpoint::PolicySnapshot;
use crate::run::config::TrainConfig;
use crate::run::generate::{
    is_done, read_sequences, sequence_name, write_index, write_sequence, GoalSpace, SequenceEntry,
};
use crate::run::labels::load_label_selection;
use crate::run::policy::{eval_env, load_motion_policy, load_policy};
use crate::run::zoo::{zoo_groups, zoo_policies};
use crate::shard::{Shard, ShardOrder};
use crate::sim::hand_model::HandModel;
use std::path::{Path, PathBuf};

/// Arguments of `dgrasp generate`.
#[derive(clap::Args, Debug)]
pub struct GenerateArgs {
    /// A grasp policy (run or policy directory; with a learned ψ, its run) or a zoo of
    /// per-object policies.
    #[arg(long)]
    policy: PathBuf,
    #[command(flatten)]
    source: LabelSource,
    /// Goal space: `easy` or `hard` (targets drawn from the release's `motion_eval_dict_*`), a
    /// motion-target file (npz/pkl with `target_pos`, `ang_noise`), or `ranges` (uniform in
    /// `--position-min/max` and `--angle-min/max`).
    #[arg(long, default_value = "ranges")]
    targets: String,
    /// `ranges`: lower displacement bound per world axis (m), `x,y,z`.
    #[arg(
        long,
        value_delimiter = ',',
        num_args = 3,
        allow_negative_numbers = true
    )]
    position_min: Option<Vec<f64>>,
    /// `ranges`: upper displacement bound per world axis (m), `x,y,z`.
    #[arg(
        long,
        value_delimiter = ',',
        num_args = 3,
        allow_negative_numbers = true
    )]
    position_max: Option<Vec<f64>>,
    /// `ranges`: lower bound of each Euler XYZ angle (rad).
    #[arg(long, allow_negative_numbers = true)]
    angle_min: Option<f64>,
    /// `ranges`: upper bound of each Euler XYZ angle (rad).
    #[arg(long, allow_negative_numbers = true)]
    angle_max: Option<f64>,
    /// Targets (sequences) per label.
    #[arg(long, default_value_t = 1)]
    per_label: usize,
    /// Seed of the target draws (a label's targets depend only on it and the label).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Control steps of the motion phase (the reference's evaluation length by default).
    #[arg(long, default_value_t = MOTION_EVAL_STEPS)]
    motion_steps: usize,
    /// Freeze the fingers by PD in the motion phase ("static grasp").
    #[arg(long)]
    static_grasp: bool,
    /// Write only the sequences in which the object was still held (failures are still listed
    /// in the index, without a file).
    #[arg(long)]
    drop_failures: bool,
    /// Output directory (existing sequences in it are skipped).
    #[arg(long)]
    out: PathBuf,
    /// Sequences simulated together.
    #[arg(long, default_value_t = 32)]
    batch: usize,
    /// Threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Generate one shard of the labels: `I/N` or `slurm`; the shard's index is
    /// `index.shard-I-of-N.{json,csv}` (a later unsharded run skips everything and writes the
    /// whole `index.{json,csv}`).
    #[arg(long)]
    shard: Option<String>,
    /// How labels are dealt to shards.
    #[arg(long, value_enum, default_value_t = ShardOrder::Contiguous)]
    shard_order: ShardOrder,
}

/// One policy's share of the work: its grasp policy, learned ψ, config and (label position,
/// target number) sequences still to generate.
struct Work {
    policy: PolicySnapshot,
    wrist: Option<PolicySnapshot>,
    cfg: TrainConfig,
    sequences: Vec<(usize, usize)>,
}

/// Runs `dgrasp generate`.
pub fn run(a: GenerateArgs) -> anyhow::Result<()> {
    anyhow::ensure!(a.per_label >= 1, "--per-label: expected at least 1");
    let data = a.source.data_dir();
    let labels_path = a.source.label_file()?;
    let (file_index, labels) = load_label_selection(
        &labels_path,
        a.source.object,
        None,
        a.source.objects.as_deref(),
    )?;
    let shard = match &a.shard {
        Some(spec) => Some(Shard::parse(spec, a.shard_order, |k| {
            std::env::var(k).ok()
        })?),
        None => None,
    };
    let positions = shard.map_or_else(|| (0..labels.len()).collect(), |s| s.select(labels.len()));
    let goals = goal_space(&a, data.as_deref())?;
    let targets: Vec<Vec<MotionTarget>> = file_index
        .iter()
        .map(|&l| goals.targets_of(a.seed, l, a.per_label))
        .collect();
    std::fs::create_dir_all(&a.out)
        .map_err(|e| anyhow::anyhow!("{}: cannot create: {e}", a.out.display()))?;
    let work = plan(&a, &labels, &file_index, &positions)?;
    let todo: usize = work.iter().map(|w| w.sequences.len()).sum();
    let total = positions.len() * a.per_label;
    eprintln!(
        "generate: {} labels × {} targets = {total} sequences into {} ({} already there){}",
        positions.len(),
        a.per_label,
        a.out.display(),
        total - todo,
        shard.map_or(String::new(), |s| format!(
            ", shard {}/{} ({})",
            s.index,
            s.count,
            s.order.name()
        ))
    );
    let model = HandModel::builtin_mano();
    let threads = crate::cli::threads_or_all(a.threads);
    let progress = Progress::new("sequences", todo, 0);
    let (mut done, mut held) = (0, 0);
    for w in &work {
        let controller = Controller::Policy(&w.policy);
        let freeze = a.static_grasp || w.cfg.task.motion.freeze_fingers;
        for chunk in w.sequences.chunks(a.batch.max(1)) {
            let part: Vec<GraspLabel> = chunk.iter().map(|&(k, _)| labels[k].clone()).collect();
            let poses: Vec<_> = chunk
                .iter()
                .map(|&(k, t)| {
                    targets[k][t]
                        .target_pose(&labels[k].object_grasp_pose)
                        .isometry()
                })
                .collect();
            let mut venv = eval_env(
                &model,
                &w.cfg,
                &part,
                data.as_deref(),
                threads,
                Some(&w.policy),
            )?;
            let (results, records) = motion_episodes(
                &mut venv,
                &controller,
                w.wrist.as_ref(),
                &poses,
                w.cfg.task.grasp_steps + 1,
                a.motion_steps,
                freeze,
                |i| file_index[chunk[i].0],
                |i| chunk[i].1,
                true,
            )?;
            for ((r, rec), &(k, t)) in results.iter().zip(&records).zip(chunk) {
                write_sequence(&a.out, &labels[k], &targets[k][t], r, rec, !a.drop_failures)?;
                done += 1;
                held += usize::from(r.success);
            }
            progress.report(done, &format!("held {held}/{done}"));
        }
    }
    let present = read_sequences(&a.out)?;
    let (entries, stem): (Vec<SequenceEntry>, String) = match shard {
        Some(s) => {
            let mine: Vec<String> = positions
                .iter()
                .flat_map(|&k| {
                    let label = file_index[k];
                    (0..a.per_label).map(move |t| sequence_name(label, t))
                })
                .collect();
            (
                present
                    .into_iter()
                    .filter(|e| mine.contains(&e.name))
                    .collect(),
                format!("index.shard-{}-of-{}", s.index, s.count),
            )
        }
        None => (present, "index".into()),
    };
    write_index(&a.out, &stem, &entries)?;
    print_summary(&entries, done, &a.out.join(format!("{stem}.json")));
    Ok(())
}

/// The goal space `--targets` names.
fn goal_space(a: &GenerateArgs, data: Option<&Path>) -> anyhow::Result<GoalSpace> {
    let range_flags = a.position_min.is_some()
        || a.position_max.is_some()
        || a.angle_min.is_some()
        || a.angle_max.is_some();
    if a.targets != "ranges" {
        anyhow::ensure!(
            !range_flags,
            "--position-min/max and --angle-min/max go with --targets ranges, not {}",
            a.targets
        );
        let (_, list) = resolve_motion_targets(&a.targets, data)?;
        return Ok(GoalSpace::Listed(list));
    }
    // The defaults are the training motion phase's (the easy ranges).
    let d = MotionPhaseConfig::default();
    let three = |v: &Option<Vec<f64>>, default: [f64; 3]| -> [f64; 3] {
        v.as_ref().map_or(default, |v| [v[0], v[1], v[2]])
    };
    let (position_min, position_max) = (
        three(&a.position_min, d.position_min),
        three(&a.position_max, d.position_max),
    );
    let (angle_min, angle_max) = (
        a.angle_min.unwrap_or(d.angle_min),
        a.angle_max.unwrap_or(d.angle_max),
    );
    let finite = position_min
        .iter()
        .chain(&position_max)
        .all(|x| x.is_finite())
        && angle_min.is_finite()
        && angle_max.is_finite();
    anyhow::ensure!(
        finite,
        "--position-min/max, --angle-min/max: expected finite numbers"
    );
    for k in 0..3 {
        anyhow::ensure!(
            position_min[k] <= position_max[k] && position_max[k] - position_min[k] <= 2.0,
            "--position-min/max: axis {k}: expected min ≤ max within 2 m, got {} and {}",
            position_min[k],
            position_max[k]
        );
    }
    anyhow::ensure!(
        angle_min <= angle_max && angle_max - angle_min <= 2.0 * std::f64::consts::PI,
        "--angle-min/max: expected min ≤ max within 2π, got {angle_min} and {angle_max}"
    );
    Ok(GoalSpace::Ranges {
        position_min,
        position_max,
        angle_min,
        angle_max,
    })
}

/// The sequences still to generate, per policy: one policy for all labels, or a zoo's per
/// object and its shared policy's (objects without a policy are named and left out).
fn plan(
    a: &GenerateArgs,
    labels: &[GraspLabel],
    file_index: &[usize],
    positions: &[usize],
) -> anyhow::Result<Vec<Work>> {
    let todo = |members: &[usize]| -> Vec<(usize, usize)> {
        members
            .iter()
            .filter(|k| positions.contains(k))
            .flat_map(|&k| (0..a.per_label).map(move |t| (k, t)))
            .filter(|&(k, t)| !is_done(&a.out, &sequence_name(file_index[k], t)))
            .collect()
    };
    let wrist_of = |dir: &Path, cfg: &TrainConfig| -> anyhow::Result<Option<PolicySnapshot>> {
        if cfg.task.motion.controller == MotionController::Learned {
            Ok(Some(load_motion_policy(dir)?))
        } else {
            Ok(None)
        }
    };
    match zoo_policies(&a.policy)? {
        Some(zoo) => {
            let first = load_policy(zoo.first())?.1;
            let mut work = Vec::new();
            for g in zoo_groups(&zoo, labels, &first, &[])? {
                let dir = g.dir.as_deref().expect("zoo groups name their directory");
                work.push(Work {
                    wrist: wrist_of(dir, &g.cfg)?,
                    policy: g.policy.expect("zoo groups hold a policy"),
                    sequences: todo(&g.members),
                    cfg: g.cfg,
                });
            }
            for (id, n) in zoo.objects_without_policy(labels) {
                eprintln!(
                    "object {id}: no policy in {}; its {n} labels are not generated",
                    a.policy.display()
                );
            }
            Ok(work)
        }
        None => {
            let (policy, cfg) = load_policy(&a.policy)?;
            Ok(vec![Work {
                wrist: wrist_of(&a.policy, &cfg)?,
                policy,
                sequences: todo(&(0..labels.len()).collect::<Vec<_>>()),
                cfg,
            }])
        }
    }
}

/// The closing lines: sequences generated now, and the index's success, MPE and geodesic error.
fn print_summary(entries: &[SequenceEntry], generated: usize, index: &Path) {
    let n = entries.len().max(1) as f64;
    let held = entries.iter().filter(|e| e.success).count();
    println!(
        "{} sequences ({generated} generated now): held {held} ({:.3}), mean MPE {:.4} m, mean geodesic {:.4} rad; index {}",
        entries.len(),
        held as f64 / n,
        entries.iter().map(|e| e.mpe_m).sum::<f64>() / n,
        entries.iter().map(|e| e.geodesic_rad).sum::<f64>() / n,
        index.display()
    );
}
