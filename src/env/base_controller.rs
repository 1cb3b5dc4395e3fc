//! A grasp controller tied to the label, with a handful of numbers: approach with the fingers
//! open, close to the label at a chosen step, squeeze each finger past it, and shift the guided
//! wrist target. The scripted expert (`task.expert_*`) is one such controller
//! ([`BaseController::from_task`]); the ceiling search (`dgrasp search`) fits the numbers per
//! label or per object, scored by the stability test.

use crate::env::config::{ExpertApproach, GraspTaskConfig};
use crate::env::grasp_env::{GraspEnv, Phase};
use crate::env::wrist_guidance::guided_translation_bias;
use crate::env::ACTION_DIM;
use crate::sim::rotation::{euler_xyz_to_matrix, matrix_to_euler_xyz, wrap_angle};
use serde::{Deserialize, Serialize};

/// Fingers in the hand's coordinate order: index, middle, ring, little, then thumb; each has
/// three joints of three coordinates (x, y, z) after the 6 wrist coordinates.
pub const FINGERS: usize = 5;

/// The thumb's place in [`BaseController::squeeze_rad`].
const THUMB: usize = 4;

/// Hand coordinates per finger (3 joints × 3 rotations).
const COORDS_PER_FINGER: usize = 9;

/// Length of [`BaseController::to_vector`]: close step, five squeezes, three wrist offsets, the
/// rotation guidance.
pub const BASE_PARAMETERS: usize = 1 + FINGERS + 3 + 1;

/// The numbers of a label-tied grasp controller. Actions are in units of the task's action
/// scale, as a policy's: the PD targets they give are the label's finger angles plus the
/// squeeze after `close_step`, the approach fingers before it, and the guided wrist target plus
/// `wrist_offset_m` throughout the grasp phase.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BaseController {
    /// Control steps the fingers stay at `approach` while the wrist approaches (0: toward the
    /// label from the first step).
    pub close_step: usize,
    /// Per finger (index, middle, ring, little, thumb): radians added past the label's angle to
    /// each of its three joints' flexion coordinate — z for the four fingers, x for the thumb
    /// (the axis whose positive turn brings its tip toward the palm and the middle fingertip).
    pub squeeze_rad: [f64; FINGERS],
    /// Added to the guided wrist translation target in the grasp phase (m, the episode's initial
    /// wrist frame; without wrist guidance it is added to the current wrist position every
    /// step).
    pub wrist_offset_m: [f64; 3],
    /// Where the fingers are held before `close_step`.
    pub approach: ExpertApproach,
    /// How far (0–1) the wrist rotation target moves each grasp-phase step from the current
    /// wrist rotation toward the label's orientation relative to the object's current pose
    /// (the rotational counterpart of wrist guidance); 0, as the scripted expert, leaves it where
    /// the wrist is.
    #[serde(default)]
    pub rotation_guidance: f64,
    /// How much of the wrist's translation error (guided target − current, initial-wrist
    /// frame) is added to its translation target in the grasp phase: a proportional boost of the
    /// wrist PD, which alone (kp 50 N/m) stalls 1–4 cm short at a finger's first contact. 0
    /// leaves the guided target as it is.
    #[serde(default)]
    pub translation_gain: f64,
    /// Radians the approach fingers are opened past `approach` on each joint's flexion
    /// coordinate (the squeeze's axes, turned the other way) before `close_step`, so the fingers
    /// clear the object while the wrist arrives. 0 holds them at `approach`.
    #[serde(default)]
    pub approach_open_rad: f64,
}

impl BaseController {
    /// The scripted expert of the task settings: `expert_close_step`, `expert_squeeze_rad` on
    /// the four fingers (none on the thumb), no wrist offset, `expert_approach_fingers`.
    pub fn from_task(task: &GraspTaskConfig) -> Self {
        let s = task.expert_squeeze_rad;
        Self {
            close_step: task.expert_close_step,
            squeeze_rad: [s, s, s, s, 0.0],
            wrist_offset_m: [0.0; 3],
            approach: task.expert_approach_fingers,
            rotation_guidance: 0.0,
            translation_gain: 0.0,
            approach_open_rad: 0.0,
        }
    }

    /// The numbers as a vector (close step as a real number, squeezes, offsets, rotation
    /// guidance): what a search varies.
    pub fn to_vector(&self) -> [f64; BASE_PARAMETERS] {
        let mut v = [0.0; BASE_PARAMETERS];
        v[0] = self.close_step as f64;
        v[1..1 + FINGERS].copy_from_slice(&self.squeeze_rad);
        v[1 + FINGERS..4 + FINGERS].copy_from_slice(&self.wrist_offset_m);
        v[4 + FINGERS] = self.rotation_guidance;
        v
    }

    /// The controller of vector `v` ([`Self::to_vector`]'s layout), the close step rounded to
    /// the nearest step at or above 0, the rotation guidance clamped to 0–1; what the vector
    /// leaves out (the approach fingers and their opening, the translation gain) is
    /// `template`'s.
    pub fn from_vector(v: &[f64; BASE_PARAMETERS], template: &BaseController) -> Self {
        let mut squeeze_rad = [0.0; FINGERS];
        squeeze_rad.copy_from_slice(&v[1..1 + FINGERS]);
        let mut wrist_offset_m = [0.0; 3];
        wrist_offset_m.copy_from_slice(&v[1 + FINGERS..4 + FINGERS]);
        Self {
            close_step: v[0].round().max(0.0) as usize,
            squeeze_rad,
            wrist_offset_m,
            approach: template.approach,
            rotation_guidance: v[4 + FINGERS].clamp(0.0, 1.0),
            translation_gain: template.translation_gain,
            approach_open_rad: template.approach_open_rad,
        }
    }

    /// The action (51, in units of `env`'s action scale) for `env`'s current state.
    pub fn action(&self, env: &GraspEnv) -> Vec<f32> {
        let state = env.state();
        let std = env.action_scale();
        let approaching = env.steps() < self.close_step;
        let mut a = vec![0.0f32; ACTION_DIM];
        if env.phase() == Phase::Grasp {
            // The guided target (initial-wrist frame), where the task's bias already puts it.
            let guided = (self.translation_gain != 0.0).then(|| {
                guided_translation_bias(
                    &env.initial_wrist(),
                    &env.object_pose(),
                    &env.goal().keypoints_object[0],
                )
            });
            for (k, v) in a.iter_mut().enumerate().take(3) {
                let boost = guided.map_or(0.0, |g| self.translation_gain * (g[k] - state.q[k]));
                *v = ((self.wrist_offset_m[k] + boost) / std[k]) as f32;
            }
            if self.rotation_guidance > 0.0 {
                let target = label_wrist_rotation(env);
                for k in 3..6 {
                    let error = wrap_angle(target[k - 3] - state.q[k]);
                    a[k] = (self.rotation_guidance * error / std[k]) as f32;
                }
            }
        }
        for (k, v) in a.iter_mut().enumerate().skip(6) {
            let finger = (k - 6) / COORDS_PER_FINGER;
            let flexion_axis = if finger == THUMB { 0 } else { 2 };
            let flexion = (k - 6) % 3 == flexion_axis;
            let error = if approaching {
                let held = match self.approach {
                    ExpertApproach::Start => env.initial_finger(k),
                    ExpertApproach::Flat => 0.0,
                };
                let open = if flexion { self.approach_open_rad } else { 0.0 };
                held - open - state.q[k]
            } else {
                state.pose_error[k - 3]
                    + if flexion {
                        self.squeeze_rad[finger]
                    } else {
                        0.0
                    }
            };
            *v = (error / std[k]) as f32;
        }
        a
    }
}

/// The wrist rotation coordinates (3, Euler XYZ relative to the episode's initial wrist) that
/// put the wrist at the label's orientation relative to the object's current pose.
fn label_wrist_rotation(env: &GraspEnv) -> [f64; 3] {
    let label = env.label();
    let g = &label.grasp_qpos;
    let hand_at_grasp = euler_xyz_to_matrix([g[3], g[4], g[5]]);
    let object_at_grasp = label
        .object_grasp_pose
        .isometry()
        .rotation
        .to_rotation_matrix();
    let hand_in_object = object_at_grasp.matrix().transpose() * hand_at_grasp;
    let object_now = env.object_pose().rotation.to_rotation_matrix();
    let base = env.initial_wrist().rotation.to_rotation_matrix();
    matrix_to_euler_xyz(&(base.matrix().transpose() * object_now.matrix() * hand_in_object))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_vector_layout_round_trips_and_rounds_the_close_step() {
        let c = BaseController {
            close_step: 35,
            squeeze_rad: [0.1, 0.2, 0.3, 0.4, -0.05],
            wrist_offset_m: [0.01, -0.02, 0.003],
            approach: ExpertApproach::Flat,
            rotation_guidance: 0.5,
            translation_gain: 3.0,
            approach_open_rad: 0.2,
        };
        assert_eq!(BaseController::from_vector(&c.to_vector(), &c), c);
        let mut v = c.to_vector();
        v[0] = -3.4;
        assert_eq!(BaseController::from_vector(&v, &c).close_step, 0);
        v[0] = 12.6;
        assert_eq!(BaseController::from_vector(&v, &c).close_step, 13);
        v[4 + FINGERS] = 1.7;
        assert_eq!(BaseController::from_vector(&v, &c).rotation_guidance, 1.0);
    }

    #[test]
    fn the_task_expert_squeezes_the_four_fingers_only() {
        let task = GraspTaskConfig {
            expert_squeeze_rad: 0.15,
            expert_close_step: 35,
            ..GraspTaskConfig::default()
        };
        let c = BaseController::from_task(&task);
        assert_eq!(c.squeeze_rad, [0.15, 0.15, 0.15, 0.15, 0.0]);
        assert_eq!(c.close_step, 35);
        assert_eq!(c.wrist_offset_m, [0.0; 3]);
    }
}
