//! Labels → MANO parameters (`labels to-mano`) → labels (`labels from-mano`) gives back the
//! grasp configuration to 1e-9 rad and the keypoints to 1e-9 m on the real DexYCB and HO3D
//! labels; bad MANO input gets a clear error.

mod cli_run;
mod common;
use cli_run::{dgrasp, dgrasp_ok};
use dgrasp::run::labels::load_labels;
use dgrasp::sim::hand_model::HandModel;
use dgrasp::sim::kinematics::Kinematics;
use nalgebra::Isometry3;
use std::path::Path;

fn round_trip(labels: &Path, dir: &Path) -> std::path::PathBuf {
    let mano = dir.join("mano.npz");
    let back = dir.join("back.npz");
    dgrasp_ok([
        "labels".as_ref(),
        "to-mano".as_ref(),
        labels.as_os_str(),
        "--out".as_ref(),
        mano.as_os_str(),
    ]);
    dgrasp_ok([
        "labels".as_ref(),
        "from-mano".as_ref(),
        mano.as_os_str(),
        "--flat-hand-mean".as_ref(),
        "--out".as_ref(),
        back.as_os_str(),
    ]);
    back
}

#[test]
fn real_labels_survive_the_round_trip_through_mano() {
    let Some(data) = common::data_dir("real_labels_survive_the_round_trip_through_mano") else {
        return;
    };
    let kin = Kinematics::new(&HandModel::builtin_mano());
    for file in ["dexycb_train_labels.npz", "contact_opt_test.npz"] {
        let tmp = tempfile::tempdir().unwrap();
        let path = data.join("labels").join(file);
        let back = round_trip(&path, tmp.path());
        let (a, b) = (
            load_labels(&path, None, None).unwrap(),
            load_labels(&back, None, None).unwrap(),
        );
        assert_eq!(a.len(), b.len(), "{file}");
        let (mut dq, mut dk) = (0f64, 0f64);
        for (x, y) in a.iter().zip(&b) {
            assert_eq!(x.object.id, y.object.id);
            for (p, q) in x.grasp_qpos.iter().zip(&y.grasp_qpos) {
                dq = dq.max((p - q).abs());
            }
            let fk = kin.keypoints(&Isometry3::identity(), &x.grasp_qpos);
            for (p, q) in fk.iter().zip(&y.keypoints_world) {
                dk = dk.max(
                    (p.x - q[0])
                        .abs()
                        .max((p.y - q[1]).abs())
                        .max((p.z - q[2]).abs()),
                );
            }
        }
        eprintln!(
            "{file}: {} labels, largest joint difference {dq:e} rad, keypoint {dk:e} m",
            a.len()
        );
        assert!(dq < 1e-9, "{file}: largest joint difference {dq} rad");
        assert!(dk < 1e-9, "{file}: largest keypoint difference {dk} m");
    }
}

#[test]
fn bad_mano_input_is_named() {
    let tmp = tempfile::tempdir().unwrap();
    let write = |name: &str, arrays: &[(&str, Vec<usize>, Vec<f64>)]| {
        let mut f = dgrasp::io::ArrayFile::default();
        for (k, shape, data) in arrays {
            f.arrays.insert(
                k.to_string(),
                dgrasp::io::Array {
                    shape: shape.clone(),
                    data: data.clone(),
                },
            );
        }
        let p = tmp.path().join(name);
        f.write_npz(&p, &[]).unwrap();
        p
    };
    let good = |pose_width: usize, id: f64, first: f64| {
        vec![
            ("right_hand.trans", vec![1, 3], vec![first, 0.0, 0.6]),
            ("right_hand.rot", vec![1, 3], vec![0.0; 3]),
            (
                "right_hand.pose",
                vec![1, pose_width],
                vec![0.0; pose_width],
            ),
            ("object.trans", vec![1, 3], vec![0.5, 0.0, 0.55]),
            ("object.rot", vec![1, 3], vec![0.0; 3]),
            ("object.id", vec![1], vec![id]),
        ]
    };
    let err = |file: &Path, extra: &[&str]| {
        let mut args = vec![
            "labels".to_string(),
            "from-mano".into(),
            file.display().to_string(),
            "--out".into(),
            tmp.path().join("o.npz").display().to_string(),
        ];
        args.extend(extra.iter().map(|s| s.to_string()));
        let o = dgrasp(&args);
        assert!(!o.status.success());
        String::from_utf8_lossy(&o.stderr).into_owned()
    };
    let flat = ["--flat-hand-mean"];
    let e = err(&write("w.npz", &good(44, 101.0, 0.4)), &flat);
    assert!(e.contains("`right_hand.pose`: expected N×45"), "{e}");
    let e = err(&write("n.npz", &good(45, 101.0, f64::NAN)), &flat);
    assert!(
        e.contains("`right_hand.trans`: row 0: value NaN is not finite"),
        "{e}"
    );
    let e = err(&write("u.npz", &good(45, 77.0, 0.4)), &flat);
    assert!(e.contains("unknown object id 77"), "{e}");
    let e = err(&write("ok.npz", &good(45, 101.0, 0.4)), &[]);
    assert!(e.contains("--hands-mean"), "{e}");
    let mut shaped = good(45, 101.0, 0.4);
    shaped.push(("right_hand.betas", vec![1, 10], vec![0.5; 10]));
    let shaped = write("b.npz", &shaped);
    let e = err(&shaped, &flat);
    assert!(
        e.contains("not the mean shape") && e.contains("--accept-shape"),
        "{e}"
    );
    let out = tmp.path().join("accepted.npz");
    let warned = dgrasp_ok([
        "labels".as_ref(),
        "from-mano".as_ref(),
        shaped.as_os_str(),
        "--flat-hand-mean".as_ref(),
        "--accept-shape".as_ref(),
        "--out".as_ref(),
        out.as_os_str(),
    ]);
    assert!(warned.contains("warning:"), "{warned}");
    assert_eq!(load_labels(&out, None, None).unwrap().len(), 1);
}

#[test]
fn grasps_of_a_users_obj_become_labels_that_eval_reads() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    // The demo box (object 101) as the user's own mesh: a cuboid OBJ, object 201.
    let [hx, hy, hz] = [0.03, 0.05, 0.07];
    let mut obj = String::new();
    for i in 0..8 {
        let s = |b: usize| if i >> b & 1 == 1 { 1.0 } else { -1.0 };
        obj += &format!("v {} {} {}\n", s(0) * hx, s(1) * hy, s(2) * hz);
    }
    for f in [
        [1, 3, 4, 2],
        [5, 6, 8, 7],
        [1, 2, 6, 5],
        [3, 7, 8, 4],
        [1, 5, 7, 3],
        [2, 4, 8, 6],
    ] {
        obj += &format!(
            "f {} {} {}\nf {} {} {}\n",
            f[0], f[1], f[2], f[0], f[2], f[3]
        );
    }
    std::fs::write(d.join("box.obj"), obj).unwrap();
    std::fs::write(
        d.join("objects.json"),
        r#"{"objects": [{"id": 201, "name": "my_box", "mass": 0.1, "collision": "mesh", "dims": [0, 0, 0], "mesh": "box.obj"}]}"#,
    )
    .unwrap();
    let mano = d.join("mano.npz");
    dgrasp_ok([
        "labels".as_ref(),
        "to-mano".as_ref(),
        "assets/labels/demo_labels.npz".as_ref(),
        "--out".as_ref(),
        mano.as_os_str(),
    ]);
    let mut f = dgrasp::io::ArrayFile::read(&mano).unwrap();
    let ids = f.arrays.get_mut("object.id").unwrap();
    let keep: Vec<usize> = (0..ids.data.len())
        .filter(|&i| ids.data[i] == 101.0)
        .collect();
    for name in f.arrays.keys().cloned().collect::<Vec<_>>() {
        let a = f.arrays.get_mut(&name).unwrap();
        let w = a.data.len() / a.shape[0];
        a.data = keep
            .iter()
            .flat_map(|&i| a.data[i * w..i * w + w].to_vec())
            .collect();
        a.shape[0] = keep.len();
    }
    for x in &mut f.arrays.get_mut("object.id").unwrap().data {
        *x = 201.0;
    }
    f.write_npz(&mano, &[]).unwrap();
    let labels = d.join("labels.npz");
    let objects = d.join("objects.json");
    dgrasp_ok([
        "labels".as_ref(),
        "from-mano".as_ref(),
        mano.as_os_str(),
        "--flat-hand-mean".as_ref(),
        "--objects".as_ref(),
        objects.as_os_str(),
        "--out".as_ref(),
        labels.as_os_str(),
    ]);
    let json = d.join("eval.json");
    dgrasp_ok([
        "eval".as_ref(),
        "--policy".as_ref(),
        "gt-pd".as_ref(),
        "--labels".as_ref(),
        labels.as_os_str(),
        "--objects".as_ref(),
        objects.as_os_str(),
        "--threads".as_ref(),
        "1".as_ref(),
        "--json".as_ref(),
        json.as_os_str(),
    ]);
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(r["per_object"]["201"]["n_labels"], 8);
    // Without the objects file the labels' object is unknown, and said so.
    let o = dgrasp([
        "eval".as_ref(),
        "--policy".as_ref(),
        "gt-pd".as_ref(),
        "--labels".as_ref(),
        labels.as_os_str(),
    ]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("unknown object id 201"));
}
