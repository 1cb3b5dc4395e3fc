//! The grasp task's frames and the training command: features at the label pose, wrist
//! guidance, checkpoint round trip and bit-for-bit resume.

use dgrasp::data::labels::LabelSet;
use dgrasp::data::mesh::{object_spec, MeshCollision};
use dgrasp::env::features::{TaskState, FEATURE_DIM};
use dgrasp::env::goal::GraspGoal;
use dgrasp::sim::config::SimConfig;
use dgrasp::sim::hand_model::HandModel;
use dgrasp::sim::object::ObjectInertia;
use dgrasp::sim::rotation::euler_xyz_to_quat;
use dgrasp::sim::world::{HandState, HandWorld, ObjectState};
use nalgebra::{Isometry3, Translation3, Vector3};
use std::path::Path;

mod cli_run;
use cli_run::{dgrasp, dgrasp_ok};

#[test]
fn features_vanish_at_the_label_pose() {
    let set = LabelSet::load(Path::new("assets/labels/demo_labels.npz")).unwrap();
    let model = HandModel::builtin_mano();
    let mut world = HandWorld::new(&model, SimConfig::default()).unwrap();
    for l in set.labels.iter().step_by(5) {
        let spec = object_spec(
            &l.object,
            None,
            MeshCollision::ConvexHull,
            ObjectInertia::Identity,
        )
        .unwrap();
        world.set_object(Some(&spec));
        // Base at the label's wrist pose, wrist coordinates 0, fingers at the label.
        let q = &l.grasp_qpos;
        let base = Isometry3::from_parts(
            Translation3::new(q[0], q[1], q[2]),
            euler_xyz_to_quat([q[3], q[4], q[5]]),
        );
        let mut hq = vec![0.0; 51];
        hq[6..].copy_from_slice(&q[6..]);
        let o = l.object_grasp_pose;
        world
            .reset(
                &base,
                &HandState {
                    q: hq,
                    qd: vec![0.0; 51],
                },
                Some(&ObjectState::at_rest(o)),
            )
            .unwrap();
        let goal = GraspGoal::from_label(l);
        let s = TaskState::read(&world, &goal, Vector3::from(o.position), 1.0);
        let worst = s
            .keypoint_offsets
            .iter()
            .fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(worst < 1e-5, "keypoint offsets {worst} m at the label pose");
        let pose = s.pose_error.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(pose < 1e-5, "pose error {pose} rad at the label pose");
        assert!(
            s.object_displacement.norm() < 1e-6,
            "{}",
            s.object_displacement.norm()
        );
        let mut phi = Vec::new();
        s.features(&goal, true, &mut phi);
        assert_eq!(phi.len(), FEATURE_DIM);
        // Wrist above the table: (0, 0, z − 0.5) in the wrist frame keeps its length.
        assert!(
            (s.wrist_above_table.norm() - (world.keypoint_frames()[0].translation.z - 0.5).abs())
                .abs()
                < 1e-9
        );
    }
}

fn train(dir: &Path, extra: &[&str]) {
    let mut args: Vec<std::ffi::OsString> = [
        "train-grasp",
        "--recipe",
        "reference",
        "--object",
        "101",
        "--envs-per-label",
        "1",
        "--threads",
        "2",
        "--set",
        "task.grasp_steps=4",
        "--set",
        "task.trail_steps=4",
        "--set",
        "eval_every=0",
        "--set",
        "checkpoint_every=1",
    ]
    .iter()
    .chain(extra)
    .map(Into::into)
    .collect();
    args.push("--out".into());
    args.push(dir.into());
    dgrasp_ok(args);
}

#[test]
fn resume_continues_bit_for_bit_and_checkpoints_round_trip() {
    let tmp = tempfile::tempdir().unwrap();
    let straight = tmp.path().join("straight");
    let split = tmp.path().join("split");
    train(&straight, &["--iterations", "3"]);
    train(&split, &["--iterations", "2"]);
    let out = resume_in(Path::new("."), &split, &[]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let a = std::fs::read_to_string(straight.join("policy.json")).unwrap();
    let b = std::fs::read_to_string(split.join("policy.json")).unwrap();
    assert_eq!(a, b, "resumed run differs from the straight run");
    let ca = std::fs::read_to_string(straight.join("checkpoints/latest.json")).unwrap();
    let cb = std::fs::read_to_string(split.join("checkpoints/latest.json")).unwrap();
    assert_eq!(ca, cb);
    // The metrics log has one row per iteration after the resume too.
    let rows = std::fs::read_to_string(split.join("metrics.csv")).unwrap();
    assert_eq!(rows.lines().count(), 4);

    // A checkpoint read back acts identically.
    let p: dgrasp::rl::checkpoint::PolicySnapshot =
        dgrasp::io::json::read_json(&straight.join("policy.json")).unwrap();
    let obs: Vec<f32> = (0..p.layout.obs_dim)
        .map(|i| (i as f32 * 0.37).sin())
        .collect();
    let again: dgrasp::rl::checkpoint::PolicySnapshot = serde_json::from_str(&a).unwrap();
    let (x, y) = (p.act_mean(&obs, 1), again.act_mean(&obs, 1));
    assert!(x.iter().zip(&y).all(|(u, v)| u.to_bits() == v.to_bits()));
}

/// With `imitation.iterations = 2`, the first two iterations clone the scripted expert (their
/// KL column is 0: no PPO step), the third is PPO; the run differs from PPO alone, and a resume
/// across the switch continues bit for bit.
#[test]
fn imitation_iterations_clone_the_expert_then_ppo_takes_over() {
    let tmp = tempfile::tempdir().unwrap();
    let cloned = tmp.path().join("cloned");
    let split = tmp.path().join("split");
    let plain = tmp.path().join("plain");
    let imitation = [
        "--set",
        "imitation.iterations=2",
        "--set",
        "task.expert_close_step=2",
    ];
    train(&cloned, &[&["--iterations", "3"][..], &imitation].concat());
    train(&split, &[&["--iterations", "1"][..], &imitation].concat());
    train(&plain, &["--iterations", "3"]);
    let out = resume_in(Path::new("."), &split, &[]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let read = |d: &Path| std::fs::read_to_string(d.join("policy.json")).unwrap();
    assert_eq!(
        read(&cloned),
        read(&split),
        "resume across the switch differs"
    );
    assert_ne!(read(&cloned), read(&plain));
    let csv = std::fs::read_to_string(cloned.join("metrics.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let kl = header.iter().position(|&h| h == "kl").unwrap();
    let kls: Vec<f64> = csv
        .lines()
        .skip(1)
        .map(|row| row.split(',').nth(kl).unwrap().parse().unwrap())
        .collect();
    assert_eq!(kls[..2], [0.0, 0.0], "{kls:?}");
    assert!(kls[2] > 0.0, "{kls:?}");
}

#[test]
fn bad_set_keys_are_named() {
    let tmp = tempfile::tempdir().unwrap();
    let out = dgrasp([
        std::ffi::OsString::from("train-grasp"),
        "--set".into(),
        "ppo.learnin_rate=1".into(),
        "--out".into(),
        tmp.path().join("x").into(),
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("learnin_rate") && err.contains("learning_rate"),
        "{err}"
    );
}

/// The reference's recipe is one named setting away from `train-grasp`'s default (the
/// label-search recipe, run without `--config` in `tests/search.rs`): `--recipe reference`
/// starts from `configs/train-grasp.json`; `--recipe` beside `--config` is refused.
#[test]
fn the_reference_recipe_is_one_named_setting_away() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("reference");
    let out = dgrasp([
        std::ffi::OsString::from("train-grasp"),
        "--recipe".into(),
        "reference".into(),
        "--object".into(),
        "101".into(),
        "--iterations".into(),
        "0".into(),
        "--threads".into(),
        "1".into(),
        "--out".into(),
        run.clone().into(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let read = |p: &Path| -> dgrasp::run::config::TrainConfig {
        serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
    };
    let mut shipped = read(&Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/train-grasp.json"));
    assert_ne!(
        shipped.iterations, 0,
        "the test can tell --iterations apart"
    );
    shipped.iterations = 0;
    assert_eq!(read(&run.join("config.json")), shipped);
    let out = dgrasp([
        std::ffi::OsString::from("train-grasp"),
        "--recipe".into(),
        "reference".into(),
        "--config".into(),
        "configs/train-grasp.json".into(),
        "--out".into(),
        tmp.path().join("never").into(),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "a usage error: {err}");
    assert!(
        err.contains("--recipe") && err.contains("--config"),
        "{err}"
    );
    assert!(!tmp.path().join("never").exists());
}

/// `dgrasp train-grasp --resume DIR` with `extra` options, run from `cwd`.
fn resume_in(cwd: &Path, dir: &Path, extra: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_dgrasp"))
        .current_dir(cwd)
        .args(["train-grasp", "--iterations", "3", "--threads", "1"])
        .args(extra)
        .arg("--resume")
        .arg(dir)
        .output()
        .expect("run dgrasp")
}

#[test]
fn resume_refuses_conflicting_options_and_falls_back_past_a_damaged_latest() {
    let tmp = tempfile::tempdir().unwrap();
    let straight = tmp.path().join("straight");
    let split = tmp.path().join("split");
    train(&straight, &["--iterations", "3"]);
    train(&split, &["--iterations", "2"]);
    let config_before = std::fs::read(split.join("config.json")).unwrap();

    // Options that would change the run are refused, naming them; the run dir is untouched.
    for extra in [
        &["--set", "ppo.learning_rate=0.1"][..],
        &["--seed", "7"],
        &["--envs-per-label", "2"],
    ] {
        let out = resume_in(Path::new("."), &split, extra);
        assert!(!out.status.success());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(extra[0]) && err.contains("--resume"), "{err}");
    }
    assert_eq!(
        std::fs::read(split.join("config.json")).unwrap(),
        config_before
    );

    // A damaged latest.json: the newest valid iter_*.json is used, from another working
    // directory (the run stored absolute label paths), and the result is the straight run's.
    std::fs::write(split.join("checkpoints/latest.json"), b"{ truncated").unwrap();
    let out = resume_in(tmp.path(), &split, &[]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("iter_00002.json"), "{err}");
    assert_eq!(
        std::fs::read_to_string(straight.join("policy.json")).unwrap(),
        std::fs::read_to_string(split.join("policy.json")).unwrap()
    );

    // No usable checkpoint at all: an error, not a fresh run over the old files.
    for entry in std::fs::read_dir(split.join("checkpoints")).unwrap() {
        std::fs::write(entry.unwrap().path(), b"not json").unwrap();
    }
    let metrics_before = std::fs::read(split.join("metrics.csv")).unwrap();
    let out = resume_in(Path::new("."), &split, &[]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("no usable checkpoint"), "{err}");
    assert_eq!(
        std::fs::read(split.join("metrics.csv")).unwrap(),
        metrics_before
    );
}

#[test]
fn physical_settings_out_of_range_are_refused_naming_the_key() {
    let tmp = tempfile::tempdir().unwrap();
    for (set, key) in [
        ("sim.dt=-1", "sim.dt"),
        ("sim.dt=0", "sim.dt"),
        ("sim.substeps=0", "sim.substeps"),
        ("sim.friction=-0.5", "sim.friction"),
        (
            "sim.contact.natural_frequency=0",
            "sim.contact.natural_frequency",
        ),
        ("ppo.minibatches=0", "ppo.minibatches"),
        ("task.finger_action_std=-1", "task.finger_action_std"),
    ] {
        let out_dir = tmp.path().join("never");
        let train = dgrasp([
            std::ffi::OsString::from("train-grasp"),
            "--set".into(),
            set.into(),
            "--out".into(),
            out_dir.clone().into(),
        ]);
        let eval = dgrasp(["eval", "--policy", "gt-pd", "--set", set]);
        for (command, out) in [("train-grasp", train), ("eval", eval)] {
            let err = String::from_utf8_lossy(&out.stderr);
            assert_eq!(out.status.code(), Some(1), "{command} --set {set}: {err}");
            assert!(err.contains(key), "{command} --set {set}: {err}");
        }
        assert!(!out_dir.exists(), "{set}: the run dir was created");
    }
    // An unknown key inside a nested section of a config file.
    let cfg = tmp.path().join("config.json");
    let mut value: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/configs/train-grasp.json"
        ))
        .unwrap(),
    )
    .unwrap();
    value["sim"]["dtt"] = serde_json::json!(0.002);
    std::fs::write(&cfg, value.to_string()).unwrap();
    let out = dgrasp([
        std::ffi::OsString::from("train-grasp"),
        "--config".into(),
        cfg.into(),
        "--out".into(),
        tmp.path().join("never").into(),
    ]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("dtt"));
}

#[test]
fn a_policy_shorter_than_its_layout_and_zero_counts_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("cut");
    std::fs::create_dir_all(&dir).unwrap();
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/pretrained/demo");
    std::fs::copy(src.join("config.json"), dir.join("config.json")).unwrap();
    let mut policy: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(src.join("policy.json")).unwrap()).unwrap();
    policy["params"].as_array_mut().unwrap().truncate(100);
    std::fs::write(dir.join("policy.json"), policy.to_string()).unwrap();
    let out = dgrasp([
        std::ffi::OsString::from("eval"),
        "--policy".into(),
        dir.clone().into(),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("policy.json") && err.contains("parameters"),
        "{err}"
    );
    let out = dgrasp([
        std::ffi::OsString::from("train-grasp"),
        "--envs-per-label".into(),
        "0".into(),
        "--out".into(),
        tmp.path().join("never").into(),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "a usage error: {err}");
    assert!(
        err.contains("--envs-per-label") && err.contains("1..=10000"),
        "{err}"
    );
}

/// The demo labels, and environments of the first `labels` of them (`envs_per_label` each) with
/// the task settings `task`, the default physics and seed `seed`, on one thread.
fn demo_venv(
    task: &dgrasp::env::config::GraspTaskConfig,
    labels: usize,
    envs_per_label: usize,
    seed: u64,
) -> (LabelSet, dgrasp::env::vec_env::VecEnv) {
    let set = LabelSet::load_with(
        Path::new("assets/labels/demo_labels.npz"),
        &dgrasp::data::objects::Catalogue::builtin(),
    )
    .unwrap();
    let venv = dgrasp::env::vec_env::VecEnv::new(
        &HandModel::builtin_mano(),
        &SimConfig::default(),
        task,
        &set.labels[..labels],
        envs_per_label,
        None,
        MeshCollision::ConvexHull,
        1,
        seed,
    )
    .unwrap();
    (set, venv)
}

/// The start-state curriculum: at share 1 every training episode starts with the hand at its
/// label's grasp configuration and the object at its grasp pose; at share 0 the reset is the
/// usual one, drawing exactly what it drew before the curriculum existed.
#[test]
fn curriculum_starts_put_the_hand_at_the_label_pose() {
    use dgrasp::env::grasp_env::{Episode, Start};
    let build = || demo_venv(&Default::default(), 2, 3, 7).1;
    let (set, mut at_label) = demo_venv(&Default::default(), 2, 3, 7);
    at_label
        .reset(Start::Curriculum { label_share: 1.0 }, |_| {
            Episode::Training
        })
        .unwrap();
    for (i, e) in at_label.envs().iter().enumerate() {
        let l = &set.labels[i / 3];
        let wrist = e.initial_wrist().translation.vector;
        for k in 0..3 {
            assert_eq!(wrist[k], l.grasp_qpos[k], "env {i}: wrist");
        }
        // The simulator holds coordinates in f32.
        let fingers = e.state().q[6..].iter().zip(&l.grasp_qpos[6..]);
        assert!(
            fingers.into_iter().all(|(a, b)| (a - b).abs() < 1e-6),
            "env {i}: fingers"
        );
        let o = e.state().object_pose.position;
        let object = o.iter().zip(&l.object_grasp_pose.position);
        assert!(
            object.into_iter().all(|(a, b)| (a - b).abs() < 1e-6),
            "env {i}: object"
        );
    }
    // Share 0 is the plain noisy reset: the same initial wrists as `reset(Training, true)`.
    let (mut plain, mut off) = (build(), build());
    plain
        .reset(Start::Approach { noise: true }, |_| Episode::Training)
        .unwrap();
    off.reset(Start::Curriculum { label_share: 0.0 }, |_| {
        Episode::Training
    })
    .unwrap();
    for (a, b) in plain.envs().iter().zip(off.envs()) {
        assert_eq!(a.initial_wrist(), b.initial_wrist());
        assert_ne!(
            a.initial_wrist().translation.vector[0],
            set.labels[0].grasp_qpos[0]
        );
    }
    assert_eq!(plain.rng_states(), off.rng_states());
}

/// The scripted expert's action puts every finger's PD target at the label's angle, the four
/// fingers' flexion coordinates `expert_squeeze_rad` beyond it, and leaves the wrist alone.
#[test]
fn the_expert_targets_the_label_plus_its_squeeze() {
    use dgrasp::env::grasp_env::{Episode, Start};
    let task = dgrasp::env::config::GraspTaskConfig {
        expert_squeeze_rad: 0.2,
        ..Default::default()
    };
    let (set, mut venv) = demo_venv(&task, 1, 1, 3);
    venv.reset(Start::Approach { noise: true }, |_| Episode::Training)
        .unwrap();
    let a = venv.expert_actions();
    let std = task.action_std();
    let q = &venv.envs()[0].state().q;
    let label = &set.labels[0].grasp_qpos;
    assert!(a[..6].iter().all(|&v| v == 0.0), "wrist: {:?}", &a[..6]);
    for k in 6..51 {
        let four_finger_flexion = k < 6 + 36 && (k - 6) % 3 == 2;
        let want = label[k] + if four_finger_flexion { 0.2 } else { 0.0 };
        let target = q[k] + f64::from(a[k]) * std[k];
        assert!(
            (target - want).abs() < 1e-5,
            "coordinate {k}: {target} vs {want}"
        );
    }
}

/// With `expert_close_step`, the expert holds the fingers' targets for that many control steps
/// at the label's initial finger angles (or, with `expert_approach_fingers = flat`, at 0), then
/// targets the label.
#[test]
fn the_expert_keeps_its_approach_fingers_until_its_close_step() {
    use dgrasp::env::config::ExpertApproach;
    use dgrasp::env::grasp_env::{Episode, Start};
    for approach in [ExpertApproach::Start, ExpertApproach::Flat] {
        let task = dgrasp::env::config::GraspTaskConfig {
            expert_close_step: 2,
            expert_approach_fingers: approach,
            ..Default::default()
        };
        let (set, mut venv) = demo_venv(&task, 1, 1, 3);
        venv.reset(Start::Approach { noise: true }, |_| Episode::Training)
            .unwrap();
        let std = task.action_std();
        let targets = |venv: &dgrasp::env::vec_env::VecEnv| {
            let a = venv.expert_actions();
            let q = venv.envs()[0].state().q.clone();
            (6..51)
                .map(|k| q[k] + f64::from(a[k]) * std[k])
                .collect::<Vec<f64>>()
        };
        let label = &set.labels[0];
        let open = match approach {
            ExpertApproach::Start => label.initial_qpos[6..].to_vec(),
            ExpertApproach::Flat => vec![0.0; 45],
        };
        let near =
            |got: &[f64], want: &[f64]| got.iter().zip(want).all(|(g, w)| (g - w).abs() < 1e-5);
        for _ in 0..2 {
            let t = targets(&venv);
            assert!(near(&t, &open), "{approach:?}, approach: {t:?}");
            assert!(!near(&t, &label.grasp_qpos[6..]));
            let a = venv.expert_actions();
            venv.step(&a).unwrap();
        }
        let t = targets(&venv);
        assert!(
            near(&t, &label.grasp_qpos[6..]),
            "{approach:?}, closing: {t:?}"
        );
    }
}

/// `task.initial_fingers = flat` (the reference's `--mean_init`) starts every finger at 0 and
/// leaves the wrist where the label starts it; the expert's `start` approach then holds the flat
/// hand.
#[test]
fn flat_initial_fingers_start_the_hand_open() {
    use dgrasp::env::config::{GraspTaskConfig, InitialFingers};
    use dgrasp::env::grasp_env::{Episode, Start};
    let mut starts = Vec::new();
    for fingers in [InitialFingers::Label, InitialFingers::Flat] {
        let task = GraspTaskConfig {
            initial_fingers: fingers,
            expert_close_step: 5,
            ..Default::default()
        };
        let (set, mut venv) = demo_venv(&task, 1, 1, 3);
        venv.reset(Start::Approach { noise: false }, |_| Episode::Training)
            .unwrap();
        let q = venv.envs()[0].state().q.clone();
        let label = &set.labels[0];
        let want: Vec<f64> = match fingers {
            InitialFingers::Label => label.initial_qpos[6..].to_vec(),
            InitialFingers::Flat => vec![0.0; 45],
        };
        for (k, (got, w)) in q[6..].iter().zip(&want).enumerate() {
            assert!(
                (got - w).abs() < 1e-6,
                "{fingers:?}, finger {k}: {got} vs {w}"
            );
        }
        let a = venv.expert_actions();
        assert!(
            a[6..].iter().all(|v| v.abs() < 1e-6),
            "{fingers:?}: the expert holds the start fingers"
        );
        starts.push(venv.envs()[0].initial_wrist());
        assert!(label.initial_qpos[6..].iter().any(|v| v.abs() > 0.05));
    }
    assert_eq!(
        starts[0], starts[1],
        "the wrist starts where the label says"
    );
}

/// With `task.test_phase_in_training`, a training episode enters test mode after its grasp
/// steps (without it, it stays in the grasp phase).
#[test]
fn training_episodes_can_end_in_the_test_phase() {
    use dgrasp::env::grasp_env::{Episode, Phase, Start};
    for on in [false, true] {
        let task = dgrasp::env::config::GraspTaskConfig {
            test_phase_in_training: on,
            grasp_steps: 3,
            ..Default::default()
        };
        let (_, mut venv) = demo_venv(&task, 1, 1, 3);
        venv.reset(Start::Approach { noise: true }, |_| Episode::Training)
            .unwrap();
        let zeros = vec![0.0f32; 51];
        for _ in 0..3 {
            assert_eq!(venv.envs()[0].phase(), Phase::Grasp);
            venv.step(&zeros).unwrap();
        }
        let want = if on { Phase::Test } else { Phase::Grasp };
        assert_eq!(
            venv.envs()[0].phase(),
            want,
            "test_phase_in_training = {on}"
        );
    }
}

/// The first `labels` demo labels' environments acting around `residual`, and the same with the
/// reference's action mapping, both at their approach state.
fn around_base_and_reference(
    residual: &dgrasp::env::config::BaseResidual,
    labels: usize,
) -> (dgrasp::env::vec_env::VecEnv, dgrasp::env::vec_env::VecEnv) {
    use dgrasp::env::config::GraspTaskConfig;
    use dgrasp::env::grasp_env::{Episode, Start};
    let task = GraspTaskConfig {
        base_residual: Some(residual.clone()),
        ..Default::default()
    };
    let (_, mut venv) = demo_venv(&task, labels, 1, 3);
    let (_, mut reference) = demo_venv(&GraspTaskConfig::default(), labels, 1, 3);
    for v in [&mut venv, &mut reference] {
        v.reset(Start::Approach { noise: false }, |_| Episode::Training)
            .unwrap();
    }
    (venv, reference)
}

/// `task.base_residual`: an action of 0 sets the base controller's PD targets, and no action,
/// however large, moves a target further than its bound from them.
#[test]
fn the_base_residual_starts_at_the_base_and_stays_within_its_bound() {
    use dgrasp::env::base_controller::BaseController;
    use dgrasp::env::config::{BaseResidual, ExpertApproach};
    let base = BaseController {
        close_step: 2,
        squeeze_rad: [0.1, 0.2, 0.1, 0.0, 0.05],
        wrist_offset_m: [0.005, -0.01, 0.0],
        approach: ExpertApproach::Flat,
        rotation_guidance: 0.5,
        translation_gain: 2.0,
        approach_open_rad: 0.0,
    };
    let residual = BaseResidual {
        base,
        per_label: vec![],
        unseen: Default::default(),
        finger_bound_rad: 0.05,
        wrist_translation_bound_m: 0.004,
        wrist_rotation_bound_rad: 0.02,
    };
    let (mut venv, mut reference) = around_base_and_reference(&residual, 1);
    let zeros = vec![0.0f32; 51];
    for step in 0..4 {
        let (env, refe) = (&venv.envs()[0], &reference.envs()[0]);
        // The base controller acting through the reference's action mapping gives the same
        // targets as a zero residual.
        let base_targets = refe.pd_targets(&base.action(refe));
        let at_zero = env.pd_targets(&zeros);
        for (k, (a, b)) in at_zero.iter().zip(&base_targets).enumerate() {
            assert!(
                (a - b).abs() < 1e-9,
                "step {step}, coordinate {k}: {a} vs {b}"
            );
        }
        for big in [1e3f32, -1e3] {
            let t = env.pd_targets(&vec![big; 51]);
            let mut moved_to_bound = false;
            for (k, (a, b)) in t.iter().zip(&at_zero).enumerate() {
                let bound = residual.bound(k);
                assert!(
                    (a - b).abs() <= bound + 1e-6,
                    "coordinate {k} moved {}",
                    a - b
                );
                moved_to_bound |= (a - b).abs() > 0.9 * bound;
            }
            assert!(
                moved_to_bound,
                "a large action moves some target to its bound"
            );
        }
        let a = base.action(&reference.envs()[0]);
        reference.step(&a).unwrap();
        venv.step(&zeros).unwrap();
        assert_eq!(venv.envs()[0].state().q, reference.envs()[0].state().q);
    }
}

/// The base controller's translation gain adds `gain × (guided target − current)` to each wrist
/// translation PD target, in the grasp phase, and nothing else: the rotation and finger targets
/// are those of the controller without it.
#[test]
fn the_translation_gain_boosts_the_wrist_toward_its_guided_target() {
    use dgrasp::env::base_controller::BaseController;
    use dgrasp::env::config::{ExpertApproach, GraspTaskConfig};
    use dgrasp::env::grasp_env::{Episode, Start};
    let plain = BaseController {
        close_step: 3,
        squeeze_rad: [0.05; 5],
        wrist_offset_m: [0.0; 3],
        approach: ExpertApproach::Start,
        rotation_guidance: 1.0,
        translation_gain: 0.0,
        approach_open_rad: 0.0,
    };
    let gain = 3.0;
    let boosted = BaseController {
        translation_gain: gain,
        ..plain
    };
    let (_, mut venv) = demo_venv(&GraspTaskConfig::default(), 1, 1, 3);
    venv.reset(Start::Approach { noise: false }, |_| Episode::Training)
        .unwrap();
    let mut largest = 0.0f64;
    for step in 0..5 {
        let env = &venv.envs()[0];
        let q = env.state().q.clone();
        let guided = env.pd_targets(&plain.action(env));
        let t = env.pd_targets(&boosted.action(env));
        for k in 0..3 {
            let want = guided[k] + gain * (guided[k] - q[k]);
            assert!(
                (t[k] - want).abs() < 1e-6,
                "step {step}, coordinate {k}: {} vs {want}",
                t[k]
            );
            largest = largest.max((t[k] - guided[k]).abs());
        }
        assert_eq!(&t[3..], &guided[3..], "step {step}");
        let a = boosted.action(env);
        venv.step(&a).unwrap();
    }
    assert!(largest > 1e-3, "the boost moved a target: {largest} m");
}

/// The base controller's approach opening lowers each finger joint's flexion target (z for the
/// four fingers, x for the thumb) by `approach_open_rad` before the close step (within the
/// joint's limits), and nothing else; from the close step on the targets are those of the
/// controller without it.
#[test]
fn the_approach_opening_extends_the_flexion_targets_until_the_close() {
    use dgrasp::env::base_controller::BaseController;
    use dgrasp::env::config::{ExpertApproach, GraspTaskConfig};
    use dgrasp::env::grasp_env::{Episode, Start};
    let plain = BaseController {
        close_step: 3,
        squeeze_rad: [0.05; 5],
        wrist_offset_m: [0.0; 3],
        approach: ExpertApproach::Start,
        rotation_guidance: 1.0,
        translation_gain: 3.0,
        approach_open_rad: 0.0,
    };
    let open = 0.2;
    let opened = BaseController {
        approach_open_rad: open,
        ..plain
    };
    let limits = HandModel::builtin_mano().dof_limits();
    let (_, mut venv) = demo_venv(&GraspTaskConfig::default(), 1, 1, 3);
    venv.reset(Start::Approach { noise: false }, |_| Episode::Training)
        .unwrap();
    let mut lowered = 0;
    for step in 0..5 {
        let env = &venv.envs()[0];
        let held = env.pd_targets(&plain.action(env));
        let t = env.pd_targets(&opened.action(env));
        assert_eq!(&t[..6], &held[..6], "step {step}: the wrist is untouched");
        for k in 6..t.len() {
            let finger = (k - 6) / 9;
            let flexion = (k - 6) % 3 == if finger == 4 { 0 } else { 2 };
            let want = if step < 3 && flexion {
                lowered += usize::from(held[k] - open > limits[k][0]);
                (held[k] - open).max(limits[k][0])
            } else {
                held[k]
            };
            assert!(
                (t[k] - want).abs() < 1e-6,
                "step {step}, coordinate {k}: {} vs {want}",
                t[k]
            );
        }
        let a = opened.action(env);
        venv.step(&a).unwrap();
    }
    assert!(lowered > 0, "some flexion target moved by the full opening");
}

/// `task.base_residual.per_label`: each environment acts around the controller of the label
/// whose keypoints lie nearest its own — a training label's own controller, and for a label
/// not in the table (here a copy moved 2 mm) the nearest one's that held — and a zero action is
/// that controller exactly.
#[test]
fn per_label_bases_serve_each_label_its_nearest_labels_controller() {
    use dgrasp::env::base_controller::BaseController;
    use dgrasp::env::config::{
        BaseResidual, ExpertApproach, GraspTaskConfig, LabelBase, UnseenLabels,
    };
    let controller = |close_step: usize, squeeze: f64| BaseController {
        close_step,
        squeeze_rad: [squeeze; 5],
        wrist_offset_m: [0.0; 3],
        approach: ExpertApproach::Start,
        rotation_guidance: 0.0,
        translation_gain: 0.0,
        approach_open_rad: 0.0,
    };
    let (set, _) = demo_venv(&GraspTaskConfig::default(), 1, 1, 3);
    let own = [controller(0, 0.3), controller(0, -0.1)];
    let residual = BaseResidual {
        base: controller(50, 0.0),
        per_label: set.labels[..2]
            .iter()
            .zip(own)
            .map(|(l, c)| LabelBase {
                keypoints_object: l.keypoints_object.clone(),
                controller: c,
                held: true,
            })
            .collect(),
        unseen: UnseenLabels::NearestHeld,
        finger_bound_rad: 0.05,
        wrist_translation_bound_m: 0.004,
        wrist_rotation_bound_rad: 0.02,
    };
    assert!(
        dgrasp::data::labels::mean_keypoint_distance(
            &set.labels[0].keypoints_object,
            &set.labels[1].keypoints_object
        ) > 0.004,
        "the two labels' grasps differ"
    );
    let moved: Vec<[f64; 3]> = set.labels[1]
        .keypoints_object
        .iter()
        .map(|p| [p[0] + 0.002, p[1], p[2]])
        .collect();
    assert_eq!(residual.base_for(&moved), own[1]);
    assert_eq!(residual.base_for(&set.labels[0].keypoints_object), own[0]);
    let none = BaseResidual {
        per_label: vec![],
        ..residual.clone()
    };
    assert_eq!(none.base_for(&moved), none.base);
    // A controller that did not hold its label serves that label only: a label near it gets the
    // nearest controller that held; with none held, the nearest.
    let mut unheld = residual.clone();
    unheld.per_label[1].held = false;
    assert_eq!(unheld.base_for(&moved), own[0]);
    assert_eq!(unheld.base_for(&set.labels[1].keypoints_object), own[1]);
    unheld.per_label[0].held = false;
    assert_eq!(unheld.base_for(&moved), own[1]);
    // `unseen = base`: a training label keeps its own entry, any other label gets the base.
    let to_base = BaseResidual {
        unseen: UnseenLabels::Base,
        ..residual.clone()
    };
    assert_eq!(to_base.base_for(&moved), to_base.base);
    assert_eq!(to_base.base_for(&set.labels[0].keypoints_object), own[0]);
    assert_eq!(to_base.base_for(&set.labels[1].keypoints_object), own[1]);
    // `unseen = {controller}`: a training label keeps its own entry, any other label gets the
    // named controller (not the base the search started from).
    let named = BaseController {
        approach_open_rad: 0.15,
        ..residual.base
    };
    let to_named = BaseResidual {
        unseen: UnseenLabels::Controller(named),
        ..residual.clone()
    };
    assert_eq!(to_named.base_for(&moved), named);
    assert_ne!(named, to_named.base);
    assert_eq!(to_named.base_for(&set.labels[0].keypoints_object), own[0]);
    assert_eq!(to_named.base_for(&set.labels[1].keypoints_object), own[1]);
    let (venv, reference) = around_base_and_reference(&residual, 2);
    let zeros = vec![0.0f32; 51];
    for (i, c) in own.iter().enumerate() {
        let (env, refe) = (&venv.envs()[i], &reference.envs()[i]);
        let want = refe.pd_targets(&c.action(refe));
        let got = env.pd_targets(&zeros);
        let base = refe.pd_targets(&controller(50, 0.0).action(refe));
        assert!(
            got.iter().zip(&base).any(|(a, b)| (a - b).abs() > 0.01),
            "label {i} acts around its own controller, not the shared base"
        );
        for (k, (a, b)) in got.iter().zip(&want).enumerate() {
            assert!(
                (a - b).abs() < 1e-9,
                "label {i}, coordinate {k}: {a} vs {b}"
            );
        }
    }
}

/// `task.reward.hold` is paid for exactly the steps of the test phase after which the object is
/// still held; the grasp phase and the steps after a slip get nothing.
#[test]
fn the_hold_reward_counts_only_held_steps_of_the_test_phase() {
    use dgrasp::env::config::{GraspTaskConfig, RewardWeights};
    use dgrasp::env::grasp_env::{Episode, Phase, Start};
    let task = GraspTaskConfig {
        test_phase_in_training: true,
        grasp_steps: 3,
        trail_steps: 60,
        reward: RewardWeights {
            hold: 2.5,
            ..Default::default()
        },
        ..Default::default()
    };
    let (_, mut venv) = demo_venv(&task, 1, 1, 3);
    let no_hold = GraspTaskConfig {
        reward: RewardWeights::default(),
        ..task.clone()
    };
    let (_, mut without) = demo_venv(&no_hold, 1, 1, 3);
    venv.reset(Start::Approach { noise: false }, |_| Episode::Training)
        .unwrap();
    without
        .reset(Start::Approach { noise: false }, |_| Episode::Training)
        .unwrap();
    // The open hand far from its grasp: the object falls when the table is lowered.
    let zeros = vec![0.0f32; 51];
    let (mut held, mut dropped) = (0, 0);
    for _ in 0..task.episode_steps() {
        let phase = venv.envs()[0].phase();
        let out = venv.step(&zeros).unwrap();
        let plain = without.step(&zeros).unwrap();
        let hold = out.terms[0].hold;
        let expected = phase == Phase::Test && !venv.envs()[0].object_slipped();
        assert_eq!(hold, if expected { 1.0 } else { 0.0 }, "phase {phase:?}");
        assert!((out.rewards[0] - plain.rewards[0] - 2.5 * hold).abs() < 1e-9);
        if phase == Phase::Test {
            if expected {
                held += 1;
            } else {
                dropped += 1;
            }
        }
    }
    assert!(
        held > 0 && dropped > 0,
        "held {held}, dropped {dropped} steps"
    );
}
