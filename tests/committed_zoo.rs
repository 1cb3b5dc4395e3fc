//! The committed zoo (`assets/pretrained/dexycb-mc/`): every entry loads, an entry that carries
//! a checkpoint has that checkpoint's policy as its `policy.json` (so `train-grasp --resume` on
//! the entry continues the run that trained it), all entries share one physics and stability
//! protocol (a zoo is evaluated at one), and the zoo's index names every entry.

use dgrasp::run::policy::load_policy;
use dgrasp::run::zoo::zoo_policies;
use std::path::Path;

#[test]
fn every_committed_zoo_entry_loads_carries_its_checkpoint_and_is_indexed() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/pretrained/dexycb-mc");
    let zoo = zoo_policies(&root).unwrap().expect("the committed zoo");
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
    assert!(zoo.objects.len() >= 8, "{} entries", zoo.objects.len());
}
