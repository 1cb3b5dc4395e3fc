//! The files of a generated dataset: one sequence's episode npz, GraspXL layout and JSON, and the
//! index (`index.json`, `index.csv`) of every sequence present. A sequence counts as done when
//! its JSON, written last, is there.

use crate::data::episode::EpisodeRecord;
use crate::data::labels::GraspLabel;
use crate::data::motion_targets::MotionTarget;
use crate::eval::motion::MotionResult;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// One generated sequence as its JSON and the index list it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SequenceEntry {
    /// Sequence name (`seq_LLLL_KK`: label index, target number).
    pub name: String,
    /// Label index in the label file.
    pub label: usize,
    /// Object id.
    pub object: u32,
    /// Target number of the label (0..K).
    pub target: usize,
    /// Target displacement of the object's grasp position (m, world).
    pub target_displacement: [f64; 3],
    /// Target Euler XYZ rotation applied to the grasp orientation (rad).
    pub target_rotation_euler_xyz: [f64; 3],
    /// The object was still held at the end.
    pub success: bool,
    /// Position error at the end (m).
    #[serde(deserialize_with = "crate::io::json::f64_or_nan")]
    pub mpe_m: f64,
    /// Geodesic orientation error at the end (rad).
    #[serde(deserialize_with = "crate::io::json::f64_or_nan")]
    pub geodesic_rad: f64,
    /// The episode file (`<name>.npz`, with `<name>.graspxl.npz` beside it); `None` when a
    /// failure was not kept.
    pub file: Option<String>,
}

/// The name of label `label`'s target `target`.
pub fn sequence_name(label: usize, target: usize) -> String {
    format!("seq_{label:04}_{target:02}")
}

/// Whether sequence `name` is already in `dir` (its JSON, written last, is there).
pub fn is_done(dir: &Path, name: &str) -> bool {
    dir.join(format!("{name}.json")).is_file()
}

/// Writes one sequence into `dir`: unless it failed and `keep_failures` is off, the episode
/// (`<name>.npz`) and GraspXL's layout (`<name>.graspxl.npz`); then its JSON, atomically and
/// last, so that a sequence counts as done only when all its files are there.
pub fn write_sequence(
    dir: &Path,
    label: &GraspLabel,
    target: &MotionTarget,
    result: &MotionResult,
    record: &EpisodeRecord,
    keep_failures: bool,
) -> anyhow::Result<SequenceEntry> {
    let name = sequence_name(result.label, result.target);
    let keep = result.success || keep_failures;
    if keep {
        record.write(&dir.join(format!("{name}.npz")))?;
        record
            .to_graspxl()
            .write_npz(&dir.join(format!("{name}.graspxl.npz")), &[])?;
    }
    let entry = SequenceEntry {
        file: keep.then(|| format!("{name}.npz")),
        name,
        label: result.label,
        object: label.object.id,
        target: result.target,
        target_displacement: target.displacement,
        target_rotation_euler_xyz: target.rotation_euler_xyz,
        success: result.success,
        mpe_m: result.mpe_m,
        geodesic_rad: result.geodesic_rad,
    };
    crate::io::write_atomic(
        &dir.join(format!("{}.json", entry.name)),
        (serde_json::to_string_pretty(&entry)? + "\n").as_bytes(),
    )?;
    Ok(entry)
}

/// Every sequence JSON in `dir`, by name.
pub fn read_sequences(dir: &Path) -> anyhow::Result<Vec<SequenceEntry>> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| anyhow::anyhow!("{}: cannot list: {e}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("seq_") && n.ends_with(".json"))
        })
        .collect();
    files.sort();
    files
        .iter()
        .map(|p| crate::io::json::read_json(p))
        .collect()
}

/// Writes the index of `entries` as `<stem>.json` and `<stem>.csv` in `dir`.
pub fn write_index(dir: &Path, stem: &str, entries: &[SequenceEntry]) -> anyhow::Result<()> {
    crate::io::write_atomic(
        &dir.join(format!("{stem}.json")),
        (serde_json::to_string_pretty(entries)? + "\n").as_bytes(),
    )?;
    let mut csv = String::from(
        "name,label,object,target,dx_m,dy_m,dz_m,rx_rad,ry_rad,rz_rad,success,mpe_m,geodesic_rad,file\n",
    );
    for e in entries {
        let d = e.target_displacement;
        let r = e.target_rotation_euler_xyz;
        csv += &format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
            e.name,
            e.label,
            e.object,
            e.target,
            d[0],
            d[1],
            d[2],
            r[0],
            r[1],
            r[2],
            u8::from(e.success),
            e.mpe_m,
            e.geodesic_rad,
            e.file.as_deref().unwrap_or("")
        );
    }
    crate::io::write_atomic(&dir.join(format!("{stem}.csv")), csv.as_bytes())
}
