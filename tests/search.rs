//! `dgrasp search` through the binary: the ceiling search's report is consistent with itself.

mod cli_run;
mod common;
use cli_run::{dgrasp, dgrasp_ok};

/// On the demo labels of object 101, with the training file also as the test file: every label's
/// search tries the start controller first, so the ceiling is at least the start's share; each
/// test label's nearest training label is itself, so the nearest-label controllers hold exactly
/// the labels the per-label search held; the per-object controller's training score is its own.
#[test]
fn the_search_report_agrees_with_itself() {
    let tmp = tempfile::tempdir().unwrap();
    let json = tmp.path().join("search.json");
    let record = tmp.path().join("episodes");
    dgrasp_ok([
        "search",
        "--labels",
        "assets/labels/demo_labels.npz",
        "--test-labels",
        "assets/labels/demo_labels.npz",
        "--object",
        "101",
        "--population",
        "3",
        "--elite",
        "1",
        "--label-generations",
        "2",
        "--object-generations",
        "1",
        "--threads",
        "2",
        "--json",
        json.to_str().unwrap(),
        "--record",
        record.to_str().unwrap(),
    ]);
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let per_label = r["per_label"].as_array().unwrap();
    assert_eq!(per_label.len(), 8);
    let held: Vec<u64> = per_label
        .iter()
        .filter(|s| s["held"].as_bool().unwrap())
        .map(|s| s["label"].as_u64().unwrap())
        .collect();
    let ceiling = r["ceiling"].as_f64().unwrap();
    assert!((ceiling - held.len() as f64 / 8.0).abs() < 1e-12);
    assert!(ceiling >= r["start_train"]["success"].as_f64().unwrap());
    let nearest: Vec<u64> = r["nearest_label_test"]["held_labels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap())
        .collect();
    assert_eq!(nearest, held);
    assert_eq!(r["object_train"], r["object_test"]);
    for s in per_label {
        let label = s["label"].as_u64().unwrap();
        assert!(record.join(format!("episode_{label:04}.npz")).is_file());
        // A label held says when; one not held says nothing.
        assert_eq!(
            s["held"].as_bool().unwrap(),
            !s["held_at_generation"].is_null()
        );
    }
}

/// The search runs on one object and refuses sizes it cannot use, naming the option.
#[test]
fn the_search_refuses_a_missing_object_and_bad_sizes() {
    let out = dgrasp(["search", "--labels", "assets/labels/demo_labels.npz"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--object"));
    for (flag, value, expected) in [
        ("--population", "1", "--population"),
        ("--elite", "0", "--elite"),
    ] {
        let out = dgrasp([
            "search",
            "--labels",
            "assets/labels/demo_labels.npz",
            "--object",
            "101",
            flag,
            value,
        ]);
        let err = String::from_utf8_lossy(&out.stderr);
        // A usage error: the parser names the flag and its range.
        assert_eq!(out.status.code(), Some(2), "{flag} {value}: {err}");
        assert!(err.contains(expected), "{flag} {value}: {err}");
    }
}

/// The label-search recipe (`configs/train-grasp-label-search.json`, `train-grasp`'s default
/// recipe: the run below gives no `--config`): its search is the one `dgrasp search --config`
/// of the preset runs (the same start and seed find the same
/// controllers: the run's own action mapping
/// around a base does not leak into the candidates' episodes), and the run, evaluated on its
/// training labels, holds exactly the labels its search held. With `base_search.pick_unseen`
/// the unseen labels' controller is the configured one or a held label's, holds at least as many
/// training labels as one controller for all as the configured one, and holds as many as the
/// run says when every label is served it.
#[test]
fn the_label_search_run_serves_what_its_search_found() {
    let tmp = tempfile::tempdir().unwrap();
    let json = tmp.path().join("search.json");
    let run = tmp.path().join("run");
    let eval = tmp.path().join("eval.json");
    let demo = "assets/labels/demo_labels.npz";
    dgrasp_ok([
        "search",
        "--config",
        "configs/train-grasp-label-search.json",
        "--labels",
        demo,
        "--object",
        "102",
        "--population",
        "4",
        "--elite",
        "1",
        "--label-generations",
        "1",
        "--object-generations",
        "0",
        "--threads",
        "2",
        "--json",
        json.to_str().unwrap(),
    ]);
    let log = dgrasp_ok([
        "train-grasp",
        "--labels",
        demo,
        "--object",
        "102",
        "--set",
        "base_search.population=4",
        "--set",
        "base_search.elite=1",
        "--set",
        "base_search.pick_unseen=true",
        "--threads",
        "2",
        "--out",
        run.to_str().unwrap(),
    ]);
    // A primitive object is searched once, with the run's own collider.
    assert_eq!(log.matches("collider ").count(), 1, "{log}");
    assert!(log.contains("collider hull:"), "{log}");
    // The stability test of the policy in `policy` on the demo labels of object 102, as JSON.
    let eval_demo = |policy: &std::path::Path, json: &std::path::Path| {
        dgrasp_ok([
            "eval",
            "--policy",
            policy.to_str().unwrap(),
            "--labels",
            demo,
            "--object",
            "102",
            "--threads",
            "2",
            "--json",
            json.to_str().unwrap(),
        ]);
    };
    eval_demo(&run, &eval);
    let read = |p: &std::path::Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
    };
    let (search, cfg, eval) = (read(&json), read(&run.join("config.json")), read(&eval));
    let found: Vec<&serde_json::Value> = search["per_label"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| &s["controller"])
        .collect();
    let served: Vec<&serde_json::Value> = cfg["task"]["base_residual"]["per_label"]
        .as_array()
        .unwrap()
        .iter()
        .map(|b| &b["controller"])
        .collect();
    assert_eq!(served, found);
    let held = |v: &serde_json::Value, key: &str, flag: &str| -> Vec<bool> {
        v[key]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| s[flag].as_bool().unwrap())
            .collect()
    };
    let by_search = held(&search, "per_label", "held");
    assert!(
        by_search.iter().any(|&h| h),
        "some label holds: the test can tell"
    );
    assert_eq!(held(&eval, "per_label", "success"), by_search);

    // The unseen labels' controller: the configured one or a held label's.
    type Controller = dgrasp::env::base_controller::BaseController;
    let controller =
        |v: &serde_json::Value| -> Controller { serde_json::from_value(v.clone()).unwrap() };
    let preset = dgrasp::run::config::Recipe::LabelSearch.config().unwrap();
    let (_, configured) = preset.unseen_pick_start().unwrap();
    let picked = &cfg["task"]["base_residual"]["unseen"]["controller"];
    let held_controllers: Vec<Controller> = served
        .iter()
        .zip(&by_search)
        .filter(|(_, &h)| h)
        .map(|(c, _)| controller(c))
        .collect();
    assert!(
        controller(picked) == configured || held_controllers.contains(&controller(picked)),
        "{picked}"
    );
    let line = log
        .lines()
        .find(|l| l.starts_with("unseen labels: "))
        .unwrap_or_else(|| panic!("no pick line: {log}"));
    let number_after = |key: &str| -> usize {
        let rest = &line[line.find(key).unwrap() + key.len()..];
        rest[..rest.find(|c: char| !c.is_ascii_digit()).unwrap()]
            .parse()
            .unwrap()
    };
    let (picked_held, configured_held) = (number_after("holds "), number_after("configured one "));
    assert!(picked_held >= configured_held, "{line}");
    // Served to every label, the picked controller holds what the run said.
    let every = tmp.path().join("every");
    common::copy_dir(&run, &every);
    let mut every_cfg = cfg.clone();
    for entry in every_cfg["task"]["base_residual"]["per_label"]
        .as_array_mut()
        .unwrap()
    {
        entry["controller"] = picked.clone();
    }
    std::fs::write(every.join("config.json"), every_cfg.to_string()).unwrap();
    let every_eval = tmp.path().join("every.json");
    eval_demo(&every, &every_eval);
    let every_held = held(&read(&every_eval), "per_label", "success");
    assert_eq!(
        every_held.iter().filter(|&&h| h).count(),
        picked_held,
        "{line}"
    );
}

/// A label-search shard run again (a requeued Slurm task) resumes its finished runs: what the
/// search wrote into a run's config (the controllers, the collider) is a result, not a setting
/// that differs from the command's.
#[test]
fn a_requeued_label_search_shard_resumes_its_finished_runs() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("zoo");
    let shard = [
        "train-grasp",
        "--config",
        "configs/train-grasp-label-search.json",
        "--labels",
        "assets/labels/demo_labels.npz",
        "--set",
        "base_search.population=2",
        "--set",
        "base_search.elite=1",
        "--threads",
        "2",
        "--shard",
        "0/1",
        "--out",
        root.to_str().unwrap(),
    ];
    dgrasp_ok(shard);
    let config = root.join("102_demo_can").join("config.json");
    let written = std::fs::read_to_string(&config).unwrap();
    assert!(written.contains("\"held\""), "the search wrote its table");
    let log = dgrasp_ok(shard);
    assert!(log.contains("resuming at iteration 0"), "{log}");
    assert_eq!(std::fs::read_to_string(&config).unwrap(), written);
}

/// The label-search recipe on a mesh object (the banana, whose hull fills its inner curve):
/// the per-label search runs once per collider of `base_search.colliders`, the run keeps the
/// collider whose search held more training labels (the first on a tie) as its
/// `mesh_collision`, and the run evaluated on its training labels holds exactly that many.
#[test]
fn the_label_search_run_keeps_the_collider_that_held_more() {
    let Some(data) = common::data_dir("the_label_search_run_keeps_the_collider_that_held_more")
    else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let (run, eval) = (tmp.path().join("run"), tmp.path().join("eval.json"));
    let data = data.to_str().unwrap();
    let log = dgrasp_ok([
        "train-grasp",
        "--config",
        "configs/train-grasp-label-search.json",
        "--labels",
        "dexycb_train_labels",
        "--data",
        data,
        "--object",
        "10",
        "--set",
        "base_search.population=2",
        "--set",
        "base_search.elite=1",
        "--threads",
        "2",
        "--out",
        run.to_str().unwrap(),
    ]);
    let held_with = |name: &str| -> usize {
        let line = log
            .lines()
            .find(|l| l.starts_with(&format!("collider {name}: ")))
            .unwrap_or_else(|| panic!("no line for collider {name}:\n{log}"));
        line.split_whitespace()
            .nth(2)
            .unwrap()
            .split('/')
            .next()
            .unwrap()
            .parse()
            .unwrap()
    };
    let (hull, trimesh) = (held_with("hull"), held_with("trimesh"));
    let cfg: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("config.json")).unwrap()).unwrap();
    let kept = if trimesh > hull { "trimesh" } else { "hull" };
    assert_eq!(
        cfg["mesh_collision"], kept,
        "hull {hull}, trimesh {trimesh}"
    );
    dgrasp_ok([
        "eval",
        "--policy",
        run.to_str().unwrap(),
        "--labels",
        "dexycb_train_labels",
        "--data",
        data,
        "--object",
        "10",
        "--threads",
        "2",
        "--json",
        eval.to_str().unwrap(),
    ]);
    let eval: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&eval).unwrap()).unwrap();
    let held = eval["per_label"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|l| l["success"].as_bool().unwrap())
        .count();
    assert_eq!(held, hull.max(trimesh));
}

/// The per-label search stops a label at its first hold (`base_search.stop_at_first_hold`, the
/// default): the same controllers as running each label's whole population in one batch, for
/// fewer environment steps once some label holds before its last candidate.
#[test]
fn stopping_at_the_first_hold_finds_the_same_controllers_for_fewer_steps() {
    let tmp = tempfile::tempdir().unwrap();
    let run_with = |stop: bool| -> (serde_json::Value, u64) {
        let out = tmp.path().join(format!("run-{stop}"));
        let log = dgrasp_ok([
            "train-grasp",
            "--config",
            "configs/train-grasp-label-search.json",
            "--labels",
            "assets/labels/demo_labels.npz",
            "--object",
            "102",
            "--set",
            "base_search.population=6",
            "--set",
            "base_search.elite=1",
            "--set",
            &format!("base_search.stop_at_first_hold={stop}"),
            "--threads",
            "2",
            "--out",
            out.to_str().unwrap(),
        ]);
        let steps: u64 = log
            .lines()
            .find_map(|l| l.strip_prefix("collider hull: "))
            .and_then(|l| l.split(", ").nth(1))
            .and_then(|s| s.strip_suffix(" env steps"))
            .unwrap_or_else(|| panic!("no env steps in the collider line: {log}"))
            .parse()
            .unwrap();
        let cfg: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("config.json")).unwrap())
                .unwrap();
        (cfg["task"]["base_residual"]["per_label"].clone(), steps)
    };
    let (staged, staged_steps) = run_with(true);
    let (whole, whole_steps) = run_with(false);
    assert_eq!(staged, whole);
    let held: Vec<bool> = staged
        .as_array()
        .unwrap()
        .iter()
        .map(|b| b["held"].as_bool().unwrap())
        .collect();
    assert!(
        held.iter().any(|&h| h),
        "some label holds: the test can tell"
    );
    // 8 labels × 6 candidates × one episode's control steps, less what the held labels skipped.
    assert!(
        staged_steps < whole_steps,
        "{staged_steps} vs {whole_steps}"
    );
}
