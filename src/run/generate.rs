//! Generated datasets (`dgrasp generate`): for every label, K motion targets drawn from a goal
//! space, each run as grasp + motion (the policy's grasp phase, then ψ or the learned ψ moves the
//! object), and written as a sequence: our episode npz, GraspXL's layout, and a small JSON of
//! its target and outcome. Sequences already in the output directory are skipped, so a run that
//! was stopped continues; the index (`index.json`, `index.csv`) lists every sequence present.

use crate::data::episode::EpisodeRecord;
use crate::data::labels::GraspLabel;
use crate::data::motion_targets::MotionTarget;
use crate::eval::motion::MotionResult;
use crate::rng::Rng;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Where motion targets come from.
#[derive(Clone, Debug, PartialEq)]
pub enum GoalSpace {
    /// Drawn uniformly from a list (the release's `motion_eval_dict_{easy,hard}`, or a file).
    Listed(Vec<MotionTarget>),
    /// Displacement uniform per world axis in `[position_min, position_max]` (m), each Euler XYZ
    /// angle uniform in `[angle_min, angle_max]` (rad).
    Ranges {
        /// Lower displacement bound (m).
        position_min: [f64; 3],
        /// Upper displacement bound (m).
        position_max: [f64; 3],
        /// Lower angle bound (rad).
        angle_min: f64,
        /// Upper angle bound (rad).
        angle_max: f64,
    },
}

impl GoalSpace {
    /// The `per_label` targets of label `label` (its index in the label file), drawn with a
    /// generator seeded by `seed` and the label, so that a label's targets do not depend on
    /// which other labels are generated with it (shards, resumed runs).
    pub fn targets_of(&self, seed: u64, label: usize, per_label: usize) -> Vec<MotionTarget> {
        let mut rng = Rng::new(
            seed.wrapping_mul(0x9E37_79B9_7F4A_7C15)
                .wrapping_add(label as u64 + 1),
        );
        (0..per_label)
            .map(|_| match self {
                Self::Listed(list) => {
                    let k = ((rng.uniform() * list.len() as f64) as usize).min(list.len() - 1);
                    list[k]
                }
                Self::Ranges {
                    position_min,
                    position_max,
                    angle_min,
                    angle_max,
                } => {
                    let mut u = |lo: f64, hi: f64| lo + (hi - lo) * rng.uniform();
                    MotionTarget {
                        displacement: std::array::from_fn(|k| u(position_min[k], position_max[k])),
                        rotation_euler_xyz: std::array::from_fn(|_| u(*angle_min, *angle_max)),
                    }
                }
            })
            .collect()
    }
}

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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_labels_targets_depend_only_on_the_seed_and_the_label() {
        let ranges = GoalSpace::Ranges {
            position_min: [-0.1, -0.1, 0.0],
            position_max: [0.1, 0.1, 0.2],
            angle_min: 0.0,
            angle_max: 0.5,
        };
        let a = ranges.targets_of(3, 7, 4);
        assert_eq!(a, ranges.targets_of(3, 7, 4));
        assert_ne!(a, ranges.targets_of(3, 8, 4));
        assert_ne!(a, ranges.targets_of(4, 7, 4));
        for t in &a {
            assert!(t.displacement[2] >= 0.0 && t.displacement[2] <= 0.2);
            assert!(t.rotation_euler_xyz.iter().all(|x| (0.0..=0.5).contains(x)));
        }
        let listed = GoalSpace::Listed(a.clone());
        assert!(listed.targets_of(1, 0, 10).iter().all(|t| a.contains(t)));
    }
}
