//! A training run's directory: `config.json` (the resolved [`TrainConfig`]), `run.json` (its
//! inputs, [`RunInputs`]), `checkpoints/` (`iter_NNNNN.json` and `latest.json`), `policy.json`
//! (or [`MOTION_POLICY_FILE`](crate::run::policy::MOTION_POLICY_FILE) for a
//! learned ψ), `metrics.csv` and `events/` (TensorBoard).

use crate::rl::checkpoint::{read_json, write_json_atomic, Checkpoint};
use crate::rng::Xorshift;
use crate::run::config::TrainConfig;
use crate::run::labels::DEMO_LABELS;
use anyhow::Context;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// What the run dir's `run.json` records about its inputs (paths absolute, so that `--resume`
/// works from any working directory).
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
}

impl RunInputs {
    /// The inputs of a new run: `labels` (default: the demo labels), `object`, `data`, made
    /// absolute, and this process's command line.
    pub fn new(labels: Option<&Path>, object: Option<u32>, data: Option<&Path>) -> Self {
        let absolute = |p: &Path| std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf());
        Self {
            labels: absolute(labels.unwrap_or(Path::new(DEMO_LABELS))),
            object,
            data: data.map(absolute),
            objects: None,
            command: std::env::args().collect(),
        }
    }
}

/// The default directory of a new run: `runs/grasp-<seconds since epoch>`.
pub fn default_run_dir() -> PathBuf {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    PathBuf::from(format!("runs/grasp-{secs}"))
}

/// Creates the directory of a new run and writes its `config.json` and `run.json`.
pub fn create_run_dir(dir: &Path, cfg: &TrainConfig, inputs: &RunInputs) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir.join("checkpoints"))
        .with_context(|| format!("creating {}", dir.display()))?;
    write_json_atomic(&dir.join("config.json"), cfg)?;
    write_json_atomic(&dir.join("run.json"), inputs)?;
    Ok(())
}

/// The config and inputs of an existing run (for `--resume`).
pub fn read_run_dir(dir: &Path) -> anyhow::Result<(TrainConfig, RunInputs)> {
    let cfg = TrainConfig::read(&dir.join("config.json"))?;
    let inputs: RunInputs = read_json(&dir.join("run.json"))?;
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
    let mut candidates = vec![dir.join("latest.json")];
    let mut numbered: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("{}: cannot list the run's checkpoints", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("iter_") && n.ends_with(".json"))
        })
        .collect();
    numbered.sort();
    candidates.extend(numbered.into_iter().rev());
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
