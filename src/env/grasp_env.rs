//! One D-Grasp episode on one label: reset with noise, residual actions with wrist guidance,
//! features and reward — the reference's `reset_state`, `step` and `updateObservation`. The
//! episode's kind, chosen at reset ([`Episode`]), decides its phases, and the environment switches
//! them itself: after the grasp phase, test mode (table lowered, wrist frozen and stiffened) for
//! the stability test, or the motion phase toward the object's target pose.

use crate::data::labels::GraspLabel;
use crate::data::motion_targets::MotionTarget;
use crate::env::base_controller::BaseController;
use crate::env::config::{
    BaseResidual, GraspTaskConfig, InitialFingers, MotionController, MOTION_REWARD_ORIENTATION,
    MOTION_REWARD_POSITION,
};
use crate::env::features::{TaskState, FEATURE_DIM, RAW_STATE_DIM};
use crate::env::goal::{contact_ratio, GraspGoal};
use crate::env::motion_synthesis::{pose_error, remaining_displacement, wrist_targets};
use crate::env::reward::{keypoint_weights, RewardTerms};
use crate::env::wrist_guidance::guided_translation_bias;
use crate::env::ACTION_DIM;
use crate::rng::Xorshift;
use crate::sim::hand_model::MANO_COORDS;
use crate::sim::object::ObjectSpec;
use crate::sim::pose::Pose;
use crate::sim::rotation::euler_xyz_to_quat;
use crate::sim::world::{HandState, HandWorld, ObjectState, SimError};
use nalgebra::{Isometry3, Translation3, Vector3};

/// Wrist translation stiffness in test mode (N/m; the reference's `set_root_control`).
pub const TEST_MODE_TRANSLATION_GAIN: f64 = 500.0;

/// Height (m) the object must stay above during the stability test (`Environment.hpp:728`).
pub const FALL_HEIGHT: f64 = 0.1;

/// The stability test's slip: the object touches the (lowered) table or lies below
/// [`FALL_HEIGHT`] (`Environment.hpp:703-729`); `height` is its world z (m).
pub fn slipped(height: f64, touches_table: bool) -> bool {
    touches_table || height < FALL_HEIGHT
}

/// The phase of an episode.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// Approach and grasp: the policy drives all 51 coordinates.
    Grasp,
    /// Evaluation test mode: table lowered, wrist targets frozen at the switch.
    Test,
    /// Motion synthesis: ψ drives the wrist toward the object's target pose, the policy (or a
    /// frozen PD hold) the fingers; the table stays.
    Motion,
}

/// Where an episode starts. Every start puts the object at rest and the hand at zero velocity.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Start {
    /// The label's initial (approach) state, the fingers as `task.initial_fingers` says; with
    /// `noise`, the reference's reset noise, drawn from the environment's own generator (wrist
    /// x, y uniform ±`reset_noise_xy`, z + `reset_offset_z`, every rotation coordinate uniform
    /// ±`reset_noise_rotation`).
    Approach {
        /// Add the reference's reset noise.
        noise: bool,
    },
    /// The label's grasp configuration (base at the label's wrist pose, wrist coordinates 0,
    /// fingers at the label) with the object at its grasp pose, controlled by the actions from
    /// there (a zero action holds the label pose).
    LabelPose,
    /// As [`Start::LabelPose`], with the PD targets fixed at that configuration (GT+PD): the
    /// actions are ignored.
    HeldLabelPose,
    /// The start-state curriculum: [`Start::LabelPose`] with probability `label_share` (drawn
    /// from the environment's generator only when above 0), else a noisy approach.
    Curriculum {
        /// Probability of starting at the label pose.
        label_share: f64,
    },
}

/// What an episode is for, chosen at reset: its phase schedule and length. Each begins in the
/// grasp phase; after its grasp steps the environment switches to the phase the kind names.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Episode {
    /// Training, [`GraspTaskConfig::episode_steps`] long: `task.grasp_steps` of grasp, then,
    /// when `task.motion.steps > 0`, the motion phase toward a target the environment draws
    /// from its generator at reset (`task.motion`'s ranges around the label's object grasp
    /// pose), the fingers frozen as `task.motion.freeze_fingers` says; else, with
    /// `task.test_phase_in_training`, test mode.
    Training,
    /// The stability test: `grasp_steps` of grasp (or of GT+PD settle), then `test_steps` in
    /// test mode.
    StabilityTest {
        /// Control steps before test mode.
        grasp_steps: usize,
        /// Control steps in test mode.
        test_steps: usize,
    },
    /// Motion evaluation: `grasp_steps` of grasp, then `motion_steps` of the motion phase
    /// toward `target`.
    Motion {
        /// Control steps before the motion phase.
        grasp_steps: usize,
        /// Control steps of the motion phase.
        motion_steps: usize,
        /// Hold the fingers at their pose at the switch ("static grasp").
        freeze_fingers: bool,
        /// The object's target pose (world), observed from the first step by the controllers
        /// that observe it.
        target: Isometry3<f64>,
    },
}

impl Episode {
    /// Control steps of grasp phase.
    fn grasp_steps(&self, task: &GraspTaskConfig) -> usize {
        match *self {
            Self::Training => task.grasp_steps,
            Self::StabilityTest { grasp_steps, .. } | Self::Motion { grasp_steps, .. } => {
                grasp_steps
            }
        }
    }

    /// The phase that follows the grasp phase (none for a training episode without a motion
    /// or test phase).
    fn after_grasp(&self, task: &GraspTaskConfig) -> Option<Phase> {
        match self {
            Self::Training if task.motion.steps > 0 => Some(Phase::Motion),
            Self::Training if task.test_phase_in_training => Some(Phase::Test),
            Self::Training => None,
            Self::StabilityTest { .. } => Some(Phase::Test),
            Self::Motion { .. } => Some(Phase::Motion),
        }
    }

    /// Control steps of the whole episode.
    pub fn steps(&self, task: &GraspTaskConfig) -> usize {
        match *self {
            Self::Training => task.episode_steps(),
            Self::StabilityTest {
                grasp_steps,
                test_steps,
            } => grasp_steps + test_steps,
            Self::Motion {
                grasp_steps,
                motion_steps,
                ..
            } => grasp_steps + motion_steps,
        }
    }

    /// The phase the step of index `k` (0-based) is taken in, by the schedule (an environment
    /// restarted after a non-finite state starts its schedule again).
    pub fn phase_at(&self, k: usize, task: &GraspTaskConfig) -> Phase {
        match self.after_grasp(task) {
            Some(next) if k >= self.grasp_steps(task) => next,
            _ => Phase::Grasp,
        }
    }
}

/// What one step returns.
#[derive(Clone, Copy, Debug)]
pub struct StepOutcome {
    /// The reward terms and total of this step.
    pub reward: RewardTerms,
    /// The simulation became non-finite: the episode was restarted from the label's approach
    /// state without noise, same kind and motion target (the caller counts it).
    pub reset_after_nan: bool,
    /// The phase the step was taken in.
    pub phase: Phase,
    /// The motion reward `−2·MPE − 0.25·geodesic` toward the motion target after this step
    /// (0 outside the motion phase); with the Flat-RL controller it is also in `reward.total`.
    pub motion_reward: f64,
}

/// Length of the target features appended for the learned motion controllers.
pub const TARGET_FEATURE_DIM: usize = 6;

/// One environment: a world bound to one label.
pub struct GraspEnv {
    world: HandWorld,
    label: GraspLabel,
    goal: GraspGoal,
    config: GraspTaskConfig,
    action_std: Vec<f64>,
    limits: Vec<[f64; 2]>,
    keypoint_weights: Vec<f64>,
    impulse_scale: f64,
    initial_wrist: Isometry3<f64>,
    action_mean: Vec<f64>,
    phase: Phase,
    frozen_wrist: [f64; 6],
    state: TaskState,
    step: usize,
    /// Fixed PD targets (GT+PD): actions are ignored while set.
    hold: Option<Vec<f64>>,
    /// The object's target pose in the motion phase (world; the label's object grasp pose
    /// until one is set).
    motion_target: Isometry3<f64>,
    /// Control steps since the motion phase began (ψ's ramp counter k).
    motion_step: usize,
    /// Finger PD targets frozen at the start of the motion phase ("static grasp" variant).
    frozen_fingers: Option<Vec<f64>>,
    /// The kind of the current episode.
    episode: Episode,
    /// This environment's generator (reset noise, curriculum draws, training motion targets).
    rng: Xorshift,
    /// The phase the last step was taken in (grasp before the first).
    last_step_phase: Phase,
    /// With `task.base_residual`, this label's base controller
    /// ([`BaseResidual::base_for`]).
    residual_base: Option<BaseController>,
}

impl GraspEnv {
    /// Binds `world` to `label` with its object (`object` built by the caller from the label);
    /// `rng` is the environment's generator. The environment starts a noise-free training
    /// episode at the label's approach state.
    pub fn new(
        mut world: HandWorld,
        label: GraspLabel,
        object: &ObjectSpec,
        config: GraspTaskConfig,
        limits: Vec<[f64; 2]>,
        rng: Xorshift,
    ) -> Result<Self, SimError> {
        world.set_object(Some(object));
        let goal = GraspGoal::from_label(&label);
        let impulse_scale = config.impulse_reference_dt / world.config().dt;
        let state = TaskState::read(&world, &goal, Vector3::zeros(), impulse_scale);
        let residual_base = config
            .base_residual
            .as_ref()
            .map(|r| r.base_for(&label.keypoints_object));
        let mut env = Self {
            action_std: config.action_std(),
            world,
            goal,
            config,
            limits,
            keypoint_weights: keypoint_weights(),
            impulse_scale,
            initial_wrist: Isometry3::identity(),
            action_mean: vec![0.0; ACTION_DIM],
            phase: Phase::Grasp,
            frozen_wrist: [0.0; 6],
            state,
            step: 0,
            hold: None,
            motion_target: Isometry3::identity(),
            motion_step: 0,
            frozen_fingers: None,
            episode: Episode::Training,
            rng,
            last_step_phase: Phase::Grasp,
            residual_base,
            label,
        };
        env.place_at_approach(false)?;
        env.motion_target = env.label.object_grasp_pose.isometry();
        env.switch_phase_when_due();
        Ok(env)
    }

    /// Starts an episode of kind `episode` from `start`: the one reset. A training episode
    /// with a motion phase draws its target here; a motion episode brings its own; any other
    /// keeps the label's object grasp pose as its (unused) target.
    pub fn reset(&mut self, start: Start, episode: Episode) -> Result<(), SimError> {
        self.episode = episode;
        match start {
            Start::Approach { noise } => self.place_at_approach(noise)?,
            Start::LabelPose => self.place_at_label(false)?,
            Start::HeldLabelPose => self.place_at_label(true)?,
            Start::Curriculum { label_share } => {
                if label_share > 0.0 && self.rng.uniform() < label_share {
                    self.place_at_label(false)?
                } else {
                    self.place_at_approach(true)?
                }
            }
        }
        self.motion_target = match episode {
            Episode::Motion { target, .. } => target,
            Episode::Training if self.config.motion.steps > 0 => self.draw_motion_target(),
            _ => self.label.object_grasp_pose.isometry(),
        };
        self.switch_phase_when_due();
        Ok(())
    }

    /// A motion target drawn from the environment's generator in the ranges of `task.motion`
    /// around the label's object grasp pose (world).
    fn draw_motion_target(&mut self) -> Isometry3<f64> {
        let m = &self.config.motion;
        let rng = &mut self.rng;
        let mut u = |lo: f64, hi: f64| lo + (hi - lo) * rng.uniform();
        let t = MotionTarget {
            displacement: std::array::from_fn(|k| u(m.position_min[k], m.position_max[k])),
            rotation_euler_xyz: std::array::from_fn(|_| u(m.angle_min, m.angle_max)),
        };
        t.target_pose(&self.label.object_grasp_pose).isometry()
    }

    /// The environment's generator (saved in checkpoints).
    pub fn rng_state(&self) -> Xorshift {
        self.rng.clone()
    }

    /// Restores the generator saved by [`Self::rng_state`].
    pub fn set_rng_state(&mut self, rng: Xorshift) {
        self.rng = rng;
    }

    /// The label's grasp configuration and object grasp pose; `hold` fixes the PD targets
    /// there.
    fn place_at_label(&mut self, hold: bool) -> Result<(), SimError> {
        let q = self.label.grasp_qpos.clone();
        self.place(&q, self.label.object_grasp_pose, hold)
    }

    /// Coordinate `k` (≥ 6, rad) of the fingers an episode starts with, before noise.
    pub fn initial_finger(&self, k: usize) -> f64 {
        match self.config.initial_fingers {
            InitialFingers::Label => self.label.initial_qpos[k],
            InitialFingers::Flat => 0.0,
        }
    }

    /// The label's initial state (fingers per `task.initial_fingers`), with the reference's
    /// noise from the environment's generator when `noise`.
    fn place_at_approach(&mut self, noise: bool) -> Result<(), SimError> {
        let mut init = self.label.initial_qpos.clone();
        for (k, v) in init.iter_mut().enumerate().skip(6) {
            *v = self.initial_finger(k);
        }
        if noise {
            let c = &self.config;
            let rng = &mut self.rng;
            init[0] += (rng.uniform() * 2.0 - 1.0) * c.reset_noise_xy;
            init[1] += (rng.uniform() * 2.0 - 1.0) * c.reset_noise_xy;
            init[2] += c.reset_offset_z;
            for v in init.iter_mut().skip(3) {
                *v += (rng.uniform() * 2.0 - 1.0) * c.reset_noise_rotation;
            }
        }
        let o = self.label.object_initial_pose;
        self.place(&init, o, false)
    }

    /// Starts an episode with the base at the wrist pose of `hand` (51 world-frame label
    /// coordinates), wrist coordinates 0 relative to it, fingers at `hand[6..]`, zero velocity,
    /// and the object at rest at `object`; `hold` fixes the PD targets at that configuration.
    fn place(&mut self, hand: &[f64], object: Pose, hold: bool) -> Result<(), SimError> {
        self.initial_wrist = Isometry3::from_parts(
            Translation3::new(hand[0], hand[1], hand[2]),
            euler_xyz_to_quat([hand[3], hand[4], hand[5]]),
        );
        let mut q = vec![0.0; MANO_COORDS];
        q[6..].copy_from_slice(&hand[6..]);
        self.world.reset(
            &self.initial_wrist,
            &HandState {
                q: q.clone(),
                qd: vec![0.0; MANO_COORDS],
            },
            Some(&ObjectState::at_rest(object)),
        )?;
        self.hold = hold.then(|| q.clone());
        self.action_mean = q;
        self.phase = Phase::Grasp;
        self.last_step_phase = Phase::Grasp;
        self.motion_step = 0;
        self.frozen_fingers = None;
        self.step = 0;
        self.read_state();
        Ok(())
    }

    fn read_state(&mut self) {
        let p = self.label.object_initial_pose.position;
        self.state = TaskState::read(
            &self.world,
            &self.goal,
            Vector3::from(p),
            self.impulse_scale,
        );
    }

    /// Length of the observation vector (with the target features for Flat-RL).
    pub fn observation_dim(&self) -> usize {
        let flat = self.config.motion.controller == MotionController::Flat;
        self.base_observation_dim() + if flat { TARGET_FEATURE_DIM } else { 0 }
    }

    /// Length of the learned motion controller's observation: φ and the target features.
    pub fn motion_observation_dim(&self) -> usize {
        self.base_observation_dim() + TARGET_FEATURE_DIM
    }

    fn base_observation_dim(&self) -> usize {
        if self.config.ablations.no_feature_layer {
            RAW_STATE_DIM
        } else {
            FEATURE_DIM
        }
    }

    /// Writes the observation (φ, or the raw state in the ablation; for Flat-RL followed by the
    /// target features) into `out`.
    pub fn observe(&self, out: &mut Vec<f32>) {
        self.observe_base(out);
        if self.config.motion.controller == MotionController::Flat {
            self.push_target_features(out);
        }
    }

    /// Writes the learned motion controller's observation: φ, then the object's remaining
    /// displacement to its target in the initial wrist frame (m, then Euler XYZ rad).
    pub fn observe_motion(&self, out: &mut Vec<f32>) {
        self.observe_base(out);
        self.push_target_features(out);
    }

    fn observe_base(&self, out: &mut Vec<f32>) {
        if self.config.ablations.no_feature_layer {
            self.state.raw_state(&self.goal, out);
        } else {
            self.state
                .features(&self.goal, !self.config.ablations.no_goal_space, out);
        }
    }

    fn push_target_features(&self, out: &mut Vec<f32>) {
        let d = remaining_displacement(
            &self.initial_wrist,
            &self.object_pose(),
            &self.motion_target,
        );
        out.extend(d.iter().map(|&x| x as f32));
    }

    /// `−2·MPE − 0.25·geodesic` of the current object pose against the motion target.
    fn motion_reward(&self) -> f64 {
        let (mpe, geodesic) = self.motion_error();
        -MOTION_REWARD_POSITION * mpe - MOTION_REWARD_ORIENTATION * geodesic
    }

    /// The object's position error (m) and geodesic angle (rad) to the motion target.
    pub fn motion_error(&self) -> (f64, f64) {
        pose_error(&self.object_pose(), &self.motion_target)
    }

    /// The label's target contacts achieved now, as a fraction of them (0 when it has none).
    pub fn contact_ratio(&self) -> f64 {
        let touching: Vec<bool> = self.state.touching.iter().map(|&t| t > 0.5).collect();
        contact_ratio(&self.label.target_contacts, &touching)
    }

    /// The scripted expert's action, in units of the action scale: the controller of the task's
    /// `expert_*` settings ([`BaseController::from_task`]): each finger's PD target at the
    /// label's angle, the four fingers' flexion coordinates `task.expert_squeeze_rad` further;
    /// before control step `task.expert_close_step` the fingers are held at
    /// `task.expert_approach_fingers` instead. The wrist gets none (guidance moves it, and its
    /// rotation starts at the label's). PD toward the label from the approach, not from the
    /// label pose.
    pub fn expert_action(&self) -> Vec<f32> {
        BaseController::from_task(&self.config).action(self)
    }

    /// The action scale (51): PD target change per unit of action (rad; m for the wrist
    /// translation).
    pub fn action_scale(&self) -> &[f64] {
        &self.action_std
    }

    /// Applies one action (51, residual, in units of the action scale) for one control step,
    /// then switches phase when the episode's grasp steps are done. A non-finite simulation
    /// restarts the episode (same label, kind and motion target, no noise) and is reported.
    pub fn step(&mut self, action: &[f32]) -> Result<StepOutcome, SimError> {
        self.last_step_phase = self.phase;
        let targets = self.pd_targets(action);
        self.world.set_targets(&targets)?;
        let reset_after_nan = match self.world.step_control() {
            Ok(()) => false,
            Err(SimError::NonFiniteState(_)) => {
                self.place_at_approach(false)?;
                self.switch_phase_when_due();
                true
            }
            Err(e) => return Err(e),
        };
        if !reset_after_nan {
            if self.phase == Phase::Motion {
                self.motion_step += 1;
            }
            self.read_state();
            // The next bias is the current configuration (the reference's actionMean_ = gc_).
            self.action_mean.copy_from_slice(&self.state.q);
            self.step += 1;
        }
        let weights = if self.config.ablations.no_contact_reward {
            crate::env::config::RewardWeights {
                contact: 0.0,
                impulse: 0.0,
                ..self.config.reward.clone()
            }
        } else {
            self.config.reward.clone()
        };
        let mut reward =
            RewardTerms::compute(&self.state, &self.goal, &weights, &self.keypoint_weights);
        let motion_reward = if self.phase == Phase::Motion {
            self.motion_reward()
        } else {
            0.0
        };
        if self.config.motion.controller == MotionController::Flat {
            reward.total += motion_reward;
        }
        if self.last_step_phase == Phase::Test && !reset_after_nan && !self.object_slipped() {
            reward.hold = 1.0;
            reward.total += weights.hold;
        }
        if let Some(min) = self.config.reward_clip_min {
            reward.total = reward.total.max(min);
        }
        if !reset_after_nan {
            self.switch_phase_when_due();
        }
        Ok(StepOutcome {
            reward,
            reset_after_nan,
            phase: self.last_step_phase,
            motion_reward,
        })
    }

    /// The action (in units of the action scale) that puts the PD targets at this label's base
    /// controller's (of `r`) plus `bound · tanh(policy)`.
    fn around_base(&self, r: &BaseResidual, policy: &[f32]) -> Vec<f32> {
        let base = self.residual_base.unwrap_or(r.base);
        let mut a = base.action(self);
        for (k, (v, p)) in a.iter_mut().zip(policy).enumerate() {
            *v += (r.bound(k) * (*p as f64).tanh() / self.action_std[k]) as f32;
        }
        a
    }

    /// Whether the object has slipped as the stability test counts it: it touches the
    /// (lowered) table or lies below [`FALL_HEIGHT`].
    pub fn object_slipped(&self) -> bool {
        slipped(
            self.state.object_pose.position[2],
            self.world.contacts().object_touches_table,
        )
    }

    /// The PD targets (51) that `action` sets now: with `task.base_residual`, the base
    /// controller's targets plus `bound · tanh(action)`; else the reference's bias + action ⊙
    /// scale. Clipped to the limits either way.
    pub fn pd_targets(&self, action: &[f32]) -> Vec<f64> {
        match &self.config.base_residual {
            Some(r) if self.hold.is_none() => self.targets(&self.around_base(r, action)),
            _ => self.targets(action),
        }
    }

    /// PD targets of an action: bias + action ⊙ scale, clipped to the limits. The bias is the
    /// current configuration; with wrist guidance its translation is the guided bias; in test
    /// mode the wrist targets stay frozen.
    fn targets(&self, action: &[f32]) -> Vec<f64> {
        if let Some(hold) = &self.hold {
            let mut t = hold.clone();
            if self.phase == Phase::Test {
                t[..6].copy_from_slice(&self.frozen_wrist);
            }
            if self.config.gt_pd_clamp_to_limits {
                for (v, [lo, hi]) in t.iter_mut().zip(&self.limits).skip(6) {
                    *v = v.clamp(*lo, *hi);
                }
            }
            return t;
        }
        let mut mean = self.action_mean.clone();
        if self.phase == Phase::Grasp && !self.config.ablations.no_wrist_guidance {
            let b = guided_translation_bias(
                &self.initial_wrist,
                &self.object_pose(),
                &self.goal.keypoints_object[0],
            );
            mean[..3].copy_from_slice(b.as_slice());
        }
        let mut std = std::borrow::Cow::Borrowed(&self.action_std);
        let controller = self.config.motion.controller;
        if self.phase == Phase::Motion && controller != MotionController::Psi {
            // A policy moves the wrist: residuals on the current wrist coordinates at the
            // unguided scale.
            std.to_mut()[..6].fill(self.config.unguided_wrist_action_std);
        }
        if self.phase == Phase::Motion && controller == MotionController::Psi {
            let psi = wrist_targets(
                self.motion_step,
                &self.state.q[..6],
                &self.initial_wrist,
                &self.object_pose(),
                &self.motion_target,
            );
            mean[..6].copy_from_slice(&psi);
        }
        let mut t: Vec<f64> = mean
            .iter()
            .zip(action)
            .zip(std.iter())
            .map(|((m, a), s)| m + *a as f64 * s)
            .collect();
        if self.phase == Phase::Test {
            t[..6].copy_from_slice(&self.frozen_wrist);
        }
        if let Some(f) = &self.frozen_fingers {
            t[6..].copy_from_slice(&f[6..]);
        }
        for (v, [lo, hi]) in t.iter_mut().zip(&self.limits) {
            *v = v.clamp(*lo, *hi);
        }
        t
    }

    /// Leaves the grasp phase once the episode's grasp steps are done, for the phase its kind
    /// names (a training episode without a motion or test phase stays in the grasp phase).
    fn switch_phase_when_due(&mut self) {
        if self.phase != Phase::Grasp {
            return;
        }
        match self.episode.phase_at(self.step, &self.config) {
            Phase::Grasp => {}
            Phase::Test => self.enter_test_mode(),
            Phase::Motion => {
                let freeze = match self.episode {
                    Episode::Motion { freeze_fingers, .. } => freeze_fingers,
                    _ => self.config.motion.freeze_fingers,
                };
                self.enter_motion_mode(freeze);
            }
        }
    }

    /// Test mode (the reference's `set_root_control` with the table removed): the table is
    /// lowered out of reach, the wrist targets freeze at the current wrist coordinates, the wrist
    /// translation gain becomes 500 and a feed-forward force of 10 × object mass acts upward
    /// (world z expressed in the initial wrist frame).
    fn enter_test_mode(&mut self) {
        self.phase = Phase::Test;
        self.world.set_table_lowered(true);
        self.world
            .set_wrist_lift(TEST_MODE_TRANSLATION_GAIN, 10.0 * self.goal.object_mass);
        self.frozen_wrist.copy_from_slice(&self.state.q[..6]);
    }

    /// The motion phase toward the motion target: ψ biases the wrist targets each step, the
    /// wrist translation gain becomes 500 with a feed-forward of 10 × object mass upward (as in
    /// test mode), the table stays. With `freeze_fingers`, the finger targets stay at the
    /// current configuration ("static grasp": the policy's finger actions are ignored).
    fn enter_motion_mode(&mut self, freeze_fingers: bool) {
        self.phase = Phase::Motion;
        self.motion_step = 0;
        self.world
            .set_wrist_lift(TEST_MODE_TRANSLATION_GAIN, 10.0 * self.goal.object_mass);
        self.frozen_fingers = freeze_fingers.then(|| self.state.q.clone());
    }

    /// The object's target pose of the motion phase (world; the label's object grasp pose
    /// before one is set).
    pub fn motion_target(&self) -> Isometry3<f64> {
        self.motion_target
    }

    /// The object's current pose (world).
    pub fn object_pose(&self) -> Isometry3<f64> {
        self.state.object_pose.isometry()
    }

    /// The episode's initial wrist frame (the hand base), world.
    pub fn initial_wrist(&self) -> Isometry3<f64> {
        self.initial_wrist
    }

    /// The current phase: the one the next step is taken in.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// The phase the last step was taken in (the grasp phase before the first step): the phase
    /// that produced the current state, as recordings label it.
    pub fn phase_of_last_step(&self) -> Phase {
        self.last_step_phase
    }

    /// Control steps since the reset.
    pub fn steps(&self) -> usize {
        self.step
    }

    /// The kind of the current episode.
    pub fn episode(&self) -> Episode {
        self.episode
    }

    /// The task state after the last step.
    pub fn state(&self) -> &TaskState {
        &self.state
    }

    /// The label.
    pub fn label(&self) -> &GraspLabel {
        &self.label
    }

    /// The goal.
    pub fn goal(&self) -> &GraspGoal {
        &self.goal
    }

    /// The world (read-only: contacts, table contact, keypoints).
    pub fn world(&self) -> &HandWorld {
        &self.world
    }

    /// The task settings.
    pub fn config(&self) -> &GraspTaskConfig {
        &self.config
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_schedule_names_the_phase_of_every_step() {
        let mut task = GraspTaskConfig::default();
        let test = Episode::StabilityTest {
            grasp_steps: 2,
            test_steps: 3,
        };
        let phases: Vec<Phase> = (0..5).map(|k| test.phase_at(k, &task)).collect();
        use Phase::{Grasp, Motion, Test};
        assert_eq!(phases, [Grasp, Grasp, Test, Test, Test]);
        assert_eq!(test.steps(&task), 5);
        // A training episode stays in the grasp phase unless it has a test or motion phase.
        task.grasp_steps = 3;
        task.trail_steps = 2;
        task.motion.steps = 0;
        task.test_phase_in_training = false;
        assert_eq!(Episode::Training.steps(&task), 5);
        assert_eq!(Episode::Training.phase_at(4, &task), Grasp);
        task.test_phase_in_training = true;
        assert_eq!(Episode::Training.phase_at(3, &task), Test);
        task.motion.steps = 4;
        assert_eq!(Episode::Training.steps(&task), 7);
        assert_eq!(Episode::Training.phase_at(2, &task), Grasp);
        assert_eq!(Episode::Training.phase_at(3, &task), Motion);
        let motion = Episode::Motion {
            grasp_steps: 0,
            motion_steps: 2,
            freeze_fingers: true,
            target: Isometry3::identity(),
        };
        assert_eq!(motion.phase_at(0, &task), Motion);
        assert_eq!(motion.steps(&task), 2);
    }
}
