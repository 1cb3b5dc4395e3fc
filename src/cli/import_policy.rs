//! `dgrasp import-policy`: a released raisimGymTorch policy (`full_<iteration>.pt`) as a policy
//! directory (`policy.json` + `config.json`) that `dgrasp eval --policy DIR` runs.

use crate::run::policy::import_released_policy;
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

/// Runs `dgrasp import-policy`.
pub fn run(a: ImportPolicyArgs) -> anyhow::Result<()> {
    let imported = import_released_policy(&a.checkpoint, &a.out)?;
    eprintln!(
        "imported {} ({} parameters, mean action std {:.3}) into {}",
        a.checkpoint.display(),
        imported.parameters,
        imported.mean_std,
        a.out.display()
    );
    Ok(())
}
