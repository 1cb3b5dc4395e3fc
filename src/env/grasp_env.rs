//! One D-Grasp episode on one label: reset with noise, residual actions with wrist guidance,
//! features and reward — the reference's `reset_state`, `step` and `updateObservation`. The
//! episode's kind, chosen at reset ([`Episode`]), decides its phases, and the environment switches
//! them itself: after the grasp phase, test mode (table lowered, wrist frozen and stiffened) for
//! the stability test, or the motion phase toward the object's target pose.

use crate::data::labels::GraspLabel;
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

/// What an episode is for, chosen at reset. Each begins in the grasp phase; after its grasp
/// steps the environment switches to the phase the kind names.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Episode {
    /// Training: `task.grasp_steps` of grasp, then, when `task.motion.steps > 0`, the motion
    /// phase toward the target set by [`GraspEnv::set_motion_target`], the fingers frozen as
    /// `task.motion.freeze_fingers` says; else, with `task.test_phase_in_training`, test mode.
    Training,
    /// The stability test: `grasp_steps` of grasp (or of GT+PD settle), then test mode.
    StabilityTest {
        /// Control steps before test mode.
        grasp_steps: usize,
    },
    /// Motion evaluation: `grasp_steps` of grasp, then the motion phase toward the target set
    /// by [`GraspEnv::set_motion_target`].
    Motion {
        /// Control steps before the motion phase.
        grasp_steps: usize,
        /// Hold the fingers at their pose at the switch ("static grasp").
        freeze_fingers: bool,
    },
}

/// What one step returns.
#[derive(Clone, Copy, Debug)]
pub struct StepOutcome {
    /// The reward terms and total of this step.
    pub reward: RewardTerms,
    /// The simulation became non-finite: the episode was reset (the caller counts it).
    pub reset_after_nan: bool,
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
    /// The phase the last step was taken in (grasp before the first).
    last_step_phase: Phase,
}

impl GraspEnv {
    /// Binds `world` to `label` with its object (`object` built by the caller from the label).
    pub fn new(
        mut world: HandWorld,
        label: GraspLabel,
        object: &ObjectSpec,
        config: GraspTaskConfig,
        limits: Vec<[f64; 2]>,
    ) -> Result<Self, SimError> {
        world.set_object(Some(object));
        let goal = GraspGoal::from_label(&label);
        let impulse_scale = config.impulse_reference_dt / world.config().dt;
        let state = TaskState::read(&world, &goal, Vector3::zeros(), impulse_scale);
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
            last_step_phase: Phase::Grasp,
            label,
        };
        env.reset(Episode::Training, None)?;
        Ok(env)
    }

    /// Starts an episode of kind `episode` at the label's initial state; with `rng`, the
    /// reference's noise is added (wrist x, y uniform ±`reset_noise_xy`, z + `reset_offset_z`,
    /// every rotation coordinate uniform ±`reset_noise_rotation`).
    pub fn reset(&mut self, episode: Episode, rng: Option<&mut Xorshift>) -> Result<(), SimError> {
        self.episode = episode;
        self.reset_to_start(rng)?;
        self.switch_phase_when_due();
        Ok(())
    }

    /// Starts an episode of kind `episode` at the label's grasp configuration (base at the
    /// label's wrist pose, wrist coordinates 0, fingers at the label) with the object at its
    /// grasp pose, and holds that configuration by PD (the GT+PD baseline).
    pub fn reset_at_label(&mut self, episode: Episode) -> Result<(), SimError> {
        self.start_at_label(episode, true)
    }

    /// Starts an episode of kind `episode` at the label's grasp configuration with the object at
    /// its grasp pose, as [`Self::reset_at_label`], but controlled by the actions from there
    /// (the start-state curriculum's starts; a zero action holds the label pose).
    pub fn reset_at_label_pose(&mut self, episode: Episode) -> Result<(), SimError> {
        self.start_at_label(episode, false)
    }

    /// The label's grasp configuration and object grasp pose as the episode's start; `hold`
    /// fixes the PD targets there.
    fn start_at_label(&mut self, episode: Episode, hold: bool) -> Result<(), SimError> {
        self.episode = episode;
        let q = self.label.grasp_qpos.clone();
        self.place(&q, self.label.object_grasp_pose, hold)?;
        self.switch_phase_when_due();
        Ok(())
    }

    /// Coordinate `k` (≥ 6, rad) of the fingers an episode starts with, before noise.
    pub fn initial_finger(&self, k: usize) -> f64 {
        match self.config.initial_fingers {
            InitialFingers::Label => self.label.initial_qpos[k],
            InitialFingers::Flat => 0.0,
        }
    }

    /// The label's initial state (fingers per `task.initial_fingers`), with the reference's
    /// noise when `rng` is given.
    fn reset_to_start(&mut self, rng: Option<&mut Xorshift>) -> Result<(), SimError> {
        let mut init = self.label.initial_qpos.clone();
        for (k, v) in init.iter_mut().enumerate().skip(6) {
            *v = self.initial_finger(k);
        }
        if let Some(rng) = rng {
            let c = &self.config;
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
        self.motion_target = self.label.object_grasp_pose.isometry();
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
                let target = self.motion_target;
                self.reset(self.episode, None)?;
                self.motion_target = target;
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
            motion_reward,
        })
    }

    /// The action (in units of the action scale) that puts the PD targets at `r`'s base
    /// controller's plus `bound · tanh(policy)`.
    fn around_base(&self, r: &BaseResidual, policy: &[f32]) -> Vec<f32> {
        let mut a = r.base.action(self);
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
    /// names (a training episode without a motion phase stays in the grasp phase).
    fn switch_phase_when_due(&mut self) {
        if self.phase != Phase::Grasp {
            return;
        }
        match self.episode {
            Episode::Training => {
                if self.step != self.config.grasp_steps {
                    return;
                }
                let motion = &self.config.motion;
                if motion.steps > 0 {
                    self.enter_motion_mode(motion.freeze_fingers);
                } else if self.config.test_phase_in_training {
                    self.enter_test_mode();
                }
            }
            Episode::StabilityTest { grasp_steps } => {
                if self.step == grasp_steps {
                    self.enter_test_mode();
                }
            }
            Episode::Motion {
                grasp_steps,
                freeze_fingers,
            } => {
                if self.step == grasp_steps {
                    self.enter_motion_mode(freeze_fingers);
                }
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

    /// Sets the object's target pose (world) ahead of the motion phase, so that controllers
    /// that observe it see it from the first step; a reset clears it.
    pub fn set_motion_target(&mut self, target: Isometry3<f64>) {
        self.motion_target = target;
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
