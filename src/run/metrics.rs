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
        let new = !path.exists() || std::fs::metadata(path)?.len() == 0;
        let mut f = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .with_context(|| format!("opening {}", path.display()))?;
        if new {
            writeln!(f, "{}", obj.keys().cloned().collect::<Vec<_>>().join(","))?;
        }
        let row: Vec<String> = obj
            .values()
            .map(|x| match x.as_f64() {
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
