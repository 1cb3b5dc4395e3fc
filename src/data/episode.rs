//! Recorded episodes: per control step the hand configuration, keypoints, object pose, contacts
//! and phase, written as npz; and their conversion to GraspXL's sequence layout (MANO axis-angle).

use crate::io::{Array, ArrayError, ArrayFile};
use crate::sim::hand_model::MANO_COORDS;
use crate::sim::pose::Pose;
use crate::sim::rotation::euler_xyz_to_quat;
use nalgebra::{UnitQuaternion, Vector3};
use std::path::Path;

/// One recorded episode.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct EpisodeRecord {
    /// Label index in its file.
    pub label: usize,
    /// Object id.
    pub object: u32,
    /// Duration of one recorded step: the control step (s).
    pub control_dt: f64,
    /// The hand base (initial wrist frame), world.
    pub base_pose: Pose,
    /// Per step: hand coordinates (51, base-relative).
    pub qpos: Vec<Vec<f64>>,
    /// Per step: the 21 keypoints, world (63, m).
    pub keypoints: Vec<Vec<f64>>,
    /// Per step: object pose, world.
    pub object_pose: Vec<Pose>,
    /// Per step: contact link touching the object (16, 0/1).
    pub contacts: Vec<Vec<f64>>,
    /// Per step: contact impulse per link (16, N·s at the reference step).
    pub impulses: Vec<Vec<f64>>,
    /// Per step: 0 grasp phase, 1 test phase (table lowered), 2 motion phase (table stays).
    pub phase: Vec<f64>,
    /// The label's 21 target keypoints in the object frame (63, m): world targets are the
    /// object pose applied to them.
    pub target_keypoints_object: Vec<f64>,
}

fn array(rows: &[Vec<f64>], width: usize) -> Array {
    Array {
        shape: vec![rows.len(), width],
        data: rows.iter().flatten().copied().collect(),
    }
}

impl EpisodeRecord {
    /// Number of recorded steps.
    pub fn len(&self) -> usize {
        self.phase.len()
    }

    /// Whether nothing was recorded.
    pub fn is_empty(&self) -> bool {
        self.phase.is_empty()
    }

    /// The episode as named arrays.
    pub fn to_arrays(&self) -> ArrayFile {
        let mut f = ArrayFile::default();
        let obj: Vec<Vec<f64>> = self
            .object_pose
            .iter()
            .map(|p| p.to_array().to_vec())
            .collect();
        for (name, a) in [
            ("qpos", array(&self.qpos, MANO_COORDS)),
            ("keypoints", array(&self.keypoints, 63)),
            ("object_pose", array(&obj, 7)),
            ("contacts", array(&self.contacts, 16)),
            ("impulses", array(&self.impulses, 16)),
            (
                "phase",
                Array {
                    shape: vec![self.phase.len()],
                    data: self.phase.clone(),
                },
            ),
            (
                "base_pose",
                Array {
                    shape: vec![7],
                    data: self.base_pose.to_array().to_vec(),
                },
            ),
            (
                "target_keypoints_object",
                Array {
                    shape: vec![21, 3],
                    data: self.target_keypoints_object.clone(),
                },
            ),
            (
                "label",
                Array {
                    shape: vec![2],
                    data: vec![self.label as f64, self.object as f64],
                },
            ),
            (
                "control_dt",
                Array {
                    shape: vec![1],
                    data: vec![self.control_dt],
                },
            ),
        ] {
            f.arrays.insert(name.to_string(), a);
        }
        f
    }

    /// Writes the episode as npz.
    pub fn write(&self, path: &Path) -> std::io::Result<()> {
        self.to_arrays().write_npz(path, &["phase"])
    }

    /// Reads an episode written by [`Self::write`]; errors name the file and the array.
    pub fn read(path: &Path) -> Result<Self, ArrayError> {
        Self::from_arrays(&ArrayFile::read(path)?)
    }

    /// The episode held by the arrays `f` (as [`Self::write`] lays them out); errors name
    /// `f`'s file and the array.
    pub fn from_arrays(f: &ArrayFile) -> Result<Self, ArrayError> {
        let n = f.get("phase")?.rows();
        let rows = |name: &str, w: usize| -> Result<Vec<Vec<f64>>, ArrayError> {
            let a = f.get_shaped(name, n, w)?;
            Ok((0..n).map(|i| a.row(i).to_vec()).collect())
        };
        // A recorded episode is finite throughout: a NaN pose would be drawn or exported as
        // garbage (and a NaN triangle scans the whole canvas).
        for name in [
            "object_pose",
            "base_pose",
            "qpos",
            "keypoints",
            "contacts",
            "impulses",
            "phase",
            "target_keypoints_object",
            "label",
        ] {
            let a = f.get(name)?;
            if let Some(i) = a.data.iter().position(|v| !v.is_finite()) {
                return Err(ArrayError {
                    file: f.file.clone(),
                    field: name.into(),
                    message: format!("value {i} is {}: expected finite numbers", a.data[i]),
                });
            }
        }
        let obj = rows("object_pose", 7)?;
        let base = f.get_shaped("base_pose", 7, 1)?;
        let label = f.get_shaped("label", 2, 1)?;
        let control_dt = f.get_shaped("control_dt", 1, 1)?.data[0];
        if !(control_dt.is_finite() && control_dt > 0.0) {
            return Err(ArrayError {
                file: f.file.clone(),
                field: "control_dt".into(),
                message: format!("expected a positive control step (s), got {control_dt}"),
            });
        }
        for (k, what) in ["label index", "object id"].iter().enumerate() {
            let v = label.data[k];
            if !(v >= 0.0 && v.fract() == 0.0 && v <= f64::from(u32::MAX)) {
                return Err(ArrayError {
                    file: f.file.clone(),
                    field: "label".into(),
                    message: format!("{what} {v}: expected a whole number ≥ 0"),
                });
            }
        }
        Ok(Self {
            label: label.data[0] as usize,
            object: label.data[1] as u32,
            control_dt,
            base_pose: Pose::from_array(std::array::from_fn(|k| base.data[k])),
            qpos: rows("qpos", MANO_COORDS)?,
            keypoints: rows("keypoints", 63)?,
            object_pose: obj
                .iter()
                .map(|r| Pose::from_array(std::array::from_fn(|k| r[k])))
                .collect(),
            contacts: rows("contacts", 16)?,
            impulses: rows("impulses", 16)?,
            phase: f.get("phase")?.data.clone(),
            target_keypoints_object: f.get_shaped("target_keypoints_object", 21, 3)?.data.clone(),
        })
    }

    /// GraspXL's sequence layout (aitviewer-style): `right_hand.trans` (T×3, the wrist joint's
    /// world position), `right_hand.rot` (T×3, global wrist rotation as axis-angle),
    /// `right_hand.pose` (T×45, the 15 finger joints as axis-angle in MANO's order index,
    /// middle, little, ring, thumb), `object.trans` (T×3), `object.rot` (T×3 axis-angle).
    /// MANO's `trans` is the wrist minus the shape's rest wrist joint, which needs the MANO
    /// model: add that constant offset when feeding a MANO layer.
    pub fn to_graspxl(&self) -> ArrayFile {
        let base = self.base_pose.isometry();
        let (mut trans, mut rot, mut pose, mut otrans, mut orot) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for (q, o) in self.qpos.iter().zip(&self.object_pose) {
            let wrist = base * nalgebra::Point3::new(q[0], q[1], q[2]);
            trans.extend([wrist.x, wrist.y, wrist.z]);
            let r = base.rotation * euler_xyz_to_quat([q[3], q[4], q[5]]);
            rot.extend(r.scaled_axis().iter());
            pose.extend(mano_finger_pose(q));
            otrans.extend(o.position);
            orot.extend(o.isometry().rotation.scaled_axis().iter());
        }
        let t = self.len();
        let mut f = ArrayFile::default();
        for (name, data, w) in [
            ("right_hand.trans", trans, 3),
            ("right_hand.rot", rot, 3),
            ("right_hand.pose", pose, 45),
            ("object.trans", otrans, 3),
            ("object.rot", orot, 3),
        ] {
            f.arrays.insert(
                name.to_string(),
                Array {
                    shape: vec![t, w],
                    data,
                },
            );
        }
        f
    }
}

/// Our finger order (index, middle, ring, little, thumb) → MANO's (index, middle, little, ring,
/// thumb): MANO block k takes our finger `MANO_FROM_OURS[k]`.
pub const MANO_FROM_OURS: [usize; 5] = [0, 1, 3, 2, 4];

/// The 45 finger coordinates (our Euler XYZ, 15 joints) as MANO axis-angle in MANO's finger
/// order.
pub fn mano_finger_pose(q: &[f64]) -> Vec<f64> {
    let mut out = Vec::with_capacity(45);
    for &finger in &MANO_FROM_OURS {
        for joint in 0..3 {
            let i = 6 + finger * 9 + joint * 3;
            let r: UnitQuaternion<f64> = euler_xyz_to_quat([q[i], q[i + 1], q[i + 2]]);
            let aa: Vector3<f64> = r.scaled_axis();
            out.extend(aa.iter());
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn euler_to_axis_angle_matches_hand_computed_cases() {
        let mut q = vec![0.0; 51];
        // Index MCP: Rz(π/2) → axis-angle (0, 0, π/2).
        q[6..9].copy_from_slice(&[0.0, 0.0, std::f64::consts::FRAC_PI_2]);
        // Ring MCP: Rx(π/2)·Ry(π/2) is a 120° rotation about (1, 1, 1)/√3.
        q[24..27].copy_from_slice(&[
            std::f64::consts::FRAC_PI_2,
            std::f64::consts::FRAC_PI_2,
            0.0,
        ]);
        // Little MCP: Rx(0.3).
        q[33..36].copy_from_slice(&[0.3, 0.0, 0.0]);
        let p = mano_finger_pose(&q);
        let close = |a: &[f64], b: [f64; 3]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-12);
        assert!(close(&p[0..3], [0.0, 0.0, std::f64::consts::FRAC_PI_2]));
        // MANO block 2 is our little finger, block 3 our ring finger.
        assert!(close(&p[18..21], [0.3, 0.0, 0.0]), "{:?}", &p[18..21]);
        let c = 2.0 * std::f64::consts::PI / 3.0 / 3f64.sqrt();
        assert!(close(&p[27..30], [c, c, c]), "{:?}", &p[27..30]);
        assert!(p[3..18].iter().all(|v| v.abs() < 1e-12));
    }

    #[test]
    fn an_episode_round_trips_through_npz() {
        let mut e = EpisodeRecord {
            label: 3,
            object: 101,
            control_dt: 0.028_86,
            base_pose: Pose::from_array([0.4, 0.1, 0.7, 1.0, 0.0, 0.0, 0.0]),
            target_keypoints_object: (0..63).map(|i| i as f64 * 2e-3).collect(),
            ..Default::default()
        };
        for s in 0..5 {
            let v = s as f64 * 0.1;
            e.qpos.push((0..51).map(|i| v + i as f64 * 1e-3).collect());
            e.keypoints
                .push((0..63).map(|i| v - i as f64 * 1e-3).collect());
            e.object_pose
                .push(Pose::from_array([0.5, 0.0, 0.55 + v, 1.0, 0.0, 0.0, 0.0]));
            e.contacts
                .push((0..16).map(|i| f64::from(u8::from(i % 3 == 0))).collect());
            e.impulses.push(vec![v; 16]);
            e.phase.push(f64::from(u8::from(s > 2)));
        }
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("episode.npz");
        e.write(&p).unwrap();
        assert_eq!(EpisodeRecord::read(&p).unwrap(), e);
        let g = e.to_graspxl();
        assert_eq!(g.arrays["right_hand.pose"].shape, vec![5, 45]);
        // Identity base: the wrist translation is the first three coordinates.
        assert!((g.arrays["right_hand.trans"].data[3] - (0.4 + 0.1)).abs() < 1e-12);

        // A file without its control step is refused, naming the array.
        let mut arrays = e.to_arrays();
        arrays.arrays.remove("control_dt");
        arrays.write_npz(&p, &[]).unwrap();
        let err = EpisodeRecord::read(&p).unwrap_err().to_string();
        assert!(
            err.contains("control_dt") && err.contains("missing"),
            "{err}"
        );
    }
}
