//! Generated datasets (`dgrasp generate`): for every label, K motion targets drawn from a goal
//! space, each run as grasp + motion (the policy's grasp phase, then ψ or the learned ψ moves the
//! object), and written as a sequence ([`crate::run::sequences`]). Sequences already in the
//! output directory are skipped, so a run that was stopped continues; `generate.json` records
//! what made the directory (policy, labels, goal space, seed, schedule), and a run with other
//! settings is refused rather than mixed into it.

use crate::data::data_dir::resolve_motion_targets;
use crate::data::labels::GraspLabel;
use crate::data::motion_targets::MotionTarget;
use crate::env::config::{MotionController, MotionPhaseConfig};
use crate::eval::motion::motion_episodes;
use crate::eval::runner::Controller;
use crate::io::json::{file_fingerprint, fnv1a64, read_json, write_json_atomic};
use crate::rl::checkpoint::PolicySnapshot;
use crate::rng::Rng;
use crate::run::config::TrainConfig;
use crate::run::labels::load_label_selection;
use crate::run::policy::{eval_env, load_motion_policy, load_policy};
use crate::run::sequences::{
    is_done, read_sequences, sequence_name, write_index, write_sequence, SequenceEntry,
};
use crate::run::zoo::{zoo_groups, zoo_policies};
use crate::shard::Shard;
use crate::sim::hand_model::HandModel;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The file in a dataset directory recording what made it.
pub const MANIFEST_FILE: &str = "generate.json";

/// Where motion targets come from.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub enum GoalSpace {
    /// Drawn uniformly from a list (the release's `motion_eval_dict_{easy,hard}`, or a file).
    Listed(#[serde(serialize_with = "listed_targets")] Vec<MotionTarget>),
    /// Displacement uniform per world axis in `[position_min, position_max]` (m), each Euler XYZ
    /// angle uniform in `[angle_min, angle_max]` (rad).
    Ranges {
        /// Lower displacement bound (m).
        position_min: [f64; 3],
        /// Upper displacement bound (m).
        position_max: [f64; 3],
        /// Lower angle bound (rad).
        angle_min: f64,
        /// Upper angle bound (rad).
        angle_max: f64,
    },
}

impl GoalSpace {
    /// The `per_label` targets of label `label` (its index in the label file), drawn with a
    /// generator seeded by `seed` and the label, so that a label's targets do not depend on
    /// which other labels are generated with it (shards, resumed runs).
    pub fn targets_of(&self, seed: u64, label: usize, per_label: usize) -> Vec<MotionTarget> {
        let mut rng = Rng::new(
            seed.wrapping_mul(0x9E37_79B9_7F4A_7C15)
                .wrapping_add(label as u64 + 1),
        );
        (0..per_label)
            .map(|_| match self {
                Self::Listed(list) => {
                    let k = ((rng.uniform() * list.len() as f64) as usize).min(list.len() - 1);
                    list[k]
                }
                Self::Ranges {
                    position_min,
                    position_max,
                    angle_min,
                    angle_max,
                } => {
                    let mut u = |lo: f64, hi: f64| lo + (hi - lo) * rng.uniform();
                    MotionTarget {
                        displacement: std::array::from_fn(|k| u(position_min[k], position_max[k])),
                        rotation_euler_xyz: std::array::from_fn(|_| u(*angle_min, *angle_max)),
                    }
                }
            })
            .collect()
    }
}

/// A listed goal space as `[[dx, dy, dz, rx, ry, rz], …]` (m, rad) in the manifest.
fn listed_targets<S: serde::Serializer>(list: &[MotionTarget], s: S) -> Result<S::Ok, S::Error> {
    let rows: Vec<[f64; 6]> = list
        .iter()
        .map(|t| {
            let (d, r) = (t.displacement, t.rotation_euler_xyz);
            [d[0], d[1], d[2], r[0], r[1], r[2]]
        })
        .collect();
    rows.serialize(s)
}

/// The goal-space flags of `generate`: `targets` is `easy`, `hard`, a motion-target file, or
/// `ranges`, which takes the four bounds (each defaulting to the training motion phase's).
#[derive(Clone, Debug, Default)]
pub struct GoalFlags {
    /// `easy`, `hard`, a file, or `ranges`.
    pub targets: String,
    /// Lower displacement bound per world axis (m).
    pub position_min: Option<[f64; 3]>,
    /// Upper displacement bound per world axis (m).
    pub position_max: Option<[f64; 3]>,
    /// Lower bound of each Euler XYZ angle (rad).
    pub angle_min: Option<f64>,
    /// Upper bound of each Euler XYZ angle (rad).
    pub angle_max: Option<f64>,
}

impl GoalFlags {
    /// The goal space the flags name, motion-target files read from `data` by short name;
    /// bounds are checked (finite, min ≤ max, within 2 m and 2π).
    pub fn goal_space(&self, data: Option<&Path>) -> anyhow::Result<GoalSpace> {
        let range_flags = self.position_min.is_some()
            || self.position_max.is_some()
            || self.angle_min.is_some()
            || self.angle_max.is_some();
        if self.targets != "ranges" {
            anyhow::ensure!(
                !range_flags,
                "--position-min/max and --angle-min/max go with --targets ranges, not {}",
                self.targets
            );
            let (_, list) = resolve_motion_targets(&self.targets, data)?;
            return Ok(GoalSpace::Listed(list));
        }
        let d = MotionPhaseConfig::default();
        let position_min = self.position_min.unwrap_or(d.position_min);
        let position_max = self.position_max.unwrap_or(d.position_max);
        let angle_min = self.angle_min.unwrap_or(d.angle_min);
        let angle_max = self.angle_max.unwrap_or(d.angle_max);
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
        let reach = crate::data::motion_targets::MAX_TARGET_DISPLACEMENT_M;
        for k in 0..3 {
            anyhow::ensure!(
                position_min[k] <= position_max[k]
                    && position_min[k].abs() <= reach
                    && position_max[k].abs() <= reach,
                "--position-min/max: axis {k}: expected min ≤ max within ±{reach} m, got {} and {}",
                position_min[k],
                position_max[k]
            );
        }
        let turn = 2.0 * std::f64::consts::PI;
        anyhow::ensure!(
            angle_min <= angle_max && angle_min.abs() <= turn && angle_max.abs() <= turn,
            "--angle-min/max: expected min ≤ max within ±2π, got {angle_min} and {angle_max}"
        );
        Ok(GoalSpace::Ranges {
            position_min,
            position_max,
            angle_min,
            angle_max,
        })
    }
}

/// One `generate` run: what to generate and where.
#[derive(Clone, Debug)]
pub struct Generation {
    /// A grasp policy (run or policy directory; with a learned ψ, its run) or a zoo.
    pub policy: PathBuf,
    /// The label file.
    pub labels: PathBuf,
    /// Only this object's labels.
    pub object: Option<u32>,
    /// Extra objects the labels may refer to.
    pub objects: Option<PathBuf>,
    /// The data directory (meshes).
    pub data: Option<PathBuf>,
    /// Where the targets come from.
    pub goals: GoalSpace,
    /// Targets (sequences) per label (≥ 1).
    pub per_label: usize,
    /// Seed of the target draws.
    pub seed: u64,
    /// Control steps of the motion phase.
    pub motion_steps: usize,
    /// Freeze the fingers by PD in the motion phase.
    pub static_grasp: bool,
    /// Write files only for sequences that held.
    pub drop_failures: bool,
    /// Output directory.
    pub out: PathBuf,
    /// Sequences simulated together.
    pub batch: usize,
    /// Threads.
    pub threads: usize,
    /// One shard of the labels.
    pub shard: Option<Shard>,
}

/// What made a dataset directory: everything that decides a sequence's content. A later run
/// into the directory must agree (shards, batch size, threads and the number of targets per
/// label may differ: a label's first K targets are the same for any larger K).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct Manifest {
    /// FNV-1a 64 of the policies' networks and settings, in the order they are used.
    policy_fingerprint: String,
    /// The label file as given (for the reader).
    labels: PathBuf,
    /// FNV-1a 64 of the label file's bytes.
    labels_fingerprint: String,
    object: Option<u32>,
    goal_space: serde_json::Value,
    seed: u64,
    motion_steps: usize,
    static_grasp: bool,
    drop_failures: bool,
}

/// What happened, for the caller to report.
pub enum GenerateEvent<'a> {
    /// The plan: labels selected, targets per label, sequences already in the directory.
    Planned {
        /// Labels of this run (this shard's).
        labels: usize,
        /// Sequences still to generate.
        todo: usize,
        /// Sequences of this run already there.
        present: usize,
    },
    /// An object of the labels has no policy in the zoo; its labels are left out.
    NoPolicy {
        /// Object id.
        object: u32,
        /// Its labels.
        labels: usize,
    },
    /// Sequences generated so far in this run, of which held.
    Generated {
        /// Generated so far.
        done: usize,
        /// Of them held at the end.
        held: usize,
        /// The sequences still to generate when the run began.
        todo: usize,
    },
    /// The index written.
    Indexed {
        /// The index's entries.
        entries: &'a [SequenceEntry],
        /// Sequences generated in this run.
        generated: usize,
        /// The index file.
        index: &'a Path,
    },
}

/// One policy's share of the work: its grasp policy, learned ψ, config and (label position,
/// target number) sequences still to generate.
struct Work {
    policy: PolicySnapshot,
    wrist: Option<PolicySnapshot>,
    cfg: TrainConfig,
    sequences: Vec<(usize, usize)>,
}

/// Memory one planned sequence holds until the index is written (bytes, estimated: its target,
/// its plan entry and its index row).
const SEQUENCE_PLAN_BYTES: f64 = 512.0;

/// Runs `g`: plans the sequences not yet in `g.out`, checks the directory's manifest (or
/// writes it), simulates them in batches, writes each sequence and then the index (the
/// shard's, or the whole one); `report` hears of each stage.
pub fn generate(g: &Generation, report: &mut dyn FnMut(GenerateEvent)) -> anyhow::Result<()> {
    anyhow::ensure!(g.per_label >= 1, "--per-label: expected at least 1");
    let (file_index, labels) =
        load_label_selection(&g.labels, g.object, None, g.objects.as_deref())?;
    let positions = g
        .shard
        .map_or_else(|| (0..labels.len()).collect(), |s| s.select(labels.len()));
    // Every label's targets and index rows are held until the index is written.
    crate::memory::ensure_fits(
        &format!("{} labels × --per-label {}", labels.len(), g.per_label),
        labels.len() as f64 * g.per_label as f64 * SEQUENCE_PLAN_BYTES,
    )?;
    let targets: Vec<Vec<MotionTarget>> = file_index
        .iter()
        .map(|&l| g.goals.targets_of(g.seed, l, g.per_label))
        .collect();
    std::fs::create_dir_all(&g.out)
        .map_err(|e| anyhow::anyhow!("{}: cannot create: {e}", g.out.display()))?;
    let work = plan(g, &labels, &file_index, &positions, report)?;
    check_manifest(g, &work)?;
    let todo: usize = work.iter().map(|w| w.sequences.len()).sum();
    report(GenerateEvent::Planned {
        labels: positions.len(),
        todo,
        present: positions.len() * g.per_label - todo,
    });
    let model = HandModel::builtin_mano();
    let (mut done, mut held) = (0, 0);
    for w in &work {
        let controller = Controller::Policy(&w.policy);
        let freeze = g.static_grasp || w.cfg.task.motion.freeze_fingers;
        for chunk in w.sequences.chunks(g.batch.max(1)) {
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
                g.data.as_deref(),
                g.threads,
                Some(&w.policy),
            )?;
            let (results, records) = motion_episodes(
                &mut venv,
                &controller,
                w.wrist.as_ref(),
                &poses,
                w.cfg.task.grasp_steps + 1,
                g.motion_steps,
                freeze,
                |i| file_index[chunk[i].0],
                |i| chunk[i].1,
                true,
            )?;
            for ((r, rec), &(k, t)) in results.iter().zip(&records).zip(chunk) {
                write_sequence(&g.out, &labels[k], &targets[k][t], r, rec, !g.drop_failures)?;
                done += 1;
                held += usize::from(r.success);
            }
            report(GenerateEvent::Generated { done, held, todo });
        }
    }
    let present = read_sequences(&g.out)?;
    let (entries, stem): (Vec<SequenceEntry>, String) = match g.shard {
        Some(s) => {
            let mine: Vec<String> = positions
                .iter()
                .flat_map(|&k| {
                    let label = file_index[k];
                    (0..g.per_label).map(move |t| sequence_name(label, t))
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
    write_index(&g.out, &stem, &entries)?;
    report(GenerateEvent::Indexed {
        entries: &entries,
        generated: done,
        index: &g.out.join(format!("{stem}.json")),
    });
    Ok(())
}

/// Refuses a directory made with other settings than `g`'s (its `generate.json`), or records
/// `g`'s in a new one.
fn check_manifest(g: &Generation, work: &[Work]) -> anyhow::Result<()> {
    let mut policies = Vec::new();
    for w in work {
        policies.extend(serde_json::to_vec(&(&w.policy, &w.wrist, &w.cfg))?);
    }
    let now = Manifest {
        policy_fingerprint: fnv1a64(&policies),
        labels: g.labels.clone(),
        labels_fingerprint: file_fingerprint(&g.labels)?,
        object: g.object,
        goal_space: serde_json::to_value(&g.goals)?,
        seed: g.seed,
        motion_steps: g.motion_steps,
        static_grasp: g.static_grasp,
        drop_failures: g.drop_failures,
    };
    let path = g.out.join(MANIFEST_FILE);
    if !path.exists() {
        return write_json_atomic(&path, &now);
    }
    let was: Manifest = read_json(&path)?;
    let fields = [
        (
            "policy (fingerprint of its networks and settings)",
            was.policy_fingerprint,
            now.policy_fingerprint,
        ),
        (
            "label file (fingerprint of its bytes)",
            was.labels_fingerprint,
            now.labels_fingerprint,
        ),
        (
            "--object",
            format!("{:?}", was.object),
            format!("{:?}", now.object),
        ),
        (
            "goal space (--targets and its bounds)",
            was.goal_space.to_string(),
            now.goal_space.to_string(),
        ),
        ("--seed", was.seed.to_string(), now.seed.to_string()),
        (
            "--motion-steps",
            was.motion_steps.to_string(),
            now.motion_steps.to_string(),
        ),
        (
            "--static-grasp",
            was.static_grasp.to_string(),
            now.static_grasp.to_string(),
        ),
        (
            "--drop-failures",
            was.drop_failures.to_string(),
            now.drop_failures.to_string(),
        ),
    ];
    for (name, a, b) in fields {
        anyhow::ensure!(
            a == b,
            "{}: made by generate with another {name} ({a}, now {b}); generate into a new \
             --out, or with the same settings to continue it",
            g.out.display()
        );
    }
    Ok(())
}

/// The sequences still to generate, per policy: one policy for all labels, or a zoo's per
/// object and its shared policy's (objects without a policy are reported and left out).
fn plan(
    g: &Generation,
    labels: &[GraspLabel],
    file_index: &[usize],
    positions: &[usize],
    report: &mut dyn FnMut(GenerateEvent),
) -> anyhow::Result<Vec<Work>> {
    let todo = |members: &[usize]| -> Vec<(usize, usize)> {
        members
            .iter()
            .filter(|k| positions.contains(k))
            .flat_map(|&k| (0..g.per_label).map(move |t| (k, t)))
            .filter(|&(k, t)| !is_done(&g.out, &sequence_name(file_index[k], t)))
            .collect()
    };
    let wrist_of = |dir: &Path, cfg: &TrainConfig| -> anyhow::Result<Option<PolicySnapshot>> {
        if cfg.task.motion.controller == MotionController::Learned {
            Ok(Some(load_motion_policy(dir)?))
        } else {
            Ok(None)
        }
    };
    match zoo_policies(&g.policy)? {
        Some(zoo) => {
            let first = load_policy(zoo.first())?.1;
            let mut work = Vec::new();
            for group in zoo_groups(&zoo, labels, &first, &[])? {
                let dir = group
                    .dir
                    .as_deref()
                    .ok_or_else(|| anyhow::anyhow!("a zoo group without its directory"))?;
                let policy = group
                    .policy
                    .ok_or_else(|| anyhow::anyhow!("{}: no policy", dir.display()))?;
                work.push(Work {
                    wrist: wrist_of(dir, &group.cfg)?,
                    policy,
                    sequences: todo(&group.members),
                    cfg: group.cfg,
                });
            }
            for (object, n) in zoo.objects_without_policy(labels) {
                report(GenerateEvent::NoPolicy { object, labels: n });
            }
            Ok(work)
        }
        None => {
            let (policy, cfg) = load_policy(&g.policy)?;
            Ok(vec![Work {
                wrist: wrist_of(&g.policy, &cfg)?,
                policy,
                sequences: todo(&(0..labels.len()).collect::<Vec<_>>()),
                cfg,
            }])
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_labels_targets_depend_only_on_the_seed_and_the_label() {
        let ranges = GoalSpace::Ranges {
            position_min: [-0.1, -0.1, 0.0],
            position_max: [0.1, 0.1, 0.2],
            angle_min: 0.0,
            angle_max: 0.5,
        };
        let a = ranges.targets_of(3, 7, 4);
        assert_eq!(a, ranges.targets_of(3, 7, 4));
        assert_ne!(a, ranges.targets_of(3, 8, 4));
        assert_ne!(a, ranges.targets_of(4, 7, 4));
        for t in &a {
            assert!(t.displacement[2] >= 0.0 && t.displacement[2] <= 0.2);
            assert!(t.rotation_euler_xyz.iter().all(|x| (0.0..=0.5).contains(x)));
        }
        let listed = GoalSpace::Listed(a.clone());
        assert!(listed.targets_of(1, 0, 10).iter().all(|t| a.contains(t)));
    }
}
