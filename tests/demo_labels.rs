//! The demo label set that ships in `assets/labels/`: it loads, passes the check, and is exactly
//! what the synthesiser makes with the documented command.

use dgrasp::data::grasp_synth::{synthesise, SynthConfig};
use dgrasp::data::label_check::check_label_file;
use dgrasp::data::labels::LabelSet;
use dgrasp::data::objects::Catalogue;
use dgrasp::io::ArrayFile;
use dgrasp::sim::hand_model::HandModel;
use std::path::Path;

const DEMO: &str = "assets/labels/demo_labels.npz";

#[test]
fn demo_set_loads_and_passes_the_check() {
    let set = LabelSet::load(Path::new(DEMO)).unwrap();
    assert_eq!(set.labels.len(), 24);
    assert_eq!(set.object_ids(), vec![101, 102, 103]);
    let r = check_label_file(
        Path::new(DEMO),
        None,
        &HandModel::builtin_mano(),
        &Catalogue::builtin(),
    );
    assert!(r.passed(), "{:#?}", r.findings);
    assert!(r.objects.iter().all(|o| o.labels == 8));
    for l in &set.labels {
        let contacts = l.target_contacts.iter().filter(|&&c| c).count();
        assert!(contacts >= 3, "a demo grasp has {contacts} target contacts");
        // The episode starts 6 cm behind the grasp.
        let d: f64 = (0..3)
            .map(|k| (l.initial_qpos[k] - l.grasp_qpos[k]).powi(2))
            .sum::<f64>()
            .sqrt();
        assert!(
            (d - 0.06).abs() < 1e-9,
            "initial wrist {d} m from the grasp"
        );
    }
}

#[test]
fn synthesiser_reproduces_the_committed_demo_set() {
    let cfg = SynthConfig {
        objects: vec![101, 102, 103],
        grasps_per_object: 8,
        seed: 1,
        max_attempts: 2000,
    };
    let (made, _) = synthesise(&HandModel::builtin_mano(), &cfg, &Catalogue::builtin()).unwrap();
    let committed = ArrayFile::read(Path::new(DEMO)).unwrap();
    assert_eq!(
        made.arrays.keys().collect::<Vec<_>>(),
        committed.arrays.keys().collect::<Vec<_>>()
    );
    for (name, a) in &made.arrays {
        let b = &committed.arrays[name];
        assert_eq!(a.shape, b.shape, "{name}");
        let worst = a
            .data
            .iter()
            .zip(&b.data)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        assert!(worst < 1e-9, "{name}: differs by {worst}");
    }
}

#[test]
fn synthesiser_refuses_mesh_objects_with_a_clear_error() {
    let cfg = SynthConfig {
        objects: vec![5],
        grasps_per_object: 1,
        seed: 1,
        max_attempts: 10,
    };
    let e = synthesise(&HandModel::builtin_mano(), &cfg, &Catalogue::builtin()).unwrap_err();
    assert!(
        e.contains("006_mustard_bottle") && e.contains("primitive"),
        "{e}"
    );
}
