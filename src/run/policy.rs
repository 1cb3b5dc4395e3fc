//! Loading a trained policy: a run or policy directory (its `policy.json` and `config.json`),
//! or a policy or checkpoint file inside one.

use crate::data::labels::GraspLabel;
use crate::env::vec_env::VecEnv;
use crate::rl::checkpoint::{read_json, PolicySnapshot};
use crate::run::config::{mesh_collision, TrainConfig};
use crate::sim::hand_model::HandModel;
use std::path::{Path, PathBuf};

/// File in a learned-ψ run dir holding the wrist (motion) policy; its `policy.json` is the
/// frozen grasp policy it was trained with.
pub const MOTION_POLICY_FILE: &str = "motion_policy.json";

/// The run or policy directory of `path` (a directory, or a policy/checkpoint file inside one).
fn policy_dir(path: &Path) -> PathBuf {
    if path.is_dir() {
        return path.to_path_buf();
    }
    let dir = path.parent().unwrap_or(Path::new("."));
    // A checkpoint sits in <run>/checkpoints/.
    let dir = if dir.ends_with("checkpoints") {
        dir.parent().unwrap_or(dir)
    } else {
        dir
    };
    dir.to_path_buf()
}

/// The policy and the settings it was trained with.
pub fn load_policy(path: &Path) -> anyhow::Result<(PolicySnapshot, TrainConfig)> {
    let dir = policy_dir(path);
    let file = if path.is_dir() {
        path.join("policy.json")
    } else {
        path.to_path_buf()
    };
    let cfg = TrainConfig::read(&dir.join("config.json"))?;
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
    policy
        .validate()
        .map_err(|e| anyhow::anyhow!("{}: {e}", file.display()))?;
    Ok((policy, cfg))
}

/// The learned ψ (wrist policy) of the learned-ψ run at `path` (its [`MOTION_POLICY_FILE`]).
pub fn load_motion_policy(path: &Path) -> anyhow::Result<PolicySnapshot> {
    let file = policy_dir(path).join(MOTION_POLICY_FILE);
    let p: PolicySnapshot = read_json(&file)?;
    p.validate()
        .map_err(|e| anyhow::anyhow!("{}: {e}", file.display()))?;
    Ok(p)
}

/// The environments of one evaluation batch: one per label, with `cfg`'s settings and seed,
/// checked against the policy's observation length.
pub fn eval_env(
    model: &HandModel,
    cfg: &TrainConfig,
    labels: &[GraspLabel],
    data: Option<&Path>,
    threads: usize,
    policy: Option<&PolicySnapshot>,
) -> anyhow::Result<VecEnv> {
    let venv = VecEnv::new(
        model,
        &cfg.sim,
        &cfg.task,
        labels,
        1,
        data,
        mesh_collision(&cfg.mesh_collision)?,
        threads,
        cfg.seed,
    )?;
    if let Some(p) = policy {
        anyhow::ensure!(
            venv.observation_dim() == p.layout.obs_dim,
            "policy expects {} observations, the task gives {}",
            p.layout.obs_dim,
            venv.observation_dim()
        );
    }
    Ok(venv)
}
