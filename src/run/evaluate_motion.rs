//! The motion evaluation as the run layer runs it for `eval --task motion`: one trained policy
//! (with ψ, the learned wrist policy or Flat-RL, as its config says), each selected label paired
//! with motion targets, in batches; the report ([`MotionReport`]) and, when asked, every
//! episode's record.

use crate::data::data_dir::resolve_motion_targets;
use crate::data::episode::EpisodeRecord;
use crate::data::labels::GraspLabel;
use crate::data::motion_targets::MotionTarget;
use crate::env::config::MotionController;
pub use crate::eval::motion::MOTION_EVAL_STEPS;
use crate::eval::motion::{motion_episodes, MotionResult, MotionTotals};
use crate::eval::report::{MotionReport, ReportSource};
use crate::eval::runner::Controller;
use crate::rl::checkpoint::PolicySnapshot;
use crate::run::config::TrainConfig;
use crate::run::evaluate::{EvalInputs, Selection};
use crate::run::policy::{eval_env, load_motion_policy, load_policy};
use crate::run::zoo::zoo_policies;
use crate::sim::hand_model::HandModel;
use nalgebra::Isometry3;
use std::collections::BTreeMap;
use std::path::PathBuf;

/// What to evaluate with the motion task, and how.
#[derive(Clone, Debug)]
pub struct MotionRequest {
    /// The policy (a trained one: run or policy directory, or a policy/checkpoint file), labels
    /// and batching (episodes simulated together).
    pub inputs: EvalInputs,
    /// `easy`, `hard` or a motion-target file.
    pub targets: String,
    /// Targets per label (label k takes targets k·n … k·n + n − 1, cyclically).
    pub targets_per_label: usize,
    /// Control steps of the motion phase.
    pub motion_steps: usize,
    /// Freeze the fingers at the switch ("static grasp"; also when the config says so).
    pub static_grasp: bool,
    /// Keep every episode's record.
    pub record: bool,
}

/// One recorded motion episode, with the label (index in the file) and target it ran.
pub struct MotionRecord {
    /// The label's index in its file.
    pub label: usize,
    /// The target's index in the target file.
    pub target: usize,
    /// The episode.
    pub record: EpisodeRecord,
}

/// The motion evaluation's episodes: each selected label with its targets.
struct Plan {
    labels: Vec<GraspLabel>,
    file_index: Vec<usize>,
    /// (position in `labels`, target index).
    episodes: Vec<(usize, usize)>,
    targets: Vec<MotionTarget>,
    targets_path: PathBuf,
}

/// The trained policy of a motion evaluation, its settings and its wrist policy.
struct Subject {
    policy: PolicySnapshot,
    wrist_policy: Option<PolicySnapshot>,
    cfg: TrainConfig,
}

impl Subject {
    fn load(inputs: &EvalInputs) -> anyhow::Result<Self> {
        let path = &inputs.policy;
        anyhow::ensure!(
            zoo_policies(path)?.is_none(),
            "--task motion evaluates one policy; {} is a zoo (name one object's directory in it)",
            path.display()
        );
        anyhow::ensure!(
            !["gt-pd", "gt-ik", "expert"].contains(&path.as_os_str().to_str().unwrap_or("")),
            "--task motion needs a trained policy, not {}",
            path.display()
        );
        let (policy, cfg) = load_policy(path)?;
        let cfg = cfg.with_sets(&inputs.sets())?;
        cfg.validate()?;
        let wrist_policy = match cfg.task.motion.controller {
            MotionController::Learned => Some(load_motion_policy(path)?),
            _ => None,
        };
        Ok(Self {
            policy,
            wrist_policy,
            cfg,
        })
    }
}

/// Runs the motion evaluation of `req` and returns its report. With `req.record`, each batch's
/// records go to `records` as the batch ends (so they need not all be held); `progress(done,
/// total, held)` is called after every batch.
pub fn motion_evaluation(
    req: &MotionRequest,
    progress: &mut dyn FnMut(usize, usize, usize),
    records: &mut dyn FnMut(Vec<MotionRecord>) -> anyhow::Result<()>,
) -> anyhow::Result<MotionReport> {
    let inputs = &req.inputs;
    let subject = Subject::load(inputs)?;
    let cfg = &subject.cfg;
    let selection = inputs.selection()?;
    let shard = selection.shard.clone();
    let plan = plan(req, selection)?;
    let static_grasp = req.static_grasp || cfg.task.motion.freeze_fingers;
    eprintln!(
        "eval motion: {} labels × {} targets of {} = {} episodes, grasp {} + motion {} steps{}",
        plan.labels.len(),
        req.targets_per_label,
        plan.targets_path.display(),
        plan.episodes.len(),
        cfg.task.grasp_steps + 1,
        req.motion_steps,
        if static_grasp { ", static grasp" } else { "" }
    );
    let results = run_episodes(req, &subject, &plan, static_grasp, progress, records)?;
    let source = inputs.source(Some(ReportSource::policy_fingerprint(
        &subject.policy,
        subject.wrist_policy.as_ref(),
    )))?;
    let report = MotionReport {
        labels: inputs.labels.display().to_string(),
        targets: plan.targets_path.display().to_string(),
        targets_per_label: req.targets_per_label,
        grasp_steps: cfg.task.grasp_steps + 1,
        motion_steps: req.motion_steps,
        static_grasp,
        controller: cfg.task.motion.controller,
        sim: cfg.sim.clone(),
        source,
        shard,
        total: MotionTotals::default(),
        per_object: BTreeMap::new(),
        per_episode: Vec::new(),
    }
    .with_episodes(results);
    Ok(report)
}

/// Memory one planned motion episode holds until the report is written (bytes, estimated: its
/// plan entry, its result and its share of the report's JSON).
const EPISODE_RESULT_BYTES: f64 = 1024.0;

/// The episodes of a selection: label k (its position in the unsharded selection) takes
/// targets k·n … k·n + n − 1 of the target file, cyclically.
fn plan(req: &MotionRequest, selection: Selection) -> anyhow::Result<Plan> {
    let (targets_path, targets) = resolve_motion_targets(&req.targets, req.inputs.data.as_deref())?;
    let per = req.targets_per_label;
    anyhow::ensure!(per >= 1, "--targets-per-label: expected at least 1, got 0");
    crate::memory::ensure_fits(
        &format!(
            "{} labels × --targets-per-label {per}",
            selection.positions.len()
        ),
        selection.positions.len() as f64 * per as f64 * EPISODE_RESULT_BYTES,
    )?;
    let n_targets = targets.len();
    let episodes = selection
        .positions
        .iter()
        .enumerate()
        .flat_map(|(i, &k)| (0..per).map(move |j| (i, (k * per + j) % n_targets)))
        .collect();
    Ok(Plan {
        labels: selection.labels,
        file_index: selection.file_index,
        episodes,
        targets,
        targets_path,
    })
}

/// Every planned episode, in batches of `req.batch`.
fn run_episodes(
    req: &MotionRequest,
    subject: &Subject,
    plan: &Plan,
    static_grasp: bool,
    progress: &mut dyn FnMut(usize, usize, usize),
    records: &mut dyn FnMut(Vec<MotionRecord>) -> anyhow::Result<()>,
) -> anyhow::Result<Vec<MotionResult>> {
    let model = HandModel::builtin_mano();
    let cfg = &subject.cfg;
    let controller = Controller::Policy(&subject.policy);
    let mut results = Vec::new();
    for chunk in plan.episodes.chunks(req.inputs.batch.max(1)) {
        let part: Vec<GraspLabel> = chunk.iter().map(|&(k, _)| plan.labels[k].clone()).collect();
        let poses: Vec<Isometry3<f64>> = chunk
            .iter()
            .map(|&(k, t)| {
                plan.targets[t]
                    .target_pose(&plan.labels[k].object_grasp_pose)
                    .isometry()
            })
            .collect();
        let (data, threads) = (req.inputs.data.as_deref(), req.inputs.threads);
        let mut venv = eval_env(&model, cfg, &part, data, threads, Some(&subject.policy))?;
        let (r, recs) = motion_episodes(
            &mut venv,
            &controller,
            subject.wrist_policy.as_ref(),
            &poses,
            // runner_motion.py:319 switches to ψ when `step > pre_grasp_steps`.
            cfg.task.grasp_steps + 1,
            req.motion_steps,
            static_grasp,
            |i| plan.file_index[chunk[i].0],
            |i| chunk[i].1,
            req.record,
        )?;
        if req.record {
            records(
                r.iter()
                    .zip(recs)
                    .map(|(res, record)| MotionRecord {
                        label: res.label,
                        target: res.target,
                        record,
                    })
                    .collect(),
            )?;
        }
        results.extend(r);
        let held = results.iter().filter(|r| r.success).count();
        progress(results.len(), plan.episodes.len(), held);
    }
    Ok(results)
}
