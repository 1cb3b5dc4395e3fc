//! ψ in isolation: a hand holding a box on its upturned palm moves it to a commanded 6D target.

use dgrasp::env::motion_synthesis::wrist_targets;
use dgrasp::sim::hand_model::HandModel;
use dgrasp::sim::rotation::quat_from_wxyz;
use dgrasp::sim::scenarios::*;
use dgrasp::sim::world::*;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

mod cli_run;
use cli_run::dgrasp_ok;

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

/// The command line: `train-motion --from` a policy runs episodes with a motion phase (its
/// episode length is grasp + motion steps), and `eval --task motion` reports success, MPE and
/// geodesic in JSON.
#[test]
fn train_motion_continues_a_policy_and_eval_reports_motion_metrics() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("motion");
    let run_s = run.to_str().unwrap();
    let log = dgrasp_ok([
        "train-motion",
        "--from",
        "assets/pretrained/demo",
        "--object",
        "101",
        "--envs-per-label",
        "1",
        "--iterations",
        "1",
        "--set",
        "task.motion.steps=5",
        "--set",
        "eval_every=0",
        "--out",
        run_s,
    ]);
    assert!(log.contains("65 steps/episode"), "{log}");
    let cfg: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("config.json")).unwrap()).unwrap();
    assert_eq!(cfg["task"]["motion"]["steps"], 5);

    // A motion-target file of our own: lift by 5 cm, no rotation.
    let targets = tmp.path().join("targets.npz");
    let mut f = dgrasp::data::arrays::ArrayFile::default();
    for (name, data) in [
        ("target_pos", vec![0.0, 0.0, 0.05]),
        ("ang_noise", vec![0.0; 3]),
    ] {
        f.arrays.insert(
            name.into(),
            dgrasp::data::arrays::Array {
                shape: vec![1, 3],
                data,
            },
        );
    }
    f.write_npz(&targets, &[]).unwrap();
    let json = tmp.path().join("motion.json");
    dgrasp_ok([
        "eval",
        "--task",
        "motion",
        "--motion-steps",
        "10",
        "--object",
        "101",
        "--policy",
        run_s,
        "--targets",
        targets.to_str().unwrap(),
        "--json",
        json.to_str().unwrap(),
        "--record",
        tmp.path().join("rec").to_str().unwrap(),
    ]);
    // The recorded episode: initial state + 60 grasp + 10 motion steps, phases 0 then 2.
    let episode = tmp.path().join("rec").join("episode_0000_target_000.npz");
    let rec = dgrasp::eval::recording::EpisodeRecord::read(&episode).unwrap();
    assert_eq!(rec.len(), 71);
    assert!(rec.phase[..61].iter().all(|&p| p == 0.0));
    assert!(rec.phase[61..].iter().all(|&p| p == 2.0));
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let total = &r["total"];
    assert!(total["mpe_m"].as_f64().unwrap() >= 0.0);
    assert!(total["geodesic_rad"].as_f64().unwrap() >= 0.0);
    assert!((0.0..=1.0).contains(&total["success"].as_f64().unwrap()));
    assert_eq!(
        total["n_episodes"].as_u64().unwrap() as usize,
        r["per_episode"].as_array().unwrap().len()
    );
}
