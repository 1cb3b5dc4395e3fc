//! Motion-synthesis targets (`motion_eval_dict_{easy,hard}`): per target a displacement added to
//! the object's grasp position and an Euler XYZ rotation applied to its grasp orientation.

use crate::io::{ArrayError, ArrayFile};
use crate::sim::pose::Pose;
use crate::sim::rotation::{euler_xyz_to_quat, quat_to_wxyz};
use std::path::Path;

/// One motion target relative to the object's grasp pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MotionTarget {
    /// Displacement added to the grasp position, world frame (m).
    pub displacement: [f64; 3],
    /// Intrinsic XYZ Euler rotation applied to the grasp orientation (rad).
    pub rotation_euler_xyz: [f64; 3],
}

impl MotionTarget {
    /// The target object pose: position `p + d`, orientation `R(ang_noise) · R_object` (data
    /// README convention).
    pub fn target_pose(&self, grasp: &Pose) -> Pose {
        let r = euler_xyz_to_quat(self.rotation_euler_xyz) * grasp.isometry().rotation;
        Pose {
            position: [
                grasp.position[0] + self.displacement[0],
                grasp.position[1] + self.displacement[1],
                grasp.position[2] + self.displacement[2],
            ],
            quaternion: quat_to_wxyz(&r),
        }
    }
}

/// Largest displacement of a motion target from the grasp pose, per axis (m).
pub const MAX_TARGET_DISPLACEMENT_M: f64 = 2.0;

/// Largest Euler angle of a motion target's rotation (rad, two turns).
pub const MAX_TARGET_ANGLE_RAD: f64 = 4.0 * std::f64::consts::PI;

/// Loads the targets of a motion-target npz file (`target_pos` N×3, `ang_noise` N×3).
pub fn load_motion_targets(path: &Path) -> Result<Vec<MotionTarget>, ArrayError> {
    let npz = ArrayFile::read(path)?;
    let n = npz.get("target_pos")?.rows();
    let pos = npz.get_shaped("target_pos", n, 3)?;
    let ang = npz.get_shaped("ang_noise", n, 3)?;
    // A target the hand could carry the object to: displacements within a workspace, Euler
    // angles of at most a few turns (the release's are within 0.4 m and 1.2 rad).
    for (field, a, bound, unit) in [
        ("target_pos", &pos, MAX_TARGET_DISPLACEMENT_M, "m"),
        ("ang_noise", &ang, MAX_TARGET_ANGLE_RAD, "rad"),
    ] {
        if let Some(i) = a
            .data
            .iter()
            .position(|v| !v.is_finite() || v.abs() > bound)
        {
            return Err(ArrayError {
                file: npz.file.clone(),
                field: field.into(),
                message: format!(
                    "row {}: {} {unit}: expected a finite value within ±{bound} {unit}",
                    i / 3,
                    a.data[i]
                ),
            });
        }
    }
    if n == 0 {
        return Err(ArrayError {
            file: npz.file.clone(),
            field: "target_pos".into(),
            message: "no targets: expected at least one row".into(),
        });
    }
    Ok((0..n)
        .map(|i| MotionTarget {
            displacement: [pos.row(i)[0], pos.row(i)[1], pos.row(i)[2]],
            rotation_euler_xyz: [ang.row(i)[0], ang.row(i)[1], ang.row(i)[2]],
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn target_pose_rotates_before_the_grasp_orientation() {
        // Grasp orientation Rz(90°); a target rotation Rx(90°) gives Rx(90°)·Rz(90°), which maps
        // x to z (Rz takes x to y, Rx takes y to z).
        let h = std::f64::consts::FRAC_PI_2;
        let grasp = Pose {
            position: [0.5, 0.0, 0.6],
            quaternion: quat_to_wxyz(&euler_xyz_to_quat([0.0, 0.0, h])),
        };
        let t = MotionTarget {
            displacement: [0.1, -0.2, 0.3],
            rotation_euler_xyz: [h, 0.0, 0.0],
        };
        let p = t.target_pose(&grasp);
        assert!(
            (p.position[0] - 0.6).abs() < 1e-12
                && (p.position[1] + 0.2).abs() < 1e-12
                && (p.position[2] - 0.9).abs() < 1e-12
        );
        let v = p.isometry().rotation * nalgebra::Vector3::x();
        assert!((v - nalgebra::Vector3::z()).norm() < 1e-12, "{v}");
    }
}
