//! `dgrasp merge`: combines the JSON parts of a sharded evaluation (`eval --shard I/N --json`)
//! into the report of the unsharded run ([`crate::eval::report::merge`]).

use crate::eval::report::{merge, EvalReport};
use std::path::PathBuf;

/// Arguments of `dgrasp merge`.
#[derive(clap::Args, Debug)]
pub struct MergeArgs {
    /// The parts, one per shard, in any order.
    #[arg(required = true)]
    parts: Vec<PathBuf>,
    /// Write the merged report here.
    #[arg(long)]
    json: PathBuf,
}

/// Runs `dgrasp merge`.
pub fn run(a: MergeArgs) -> anyhow::Result<()> {
    let parts = a
        .parts
        .iter()
        .map(|p| Ok((p.clone(), EvalReport::read(p)?)))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let merged = merge(&parts)?;
    merged.write(&a.json)?;
    let (n, success) = match &merged {
        EvalReport::Grasp(r) => (r.total.n_labels, r.total.success),
        EvalReport::Motion(r) => (r.total.n_episodes, r.total.success),
    };
    println!(
        "merged {} parts: {n} {}, success {success:.3}",
        parts.len(),
        if matches!(merged, EvalReport::Grasp(_)) {
            "labels"
        } else {
            "episodes"
        }
    );
    eprintln!("wrote {}", a.json.display());
    Ok(())
}
