//! The physics world of one environment: the hand, the reference's table, the ground, and one
//! object, stepped by rapier with PD control on all hand coordinates.
//!
//! Frames and units: world frame z up (m, rad, kg, s). Hand coordinates q are the model's (51 for
//! MANO, data README order), relative to the hand base, which sits at the episode's initial
//! wrist pose (as in the reference). Object poses are world-frame position + unit quaternion.

use crate::sim::articulation::{
    build_hand, ArticulationKind, HandArticulation, HandMaterial, LinkPlacement, GROUP_HAND,
    GROUP_OBJECT, GROUP_STATIC,
};
use crate::sim::convert::{glam_from_vec, iso_from_pose, pose_from_iso, vec_from_glam};
use crate::sim::hand_model::HandModel;
use crate::sim::kinematics::Kinematics;
use crate::sim::object::{ObjectInertia, ObjectSpec};
use crate::sim::rotation::{euler_xyz_to_matrix, euler_xyz_to_quat, matrix_to_euler_xyz};
use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, UnitQuaternion, Vector3};
use rapier3d::prelude::*;
use std::collections::HashMap;

/// The reference table: a static box 2 × 1 × 0.5 m centred at (1.25, 0, 0.25).
pub const TABLE_CENTER: [f64; 3] = [1.25, 0.0, 0.25];
/// Half extents of the reference table (m).
pub const TABLE_HALF_EXTENTS: [f64; 3] = [1.0, 0.5, 0.25];
/// Height of the table top (m).
pub const TABLE_TOP_Z: f64 = 0.5;
/// Centre height (m) of the lowered table: the reference's test moves the box to
/// `setPosition(1.25, 0, 0.0)` (`dgrasp_test/Environment.hpp:772`), so its top drops from 0.5 to
/// 0.25 m and a dropped object lands on it.
pub const LOWERED_TABLE_CENTER_Z: f64 = 0.0;

/// PD gains: τ = kp (q_ref − q) − kd q̇, per coordinate group.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PdGains {
    /// Wrist translation stiffness (N/m).
    pub kp_translation: f64,
    /// Wrist translation damping (N·s/m).
    pub kd_translation: f64,
    /// Rotation stiffness, wrist and fingers (N·m/rad).
    pub kp_rotation: f64,
    /// Rotation damping, wrist and fingers (N·m·s/rad).
    pub kd_rotation: f64,
}

impl PdGains {
    /// The reference's training gains: kp 50 / kd 0.1 (translation), kp 50 / kd 0.2 (rotations).
    pub const REFERENCE: PdGains = PdGains {
        kp_translation: 50.0,
        kd_translation: 0.1,
        kp_rotation: 50.0,
        kd_rotation: 0.2,
    };
}

/// Simulation settings.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimConfig {
    /// Which rapier articulation represents the hand.
    pub articulation: ArticulationKind,
    /// Physics step (s).
    pub dt: f64,
    /// Physics steps per control step.
    pub substeps: usize,
    /// rapier solver iterations per physics step.
    pub solver_iterations: usize,
    /// rapier internal PGS passes per solver iteration.
    pub internal_pgs_iterations: usize,
    /// PD gains at reset.
    pub gains: PdGains,
    /// Friction coefficient of every collider (reference: 0.8).
    pub friction: f64,
    /// Restitution of every collider (reference: 0).
    pub restitution: f64,
    /// Whether the description's joint `<dynamics damping>` is added to the PD damping.
    pub passive_damping: bool,
    /// Object inertia model.
    pub object_inertia: ObjectInertia,
    /// Gravity along −z (m/s²).
    pub gravity: f64,
    /// A contact point counts as touching when its signed distance is at most this (m).
    pub touch_distance: f64,
    /// Contact constraint settings of the solver. A config without them reads as rapier's
    /// defaults, which every config written before they existed was run with.
    #[serde(default)]
    pub contact: ContactSolverConfig,
}

/// How rapier's contact constraints treat penetration (its defaults, in m and m/s, unless set).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ContactSolverConfig {
    /// Penetration depth left uncorrected (m; rapier default 0.005).
    pub allowed_penetration: f64,
    /// Largest velocity with which penetration is pushed out (m/s; rapier default 3).
    pub max_corrective_velocity: f64,
    /// Natural frequency of the contact spring that resolves penetration between moving bodies
    /// (Hz; rapier 30; contacts with the fixed table keep rapier's 60 Hz).
    pub natural_frequency: f64,
    /// Damping ratio of that spring (rapier default 10).
    pub damping_ratio: f64,
    /// Distance at which speculative contacts are generated (m; rapier default 0.02).
    pub prediction_distance: f64,
}

impl Default for ContactSolverConfig {
    fn default() -> Self {
        let p = IntegrationParameters::default();
        // rapier's f32 values as the decimals they are written as (0.005, not 0.00499999988…),
        // so configs read cleanly; converting back to f32 gives rapier's value exactly.
        let decimal = |x: f32| -> f64 { x.to_string().parse().expect("f32 display parses") };
        Self {
            allowed_penetration: decimal(p.normalized_allowed_linear_error),
            max_corrective_velocity: decimal(p.normalized_max_corrective_velocity),
            natural_frequency: decimal(p.contact_softness.natural_frequency),
            damping_ratio: decimal(p.contact_softness.damping_ratio),
            prediction_distance: decimal(p.normalized_prediction_distance),
        }
    }
}

impl ContactSolverConfig {
    /// The fast articulation's default contact spring, calibrated on GT+PD against the paper's
    /// baselines on all three label sources: natural frequency 40 Hz and damping ratio 5, the
    /// rest rapier's. rapier's contact spring is mass-scaled (stiffness ≈ effective mass ×
    /// (2π f)²): at its 30 Hz a 3 g fingertip yields ≈ 110 N/m, at 40 Hz ≈ 190 N/m, at 100 Hz
    /// ≈ 1,200 N/m. Measured (`docs/RESULTS.md`, GT+PD calibration, 2026-12-15): at 40 Hz GT+PD
    /// holds 0.351 / 0.416 (DexYCB MC train / test), 0.253 / 0.295 (GraspTTA), 0.711 / 0.700
    /// (HO3D ContactOpt) against the paper's 0.31 / 0.35, 0.25 / 0.24, 0.67 / 0.60, in the
    /// paper's order; at 100 Hz the MC labels hold 0.423 / 0.480, at 30 Hz 0.279.
    pub fn calibrated() -> Self {
        Self {
            natural_frequency: 40.0,
            damping_ratio: 5.0,
            ..Self::default()
        }
    }
}

impl Default for SimConfig {
    /// The fast articulation ([`SimConfig::fast`]).
    fn default() -> Self {
        Self::fast()
    }
}

/// `Ok` when `v` lies in `[lo, hi]` (NaN never does), else the key, the range and the value.
pub fn check_range(key: &str, v: f64, lo: f64, hi: f64, unit: &str) -> Result<(), String> {
    if v >= lo && v <= hi {
        Ok(())
    } else {
        Err(format!("{key}: expected {lo} to {hi} {unit}, got {v}"))
    }
}

/// `Ok` when `v` is positive and at most `hi` (NaN never is), else the key, the range and the
/// value.
pub fn check_positive(key: &str, v: f64, hi: f64, unit: &str) -> Result<(), String> {
    if v > 0.0 && v <= hi {
        Ok(())
    } else {
        Err(format!(
            "{key}: expected a positive value up to {hi} {unit}, got {v}"
        ))
    }
}

/// `Ok` when the count `v` lies in `[lo, hi]`, else the key, the range and the value.
pub fn check_count(key: &str, v: usize, lo: usize, hi: usize) -> Result<(), String> {
    if (lo..=hi).contains(&v) {
        Ok(())
    } else {
        Err(format!(
            "{key}: expected a whole number from {lo} to {hi}, got {v}"
        ))
    }
}

impl SimConfig {
    /// Duration of one control step: `dt × substeps` (s).
    pub fn control_dt(&self) -> f64 {
        self.dt * self.substeps as f64
    }

    /// Checks every setting against the range in which the simulation means something; the
    /// error names the key (`sim.…`), what was expected and what was given. A zero or negative
    /// step, for one, would freeze the physics and let every grasp "hold".
    pub fn validate(&self) -> Result<(), String> {
        check_positive("sim.dt", self.dt, 0.1, "s")?;
        check_count("sim.substeps", self.substeps, 1, 1000)?;
        check_count("sim.solver_iterations", self.solver_iterations, 1, 100)?;
        check_count(
            "sim.internal_pgs_iterations",
            self.internal_pgs_iterations,
            1,
            1000,
        )?;
        let g = &self.gains;
        check_range(
            "sim.gains.kp_translation",
            g.kp_translation,
            0.0,
            1e6,
            "N/m",
        )?;
        check_range(
            "sim.gains.kd_translation",
            g.kd_translation,
            0.0,
            1e4,
            "N·s/m",
        )?;
        check_range("sim.gains.kp_rotation", g.kp_rotation, 0.0, 1e6, "N·m/rad")?;
        check_range(
            "sim.gains.kd_rotation",
            g.kd_rotation,
            0.0,
            1e4,
            "N·m·s/rad",
        )?;
        check_range("sim.friction", self.friction, 0.0, 10.0, "")?;
        check_range("sim.restitution", self.restitution, 0.0, 1.0, "")?;
        check_range("sim.gravity", self.gravity, 0.0, 100.0, "m/s²")?;
        check_range("sim.touch_distance", self.touch_distance, 0.0, 0.1, "m")?;
        let c = &self.contact;
        check_range(
            "sim.contact.allowed_penetration",
            c.allowed_penetration,
            0.0,
            0.1,
            "m",
        )?;
        check_range(
            "sim.contact.max_corrective_velocity",
            c.max_corrective_velocity,
            0.0,
            100.0,
            "m/s",
        )?;
        check_positive(
            "sim.contact.natural_frequency",
            c.natural_frequency,
            1e5,
            "Hz",
        )?;
        check_range("sim.contact.damping_ratio", c.damping_ratio, 0.0, 1e3, "")?;
        check_range(
            "sim.contact.prediction_distance",
            c.prediction_distance,
            0.0,
            1.0,
            "m",
        )
    }

    /// The fast articulation: split wrist/finger multibodies with ball joints at the
    /// reference's physics step, dt 2.22 ms × 13 substeps (the reference's 0.03 s control step
    /// holds 13 whole steps, 28.9 ms), one solver iteration with 32 internal PGS passes (they
    /// keep the finger welds tight without rebuilding mass matrices), and the calibrated
    /// contact spring of [`ContactSolverConfig::calibrated`].
    pub fn fast() -> Self {
        Self {
            articulation: ArticulationKind::Fast,
            internal_pgs_iterations: 32,
            contact: ContactSolverConfig::calibrated(),
            ..Self::reference()
        }
    }

    /// The reference's settings on the straightforward 52-link articulation: dt 0.00222 s × 13
    /// substeps (control step ≈ 0.03 s). One rapier solver iteration: each iteration rebuilds
    /// the multibody mass matrix (measured 3.4× slower at 4 iterations with the same holds).
    pub fn reference() -> Self {
        Self {
            articulation: ArticulationKind::Reference,
            dt: 0.00222,
            substeps: 13,
            solver_iterations: 1,
            internal_pgs_iterations: 1,
            gains: PdGains::REFERENCE,
            friction: 0.8,
            restitution: 0.0,
            passive_damping: true,
            object_inertia: ObjectInertia::Identity,
            gravity: 9.81,
            touch_distance: 1e-3,
            contact: ContactSolverConfig::default(),
        }
    }
}

/// Hand state in model coordinates (base-relative, m and rad; velocities m/s and rad/s).
#[derive(Clone, Debug, PartialEq)]
pub struct HandState {
    /// Coordinates q.
    pub q: Vec<f64>,
    /// Coordinate velocities q̇.
    pub qd: Vec<f64>,
}

/// Object state in the world frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ObjectState {
    /// Position (m).
    pub position: [f64; 3],
    /// Orientation quaternion (w, x, y, z).
    pub quaternion: [f64; 4],
    /// Linear velocity (m/s).
    pub linvel: [f64; 3],
    /// Angular velocity (rad/s).
    pub angvel: [f64; 3],
}

impl ObjectState {
    /// An object at rest at `position` with orientation `quaternion` (w, x, y, z).
    pub fn at_rest(position: [f64; 3], quaternion: [f64; 4]) -> Self {
        Self {
            position,
            quaternion,
            linvel: [0.0; 3],
            angvel: [0.0; 3],
        }
    }
}

/// Per contact link: contact with the object during the last physics step.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ContactReport {
    /// Whether each contact link touches the object.
    pub touching: Vec<bool>,
    /// Norm of the total contact impulse (normal and friction) on each contact link (N·s).
    pub impulse: Vec<f64>,
    /// Whether the object touches the table box (the reference's slip contact counts the box
    /// only, `dgrasp_test/Environment.hpp:703-727`; the ground does not count).
    pub object_touches_table: bool,
}

/// A problem that stops a step or a reset.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SimError {
    /// A non-finite input value.
    #[error("non-finite {what} at coordinate {index} ({value})")]
    NonFiniteInput {
        /// Which input (target, state, feed-forward …).
        what: &'static str,
        /// Coordinate index.
        index: usize,
        /// The value.
        value: f64,
    },
    /// An input vector of the wrong length.
    #[error("{what}: expected {expected} values, got {got}")]
    WrongLength {
        /// Which input.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Given length.
        got: usize,
    },
    /// The simulation produced a non-finite state; the caller should reset.
    #[error("the simulation state became non-finite ({0})")]
    NonFiniteState(&'static str),
    /// An operation that needs an object, without one.
    #[error("no object in the world")]
    NoObject,
    /// The hand description cannot be built as the requested articulation.
    #[error("unsupported hand description: {0}")]
    UnsupportedModel(String),
}

/// All rapier state of one world; cloned to reset exactly.
#[derive(Clone)]
struct PhysicsState {
    islands: IslandManager,
    broad_phase: DefaultBroadPhase,
    narrow_phase: NarrowPhase,
    bodies: RigidBodySet,
    colliders: ColliderSet,
    impulse_joints: ImpulseJointSet,
    multibody_joints: MultibodyJointSet,
    soft_bodies: SoftBodySet,
}

/// Handles of the object in the world.
#[derive(Clone, Copy, Debug)]
struct ObjectHandles {
    body: RigidBodyHandle,
    collider: ColliderHandle,
}

/// One simulated environment: hand, table, ground and (optionally) one object.
pub struct HandWorld {
    config: SimConfig,
    params: IntegrationParameters,
    pipeline: PhysicsPipeline,
    ccd: CCDSolver,
    state: PhysicsState,
    pristine: PhysicsState,
    hand: HandArticulation,
    /// The base pose given at the last reset (f64, as the caller gave it).
    base: Isometry3<f64>,
    kin: Kinematics,
    table: RigidBodyHandle,
    table_collider: ColliderHandle,
    object: Option<ObjectHandles>,
    collider_part: HashMap<ColliderHandle, usize>,
    targets: Vec<f64>,
    feedforward: Vec<f64>,
    gains: PdGains,
    contacts: ContactReport,
    num_dofs: usize,
    keypoint_links: Vec<usize>,
}

impl HandWorld {
    /// Builds the world: the hand (base at the origin until [`Self::reset`]), table, ground.
    /// Fails only when the description cannot be built as the configured articulation.
    pub fn new(model: &HandModel, config: SimConfig) -> Result<Self, SimError> {
        let mut st = PhysicsState {
            islands: IslandManager::new(),
            broad_phase: DefaultBroadPhase::default(),
            narrow_phase: NarrowPhase::new(),
            bodies: RigidBodySet::new(),
            colliders: ColliderSet::new(),
            impulse_joints: ImpulseJointSet::new(),
            multibody_joints: MultibodyJointSet::new(),
            soft_bodies: SoftBodySet::new(),
        };
        let material = HandMaterial {
            friction: config.friction as f32,
            restitution: config.restitution as f32,
        };
        let hand = build_hand(
            model,
            config.articulation,
            &Isometry3::identity(),
            material,
            &mut st.bodies,
            &mut st.colliders,
            &mut st.impulse_joints,
            &mut st.multibody_joints,
        )
        .map_err(SimError::UnsupportedModel)?;

        let static_groups = InteractionGroups::new(
            GROUP_STATIC,
            GROUP_HAND | GROUP_OBJECT,
            InteractionTestMode::And,
        );
        let table = st.bodies.insert(
            RigidBodyBuilder::fixed()
                .translation(Vector::new(
                    TABLE_CENTER[0] as f32,
                    TABLE_CENTER[1] as f32,
                    TABLE_CENTER[2] as f32,
                ))
                .build(),
        );
        let table_collider = st.colliders.insert_with_parent(
            ColliderBuilder::cuboid(
                TABLE_HALF_EXTENTS[0] as f32,
                TABLE_HALF_EXTENTS[1] as f32,
                TABLE_HALF_EXTENTS[2] as f32,
            )
            .friction(config.friction as f32)
            .restitution(config.restitution as f32)
            .collision_groups(static_groups)
            .build(),
            table,
            &mut st.bodies,
        );
        // The reference world also has a ground plane at z = 0.
        let ground = st.bodies.insert(
            RigidBodyBuilder::fixed()
                .translation(Vector::new(0.0, 0.0, -0.5))
                .build(),
        );
        st.colliders.insert_with_parent(
            ColliderBuilder::cuboid(50.0, 50.0, 0.5)
                .friction(config.friction as f32)
                .restitution(config.restitution as f32)
                .collision_groups(static_groups)
                .build(),
            ground,
            &mut st.bodies,
        );

        let mut collider_part = HashMap::new();
        for (part, cols) in hand.contact_colliders.iter().enumerate() {
            for c in cols {
                collider_part.insert(*c, part);
            }
        }
        let num_dofs = hand.dofs.len();
        let n_parts = hand.contact_colliders.len();
        let mut params = IntegrationParameters::default();
        apply_params(&mut params, &config);
        let mut world = Self {
            gains: config.gains,
            config,
            params,
            pipeline: PhysicsPipeline::new(),
            ccd: CCDSolver::new(),
            pristine: st.clone(),
            state: st,
            hand,
            base: Isometry3::identity(),
            kin: Kinematics::new(model),
            table,
            table_collider,
            object: None,
            collider_part,
            targets: vec![0.0; num_dofs],
            feedforward: vec![0.0; num_dofs],
            contacts: ContactReport {
                touching: vec![false; n_parts],
                impulse: vec![0.0; n_parts],
                object_touches_table: false,
            },
            num_dofs,
            keypoint_links: model
                .keypoints
                .iter()
                .map(|k| model.link_index(&k.link).expect("validated"))
                .collect(),
        };
        world.finish_kinematics();
        world.pristine = world.state.clone();
        Ok(world)
    }

    /// The simulation settings.
    pub fn config(&self) -> &SimConfig {
        &self.config
    }

    /// Number of hand coordinates.
    pub fn num_dofs(&self) -> usize {
        self.num_dofs
    }

    /// Replaces the object (or removes it with `None`) without rebuilding the hand. The new
    /// object sits at the origin until [`Self::reset`] places it.
    pub fn set_object(&mut self, spec: Option<&ObjectSpec>) {
        self.state = self.pristine.clone();
        if let Some(old) = self.object.take() {
            let st = &mut self.state;
            st.bodies.remove(
                old.body,
                &mut st.islands,
                &mut st.colliders,
                &mut st.impulse_joints,
                &mut st.multibody_joints,
                &mut st.soft_bodies,
                true,
            );
        }
        if let Some(spec) = spec {
            let shape = spec.shape();
            let mprops = spec.mass_properties(&shape);
            let st = &mut self.state;
            let body = st.bodies.insert(
                RigidBodyBuilder::dynamic()
                    .can_sleep(false)
                    .additional_mass_properties(mprops)
                    .angular_damping(0.0)
                    .linear_damping(0.0)
                    .build(),
            );
            let groups = InteractionGroups::new(
                GROUP_OBJECT,
                GROUP_HAND | GROUP_STATIC,
                InteractionTestMode::And,
            );
            let collider = st.colliders.insert_with_parent(
                ColliderBuilder::new(shape)
                    .density(0.0)
                    .friction(self.config.friction as f32)
                    .restitution(self.config.restitution as f32)
                    .collision_groups(groups)
                    .build(),
                body,
                &mut st.bodies,
            );
            self.object = Some(ObjectHandles { body, collider });
        }
        self.pristine = self.state.clone();
    }

    /// Whether an object is present.
    pub fn has_object(&self) -> bool {
        self.object.is_some()
    }

    /// Resets exactly: the world as built (object included), the hand base at `base_pose`
    /// (world), the hand at `hand`, the object at `object` (ignored without an object), the table
    /// up, the targets at `hand.q`, gains from the config, no feed-forward. The same reset and
    /// the same targets afterwards give bit-identical trajectories.
    pub fn reset(
        &mut self,
        base_pose: &Isometry3<f64>,
        hand: &HandState,
        object: Option<&ObjectState>,
    ) -> Result<(), SimError> {
        check_vector("state q", &hand.q, self.num_dofs)?;
        check_vector("state q̇", &hand.qd, self.num_dofs)?;
        if let Some(o) = object {
            for (i, v) in o
                .position
                .iter()
                .chain(&o.quaternion)
                .chain(&o.linvel)
                .chain(&o.angvel)
                .enumerate()
            {
                if !v.is_finite() {
                    return Err(SimError::NonFiniteInput {
                        what: "object state",
                        index: i,
                        value: *v,
                    });
                }
            }
        }
        self.state = self.pristine.clone();
        self.base = *base_pose;
        self.state.bodies[self.hand.base].set_position(pose_from_iso(base_pose), true);
        for &idx in &self.hand.multibodies {
            let mb = self
                .state
                .multibody_joints
                .get_multibody_mut(idx)
                .expect("hand multibody");
            let mut disp = vec![0.0f32; mb.ndofs()];
            let mut vel = vec![0.0f32; mb.ndofs()];
            for (slot, (&q, &qd)) in self.hand.dofs.iter().zip(hand.q.iter().zip(&hand.qd)) {
                if slot.multibody == idx && slot.ball.is_none() {
                    disp[slot.velocity_index] = q as f32;
                    vel[slot.velocity_index] = qd as f32;
                }
            }
            for ball in self.hand.balls.iter().filter(|b| b.multibody == idx) {
                let e = ball.dofs.map(|d| hand.q[d]);
                let rate = Vector3::from(ball.dofs.map(|d| hand.qd[d]));
                // From identity, one displacement by the rotation vector sets the joint rotation.
                let rotvec = euler_xyz_to_quat(e).scaled_axis();
                let omega = euler_rate_map(e) * rate;
                for k in 0..3 {
                    disp[ball.velocity_index + k] = rotvec[k] as f32;
                    vel[ball.velocity_index + k] = omega[k] as f32;
                }
            }
            mb.apply_displacements(&disp);
            mb.generalized_velocity_mut().copy_from_slice(&vel);
        }
        if let (Some(h), Some(o)) = (self.object, object) {
            let rb = &mut self.state.bodies[h.body];
            let iso = Isometry3::from_parts(
                nalgebra::Translation3::from(Vector3::from(o.position)),
                crate::sim::rotation::quat_from_wxyz(o.quaternion),
            );
            rb.set_position(pose_from_iso(&iso), true);
            rb.set_linvel(glam_from_vec(&Vector3::from(o.linvel)), true);
            rb.set_angvel(glam_from_vec(&Vector3::from(o.angvel)), true);
        }
        self.finish_kinematics();
        self.set_finger_base_velocities(base_pose, hand);
        self.targets.copy_from_slice(&hand.q);
        self.feedforward.fill(0.0);
        self.gains = self.config.gains;
        for (t, b) in self
            .contacts
            .touching
            .iter_mut()
            .zip(self.contacts.impulse.iter_mut())
        {
            *t = false;
            *b = 0.0;
        }
        self.contacts.object_touches_table = false;
        Ok(())
    }

    /// Forward kinematics of every hand multibody into the bodies: the wrist first, then each
    /// finger base placed on the palm, then the fingers.
    fn finish_kinematics(&mut self) {
        let st = &mut self.state;
        let wrist = st
            .multibody_joints
            .get_multibody_mut(self.hand.multibodies[0])
            .expect("hand multibody");
        wrist.forward_kinematics(&st.bodies, true);
        wrist.update_rigid_bodies(&mut st.bodies, true);
        let palm = *st.bodies[self.hand.bodies[self.hand.palm]].position();
        for base in &self.hand.finger_bases {
            st.bodies[base.body].set_position(palm * pose_from_iso(&base.in_palm), true);
            let mb = st
                .multibody_joints
                .get_multibody_mut(base.multibody)
                .expect("finger multibody");
            mb.forward_kinematics(&st.bodies, true);
            mb.update_rigid_bodies(&mut st.bodies, true);
        }
        // Colliders follow their bodies at the next step; update them now for queries.
        for h in self
            .hand
            .colliders
            .iter()
            .chain(self.object.iter().map(|o| &o.collider))
        {
            let parent = st.colliders[*h]
                .parent()
                .expect("hand/object colliders have a parent");
            let body_pose = *st.bodies[parent].position();
            let c = &mut st.colliders[*h];
            let local = *c.position_wrt_parent().expect("attached collider");
            c.set_position(body_pose * local);
        }
    }

    /// A reset state's finger bases move with the palm: their free-root velocities are the
    /// palm's rigid motion at their origin (from forward kinematics, by finite difference).
    fn set_finger_base_velocities(&mut self, base_pose: &Isometry3<f64>, hand: &HandState) {
        if self.hand.finger_bases.is_empty() || hand.qd.iter().all(|&v| v == 0.0) {
            return;
        }
        let h = 1e-6;
        let ahead: Vec<f64> = hand
            .q
            .iter()
            .zip(&hand.qd)
            .map(|(q, v)| q + v * h)
            .collect();
        let palm_link = self
            .hand
            .placements
            .iter()
            .position(|p| matches!(p, LinkPlacement::InBody(b, _) if *b == self.hand.palm))
            .expect("the palm body holds a link");
        let LinkPlacement::InBody(_, link_in_palm) = self.hand.placements[palm_link] else {
            unreachable!()
        };
        let palm_now = self.kin.link_poses(base_pose, &hand.q)[palm_link] * link_in_palm.inverse();
        let palm_next = self.kin.link_poses(base_pose, &ahead)[palm_link] * link_in_palm.inverse();
        let omega = (palm_next.rotation * palm_now.rotation.inverse()).scaled_axis() / h;
        for base in &self.hand.finger_bases {
            let origin_now = palm_now * base.in_palm * Point3::origin();
            let origin_next = palm_next * base.in_palm * Point3::origin();
            let v = (origin_next - origin_now) / h;
            let mb = self
                .state
                .multibody_joints
                .get_multibody_mut(base.multibody)
                .expect("finger multibody");
            let mut vel = mb.generalized_velocity_mut();
            for k in 0..3 {
                vel[k] = v[k] as f32;
                vel[3 + k] = omega[k] as f32;
            }
        }
    }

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

    /// Sets a constant generalized feed-forward force per coordinate (N or N·m), added to the PD.
    pub fn set_feedforward(&mut self, force: &[f64]) -> Result<(), SimError> {
        check_vector("feed-forward", force, self.num_dofs)?;
        self.feedforward.copy_from_slice(force);
        Ok(())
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

    /// The PD gains in force.
    pub fn gains(&self) -> PdGains {
        self.gains
    }

    /// Lowers the table to [`LOWERED_TABLE_CENTER_Z`] (the stability test), or puts it back.
    pub fn set_table_lowered(&mut self, lowered: bool) {
        let z = if lowered {
            LOWERED_TABLE_CENTER_Z
        } else {
            TABLE_CENTER[2]
        };
        let pose = Pose::from_translation(Vector::new(
            TABLE_CENTER[0] as f32,
            TABLE_CENTER[1] as f32,
            z as f32,
        ));
        self.state.bodies[self.table].set_position(pose, true);
    }

    /// Writes the PD law into rapier's implicit joint springs and damping:
    /// spring k = kp with rest q_ref + f_ff / kp (so the spring adds the feed-forward force),
    /// damping kd (+ the description's passive damping when enabled).
    fn apply_pd(&mut self) {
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
    fn aim_ball_springs(&mut self) {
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

    /// Advances one control step (`substeps` physics steps) with the current targets. A
    /// non-finite state afterwards is reported; the world must then be reset.
    pub fn step_control(&mut self) -> Result<(), SimError> {
        self.apply_pd();
        for _ in 0..self.config.substeps {
            if !self.hand.balls.is_empty() {
                self.aim_ball_springs();
            }
            self.step_physics();
        }
        self.update_contacts();
        self.check_finite()
    }

    fn step_physics(&mut self) {
        let st = &mut self.state;
        let gravity = Vector::new(0.0, 0.0, -self.config.gravity as f32);
        self.pipeline.step(
            gravity,
            &self.params,
            &mut st.islands,
            &mut st.broad_phase,
            &mut st.narrow_phase,
            &mut st.bodies,
            &mut st.colliders,
            &mut st.impulse_joints,
            &mut st.multibody_joints,
            &mut st.soft_bodies,
            &mut self.ccd,
            &(),
            &(),
        );
    }

    fn check_finite(&self) -> Result<(), SimError> {
        for &idx in &self.hand.multibodies {
            let mb = self.multibody(idx);
            if mb.generalized_velocity().iter().any(|v| !v.is_finite()) {
                return Err(SimError::NonFiniteState("hand velocity"));
            }
            if mb.links().any(|l| {
                l.joint().coords().iter().any(|c| !c.is_finite())
                    || !l.joint().joint_rot().is_finite()
            }) {
                return Err(SimError::NonFiniteState("hand coordinates"));
            }
        }
        if let Some(o) = self.object {
            let rb = &self.state.bodies[o.body];
            if !rb.position().is_finite() || !rb.linvel().is_finite() || !rb.angvel().is_finite() {
                return Err(SimError::NonFiniteState("object"));
            }
        }
        Ok(())
    }

    fn update_contacts(&mut self) {
        self.contacts.touching.fill(false);
        self.contacts.impulse.fill(0.0);
        self.contacts.object_touches_table = false;
        let Some(o) = self.object else { return };
        let touch = self.config.touch_distance as f32;
        for pair in self.state.narrow_phase.contact_pairs_with(o.collider) {
            let other = if pair.collider1 == o.collider {
                pair.collider2
            } else {
                pair.collider1
            };
            let mut touching = false;
            let mut impulse = 0.0f64;
            for m in pair.solver_manifolds() {
                for p in &m.points {
                    if p.dist <= touch {
                        touching = true;
                    }
                    let t = p.data.tangent_impulse;
                    impulse += ((p.data.impulse as f64).powi(2)
                        + (t[0] as f64).powi(2)
                        + (t[1] as f64).powi(2))
                    .sqrt();
                }
            }
            if let Some(&part) = self.collider_part.get(&other) {
                self.contacts.touching[part] |= touching;
                self.contacts.impulse[part] += impulse;
            } else if other == self.table_collider && touching {
                self.contacts.object_touches_table = true;
            }
        }
    }

    fn multibody(&self, idx: MultibodyIndex) -> &Multibody {
        self.state
            .multibody_joints
            .get_multibody(idx)
            .expect("hand multibody")
    }

    /// Euler angles of every ball joint now.
    fn ball_angles(&self) -> Vec<[f64; 3]> {
        self.hand
            .balls
            .iter()
            .map(|b| {
                ball_euler(
                    self.multibody(b.multibody)
                        .link(b.link)
                        .expect("link")
                        .joint(),
                )
            })
            .collect()
    }

    /// Current hand coordinates q (model order, base-relative).
    pub fn q(&self) -> Vec<f64> {
        let angles = self.ball_angles();
        self.hand
            .dofs
            .iter()
            .map(|s| match s.ball {
                Some(b) => angles[b][s.axis - 3],
                None => self
                    .multibody(s.multibody)
                    .link(s.link)
                    .expect("link")
                    .joint()
                    .coords()[s.axis] as f64,
            })
            .collect()
    }

    /// Current hand coordinate velocities q̇ (ball joints: Euler rates from their angular
    /// velocity).
    pub fn qd(&self) -> Vec<f64> {
        let angles = self.ball_angles();
        let rates: Vec<Vector3<f64>> = self
            .hand
            .balls
            .iter()
            .zip(&angles)
            .map(|(b, e)| {
                let v = self.multibody(b.multibody).generalized_velocity();
                let omega = Vector3::from_fn(|k, _| v[b.velocity_index + k] as f64);
                euler_rate_map(*e)
                    .try_inverse()
                    .map_or(Vector3::zeros(), |m| m * omega)
            })
            .collect();
        self.hand
            .dofs
            .iter()
            .map(|s| match s.ball {
                Some(b) => rates[b][s.axis - 3],
                None => self.multibody(s.multibody).generalized_velocity()[s.velocity_index] as f64,
            })
            .collect()
    }

    /// The hand state (q, q̇).
    pub fn hand_state(&self) -> HandState {
        HandState {
            q: self.q(),
            qd: self.qd(),
        }
    }

    /// World pose of the hand base (the initial wrist frame).
    pub fn base_pose(&self) -> Isometry3<f64> {
        iso_from_pose(self.state.bodies[self.hand.base].position())
    }

    /// World poses of every model link (model link order).
    pub fn link_poses(&self) -> Vec<Isometry3<f64>> {
        let angles = self.ball_angles();
        let body = |b: usize| iso_from_pose(self.state.bodies[self.hand.bodies[b]].position());
        self.hand
            .placements
            .iter()
            .map(|p| match *p {
                LinkPlacement::InBody(b, l_in_b) => body(b) * l_in_b,
                LinkPlacement::BallPartial {
                    body: b,
                    ball,
                    axes,
                } => {
                    // The ball body is the frame after Rx(a)·Ry(b)·Rz(c); undo the later ones.
                    let [_, eb, ec] = angles[ball];
                    let rz = Rotation3::from_axis_angle(&Vector3::z_axis(), ec);
                    let undo = if axes == 2 {
                        rz.inverse()
                    } else {
                        (Rotation3::from_axis_angle(&Vector3::y_axis(), eb) * rz).inverse()
                    };
                    body(b) * UnitQuaternion::from_rotation_matrix(&undo)
                }
            })
            .collect()
    }

    /// World poses of the model's keypoint frames (model keypoint order; the first is the wrist
    /// frame `WRJ0rz` for MANO).
    pub fn keypoint_frames(&self) -> Vec<Isometry3<f64>> {
        let poses = self.link_poses();
        self.keypoint_links.iter().map(|&l| poses[l]).collect()
    }

    /// World positions of the model's keypoints (model keypoint order).
    pub fn keypoints(&self) -> Vec<Point3<f64>> {
        let poses = self.link_poses();
        self.keypoint_links
            .iter()
            .map(|&l| poses[l] * Point3::origin())
            .collect()
    }

    /// Largest distance (m) between a finger base and its weld point on the palm (fast
    /// articulation; 0 for the reference one). The welds are impulse joints: this is their error.
    pub fn max_weld_gap(&self) -> f64 {
        let palm = iso_from_pose(self.state.bodies[self.hand.bodies[self.hand.palm]].position());
        self.hand
            .finger_bases
            .iter()
            .map(|b| {
                let want = palm * b.in_palm * Point3::origin();
                let have = iso_from_pose(self.state.bodies[b.body].position()) * Point3::origin();
                (want - have).norm()
            })
            .fold(0.0, f64::max)
    }

    /// The object's state, if there is an object.
    pub fn object_state(&self) -> Option<ObjectState> {
        let o = self.object?;
        let rb = &self.state.bodies[o.body];
        let iso = iso_from_pose(rb.position());
        let t = iso.translation.vector;
        Some(ObjectState {
            position: [t.x, t.y, t.z],
            quaternion: crate::sim::rotation::quat_to_wxyz(&iso.rotation),
            linvel: vec_from_glam(rb.linvel()).into(),
            angvel: vec_from_glam(rb.angvel()).into(),
        })
    }

    /// Contacts of the last physics step.
    pub fn contacts(&self) -> &ContactReport {
        &self.contacts
    }
}

/// Intrinsic XYZ Euler angles of a ball joint's rotation.
fn ball_euler(joint: &MultibodyJoint) -> [f64; 3] {
    let r = joint.joint_rot();
    let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
        r.w as f64, r.x as f64, r.y as f64, r.z as f64,
    ));
    matrix_to_euler_xyz(q.to_rotation_matrix().matrix())
}

/// E(e): Euler XYZ rates → angular velocity in the joint's parent frame, for
/// R = Rx(a)·Ry(b)·Rz(c): ω = ȧ·x + ḃ·Rx(a)·y + ċ·Rx(a)·Ry(b)·z.
fn euler_rate_map(e: [f64; 3]) -> Matrix3<f64> {
    let rx = euler_xyz_to_matrix([e[0], 0.0, 0.0]);
    let rxy = euler_xyz_to_matrix([e[0], e[1], 0.0]);
    Matrix3::from_columns(&[Vector3::x(), rx * Vector3::y(), rxy * Vector3::z()])
}

fn apply_params(params: &mut IntegrationParameters, config: &SimConfig) {
    params.dt = config.dt as f32;
    params.num_solver_iterations = config.solver_iterations;
    params.num_internal_pgs_iterations = config.internal_pgs_iterations;
    // Recycled contacts misreport impulses across gaps (measured): always recompute.
    params.contact_recycling = false;
    let c = &config.contact;
    params.normalized_allowed_linear_error = c.allowed_penetration as f32;
    params.normalized_max_corrective_velocity = c.max_corrective_velocity as f32;
    params.contact_softness.natural_frequency = c.natural_frequency as f32;
    params.contact_softness.damping_ratio = c.damping_ratio as f32;
    params.normalized_prediction_distance = c.prediction_distance as f32;
}

fn check_vector(what: &'static str, v: &[f64], n: usize) -> Result<(), SimError> {
    if v.len() != n {
        return Err(SimError::WrongLength {
            what,
            expected: n,
            got: v.len(),
        });
    }
    if let Some((index, value)) = v.iter().enumerate().find(|(_, x)| !x.is_finite()) {
        return Err(SimError::NonFiniteInput {
            what,
            index,
            value: *value,
        });
    }
    Ok(())
}
