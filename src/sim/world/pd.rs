//! PD control of the hand coordinates: targets, gains, the wrist lift, the generalized PD
//! forces of every physics step and the per-step re-aiming of the fast articulation's ball-joint
//! springs.

use super::readback::ball_euler;
use super::{check_vector, HandWorld};
use crate::sim::config::PdGains;
use crate::sim::rotation::euler_rate_map;
use crate::sim::world::SimError;
use nalgebra::Vector3;
use rapier3d::prelude::*;

impl HandWorld {
    /// Sets the PD position targets q_ref (model coordinates), used as given: a caller that
    /// wants them within the joint limits clips them (the task clips the policy's targets, as
    /// the reference's `Environment.hpp` does). The reference articulation's revolute joints
    /// have solver limits, so a target beyond one presses the joint against it; the fast
    /// articulation's ball joints have none and follow such a target past the limit.
    pub fn set_targets(&mut self, targets: &[f64]) -> Result<(), SimError> {
        check_vector("target", targets, self.num_dofs)?;
        self.targets.copy_from_slice(targets);
        Ok(())
    }

    /// The current PD targets.
    pub fn targets(&self) -> &[f64] {
        &self.targets
    }

    /// Sets the PD gains until the next reset (evaluation raises the wrist translation gain).
    pub fn set_gains(&mut self, gains: PdGains) {
        self.gains = gains;
    }

    /// Wrist lift control, the reference's `set_root_control` (evaluation and motion): wrist
    /// translation stiffness `kp_translation` (N/m) and a constant feed-forward of
    /// `upward_force` (N) along world +z on the three wrist translation coordinates, expressed in
    /// the base frame. The other gains and feed-forward terms are unchanged.
    pub fn set_wrist_lift(&mut self, kp_translation: f64, upward_force: f64) {
        self.gains.kp_translation = kp_translation;
        let up = self
            .base
            .rotation
            .inverse_transform_vector(&Vector3::new(0.0, 0.0, upward_force));
        self.feedforward[..3].copy_from_slice(up.as_slice());
    }

    /// Writes the PD law into rapier's implicit joint springs and damping:
    /// spring k = kp with rest q_ref + f_ff / kp (so the spring adds the feed-forward force),
    /// damping kd (+ the description's passive damping when enabled).
    pub(super) fn apply_pd(&mut self) {
        for (i, slot) in self.hand.dofs.iter().enumerate() {
            let (kp, kd) = if slot.prismatic {
                (self.gains.kp_translation, self.gains.kd_translation)
            } else {
                (self.gains.kp_rotation, self.gains.kd_rotation)
            };
            let passive = if self.config.passive_damping {
                self.hand.passive_damping[i]
            } else {
                0.0
            };
            let mb = self
                .state
                .multibody_joints
                .get_multibody_mut(slot.multibody)
                .expect("hand multibody");
            mb.damping_mut()[slot.velocity_index] = (kd + passive) as f32;
            if slot.ball.is_some() {
                // Ball springs are re-aimed every substep (`aim_ball_springs`).
                continue;
            }
            let rest = if kp > 0.0 {
                self.targets[i] + self.feedforward[i] / kp
            } else {
                self.targets[i]
            };
            mb.link_mut(slot.link).expect("link").joint.set_spring(
                slot.axis,
                kp as f32,
                rest as f32,
            );
        }
    }

    /// Re-aims the implicit spring of every ball joint so that it pulls by E(e)·(e* − e): e the
    /// joint's Euler angles now, e* the target (plus feed-forward / kp), E the map from
    /// Euler rates to the angular velocity the joint integrates. The implicit spring then
    /// integrates the reference's Euler-space PD (tracking measured equal to the reference).
    pub(super) fn aim_ball_springs(&mut self) {
        let kp = self.gains.kp_rotation;
        for ball in &self.hand.balls {
            let mb = self
                .state
                .multibody_joints
                .get_multibody_mut(ball.multibody)
                .expect("finger multibody");
            let joint = &mut mb.link_mut(ball.link).expect("link").joint;
            let e = ball_euler(joint);
            let mut err = Vector3::zeros();
            for k in 0..3 {
                let d = ball.dofs[k];
                let ff = if kp > 0.0 {
                    self.feedforward[d] / kp
                } else {
                    0.0
                };
                err[k] = self.targets[d] + ff - e[k];
            }
            let pull = euler_rate_map(e) * err;
            let coords = joint.coords();
            for k in 0..3 {
                joint.set_spring(3 + k, kp as f32, coords[3 + k] + pull[k] as f32);
            }
        }
    }
}
