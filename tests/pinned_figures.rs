//! Committed figures stay bit for bit: the demo policy's stability test and the demo motion
//! policy's motion evaluation are compared with the results pinned in `tests/pinned/`. A change
//! that is meant to move them regenerates the files with
//! `DGRASP_PIN_WRITE=1 cargo test --release --test pinned_figures` and says why in its commit.
//! Short training runs are checked for reproducibility instead: their bits moved between two
//! machines with the same code and toolchain (2026-12-19), while the evaluations' did not.

mod cli_run;
use cli_run::dgrasp_ok;
use std::path::Path;

/// Compares `value` with the pinned JSON file `name` (or writes it when `DGRASP_PIN_WRITE` is set).
fn check_pinned(name: &str, value: &serde_json::Value) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/pinned")
        .join(name);
    let text = serde_json::to_string_pretty(value).unwrap() + "\n";
    if std::env::var_os("DGRASP_PIN_WRITE").is_some() {
        std::fs::write(&path, text).unwrap();
        return;
    }
    let pinned =
        std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(
        pinned == text,
        "{} changed:\n{}",
        path.display(),
        first_difference(&pinned, &text)
    );
}

/// The first differing line of two texts, for the failure message.
fn first_difference(a: &str, b: &str) -> String {
    a.lines()
        .zip(b.lines())
        .enumerate()
        .find(|(_, (x, y))| x != y)
        .map(|(i, (x, y))| format!("line {}: pinned {x:?}, now {y:?}", i + 1))
        .unwrap_or_else(|| "one text is a prefix of the other".into())
}

/// 64-bit FNV-1a of a file's bytes, as hex.
fn fnv1a(path: &Path) -> String {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let h = bytes.iter().fold(0xcbf29ce484222325u64, |h, &b| {
        (h ^ b as u64).wrapping_mul(0x100000001b3)
    });
    format!("{h:016x}")
}

fn read_json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn the_demo_policy_reports_its_pinned_stability_test() {
    let tmp = tempfile::tempdir().unwrap();
    let json = tmp.path().join("demo.json");
    dgrasp_ok([
        "eval".as_ref(),
        "--policy".as_ref(),
        Path::new("assets/pretrained/demo").as_os_str(),
        "--json".as_ref(),
        json.as_os_str(),
    ]);
    let r = read_json(&json);
    check_pinned(
        "demo_eval.json",
        &serde_json::json!({
            "protocol": r["protocol"],
            "total": r["total"],
            "per_label": r["per_label"],
        }),
    );
}

#[test]
fn the_demo_motion_policy_reports_its_pinned_motion_evaluation() {
    let tmp = tempfile::tempdir().unwrap();
    let targets = tmp.path().join("targets.npz");
    let mut f = dgrasp::io::ArrayFile::default();
    for (name, rows) in [
        ("target_pos", [[0.0, 0.0, 0.1], [0.05, -0.03, 0.08]]),
        ("ang_noise", [[0.0, 0.0, 0.3], [0.2, 0.0, 0.0]]),
    ] {
        f.arrays.insert(
            name.into(),
            dgrasp::io::Array {
                shape: vec![2, 3],
                data: rows.iter().flatten().copied().collect(),
            },
        );
    }
    f.write_npz(&targets, &[]).unwrap();
    let json = tmp.path().join("motion.json");
    dgrasp_ok([
        "eval".as_ref(),
        "--task".as_ref(),
        "motion".as_ref(),
        "--policy".as_ref(),
        Path::new("assets/pretrained/demo-motion").as_os_str(),
        "--targets".as_ref(),
        targets.as_os_str(),
        "--json".as_ref(),
        json.as_os_str(),
    ]);
    let r = read_json(&json);
    check_pinned(
        "demo_motion_eval.json",
        &serde_json::json!({ "total": r["total"], "per_episode": r["per_episode"] }),
    );
}

/// Hashes of the policies and checkpoints of three tiny runs in `dir`: grasp, learned ψ from the
/// demo policy, Flat-RL.
fn short_runs(dir: &Path) -> serde_json::Value {
    let grasp = dir.join("grasp");
    let tiny = [
        "--recipe",
        "reference",
        "--object",
        "101",
        "--envs-per-label",
        "1",
        "--iterations",
        "2",
        "--set",
        "task.grasp_steps=6",
        "--set",
        "task.trail_steps=6",
        "--set",
        "eval_every=1",
        "--set",
        "checkpoint_every=1",
    ];
    let run = |command: &str, extra: &[&str], out: &Path| {
        let mut args: Vec<std::ffi::OsString> = vec![command.into()];
        args.extend(tiny.iter().chain(extra).map(Into::into));
        args.extend(["--out".into(), out.as_os_str().to_owned()]);
        dgrasp_ok(args);
    };
    run("train-grasp", &[], &grasp);
    let learned = dir.join("learned");
    run(
        "train-motion",
        &[
            "--from",
            "assets/pretrained/demo",
            "--set",
            "task.motion.steps=5",
            "--set",
            "task.motion.controller=learned",
        ],
        &learned,
    );
    let flat = dir.join("flat");
    run(
        "train-motion",
        &[
            "--set",
            "task.motion.steps=5",
            "--set",
            "task.motion.controller=flat",
        ],
        &flat,
    );
    serde_json::json!({
        "grasp_policy": fnv1a(&grasp.join("policy.json")),
        "grasp_checkpoint": fnv1a(&grasp.join("checkpoints/latest.json")),
        "learned_psi_policy": fnv1a(&learned.join("motion_policy.json")),
        "learned_psi_checkpoint": fnv1a(&learned.join("checkpoints/latest.json")),
        "flat_policy": fnv1a(&flat.join("policy.json")),
    })
}

#[test]
fn short_training_runs_are_reproducible() {
    let tmp = tempfile::tempdir().unwrap();
    let first = short_runs(&tmp.path().join("first"));
    let second = short_runs(&tmp.path().join("second"));
    assert_eq!(first, second, "two identical short training runs differ");
}
