//! Perturbed copies of grasp labels, for training on more of an object's grasps than its few
//! labels: the wrist moved, the fingers bent, and the keypoints recomputed by forward kinematics
//! so that the label stays self-consistent.

use crate::data::labels::{to_object_frame, GraspLabel};
use crate::rng::Xorshift;
use crate::sim::kinematics::Kinematics;
use nalgebra::Isometry3;

/// How far a perturbed label may move from its original.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LabelPerturbation {
    /// Each wrist translation coordinate moves uniformly within ± this (m, world); the episode's
    /// initial wrist moves with it, so the approach keeps its length.
    pub wrist_m: f64,
    /// Each of the 45 finger angles moves uniformly within ± this (rad).
    pub finger_rad: f64,
}

/// A copy of `label` moved within `p`: grasp configuration (and the initial wrist position)
/// perturbed, each keypoint moved as `kin`'s forward kinematics moves it from the old
/// configuration to the new, in the world and in the object frame. Target contacts, object poses and the object stay.
pub fn perturb_label(
    label: &GraspLabel,
    p: &LabelPerturbation,
    kin: &Kinematics,
    rng: &mut Xorshift,
) -> GraspLabel {
    let mut out = label.clone();
    let mut symmetric = |half: f64| (rng.uniform() * 2.0 - 1.0) * half;
    for k in 0..3 {
        let d = symmetric(p.wrist_m);
        out.grasp_qpos[k] += d;
        out.initial_qpos[k] += d;
    }
    for v in out.grasp_qpos.iter_mut().skip(6) {
        *v += symmetric(p.finger_rad);
    }
    // The label's keypoints moved as forward kinematics moves them: the file's keypoints come
    // from MANO, not this hand's chain, so they are shifted rather than replaced.
    let before = kin.keypoints(&Isometry3::identity(), &label.grasp_qpos);
    let after = kin.keypoints(&Isometry3::identity(), &out.grasp_qpos);
    for ((k, b), a) in out.keypoints_world.iter_mut().zip(&before).zip(&after) {
        for i in 0..3 {
            k[i] += a[i] - b[i];
        }
    }
    out.keypoints_object = to_object_frame(&out.keypoints_world, &label.object_grasp_pose);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::labels::LabelSet;
    use crate::sim::hand_model::HandModel;
    use nalgebra::Point3;

    #[test]
    fn perturbed_labels_stay_within_bounds_and_keep_fk_consistency() {
        let set = LabelSet::load(std::path::Path::new(crate::run::labels::DEMO_LABELS)).unwrap();
        let label = &set.labels[0];
        let kin = Kinematics::new(&HandModel::builtin_mano());
        let p = LabelPerturbation {
            wrist_m: 0.01,
            finger_rad: 0.1,
        };
        let mut rng = Xorshift::new(3);
        for _ in 0..5 {
            let out = perturb_label(label, &p, &kin, &mut rng);
            for k in 0..3 {
                let d = out.grasp_qpos[k] - label.grasp_qpos[k];
                assert!(d.abs() <= 0.01 + 1e-12, "wrist moved {d}");
                assert!((out.initial_qpos[k] - label.initial_qpos[k] - d).abs() < 1e-12);
            }
            assert_eq!(out.grasp_qpos[3..6], label.grasp_qpos[3..6]);
            assert!(out.grasp_qpos[6..]
                .iter()
                .zip(&label.grasp_qpos[6..])
                .all(|(a, b)| (a - b).abs() <= 0.1 + 1e-12));
            assert!(out.grasp_qpos != label.grasp_qpos);
            // The keypoints moved as FK moves them, and both frames agree.
            let fk0 = kin.keypoints(&Isometry3::identity(), &label.grasp_qpos);
            let fk1 = kin.keypoints(&Isometry3::identity(), &out.grasp_qpos);
            let object = out.object_grasp_pose.isometry();
            for (j, (w, o)) in out
                .keypoints_world
                .iter()
                .zip(&out.keypoints_object)
                .enumerate()
            {
                let moved = Point3::from(*w) - Point3::from(label.keypoints_world[j]);
                assert!((moved - (fk1[j] - fk0[j])).norm() < 1e-12);
                let back = object * Point3::from(*o);
                assert!((back - Point3::from(*w)).norm() < 1e-12);
            }
            assert!(out.keypoints_world[4] != label.keypoints_world[4]);
            // The wrist keypoint moved by the wrist's translation.
            let moved =
                Point3::from(out.keypoints_world[0]) - Point3::from(label.keypoints_world[0]);
            let d = nalgebra::Vector3::from_iterator(
                (0..3).map(|k| out.grasp_qpos[k] - label.grasp_qpos[k]),
            );
            assert!((moved - d).norm() < 1e-6, "{moved} vs {d}");
        }
    }
}
