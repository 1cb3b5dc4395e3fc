//! A training run's directory: `config.json` (the resolved [`TrainConfig`]), `run.json` (its
//! inputs, [`RunInputs`]), `checkpoints/` (`iter_NNNNN.json` and `latest.json`), `policy.json`
//! (or [`MOTION_POLICY_FILE`](crate::run::policy::MOTION_POLICY_FILE) for a
//! learned ψ), `metrics.csv` and `events/` (TensorBoard).

use crate::data::data_dir::resolve_label_file;
use crate::io::json::file_fingerprint;
use crate::io::json::{read_json, write_json_atomic};
use crate::rl::checkpoint::Checkpoint;
use crate::rng::Xorshift;
use crate::run::config::TrainConfig;
use crate::run::labels::DEMO_LABELS;
use crate::run::policy::PolicyInCheckpoint;
use anyhow::Context;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// What the run dir's `run.json` records about its inputs (paths absolute, so that `--resume`
/// works from any working directory; the label file's fingerprint, so that a run moved to
/// another machine finds its labels by name in the data directory, [`RunInputs::locate_labels`]).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RunInputs {
    /// The label file.
    pub labels: PathBuf,
    /// The one object trained on (all of the file's objects when absent).
    pub object: Option<u32>,
    /// The reference data directory given (else `DGRASP_DATA` or `../shared/data` is used).
    pub data: Option<PathBuf>,
    /// A user objects file the labels' objects are also looked up in (`--objects`).
    #[serde(default)]
    pub objects: Option<PathBuf>,
    /// The command line that started the run.
    pub command: Vec<String>,
    /// FNV-1a fingerprint of the label file's bytes when the run started (absent in runs
    /// written before it was recorded).
    #[serde(default)]
    pub labels_fingerprint: Option<String>,
}

impl RunInputs {
    /// The inputs of a new run: `labels` (default: the demo labels), `object`, `data` and
    /// `objects`, the paths made absolute, and this process's command line.
    pub fn new(
        labels: Option<&Path>,
        object: Option<u32>,
        data: Option<&Path>,
        objects: Option<&Path>,
    ) -> Self {
        let absolute = |p: &Path| std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf());
        let labels = absolute(labels.unwrap_or(Path::new(DEMO_LABELS)));
        Self {
            labels_fingerprint: file_fingerprint(&labels).ok(),
            labels,
            object,
            data: data.map(absolute),
            objects: objects.map(absolute),
            command: std::env::args().collect(),
        }
    }

    /// Whether `other` trains on the same label file: the same path, or (a run moved to another
    /// machine) files of the same fingerprint.
    pub fn same_labels(&self, other: &RunInputs) -> bool {
        self.labels == other.labels
            || matches!(
                (&self.labels_fingerprint, &other.labels_fingerprint),
                (Some(a), Some(b)) if a == b
            )
    }

    /// Points `labels` at the run's label file on this machine: the recorded path when it
    /// exists, else the file of the same name in the data directory's label folders (the
    /// recorded `data`, else `DGRASP_DATA` or `../shared/data`). Either must still have the
    /// recorded fingerprint, so a resumed run never trains on other labels.
    pub fn locate_labels(&mut self) -> anyhow::Result<()> {
        let path = if self.labels.exists() {
            self.labels.clone()
        } else {
            let stem = self.labels.file_stem().map(PathBuf::from).ok_or_else(|| {
                anyhow::anyhow!("run.json: label file {} has no name", self.labels.display())
            })?;
            let data = self.data.clone().or_else(crate::data::default_data_dir);
            resolve_label_file(&stem, data.as_deref()).with_context(|| {
                format!(
                    "run.json: the label file {} is not on this machine",
                    self.labels.display()
                )
            })?
        };
        if let Some(want) = &self.labels_fingerprint {
            let have = file_fingerprint(&path)?;
            anyhow::ensure!(
                have == *want,
                "{}: not the label file the run started with (fingerprint {have}, run.json \
                 records {want})",
                path.display()
            );
        }
        self.labels = path;
        Ok(())
    }
}

/// The default directory of a new run: `runs/grasp-<seconds since epoch>`.
pub fn default_run_dir() -> PathBuf {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    PathBuf::from(format!("runs/grasp-{secs}"))
}

/// The lock file of a run directory (held, never read).
pub const LOCK_FILE: &str = ".lock";

/// What a run directory holds: the files and folders a run writes ([`ExistingRun::Overwrite`]
/// removes these and nothing else).
const RUN_FILES: [&str; 7] = [
    "config.json",
    "run.json",
    "metrics.csv",
    "policy.json",
    crate::run::policy::MOTION_POLICY_FILE,
    "checkpoints",
    "events",
];

/// The exclusive right to write a run directory: an advisory lock on its [`LOCK_FILE`], held
/// while this value lives and released by the system when the process ends however it ends
/// (so a killed job leaves nothing stale for its requeue).
#[derive(Debug)]
pub struct RunLock {
    _file: std::fs::File,
}

impl RunLock {
    /// Locks `dir` (created if missing); refuses when another process holds it.
    pub fn acquire(dir: &Path) -> anyhow::Result<Self> {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let path = dir.join(LOCK_FILE);
        let file = std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&path)
            .with_context(|| format!("opening {}", path.display()))?;
        match file.try_lock() {
            Ok(()) => Ok(Self { _file: file }),
            Err(std::fs::TryLockError::WouldBlock) => anyhow::bail!(
                "{}: another dgrasp process is writing this run directory (it holds {}); wait \
                 for it to end or give another --out",
                dir.display(),
                path.display()
            ),
            Err(std::fs::TryLockError::Error(e)) => {
                Err(e).with_context(|| format!("locking {}", path.display()))
            }
        }
    }
}

/// What [`create_run_dir`] does with a directory that already holds files.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ExistingRun {
    /// Refuse it, naming what it holds (a new run never mixes with an old one).
    Refuse,
    /// Remove the files a run writes there ([`RUN_FILES`]) and start afresh (`--overwrite`).
    Overwrite,
}

/// The entries of `dir` other than its lock file (none when it does not exist).
fn entries(dir: &Path) -> anyhow::Result<Vec<String>> {
    let read = match std::fs::read_dir(dir) {
        Ok(r) => r,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(e).with_context(|| format!("reading {}", dir.display())),
    };
    let mut names = Vec::new();
    for e in read {
        let name = e?.file_name().to_string_lossy().into_owned();
        if name != LOCK_FILE {
            names.push(name);
        }
    }
    names.sort();
    Ok(names)
}

/// Creates the directory of a new run, locked for this process, and writes its `config.json`
/// and `run.json`. A directory that already holds anything is refused or, with
/// [`ExistingRun::Overwrite`], cleared of a run's files first (other files make it refuse
/// either way).
pub fn create_run_dir(
    dir: &Path,
    cfg: &TrainConfig,
    inputs: &RunInputs,
    existing: ExistingRun,
) -> anyhow::Result<RunLock> {
    let lock = RunLock::acquire(dir)?;
    let found = entries(dir)?;
    if !found.is_empty() {
        let foreign: Vec<&String> = found
            .iter()
            .filter(|n| !RUN_FILES.contains(&n.as_str()))
            .collect();
        anyhow::ensure!(
            existing == ExistingRun::Overwrite && foreign.is_empty(),
            "{}: already holds {}; continue that run with --resume, start afresh over it with \
             --overwrite{}, or give another --out",
            dir.display(),
            found.join(", "),
            if foreign.is_empty() {
                String::new()
            } else {
                " (only a run's own files can be overwritten)".to_string()
            }
        );
        for name in &found {
            let path = dir.join(name);
            let removed = if path.is_dir() {
                std::fs::remove_dir_all(&path)
            } else {
                std::fs::remove_file(&path)
            };
            removed.with_context(|| format!("removing {}", path.display()))?;
        }
    }
    std::fs::create_dir_all(dir.join("checkpoints"))
        .with_context(|| format!("creating {}", dir.display()))?;
    write_json_atomic(&dir.join("config.json"), cfg)?;
    write_json_atomic(&dir.join("run.json"), inputs)?;
    Ok(lock)
}

/// Whether `dir` holds only what a fresh run writes before its first checkpoint (its config,
/// inputs and an empty checkpoints folder), or nothing.
pub fn holds_only_a_run_start(dir: &Path) -> anyhow::Result<bool> {
    let found = entries(dir)?;
    let empty_checkpoints = entries(&dir.join("checkpoints"))?.is_empty();
    Ok(found
        .iter()
        .all(|n| ["config.json", "run.json", "checkpoints"].contains(&n.as_str()))
        && empty_checkpoints)
}

/// The config and inputs of an existing run (for `--resume`), its label file located on this
/// machine ([`RunInputs::locate_labels`]).
pub fn read_run_dir(dir: &Path) -> anyhow::Result<(TrainConfig, RunInputs)> {
    let cfg = TrainConfig::read(&dir.join("config.json"))?;
    let mut inputs: RunInputs = read_json(&dir.join("run.json"))?;
    inputs.locate_labels()?;
    Ok((cfg, inputs))
}

/// The newest checkpoint of a run that reads and fits the run's networks: `latest.json`, else
/// (missing or damaged) the highest-numbered valid `iter_*.json`. No valid checkpoint is an
/// error naming what was tried: resuming must not start a fresh run over the old files.
pub fn newest_checkpoint(
    dir: &Path,
    obs_dim: usize,
    act_dim: usize,
) -> anyhow::Result<(PathBuf, Checkpoint<Vec<Xorshift>>)> {
    if !dir.is_dir() {
        let policy = dir.parent().unwrap_or(dir);
        anyhow::bail!(
            "--resume: {} holds no checkpoints (a policy picked without --keep-checkpoint keeps \
             its networks only); start a new run from them with --from {} --out NEW",
            policy.display(),
            policy.display()
        );
    }
    let mut candidates = vec![dir.join("latest.json")];
    candidates.extend(numbered_checkpoints(dir)?.into_iter().rev().map(|(_, p)| p));
    let mut problems = Vec::new();
    for path in candidates {
        if !path.exists() {
            problems.push(format!("{}: missing", path.display()));
            continue;
        }
        let ck = match read_json::<Checkpoint<Vec<Xorshift>>>(&path) {
            Ok(ck) => ck,
            Err(e) => {
                problems.push(format!("{e:#}"));
                continue;
            }
        };
        let layout = &ck.learner.layout;
        if layout.obs_dim != obs_dim || layout.act_dim != act_dim {
            problems.push(format!(
                "{}: its networks take {} observations and give {} actions, this run {obs_dim} and {act_dim}",
                path.display(),
                layout.obs_dim,
                layout.act_dim
            ));
            continue;
        }
        if let Err(e) = ck.learner.validate() {
            problems.push(format!("{}: {e}", path.display()));
            continue;
        }
        if path.file_name().is_some_and(|n| n != "latest.json") {
            eprintln!("resume: {} (latest.json was not usable)", path.display());
        }
        return Ok((path, ck));
    }
    anyhow::bail!(
        "--resume: no usable checkpoint in {} ({}); start a new run with --out instead",
        dir.display(),
        problems.join("; ")
    )
}

/// The numbered checkpoints (`iter_NNNNN.json`) in a run's checkpoint folder `dir`, by
/// iteration.
pub fn numbered_checkpoints(dir: &Path) -> anyhow::Result<Vec<(usize, PathBuf)>> {
    let mut found: Vec<(usize, PathBuf)> = std::fs::read_dir(dir)
        .with_context(|| format!("{}: cannot list the run's checkpoints", dir.display()))?
        .filter_map(Result::ok)
        .filter_map(|e| {
            let name = e.file_name().to_str()?.to_string();
            let n = name
                .strip_prefix("iter_")?
                .strip_suffix(".json")?
                .parse()
                .ok()?;
            Some((n, e.path()))
        })
        .collect();
    found.sort();
    Ok(found)
}

/// What [`pick_checkpoint`] picked.
#[derive(Clone, Debug)]
pub struct Picked {
    /// The run directory the checkpoint belongs to.
    pub run: PathBuf,
    /// The run's inputs (its `run.json`).
    pub inputs: RunInputs,
    /// Training iterations done at the checkpoint.
    pub iteration: usize,
    /// Environment steps trained on up to it.
    pub env_steps: u64,
    /// The full checkpoint was kept (`train-grasp --resume` continues from it bit for bit).
    pub kept_checkpoint: bool,
}

/// Makes `out` a policy directory of one checkpoint of a run, so that a chosen iteration (e.g.
/// the one that held most training labels) becomes a policy that `eval --policy out` runs and
/// `train-grasp --from out` starts from: `checkpoint` is `<run>/checkpoints/iter_NNNNN.json` (or
/// `latest.json`); `out` gets the networks as `policy.json` (parameters packed), the run's
/// `config.json` and `run.json`, and `metrics.csv` up to the checkpoint's iteration. With
/// `keep_checkpoint`, the full checkpoint (optimiser state and generators, about three times
/// the networks) goes to `checkpoints/latest.json` instead and `policy.json` names it
/// ([`PolicyInCheckpoint`]: the parameters are stored once), so that `train-grasp --resume out`
/// continues the run bit for bit. Returns the run and the checkpoint's iteration and
/// environment steps. `out` must not hold a policy already.
pub fn pick_checkpoint(
    checkpoint: &Path,
    out: &Path,
    keep_checkpoint: bool,
) -> anyhow::Result<Picked> {
    let run = checkpoint
        .parent()
        .filter(|d| d.ends_with("checkpoints"))
        .and_then(Path::parent)
        .ok_or_else(|| {
            anyhow::anyhow!(
                "{}: expected a checkpoint inside a run's checkpoints/ folder",
                checkpoint.display()
            )
        })?;
    anyhow::ensure!(
        !run.join(crate::run::policy::MOTION_POLICY_FILE).exists(),
        "{}: a learned-ψ run; only grasp-policy runs can be picked from",
        run.display()
    );
    let cfg = TrainConfig::read(&run.join("config.json"))?;
    let inputs: RunInputs = read_json(&run.join("run.json"))?;
    let ck: Checkpoint<serde_json::Value> = read_json(checkpoint)?;
    ck.learner
        .validate()
        .map_err(|e| anyhow::anyhow!("{}: {e}", checkpoint.display()))?;
    anyhow::ensure!(
        !out.join("policy.json").exists(),
        "{}: already holds a policy.json; pick into a new directory",
        out.display()
    );
    let _lock = create_run_dir(out, &cfg, &inputs, ExistingRun::Refuse)?;
    let metrics = run.join("metrics.csv");
    if metrics.exists() {
        std::fs::copy(&metrics, out.join("metrics.csv"))
            .with_context(|| format!("copying {}", metrics.display()))?;
        crate::run::metrics::truncate_csv(&out.join("metrics.csv"), ck.iteration)?;
    }
    if keep_checkpoint {
        write_json_atomic(&out.join("checkpoints/latest.json"), &ck)?;
        let link = PolicyInCheckpoint {
            checkpoint: PathBuf::from("checkpoints/latest.json"),
        };
        write_json_atomic(&out.join("policy.json"), &link)?;
    } else {
        write_json_atomic(&out.join("policy.json"), &ck.policy())?;
        // The run directory's empty checkpoint folder: none is kept.
        std::fs::remove_dir(out.join("checkpoints"))
            .with_context(|| format!("{}: removing the empty checkpoints/", out.display()))?;
    }
    Ok(Picked {
        run: run.to_path_buf(),
        inputs,
        iteration: ck.iteration,
        env_steps: ck.env_steps,
        kept_checkpoint: keep_checkpoint,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A run dir whose `run.json` records labels at `recorded` with the fingerprint of `content`.
    fn run_inputs(recorded: &Path, data: &Path, content: &[u8]) -> RunInputs {
        RunInputs {
            labels: recorded.to_path_buf(),
            object: Some(2),
            data: Some(data.to_path_buf()),
            objects: None,
            command: Vec::new(),
            labels_fingerprint: Some(crate::io::json::fnv1a64(content)),
        }
    }

    /// A run dir at `dir` with `config.json`, `run.json`, a checkpoint after `iteration`
    /// iterations and a `metrics.csv` of `rows` iterations; returns the checkpoint.
    fn write_run(dir: &Path, iteration: usize, rows: usize) -> Checkpoint<Vec<Xorshift>> {
        let cfg = TrainConfig::default();
        create_run_dir(
            dir,
            &cfg,
            &RunInputs::new(None, Some(2), None, None),
            ExistingRun::Refuse,
        )
        .unwrap();
        let mut rng = crate::rng::Rng::new(7);
        let ck = Checkpoint {
            iteration,
            learner: crate::rl::optimizer::LearnerState::new(5, 3, &cfg.ppo, &mut rng),
            normalizer: None,
            rng,
            env_rngs: vec![Xorshift::new(3), Xorshift::new(4)],
            env_steps: 1234,
        };
        write_json_atomic(
            &dir.join(format!("checkpoints/iter_{iteration:05}.json")),
            &ck,
        )
        .unwrap();
        let csv: String = std::iter::once("iteration,total\n".to_string())
            .chain((1..=rows).map(|i| format!("{i},0.5\n")))
            .collect();
        std::fs::write(dir.join("metrics.csv"), csv).unwrap();
        ck
    }

    #[test]
    fn a_picked_checkpoint_is_a_policy_and_with_its_checkpoint_a_run_to_resume() {
        let tmp = tempfile::tempdir().unwrap();
        let run = tmp.path().join("run");
        let ck = write_run(&run, 3, 5);
        let file = run.join("checkpoints/iter_00003.json");
        // Without the checkpoint: the networks only, the same policy.
        let light = tmp.path().join("light");
        assert!(
            !pick_checkpoint(&file, &light, false)
                .unwrap()
                .kept_checkpoint
        );
        let snapshot: crate::rl::checkpoint::PolicySnapshot =
            read_json(&light.join("policy.json")).unwrap();
        assert_eq!(snapshot, ck.policy());
        assert_eq!(
            crate::run::policy::load_policy(&light).unwrap().0,
            ck.policy()
        );
        assert!(!light.join("checkpoints/latest.json").exists());
        let no_resume = format!(
            "{:#}",
            newest_checkpoint(&light.join("checkpoints"), 5, 3).unwrap_err()
        );
        assert!(no_resume.contains("--from"), "{no_resume}");

        let out = tmp.path().join("picked");
        let picked = pick_checkpoint(&file, &out, true).unwrap();
        assert_eq!((picked.iteration, picked.env_steps), (3, 1234));
        assert_eq!(picked.run, run);

        let (policy, _) = crate::run::policy::load_policy(&out).unwrap();
        assert_eq!(policy, ck.policy());
        let link: PolicyInCheckpoint = read_json(&out.join("policy.json")).unwrap();
        assert_eq!(link.checkpoint, Path::new("checkpoints/latest.json"));
        let kept: Checkpoint<Vec<Xorshift>> =
            read_json(&out.join("checkpoints/latest.json")).unwrap();
        assert_eq!(kept, ck);
        let (_, resumed) = newest_checkpoint(&out.join("checkpoints"), 5, 3).unwrap();
        assert_eq!(resumed, ck);
        let metrics = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
        assert_eq!(metrics, "iteration,total\n1,0.5\n2,0.5\n3,0.5\n");
        let inputs: RunInputs = read_json(&out.join("run.json")).unwrap();
        assert_eq!(inputs.object, Some(2));
        TrainConfig::read(&out.join("config.json")).unwrap();

        let again = format!("{:#}", pick_checkpoint(&file, &out, true).unwrap_err());
        assert!(again.contains("already holds a policy.json"), "{again}");
        let loose = tmp.path().join("iter_00003.json");
        std::fs::copy(&file, &loose).unwrap();
        let err = format!(
            "{:#}",
            pick_checkpoint(&loose, &tmp.path().join("x"), false).unwrap_err()
        );
        assert!(err.contains("inside a run's checkpoints/ folder"), "{err}");
    }

    #[test]
    fn a_moved_run_finds_its_labels_by_name_and_only_with_the_same_content() {
        let tmp = tempfile::tempdir().unwrap();
        let data = tmp.path().join("data");
        std::fs::create_dir_all(data.join("labels")).unwrap();
        let here = data.join("labels/train_labels.npz");
        std::fs::write(&here, b"the labels").unwrap();
        let gone = Path::new("/elsewhere/shared/data/labels/train_labels.npz");

        let mut moved = run_inputs(gone, &data, b"the labels");
        moved.locate_labels().unwrap();
        assert_eq!(moved.labels, here);
        assert!(moved.same_labels(&run_inputs(gone, &data, b"the labels")));
        assert!(!moved.same_labels(&run_inputs(gone, &data, b"other labels")));

        let mut changed = run_inputs(gone, &data, b"other labels");
        let err = format!("{:#}", changed.locate_labels().unwrap_err());
        assert!(
            err.contains("not the label file the run started with"),
            "{err}"
        );
        let mut missing = run_inputs(Path::new("/elsewhere/none.npz"), &data, b"x");
        let err = format!("{:#}", missing.locate_labels().unwrap_err());
        assert!(
            err.contains("/elsewhere/none.npz") && err.contains("not on this machine"),
            "{err}"
        );
    }
}
