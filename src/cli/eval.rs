//! `dgrasp eval`: the grasp stability test of a trained policy on a label file under the
//! reference's protocol (`eval::grasp_test`), as a table per object and JSON (`protocol`,
//! `schedule`; `total.success`, `total.sim_dist_mm`, `total.sim_dist_std_mm`,
//! `total.contact_ratio`, `total.interpenetration_cm3` (the literature's surface-voxel measure),
//! `total.intersection_volume_cm3`, for GT+PD also `total.label_interpenetration_cm3` and
//! `total.label_intersection_volume_cm3` at the label pose, `total.n_labels`; per object the same;
//! `successful_labels`; `per_label`).

use crate::cli::label_source::LabelSource;
use crate::cli::progress::Progress;
use crate::cli::threads::Threads;
use crate::data::episode::EpisodeRecord;
use crate::run::evaluate::{stability_test, EvalInputs, StabilityRequest};
use crate::run::evaluate_motion::{motion_evaluation, MotionRequest, MOTION_EVAL_STEPS};
use crate::shard::{Shard, ShardOrder};
use std::path::{Path, PathBuf};

/// Arguments of `dgrasp eval`.
#[derive(clap::Args, Debug)]
pub struct EvalArgs {
    /// `gt-pd` (the label pose held by PD), `gt-ik` (the label corrected by IK onto the object
    /// surface, then held by PD), `expert` (the scripted expert from the label's initial state:
    /// the fingers driven to the label, the wrist guided), a run directory or a pretrained policy directory
    /// (holding `policy.json` and `config.json`), or a `policy.json`/checkpoint file inside one.
    #[arg(long)]
    policy: PathBuf,
    #[command(flatten)]
    source: LabelSource,
    /// Evaluate this label only (its 0-based index in the file, below the file's label count).
    #[arg(long)]
    label: Option<usize>,
    /// Write the results as JSON to this file.
    #[arg(long)]
    json: Option<PathBuf>,
    #[command(flatten)]
    threads: Threads,
    /// Record every episode into this directory: for the grasp task `episode_NNNN.npz` per
    /// label plus GraspXL's layout; for motion `episode_NNNN_target_TTT.npz`.
    #[arg(long)]
    record: Option<PathBuf>,
    /// What to evaluate: `grasp` (the stability test) or `motion` (grasp, then ψ moves the
    /// object to `--targets`; reports success, MPE and geodesic error).
    #[arg(long, value_enum, default_value_t = Task::Grasp)]
    task: Task,
    /// Motion targets: `easy`, `hard` (the reference's `motion_eval_dict_*` in the data
    /// directory) or an npz file with `target_pos` and `ang_noise`.
    #[arg(long, default_value = "easy")]
    targets: String,
    /// Motion targets per label: label k of the evaluated list gets targets k·N … k·N+N−1
    /// (modulo the number of targets; 1 to 100,000).
    #[arg(long, default_value_t = 1, value_parser = crate::cli::count_in(1, 100000))]
    targets_per_label: usize,
    /// Control steps of the motion phase. The default is the reference's: `runner_motion.py`
    /// (christsa/dgrasp, `env/envs/dgrasp/`) runs 60 + 135 + 50 steps and switches to ψ when
    /// `step > 60`, i.e. 61 grasp steps and 184 ψ steps. The paper's own length is not stated in
    /// the release; this is our reading of its code (1 to 100,000).
    #[arg(long, default_value_t = MOTION_EVAL_STEPS, value_parser = crate::cli::count_in(1, 100000))]
    motion_steps: usize,
    /// Motion: freeze the fingers by PD at their pose at the end of the grasp phase ("static
    /// grasp" row of table 3) instead of letting the policy act. A policy trained with
    /// `task.motion.freeze_fingers` is evaluated so without it.
    #[arg(long)]
    static_grasp: bool,
    /// Measure interpenetration with the visual meshes of this URDF (e.g.
    /// `../shared/data/mano/mano_mean.urdf`, the MANO link STLs); default: the built-in hand's
    /// collision shapes.
    #[arg(long)]
    hand_meshes: Option<PathBuf>,
    /// Sampling spacing of the interpenetration metric (mm; 0.25 to 20).
    #[arg(long, default_value_t = 1.0)]
    penetration_resolution_mm: f64,
    /// Labels simulated together per batch (the progress bar advances per batch; 1 to 4,096).
    #[arg(long, default_value_t = 32, value_parser = crate::cli::count_in(1, 4096))]
    batch: usize,
    /// Override a setting of the config: the default one for `gt-pd`/`gt-ik`, the policy's own
    /// (`config.json`) for a trained policy, e.g. `--set sim.substeps=6` (the JSON records the
    /// settings used).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    sets: Vec<String>,
    /// Evaluate one shard of the selected labels: `I/N` (0-based I) or `slurm` (the Slurm array
    /// task: `SLURM_ARRAY_TASK_ID` − `SLURM_ARRAY_TASK_MIN` of `SLURM_ARRAY_TASK_COUNT`). The
    /// JSON then holds the shard's labels and a `shard` key; `dgrasp merge` combines the parts.
    #[arg(long)]
    shard: Option<String>,
    /// Stability test: write the contact sheet (six key frames, `render`'s drawing) of the first
    /// label that held to this PNG, so the grasp can be seen without a display.
    #[arg(long)]
    contact_sheet: Option<PathBuf>,
    /// How labels are dealt to shards: `contiguous` blocks or `strided` (every N-th label).
    #[arg(long, value_enum, default_value_t = ShardOrder::Contiguous)]
    shard_order: ShardOrder,
}

/// The evaluation task.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Task {
    /// The grasp stability test (table removal).
    Grasp,
    /// Grasp, then motion synthesis toward a target object pose.
    Motion,
}

/// Arguments of `dgrasp rollout`: one label, one policy, recorded.
#[derive(clap::Args, Debug)]
pub struct RolloutArgs {
    /// The policy (as for `eval`; default: the built-in demo policy).
    #[arg(long, default_value = "assets/pretrained/demo")]
    policy: PathBuf,
    /// Label file (default: the built-in demo set).
    #[arg(long)]
    labels: Option<PathBuf>,
    /// Label index in the file (0-based, below the file's label count).
    #[arg(long, default_value_t = 0)]
    label: usize,
    /// Directory for the recorded episode (npz, plus GraspXL's layout).
    #[arg(long)]
    record: PathBuf,
    /// Reference data directory (meshes; default DGRASP_DATA or ../shared/data).
    #[arg(long)]
    data: Option<PathBuf>,
}

/// Runs `dgrasp rollout`: the stability-test episode of one label, recorded.
pub fn rollout(a: RolloutArgs) -> anyhow::Result<()> {
    run(EvalArgs {
        policy: a.policy,
        source: LabelSource {
            labels: a.labels,
            data: a.data,
            ..LabelSource::default()
        },
        label: Some(a.label),
        json: None,
        threads: Threads::one(),
        record: Some(a.record),
        task: Task::Grasp,
        targets: "easy".into(),
        targets_per_label: 1,
        motion_steps: MOTION_EVAL_STEPS,
        static_grasp: false,
        hand_meshes: None,
        penetration_resolution_mm: 1.0,
        batch: 1,
        sets: Vec::new(),
        shard: None,
        shard_order: ShardOrder::Contiguous,
        contact_sheet: None,
    })
}

/// Runs `dgrasp eval`.
pub fn run(a: EvalArgs) -> anyhow::Result<()> {
    let data = a.source.data_dir();
    let labels_path = a.source.label_file()?;
    let shard = match &a.shard {
        Some(spec) => Some(Shard::parse(spec, a.shard_order, |k| {
            std::env::var(k).ok()
        })?),
        None => None,
    };
    if let Some(s) = shard {
        eprintln!("shard {}/{} ({})", s.index, s.count, s.order.name());
    }
    let inputs = EvalInputs {
        policy: a.policy.clone(),
        labels: labels_path,
        data: data.clone(),
        object: a.source.object,
        label: a.label,
        objects: a.source.objects.clone(),
        sets: a.sets.clone(),
        threads: a.threads.count()?,
        batch: a.batch,
        shard,
    };
    // Outputs that cannot be written are refused before any episode runs.
    if let Some(dir) = &a.record {
        create_dir(dir)?;
    }
    if let Some(json) = &a.json {
        anyhow::ensure!(
            !json.is_dir(),
            "--json {}: a directory; expected the path of the report file",
            json.display()
        );
    }
    if a.task == Task::Motion {
        return run_motion(&a, inputs);
    }
    let request = StabilityRequest {
        inputs,
        hand_meshes: a.hand_meshes.clone(),
        penetration_resolution_mm: a.penetration_resolution_mm,
        record: a.record.is_some() || a.contact_sheet.is_some(),
    };
    let mut progress: Option<Progress> = None;
    let (report, records) = stability_test(&request, &mut |done, total, held| {
        progress
            .get_or_insert_with(|| Progress::new("labels", total, 0))
            .report(done, &format!("success so far {held}/{done}"));
    })?;
    for (id, n) in &report.objects_without_policy {
        eprintln!(
            "object {id}: no policy in {} ({n} labels not evaluated)",
            a.policy.display()
        );
    }
    if let Some(dir) = &a.record {
        write_records(dir, &records)?;
    }
    if let Some(png) = &a.contact_sheet {
        write_contact_sheet(png, report.first_held(), &records, data.as_deref())?;
    }
    print!("{}", report.table());
    if let Some(path) = &a.json {
        report.write(path)?;
        eprintln!("wrote {}", path.display());
    }
    Ok(())
}

/// Writes each recorded episode into `dir` (created before the run) as `episode_NNNN.npz` and
/// in GraspXL's layout as `episode_NNNN.graspxl.npz`.
fn write_records(dir: &Path, records: &[EpisodeRecord]) -> anyhow::Result<()> {
    for r in records {
        r.write(&dir.join(format!("episode_{:04}.npz", r.label)))?;
        r.to_graspxl().write_npz(
            &dir.join(format!("episode_{:04}.graspxl.npz", r.label)),
            &[],
        )?;
    }
    eprintln!("recorded {} episodes in {}", records.len(), dir.display());
    Ok(())
}

/// Renders the contact sheet of the first label that held (`held`: its index and object) to
/// `png`; says so when none held.
fn write_contact_sheet(
    png: &Path,
    held: Option<(usize, u32)>,
    records: &[EpisodeRecord],
    data: Option<&Path>,
) -> anyhow::Result<()> {
    let Some((label, object)) = held else {
        eprintln!(
            "no label held: no contact sheet written to {}",
            png.display()
        );
        return Ok(());
    };
    let record = records
        .iter()
        .find(|r| r.label == label)
        .ok_or_else(|| anyhow::anyhow!("label {label} held but was not recorded"))?;
    let sheet = crate::view::render::episode_contact_sheet(record, data)?;
    if let Some(dir) = png.parent().filter(|d| !d.as_os_str().is_empty()) {
        create_dir(dir)?;
    }
    sheet.write_png(png)?;
    eprintln!(
        "contact sheet of label {label} (object {object}, held) written to {}",
        png.display()
    );
    Ok(())
}

/// Creates the recording directory.
fn create_dir(dir: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir)
        .map_err(|e| anyhow::anyhow!("{}: cannot create: {e}", dir.display()))
}

/// `eval --task motion`: runs [`motion_evaluation`], writes the records, prints the table.
fn run_motion(a: &EvalArgs, inputs: EvalInputs) -> anyhow::Result<()> {
    let request = MotionRequest {
        inputs,
        targets: a.targets.clone(),
        targets_per_label: a.targets_per_label,
        motion_steps: a.motion_steps,
        static_grasp: a.static_grasp,
        record: a.record.is_some(),
    };
    let mut progress: Option<Progress> = None;
    let report = motion_evaluation(
        &request,
        &mut |done, total, held| {
            progress
                .get_or_insert_with(|| Progress::new("episodes", total, 0))
                .report(done, &format!("held so far {held}/{done}"));
        },
        &mut |batch| {
            let Some(dir) = &a.record else {
                return Ok(());
            };
            for r in batch {
                let name = format!("episode_{:04}_target_{:03}.npz", r.label, r.target);
                r.record.write(&dir.join(name))?;
            }
            Ok(())
        },
    )?;
    print!("{}", report.table());
    if let Some(path) = &a.json {
        report.write(path)?;
        eprintln!("wrote {}", path.display());
    }
    Ok(())
}
