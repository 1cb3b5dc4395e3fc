//! A zoo: one training run per object of a label file, each in `ROOT/<id>_<name>/`, so that the
//! objects can be trained by separate processes (`train-grasp --shard`, one Slurm array task per
//! object) and a process that is killed and started again (a requeued array task) continues
//! every run from its newest checkpoint.

use crate::data::labels::GraspLabel;
use crate::io::json::read_json;
use crate::rl::checkpoint::PolicySnapshot;
use crate::run::config::TrainConfig;
use crate::run::labels::load_labels;
use crate::run::policy::load_policy;
use crate::run::run_dir::{
    create_run_dir, holds_only_a_run_start, ExistingRun, RunInputs, RunLock,
};
use crate::run::train::Start;
use crate::shard::Shard;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// One object's run in a zoo.
#[derive(Clone, Debug, PartialEq)]
pub struct ObjectRun {
    /// Object id.
    pub object: u32,
    /// The object's catalogue name.
    pub name: String,
    /// Its run directory, `ROOT/<id>_<name>`.
    pub dir: PathBuf,
}

/// The runs of the objects of `labels` (ascending id; objects also looked up in
/// `user_objects`) that `shard` takes, under `root`.
pub fn object_runs(
    labels: &Path,
    user_objects: Option<&Path>,
    root: &Path,
    shard: &Shard,
) -> anyhow::Result<Vec<ObjectRun>> {
    let mut objects = BTreeMap::new();
    for l in load_labels(labels, None, user_objects)? {
        objects.entry(l.object.id).or_insert(l.object.name);
    }
    let objects: Vec<(u32, String)> = objects.into_iter().collect();
    shard
        .select(objects.len())
        .into_iter()
        .map(|k| {
            let (object, name) = objects[k].clone();
            crate::io::path::path_component(&name, "object name")?;
            Ok(ObjectRun {
                object,
                dir: root.join(format!("{object}_{name}")),
                name,
            })
        })
        .collect()
}

/// The directory of a zoo that holds its shared policy: one trained on the labels of several
/// objects, which acts for every object without a directory `<id>_<name>/` of its own.
pub const SHARED_POLICY_DIR: &str = "all_objects";

/// A zoo's policies: one per object, and a shared one for the other objects.
#[derive(Clone, Debug, PartialEq)]
pub struct Zoo {
    /// Policy directories by object id (`<id>_<name>/`).
    pub objects: BTreeMap<u32, PathBuf>,
    /// The shared policy's directory ([`SHARED_POLICY_DIR`]), when the zoo has one.
    pub shared: Option<PathBuf>,
}

impl Zoo {
    /// The policy directory that acts for object `id`: its own, else the shared one.
    pub fn policy_for(&self, id: u32) -> Option<&Path> {
        self.objects
            .get(&id)
            .or(self.shared.as_ref())
            .map(PathBuf::as_path)
    }

    /// One policy directory of the zoo (the lowest object's, else the shared one), whose
    /// config stands for the zoo's settings (all must agree).
    pub fn first(&self) -> &Path {
        self.objects
            .values()
            .next()
            .or(self.shared.as_ref())
            .expect("a zoo has a policy")
    }

    /// Labels per object of `labels` for which the zoo has no policy.
    pub fn objects_without_policy(&self, labels: &[GraspLabel]) -> BTreeMap<u32, usize> {
        let mut missing = BTreeMap::new();
        for l in labels
            .iter()
            .filter(|l| self.policy_for(l.object.id).is_none())
        {
            *missing.entry(l.object.id).or_insert(0) += 1;
        }
        missing
    }
}

/// The policies of a zoo directory: its subdirectories `<id>_<name>/` that hold a
/// `policy.json`, and [`SHARED_POLICY_DIR`] when it holds one. `None` when `dir` is not a zoo
/// (it holds a `policy.json` itself, is a file, or has no such subdirectory).
pub fn zoo_policies(dir: &Path) -> anyhow::Result<Option<Zoo>> {
    if !dir.is_dir() || dir.join("policy.json").exists() {
        return Ok(None);
    }
    let entries = std::fs::read_dir(dir)
        .map_err(|e| anyhow::anyhow!("{}: cannot list: {e}", dir.display()))?;
    let mut objects = BTreeMap::new();
    for e in entries.filter_map(Result::ok) {
        let path = e.path();
        let id = e
            .file_name()
            .to_str()
            .and_then(|n| n.split_once('_'))
            .and_then(|(id, _)| id.parse::<u32>().ok());
        if let (Some(id), true) = (id, path.join("policy.json").exists()) {
            if let Some(other) = objects.insert(id, path.clone()) {
                anyhow::bail!(
                    "{}: two policies for object {id}: {} and {}",
                    dir.display(),
                    other.display(),
                    path.display()
                );
            }
        }
    }
    let shared = Some(dir.join(SHARED_POLICY_DIR)).filter(|d| d.join("policy.json").exists());
    Ok((!objects.is_empty() || shared.is_some()).then_some(Zoo { objects, shared }))
}

/// The policy a run on object `object` starts from when `--from` names `from` (none without
/// it): when `from` is a zoo, its policy for that object (its own, else the shared one);
/// otherwise `from` itself.
pub fn warm_start_policy(
    from: Option<&Path>,
    object: Option<u32>,
) -> anyhow::Result<Option<PathBuf>> {
    let Some(from) = from else {
        return Ok(None);
    };
    let Some(zoo) = zoo_policies(from)? else {
        return Ok(Some(from.to_path_buf()));
    };
    let id = object.ok_or_else(|| {
        anyhow::anyhow!(
            "--from {}: a zoo holds one policy per object; give --object (or --shard) to say \
             whose to start from",
            from.display()
        )
    })?;
    let policy = zoo.policy_for(id).ok_or_else(|| {
        anyhow::anyhow!(
            "--from {}: the zoo has no policy for object {id} (and no {SHARED_POLICY_DIR}/)",
            from.display()
        )
    })?;
    Ok(Some(policy.to_path_buf()))
}

/// The labels (positions in the evaluated list) one policy acts on, with its config.
pub struct PolicyGroup {
    /// The policy (None: the GT+PD / GT+IK baseline).
    pub policy: Option<PolicySnapshot>,
    /// The directory it was loaded from (a zoo's groups).
    pub dir: Option<PathBuf>,
    /// Its config (with `--set`).
    pub cfg: TrainConfig,
    /// Positions of its labels in the evaluated list.
    pub members: Vec<usize>,
}

/// A zoo's groups: each object of `labels` that has a policy of its own, then the labels the
/// shared policy acts for, each with its policy and config (with `--set`), which must give the
/// same simulator settings and schedule as `cfg`.
pub fn zoo_groups(
    zoo: &Zoo,
    labels: &[GraspLabel],
    cfg: &TrainConfig,
    sets: &[&str],
) -> anyhow::Result<Vec<PolicyGroup>> {
    let own = zoo.objects.iter().map(|(id, dir)| {
        let members: Vec<usize> = (0..labels.len())
            .filter(|&k| labels[k].object.id == *id)
            .collect();
        (dir, members)
    });
    let shared = zoo.shared.iter().map(|dir| {
        let members: Vec<usize> = (0..labels.len())
            .filter(|&k| !zoo.objects.contains_key(&labels[k].object.id))
            .collect();
        (dir, members)
    });
    let mut groups = Vec::new();
    for (dir, members) in own.chain(shared) {
        if members.is_empty() {
            continue;
        }
        let (policy, own) = load_policy(dir)?;
        let own = own.with_sets(sets)?;
        own.validate()?;
        anyhow::ensure!(
            own.evaluates_as(cfg)?,
            "{}: its simulator settings or schedule differ from the zoo's other policies'; \
             evaluate it on its own",
            dir.display()
        );
        groups.push(PolicyGroup {
            policy: Some(policy),
            dir: Some(dir.clone()),
            cfg: own,
            members,
        });
    }
    Ok(groups)
}

/// How the run in `dir` starts: it resumes when the directory already holds a run with a
/// checkpoint (its config must then be `cfg`, iterations aside, and its inputs `inputs`'
/// labels and object), else a fresh run is written there (over a run killed before its first
/// checkpoint). Returns the config to train with.
pub fn start_or_resume(
    dir: &Path,
    cfg: &TrainConfig,
    inputs: &RunInputs,
    from: Option<PathBuf>,
) -> anyhow::Result<(RunLock, TrainConfig, Start)> {
    if has_checkpoint(dir) {
        let lock = RunLock::acquire(dir)?;
        let mut old = TrainConfig::read(&dir.join("config.json"))?;
        let old_inputs: RunInputs = read_json(&dir.join("run.json"))?;
        anyhow::ensure!(
            old_inputs.same_labels(inputs) && old_inputs.object == inputs.object,
            "{}: holds a run of {} (object {:?}), not of {} (object {:?}); give another --out",
            dir.display(),
            old_inputs.labels.display(),
            old_inputs.object,
            inputs.labels.display(),
            inputs.object
        );
        old.iterations = cfg.iterations;
        let (a, b) = (
            serde_json::to_value(settings_of(&old, cfg))?,
            serde_json::to_value(cfg)?,
        );
        if a != b {
            let key = crate::io::json::differing_key(&a, &b).unwrap_or_default();
            anyhow::bail!(
                "{}: holds a run with other settings (`{key}` differs from this command's); \
                 resume it with the command that started it, or give another --out",
                dir.display()
            );
        }
        return Ok((lock, old, Start::Resume));
    }
    // A run killed before its first checkpoint is started again; anything else is refused.
    let existing = if holds_only_a_run_start(dir)? {
        ExistingRun::Overwrite
    } else {
        ExistingRun::Refuse
    };
    let lock = create_run_dir(dir, cfg, inputs, existing)?;
    Ok((lock, cfg.clone(), Start::Fresh { from }))
}

/// `run`'s config with what its base search wrote into it (the fitted controllers, the chosen
/// collider) put back to the command's `cfg`: the settings a resume must agree on.
fn settings_of(run: &TrainConfig, cfg: &TrainConfig) -> TrainConfig {
    let mut settings = run.clone();
    if run.base_search.generations == 0 {
        return settings;
    }
    if !run.base_search.colliders.is_empty() {
        settings.mesh_collision = cfg.mesh_collision.clone();
    }
    if let (Some(fitted), Some(given)) = (&mut settings.task.base_residual, &cfg.task.base_residual)
    {
        if run.base_search.per_label {
            fitted.per_label = given.per_label.clone();
        } else {
            fitted.base = given.base;
        }
    }
    settings
}

/// Whether the run directory holds a checkpoint file.
fn has_checkpoint(dir: &Path) -> bool {
    std::fs::read_dir(dir.join("checkpoints")).is_ok_and(|entries| {
        entries.filter_map(Result::ok).any(|e| {
            e.file_name().to_str().is_some_and(|n| {
                n.ends_with(".json") && (n == "latest.json" || n.starts_with("iter_"))
            })
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run::labels::DEMO_LABELS;
    use crate::shard::ShardOrder;

    #[test]
    fn the_demo_objects_are_dealt_to_shards_with_their_run_directories() {
        let shard = |index| Shard {
            index,
            count: 2,
            order: ShardOrder::Contiguous,
        };
        let root = Path::new("zoo");
        let first = object_runs(Path::new(DEMO_LABELS), None, root, &shard(0)).unwrap();
        let second = object_runs(Path::new(DEMO_LABELS), None, root, &shard(1)).unwrap();
        assert_eq!(first.len(), 1);
        assert_eq!(first[0].object, 101);
        assert_eq!(first[0].dir, root.join("101_demo_box"));
        let ids: Vec<u32> = second.iter().map(|r| r.object).collect();
        assert_eq!(ids, vec![102, 103]);
    }

    #[test]
    fn a_zoo_is_its_object_directories_with_policies() {
        let tmp = tempfile::tempdir().unwrap();
        for d in ["4_005_tomato_soup_can", "12_021_bleach_cleanser", "notes"] {
            std::fs::create_dir_all(tmp.path().join(d)).unwrap();
            std::fs::write(tmp.path().join(d).join("policy.json"), "{}").unwrap();
        }
        std::fs::create_dir_all(tmp.path().join("7_no_policy_yet")).unwrap();
        let zoo = zoo_policies(tmp.path()).unwrap().unwrap();
        assert_eq!(zoo.objects.keys().copied().collect::<Vec<_>>(), vec![4, 12]);
        assert_eq!(zoo.shared, None);
        assert!(zoo_policies(&tmp.path().join("notes")).unwrap().is_none());
        assert!(zoo_policies(&tmp.path().join("7_no_policy_yet"))
            .unwrap()
            .is_none());
    }

    #[test]
    fn the_shared_policy_acts_for_objects_without_their_own() {
        let tmp = tempfile::tempdir().unwrap();
        for d in ["101_demo_box", SHARED_POLICY_DIR] {
            std::fs::create_dir_all(tmp.path().join(d)).unwrap();
            std::fs::write(tmp.path().join(d).join("policy.json"), "{}").unwrap();
        }
        let zoo = zoo_policies(tmp.path()).unwrap().unwrap();
        let shared = tmp.path().join(SHARED_POLICY_DIR);
        assert_eq!(zoo.shared.as_deref(), Some(shared.as_path()));
        assert_eq!(
            zoo.policy_for(101),
            Some(tmp.path().join("101_demo_box").as_path())
        );
        assert_eq!(zoo.policy_for(102), Some(shared.as_path()));
        let labels = load_labels(Path::new(DEMO_LABELS), None, None).unwrap();
        assert!(zoo.objects_without_policy(&labels).is_empty());
        std::fs::remove_dir_all(&shared).unwrap();
        let zoo = zoo_policies(tmp.path()).unwrap().unwrap();
        assert_eq!(zoo.policy_for(102), None);
        let missing = zoo.objects_without_policy(&labels);
        assert_eq!(missing.keys().copied().collect::<Vec<_>>(), vec![102, 103]);
    }

    #[test]
    fn a_run_with_other_settings_is_not_resumed() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("101_demo_box");
        let cfg = TrainConfig::default();
        let inputs = RunInputs::new(None, Some(101), None, None);
        let (lock, _, start) = start_or_resume(&dir, &cfg, &inputs, None).unwrap();
        assert!(matches!(start, Start::Fresh { .. }));
        // While this run is held, no other may start in its directory.
        let e = start_or_resume(&dir, &cfg, &inputs, None).unwrap_err();
        assert!(e.to_string().contains("another dgrasp process"), "{e}");
        drop(lock);
        std::fs::write(dir.join("checkpoints/latest.json"), "{}").unwrap();
        let mut longer = cfg.clone();
        longer.iterations += 10;
        let (lock, resumed, start) = start_or_resume(&dir, &longer, &inputs, None).unwrap();
        drop(lock);
        assert!(matches!(start, Start::Resume));
        assert_eq!(resumed.iterations, longer.iterations);
        let mut other = cfg.clone();
        other.seed += 1;
        let e = start_or_resume(&dir, &other, &inputs, None).unwrap_err();
        assert!(e.to_string().contains("`seed` differs"), "{e}");
        let e = start_or_resume(
            &dir,
            &cfg,
            &RunInputs::new(None, Some(102), None, None),
            None,
        )
        .unwrap_err();
        assert!(e.to_string().contains("object Some(101)"), "{e}");
    }
}
