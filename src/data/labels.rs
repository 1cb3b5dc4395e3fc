//! Grasp labels: one type for every subcommand, loaded from the reference release's npz files or
//! its original joblib pickles (format and schema chosen by content).

use crate::data::objects::{
    Catalogue, CollisionKind, ObjectInfo, MAX_OBJECT_MASS_KG, MIN_OBJECT_MASS_KG,
};
use crate::io::{ArrayError, ArrayFile};
use crate::sim::hand_model::MANO_COORDS;
use crate::sim::pose::Pose;
use std::path::Path;

/// Number of keypoints in a label.
pub const NUM_KEYPOINTS: usize = 21;
/// Number of contact links in a label.
pub const NUM_CONTACT_LINKS: usize = 16;

/// Mean distance (m) between two labels' keypoints, point by point (e.g. both in their object's
/// frame): how far apart two grasps of one object lie.
pub fn mean_keypoint_distance(a: &[[f64; 3]], b: &[[f64; 3]]) -> f64 {
    let n = a.len().min(b.len()).max(1);
    a.iter()
        .zip(b)
        .map(|(p, q)| {
            ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt()
        })
        .sum::<f64>()
        / n as f64
}

/// The object a label refers to.
#[derive(Clone, Debug, PartialEq)]
pub struct LabelObject {
    /// Catalogue object id (1-based DexYCB id, or 101.. for demo objects).
    pub id: u32,
    /// Object name (mesh folder), from the catalogue.
    pub name: String,
    /// Mass (kg), from the label.
    pub mass: f64,
    /// Collision geometry kind, from the label.
    pub collision: CollisionKind,
    /// Primitive dims (m), from the label.
    pub dims: [f64; 3],
    /// An explicit mesh file (user objects); `None`: `<data>/ycb/<name>/…` by kind.
    pub mesh: Option<std::path::PathBuf>,
}

impl LabelObject {
    /// The object as the catalogue describes it (its mass, kind and dims).
    pub fn from_info(info: &ObjectInfo) -> Self {
        Self {
            id: info.id,
            name: info.name.clone(),
            mass: info.mass,
            collision: info.collision,
            dims: info.dims,
            mesh: info.mesh.clone(),
        }
    }
}

/// Which file schema a label came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LabelSource {
    /// DexYCB motion capture (`dexycb_*_labels.npz`, "MC").
    MotionCapture,
    /// Synthesised or image-based (`dexycb_grasptta_*.npz`, HO3D-style; "SYN"/"IMG").
    Synthesised,
}

/// One static grasp label with its episode's initial state.
#[derive(Clone, Debug, PartialEq)]
pub struct GraspLabel {
    /// Hand configuration at the grasp, world frame (51: wrist translation m, wrist Euler XYZ
    /// rad, 45 finger Euler angles rad).
    pub grasp_qpos: Vec<f64>,
    /// Object pose at the grasp, world frame.
    pub object_grasp_pose: Pose,
    /// The 21 keypoints at the grasp, world frame (m).
    pub keypoints_world: Vec<[f64; 3]>,
    /// The 21 keypoints at the grasp in the object frame: R_objᵀ (p − t_obj) (m).
    pub keypoints_object: Vec<[f64; 3]>,
    /// Which of the 16 contact links should touch the object.
    pub target_contacts: Vec<bool>,
    /// Initial hand configuration of the episode, world frame (51).
    pub initial_qpos: Vec<f64>,
    /// Initial object pose (resting on the table), world frame.
    pub object_initial_pose: Pose,
    /// The object.
    pub object: LabelObject,
    /// The schema the label came from.
    pub source: LabelSource,
    /// What the label was made from, where the file says (the HO3D frame of a ContactOpt
    /// label, from the release pickles' `train_list` / `test_list`).
    pub origin: Option<String>,
}

/// Farthest the wrist may lie from the object's position at the label's grasp pose (m): a
/// hand's reach (the release's labels: at most 0.232 m).
pub const MAX_GRASP_REACH_M: f64 = 0.5;

/// Farthest the wrist may start from the object's initial position (m; the release's labels:
/// at most 0.302 m).
pub const MAX_APPROACH_DISTANCE_M: f64 = 1.0;

impl GraspLabel {
    /// Whether the simulator can take this label, and a grasp can come of it: finite
    /// coordinates and poses, a quaternion that normalises, a mass of 1 g to 100 kg,
    /// non-negative finite primitive sizes, the wrist within [`MAX_GRASP_REACH_M`] of the object
    /// at the grasp pose and within [`MAX_APPROACH_DISTANCE_M`] of it at the start. The error
    /// names the field and says what was expected. `labels check`, `eval` and `train-grasp` all
    /// apply it.
    pub fn check_simulable(&self) -> Result<(), (&'static str, String)> {
        let finite = |field: &'static str, v: &[f64]| match v.iter().position(|x| !x.is_finite()) {
            Some(i) => Err((
                field,
                format!("value {i} is {}: expected a finite number", v[i]),
            )),
            None => Ok(()),
        };
        finite("grasp configuration (final_qpos)", &self.grasp_qpos)?;
        finite("initial configuration", &self.initial_qpos)?;
        for (field, pose) in [
            ("object grasp pose", &self.object_grasp_pose),
            ("object initial pose", &self.object_initial_pose),
        ] {
            finite(field, &pose.position)?;
            finite(field, &pose.quaternion)?;
            let norm = pose.quaternion.iter().map(|q| q * q).sum::<f64>().sqrt();
            if norm < 1e-6 {
                return Err((
                    field,
                    format!("quaternion of norm {norm}: expected a rotation"),
                ));
            }
        }
        let m = self.object.mass;
        if !(MIN_OBJECT_MASS_KG..=MAX_OBJECT_MASS_KG).contains(&m) {
            return Err((
                "object mass",
                format!("{m} kg: expected {MIN_OBJECT_MASS_KG} to {MAX_OBJECT_MASS_KG} kg"),
            ));
        }
        if let Some(d) = self
            .object
            .dims
            .iter()
            .find(|d| !(d.is_finite() && **d >= 0.0 && **d <= 10.0))
        {
            return Err(("object dims", format!("{d} m: expected 0 to 10")));
        }
        let distance = |wrist: &[f64], object: &[f64; 3]| {
            (0..3)
                .map(|k| (wrist[k] - object[k]).powi(2))
                .sum::<f64>()
                .sqrt()
        };
        let reach = distance(&self.grasp_qpos, &self.object_grasp_pose.position);
        if reach > MAX_GRASP_REACH_M {
            return Err((
                "grasp configuration (final_qpos)",
                format!(
                    "the wrist is {reach:.3} m from the object at the grasp pose: expected at \
                     most {MAX_GRASP_REACH_M} m (a hand's reach)"
                ),
            ));
        }
        // Keypoints feed the observations and the reward: a NaN one would surface as a
        // non-finite action steps later.
        for (field, points) in [
            ("final_ee (keypoints)", &self.keypoints_world),
            (
                "final_ee (keypoints in the object frame)",
                &self.keypoints_object,
            ),
        ] {
            for p in points.iter() {
                finite(field, p)?;
            }
        }
        let start = distance(&self.initial_qpos, &self.object_initial_pose.position);
        if start > MAX_APPROACH_DISTANCE_M {
            return Err((
                "initial configuration",
                format!(
                    "the wrist starts {start:.3} m from the object: expected at most \
                     {MAX_APPROACH_DISTANCE_M} m"
                ),
            ));
        }
        Ok(())
    }
}

/// A set of labels from one file.
#[derive(Clone, Debug, PartialEq)]
pub struct LabelSet {
    /// The file.
    pub file: String,
    /// Labels in file order.
    pub labels: Vec<GraspLabel>,
}

/// A row of `final_contacts` as flags: each value must be 0 or 1 (0.7 is no contact flag).
fn contact_flags(row: &[f64], file: &str, i: usize) -> Result<Vec<bool>, ArrayError> {
    row.iter()
        .enumerate()
        .map(|(c, &v)| match v {
            0.0 => Ok(false),
            1.0 => Ok(true),
            _ => Err(field_err(
                file,
                &format!("final_contacts[{i}][{c}]"),
                format!("{v}: expected 0 or 1"),
            )),
        })
        .collect()
}

fn field_err(file: &str, field: &str, message: String) -> ArrayError {
    ArrayError {
        file: file.to_string(),
        field: field.to_string(),
        message,
    }
}

impl LabelSet {
    /// Loads a label file against the built-in catalogue; format and schema are recognised
    /// from the content.
    pub fn load(path: &Path) -> Result<Self, ArrayError> {
        Self::load_with(path, &Catalogue::builtin())
    }

    /// Loads a label file whose object ids refer to `catalogue`; a label that cannot be
    /// simulated (non-finite values, a non-positive mass or size) is an error naming its row.
    pub fn load_with(path: &Path, catalogue: &Catalogue) -> Result<Self, ArrayError> {
        let arrays = ArrayFile::read(path)?;
        let set = Self::from_arrays(&arrays, catalogue)?;
        for (row, l) in set.labels.iter().enumerate() {
            l.check_simulable().map_err(|(field, message)| {
                field_err(&arrays.file, &format!("row {row}: {field}"), message)
            })?;
        }
        Ok(set)
    }

    /// Builds labels from the arrays of a label file of either schema.
    pub fn from_arrays(arrays: &ArrayFile, catalogue: &Catalogue) -> Result<Self, ArrayError> {
        if arrays.arrays.contains_key("final_ee") {
            Self::from_motion_capture(arrays, catalogue)
        } else if arrays.arrays.contains_key("final_wpos") {
            Self::from_synthesised(arrays, catalogue)
        } else {
            Err(field_err(
                &arrays.file,
                "archive",
                format!(
                    "not a label file: expected 'final_ee' (DexYCB schema) or 'final_wpos' (synthesised schema), found {:?}",
                    arrays.arrays.keys().collect::<Vec<_>>()
                ),
            ))
        }
    }

    fn from_motion_capture(arrays: &ArrayFile, catalogue: &Catalogue) -> Result<Self, ArrayError> {
        let n = arrays.get("final_qpos")?.rows();
        let qpos = arrays.get_shaped("final_qpos", n, MANO_COORDS)?;
        let ee = arrays.get_shaped("final_ee", n, NUM_KEYPOINTS * 3)?;
        let obj = arrays.get_shaped("final_obj_pos", n, 7)?;
        let contacts = arrays.get_shaped("final_contacts", n, NUM_CONTACT_LINKS)?;
        let reset = arrays.get_shaped("qpos_reset", n, MANO_COORDS)?;
        let obj_reset = arrays.get_shaped("obj_pose_reset", n, 7)?;
        let mass = arrays.get_shaped("obj_w_stacked", n, 1)?;
        let dims = arrays.get_shaped("obj_dim_stacked", n, 3)?;
        let kind = arrays.get_shaped("obj_type_stacked", n, 1)?;
        let ids = arrays.get_shaped("label_object_id", n, 1)?;
        let mut labels = Vec::with_capacity(n);
        for i in 0..n {
            let object_grasp_pose = pose_row(obj, i);
            let keypoints_world = triples(ee.row(i));
            labels.push(GraspLabel {
                grasp_qpos: qpos.row(i).to_vec(),
                keypoints_object: to_object_frame(&keypoints_world, &object_grasp_pose),
                keypoints_world,
                object_grasp_pose,
                target_contacts: contact_flags(contacts.row(i), &arrays.file, i)?,
                initial_qpos: reset.row(i).to_vec(),
                object_initial_pose: pose_row(obj_reset, i),
                object: label_object(
                    catalogue,
                    &arrays.file,
                    i,
                    ids.row(i)[0],
                    mass.row(i)[0],
                    kind.row(i)[0],
                    dims.row(i),
                )?,
                source: LabelSource::MotionCapture,
                origin: None,
            });
        }
        Ok(Self {
            file: arrays.file.clone(),
            labels,
        })
    }

    fn from_synthesised(arrays: &ArrayFile, catalogue: &Catalogue) -> Result<Self, ArrayError> {
        let n = arrays.get("final_qpos")?.rows();
        let qpos = arrays.get_shaped("final_qpos", n, MANO_COORDS)?;
        let wpos = arrays.get_shaped("final_wpos", n, NUM_KEYPOINTS * 3)?;
        let obj = arrays.get_shaped("final_obj", n, 7)?;
        let contacts = arrays.get_shaped("final_contacts", n, NUM_CONTACT_LINKS)?;
        let mass = arrays.get_shaped("obj_w", n, 1)?;
        let dims = arrays.get_shaped("obj_dim", n, 3)?;
        let kind = arrays.get_shaped("obj_type", n, 1)?;
        let ids = arrays.get_shaped("label_object_id", n, 1)?;
        // One name per label (ContactOpt's train_list / test_list), when the file has them.
        let origins = ["train_list", "test_list"]
            .iter()
            .filter_map(|k| arrays.texts.get(*k))
            .find(|t| t.len() == n);
        let mut labels = Vec::with_capacity(n);
        for i in 0..n {
            let object = label_object(
                catalogue,
                &arrays.file,
                i,
                ids.row(i)[0],
                mass.row(i)[0],
                kind.row(i)[0],
                dims.row(i),
            )?;
            let offset = catalogue
                .get(object.id)
                .expect("checked by label_object")
                .synth_offset;
            let mut grasp_qpos = qpos.row(i).to_vec();
            let mut object_grasp_pose = pose_row(obj, i);
            for (k, d) in offset.iter().enumerate() {
                grasp_qpos[k] += d;
                object_grasp_pose.position[k] += d;
            }
            let keypoints_world: Vec<[f64; 3]> = triples(wpos.row(i))
                .into_iter()
                .map(|p| [p[0] + offset[0], p[1] + offset[1], p[2] + offset[2]])
                .collect();
            // The reference starts the hand at the grasp pose moved back along the
            // object-to-wrist direction: qpos_reset[0:3] = q[0:3] − (t_obj − q[0:3]).
            let mut initial_qpos = grasp_qpos.clone();
            for k in 0..3 {
                initial_qpos[k] = grasp_qpos[k] - (object_grasp_pose.position[k] - grasp_qpos[k]);
            }
            labels.push(GraspLabel {
                keypoints_object: to_object_frame(&keypoints_world, &object_grasp_pose),
                keypoints_world,
                grasp_qpos,
                object_initial_pose: object_grasp_pose,
                object_grasp_pose,
                target_contacts: contact_flags(contacts.row(i), &arrays.file, i)?,
                initial_qpos,
                object,
                source: LabelSource::Synthesised,
                origin: origins.and_then(|o| o.get(i).cloned()),
            });
        }
        Ok(Self {
            file: arrays.file.clone(),
            labels,
        })
    }

    /// Distinct object ids in the set, ascending.
    pub fn object_ids(&self) -> Vec<u32> {
        let mut ids: Vec<u32> = self.labels.iter().map(|l| l.object.id).collect();
        ids.sort_unstable();
        ids.dedup();
        ids
    }
}

fn label_object(
    catalogue: &Catalogue,
    file: &str,
    row: usize,
    id: f64,
    mass: f64,
    kind: f64,
    dims: &[f64],
) -> Result<LabelObject, ArrayError> {
    let info = catalogue
        .get(id as u32)
        .filter(|_| id.fract() == 0.0 && id >= 1.0)
        .ok_or_else(|| {
            field_err(
                file,
                &format!("label_object_id[{row}]"),
                format!("unknown object id {id}: expected a catalogue id (1..=21 DexYCB, 101..=103 demo)"),
            )
        })?;
    // A kind that is not a whole number (NaN, 1.9) names no kind: never rounded to one.
    let collision = (kind.fract() == 0.0)
        .then(|| CollisionKind::from_code(kind as i64))
        .flatten()
        .ok_or_else(|| {
            field_err(
                file,
                &format!("obj_type[{row}]"),
                format!("unknown collision kind {kind}: expected 0, 1, 2 or 3"),
            )
        })?;
    Ok(LabelObject {
        id: info.id,
        name: info.name.clone(),
        mesh: info.mesh.clone(),
        mass,
        collision,
        dims: [dims[0], dims[1], dims[2]],
    })
}

fn triples(row: &[f64]) -> Vec<[f64; 3]> {
    row.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
}

/// Row `i` of an array already checked to have 7 columns, as a pose.
fn pose_row(a: &crate::io::Array, i: usize) -> Pose {
    Pose::from_row(a.row(i)).expect("a 7-column pose array")
}

/// World-frame `points` (m) in the frame of an object at `pose`: R_objᵀ (p − t_obj).
pub fn to_object_frame(points: &[[f64; 3]], pose: &Pose) -> Vec<[f64; 3]> {
    let rot = pose.isometry().rotation;
    let t = nalgebra::Vector3::from(pose.position);
    points
        .iter()
        .map(|p| {
            let r = rot.inverse_transform_vector(&(nalgebra::Vector3::from(*p) - t));
            [r.x, r.y, r.z]
        })
        .collect()
}
