//! ψ in isolation: a hand holding a box on its upturned palm moves it to a commanded 6D target.

use dgrasp::env::motion_synthesis::wrist_targets;
use dgrasp::sim::hand_model::HandModel;
use dgrasp::sim::rotation::quat_from_wxyz;
use dgrasp::sim::scenarios::*;
use dgrasp::sim::world::*;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

#[test]
fn psi_brings_a_held_object_to_its_target() {
    let model = HandModel::builtin_mano();
    let mut w = HandWorld::new(&model, SimConfig::default()).unwrap();
    let mass = 0.3;
    reset_palm_hold(&mut w, mass).unwrap();
    let mut t = palm_hold_targets(&model, 0.7);
    w.set_targets(&t).unwrap();
    for _ in 0..20 {
        w.step_control().unwrap();
    }
    // Motion mode as the reference's set_root_control: gain 500, 10·m upward feed-forward.
    // Test-mode wrist control: translation gain 500, 10 × mass upward feed-forward.
    w.set_wrist_lift(500.0, 10.0 * mass);
    let base = palm_up_base();
    let pose = |w: &HandWorld| {
        let o = w.object_state().unwrap();
        Isometry3::from_parts(
            Translation3::from(Vector3::from(o.position)),
            quat_from_wxyz(o.quaternion),
        )
    };
    let start = pose(&w);
    let target = Isometry3::from_parts(
        Translation3::from(start.translation.vector + Vector3::new(0.05, -0.03, 0.08)),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.15) * start.rotation,
    );
    let steps = 300;
    for k in 0..steps {
        let q = w.q();
        let wt = wrist_targets(k, &q[..6], &base, &pose(&w), &target);
        t[..6].copy_from_slice(&wt);
        w.set_targets(&t).unwrap();
        w.step_control().unwrap();
    }
    let end = pose(&w);
    let pos_err = (end.translation.vector - target.translation.vector).norm();
    let rot_err = (end.rotation.inverse() * target.rotation).angle();
    eprintln!(
        "ψ: after {steps} steps (9 s) object {:.1} mm / {:.3} rad from a target 10 cm and 0.15 rad away",
        pos_err * 1e3,
        rot_err
    );
    assert!(pos_err < 0.01, "position error {pos_err} m");
    assert!(rot_err < 0.05, "rotation error {rot_err} rad");
}
