//! The grasp reward (paper eq. 4–8), computed as the reference's `step` does.
//!
//! Where paper and code differ the code is followed: the position, pose and contact values are
//! floored at −10 before their weights; the velocity penalties are squared norms (never
//! floored); the impulse term is capped at 5 × object mass.

use crate::env::config::RewardWeights;
use crate::env::features::TaskState;
use crate::env::goal::GraspGoal;
use serde::Serialize;

/// Per-keypoint weights of the position term: fingertips 4×, normalised to mean 1 (63 values,
/// keypoint order wrist, then per finger J2, J1, J0, Tip).
pub fn keypoint_weights() -> Vec<f64> {
    let mut w = vec![1.0; 63];
    for tip in [4, 8, 12, 16, 20] {
        w[tip * 3..tip * 3 + 3].fill(4.0);
    }
    let mean = w.iter().sum::<f64>() / 63.0;
    w.iter().map(|v| v / mean).collect()
}

/// The reward's terms before weighting (the values the reference records), and the total.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct RewardTerms {
    /// max(−10, −Σ_j w_j ‖x̄_j − x_j‖²).
    pub position: f64,
    /// max(−10, −‖g̃_q‖).
    pub pose: f64,
    /// Fraction of target contacts achieved.
    pub contact: f64,
    /// min(Σ target-link impulses, 5 m).
    pub impulse: f64,
    /// ‖v_object‖² (wrist frame).
    pub object_velocity: f64,
    /// ‖v_wrist‖².
    pub wrist_linear_velocity: f64,
    /// ‖ω_wrist‖² (Euler rates).
    pub wrist_angular_velocity: f64,
    /// 1 after a step of the stability test's phase with the object still held, else 0 (set by
    /// the environment, which knows the phase).
    pub hold: f64,
    /// Weighted sum.
    pub total: f64,
}

impl RewardTerms {
    /// The terms of a state and their weighted sum.
    pub fn compute(
        state: &TaskState,
        goal: &GraspGoal,
        weights: &RewardWeights,
        keypoint_weights: &[f64],
    ) -> Self {
        let position = -state
            .keypoint_offsets
            .iter()
            .zip(keypoint_weights)
            .map(|(d, w)| (d * w).powi(2))
            .sum::<f64>();
        let pose = -state.pose_error.iter().map(|e| e * e).sum::<f64>().sqrt();
        let contact = goal.contact_weight * state.achieved_contacts(goal).iter().sum::<f64>();
        let impulse = goal
            .contacts
            .iter()
            .zip(&state.impulses)
            .map(|(g, i)| g * i)
            .sum::<f64>();
        let impulse = if impulse.is_nan() { 0.0 } else { impulse };
        let mut t = Self {
            position: position.max(-10.0),
            pose: pose.max(-10.0),
            contact: contact.max(-10.0),
            impulse: impulse.min(goal.object_mass * 5.0),
            object_velocity: state.object_velocity.norm_squared(),
            wrist_linear_velocity: state.qd[0..3].iter().map(|v| v * v).sum(),
            wrist_angular_velocity: state.qd[3..6].iter().map(|v| v * v).sum(),
            hold: 0.0,
            total: 0.0,
        };
        t.total = weights.position * t.position
            + weights.pose * t.pose
            + weights.contact * t.contact
            + weights.impulse * t.impulse
            + weights.object_velocity * t.object_velocity
            + weights.wrist_linear_velocity * t.wrist_linear_velocity
            + weights.wrist_angular_velocity * t.wrist_angular_velocity;
        t
    }

    /// Adds `other`'s terms and total to these (for sums over steps and environments).
    pub fn accumulate(&mut self, other: &Self) {
        self.position += other.position;
        self.pose += other.pose;
        self.contact += other.contact;
        self.impulse += other.impulse;
        self.object_velocity += other.object_velocity;
        self.wrist_linear_velocity += other.wrist_linear_velocity;
        self.wrist_angular_velocity += other.wrist_angular_velocity;
        self.hold += other.hold;
        self.total += other.total;
    }

    /// Every term and the total divided by `n` (a sum of `n` terms made a mean).
    pub fn divided_by(&self, n: f64) -> Self {
        Self {
            position: self.position / n,
            pose: self.pose / n,
            contact: self.contact / n,
            impulse: self.impulse / n,
            object_velocity: self.object_velocity / n,
            wrist_linear_velocity: self.wrist_linear_velocity / n,
            wrist_angular_velocity: self.wrist_angular_velocity / n,
            hold: self.hold / n,
            total: self.total / n,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keypoint_weights_weight_tips_four_times_with_mean_one() {
        let w = keypoint_weights();
        assert!((w.iter().sum::<f64>() / 63.0 - 1.0).abs() < 1e-12);
        assert!((w[4 * 3] / w[0] - 4.0).abs() < 1e-12);
        assert!((w[20 * 3 + 2] / w[19 * 3] - 4.0).abs() < 1e-12);
        // 15 of 63 values are tips: 4x / (48 + 60) * 63.
        assert!((w[0] - 63.0 / 108.0).abs() < 1e-12);
    }
}
