//! `--data` accepts a clone of the reference release as it is: a temporary directory in the
//! release's layout, made of links into the reference data, is checked by `data check` and
//! evaluates exactly as the project's layout does, with labels named by their short names.

mod cli_run;
mod common;
use cli_run::dgrasp_ok;
use std::path::Path;

/// A directory in the release's layout whose folders link to `data`'s.
fn release_layout(data: &Path, root: &Path) {
    let data = std::fs::canonicalize(data).unwrap();
    let link = |target: &Path, at: &str| {
        let at = root.join(at);
        std::fs::create_dir_all(at.parent().unwrap()).unwrap();
        std::os::unix::fs::symlink(target, at).unwrap();
    };
    link(&data.join("ycb"), "rsc/meshes_simplified");
    link(&data.join("mano"), "rsc/mano");
    link(
        &data.join("dgrasp-original"),
        "raisimGymTorch/raisimGymTorch/data",
    );
    link(
        &data.join("policies/005_tomatocan_dexycb.pt"),
        "raisimGymTorch/pretrained_policies/005_tomatocan_dexycb/full_3000.pt",
    );
}

fn per_label(args: &[&str], json: &Path) -> serde_json::Value {
    let mut all = vec!["eval", "--threads", "1", "--json", json.to_str().unwrap()];
    all.extend_from_slice(args);
    dgrasp_ok(&all);
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(json).unwrap()).unwrap();
    r["per_label"].clone()
}

#[test]
fn a_clone_of_the_release_is_a_data_directory() {
    let Some(data) = common::data_dir("a_clone_of_the_release_is_a_data_directory") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let release = tmp.path().join("dgrasp");
    release_layout(&data, &release);
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_dgrasp"))
        .args(["data", "check", "--data"])
        .arg(&release)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}");
    for want in [
        "a clone of the reference release",
        "contact_opt_test.pkl: 90 labels, 9 objects",
        "dexycb_train_labels.pkl: 376 labels, 20 objects",
        "motion_eval_dict_hard.pkl: 100 motion targets",
        "mano_mean.urdf (16 link meshes)",
        "released policies: 1",
        "005_tomatocan_dexycb/full_3000.pt",
    ] {
        assert!(text.contains(want), "`{want}` not in:\n{text}");
    }

    let rel = release.to_str().unwrap();
    let from_release = per_label(
        &[
            "--policy",
            "gt-pd",
            "--data",
            rel,
            "--labels",
            "dexycb_test_labels",
            "--object",
            "4",
        ],
        &tmp.path().join("release.json"),
    );
    let npz = data.join("labels/dexycb_test_labels.npz");
    let from_project = per_label(
        &[
            "--policy",
            "gt-pd",
            "--data",
            data.to_str().unwrap(),
            "--labels",
            npz.to_str().unwrap(),
            "--object",
            "4",
        ],
        &tmp.path().join("project.json"),
    );
    assert_eq!(from_release, from_project);
    assert_eq!(from_release.as_array().unwrap().len(), 4);
}
