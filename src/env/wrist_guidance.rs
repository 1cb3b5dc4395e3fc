//! Wrist guidance: the bias of the wrist translation targets is the label's wrist position carried
//! along with the object's current pose, expressed in the episode's initial wrist frame (the
//! reference's `root_guided` branch of `step`).

use nalgebra::{Isometry3, Vector3};

/// The guided bias (3, m, initial-wrist frame): `init_rotᵀ (R_obj · k₀ + t_obj − init_root)`,
/// with `k₀` the label's wrist keypoint in the object frame and `object` the object's current
/// world pose.
pub fn guided_translation_bias(
    initial_wrist: &Isometry3<f64>,
    object: &Isometry3<f64>,
    wrist_keypoint_in_object: &Vector3<f64>,
) -> Vector3<f64> {
    let target_world = object * nalgebra::Point3::from(*wrist_keypoint_in_object);
    initial_wrist
        .rotation
        .inverse_transform_vector(&(target_world.coords - initial_wrist.translation.vector))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    #[test]
    fn bias_follows_the_object_and_is_in_the_initial_wrist_frame() {
        // Initial wrist at (1, 0, 0) turned 90° about z; object at (2, 1, 0), unrotated; the label
        // wants the wrist 0.1 m along the object's x.
        let wrist = Isometry3::from_parts(
            Translation3::new(1.0, 0.0, 0.0),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2),
        );
        let object = Isometry3::translation(2.0, 1.0, 0.0);
        let b = guided_translation_bias(&wrist, &object, &Vector3::new(0.1, 0.0, 0.0));
        // Target in world (2.1, 1, 0) → relative (1.1, 1, 0) → in the wrist frame (1, −1.1, 0).
        assert!((b - Vector3::new(1.0, -1.1, 0.0)).norm() < 1e-12, "{b}");
        // The object moves by +0.2 along world y, which is the initial wrist's x axis.
        let moved = Isometry3::translation(2.0, 1.2, 0.0);
        let b2 = guided_translation_bias(&wrist, &moved, &Vector3::new(0.1, 0.0, 0.0));
        assert!(
            (b2 - b - Vector3::new(0.2, 0.0, 0.0)).norm() < 1e-12,
            "{b2}"
        );
    }
}
