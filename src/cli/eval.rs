//! `dgrasp eval`: the grasp stability test of a trained policy on a label file, as a table per
//! object and JSON (`total.success`, `total.sim_dist_mm`, `total.sim_dist_std_mm`,
//! `total.contact_ratio`, `total.n_labels`; per object the same; `successful_labels`).

use crate::cli::train_grasp::{load_labels, mesh_collision, TrainConfig, DEMO_LABELS};
use crate::env::vec_env::VecEnv;
use crate::eval::grasp_test::{GraspTestResult, GraspTestTotals};
use crate::eval::runner::{grasp_stability, Controller, GT_PD_SETTLE_STEPS};
use crate::rl::checkpoint::{read_json, PolicySnapshot};
use crate::sim::hand_model::HandModel;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Arguments of `dgrasp eval`.
#[derive(clap::Args, Debug)]
pub struct EvalArgs {
    /// `gt-pd` (the label pose held by PD), a run directory or a pretrained policy directory
    /// (holding `policy.json` and `config.json`), or a `policy.json`/checkpoint file inside one.
    #[arg(long)]
    policy: PathBuf,
    /// Label file (npz or pkl; default: the built-in demo set).
    #[arg(long)]
    labels: Option<PathBuf>,
    /// Reference data directory (meshes; default DGRASP_DATA or ../shared/data).
    #[arg(long)]
    data: Option<PathBuf>,
    /// Evaluate the labels of this object id only.
    #[arg(long)]
    object: Option<u32>,
    /// Write the results as JSON to this file.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Record every episode (npz per label, plus GraspXL's layout) into this directory.
    #[arg(long)]
    record: Option<PathBuf>,
    /// For `gt-pd`: override a setting of the default config, e.g. `--set sim.dt=0.00222`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    sets: Vec<String>,
}

/// The policy and the settings it was trained with.
fn load_policy(path: &Path) -> anyhow::Result<(PolicySnapshot, TrainConfig)> {
    let (dir, file) = if path.is_dir() {
        (path.to_path_buf(), path.join("policy.json"))
    } else {
        let dir = path.parent().unwrap_or(Path::new("."));
        // A checkpoint sits in <run>/checkpoints/.
        let dir = if dir.ends_with("checkpoints") {
            dir.parent().unwrap_or(dir)
        } else {
            dir
        };
        (dir.to_path_buf(), path.to_path_buf())
    };
    let cfg: TrainConfig = read_json(&dir.join("config.json"))?;
    let value: serde_json::Value = read_json(&file)?;
    let policy = if value.get("learner").is_some() {
        let ck: crate::rl::checkpoint::Checkpoint<serde_json::Value> =
            serde_json::from_value(value)
                .map_err(|e| anyhow::anyhow!("{}: not a checkpoint: {e}", file.display()))?;
        ck.policy()
    } else {
        serde_json::from_value(value)
            .map_err(|e| anyhow::anyhow!("{}: not a policy: {e}", file.display()))?
    };
    Ok((policy, cfg))
}

/// Runs `dgrasp eval`.
pub fn run(a: EvalArgs) -> anyhow::Result<()> {
    let gt_pd = a.policy.as_os_str() == "gt-pd";
    let (policy, cfg) = if gt_pd {
        let mut value = serde_json::to_value(TrainConfig::default())?;
        for s in &a.sets {
            crate::cli::train_grasp::apply_set(&mut value, s)?;
        }
        (None, serde_json::from_value(value)?)
    } else {
        let (p, c) = load_policy(&a.policy)?;
        (Some(p), c)
    };
    let labels_path = a.labels.unwrap_or_else(|| PathBuf::from(DEMO_LABELS));
    let labels = load_labels(&labels_path, a.object)?;
    let data = a.data.or_else(crate::data::default_data_dir);
    let threads = crate::cli::threads_or_all(a.threads);
    let model = HandModel::builtin_mano();
    let mut venv = VecEnv::new(
        &model,
        &cfg.sim,
        &cfg.task,
        &labels,
        1,
        data.as_deref(),
        mesh_collision(&cfg.mesh_collision)?,
        threads,
        cfg.seed,
    )?;
    if let Some(p) = &policy {
        anyhow::ensure!(
            venv.observation_dim() == p.layout.obs_dim,
            "policy expects {} observations, the task gives {}",
            p.layout.obs_dim,
            venv.observation_dim()
        );
    }
    eprintln!(
        "eval: {} labels of {}, {} then test {} steps",
        labels.len(),
        labels_path.display(),
        if gt_pd {
            format!("GT+PD settle {GT_PD_SETTLE_STEPS}")
        } else {
            format!("grasp {}", cfg.task.grasp_steps)
        },
        cfg.task.trail_steps
    );
    let controller = match &policy {
        Some(p) => Controller::Policy(p),
        None => Controller::HoldLabel,
    };
    let (results, records) = grasp_stability(
        &mut venv,
        &controller,
        cfg.task.trail_steps,
        |i| i,
        a.record.is_some(),
    )?;
    if let Some(dir) = &a.record {
        std::fs::create_dir_all(dir)
            .map_err(|e| anyhow::anyhow!("{}: cannot create: {e}", dir.display()))?;
        for r in &records {
            r.write(&dir.join(format!("episode_{:04}.npz", r.label)))?;
            r.to_graspxl().write_npz(
                &dir.join(format!("episode_{:04}.graspxl.npz", r.label)),
                &[],
            )?;
        }
        eprintln!("recorded {} episodes in {}", records.len(), dir.display());
    }
    let report = report(&results, &labels_path);
    print_table(&report);
    if let Some(path) = a.json {
        std::fs::write(&path, serde_json::to_string_pretty(&report)? + "\n")
            .map_err(|e| anyhow::anyhow!("{}: cannot write: {e}", path.display()))?;
        eprintln!("wrote {}", path.display());
    }
    Ok(())
}

/// The JSON report.
#[derive(serde::Serialize)]
struct Report {
    labels: String,
    total: GraspTestTotals,
    per_object: BTreeMap<u32, GraspTestTotals>,
    successful_labels: Vec<usize>,
    per_label: Vec<GraspTestResult>,
}

fn report(results: &[GraspTestResult], labels: &Path) -> Report {
    let mut by_object: BTreeMap<u32, Vec<GraspTestResult>> = BTreeMap::new();
    for r in results {
        by_object.entry(r.object).or_default().push(r.clone());
    }
    Report {
        labels: labels.display().to_string(),
        total: GraspTestTotals::of(results),
        per_object: by_object
            .iter()
            .map(|(k, v)| (*k, GraspTestTotals::of(v)))
            .collect(),
        successful_labels: results
            .iter()
            .filter(|r| r.success)
            .map(|r| r.label)
            .collect(),
        per_label: results.to_vec(),
    }
}

fn print_table(r: &Report) {
    println!(
        "{:>8} {:>7} {:>9} {:>18} {:>14}",
        "object", "labels", "success", "SimDist mm (std)", "contact ratio"
    );
    let row = |name: String, t: &GraspTestTotals| {
        println!(
            "{name:>8} {:>7} {:>9.3} {:>10.2} ({:>5.2}) {:>14.3}",
            t.n_labels, t.success, t.sim_dist_mm, t.sim_dist_std_mm, t.contact_ratio
        )
    };
    for (id, t) in &r.per_object {
        row(id.to_string(), t);
    }
    row("total".into(), &r.total);
}
