//! Settings of the D-Grasp grasping task (reference values from the release's `cfg.yaml` and
//! `Environment.hpp`).

use crate::env::base_controller::BaseController;
use crate::env::ACTION_DIM;
use serde::{Deserialize, Serialize};

/// Reward weights (the release's `cfg.yaml` coefficients).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RewardWeights {
    /// Keypoint position term (`pos_reward`).
    pub position: f64,
    /// Pose term (`pose_reward`).
    pub pose: f64,
    /// Target-contact fraction term (`contact_reward`).
    pub contact: f64,
    /// Impulse term (`impulse_reward`).
    pub impulse: f64,
    /// Object velocity penalty (`rel_obj_reward_`, negative).
    pub object_velocity: f64,
    /// Wrist linear velocity penalty (`body_vel_reward_`, negative).
    pub wrist_linear_velocity: f64,
    /// Wrist angular velocity penalty (`body_qvel_reward_`, negative).
    pub wrist_angular_velocity: f64,
    /// Paid for each step of the stability test's phase after which the object is still held
    /// (above the fall height, off the lowered table): the reward for what the test measures.
    /// Not in the reference, which never lowers the table in training (0 by default).
    #[serde(default)]
    pub hold: f64,
}

impl Default for RewardWeights {
    fn default() -> Self {
        Self {
            position: 2.0,
            pose: 0.1,
            contact: 1.0,
            impulse: 2.0,
            object_velocity: -1.0,
            wrist_linear_velocity: -0.5,
            wrist_angular_velocity: -0.5,
            hold: 0.0,
        }
    }
}

/// Which parts of the method are on (paper table 4 ablations).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Ablations {
    /// Drop the contact and impulse rewards ("w/o contact reward").
    pub no_contact_reward: bool,
    /// Zero the goal-space features g̃_x, g̃_q, g_c ("w/o goal space G").
    pub no_goal_space: bool,
    /// Replace φ by the raw global state ("w/o feature layer").
    pub no_feature_layer: bool,
    /// Turn wrist guidance off ("w/o wrist guidance"; the reference's `root_guided: False`).
    pub no_wrist_guidance: bool,
}

/// The grasping task.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GraspTaskConfig {
    /// Reward weights.
    pub reward: RewardWeights,
    /// Ablation switches.
    pub ablations: Ablations,
    /// Action scale of the 45 finger coordinates (rad).
    pub finger_action_std: f64,
    /// Action scale of the 3 wrist rotations (rad).
    pub wrist_rotation_action_std: f64,
    /// Action scale of the wrist translation with wrist guidance (m; reference 0.001).
    pub guided_translation_action_std: f64,
    /// Action scale of the wrist translation and rotation without guidance (reference 0.01).
    pub unguided_wrist_action_std: f64,
    /// GT+PD: hold the label's finger coordinates clamped to the hand's joint limits (`true`)
    /// instead of as the label gives them (`false`, the default: every DexYCB, GraspTTA and
    /// ContactOpt label lies beyond some limit, by 0.65–0.87 rad summed on average, and holding
    /// the clamped pose loses the synthesised labels' contacts; `docs/RESULTS.md`).
    #[serde(default)]
    pub gt_pd_clamp_to_limits: bool,
    /// The scripted expert closes the index, middle, ring and little fingers this far past the
    /// label (rad, added to each of their joints' flexion coordinate, the third of each triple):
    /// the squeeze that a label's penetration gives GT+PD and an approach from outside does not.
    #[serde(default)]
    pub expert_squeeze_rad: f64,
    /// The scripted expert keeps the fingers' PD targets at its approach configuration
    /// (`expert_approach_fingers`) for this many control steps while the wrist approaches, then
    /// drives them to the label (0: toward the label from the first step).
    #[serde(default)]
    pub expert_close_step: usize,
    /// The fingers' targets of the scripted expert before `expert_close_step`.
    #[serde(default)]
    pub expert_approach_fingers: ExpertApproach,
    /// The finger angles every episode starts with (the wrist starts at the label's initial
    /// pose either way).
    #[serde(default)]
    pub initial_fingers: InitialFingers,
    /// The policy's action as a bounded residual around a label-tied base controller instead of
    /// the reference's residual on the current configuration (None, the default: the
    /// reference's).
    #[serde(default)]
    pub base_residual: Option<BaseResidual>,
    /// Training episodes without a motion phase end in the stability test's phase: after
    /// `grasp_steps` the table is lowered and the wrist frozen for the remaining steps, so the
    /// reward pays for holding the object as the test measures it. Not in the reference, whose
    /// grasp training keeps the table up throughout (off by default).
    #[serde(default)]
    pub test_phase_in_training: bool,
    /// Grasp-phase control steps (the reference's `pre_grasp_steps`).
    pub grasp_steps: usize,
    /// Steps after the grasp phase (the reference's `trail_steps`).
    pub trail_steps: usize,
    /// Initial wrist position noise: uniform ± this in x and y (m).
    pub reset_noise_xy: f64,
    /// Initial wrist position offset in z (m; the reference's uniform(0.01, 0.01) is a constant).
    pub reset_offset_z: f64,
    /// Initial noise on every rotation coordinate: uniform ± this (rad).
    pub reset_noise_rotation: f64,
    /// Lower clip of the step reward. `None` follows the reference's code, where
    /// `reward.clip(min=reward_clip)` discards its result (no clipping); the paper and the
    /// config name −2.
    pub reward_clip_min: Option<f64>,
    /// Physics step (s) the impulse terms are expressed at: impulses are scaled by
    /// `impulse_reference_dt / dt` so the reward sees the force the reference's 2.22 ms step
    /// would report.
    pub impulse_reference_dt: f64,
    /// Motion phase after the grasp phase (`train-motion`); off when `steps` is 0.
    #[serde(default)]
    pub motion: MotionPhaseConfig,
}

/// The motion phase of training episodes: after the grasp phase ψ moves the object toward a
/// target sampled per episode (displacement uniform in [min, max] per world axis added to the
/// label's object grasp position; each Euler XYZ angle uniform in [angle_min, angle_max],
/// applied before the grasp orientation, as the reference's `motion_eval_dict`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotionPhaseConfig {
    /// Motion-phase control steps (0: no motion phase; the grasp task's `trail_steps` follow).
    pub steps: usize,
    /// Lower bound of the target displacement (m, world).
    pub position_min: [f64; 3],
    /// Upper bound of the target displacement (m, world).
    pub position_max: [f64; 3],
    /// Lower bound of each target Euler angle (rad).
    pub angle_min: f64,
    /// Upper bound of each target Euler angle (rad).
    pub angle_max: f64,
    /// Fingers frozen by PD during the motion phase ("static grasp").
    pub freeze_fingers: bool,
    /// What drives the wrist in the motion phase (paper table 3 variants).
    #[serde(default)]
    pub controller: MotionController,
}

/// The finger angles an episode starts with.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InitialFingers {
    /// The label's initial finger angles (DexYCB's `qpos_reset`: the recorded pre-grasp hand;
    /// for labels without one, the grasp's own fingers).
    #[default]
    Label,
    /// The flat hand, every finger angle 0: the reference's `--mean_init`
    /// (`raisimGymTorch/helper/runner_gtta.py` lines 250–251 zero `qpos_reset[:, 6:]` of the
    /// synthesised labels, whose start is otherwise the closed grasp moved back).
    Flat,
}

/// A policy acting around a base controller: the PD targets are the base controller's plus
/// `bound · tanh(a)` per coordinate, so an action of 0 is the base controller and no action
/// moves a target further than its bound from it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BaseResidual {
    /// The base controller (fitted per object by `dgrasp search`); the base of every label when
    /// `per_label` is empty.
    pub base: BaseController,
    /// Base controllers found label by label (`base_search.per_label`): an environment's base
    /// is the one whose label's keypoints lie nearest its own ([`Self::base_for`]); empty: `base`
    /// for every label.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub per_label: Vec<LabelBase>,
    /// What a label that is not in `per_label` is served (a training label always gets its own
    /// entry).
    #[serde(default)]
    pub unseen: UnseenLabels,
    /// Largest change of a finger PD target (rad).
    pub finger_bound_rad: f64,
    /// Largest change of a wrist translation target (m).
    pub wrist_translation_bound_m: f64,
    /// Largest change of a wrist rotation target (rad).
    pub wrist_rotation_bound_rad: f64,
}

/// The base controller a label-search policy serves a label it was not searched for.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum UnseenLabels {
    /// The nearest training label's (mean keypoint distance, object frame) whose controller held
    /// ([`LabelBase::serve`]).
    #[default]
    NearestHeld,
    /// `base`, the controller the search started from: found numbers belong to their label
    /// (left out on the training labels they hold no more than the start, `docs/RESULTS.md`).
    Base,
    /// This controller (`{"controller": {…}}`), chosen apart from the search's start on the
    /// training labels: e.g. the start with the fingers opened for the approach, which held more
    /// of the DexYCB MC training labels as one controller for all than the start did.
    Controller(BaseController),
}

/// One training label's own base controller and where that label's keypoints lie.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LabelBase {
    /// The label's 21 keypoints at the grasp in the object frame (m).
    pub keypoints_object: Vec<[f64; 3]>,
    /// The controller the per-label search found for it.
    pub controller: BaseController,
    /// Whether that controller held the label through the stability test (absent: held).
    #[serde(default = "held_by_default")]
    pub held: bool,
}

fn held_by_default() -> bool {
    true
}

/// Mean keypoint distance (m) below which a label counts as a table entry's own label.
const OWN_LABEL_M: f64 = 1e-4;

impl LabelBase {
    /// The controller `table` serves a label whose keypoints (object frame, m) are
    /// `keypoints_object`: a training label's own entry's; for another label, that of the nearest
    /// entry (mean keypoint distance) whose controller held its label, or of the nearest entry
    /// when none held; None for an empty table.
    pub fn serve(table: &[LabelBase], keypoints_object: &[[f64; 3]]) -> Option<BaseController> {
        use crate::data::labels::mean_keypoint_distance;
        let distances: Vec<f64> = table
            .iter()
            .map(|b| mean_keypoint_distance(&b.keypoints_object, keypoints_object))
            .collect();
        let nearest = |held_only: bool| {
            (0..table.len())
                .filter(|&i| !held_only || table[i].held || distances[i] < OWN_LABEL_M)
                .min_by(|&a, &b| distances[a].total_cmp(&distances[b]))
        };
        nearest(true)
            .or_else(|| nearest(false))
            .map(|i| table[i].controller)
    }

    /// The controller of the entry of `table` whose label is the one with keypoints
    /// `keypoints_object` (object frame, m), if there is one.
    pub fn own(table: &[LabelBase], keypoints_object: &[[f64; 3]]) -> Option<BaseController> {
        use crate::data::labels::mean_keypoint_distance;
        table
            .iter()
            .find(|b| mean_keypoint_distance(&b.keypoints_object, keypoints_object) < OWN_LABEL_M)
            .map(|b| b.controller)
    }
}

impl BaseResidual {
    /// The base controller of a label whose keypoints (object frame, m) are
    /// `keypoints_object`: its own entry of the per-label table; another label's by the
    /// `unseen` rule (without a table: `base`, or the `unseen` controller when one is named).
    pub fn base_for(&self, keypoints_object: &[[f64; 3]]) -> BaseController {
        match self.unseen {
            UnseenLabels::NearestHeld => {
                LabelBase::serve(&self.per_label, keypoints_object).unwrap_or(self.base)
            }
            UnseenLabels::Base => {
                LabelBase::own(&self.per_label, keypoints_object).unwrap_or(self.base)
            }
            UnseenLabels::Controller(c) => {
                LabelBase::own(&self.per_label, keypoints_object).unwrap_or(c)
            }
        }
    }

    /// The controller the `unseen` rule names for every label off the table (`base`, or the
    /// `unseen` controller); None for `nearest_held`, which depends on the label.
    pub fn unseen_controller(&self) -> Option<BaseController> {
        match self.unseen {
            UnseenLabels::NearestHeld => None,
            UnseenLabels::Base => Some(self.base),
            UnseenLabels::Controller(c) => Some(c),
        }
    }

    /// The bound of coordinate `k` (0–2 wrist translation, 3–5 wrist rotation, then fingers).
    pub fn bound(&self, k: usize) -> f64 {
        match k {
            0..=2 => self.wrist_translation_bound_m,
            3..=5 => self.wrist_rotation_bound_rad,
            _ => self.finger_bound_rad,
        }
    }
}

/// Where the scripted expert holds the fingers while the wrist approaches.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ExpertApproach {
    /// The episode's initial finger angles (`task.initial_fingers`).
    #[default]
    Start,
    /// The flat hand, every finger angle 0: open for labels whose start is the closed grasp
    /// moved back (GraspTTA, ContactOpt).
    Flat,
}

/// What drives the wrist toward the object's target in the motion phase.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MotionController {
    /// ψ, the reference's closed-loop wrist bias ("ours").
    #[default]
    Psi,
    /// A second policy on the 6 wrist coordinates, trained with the motion reward while the
    /// grasp policy stays frozen ("ours + learned policy").
    Learned,
    /// No hierarchy: the grasp policy itself moves the wrist, sees the target in its
    /// observation and gets the motion reward added ("Flat-RL").
    Flat,
}

/// Weights of the motion reward `−position · MPE − orientation · geodesic` (paper table 3's
/// learned variants: 2.0 and 0.25).
pub const MOTION_REWARD_POSITION: f64 = 2.0;
/// See [`MOTION_REWARD_POSITION`].
pub const MOTION_REWARD_ORIENTATION: f64 = 0.25;

impl Default for MotionPhaseConfig {
    /// Off; ranges of the reference's easy targets (x, y ±0.2 m, z 0…0.3 m, angles 0…0.5 rad).
    fn default() -> Self {
        Self {
            steps: 0,
            position_min: [-0.2, -0.2, 0.0],
            position_max: [0.2, 0.2, 0.3],
            angle_min: 0.0,
            angle_max: 0.5,
            freeze_fingers: false,
            controller: MotionController::Psi,
        }
    }
}

impl Default for GraspTaskConfig {
    fn default() -> Self {
        Self {
            reward: RewardWeights::default(),
            ablations: Ablations::default(),
            finger_action_std: 0.015,
            wrist_rotation_action_std: 0.01,
            guided_translation_action_std: 0.001,
            unguided_wrist_action_std: 0.01,
            gt_pd_clamp_to_limits: false,
            expert_squeeze_rad: 0.0,
            expert_close_step: 0,
            expert_approach_fingers: ExpertApproach::Start,
            initial_fingers: InitialFingers::Label,
            base_residual: None,
            test_phase_in_training: false,
            grasp_steps: 60,
            trail_steps: 135,
            reset_noise_xy: 0.02,
            reset_offset_z: 0.01,
            reset_noise_rotation: 0.05,
            reward_clip_min: None,
            impulse_reference_dt: 0.00222,
            motion: MotionPhaseConfig::default(),
        }
    }
}

/// Checks a base controller's numbers; the error names `key` and the field.
fn check_base_controller(key: &str, c: &BaseController) -> Result<(), String> {
    use crate::sim::config::{check_count, check_range};
    check_count(&format!("{key}.close_step"), c.close_step, 0, 100_000)?;
    for v in &c.squeeze_rad {
        check_range(&format!("{key}.squeeze_rad"), *v, -1.0, 1.0, "rad")?;
    }
    for v in &c.wrist_offset_m {
        check_range(&format!("{key}.wrist_offset_m"), *v, -1.0, 1.0, "m")?;
    }
    check_range(
        &format!("{key}.rotation_guidance"),
        c.rotation_guidance,
        0.0,
        1.0,
        "",
    )?;
    check_range(
        &format!("{key}.translation_gain"),
        c.translation_gain,
        0.0,
        100.0,
        "",
    )
}

impl GraspTaskConfig {
    /// Checks every setting against its meaningful range; the error names the key (`task.…`).
    pub fn validate(&self) -> Result<(), String> {
        use crate::sim::config::{check_count, check_positive, check_range};
        for (key, v) in [
            ("task.finger_action_std", self.finger_action_std),
            (
                "task.wrist_rotation_action_std",
                self.wrist_rotation_action_std,
            ),
            (
                "task.guided_translation_action_std",
                self.guided_translation_action_std,
            ),
            (
                "task.unguided_wrist_action_std",
                self.unguided_wrist_action_std,
            ),
        ] {
            check_positive(key, v, 10.0, "")?;
        }
        check_count("task.grasp_steps", self.grasp_steps, 0, 100_000)?;
        check_count("task.trail_steps", self.trail_steps, 0, 100_000)?;
        check_range("task.reset_noise_xy", self.reset_noise_xy, 0.0, 1.0, "m")?;
        check_range("task.reset_offset_z", self.reset_offset_z, -1.0, 1.0, "m")?;
        check_range(
            "task.reset_noise_rotation",
            self.reset_noise_rotation,
            0.0,
            std::f64::consts::PI,
            "rad",
        )?;
        if let Some(min) = self.reward_clip_min {
            check_range("task.reward_clip_min", min, -1e6, 0.0, "")?;
        }
        crate::sim::config::check_positive(
            "task.impulse_reference_dt",
            self.impulse_reference_dt,
            1.0,
            "s",
        )?;
        check_range("task.reward.hold", self.reward.hold, -1e3, 1e3, "")?;
        if let Some(r) = &self.base_residual {
            check_range(
                "task.base_residual.finger_bound_rad",
                r.finger_bound_rad,
                0.0,
                1.0,
                "rad",
            )?;
            check_range(
                "task.base_residual.wrist_translation_bound_m",
                r.wrist_translation_bound_m,
                0.0,
                0.1,
                "m",
            )?;
            check_range(
                "task.base_residual.wrist_rotation_bound_rad",
                r.wrist_rotation_bound_rad,
                0.0,
                1.0,
                "rad",
            )?;
            check_base_controller("task.base_residual.base", &r.base)?;
            if let UnseenLabels::Controller(c) = &r.unseen {
                check_base_controller("task.base_residual.unseen.controller", c)?;
            }
            for (i, b) in r.per_label.iter().enumerate() {
                let key = format!("task.base_residual.per_label[{i}]");
                check_base_controller(&format!("{key}.controller"), &b.controller)?;
                if b.keypoints_object.len() != crate::data::labels::NUM_KEYPOINTS {
                    return Err(format!(
                        "{key}.keypoints_object: expected {} keypoints, got {}",
                        crate::data::labels::NUM_KEYPOINTS,
                        b.keypoints_object.len()
                    ));
                }
                for p in b.keypoints_object.iter().flatten() {
                    check_range(&format!("{key}.keypoints_object"), *p, -10.0, 10.0, "m")?;
                }
            }
        }
        let m = &self.motion;
        check_count("task.motion.steps", m.steps, 0, 100_000)?;
        for k in 0..3 {
            check_range(
                "task.motion.position_min",
                m.position_min[k],
                -10.0,
                10.0,
                "m",
            )?;
            check_range(
                "task.motion.position_max",
                m.position_max[k],
                m.position_min[k],
                10.0,
                "m (and at least position_min)",
            )?;
        }
        check_range("task.motion.angle_min", m.angle_min, -10.0, 10.0, "rad")?;
        check_range(
            "task.motion.angle_max",
            m.angle_max,
            m.angle_min,
            10.0,
            "rad (and at least angle_min)",
        )
    }

    /// Control steps per episode: the grasp phase, then the motion phase if on, else the trail.
    pub fn episode_steps(&self) -> usize {
        if self.motion.steps > 0 {
            self.grasp_steps + self.motion.steps
        } else {
            self.grasp_steps + self.trail_steps
        }
    }

    /// Per-coordinate action scale (51).
    pub fn action_std(&self) -> Vec<f64> {
        let mut s = vec![self.finger_action_std; ACTION_DIM];
        if self.ablations.no_wrist_guidance {
            s[..6].fill(self.unguided_wrist_action_std);
        } else {
            s[..3].fill(self.guided_translation_action_std);
            s[3..6].fill(self.wrist_rotation_action_std);
        }
        s
    }
}
