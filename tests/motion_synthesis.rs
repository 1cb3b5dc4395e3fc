//! ψ in isolation: a hand holding a box on its upturned palm moves it to a commanded 6D target.

use dgrasp::env::motion_synthesis::wrist_targets;
use dgrasp::sim::config::*;
use dgrasp::sim::hand_model::HandModel;
use dgrasp::sim::world::*;
use dgrasp::testbed::scenes::*;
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
    let pose = |w: &HandWorld| w.object_state().unwrap().pose.isometry();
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
    write_motion_targets(&targets, &[[0.0, 0.0, 0.05]], &[[0.0; 3]]);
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
    // The recorded episode: initial state + 61 grasp steps (the reference's motion runner
    // switches when step > 60) + 10 motion steps, phases 0 then 2.
    let episode = tmp.path().join("rec").join("episode_0000_target_000.npz");
    let rec = dgrasp::data::episode::EpisodeRecord::read(&episode).unwrap();
    assert_eq!(rec.len(), 72);
    assert!(rec.phase[..62].iter().all(|&p| p == 0.0));
    assert!(rec.phase[62..].iter().all(|&p| p == 2.0));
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

fn demo_env(controller: dgrasp::env::config::MotionController) -> dgrasp::env::vec_env::VecEnv {
    use dgrasp::data::labels::LabelSet;
    use dgrasp::data::objects::Catalogue;
    let set = LabelSet::load_with(
        std::path::Path::new("assets/labels/demo_labels.npz"),
        &Catalogue::builtin(),
    )
    .unwrap();
    let mut task = dgrasp::env::config::GraspTaskConfig::default();
    task.motion.steps = 10;
    task.motion.controller = controller;
    dgrasp::env::vec_env::VecEnv::new(
        &HandModel::builtin_mano(),
        &SimConfig::default(),
        &task,
        &set.labels[..1],
        1,
        None,
        dgrasp::data::mesh::MeshCollision::ConvexHull,
        1,
        1,
    )
    .unwrap()
}

/// Flat-RL and learned ψ: the target features are the object's remaining displacement in the
/// initial wrist frame; in the motion phase a zero action holds the wrist where it is (no ψ
/// bias), and the motion reward is −2·MPE − 0.25·geodesic (added to the total for Flat-RL only).
#[test]
fn learned_motion_controllers_see_the_target_and_get_the_motion_reward() {
    use dgrasp::env::config::MotionController;
    use dgrasp::env::grasp_env::TARGET_FEATURE_DIM;
    use dgrasp::env::motion_synthesis::remaining_displacement;
    let mut flat = demo_env(MotionController::Flat);
    let mut psi = demo_env(MotionController::Psi);
    assert_eq!(
        flat.observation_dim(),
        psi.observation_dim() + TARGET_FEATURE_DIM
    );
    assert_eq!(psi.motion_observation_dim(), flat.observation_dim());
    // One grasp step, then the environments enter the motion phase themselves.
    use dgrasp::env::grasp_env::{Episode, Start};
    let reset = |v: &mut dgrasp::env::vec_env::VecEnv, target| {
        v.reset(Start::Approach { noise: false }, |_| Episode::Motion {
            grasp_steps: 1,
            motion_steps: 3,
            freeze_fingers: false,
            target,
        })
        .unwrap()
    };
    reset(&mut flat, Isometry3::identity());
    let e = &flat.envs()[0];
    let object = e.object_pose();
    let target = Isometry3::from_parts(
        Translation3::from(object.translation.vector + Vector3::new(0.1, -0.05, 0.2)),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.3) * object.rotation,
    );
    for v in [&mut flat, &mut psi] {
        reset(v, target);
    }
    let mut obs = Vec::new();
    flat.observe(&mut obs);
    let features = &obs[obs.len() - TARGET_FEATURE_DIM..];
    let init_rot = flat.envs()[0].initial_wrist().rotation;
    let d = init_rot.inverse() * Vector3::new(0.1, -0.05, 0.2);
    let expected = remaining_displacement(&flat.envs()[0].initial_wrist(), &object, &target);
    for k in 0..3 {
        assert!(
            (features[k] as f64 - d[k]).abs() < 1e-6,
            "{features:?} vs {d:?}"
        );
    }
    for k in 0..6 {
        assert!((features[k] as f64 - expected[k]).abs() < 1e-6);
    }
    let zero = vec![0.0f32; 51];
    // Grasp phase: no motion reward.
    let out = flat.step(&zero).unwrap();
    assert_eq!(out.motion_rewards, vec![0.0]);
    psi.step(&zero).unwrap();
    for v in [&mut flat, &mut psi] {
        v.step(&zero).unwrap();
    }
    let q_flat = flat.envs()[0].state().q.clone();
    let q_psi = psi.envs()[0].state().q.clone();
    let out_flat = flat.step(&zero).unwrap();
    let out_psi = psi.step(&zero).unwrap();
    // Wrist PD targets of this step: the current coordinates for Flat-RL, ψ-biased otherwise.
    let t_flat = flat.envs()[0].world().targets();
    let t_psi = psi.envs()[0].world().targets();
    for k in 0..6 {
        assert!((t_flat[k] - q_flat[k]).abs() < 1e-12, "flat target {k}");
    }
    assert!(
        (0..3).any(|k| (t_psi[k] - q_psi[k]).abs() > 1e-5),
        "ψ biases the wrist toward the target"
    );
    for (v, out) in [(&flat, &out_flat), (&psi, &out_psi)] {
        let e = &v.envs()[0];
        let o = e.object_pose();
        let mpe = (o.translation.vector - target.translation.vector).norm();
        let geo = o.rotation.angle_to(&target.rotation);
        assert!((out.motion_rewards[0] - (-2.0 * mpe - 0.25 * geo)).abs() < 1e-9);
        assert!(out.motion_rewards[0] < -0.4, "{}", out.motion_rewards[0]);
    }
    // The grasp reward with the reference weights, recomputed from its terms.
    let grasp_only = |out: &dgrasp::env::vec_env::VecStep| {
        let t = &out.terms[0];
        2.0 * t.position + 0.1 * t.pose + t.contact + 2.0 * t.impulse
            - t.object_velocity
            - 0.5 * t.wrist_linear_velocity
            - 0.5 * t.wrist_angular_velocity
    };
    let flat_total = grasp_only(&out_flat) + out_flat.motion_rewards[0];
    assert!((out_flat.rewards[0] - flat_total).abs() < 1e-9);
    assert!((out_psi.rewards[0] - grasp_only(&out_psi)).abs() < 1e-9);
}

/// `train-motion` with the learned ψ: the wrist policy (6 actions, φ + target features) is
/// trained beside the frozen grasp policy, written as `motion_policy.json`, resumed, and used by
/// `eval --task motion`.
#[test]
fn train_motion_learned_psi_writes_a_wrist_policy_that_eval_uses() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("learned");
    let run_s = run.to_str().unwrap();
    let args = |iterations: &'static str| {
        [
            "train-motion",
            "--from",
            "assets/pretrained/demo",
            "--object",
            "102",
            "--envs-per-label",
            "1",
            "--iterations",
            iterations,
            "--set",
            "task.motion.steps=5",
            "--set",
            "task.motion.controller=learned",
            "--set",
            "checkpoint_every=1",
            "--out",
            run_s,
        ]
    };
    dgrasp_ok(args("1"));
    let read = |p: std::path::PathBuf| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
    };
    let wrist = read(run.join("motion_policy.json"));
    assert_eq!(wrist["layout"]["obs_dim"], 285);
    assert_eq!(wrist["layout"]["act_dim"], 6);
    let params = |p: &str| {
        let file = std::path::Path::new(p);
        let policy: dgrasp::rl::checkpoint::PolicySnapshot =
            dgrasp::io::json::read_json(file).unwrap();
        policy
            .params
            .iter()
            .map(|v| v.to_bits())
            .collect::<Vec<_>>()
    };
    assert_eq!(
        params(run.join("policy.json").to_str().unwrap()),
        params("assets/pretrained/demo/policy.json"),
        "the grasp policy stays frozen"
    );
    dgrasp_ok(["train-motion", "--resume", run_s, "--iterations", "2"]);
    let metrics = std::fs::read_to_string(run.join("metrics.csv")).unwrap();
    assert_eq!(metrics.lines().count(), 3, "{metrics}");
    let json = tmp.path().join("m.json");
    // Targets of its own, so that the test needs no reference data.
    let targets = tmp.path().join("targets.npz");
    write_motion_targets(
        &targets,
        &[[0.0, 0.0, 0.1], [0.05, 0.0, 0.1]],
        &[[0.0, 0.0, 0.2], [0.1, 0.0, 0.0]],
    );
    dgrasp_ok([
        "eval",
        "--task",
        "motion",
        "--targets",
        targets.to_str().unwrap(),
        "--motion-steps",
        "5",
        "--object",
        "102",
        "--policy",
        run_s,
        "--json",
        json.to_str().unwrap(),
    ]);
    let r = read(json);
    assert!(r["total"]["mpe_m"].as_f64().unwrap() > 0.0);
    // Without a grasp policy the variant cannot start.
    let out = cli_run::dgrasp([
        "train-motion",
        "--set",
        "task.motion.controller=learned",
        "--iterations",
        "1",
        "--out",
        tmp.path().join("none").to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--from"));
}

/// Writes a motion-target file (`target_pos`, `ang_noise`, one row per target).
fn write_motion_targets(path: &std::path::Path, target_pos: &[[f64; 3]], ang_noise: &[[f64; 3]]) {
    let mut f = dgrasp::io::ArrayFile::default();
    for (name, rows) in [("target_pos", target_pos), ("ang_noise", ang_noise)] {
        f.arrays.insert(
            name.into(),
            dgrasp::io::Array {
                shape: vec![rows.len(), 3],
                data: rows.iter().flatten().copied().collect(),
            },
        );
    }
    f.write_npz(path, &[]).unwrap();
}
