//! The committed zoos (`assets/pretrained/dexycb-mc/`, and `ho3d-img/` where present): every
//! entry loads, an entry that carries a checkpoint has that checkpoint's policy as its
//! `policy.json` (so `train-grasp --resume` on the entry continues the run that trained it), all
//! entries of a zoo share one physics and stability protocol (a zoo is evaluated at one), and the
//! zoo's index names every entry.

use dgrasp::run::policy::load_policy;
use dgrasp::run::zoo::zoo_policies;
use std::path::Path;

#[test]
fn every_committed_zoo_entry_loads_carries_its_checkpoint_and_is_indexed() {
    let pretrained = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/pretrained");
    assert!(check_zoo(&pretrained.join("dexycb-mc")) >= 8);
    for other in ["ho3d-img", "dexycb-syn"] {
        if pretrained.join(other).exists() {
            check_zoo(&pretrained.join(other));
        }
    }
}

/// Checks the zoo at `root` and returns its number of entries.
fn check_zoo(root: &Path) -> usize {
    let zoo = zoo_policies(root).unwrap().expect("a committed zoo");
    let index = std::fs::read_to_string(root.join("README.md")).unwrap();
    let mut settings = None;
    for dir in zoo.objects.values() {
        let name = dir.file_name().unwrap().to_string_lossy().into_owned();
        let (policy, cfg) = load_policy(dir).unwrap();
        let checkpoint = dir.join("checkpoints/latest.json");
        if checkpoint.exists() {
            let (carried, _) = load_policy(&checkpoint).unwrap();
            assert!(
                policy == carried,
                "{name}: policy.json is not its checkpoint's policy"
            );
        }
        assert!(
            index.contains(&format!("`{name}/`")),
            "{name}: not in the zoo's index"
        );
        match &settings {
            None => settings = Some(cfg),
            Some(first) => assert!(
                first.evaluates_as(&cfg).unwrap(),
                "{name}: other physics or schedule than the zoo's first entry"
            ),
        }
    }
    zoo.objects.len()
}
