//! Sharded evaluation: `eval --shard i/N` for every i, then `merge`, gives byte for byte the JSON
//! of the unsharded `eval` (stability test and motion), and `merge` refuses parts that do not
//! make one evaluation.

mod cli_run;
use cli_run::{dgrasp, dgrasp_ok};
use std::path::{Path, PathBuf};

/// Runs `eval` with `args` plus `--json OUT` (and `--shard`, when given); returns OUT.
fn eval_json(dir: &Path, name: &str, args: &[&str], shard: Option<(&str, &str)>) -> PathBuf {
    let out = dir.join(name);
    let mut all: Vec<&str> = vec!["eval", "--threads", "1"];
    all.extend_from_slice(args);
    if let Some((spec, order)) = shard {
        all.extend_from_slice(&["--shard", spec, "--shard-order", order]);
    }
    let out_str = out.to_str().unwrap().to_string();
    all.extend_from_slice(&["--json", &out_str]);
    dgrasp_ok(&all);
    out
}

/// `merge PARTS --json OUT`; returns its output whatever its status.
fn merge(parts: &[&Path], out: &Path) -> std::process::Output {
    let mut args: Vec<&std::ffi::OsStr> = vec!["merge".as_ref()];
    args.extend(parts.iter().map(|p| p.as_os_str()));
    args.extend(["--json".as_ref(), out.as_os_str()]);
    dgrasp(args)
}

fn merge_error(parts: &[&Path], out: &Path) -> String {
    let o = merge(parts, out);
    assert!(!o.status.success(), "merge should have failed");
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn four_stability_test_shards_merge_into_the_unsharded_report() {
    let tmp = tempfile::tempdir().unwrap();
    let args = ["--policy", "assets/pretrained/demo"];
    let full = eval_json(tmp.path(), "full.json", &args, None);
    let parts: Vec<PathBuf> = (0..4)
        .map(|i| {
            eval_json(
                tmp.path(),
                &format!("part{i}.json"),
                &args,
                Some((&format!("{i}/4"), "contiguous")),
            )
        })
        .collect();
    let part: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&parts[1]).unwrap()).unwrap();
    assert_eq!(part["shard"]["index"], 1);
    assert_eq!(part["shard"]["order"], "contiguous");
    assert_eq!(part["shard"]["selected_labels"], 24);
    assert_eq!(part["total"]["n_labels"], 6);
    let merged = tmp.path().join("merged.json");
    let order = [&parts[2], &parts[0], &parts[3], &parts[1]].map(|p| p.as_path());
    let o = merge(&order, &merged);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        std::fs::read(&merged).unwrap(),
        std::fs::read(&full).unwrap(),
        "the merged report differs from the unsharded one"
    );

    // Refusals, each naming what is wrong.
    let out = tmp.path().join("refused.json");
    let p = |i: usize| parts[i].as_path();
    let e = merge_error(&[p(0), p(1), p(3)], &out);
    assert!(e.contains("missing shard 2/4"), "{e}");
    let e = merge_error(&[p(0), p(1), p(1), p(2), p(3)], &out);
    assert!(e.contains("both are shard 1/4"), "{e}");
    let e = merge_error(&[p(0), &full], &out);
    assert!(e.contains("not a shard's part"), "{e}");
    let gt = eval_json(
        tmp.path(),
        "gt.json",
        &["--policy", "gt-pd"],
        Some(("1/4", "contiguous")),
    );
    let e = merge_error(&[p(0), &gt, p(2), p(3)], &out);
    assert!(e.contains("parts of different evaluations"), "{e}");
    let strided = eval_json(tmp.path(), "s.json", &args, Some(("1/4", "strided")));
    let e = merge_error(&[p(0), &strided, p(2), p(3)], &out);
    assert!(e.contains("parts of different splits"), "{e}");
    assert!(!out.exists(), "a refused merge wrote {}", out.display());
}

#[test]
fn strided_motion_shards_merge_into_the_unsharded_report() {
    let tmp = tempfile::tempdir().unwrap();
    let targets = tmp.path().join("targets.npz");
    let mut f = dgrasp::io::ArrayFile::default();
    for (name, rows) in [
        (
            "target_pos",
            [[0.0, 0.0, 0.1], [0.05, -0.03, 0.08], [0.0, 0.1, 0.05]],
        ),
        (
            "ang_noise",
            [[0.0, 0.0, 0.3], [0.2, 0.0, 0.0], [0.0, 0.1, 0.0]],
        ),
    ] {
        f.arrays.insert(
            name.into(),
            dgrasp::io::Array {
                shape: vec![3, 3],
                data: rows.iter().flatten().copied().collect(),
            },
        );
    }
    f.write_npz(&targets, &[]).unwrap();
    let t = targets.to_str().unwrap();
    let args = [
        "--task",
        "motion",
        "--policy",
        "assets/pretrained/demo-motion",
        "--object",
        "103",
        "--targets",
        t,
        "--targets-per-label",
        "2",
    ];
    let full = eval_json(tmp.path(), "full.json", &args, None);
    let parts: Vec<PathBuf> = (0..3)
        .map(|i| {
            eval_json(
                tmp.path(),
                &format!("part{i}.json"),
                &args,
                Some((&format!("{i}/3"), "strided")),
            )
        })
        .collect();
    let merged = tmp.path().join("merged.json");
    let refs: Vec<&Path> = parts.iter().rev().map(|p| p.as_path()).collect();
    let o = merge(&refs, &merged);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        std::fs::read(&merged).unwrap(),
        std::fs::read(&full).unwrap(),
        "the merged motion report differs from the unsharded one"
    );
}

#[test]
fn sharded_training_gives_each_object_its_run_and_a_rerun_continues_it() {
    let tmp = tempfile::tempdir().unwrap();
    let zoo = tmp.path().join("zoo");
    let tiny = [
        "--recipe",
        "reference",
        "--envs-per-label",
        "1",
        "--set",
        "task.grasp_steps=6",
        "--set",
        "task.trail_steps=6",
        "--set",
        "eval_every=1",
        "--set",
        "checkpoint_every=1",
        "--threads",
        "1",
    ];
    let train = |extra: &[&str]| {
        let mut args: Vec<&str> = vec!["train-grasp"];
        args.extend(tiny.iter().chain(extra));
        dgrasp(args)
    };
    let zoo_arg = zoo.to_str().unwrap();
    for i in 0..3 {
        let shard = format!("{i}/3");
        let o = train(&["--shard", &shard, "--iterations", "1", "--out", zoo_arg]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    for dir in ["101_demo_box", "102_demo_can", "103_demo_block"] {
        assert!(zoo.join(dir).join("policy.json").exists(), "{dir}");
    }
    // The task is requeued with more iterations: it resumes, and ends where one straight run
    // of two iterations ends.
    let o = train(&["--shard", "2/3", "--iterations", "2", "--out", zoo_arg]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        o.status.success() && err.contains("resuming at iteration 1"),
        "{err}"
    );
    let straight = tmp.path().join("straight");
    let o = train(&[
        "--object",
        "103",
        "--iterations",
        "2",
        "--out",
        straight.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        std::fs::read(zoo.join("103_demo_block/policy.json")).unwrap(),
        std::fs::read(straight.join("policy.json")).unwrap(),
        "the resumed shard's policy differs from the straight run's"
    );
    // Settings that differ from the run's are refused, not silently mixed.
    let o = train(&["--shard", "2/3", "--seed", "9", "--out", zoo_arg]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("`seed` differs"),
        "{err}"
    );
}
