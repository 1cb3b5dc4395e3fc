//! Data the pipeline reads: grasp labels, object catalogue, meshes, motion targets.

pub mod data_dir;
pub mod episode;
pub mod grasp_synth;
pub mod label_check;
pub mod labels;
pub mod mano_labels;
pub mod mesh;
pub mod motion_targets;
pub mod objects;
pub mod perturb;
pub mod splits;

use std::path::PathBuf;

/// The reference data directory: `DGRASP_DATA` if set, else `../shared/data` when it exists.
pub fn default_data_dir() -> Option<PathBuf> {
    if let Some(d) = std::env::var_os("DGRASP_DATA") {
        return Some(PathBuf::from(d));
    }
    let fallback = PathBuf::from("../shared/data");
    fallback.is_dir().then_some(fallback)
}
