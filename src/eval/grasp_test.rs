//! The grasp stability test of the paper (section 4.2.1) as the reference's `dgrasp_test` codes
//! it (christsa/dgrasp, `raisimGymTorch/raisimGymTorch/env/envs/dgrasp_test/runner.py` and
//! `Environment.hpp`): the grasp phase with the policy acting, then test mode — the table box
//! lowered so that its top is at 0.25 m, wrist targets frozen with translation gain 500 and a
//! 10 × mass upward feed-forward — while the finger policy keeps acting. A label succeeds if,
//! in every observed step of the 5 s window, the object neither touches the lowered table box
//! nor is below z = 0.1; SimDist is its mean displacement per control step until just before
//! the slip.

use crate::io::json::f64_or_nan;
use serde::{Deserialize, Serialize};

pub use crate::env::grasp_env::FALL_HEIGHT;

/// Name and version of the protocol, written into every evaluation JSON.
pub const PROTOCOL: &str = "dgrasp_test-v1";

/// The stability test's schedule, derived from the task's step counts as `runner.py` does.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct StabilityProtocol {
    /// Control steps before the switch to test mode. `runner.py:306` switches when
    /// `step > grasp_steps`, so the policy acts `pre_grasp_steps + 1` steps with the table up.
    pub grasp_steps: usize,
    /// Control steps in test mode: the rest of `pre_grasp_steps + trail_steps`
    /// (`runner.py:179`), i.e. `trail_steps − 1`.
    pub test_steps: usize,
    /// Scored window in observations: `int(5 / (int(control_dt / sim_dt) · sim_dt))`
    /// (`runner.py:330-334`; 173 at 13 × 2.22 ms). The runner observes the state after each
    /// test step but the last (`runner.py:312`: from `step > grasp_steps + 1`), so at most
    /// `test_steps − 1` observations exist.
    pub window: usize,
}

impl StabilityProtocol {
    /// The schedule for `pre_grasp_steps` and `trail_steps` control steps of `substeps`
    /// physics steps of `dt` seconds; refuses a schedule that leaves no observed test step.
    pub fn new(
        pre_grasp_steps: usize,
        trail_steps: usize,
        dt: f64,
        substeps: usize,
    ) -> anyhow::Result<Self> {
        anyhow::ensure!(
            trail_steps >= 3,
            "task.trail_steps: the stability test needs at least 3 (one test step is observed \
             after the switch, which takes one), got {trail_steps}"
        );
        let control_dt = dt * substeps as f64;
        anyhow::ensure!(
            control_dt > 0.0 && control_dt.is_finite(),
            "sim.dt × sim.substeps: expected a positive control step, got {control_dt}"
        );
        Ok(Self {
            grasp_steps: pre_grasp_steps + 1,
            test_steps: trail_steps - 1,
            window: (5.0 / control_dt) as usize,
        })
    }

    /// Observations the score reads: the window, or every observation of the test when they
    /// run out first. The reference's own schedule is the second case: 133 observations of a
    /// window of 173 (`runner.py:179, 312, 330-334`), so its "5 s" hold scores 3.84 s.
    pub fn scored_observations(&self) -> usize {
        self.window.min(self.test_steps.saturating_sub(1))
    }

    /// The same test window after a GT+PD settle of `settle_steps` instead of a grasp phase.
    pub fn with_grasp_steps(self, settle_steps: usize) -> Self {
        Self {
            grasp_steps: settle_steps,
            ..self
        }
    }
}

/// Per-label result of the stability test.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GraspTestResult {
    /// Label index in its file.
    pub label: usize,
    /// Object id.
    pub object: u32,
    /// No slip in any observation of the window.
    pub success: bool,
    /// SimDist: mean object displacement per control step (mm) over the observations before
    /// the slip (`runner.py:349-353`).
    #[serde(deserialize_with = "f64_or_nan")]
    pub sim_dist_mm: f64,
    /// Achieved / target contacts at the end of the grasp phase.
    #[serde(deserialize_with = "f64_or_nan")]
    pub contact_ratio: f64,
    /// Observed test steps before the first slip (all observations when none).
    pub held_steps: usize,
    /// Interpenetration at the end of the grasp phase (cm³): the literature's surface-voxel
    /// measure (`eval::interpenetration`), the paper's table 1.
    #[serde(deserialize_with = "f64_or_nan")]
    pub interpenetration_cm3: f64,
    /// Hand volume inside the solid object at the end of the grasp phase (cm³).
    #[serde(deserialize_with = "f64_or_nan")]
    pub intersection_volume_cm3: f64,
    /// GT+PD and GT+IK: the surface-voxel measure at the label pose itself, before any
    /// simulation step (cm³; NaN for a policy).
    #[serde(deserialize_with = "f64_or_nan")]
    pub label_interpenetration_cm3: f64,
    /// GT+PD and GT+IK: the intersection volume at the label pose (cm³; NaN for a policy).
    #[serde(deserialize_with = "f64_or_nan")]
    pub label_intersection_volume_cm3: f64,
}

/// What the runner records of one label during the test: per observed step the object's
/// displacement since the previous observation (m) and the slip flag (`runner.py:312-316`).
#[derive(Clone, Debug, Default)]
pub struct SlipTracker {
    last_position: [f64; 3],
    displacement: Vec<f64>,
    slipped: Vec<bool>,
}

impl SlipTracker {
    /// Starts at the object position (world, m) at the switch to test mode
    /// (`runner.py:307`, `obj_pos_fixed`).
    pub fn start(position: [f64; 3]) -> Self {
        Self {
            last_position: position,
            ..Self::default()
        }
    }

    /// Folds in one observation: the object position after a test step and whether the object
    /// touches the lowered table box. The slip flag is the reference's `obj_table_contact`: that
    /// contact, or the object below [`FALL_HEIGHT`] (`Environment.hpp:703-729`).
    pub fn observe(&mut self, position: [f64; 3], touches_table: bool) {
        let d = (0..3)
            .map(|k| (position[k] - self.last_position[k]).powi(2))
            .sum::<f64>()
            .sqrt();
        self.displacement.push(d);
        self.slipped
            .push(crate::env::grasp_env::slipped(position[2], touches_table));
        self.last_position = position;
    }

    /// Scores the observations with the reference's rules (`runner.py:343-353`): success when
    /// no slip is among the first `window`; SimDist the mean displacement over
    /// `disp[:clip(first_slip − 1, 1, window)]` after a slip anywhere, else over
    /// `disp[:window]`. The mean of no observation is NaN, as numpy's.
    pub fn score(&self, window: usize) -> SlipScore {
        let first_slip = self.slipped.iter().position(|&s| s);
        let in_window = window.min(self.slipped.len());
        let success = !self.slipped[..in_window].iter().any(|&s| s);
        let n = match first_slip {
            Some(j) => (j.saturating_sub(1)).clamp(1, window.max(1)),
            None => window,
        }
        .min(self.displacement.len());
        let sim_dist_mm = self.displacement[..n].iter().sum::<f64>() / n as f64 * 1e3;
        SlipScore {
            success,
            sim_dist_mm,
            held_steps: first_slip.unwrap_or(self.slipped.len()),
        }
    }
}

/// A label's score under the protocol.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SlipScore {
    /// No slip in the window.
    pub success: bool,
    /// SimDist (mm per control step).
    pub sim_dist_mm: f64,
    /// Observations before the first slip (all of them when none).
    pub held_steps: usize,
}

/// Totals over labels.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct GraspTestTotals {
    /// Success rate.
    #[serde(deserialize_with = "f64_or_nan")]
    pub success: f64,
    /// Mean SimDist (mm).
    #[serde(deserialize_with = "f64_or_nan")]
    pub sim_dist_mm: f64,
    /// Std of SimDist (mm).
    #[serde(deserialize_with = "f64_or_nan")]
    pub sim_dist_std_mm: f64,
    /// Mean contact ratio.
    #[serde(deserialize_with = "f64_or_nan")]
    pub contact_ratio: f64,
    /// Mean surface-voxel interpenetration at the end of the grasp phase (cm³).
    #[serde(deserialize_with = "f64_or_nan")]
    pub interpenetration_cm3: f64,
    /// Mean intersection volume at the end of the grasp phase (cm³).
    #[serde(deserialize_with = "f64_or_nan")]
    pub intersection_volume_cm3: f64,
    /// GT+PD / GT+IK: mean surface-voxel interpenetration at the label pose (cm³).
    #[serde(deserialize_with = "f64_or_nan")]
    pub label_interpenetration_cm3: f64,
    /// GT+PD / GT+IK: mean intersection volume at the label pose (cm³).
    #[serde(deserialize_with = "f64_or_nan")]
    pub label_intersection_volume_cm3: f64,
    /// Labels.
    pub n_labels: usize,
}

impl GraspTestTotals {
    /// Aggregates results.
    pub fn of(results: &[GraspTestResult]) -> Self {
        let n = results.len();
        if n == 0 {
            return Self::default();
        }
        let nf = n as f64;
        let mean_of = |f: fn(&GraspTestResult) -> f64| results.iter().map(f).sum::<f64>() / nf;
        let mean = mean_of(|r| r.sim_dist_mm);
        Self {
            success: results.iter().filter(|r| r.success).count() as f64 / nf,
            sim_dist_mm: mean,
            sim_dist_std_mm: (results
                .iter()
                .map(|r| (r.sim_dist_mm - mean).powi(2))
                .sum::<f64>()
                / nf)
                .sqrt(),
            contact_ratio: mean_of(|r| r.contact_ratio),
            interpenetration_cm3: mean_of(|r| r.interpenetration_cm3),
            intersection_volume_cm3: mean_of(|r| r.intersection_volume_cm3),
            label_interpenetration_cm3: mean_of(|r| r.label_interpenetration_cm3),
            label_intersection_volume_cm3: mean_of(|r| r.label_intersection_volume_cm3),
            n_labels: n,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_schedule_is_the_reference_runners() {
        // 60 + 135 steps at 13 × 2.22 ms: switch after 61 steps, 134 test steps,
        // window int(5 / 0.02886) = 173.
        let p = StabilityProtocol::new(60, 135, 0.00222, 13).unwrap();
        assert_eq!((p.grasp_steps, p.test_steps, p.window), (61, 134, 173));
        assert_eq!(p.with_grasp_steps(10).grasp_steps, 10);
        assert!(StabilityProtocol::new(60, 2, 0.00222, 13).is_err());
        assert!(StabilityProtocol::new(60, 135, -1.0, 13).is_err());
    }

    #[test]
    fn sim_dist_of_a_known_trajectory_follows_the_runner() {
        // Start at z 0.5; then 1 mm, 2 mm, 3 mm down per step, then below 0.1 (slip at
        // observation 3), then still.
        let mut t = SlipTracker::start([0.0, 0.0, 0.5]);
        for z in [0.499, 0.497, 0.494, 0.05, 0.05] {
            t.observe([0.0, 0.0, z], false);
        }
        let s = t.score(173);
        assert!(!s.success);
        assert_eq!(s.held_steps, 3);
        // first slip index 3 → disp[:clip(2, 1, 173)] = mean(1 mm, 2 mm) = 1.5 mm.
        assert!((s.sim_dist_mm - 1.5).abs() < 1e-9, "{}", s.sim_dist_mm);

        // A slip at the first or second observation scores disp[:1].
        let mut early = SlipTracker::start([0.0, 0.0, 0.5]);
        early.observe([0.0, 0.004, 0.5], false);
        early.observe([0.0, 0.004, 0.5], true);
        let s = early.score(173);
        assert!(!s.success && s.held_steps == 1);
        assert!((s.sim_dist_mm - 4.0).abs() < 1e-9);

        // Held: the mean over every observation; a slip after the window fails nothing but
        // bounds SimDist.
        let mut held = SlipTracker::start([0.1, 0.2, 0.6]);
        for k in 1..=4 {
            held.observe([0.1 + 0.001 * k as f64, 0.2, 0.6], false);
        }
        let s = held.score(173);
        assert!(s.success && s.held_steps == 4);
        assert!((s.sim_dist_mm - 1.0).abs() < 1e-9);
        held.observe([0.1, 0.2, 0.6], true);
        let s = held.score(4);
        assert!(s.success, "the slip is after the window");
        // first slip at index 4 → disp[:clip(3, 1, 4)] = 1 mm each.
        assert!((s.sim_dist_mm - 1.0).abs() < 1e-9);
    }

    #[test]
    fn totals_average_labels_with_the_population_std() {
        let r = |label, success, sim_dist_mm| GraspTestResult {
            label,
            object: 1,
            success,
            sim_dist_mm,
            contact_ratio: 1.0,
            held_steps: 0,
            interpenetration_cm3: 0.0,
            intersection_volume_cm3: 0.0,
            label_interpenetration_cm3: f64::NAN,
            label_intersection_volume_cm3: f64::NAN,
        };
        let t = GraspTestTotals::of(&[r(0, true, 1.0), r(1, false, 3.0)]);
        assert_eq!(t.success, 0.5);
        assert_eq!(t.sim_dist_mm, 2.0);
        // numpy's std (ddof 0), as runner.py:357.
        assert_eq!(t.sim_dist_std_mm, 1.0);
    }
}
