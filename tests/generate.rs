//! `dgrasp generate`: sequences with an index; shards, then a resumed unsharded run, give the
//! same dataset as one run; a zoo's shared policy generates what the policy does alone; the
//! sequences render.

mod cli_run;
mod common;
use cli_run::dgrasp_ok;
use std::path::Path;

fn generate(out: &Path, extra: &[&str]) -> String {
    generate_with(Path::new("assets/pretrained/demo-motion"), out, extra)
}

fn generate_with(policy: &Path, out: &Path, extra: &[&str]) -> String {
    let mut args = vec![
        "generate",
        "--policy",
        policy.to_str().unwrap(),
        "--object",
        "103",
        "--per-label",
        "1",
        "--seed",
        "5",
        "--threads",
        "1",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    dgrasp_ok(&args)
}

#[test]
fn shards_and_a_resumed_run_give_the_dataset_of_one_run() {
    let tmp = tempfile::tempdir().unwrap();
    let one = tmp.path().join("one");
    generate(&one, &[]);
    let index = std::fs::read_to_string(one.join("index.json")).unwrap();
    let entries: serde_json::Value = serde_json::from_str(&index).unwrap();
    assert_eq!(entries.as_array().unwrap().len(), 8);
    assert!(one.join("seq_0016_00.graspxl.npz").exists());
    let csv = std::fs::read_to_string(one.join("index.csv")).unwrap();
    assert_eq!(csv.lines().count(), 9);

    let parts = tmp.path().join("parts");
    generate(&parts, &["--shard", "0/2"]);
    generate(&parts, &["--shard", "1/2"]);
    assert!(parts.join("index.shard-1-of-2.json").exists());
    let err = generate(&parts, &[]);
    assert!(err.contains("(8 already there)"), "{err}");
    assert_eq!(
        std::fs::read_to_string(parts.join("index.json")).unwrap(),
        index,
        "the sharded, resumed dataset's index differs from one run's"
    );
    let sheet = tmp.path().join("png");
    dgrasp_ok([
        "render".as_ref(),
        parts.join("seq_0017_00.npz").as_os_str(),
        "--out".as_ref(),
        sheet.as_os_str(),
        "--every".as_ref(),
        "0".as_ref(),
    ]);
    assert!(sheet.join("contact_sheet.png").exists());

    // The same policy as a zoo's shared policy: the same sequences.
    common::copy_dir(
        Path::new("assets/pretrained/demo-motion"),
        &tmp.path().join("zoo/all_objects"),
    );
    let by_zoo = tmp.path().join("by-zoo");
    generate_with(&tmp.path().join("zoo"), &by_zoo, &[]);
    assert_eq!(
        std::fs::read_to_string(by_zoo.join("index.json")).unwrap(),
        index,
        "the zoo's shared copy of the policy generates another dataset than the policy"
    );
}

/// A dataset directory records what made it (`generate.json`): a run with another seed, goal
/// space or policy is refused, naming the setting, and leaves the directory as it was; the same
/// settings with more targets per label continue it.
#[test]
fn a_directory_made_with_other_settings_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("set");
    generate(&out, &[]);
    let index = std::fs::read_to_string(out.join("index.json")).unwrap();
    let refused = |args: Vec<&str>, named: &str| {
        let o = cli_run::dgrasp(&args);
        let err = String::from_utf8_lossy(&o.stderr).into_owned();
        assert!(!o.status.success(), "accepted: {args:?}");
        assert!(err.contains(named), "{named} not in: {err}");
        assert_eq!(
            std::fs::read_to_string(out.join("index.json")).unwrap(),
            index
        );
    };
    let o = out.to_str().unwrap();
    let base = |extra: &[&'static str], policy: &'static str| -> Vec<&str> {
        let mut v = vec![
            "generate",
            "--policy",
            policy,
            "--object",
            "103",
            "--threads",
            "1",
            "--out",
            o,
        ];
        v.extend_from_slice(extra);
        v
    };
    refused(
        base(&["--seed", "6"], "assets/pretrained/demo-motion"),
        "--seed",
    );
    refused(
        base(
            &["--seed", "5", "--angle-max", "0.2"],
            "assets/pretrained/demo-motion",
        ),
        "goal space",
    );
    refused(base(&["--seed", "5"], "assets/pretrained/demo"), "policy");
    refused(
        base(
            &["--seed", "5", "--static-grasp"],
            "assets/pretrained/demo-motion",
        ),
        "--static-grasp",
    );
    let more = cli_run::dgrasp_ok(base(
        &["--seed", "5", "--per-label", "2"],
        "assets/pretrained/demo-motion",
    ));
    assert!(more.contains("(8 already there)"), "{more}");
}
