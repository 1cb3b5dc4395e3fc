//! `dgrasp import-policy`: a released raisimGymTorch policy (`full_<iteration>.pt`) as a policy
//! directory (`policy.json` + `config.json`) that `dgrasp eval --policy DIR` runs.

use crate::env::features::FEATURE_DIM;
use crate::env::ACTION_DIM;
use crate::io::json::write_json_atomic;
use crate::rl::torch_import::import_raisim_gym_policy;
use crate::run::config::TrainConfig;
use std::path::PathBuf;

/// Arguments of `dgrasp import-policy`.
#[derive(clap::Args, Debug)]
pub struct ImportPolicyArgs {
    /// The checkpoint (`torch.save` zip with actor, distribution and critic state dicts).
    checkpoint: PathBuf,
    /// Output policy directory.
    #[arg(long)]
    out: PathBuf,
}

/// Runs `dgrasp import-policy`: the networks and std are taken as they are; the task settings
/// written beside them are this project's defaults (the reference's configuration).
pub fn run(a: ImportPolicyArgs) -> anyhow::Result<()> {
    let holds = std::fs::read_dir(&a.out).is_ok_and(|mut d| d.next().is_some());
    anyhow::ensure!(
        !holds,
        "{}: already holds files; import into a new or empty directory",
        a.out.display()
    );
    let policy = import_raisim_gym_policy(&a.checkpoint, FEATURE_DIM, ACTION_DIM)?;
    std::fs::create_dir_all(&a.out)
        .map_err(|e| anyhow::anyhow!("{}: cannot create: {e}", a.out.display()))?;
    write_json_atomic(&a.out.join("policy.json"), &policy)?;
    write_json_atomic(&a.out.join("config.json"), &TrainConfig::default())?;
    let std = &policy.params[policy.layout.std_offset..];
    eprintln!(
        "imported {} ({} parameters, mean action std {:.3}) into {}",
        a.checkpoint.display(),
        policy.params.len(),
        std.iter().sum::<f32>() / std.len() as f32,
        a.out.display()
    );
    Ok(())
}
