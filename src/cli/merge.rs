//! `dgrasp merge`: combines the JSON parts of a sharded evaluation (`eval --shard I/N --json`)
//! into the report of the unsharded run ([`crate::run::evaluate::merge_parts`]).

use crate::run::evaluate::merge_parts;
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
    let merged = merge_parts(&a.parts, &a.json)?;
    let (n, success, unit) = merged.summary();
    println!(
        "merged {} parts: {n} {unit}, success {success:.3}",
        a.parts.len()
    );
    eprintln!("wrote {}", a.json.display());
    Ok(())
}
