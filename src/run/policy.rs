//! Loading a trained policy: a run or policy directory (its `policy.json` and `config.json`),
//! or a policy or checkpoint file inside one. A `policy.json` holds the networks itself or
//! names the checkpoint of its directory that holds them ([`PolicyInCheckpoint`]), so a picked
//! entry stores its parameters once.

use crate::data::labels::GraspLabel;
use crate::env::vec_env::VecEnv;
use crate::io::json::{read_json, write_json_atomic};
use crate::rl::checkpoint::PolicySnapshot;
use crate::run::config::{mesh_collision, TrainConfig};
use crate::sim::hand_model::HandModel;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// A `policy.json` whose networks are those of a checkpoint in its directory (how
/// `pick-checkpoint` writes an entry: the checkpoint carries the parameters for `--resume`, and
/// a second copy would double the entry).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicyInCheckpoint {
    /// The checkpoint file, relative to the policy file's directory (e.g.
    /// `checkpoints/latest.json`); it must stay inside that directory.
    pub checkpoint: PathBuf,
}

/// The policy of the checkpoint or policy file `file` (parsed as `value`), following a
/// [`PolicyInCheckpoint`] once, and the file that holds its parameters.
fn policy_of(
    file: &Path,
    value: serde_json::Value,
    follow: bool,
) -> anyhow::Result<(PolicySnapshot, PathBuf)> {
    if value.get("learner").is_some() {
        let ck: crate::rl::checkpoint::Checkpoint<serde_json::Value> =
            serde_json::from_value(value)
                .map_err(|e| anyhow::anyhow!("{}: not a checkpoint: {e}", file.display()))?;
        return Ok((ck.policy(), file.to_path_buf()));
    }
    if value.get("checkpoint").is_some() {
        let link: PolicyInCheckpoint = serde_json::from_value(value).map_err(|e| {
            anyhow::anyhow!(
                "{}: not a policy naming its checkpoint (expected {{\"checkpoint\": \"<file>\"}}): {e}",
                file.display()
            )
        })?;
        anyhow::ensure!(
            follow,
            "{}: names a checkpoint, expected the checkpoint itself",
            file.display()
        );
        anyhow::ensure!(
            link.checkpoint.is_relative()
                && link
                    .checkpoint
                    .components()
                    .all(|c| matches!(c, std::path::Component::Normal(_))),
            "{}: checkpoint {:?}: expected a path inside the policy's directory",
            file.display(),
            link.checkpoint
        );
        let target = file
            .parent()
            .unwrap_or(Path::new("."))
            .join(&link.checkpoint);
        let value: serde_json::Value = read_json(&target)
            .map_err(|e| anyhow::anyhow!("{} names its checkpoint: {e:#}", file.display()))?;
        return policy_of(&target, value, false);
    }
    let policy = serde_json::from_value(value)
        .map_err(|e| anyhow::anyhow!("{}: not a policy: {e}", file.display()))?;
    Ok((policy, file.to_path_buf()))
}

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
    let (policy, holder) = policy_of(&file, value, true)?;
    policy
        .validate()
        .map_err(|e| anyhow::anyhow!("{}: {e}", holder.display()))?;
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

/// What [`import_released_policy`] imported.
#[derive(Clone, Copy, Debug)]
pub struct Imported {
    /// Parameters of the networks and σ.
    pub parameters: usize,
    /// Mean action σ (units of the action scale).
    pub mean_std: f32,
}

/// Imports a released raisimGymTorch checkpoint (`full_<iteration>.pt`) into the new or empty
/// directory `out` as a policy directory: the networks and σ as they are (`policy.json`), this
/// project's default settings (the reference's configuration) as its `config.json`.
pub fn import_released_policy(checkpoint: &Path, out: &Path) -> anyhow::Result<Imported> {
    let holds = std::fs::read_dir(out).is_ok_and(|mut d| d.next().is_some());
    anyhow::ensure!(
        !holds,
        "{}: already holds files; import into a new or empty directory",
        out.display()
    );
    let policy = crate::rl::torch_import::import_raisim_gym_policy(
        checkpoint,
        crate::env::features::FEATURE_DIM,
        crate::env::ACTION_DIM,
    )?;
    std::fs::create_dir_all(out)
        .map_err(|e| anyhow::anyhow!("{}: cannot create: {e}", out.display()))?;
    write_json_atomic(&out.join("policy.json"), &policy)?;
    write_json_atomic(&out.join("config.json"), &TrainConfig::default())?;
    let std = &policy.params[policy.layout.std_offset..];
    Ok(Imported {
        parameters: policy.params.len(),
        mean_std: std.iter().sum::<f32>() / std.len().max(1) as f32,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::json::write_json_atomic;

    /// A policy directory at `dir` (default config) whose `policy.json` is `policy`.
    fn policy_dir_with(dir: &Path, policy: &serde_json::Value) {
        std::fs::create_dir_all(dir.join("checkpoints")).unwrap();
        write_json_atomic(&dir.join("config.json"), &TrainConfig::default()).unwrap();
        std::fs::write(dir.join("policy.json"), policy.to_string()).unwrap();
    }

    #[test]
    fn a_policy_naming_its_checkpoint_loads_the_checkpoints_networks() {
        let tmp = tempfile::tempdir().unwrap();
        let cfg = TrainConfig::default();
        let mut rng = crate::rng::Rng::new(3);
        let ck = crate::rl::checkpoint::Checkpoint {
            iteration: 2,
            learner: crate::rl::optimizer::LearnerState::new(4, 2, &cfg.ppo, &mut rng),
            normalizer: None,
            rng,
            env_rngs: Vec::<u64>::new(),
            env_steps: 10,
        };
        let dir = tmp.path().join("entry");
        policy_dir_with(
            &dir,
            &serde_json::json!({"checkpoint": "checkpoints/latest.json"}),
        );
        write_json_atomic(&dir.join("checkpoints/latest.json"), &ck).unwrap();
        assert_eq!(load_policy(&dir).unwrap().0, ck.policy());

        let err = |link: serde_json::Value| {
            let d = tmp.path().join(format!("bad{}", link.to_string().len()));
            policy_dir_with(&d, &link);
            std::fs::write(
                d.join("checkpoints/link.json"),
                serde_json::json!({"checkpoint": "x.json"}).to_string(),
            )
            .unwrap();
            format!("{:#}", load_policy(&d).unwrap_err())
        };
        let outside = err(serde_json::json!({"checkpoint": "../entry/checkpoints/latest.json"}));
        assert!(
            outside.contains("inside the policy's directory"),
            "{outside}"
        );
        let missing = err(serde_json::json!({"checkpoint": "checkpoints/gone.json"}));
        assert!(
            missing.contains("policy.json names its checkpoint") && missing.contains("gone.json"),
            "{missing}"
        );
        let chained = err(serde_json::json!({"checkpoint": "checkpoints/link.json"}));
        assert!(
            chained.contains("expected the checkpoint itself"),
            "{chained}"
        );
        let extra = err(serde_json::json!({"checkpoint": "c.json", "params": []}));
        assert!(extra.contains("naming its checkpoint"), "{extra}");
    }
}
