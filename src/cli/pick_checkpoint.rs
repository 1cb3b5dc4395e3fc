//! `dgrasp pick-checkpoint`: one checkpoint of a training run as a policy directory of its own
//! (the policy, the settings, the checkpoint to continue from, the metrics up to it).

use crate::run::run_dir::pick_checkpoint;
use std::path::PathBuf;

/// Arguments of `dgrasp pick-checkpoint`.
#[derive(clap::Args, Debug)]
pub struct PickCheckpointArgs {
    /// The checkpoint: `RUN/checkpoints/iter_NNNNN.json` (or `latest.json`).
    checkpoint: PathBuf,
    /// The new policy directory (must not hold a `policy.json`).
    #[arg(long)]
    out: PathBuf,
}

/// Runs `dgrasp pick-checkpoint`.
pub fn run(a: PickCheckpointArgs) -> anyhow::Result<()> {
    let iteration = pick_checkpoint(&a.checkpoint, &a.out)?;
    eprintln!(
        "{}: the policy after iteration {iteration} of {} (eval --policy {0}; train-grasp \
         --resume {0} continues from it)",
        a.out.display(),
        a.checkpoint.display()
    );
    Ok(())
}
