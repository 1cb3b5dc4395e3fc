//! The grasp stability test of the paper (section 4.2.1) and the reference's `dgrasp_test`:
//! the grasp phase with the policy acting, then test mode — table lowered out of reach, wrist
//! targets frozen with translation gain 500 and a 10 × mass upward feed-forward — while the
//! finger policy keeps acting. A label succeeds if during the test window the object never
//! touches the table and stays above z = 0.1.

use serde::Serialize;

/// Height (m) the object must stay above during the test window.
pub const FALL_HEIGHT: f64 = 0.1;

/// Per-label result of the stability test.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GraspTestResult {
    /// Label index in its file.
    pub label: usize,
    /// Object id.
    pub object: u32,
    /// Held through the whole window.
    pub success: bool,
    /// SimDist: mean object displacement per control step over the window until the fall (mm).
    pub sim_dist_mm: f64,
    /// Achieved / target contacts at the end of the grasp phase.
    pub contact_ratio: f64,
    /// Test-window control steps before the object fell (all of them on success).
    pub held_steps: usize,
    /// Hand volume inside the object at the end of the grasp phase (cm³).
    pub interpenetration_cm3: f64,
}

/// Contact ratio: achieved target contacts / target contacts (0 when the label has none).
/// `target` and `touching` are per contact link.
pub fn contact_ratio(target: &[bool], touching: &[bool]) -> f64 {
    let n = target.iter().filter(|&&t| t).count();
    if n == 0 {
        return 0.0;
    }
    let hit = target
        .iter()
        .zip(touching)
        .filter(|(t, c)| **t && **c)
        .count();
    hit as f64 / n as f64
}

/// Tracks one label through the test window.
#[derive(Clone, Debug, Default)]
pub struct FallTracker {
    last_position: Option<[f64; 3]>,
    travelled: f64,
    steps: usize,
    fallen: bool,
}

impl FallTracker {
    /// Folds in the object position after one test-window step and whether the object touches
    /// the (lowered) table; displacement stops accumulating once the object has fallen.
    pub fn observe(&mut self, position: [f64; 3], touches_table: bool) {
        if self.fallen {
            return;
        }
        if position[2] < FALL_HEIGHT || touches_table {
            // The fall step itself is not part of the held window.
            self.fallen = true;
            return;
        }
        if let Some(p) = self.last_position {
            let d: f64 = (0..3)
                .map(|k| (position[k] - p[k]).powi(2))
                .sum::<f64>()
                .sqrt();
            self.travelled += d;
        }
        self.last_position = Some(position);
        self.steps += 1;
    }

    /// Whether the object fell (or touched the table).
    pub fn fallen(&self) -> bool {
        self.fallen
    }

    /// Steps held.
    pub fn held_steps(&self) -> usize {
        self.steps
    }

    /// SimDist (mm): displacement per control step while held (the reference averages the
    /// per-step displacement until the fall).
    pub fn sim_dist_mm(&self) -> f64 {
        if self.steps == 0 {
            0.0
        } else {
            self.travelled / self.steps as f64 * 1e3
        }
    }
}

/// Totals over labels.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct GraspTestTotals {
    /// Success rate.
    pub success: f64,
    /// Mean SimDist (mm).
    pub sim_dist_mm: f64,
    /// Std of SimDist (mm).
    pub sim_dist_std_mm: f64,
    /// Mean contact ratio.
    pub contact_ratio: f64,
    /// Mean interpenetration at the end of the grasp phase (cm³).
    pub interpenetration_cm3: f64,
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
        let mean = results.iter().map(|r| r.sim_dist_mm).sum::<f64>() / nf;
        Self {
            success: results.iter().filter(|r| r.success).count() as f64 / nf,
            sim_dist_mm: mean,
            sim_dist_std_mm: (results
                .iter()
                .map(|r| (r.sim_dist_mm - mean).powi(2))
                .sum::<f64>()
                / nf)
                .sqrt(),
            contact_ratio: results.iter().map(|r| r.contact_ratio).sum::<f64>() / nf,
            interpenetration_cm3: results.iter().map(|r| r.interpenetration_cm3).sum::<f64>() / nf,
            n_labels: n,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn contact_ratio_counts_only_target_links() {
        let target = [true, true, false, true];
        assert_eq!(
            contact_ratio(&target, &[true, false, true, false]),
            1.0 / 3.0
        );
        assert_eq!(contact_ratio(&target, &[true, true, true, true]), 1.0);
        assert_eq!(contact_ratio(&[false; 4], &[true; 4]), 0.0);
    }

    #[test]
    fn an_object_falling_at_a_known_step_is_measured_until_then() {
        let mut t = FallTracker::default();
        // Held still for 3 steps, then moving 1 mm per step for 2, then falling below 0.1.
        for z in [0.5, 0.5, 0.5, 0.499, 0.498, 0.05, 0.0] {
            t.observe([0.0, 0.0, z], false);
        }
        assert!(t.fallen());
        assert_eq!(t.held_steps(), 5);
        // 2 mm travelled over the 5 held steps; the fall step is not counted.
        assert!(
            (t.sim_dist_mm() - 2.0 / 5.0).abs() < 1e-9,
            "{}",
            t.sim_dist_mm()
        );
        let mut held = FallTracker::default();
        for _ in 0..10 {
            held.observe([0.1, 0.2, 0.6], false);
        }
        assert!(!held.fallen() && held.sim_dist_mm() == 0.0);
        let mut touched = FallTracker::default();
        touched.observe([0.1, 0.2, 0.6], true);
        assert!(touched.fallen());
    }
}
