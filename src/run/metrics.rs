//! Per-iteration training metrics: one row of the run's `metrics.csv` and the same values as
//! TensorBoard scalars.

use crate::env::reward::RewardTerms;
use crate::rl::ppo::UpdateStats;
use anyhow::Context;
use serde::Serialize;
use std::io::Write;
use std::path::Path;

/// What one PPO iteration measured. The CSV columns and TensorBoard tags are the field names
/// (the reward terms' names without prefix), in alphabetical order.
#[derive(Clone, Debug, Default, Serialize)]
pub struct IterationMetrics {
    /// Iterations completed, this one included.
    pub iteration: usize,
    /// Environment steps taken so far.
    pub env_steps: u64,
    /// Mean reward per environment step of the learner's reward (the motion reward for a
    /// learned ψ, else the grasp reward).
    pub mean_reward: f64,
    /// The grasp reward's terms and total, each a mean per environment step.
    #[serde(flatten)]
    pub terms: RewardTerms,
    /// Mean fraction of target contacts achieved at the last grasp-phase step.
    pub contact_ratio_end_of_grasp: f64,
    /// The PPO update's statistics (losses, KL, gradient norm, learning rate, mean σ).
    #[serde(flatten)]
    pub update: UpdateStats,
    /// Environment steps per second of wall clock while collecting.
    pub env_steps_per_s: f64,
    /// Wall-clock seconds of the PPO update.
    pub update_s: f64,
    /// Episodes reset because the simulation became non-finite, this iteration.
    pub nan_resets: usize,
    /// Stability-test success on the training labels (NaN when not run this iteration).
    pub test_success: f64,
    /// Mean object position error to the motion target at the episode's end (m; NaN without
    /// a motion phase).
    pub motion_mpe_m: f64,
    /// Mean geodesic orientation error to the motion target at the episode's end (rad).
    pub motion_geodesic_rad: f64,
}

impl IterationMetrics {
    /// Every numeric field but the iteration, by name (TensorBoard scalars).
    pub fn scalars(&self) -> Vec<(String, f64)> {
        let v = serde_json::to_value(self).expect("metrics serialise");
        v.as_object()
            .expect("struct")
            .iter()
            .filter(|(k, _)| k.as_str() != "iteration")
            .filter_map(|(k, x)| x.as_f64().map(|f| (k.clone(), f)))
            .collect()
    }

    /// Appends this row to the CSV file `path` (writing the header first into a new file);
    /// NaN is written `nan`.
    pub fn append_csv(&self, path: &Path) -> anyhow::Result<()> {
        let v = serde_json::to_value(self)?;
        let obj = v.as_object().expect("struct");
        let existing = match std::fs::read_to_string(path) {
            Ok(text) => text.lines().next().map(str::to_string),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
            Err(e) => return Err(e).with_context(|| format!("reading {}", path.display())),
        };
        // A run resumed by a newer binary keeps its file's columns: values of columns it lacks
        // are left out, columns this version no longer writes are `nan`.
        let columns: Vec<String> = match &existing {
            Some(header) if !header.is_empty() => header.split(',').map(str::to_string).collect(),
            _ => obj.keys().cloned().collect(),
        };
        let mut f = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .with_context(|| format!("opening {}", path.display()))?;
        if existing.as_deref().is_none_or(str::is_empty) {
            writeln!(f, "{}", columns.join(","))?;
        }
        let row: Vec<String> = columns
            .iter()
            .map(|c| match obj.get(c).and_then(|x| x.as_f64()) {
                Some(f) => format!("{f}"),
                None => "nan".into(),
            })
            .collect();
        writeln!(f, "{}", row.join(","))?;
        Ok(())
    }
}

/// Keeps the header and the rows of the first `iterations` iterations of the CSV file `path`
/// (a resumed run rewrites what came after its checkpoint).
pub fn truncate_csv(path: &Path, iterations: usize) -> anyhow::Result<()> {
    if !path.exists() {
        return Ok(());
    }
    let text = std::fs::read_to_string(path)?;
    let kept: Vec<&str> = text.lines().take(iterations + 1).collect();
    std::fs::write(
        path,
        kept.join("\n") + if kept.is_empty() { "" } else { "\n" },
    )?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_row_follows_the_columns_of_the_file_it_is_appended_to() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("metrics.csv");
        let m = IterationMetrics {
            iteration: 3,
            env_steps: 42,
            ..Default::default()
        };
        m.append_csv(&path).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
        assert!(header.contains(&"hold") && header.contains(&"env_steps"));
        // A file written by an older version: no `hold`, and a column this one lacks.
        std::fs::write(&path, "iteration,gone,env_steps\n1,7,10\n").unwrap();
        m.append_csv(&path).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert_eq!(text, "iteration,gone,env_steps\n1,7,10\n3,nan,42\n");
    }
}
