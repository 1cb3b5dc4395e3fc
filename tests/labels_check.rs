//! `labels check` on the reference files and on corrupted copies built in a temp dir.

mod common;

use dgrasp::data::label_check::{check_label_file, CheckReport, Severity};
use dgrasp::data::objects::Catalogue;
use dgrasp::io::{Array, ArrayFile};
use dgrasp::sim::hand_model::HandModel;
use dgrasp::sim::kinematics::Kinematics;
use nalgebra::Isometry3;
use std::path::Path;

fn arr(shape: Vec<usize>, data: Vec<f64>) -> Array {
    Array { shape, data }
}

/// A consistent motion-capture-schema file of `n` labels of object `id` (keypoints by FK).
fn clean_arrays(n: usize, id: f64, kind: f64) -> ArrayFile {
    let hand = HandModel::builtin_mano();
    let kin = Kinematics::new(&hand);
    let mut f = ArrayFile::default();
    let mut cols: std::collections::BTreeMap<&str, Vec<f64>> = Default::default();
    for i in 0..n {
        let mut q = vec![0.0; 51];
        q[0] = 0.4 + 0.01 * i as f64;
        q[2] = 0.6;
        q[8] = 0.3; // index MCP flexion, inside [0, 1.57]
        let ee: Vec<f64> = kin
            .keypoints(&Isometry3::identity(), &q)
            .iter()
            .flat_map(|p| [p.x, p.y, p.z])
            .collect();
        let obj = [0.5, 0.0, 0.55, 1.0, 0.0, 0.0, 0.0];
        let mut contacts = vec![0.0; 16];
        contacts[3] = 1.0;
        let mut reset = q.clone();
        reset[0] -= 0.05;
        cols.entry("final_qpos").or_default().extend(&q);
        cols.entry("final_ee").or_default().extend(&ee);
        cols.entry("final_obj_pos").or_default().extend(obj);
        cols.entry("final_contacts").or_default().extend(&contacts);
        cols.entry("qpos_reset").or_default().extend(&reset);
        cols.entry("obj_pose_reset").or_default().extend(obj);
        cols.entry("obj_w_stacked").or_default().push(0.2);
        cols.entry("obj_dim_stacked")
            .or_default()
            .extend([0.06, 0.08, 0.14]);
        cols.entry("obj_type_stacked").or_default().push(kind);
        cols.entry("label_object_id").or_default().push(id);
    }
    for (name, data) in cols {
        let w = data.len() / n;
        let shape = if w == 1 { vec![n] } else { vec![n, w] };
        f.arrays.insert(name.to_string(), arr(shape, data));
    }
    f
}

fn check(f: &ArrayFile, dir: &Path, data: Option<&Path>) -> CheckReport {
    let p = dir.join("labels.npz");
    f.write_npz(&p, &["obj_type_stacked", "label_object_id"])
        .unwrap();
    check_label_file(&p, data, &HandModel::builtin_mano(), &Catalogue::builtin())
}

fn assert_reported(r: &CheckReport, sev: Severity, row: Option<usize>, field: &str) {
    assert!(
        r.findings
            .iter()
            .any(|f| f.severity == sev && f.row == row && f.field.starts_with(field)),
        "expected {sev:?} at row {row:?} field {field}, got {:#?}",
        r.findings
    );
    if sev == Severity::Error {
        assert!(!r.passed());
    }
}

#[test]
fn a_clean_generated_file_passes() {
    let dir = tempfile::tempdir().unwrap();
    let r = check(&clean_arrays(4, 101.0, 1.0), dir.path(), None);
    assert!(r.passed(), "{:#?}", r.findings);
    assert_eq!(r.labels, 4);
    assert_eq!(r.objects.len(), 1);
    assert!(r.objects[0].max_fk_residual_m < 1e-9);
}

#[test]
fn every_injected_fault_is_reported_with_row_and_field() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let base = clean_arrays(5, 101.0, 1.0);
    let mutate = |name: &str, idx: usize, v: f64| {
        let mut f = base.clone();
        f.arrays.get_mut(name).unwrap().data[idx] = v;
        f
    };
    let r = check(&mutate("final_qpos", 51 + 10, f64::NAN), d, None);
    assert_reported(&r, Severity::Error, Some(1), "final_qpos[10]");
    let r = check(&mutate("final_obj_pos", 2 * 7 + 3, 0.5), d, None);
    assert_reported(&r, Severity::Error, Some(2), "final_obj_pos[3..7]");
    let r = check(&mutate("label_object_id", 0, 55.0), d, None);
    assert_reported(&r, Severity::Error, Some(0), "label_object_id");
    let r = check(&mutate("obj_type_stacked", 4, 9.0), d, None);
    assert_reported(&r, Severity::Error, Some(4), "obj_type_stacked");
    let r = check(&mutate("obj_w_stacked", 3, -1.0), d, None);
    assert_reported(&r, Severity::Error, Some(3), "obj_w_stacked");
    let r = check(&mutate("final_ee", 2 * 63 + 5, 0.01), d, None);
    assert_reported(&r, Severity::Error, Some(2), "final_ee");
    let r = check(&mutate("final_contacts", 16 + 2, 0.5), d, None);
    assert_reported(&r, Severity::Error, Some(1), "final_contacts[2]");

    // A joint outside its limits is a warning: the file still passes.
    // (qpos_reset: changing final_qpos would also break the FK residual.)
    let r = check(&mutate("qpos_reset", 3 * 51 + 8, -1.0), d, None);
    assert_reported(&r, Severity::Warning, Some(3), "qpos_reset[8]");
    assert!(r.passed());

    // Wrong shape and missing array.
    let mut f = base.clone();
    f.arrays
        .insert("final_contacts".into(), arr(vec![5, 15], vec![0.0; 75]));
    assert_reported(&check(&f, d, None), Severity::Error, None, "final_contacts");
    let mut f = base.clone();
    f.arrays.remove("qpos_reset");
    assert_reported(&check(&f, d, None), Severity::Error, None, "qpos_reset");

    // A mesh-kind object whose mesh is missing from the data directory.
    let empty = tempfile::tempdir().unwrap();
    let r = check(&clean_arrays(2, 5.0, 2.0), d, Some(empty.path()));
    assert_reported(&r, Severity::Error, Some(0), "mesh ycb/006_mustard_bottle");

    // Truncated and corrupted files are errors, never panics.
    let p = d.join("labels.npz");
    base.write_npz(&p, &[]).unwrap();
    let bytes = std::fs::read(&p).unwrap();
    let hand = HandModel::builtin_mano();
    for cut in [0, 10, bytes.len() / 2, bytes.len() - 1] {
        let t = d.join("truncated.npz");
        std::fs::write(&t, &bytes[..cut]).unwrap();
        let r = check_label_file(&t, None, &hand, &Catalogue::builtin());
        assert_reported(&r, Severity::Error, None, "archive");
    }
}

#[test]
fn every_reference_file_passes_the_check() {
    let Some(data) = common::data_dir("every_reference_file_passes_the_check") else {
        return;
    };
    let hand = HandModel::builtin_mano();
    for name in [
        "dexycb_train_labels",
        "dexycb_test_labels",
        "dexycb_grasptta_train",
        "dexycb_grasptta_test",
    ] {
        for path in [
            data.join(format!("labels/{name}.npz")),
            data.join(format!("dgrasp-original/{name}.pkl")),
        ] {
            let r = check_label_file(&path, Some(&data), &hand, &Catalogue::builtin());
            assert!(r.passed(), "{}: {:#?}", r.file, r.findings);
            assert_eq!(r.objects.len(), 20);
            assert!(r.objects.iter().all(|o| o.max_fk_residual_m < 1e-4));
        }
    }
}

#[test]
fn the_command_exits_zero_on_reference_files_and_one_on_a_bad_file() {
    let Some(data) = common::data_dir("the_command_exits_zero_on_reference_files") else {
        return;
    };
    let exe = env!("CARGO_BIN_EXE_dgrasp");
    let ok = std::process::Command::new(exe)
        .args(["labels", "check"])
        .arg(data.join("labels/dexycb_test_labels.npz"))
        .arg("--data")
        .arg(&data)
        .output()
        .unwrap();
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stdout)
    );
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.npz");
    std::fs::write(&bad, b"PK\x03\x04 not really").unwrap();
    let out = std::process::Command::new(exe)
        .args(["labels", "check"])
        .arg(&bad)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stdout).contains("bad.npz: archive"));
}

#[test]
fn eval_and_train_refuse_a_label_that_labels_check_refuses() {
    // A box label (id 101, kind 1) with a negative mass in row 1, and one with a NaN pose.
    let dir = tempfile::tempdir().unwrap();
    let exe = env!("CARGO_BIN_EXE_dgrasp");
    for (field, col, value, expected) in [
        ("obj_w_stacked", 0, -0.2, "object mass"),
        ("final_obj_pos", 2, f64::NAN, "object grasp pose"),
        // The object 1 km above the hand: the wrist out of a hand's reach.
        ("final_obj_pos", 2, 1000.55, "a hand's reach"),
    ] {
        let mut f = clean_arrays(2, 101.0, 1.0);
        let a = f.arrays.get_mut(field).unwrap();
        let width = a.data.len() / 2;
        a.data[width + col] = value;
        let p = dir.path().join(format!("{field}.npz"));
        f.write_npz(&p, &["obj_type_stacked", "label_object_id"])
            .unwrap();
        let run = dir.path().join("run");
        let eval: Vec<std::ffi::OsString> = vec![
            "eval".into(),
            "--policy".into(),
            "gt-pd".into(),
            "--labels".into(),
            p.clone().into(),
        ];
        let train: Vec<std::ffi::OsString> = vec![
            "train-grasp".into(),
            "--recipe".into(),
            "reference".into(),
            "--iterations".into(),
            "1".into(),
            "--labels".into(),
            p.clone().into(),
            "--out".into(),
            run.clone().into(),
        ];
        for args in [eval, train] {
            let out = std::process::Command::new(exe)
                .args(&args)
                .output()
                .unwrap();
            let err = String::from_utf8_lossy(&out.stderr);
            assert_eq!(out.status.code(), Some(1), "{args:?}: {err}");
            assert!(
                err.contains("row 1") && err.contains(expected),
                "{args:?} {field}: {err}"
            );
        }
        // `labels check` refuses the same row (the reach through the loader's own validator).
        let r = check_label_file(&p, None, &HandModel::builtin_mano(), &Catalogue::builtin());
        let row_1: Vec<_> = r.findings.iter().filter(|f| f.row == Some(1)).collect();
        assert!(
            !r.passed() && !row_1.is_empty(),
            "labels check, {field}: {:#?}",
            r.findings
        );
        if expected == "a hand's reach" {
            assert!(
                row_1.iter().any(|f| f.message.contains(expected)),
                "{row_1:#?}"
            );
        }
        assert!(
            !run.exists(),
            "{field}: a refused label file made a run directory"
        );
    }
}
