//! The committed zoos (`assets/pretrained/dexycb-mc/`, `dexycb-mc-label-search/`,
//! `dexycb-syn-label-search/`, `ho3d-img-label-search/`, and `ho3d-img/` and `dexycb-syn/` where
//! present): every entry loads, an entry that carries a checkpoint (`pick-checkpoint --keep-checkpoint`) has a
//! `policy.json` naming that checkpoint (so the parameters are stored once and `train-grasp
//! --resume` on the entry continues the run that trained it), all
//! entries of a zoo share one physics and stability protocol (a zoo is evaluated at one), and the
//! zoo's index names every entry.

use dgrasp::io::json::read_json;
use dgrasp::run::policy::{load_policy, PolicyInCheckpoint};
use dgrasp::run::zoo::zoo_policies;
use std::path::Path;

#[test]
fn every_committed_zoo_entry_loads_carries_its_checkpoint_and_is_indexed() {
    let pretrained = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/pretrained");
    assert!(check_zoo(&pretrained.join("dexycb-mc")) >= 8);
    assert_eq!(check_zoo(&pretrained.join("dexycb-mc-label-search")), 20);
    assert_eq!(check_zoo(&pretrained.join("dexycb-syn-label-search")), 20);
    assert_eq!(check_zoo(&pretrained.join("ho3d-img-label-search")), 9);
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
        let (_, cfg) = load_policy(dir).unwrap();
        if dir.join("checkpoints/latest.json").exists() {
            let link: Result<PolicyInCheckpoint, _> = read_json(&dir.join("policy.json"));
            assert!(
                link.is_ok_and(|l| l.checkpoint == Path::new("checkpoints/latest.json")),
                "{name}: policy.json does not name checkpoints/latest.json"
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
