//! Forward kinematics of the built-in hand against the reference release's labels.

mod common;

use dgrasp::data::labels::LabelSet;
use dgrasp::sim::hand_model::HandModel;
use dgrasp::sim::kinematics::Kinematics;
use dgrasp::sim::urdf::{load_urdf, HandAnnotations};
use nalgebra::Isometry3;

/// Largest keypoint residual (m) between FK of each label's grasp configuration and its stored
/// keypoints.
fn max_residual(kin: &Kinematics, set: &LabelSet) -> f64 {
    let mut worst: f64 = 0.0;
    for l in &set.labels {
        let kp = kin.keypoints(&Isometry3::identity(), &l.grasp_qpos);
        for (p, q) in kp.iter().zip(&l.keypoints_world) {
            worst = worst.max((p.coords - nalgebra::Vector3::from(*q)).norm());
        }
    }
    worst
}

#[test]
fn fk_reproduces_every_reference_label() {
    let Some(data) = common::data_dir("fk_reproduces_every_reference_label") else {
        return;
    };
    let kin = Kinematics::new(&HandModel::builtin_mano());
    for (file, count) in [
        ("dexycb_train_labels.npz", 376),
        ("dexycb_test_labels.npz", 125),
        ("dexycb_grasptta_train.npz", 400),
        ("dexycb_grasptta_test.npz", 200),
    ] {
        let set = LabelSet::load(&data.join("labels").join(file)).unwrap();
        assert_eq!(set.labels.len(), count, "{file}");
        assert_eq!(set.object_ids().len(), 20, "{file}");
        let r = max_residual(&kin, &set);
        eprintln!(
            "{file}: {} labels, max FK residual {:.3e} m",
            set.labels.len(),
            r
        );
        assert!(r < 1e-4, "{file}: FK residual {r} m exceeds 0.1 mm");
    }
}

#[test]
fn object_frame_keypoints_match_the_stored_ones() {
    let Some(data) = common::data_dir("object_frame_keypoints_match_the_stored_ones") else {
        return;
    };
    let path = data.join("labels/dexycb_train_labels.npz");
    let npz = dgrasp::io::ArrayFile::read(&path).unwrap();
    let rel = npz.get("final_ee_rel").unwrap();
    let set = LabelSet::from_arrays(&npz, &dgrasp::data::objects::Catalogue::builtin()).unwrap();
    for (i, l) in set.labels.iter().enumerate() {
        for (k, p) in l.keypoints_object.iter().enumerate() {
            for (a, v) in p.iter().enumerate() {
                assert!(
                    (v - rel.row(i)[k * 3 + a]).abs() < 1e-6,
                    "label {i} keypoint {k}"
                );
            }
        }
    }
}

#[test]
fn reference_urdf_gives_the_builtin_kinematics() {
    let Some(data) = common::data_dir("reference_urdf_gives_the_builtin_kinematics") else {
        return;
    };
    let urdf = load_urdf(&data.join("mano/mano_mean.urdf"), &HandAnnotations::mano()).unwrap();
    let builtin = HandModel::builtin_mano();
    assert_eq!(urdf.num_dofs(), 51);
    assert_eq!(urdf.dof_limits(), builtin.dof_limits());
    let (a, b) = (Kinematics::new(&urdf), Kinematics::new(&builtin));
    let set = LabelSet::load(&data.join("labels/dexycb_test_labels.npz")).unwrap();
    for l in &set.labels {
        let base = Isometry3::identity();
        for (p, q) in a
            .keypoints(&base, &l.grasp_qpos)
            .iter()
            .zip(b.keypoints(&base, &l.grasp_qpos))
        {
            assert!((p - q).norm() < 1e-12);
        }
    }
    // Same masses and collision shapes link by link.
    for (la, lb) in urdf.links.iter().zip(&builtin.links) {
        assert_eq!(la.name, lb.name);
        assert_eq!(la.inertial, lb.inertial);
        assert_eq!(la.collisions, lb.collisions);
    }
}

#[test]
fn motion_targets_load_with_100_targets_each() {
    let Some(data) = common::data_dir("motion_targets_load_with_100_targets_each") else {
        return;
    };
    for f in ["motion_eval_dict_easy.npz", "motion_eval_dict_hard.npz"] {
        let t = dgrasp::data::motion_targets::load_motion_targets(&data.join("labels").join(f))
            .unwrap();
        assert_eq!(t.len(), 100, "{f}");
        assert!(t.iter().all(|m| m
            .displacement
            .iter()
            .chain(&m.rotation_euler_xyz)
            .all(|v| v.is_finite())));
    }
}
