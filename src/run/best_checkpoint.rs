//! Choosing a run's checkpoint by the stability test: every numbered checkpoint of a run
//! (`checkpoints/iter_NNNNN.json`) evaluated on the run's own training labels, and optionally
//! on a test label file, and the one that held most training labels picked (the later one on
//! ties). How the zoo's entries are chosen.

use crate::io::atomic::write_atomic;
use crate::io::json::read_json;
use crate::run::config::TrainConfig;
use crate::run::evaluate::{stability_test, EvalInputs, StabilityRequest};
use crate::run::labels::load_labels;
use crate::run::run_dir::{numbered_checkpoints, RunInputs};
use std::path::{Path, PathBuf};

/// One checkpoint's stability-test success.
#[derive(Clone, Debug, PartialEq)]
pub struct CheckpointScore {
    /// Training iterations done at the checkpoint.
    pub iteration: usize,
    /// The checkpoint file.
    pub path: PathBuf,
    /// Environment steps trained on up to the checkpoint.
    pub env_steps: u64,
    /// Share of the run's training labels held (0–1).
    pub train_success: f64,
    /// Share of the test labels held (0–1), when a test file was given.
    pub test_success: Option<f64>,
}

/// Evaluates every numbered checkpoint of the run in `run` with the stability test on the
/// run's training labels (its `run.json`: file and object) and, with `test_labels`, on that
/// file's labels of the same object; `threads` environment threads. `progress(i, n)` is called
/// before checkpoint `i` of `n`.
pub fn score_checkpoints(
    run: &Path,
    test_labels: Option<&Path>,
    threads: usize,
    progress: &mut dyn FnMut(usize, usize),
) -> anyhow::Result<Vec<CheckpointScore>> {
    let mut inputs: RunInputs = read_json(&run.join("run.json"))?;
    inputs.locate_labels()?;
    let cfg = TrainConfig::read(&run.join("config.json"))?;
    let labels = load_labels(&inputs.labels, inputs.object, inputs.objects.as_deref())?;
    let steps_per_iteration = (labels.len() * cfg.envs_per_label * cfg.task.episode_steps()) as u64;
    // The meshes' directory, as `eval` finds it when the run recorded none.
    let data = inputs.data.clone().or_else(crate::data::default_data_dir);
    let checkpoints = numbered_checkpoints(&run.join("checkpoints"))?;
    anyhow::ensure!(
        !checkpoints.is_empty(),
        "{}: no numbered checkpoints (checkpoints/iter_NNNNN.json) to choose from",
        run.display()
    );
    let success = |policy: &Path, labels: &Path| -> anyhow::Result<f64> {
        let request = StabilityRequest {
            inputs: EvalInputs {
                policy: policy.to_path_buf(),
                labels: labels.to_path_buf(),
                data: data.clone(),
                object: inputs.object,
                label: None,
                objects: inputs.objects.clone(),
                sets: Vec::new(),
                threads,
                batch: usize::MAX,
                shard: None,
            },
            hand_meshes: None,
            penetration_resolution_mm: 5.0,
            record: false,
        };
        Ok(stability_test(&request, &mut |_, _, _| {})?.0.total.success)
    };
    let mut scores = Vec::new();
    for (i, (iteration, path)) in checkpoints.iter().enumerate() {
        progress(i, checkpoints.len());
        scores.push(CheckpointScore {
            iteration: *iteration,
            path: path.clone(),
            env_steps: *iteration as u64 * steps_per_iteration,
            train_success: success(path, &inputs.labels)?,
            test_success: test_labels.map(|t| success(path, t)).transpose()?,
        });
    }
    Ok(scores)
}

/// The checkpoint that held most training labels, the later one on ties (`None` for no
/// scores).
pub fn best(scores: &[CheckpointScore]) -> Option<&CheckpointScore> {
    // `max_by` returns the last of equal maxima: the later checkpoint.
    scores
        .iter()
        .max_by(|a, b| a.train_success.total_cmp(&b.train_success))
}

/// Writes `scores` as CSV (`iteration,env_steps,train_success,test_success`; `nan` without a
/// test file).
pub fn write_scores_csv(path: &Path, scores: &[CheckpointScore]) -> anyhow::Result<()> {
    let mut text = String::from("iteration,env_steps,train_success,test_success\n");
    for s in scores {
        text += &format!(
            "{},{},{:.3},{}\n",
            s.iteration,
            s.env_steps,
            s.train_success,
            s.test_success
                .map_or("nan".to_string(), |t| format!("{t:.3}"))
        );
    }
    write_atomic(path, text.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn score(iteration: usize, train: f64) -> CheckpointScore {
        CheckpointScore {
            iteration,
            path: PathBuf::from(format!("iter_{iteration:05}.json")),
            env_steps: 0,
            train_success: train,
            test_success: None,
        }
    }

    #[test]
    fn best_takes_the_most_held_and_the_later_on_ties() {
        let scores = [
            score(5, 0.2),
            score(10, 0.4),
            score(15, 0.3),
            score(20, 0.4),
        ];
        assert_eq!(best(&scores).unwrap().iteration, 20);
        let scores = [score(5, 0.5), score(10, 0.4)];
        assert_eq!(best(&scores).unwrap().iteration, 5);
        assert!(best(&[]).is_none());
    }
}
