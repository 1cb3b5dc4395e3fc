//! Building a zoo: `train-grasp --from ZOO` starts each object from its own entry, and
//! `pick-checkpoint RUN --best` makes the checkpoint that held most training labels the entry.

mod cli_run;
mod common;
use cli_run::{dgrasp, dgrasp_ok};
use common::copy_dir;
use dgrasp::run::policy::load_policy;
use std::ffi::{OsStr, OsString};
use std::path::Path;

/// The arguments of a short run on demo object `object` from `from`, in `out`, with a
/// checkpoint every iteration.
fn train_from(from: &Path, out: &Path, object: &str, iterations: &str) -> Vec<OsString> {
    [
        "train-grasp".as_ref(),
        "--recipe".as_ref(),
        "reference".as_ref(),
        "--from".as_ref(),
        from.as_os_str(),
        "--object".as_ref(),
        object.as_ref(),
        "--envs-per-label".as_ref(),
        "1".as_ref(),
        "--iterations".as_ref(),
        iterations.as_ref(),
        "--threads".as_ref(),
        "1".as_ref(),
        "--set".as_ref(),
        "eval_every=0".as_ref(),
        "--set".as_ref(),
        "checkpoint_every=1".as_ref(),
        "--out".as_ref(),
        out.as_os_str(),
    ]
    .map(OsStr::to_os_string)
    .to_vec()
}

#[test]
fn a_zoo_as_warm_start_gives_each_object_its_own_entry() {
    let tmp = tempfile::tempdir().unwrap();
    let zoo = tmp.path().join("zoo");
    let demo = Path::new("assets/pretrained/demo");
    copy_dir(demo, &zoo.join("101_demo_box"));
    dgrasp_ok(train_from(&zoo, &tmp.path().join("by_zoo"), "101", "1"));
    dgrasp_ok(train_from(demo, &tmp.path().join("by_entry"), "101", "1"));
    assert_eq!(
        std::fs::read(tmp.path().join("by_zoo/policy.json")).unwrap(),
        std::fs::read(tmp.path().join("by_entry/policy.json")).unwrap(),
        "starting from the zoo is starting from the object's entry"
    );
    // The start is written as checkpoint 0: the entry's networks before any update.
    let (start, _) = load_policy(&tmp.path().join("by_zoo/checkpoints/iter_00000.json")).unwrap();
    let (entry, _) = load_policy(demo).unwrap();
    assert_eq!(start.params, entry.params);
    // An object the zoo has no policy for, and no object at all, are refused by name.
    let missing = dgrasp(train_from(&zoo, &tmp.path().join("missing"), "102", "1"));
    let err = String::from_utf8_lossy(&missing.stderr);
    assert!(
        !missing.status.success() && err.contains("no policy for object 102"),
        "{err}"
    );
    let no_object = dgrasp([
        "train-grasp".as_ref(),
        "--from".as_ref(),
        zoo.as_os_str(),
        "--iterations".as_ref(),
        "1".as_ref(),
        "--out".as_ref(),
        tmp.path().join("none").as_os_str(),
    ]);
    let err = String::from_utf8_lossy(&no_object.stderr);
    assert!(
        !no_object.status.success() && err.contains("--object"),
        "{err}"
    );
}

#[test]
fn pick_checkpoint_best_takes_the_checkpoint_that_held_most_training_labels() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    dgrasp_ok(train_from(
        Path::new("assets/pretrained/demo"),
        &run,
        "101",
        "2",
    ));
    let entry = tmp.path().join("entry");
    dgrasp_ok([
        "pick-checkpoint".as_ref(),
        run.as_os_str(),
        "--best".as_ref(),
        "--threads".as_ref(),
        "1".as_ref(),
        "--out".as_ref(),
        entry.as_os_str(),
    ]);
    let csv = std::fs::read_to_string(entry.join("checkpoint_success.csv")).unwrap();
    let rows: Vec<Vec<&str>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    // The run's start (iteration 0) is a candidate beside its two trained checkpoints.
    assert_eq!(rows.len(), 3, "{csv}");
    // Each row's training success is the stability test's on the run's labels.
    let mut held = Vec::new();
    for (iteration, row) in rows.iter().enumerate() {
        assert_eq!(row[0], iteration.to_string());
        assert_eq!(
            row[1],
            (iteration * 8 * 195).to_string(),
            "environment steps"
        );
        let json = tmp.path().join(format!("eval{iteration}.json"));
        dgrasp_ok([
            "eval".as_ref(),
            "--threads".as_ref(),
            "1".as_ref(),
            "--object".as_ref(),
            "101".as_ref(),
            "--policy".as_ref(),
            run.join(format!("checkpoints/iter_{iteration:05}.json"))
                .as_os_str(),
            "--json".as_ref(),
            json.as_os_str(),
        ]);
        let report: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        let success = report["total"]["success"].as_f64().unwrap();
        assert_eq!(row[2], format!("{success:.3}"));
        assert_eq!(row[3], "nan");
        held.push(success);
    }
    // The most held, the later on ties.
    let best = held.iter().cloned().fold(f64::MIN, f64::max);
    let want = held.iter().rposition(|&h| h == best).unwrap();
    // The entry holds that checkpoint's networks only (no optimiser state by default).
    let read = |p: &Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
    };
    let picked = read(&entry.join("policy.json"));
    let chosen = read(&run.join(format!("checkpoints/iter_{want:05}.json")));
    assert_eq!(
        picked["params"], chosen["learner"]["params"],
        "held {held:?}"
    );
    assert!(!entry.join("checkpoints").exists());
    // The entry's README names the pick and lists every checkpoint's row.
    let readme = std::fs::read_to_string(entry.join("README.md")).unwrap();
    assert!(
        readme.contains(&format!("Checkpoint {want} of the run")),
        "{readme}"
    );
    for (iteration, h) in held.iter().enumerate() {
        let steps = (iteration * 8 * 195) as f64 / 1e6;
        assert!(
            readme.contains(&format!("| {iteration} | {steps:.2} | {h:.3} | – |")),
            "{readme}"
        );
    }
}
