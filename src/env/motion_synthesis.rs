//! Motion synthesis ψ (paper section 3.3), closed loop as the reference implements it (the
//! `motion_synthesis` branch of `Environment.hpp`'s `step`): the wrist PD targets are the
//! current wrist coordinates plus the remaining object displacement toward its target pose,
//! ramped in over the first steps.
//!
//! Where the issue text and the code differ the code is followed: the rotation bias is the
//! Euler XYZ angles of the relative rotation R_target·R_currentᵀ (both in the initial wrist
//! frame; the reference's `rel_obj_pose_`), not the difference of two Euler triples (which the
//! reference computes, wraps, and leaves unused).

use crate::sim::rotation::matrix_to_euler_xyz;
use nalgebra::{Isometry3, Matrix3};

/// Ramp of the translation bias per motion step (the reference's 0.001·k, capped at 1).
pub const TRANSLATION_RAMP: f64 = 0.001;
/// Ramp of the rotation bias per motion step (the reference's 0.0005·k, capped at 1).
pub const ROTATION_RAMP: f64 = 0.0005;

/// The object's remaining displacement from `object` to `target` (world poses), in the initial
/// wrist frame: translation (m), then the Euler XYZ angles of R_target·R_currentᵀ (rad). ψ's
/// bias before the ramp, and the target features of the learned motion controllers.
pub fn remaining_displacement(
    initial_wrist: &Isometry3<f64>,
    object: &Isometry3<f64>,
    target: &Isometry3<f64>,
) -> [f64; 6] {
    let init_rot: Matrix3<f64> = initial_wrist.rotation.to_rotation_matrix().into_inner();
    let d = init_rot.transpose() * (target.translation.vector - object.translation.vector);
    let r_target = init_rot.transpose() * target.rotation.to_rotation_matrix().into_inner();
    let r_now = init_rot.transpose() * object.rotation.to_rotation_matrix().into_inner();
    let rel = matrix_to_euler_xyz(&(r_target * r_now.transpose()));
    [d.x, d.y, d.z, rel[0], rel[1], rel[2]]
}

/// The six wrist PD targets after `k` motion steps: current wrist coordinates `wrist_q`
/// (initial-wrist frame: 3 translations, 3 Euler angles) plus the ramped
/// [`remaining_displacement`].
pub fn wrist_targets(
    k: usize,
    wrist_q: &[f64],
    initial_wrist: &Isometry3<f64>,
    object: &Isometry3<f64>,
    target: &Isometry3<f64>,
) -> [f64; 6] {
    let d = remaining_displacement(initial_wrist, object, target);
    let (ft, fr) = (
        (TRANSLATION_RAMP * k as f64).min(1.0),
        (ROTATION_RAMP * k as f64).min(1.0),
    );
    std::array::from_fn(|i| wrist_q[i] + if i < 3 { ft } else { fr } * d[i])
}

/// Position error (m) and geodesic angle (rad) between two poses.
pub fn pose_error(current: &Isometry3<f64>, target: &Isometry3<f64>) -> (f64, f64) {
    let mpe = (current.translation.vector - target.translation.vector).norm();
    let geodesic = current.rotation.angle_to(&target.rotation);
    (mpe, geodesic)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    #[test]
    fn pose_error_is_distance_and_rotation_angle() {
        let a = Isometry3::translation(0.1, 0.2, 0.3);
        let b = Isometry3::from_parts(
            nalgebra::Translation3::new(0.1, 0.5, 0.7),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.4),
        );
        let (mpe, geo) = pose_error(&a, &b);
        assert!((mpe - 0.5).abs() < 1e-12);
        assert!((geo - 0.4).abs() < 1e-12);
    }

    #[test]
    fn bias_is_ramped_and_expressed_in_the_initial_wrist_frame() {
        let wrist = Isometry3::from_parts(
            Translation3::new(0.0, 0.0, 0.0),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2),
        );
        let object = Isometry3::translation(0.5, 0.0, 0.6);
        let target = Isometry3::from_parts(
            Translation3::new(0.5, 0.1, 0.6),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.2),
        );
        let q = [0.01, 0.02, 0.03, 0.0, 0.0, 0.1];
        // k = 0: no bias yet.
        assert_eq!(wrist_targets(0, &q, &wrist, &object, &target), q);
        // k = 100: 10 % of the translation, 5 % of the rotation. World +y is the initial
        // wrist's +x; a rotation about world z is one about the wrist's z.
        let t = wrist_targets(100, &q, &wrist, &object, &target);
        assert!((t[0] - (0.01 + 0.1 * 0.1)).abs() < 1e-12, "{t:?}");
        assert!((t[1] - 0.02).abs() < 1e-12 && (t[2] - 0.03).abs() < 1e-12);
        assert!((t[5] - (0.1 + 0.05 * 0.2)).abs() < 1e-12, "{t:?}");
        // Saturates at k = 1000 / 2000.
        let t = wrist_targets(5000, &q, &wrist, &object, &target);
        assert!((t[0] - 0.11).abs() < 1e-12 && (t[5] - 0.3).abs() < 1e-12);
    }
}
