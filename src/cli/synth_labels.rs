//! `dgrasp synth-labels`: the kinematic demo-label synthesiser.

use crate::data::grasp_synth::{synthesise, SynthConfig, INT32_FIELDS};
use crate::data::objects::Catalogue;
use crate::sim::hand_model::HandModel;
use std::path::PathBuf;

/// Arguments of `dgrasp synth-labels`.
#[derive(clap::Args, Debug)]
pub struct SynthLabelsArgs {
    /// Output label file (npz, DexYCB motion-capture schema).
    #[arg(long)]
    out: PathBuf,
    /// Catalogue ids of primitive objects (box/cylinder), comma-separated.
    #[arg(long, value_delimiter = ',', default_values_t = [101u32, 102, 103])]
    objects: Vec<u32>,
    /// Accepted grasps per object (1 to 10,000).
    #[arg(long, default_value_t = 8, value_parser = crate::cli::count_in(1, 10000))]
    grasps_per_object: usize,
    /// Random seed (any 64-bit whole number).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// A JSON file of extra objects (primitives) to synthesise for.
    #[arg(long)]
    object_file: Option<PathBuf>,
    /// Attempts per object before giving up (1 to 10,000,000).
    #[arg(long, default_value_t = 2000, value_parser = crate::cli::count_in(1, 10000000))]
    max_attempts: usize,
}

/// Runs the synthesiser and writes the label file.
pub fn run(a: SynthLabelsArgs) -> anyhow::Result<()> {
    let cfg = SynthConfig {
        objects: a.objects,
        grasps_per_object: a.grasps_per_object,
        seed: a.seed,
        max_attempts: a.max_attempts,
    };
    let catalogue = match &a.object_file {
        Some(f) => Catalogue::builtin().with_user_file(f)?,
        None => Catalogue::builtin(),
    };
    let (file, stats) =
        synthesise(&HandModel::builtin_mano(), &cfg, &catalogue).map_err(anyhow::Error::msg)?;
    for s in &stats {
        println!(
            "object {}: {} grasps in {} attempts, {:.1} target contacts on average",
            s.object, s.accepted, s.attempts, s.mean_target_contacts
        );
    }
    file.write_npz(&a.out, &INT32_FIELDS)?;
    println!("wrote {}", a.out.display());
    Ok(())
}
