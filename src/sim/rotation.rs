//! Rotation conventions shared by the hand model, the labels and the simulator (f64, radians).
//!
//! The reference (RaiSim D-Grasp) uses intrinsic X-then-Y-then-Z Euler angles for the wrist and
//! every finger joint: `R = Rx(a) · Ry(b) · Rz(c)`. URDF origins use fixed-axis roll-pitch-yaw:
//! `R = Rz(yaw) · Ry(pitch) · Rx(roll)`.

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};

/// Rotation matrix of intrinsic XYZ Euler angles `e = (a, b, c)`: `Rx(a) · Ry(b) · Rz(c)`.
pub fn euler_xyz_to_matrix(e: [f64; 3]) -> Matrix3<f64> {
    let rx = Rotation3::from_axis_angle(&Vector3::x_axis(), e[0]);
    let ry = Rotation3::from_axis_angle(&Vector3::y_axis(), e[1]);
    let rz = Rotation3::from_axis_angle(&Vector3::z_axis(), e[2]);
    (rx * ry * rz).into_inner()
}

/// Unit quaternion of intrinsic XYZ Euler angles (see [`euler_xyz_to_matrix`]).
pub fn euler_xyz_to_quat(e: [f64; 3]) -> UnitQuaternion<f64> {
    UnitQuaternion::from_matrix(&euler_xyz_to_matrix(e))
}

/// Intrinsic XYZ Euler angles `(a, b, c)` of a rotation matrix, with `b ∈ [−π/2, π/2]`.
///
/// Inverse of [`euler_xyz_to_matrix`] away from the singularity `|b| = π/2`, where `c` is set to 0.
pub fn matrix_to_euler_xyz(m: &Matrix3<f64>) -> [f64; 3] {
    // R = Rx(a)Ry(b)Rz(c): R[0][2] = sin b, R[1][2] = −sin a cos b, R[2][2] = cos a cos b,
    // R[0][0] = cos b cos c, R[0][1] = −cos b sin c.
    let sb = m[(0, 2)].clamp(-1.0, 1.0);
    let b = sb.asin();
    if sb.abs() < 1.0 - 1e-12 {
        let a = (-m[(1, 2)]).atan2(m[(2, 2)]);
        let c = (-m[(0, 1)]).atan2(m[(0, 0)]);
        [a, b, c]
    } else {
        // Gimbal lock: only a ± c is defined; put it all in a.
        let a = m[(2, 1)].atan2(m[(1, 1)]);
        [a, b, 0.0]
    }
}

/// Rotation matrix of URDF fixed-axis roll-pitch-yaw: `Rz(yaw) · Ry(pitch) · Rx(roll)`.
pub fn rpy_to_matrix(rpy: [f64; 3]) -> Matrix3<f64> {
    Rotation3::from_euler_angles(rpy[0], rpy[1], rpy[2]).into_inner()
}

/// Rigid transform from a translation (m) and URDF roll-pitch-yaw (rad).
pub fn isometry_from_xyz_rpy(xyz: [f64; 3], rpy: [f64; 3]) -> Isometry3<f64> {
    let rot = UnitQuaternion::from_matrix(&rpy_to_matrix(rpy));
    Isometry3::from_parts(Translation3::new(xyz[0], xyz[1], xyz[2]), rot)
}

/// Quaternion from the (w, x, y, z) order used by the labels; normalised.
pub fn quat_from_wxyz(q: [f64; 4]) -> UnitQuaternion<f64> {
    UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[0], q[1], q[2], q[3]))
}

/// The (w, x, y, z) components of a unit quaternion.
pub fn quat_to_wxyz(q: &UnitQuaternion<f64>) -> [f64; 4] {
    [q.w, q.i, q.j, q.k]
}

/// Wraps an angle to `[−π, π]`.
pub fn wrap_angle(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut r = a.rem_euclid(two_pi);
    if r > std::f64::consts::PI {
        r -= two_pi;
    }
    r
}

/// E(e): Euler XYZ rates → angular velocity in the joint's parent frame, for
/// R = Rx(a)·Ry(b)·Rz(c): ω = ȧ·x + ḃ·Rx(a)·y + ċ·Rx(a)·Ry(b)·z.
pub fn euler_rate_map(e: [f64; 3]) -> Matrix3<f64> {
    let rx = euler_xyz_to_matrix([e[0], 0.0, 0.0]);
    let rxy = euler_xyz_to_matrix([e[0], e[1], 0.0]);
    Matrix3::from_columns(&[Vector3::x(), rx * Vector3::y(), rxy * Vector3::z()])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn euler_round_trip() {
        for e in [
            [0.3, -0.4, 1.2],
            [-2.0, 1.2, -3.0],
            [0.0, 0.0, 0.0],
            [3.0, -1.5, 0.1],
        ] {
            let back = matrix_to_euler_xyz(&euler_xyz_to_matrix(e));
            let m0 = euler_xyz_to_matrix(e);
            let m1 = euler_xyz_to_matrix(back);
            assert!((m0 - m1).norm() < 1e-12, "{e:?} -> {back:?}");
            assert!((back[1] - e[1]).abs() < 1e-12 || e[1].abs() > 1.5);
        }
    }

    #[test]
    fn euler_is_intrinsic_xyz() {
        // Hand-computed: Rx(π/2)·Rz(π/2) maps x to (0, 0, 1)... Rz(π/2) x = y, then Rx(π/2) y = z.
        let m = euler_xyz_to_matrix([
            std::f64::consts::FRAC_PI_2,
            0.0,
            std::f64::consts::FRAC_PI_2,
        ]);
        let v = m * Vector3::x();
        assert!((v - Vector3::z()).norm() < 1e-12);
    }

    #[test]
    fn rpy_is_fixed_axis() {
        // Rz(π/2)·Rx(π/2): x stays x under Rx, then goes to y under Rz.
        let m = rpy_to_matrix([
            std::f64::consts::FRAC_PI_2,
            0.0,
            std::f64::consts::FRAC_PI_2,
        ]);
        assert!((m * Vector3::x() - Vector3::y()).norm() < 1e-12);
        // z goes to −y under Rx(π/2), then to x under Rz(π/2).
        assert!((m * Vector3::z() - Vector3::x()).norm() < 1e-12);
    }

    #[test]
    fn wrap() {
        assert!((wrap_angle(3.5) - (3.5 - std::f64::consts::TAU)).abs() < 1e-12);
        assert!((wrap_angle(-0.2) + 0.2).abs() < 1e-12);
    }
}
