//! Forward kinematics of a [`HandModel`] in f64, independent of the physics engine.
//!
//! Link poses are world-frame transforms of each link frame, given the root link's world pose
//! and the coordinates q (m for prismatic, rad for revolute) in the model's coordinate order.

use crate::sim::hand_model::{HandModel, JointKind};
use crate::sim::rotation::isometry_from_xyz_rpy;
use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};

/// One precomputed joint of the kinematic tree.
#[derive(Clone, Debug)]
struct KinJoint {
    parent: usize,
    child: usize,
    origin: Isometry3<f64>,
    axis: Unit<Vector3<f64>>,
    kind: JointKind,
    /// Coordinate index, `None` for fixed joints.
    dof: Option<usize>,
}

/// Forward-kinematics evaluator for one hand model.
#[derive(Clone, Debug)]
pub struct Kinematics {
    joints: Vec<KinJoint>,
    root: usize,
    num_links: usize,
    num_dofs: usize,
    keypoint_links: Vec<usize>,
}

impl Kinematics {
    /// Precomputes the tree of a validated model.
    pub fn new(model: &HandModel) -> Self {
        let mut dof = 0;
        let joints = model
            .joints
            .iter()
            .map(|j| {
                let parent = model.link_index(&j.parent).expect("validated");
                let child = model.link_index(&j.child).expect("validated");
                let d = if j.kind == JointKind::Fixed {
                    None
                } else {
                    dof += 1;
                    Some(dof - 1)
                };
                KinJoint {
                    parent,
                    child,
                    origin: isometry_from_xyz_rpy(j.origin.xyz, j.origin.rpy),
                    axis: Unit::new_normalize(Vector3::from(if j.kind == JointKind::Fixed {
                        [1.0, 0.0, 0.0]
                    } else {
                        j.axis
                    })),
                    kind: j.kind,
                    dof: d,
                }
            })
            .collect();
        let keypoint_links = model
            .keypoints
            .iter()
            .map(|k| model.link_index(&k.link).expect("validated"))
            .collect();
        Self {
            joints,
            root: model.root_link(),
            num_links: model.links.len(),
            num_dofs: dof,
            keypoint_links,
        }
    }

    /// Number of coordinates.
    pub fn num_dofs(&self) -> usize {
        self.num_dofs
    }

    /// World poses of all links (model link order) for root pose `base` and coordinates `q`.
    pub fn link_poses(&self, base: &Isometry3<f64>, q: &[f64]) -> Vec<Isometry3<f64>> {
        assert_eq!(q.len(), self.num_dofs, "coordinate vector length");
        let mut poses = vec![Isometry3::identity(); self.num_links];
        poses[self.root] = *base;
        for j in &self.joints {
            let motion = match (j.kind, j.dof) {
                (JointKind::Revolute, Some(d)) => Isometry3::from_parts(
                    Translation3::identity(),
                    UnitQuaternion::from_axis_angle(&j.axis, q[d]),
                ),
                (JointKind::Prismatic, Some(d)) => Isometry3::from_parts(
                    Translation3::from(j.axis.into_inner() * q[d]),
                    UnitQuaternion::identity(),
                ),
                _ => Isometry3::identity(),
            };
            poses[j.child] = poses[j.parent] * j.origin * motion;
        }
        poses
    }

    /// World positions of the keypoints (model keypoint order) for root pose `base` and `q`.
    pub fn keypoints(&self, base: &Isometry3<f64>, q: &[f64]) -> Vec<Point3<f64>> {
        let poses = self.link_poses(base, q);
        self.keypoint_links
            .iter()
            .map(|&l| poses[l] * Point3::origin())
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::hand_model::HandModel;

    #[test]
    fn zero_pose_tip_is_sum_of_offsets() {
        // At q = 0 every rotation is identity, so the index tip is the sum of the finger offsets.
        let model = HandModel::builtin_mano();
        let kin = Kinematics::new(&model);
        let kp = kin.keypoints(&Isometry3::identity(), &vec![0.0; 51]);
        let expected = Vector3::new(
            -0.0880972 - 0.0326789 - 0.0221559 - 0.02326277,
            -0.00520036 + 0.00400935 - 0.00129842 + 0.00071796,
            0.020686 + 0.00221706 - 0.000114109 + 0.00404926,
        );
        assert!((kp[4].coords - expected).norm() < 1e-12, "{:?}", kp[4]);
        assert!(kp[0].coords.norm() < 1e-15);
    }

    #[test]
    fn wrist_translation_moves_everything() {
        let model = HandModel::builtin_mano();
        let kin = Kinematics::new(&model);
        let mut q = vec![0.0; 51];
        let a = kin.keypoints(&Isometry3::identity(), &q);
        q[0] = 0.1;
        q[2] = -0.2;
        let b = kin.keypoints(&Isometry3::identity(), &q);
        for (p, r) in a.iter().zip(&b) {
            assert!(((r - p) - Vector3::new(0.1, 0.0, -0.2)).norm() < 1e-12);
        }
    }
}
