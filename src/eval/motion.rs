//! Motion evaluation (paper table 3): grasp phase, then the motion phase toward a target object
//! pose; at the end the object must still be held, and its pose error is measured: MPE (m,
//! position) and the geodesic distance of the orientations (rad, the angle of R_targetᵀ·R).

use crate::data::episode::EpisodeRecord;
use crate::env::driver::{run_episodes, wrist_takes_over, Agent};
use crate::env::grasp_env::{Episode, Start};
use crate::env::vec_env::{VecEnv, VecStep};
use crate::eval::runner::{new_records, record_step, Controller};
use crate::rl::checkpoint::PolicySnapshot;
use nalgebra::Isometry3;

/// ψ steps of the reference's motion evaluation (`runner_motion.py:182`: 60 + 135 + 50 steps,
/// ψ from step 61).
pub const MOTION_EVAL_STEPS: usize = 184;

/// Outcome of one (label, target) episode.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MotionResult {
    /// Label index in its file.
    pub label: usize,
    /// Object id.
    pub object: u32,
    /// Target index in its file.
    pub target: usize,
    /// The object is still held at the end: touched by a hand link and off the table.
    pub success: bool,
    /// Mean position error at the end (m).
    #[serde(deserialize_with = "crate::io::json::f64_or_nan")]
    pub mpe_m: f64,
    /// Geodesic orientation error at the end (rad).
    #[serde(deserialize_with = "crate::io::json::f64_or_nan")]
    pub geodesic_rad: f64,
}

/// Totals over motion results.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MotionTotals {
    /// Fraction held at the end.
    #[serde(deserialize_with = "crate::io::json::f64_or_nan")]
    pub success: f64,
    /// Mean MPE (m).
    #[serde(deserialize_with = "crate::io::json::f64_or_nan")]
    pub mpe_m: f64,
    /// Mean geodesic distance (rad).
    #[serde(deserialize_with = "crate::io::json::f64_or_nan")]
    pub geodesic_rad: f64,
    /// Episodes.
    pub n_episodes: usize,
}

impl MotionTotals {
    /// Aggregates results (means over all episodes, held or not).
    pub fn of(results: &[MotionResult]) -> Self {
        let n = results.len();
        if n == 0 {
            return Self::default();
        }
        let nf = n as f64;
        Self {
            success: results.iter().filter(|r| r.success).count() as f64 / nf,
            mpe_m: results.iter().map(|r| r.mpe_m).sum::<f64>() / nf,
            geodesic_rad: results.iter().map(|r| r.geodesic_rad).sum::<f64>() / nf,
            n_episodes: n,
        }
    }
}

/// Runs `grasp_steps` of grasp phase (the controller acting, deterministic), then
/// `motion_steps` of motion toward `targets[i]` for environment i; `label_of(i)` and
/// `target_of(i)` name the label and target. With `freeze_fingers` the fingers are held by PD
/// at their pose at the switch ("static grasp"). With `wrist_policy` (learned ψ), that
/// policy's 6 actions replace the controller's wrist actions in the motion phase. The targets
/// are part of the episode from its reset, so controllers that observe them (Flat-RL) see them
/// from the first step. With `record`, every control step of every episode is recorded.
#[allow(clippy::too_many_arguments)]
pub fn motion_episodes(
    venv: &mut VecEnv,
    controller: &Controller,
    wrist_policy: Option<&PolicySnapshot>,
    targets: &[Isometry3<f64>],
    grasp_steps: usize,
    motion_steps: usize,
    freeze_fingers: bool,
    label_of: impl Fn(usize) -> usize,
    target_of: impl Fn(usize) -> usize,
    record: bool,
) -> anyhow::Result<(Vec<MotionResult>, Vec<EpisodeRecord>)> {
    anyhow::ensure!(
        targets.len() == venv.len(),
        "{} motion targets for {} environments",
        targets.len(),
        venv.len()
    );
    let mut agent = MotionAgent {
        controller,
        wrist_policy,
        label_of: &label_of,
        records: record.then(Vec::new),
    };
    run_episodes(
        venv,
        Start::Approach { noise: false },
        |i| Episode::Motion {
            grasp_steps,
            motion_steps,
            freeze_fingers,
            target: targets[i],
        },
        &mut agent,
    )?;
    let results = venv
        .envs()
        .iter()
        .enumerate()
        .map(|(i, e)| {
            let (mpe_m, geodesic_rad) = e.motion_error();
            let contacts = e.world().contacts();
            MotionResult {
                label: label_of(i),
                object: e.label().object.id,
                target: target_of(i),
                success: contacts.touching.iter().any(|&t| t) && !contacts.object_touches_table,
                mpe_m,
                geodesic_rad,
            }
        })
        .collect();
    Ok((results, agent.records.unwrap_or_default()))
}

/// A motion episode's agent: the controller, a learned ψ taking over the wrist in the motion
/// phase, and the recorder.
struct MotionAgent<'a, L> {
    controller: &'a Controller<'a>,
    wrist_policy: Option<&'a PolicySnapshot>,
    label_of: &'a L,
    records: Option<Vec<EpisodeRecord>>,
}

impl<L: Fn(usize) -> usize> Agent for MotionAgent<'_, L> {
    fn started(&mut self, venv: &VecEnv) {
        if let Some(r) = &mut self.records {
            *r = new_records(venv, self.label_of);
            record_step(venv, r);
        }
    }

    fn act(&mut self, venv: &VecEnv, observations: &[f32], k: usize) -> Vec<f32> {
        let mut a = self.controller.act(venv, observations);
        if let Some(wrist) = self.wrist_policy {
            wrist_takes_over(venv, k, &mut a, |obs| wrist.act_mean(obs, venv.len()));
        }
        a
    }

    fn stepped(&mut self, venv: &VecEnv, _outcome: &VecStep, _k: usize) {
        if let Some(r) = &mut self.records {
            record_step(venv, r);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn motion_totals_are_means_over_episodes() {
        let totals = MotionTotals::of(&[
            MotionResult {
                label: 0,
                object: 1,
                target: 0,
                success: true,
                mpe_m: 0.1,
                geodesic_rad: 0.2,
            },
            MotionResult {
                label: 1,
                object: 1,
                target: 1,
                success: false,
                mpe_m: 0.3,
                geodesic_rad: 0.4,
            },
        ]);
        assert_eq!(totals.success, 0.5);
        assert!((totals.mpe_m - 0.2).abs() < 1e-12 && (totals.geodesic_rad - 0.3).abs() < 1e-12);
    }
}
