//! `dgrasp generate`: a motion dataset from a policy (or a zoo) and labels
//! ([`crate::run::generate::generate`]): K targets per label from a goal space, each run as grasp + ψ and
//! written as a sequence (episode npz, GraspXL's layout, JSON), resumable and shardable, with
//! an index.

use crate::cli::label_source::LabelSource;
use crate::cli::progress::Progress;
use crate::cli::threads::Threads;
use crate::run::evaluate_motion::MOTION_EVAL_STEPS;
use crate::run::generate::{generate, GenerateEvent, Generation, GoalFlags};
use crate::run::sequences::SequenceEntry;
use crate::shard::{Shard, ShardOrder};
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
    /// `ranges`: lower displacement bound per world axis (m), `x,y,z` (each at most the upper
    /// bound, both within ±2 m).
    #[arg(
        long,
        value_delimiter = ',',
        num_args = 3,
        allow_negative_numbers = true
    )]
    position_min: Option<Vec<f64>>,
    /// `ranges`: upper displacement bound per world axis (m), `x,y,z` (within ±2 m).
    #[arg(
        long,
        value_delimiter = ',',
        num_args = 3,
        allow_negative_numbers = true
    )]
    position_max: Option<Vec<f64>>,
    /// `ranges`: lower bound of each Euler XYZ angle (rad; at most the upper bound, within ±2π).
    #[arg(long, allow_negative_numbers = true)]
    angle_min: Option<f64>,
    /// `ranges`: upper bound of each Euler XYZ angle (rad; within ±2π).
    #[arg(long, allow_negative_numbers = true)]
    angle_max: Option<f64>,
    /// Targets (sequences) per label (1 to 100,000).
    #[arg(long, default_value_t = 1, value_parser = crate::cli::count_in(1, 100000))]
    per_label: usize,
    /// Seed of the target draws (any 64-bit whole number; a label's targets depend only on it
    /// and the label).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Control steps of the motion phase (the reference's evaluation length by default; 1 to 100,000).
    #[arg(long, default_value_t = MOTION_EVAL_STEPS, value_parser = crate::cli::count_in(1, 100000))]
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
    /// Sequences simulated together (1 to 4,096).
    #[arg(long, default_value_t = 32, value_parser = crate::cli::count_in(1, 4096))]
    batch: usize,
    #[command(flatten)]
    threads: Threads,
    /// Generate one shard of the labels: `I/N` or `slurm`; the shard's index is
    /// `index.shard-I-of-N.{json,csv}` (a later unsharded run skips everything and writes the
    /// whole `index.{json,csv}`).
    #[arg(long)]
    shard: Option<String>,
    /// How labels are dealt to shards.
    #[arg(long, value_enum, default_value_t = ShardOrder::Contiguous)]
    shard_order: ShardOrder,
}

/// Runs `dgrasp generate`.
pub fn run(a: GenerateArgs) -> anyhow::Result<()> {
    let data = a.source.data_dir();
    let goals = GoalFlags {
        targets: a.targets.clone(),
        position_min: a.position_min.as_deref().map(three),
        position_max: a.position_max.as_deref().map(three),
        angle_min: a.angle_min,
        angle_max: a.angle_max,
    }
    .goal_space(data.as_deref())?;
    let shard = match &a.shard {
        Some(spec) => Some(Shard::parse(spec, a.shard_order, |k| {
            std::env::var(k).ok()
        })?),
        None => None,
    };
    let g = Generation {
        policy: a.policy.clone(),
        labels: a.source.label_file()?,
        object: a.source.object,
        objects: a.source.objects.clone(),
        data,
        goals,
        per_label: a.per_label,
        seed: a.seed,
        motion_steps: a.motion_steps,
        static_grasp: a.static_grasp,
        drop_failures: a.drop_failures,
        out: a.out.clone(),
        batch: a.batch,
        threads: a.threads.count()?,
        shard,
    };
    let mut progress = None;
    generate(&g, &mut |event| match event {
        GenerateEvent::Planned {
            labels,
            todo,
            present,
        } => {
            eprintln!(
                "generate: {labels} labels × {} targets = {} sequences into {} ({present} already there){}",
                g.per_label,
                labels * g.per_label,
                g.out.display(),
                shard.map_or(String::new(), |s| format!(
                    ", shard {}/{} ({})",
                    s.index,
                    s.count,
                    s.order.name()
                ))
            );
            progress = Some(Progress::new("sequences", todo, 0));
        }
        GenerateEvent::NoPolicy { object, labels } => eprintln!(
            "object {object}: no policy in {}; its {labels} labels are not generated",
            g.policy.display()
        ),
        GenerateEvent::Generated { done, held, .. } => {
            if let Some(p) = &progress {
                p.report(done, &format!("held {held}/{done}"));
            }
        }
        GenerateEvent::Indexed {
            entries,
            generated,
            index,
        } => print_summary(entries, generated, index),
    })
}

/// The three values of a `x,y,z` flag (clap ensures there are three).
fn three(v: &[f64]) -> [f64; 3] {
    [v[0], v[1], v[2]]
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
