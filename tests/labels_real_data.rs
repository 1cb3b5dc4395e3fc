//! The reference release's labels in both formats: joblib pickles and npz archives.

mod common;

use dgrasp::data::labels::LabelSet;
use dgrasp::data::motion_targets::load_motion_targets;
use dgrasp::io::ArrayFile;

const FILES: [(&str, usize); 4] = [
    ("dexycb_train_labels", 376),
    ("dexycb_test_labels", 125),
    ("dexycb_grasptta_train", 400),
    ("dexycb_grasptta_test", 200),
];

#[test]
fn every_pickle_equals_its_npz_array_for_array() {
    let Some(data) = common::data_dir("every_pickle_equals_its_npz_array_for_array") else {
        return;
    };
    let names = FILES
        .iter()
        .map(|f| f.0)
        .chain(["motion_eval_dict_easy", "motion_eval_dict_hard"]);
    for name in names {
        let pkl = ArrayFile::read(&data.join(format!("dgrasp-original/{name}.pkl"))).unwrap();
        let npz = ArrayFile::read(&data.join(format!("labels/{name}.npz"))).unwrap();
        assert_eq!(
            pkl.arrays.keys().collect::<Vec<_>>(),
            npz.arrays.keys().collect::<Vec<_>>(),
            "{name}: array names"
        );
        for (field, a) in &npz.arrays {
            let b = &pkl.arrays[field];
            assert_eq!(a.shape, b.shape, "{name}/{field}: shape");
            // Bit-for-bit: both readers convert the stored float64/int32 to f64 losslessly.
            assert!(
                a.data
                    .iter()
                    .zip(&b.data)
                    .all(|(x, y)| x.to_bits() == y.to_bits()),
                "{name}/{field}: values differ"
            );
        }
    }
}

#[test]
fn both_formats_give_the_same_labels_with_the_reference_counts() {
    let Some(data) =
        common::data_dir("both_formats_give_the_same_labels_with_the_reference_counts")
    else {
        return;
    };
    for (name, count) in FILES {
        let pkl = LabelSet::load(&data.join(format!("dgrasp-original/{name}.pkl"))).unwrap();
        let npz = LabelSet::load(&data.join(format!("labels/{name}.npz"))).unwrap();
        assert_eq!(pkl.labels.len(), count, "{name}");
        assert_eq!(pkl.object_ids().len(), 20, "{name}");
        assert_eq!(pkl.labels, npz.labels, "{name}");
    }
}

#[test]
fn motion_targets_load_from_the_pickles() {
    let Some(data) = common::data_dir("motion_targets_load_from_the_pickles") else {
        return;
    };
    for level in ["easy", "hard"] {
        let a = load_motion_targets(
            &data.join(format!("dgrasp-original/motion_eval_dict_{level}.pkl")),
        )
        .unwrap();
        let b = load_motion_targets(&data.join(format!("labels/motion_eval_dict_{level}.npz")))
            .unwrap();
        assert_eq!(a.len(), 100);
        assert_eq!(a, b, "{level}");
    }
}

#[test]
fn unseen_object_splits_hold_out_exactly_their_three_objects() {
    let Some(data) = common::data_dir("unseen_object_splits_hold_out_exactly_their_three_objects")
    else {
        return;
    };
    let mut all = LabelSet::load(&data.join("labels/dexycb_train_labels.npz"))
        .unwrap()
        .labels;
    all.extend(
        LabelSet::load(&data.join("labels/dexycb_test_labels.npz"))
            .unwrap()
            .labels,
    );
    let splits = dgrasp::data::splits::SplitFile::builtin();
    assert_eq!(splits.splits.len(), 10);
    for (name, objects) in &splits.splits {
        assert_eq!(objects.len(), 3, "{name}");
        let (train, test) = splits.apply(name, &all).unwrap();
        assert_eq!(train.len() + test.len(), all.len());
        assert!(test.iter().all(|l| objects.contains(&l.object.id)));
        assert!(train.iter().all(|l| !objects.contains(&l.object.id)));
        assert!(!test.is_empty(), "{name}");
        // Reproducible: the same split gives the same labels in the same order.
        let (_, again) = splits.apply(name, &all).unwrap();
        assert_eq!(test, again);
    }
    assert!(splits.apply("nope", &all).is_err());
}

#[test]
fn the_ho3d_contactopt_pickles_read_with_their_frame_lists() {
    let Some(data) = common::data_dir("the_hoi3d_contactopt_pickles_read_with_their_frame_lists")
    else {
        return;
    };
    for (name, count) in [("contact_opt_train", 180), ("contact_opt_test", 90)] {
        let pkl = LabelSet::load(&data.join(format!("dgrasp-original/{name}.pkl"))).unwrap();
        let npz = LabelSet::load(&data.join(format!("labels/{name}.npz"))).unwrap();
        assert_eq!(pkl.labels.len(), count, "{name}");
        assert_eq!(
            pkl.object_ids(),
            vec![2, 3, 5, 9, 10, 12, 14, 15, 17],
            "{name}: the nine HO3D objects"
        );
        // The pickle's frame list is kept per label; everything else equals the npz.
        assert!(pkl.labels.iter().all(|l| l.origin.is_some()), "{name}");
        assert!(npz.labels.iter().all(|l| l.origin.is_none()), "{name}");
        // The pickle lists objects in its dict's order, the npz by id: compare per object.
        for id in npz.object_ids() {
            let of = |set: &LabelSet| -> Vec<_> {
                set.labels
                    .iter()
                    .filter(|l| l.object.id == id)
                    .cloned()
                    .map(|mut l| {
                        l.origin = None;
                        l
                    })
                    .collect()
            };
            assert!(of(&pkl) == of(&npz), "{name}: object {id} differs");
        }
    }
}
