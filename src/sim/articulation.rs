//! Builds the rapier multibody of a [`HandModel`] and maps its coordinates to the model's.
//!
//! Reference articulation: one rapier multibody whose root is a fixed base body (the hand's root
//! link, placed at the episode's initial wrist pose) and one multibody link per movable joint of
//! the model (52 links for MANO: 3 prismatic + 48 revolute + the base). Links joined by fixed
//! joints are merged into one body (their colliders and masses carried along), so each body frame
//! is the frame of the first link of its group. Masses sit exactly where the description puts
//! them (the reference quirks included: the 0.25 kg palm mass on the x-slider link, zero finger
//! inertias); colliders carry no density.

use crate::sim::convert::pose_from_iso;
use crate::sim::hand_geometry::link_shape;
use crate::sim::hand_model::{HandModel, Inertial, JointKind};
use crate::sim::kinematics::Kinematics;
use crate::sim::rotation::{isometry_from_xyz_rpy, rpy_to_matrix};
use crate::sim::self_collision::{hand_link_groups, SelfCollision};
use nalgebra::{Isometry3, Matrix3, Point3, UnitQuaternion, Vector3};
use rapier3d::prelude::*;

/// Collision group of hand colliders.
pub const GROUP_HAND: Group = Group::GROUP_1;
/// Collision group of the table and the ground.
pub const GROUP_STATIC: Group = Group::GROUP_2;
/// Collision group of the object.
pub const GROUP_OBJECT: Group = Group::GROUP_3;

/// Which rapier articulation represents the hand.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ArticulationKind {
    /// One multibody, one link per movable joint (52 for MANO): straightforward and slow.
    Reference,
    /// Split: the wrist is one multibody (6 unit joints); each finger is its own multibody of
    /// ball joints (one per x-y-z revolute triple of the description) on a dynamic finger base
    /// welded to the palm by an impulse fixed joint. Measured in `docs/sim-design.md`.
    Fast,
}

/// Where one model coordinate lives in the rapier multibodies.
#[derive(Clone, Copy, Debug)]
pub struct DofSlot {
    /// The multibody holding the coordinate.
    pub multibody: MultibodyIndex,
    /// Link index inside the multibody.
    pub link: usize,
    /// Spatial axis of the joint (0..3 linear, 3..6 angular; a ball's x, y, z component).
    pub axis: usize,
    /// Index into the multibody's generalized velocity vector.
    pub velocity_index: usize,
    /// Whether the coordinate is a translation (m) rather than a rotation (rad).
    pub prismatic: bool,
    /// The ball joint (index into [`HandArticulation::balls`]) when the coordinate is one of
    /// its three Euler angles.
    pub ball: Option<usize>,
}

/// A 3-DoF ball joint standing for three revolute joints about x, y, z (fast articulation). Its
/// rotation is read back as intrinsic XYZ Euler angles, the model's coordinates.
#[derive(Clone, Copy, Debug)]
pub struct BallJoint {
    /// The multibody holding the joint.
    pub multibody: MultibodyIndex,
    /// Link index inside the multibody.
    pub link: usize,
    /// Index of its first angular velocity component in the generalized velocity vector.
    pub velocity_index: usize,
    /// The model coordinates of its x, y, z angles.
    pub dofs: [usize; 3],
}

/// A finger base of the fast articulation: the dynamic root of one finger multibody, welded to
/// the palm body.
#[derive(Clone, Copy, Debug)]
pub struct FingerBase {
    /// Its body.
    pub body: RigidBodyHandle,
    /// Its multibody.
    pub multibody: MultibodyIndex,
    /// Its frame in the palm body frame (at the palm's centre of mass).
    pub in_palm: Isometry3<f64>,
}

/// Where a model link is, relative to the simulated bodies.
#[derive(Clone, Copy, Debug)]
pub enum LinkPlacement {
    /// Rigidly in a body (index into [`HandArticulation::bodies`]) at this frame.
    InBody(usize, Isometry3<f64>),
    /// An intermediate link of a ball joint's revolute triple: after its x rotation
    /// (`axes` = 1) or after x and y (`axes` = 2). Its pose follows from the ball body's pose
    /// and the joint's Euler angles.
    BallPartial {
        /// The ball's body.
        body: usize,
        /// Index into [`HandArticulation::balls`].
        ball: usize,
        /// How many of the x, y rotations the link carries.
        axes: usize,
    },
}

/// The hand as built in a rapier world.
#[derive(Clone, Debug)]
pub struct HandArticulation {
    /// Which articulation this is.
    pub kind: ArticulationKind,
    /// The fixed base body (the model's root link).
    pub base: RigidBodyHandle,
    /// Bodies; index 0 is the base.
    pub bodies: Vec<RigidBodyHandle>,
    /// Per model link: where it is.
    pub placements: Vec<LinkPlacement>,
    /// Per model coordinate: where it lives.
    pub dofs: Vec<DofSlot>,
    /// Ball joints (fast articulation only).
    pub balls: Vec<BallJoint>,
    /// Every multibody of the hand; the first is the one rooted at the base.
    pub multibodies: Vec<MultibodyIndex>,
    /// Finger bases (fast articulation only).
    pub finger_bases: Vec<FingerBase>,
    /// The body the fingers attach to (index into `bodies`).
    pub palm: usize,
    /// Per contact link: its colliders.
    pub contact_colliders: Vec<Vec<ColliderHandle>>,
    /// Every hand collider.
    pub colliders: Vec<ColliderHandle>,
    /// Passive joint damping from the description, per coordinate.
    pub passive_damping: Vec<f64>,
}

/// Friction and restitution given to every hand collider, and whether the hand's links collide
/// with each other.
#[derive(Clone, Copy, Debug)]
pub struct HandMaterial {
    /// Coulomb friction coefficient.
    pub friction: f32,
    /// Restitution coefficient.
    pub restitution: f32,
    /// Which hand links collide with each other.
    pub self_collision: SelfCollision,
}

/// Weightless ballast (kg) that makes the fast articulation's welds stiff: shaped like the palm,
/// half on the palm body, half over the finger bases (`docs/sim-design.md`).
pub const WELD_BALLAST_KG: f64 = 0.25;
/// Share of the ballast on the palm body; the rest is split evenly over the finger bases.
pub const PALM_MASS_SHARE: f64 = 0.5;

/// What joins a body to its parent.
#[derive(Clone, Copy, Debug)]
enum BodyJoint {
    Root,
    Unit(usize),
    Ball([usize; 3]),
    FingerBase,
}

/// The rapier sets a hand is inserted into.
pub struct RapierSets<'a> {
    /// Rigid bodies.
    pub bodies: &'a mut RigidBodySet,
    /// Colliders.
    pub colliders: &'a mut ColliderSet,
    /// Impulse joints (the fast articulation's finger-base welds).
    pub impulse_joints: &'a mut ImpulseJointSet,
    /// Multibody joints.
    pub multibodies: &'a mut MultibodyJointSet,
}

/// Inserts the hand into `sets` with the base at `base_pose` (world frame). The fast
/// articulation needs the description's first six coordinates to be the wrist and every later
/// one to belong to an x-y-z revolute triple with coincident origins (the MANO layout); other
/// descriptions get an error naming the joint.
pub fn build_hand(
    model: &HandModel,
    kind: ArticulationKind,
    base_pose: &Isometry3<f64>,
    material: HandMaterial,
    sets: &mut RapierSets,
) -> Result<HandArticulation, String> {
    let fast = kind == ArticulationKind::Fast;
    let layout = group_links(model, fast)?;
    let mut body_mass = body_masses(model, &layout);
    let base_in_palm = if fast {
        add_weld_ballast(model, &layout, &mut body_mass)?
    } else {
        Isometry3::identity()
    };
    let handles = insert_bodies(&layout, fast, base_pose, &body_mass, sets.bodies);
    let (link_colliders, colliders) = insert_colliders(model, &layout, material, &handles, sets)?;
    let joints = insert_joints(model, &layout, &base_in_palm, &handles, sets);
    let located = locate_joints(model, &handles, &joints, &base_in_palm, sets);
    let contact_colliders = model
        .contact_links
        .iter()
        .map(|c| link_colliders[model.link_index(&c.link).expect("validated")].clone())
        .collect();
    Ok(HandArticulation {
        kind,
        base: handles[0],
        bodies: handles,
        placements: layout.placements,
        dofs: located.dofs,
        balls: located.balls,
        multibodies: located.multibodies,
        finger_bases: located.finger_bases,
        palm: layout.palm,
        contact_colliders,
        colliders,
        passive_damping: joints.passive_damping,
    })
}

/// Step 1 of [`build_hand`]: the links grouped into bodies — fixed joints merge a child into
/// its parent's body; in the fast articulation each x-y-z revolute triple after the wrist is one
/// ball body (preceded, at the palm, by a welded finger base).
struct BodyLayout {
    /// Per model link: its body and frame in it.
    placements: Vec<LinkPlacement>,
    /// Per body: what joins it to its parent.
    body_joint: Vec<BodyJoint>,
    /// The palm body (the fingers attach to it).
    palm: usize,
}

fn group_links(model: &HandModel, fast: bool) -> Result<BodyLayout, String> {
    let n_links = model.links.len();
    let root = model.root_link();
    let triples = if fast {
        ball_triples(model)?
    } else {
        Vec::new()
    };
    let mut placements: Vec<Option<LinkPlacement>> = vec![None; n_links];
    placements[root] = Some(LinkPlacement::InBody(0, Isometry3::identity()));
    let mut body_joint = vec![BodyJoint::Root];
    let mut palm = 0;
    let mut dof = 0;
    let mut consumed = vec![false; model.joints.len()];
    let mut n_balls = 0;
    for (ji, j) in model.joints.iter().enumerate() {
        if consumed[ji] {
            continue;
        }
        let p = model.link_index(&j.parent).expect("validated");
        let c = model.link_index(&j.child).expect("validated");
        let Some(LinkPlacement::InBody(pb, p_in_b)) = placements[p] else {
            return Err(format!(
                "joint '{}': its parent link is inside a ball joint's revolute triple",
                j.name
            ));
        };
        if j.kind == JointKind::Fixed {
            let origin = isometry_from_xyz_rpy(j.origin.xyz, j.origin.rpy);
            placements[c] = Some(LinkPlacement::InBody(pb, p_in_b * origin));
            continue;
        }
        if fast && dof >= 6 {
            let Some(t) = triples.iter().find(|t| t[0] == ji).copied() else {
                return Err(format!(
                    "joint '{}': the fast articulation needs x-y-z revolute triples after the wrist",
                    j.name
                ));
            };
            if pb == palm {
                body_joint.push(BodyJoint::FingerBase);
            }
            body_joint.push(BodyJoint::Ball(t));
            let b = body_joint.len() - 1;
            let links: Vec<usize> = t
                .iter()
                .map(|&k| model.link_index(&model.joints[k].child).expect("validated"))
                .collect();
            placements[links[0]] = Some(LinkPlacement::BallPartial {
                body: b,
                ball: n_balls,
                axes: 1,
            });
            placements[links[1]] = Some(LinkPlacement::BallPartial {
                body: b,
                ball: n_balls,
                axes: 2,
            });
            placements[links[2]] = Some(LinkPlacement::InBody(b, Isometry3::identity()));
            consumed[t[1]] = true;
            consumed[t[2]] = true;
            n_balls += 1;
            dof += 3;
        } else {
            body_joint.push(BodyJoint::Unit(ji));
            placements[c] = Some(LinkPlacement::InBody(
                body_joint.len() - 1,
                Isometry3::identity(),
            ));
            dof += 1;
            if dof == 6 {
                palm = body_joint.len() - 1;
            }
        }
    }
    let placements: Vec<LinkPlacement> = placements
        .into_iter()
        .map(|l| l.expect("every link reached"))
        .collect();
    Ok(BodyLayout {
        placements,
        body_joint,
        palm,
    })
}

/// Step 2 of [`build_hand`]: each body's mass properties, as (frame in the body, inertial)
/// parts. Links inside a ball triple join the ball body at their q = 0 frame (coincident
/// origins: identity).
fn body_masses(model: &HandModel, layout: &BodyLayout) -> Vec<Vec<(Isometry3<f64>, Inertial)>> {
    let placements = &layout.placements;
    let mut body_mass: Vec<Vec<(Isometry3<f64>, Inertial)>> =
        vec![Vec::new(); layout.body_joint.len()];
    for (li, link) in model.links.iter().enumerate() {
        if let Some(inertial) = &link.inertial {
            let (b, l_in_b) = match placements[li] {
                LinkPlacement::InBody(b, l) => (b, l),
                LinkPlacement::BallPartial { body, .. } => (body, Isometry3::identity()),
            };
            body_mass[b].push((l_in_b, *inertial));
        }
    }
    body_mass
}

/// Step 2 of [`build_hand`], fast articulation: adds the weightless weld ballast to the palm
/// and finger-base bodies and returns the finger bases' frame in the palm (at the ballast's
/// centre of mass).
fn add_weld_ballast(
    model: &HandModel,
    layout: &BodyLayout,
    body_mass: &mut [Vec<(Isometry3<f64>, Inertial)>],
) -> Result<Isometry3<f64>, String> {
    let BodyLayout {
        placements,
        body_joint,
        palm,
    } = layout;
    let (palm, n_links) = (*palm, model.links.len());
    // The welds need heavy enough finger bases (design notes: 2 g bases let them open by
    // millimetres). The reference's masses stay where they are (its 0.25 kg palm sits on
    // the x slider, so it loads only the x translation); the palm body and the finger
    // bases get a weightless ballast shaped like the palm (its inertial scaled to
    // `WELD_BALLAST_KG`), half on the palm and half over the bases, all at the palm's centre
    // of mass. It adds inertia, not weight.
    let kin = Kinematics::new(model);
    let poses0 = kin.link_poses(&Isometry3::identity(), &vec![0.0; kin.num_dofs()]);
    let palm_link = (0..n_links)
        .find(|&l| matches!(placements[l], LinkPlacement::InBody(b, _) if b == palm))
        .expect("the palm body holds a link");
    let LinkPlacement::InBody(_, palm_link_in_body) = placements[palm_link] else {
        unreachable!()
    };
    let palm_frame0 = poses0[palm_link] * palm_link_in_body.inverse();
    let mut template = Vec::new();
    for (li, link) in model.links.iter().enumerate() {
        if let (Some(inertial), LinkPlacement::InBody(b, _)) = (&link.inertial, placements[li]) {
            if b >= 1 && b <= palm {
                template.push((palm_frame0.inverse() * poses0[li], *inertial));
            }
        }
    }
    let template_mass: f64 = template.iter().map(|(_, i)| i.mass).sum();
    if template_mass <= 0.0 {
        return Err("the fast articulation needs a palm mass in the wrist chain".into());
    }
    let n_bases = body_joint
        .iter()
        .filter(|j| matches!(j, BodyJoint::FingerBase))
        .count()
        .max(1);
    let com = composite_com(&template);
    let base_in_palm = Isometry3::translation(com.x, com.y, com.z);
    let ballast = WELD_BALLAST_KG / template_mass;
    body_mass[palm].extend(scaled(&template, ballast * PALM_MASS_SHARE));
    let base_share = ballast * (1.0 - PALM_MASS_SHARE) / n_bases as f64;
    for (b, j) in body_joint.iter().enumerate() {
        if matches!(j, BodyJoint::FingerBase) {
            let in_base: Vec<_> = template
                .iter()
                .map(|(l, i)| (base_in_palm.inverse() * l, *i))
                .collect();
            body_mass[b] = scaled(&in_base, base_share);
        }
    }
    Ok(base_in_palm)
}

/// Step 3 of [`build_hand`]: the bodies at the base pose (forward kinematics moves them
/// later); the base is fixed, the rest dynamic and never asleep.
fn insert_bodies(
    layout: &BodyLayout,
    fast: bool,
    base_pose: &Isometry3<f64>,
    body_mass: &[Vec<(Isometry3<f64>, Inertial)>],
    bodies: &mut RigidBodySet,
) -> Vec<RigidBodyHandle> {
    let mut handles = Vec::with_capacity(layout.body_joint.len());
    for (b, joint) in layout.body_joint.iter().enumerate() {
        let builder = if matches!(joint, BodyJoint::Root) {
            RigidBodyBuilder::fixed()
        } else {
            // A sleeping hand would ignore new targets.
            RigidBodyBuilder::dynamic().can_sleep(false)
        };
        // The ballast of the fast articulation is weightless (see above).
        let weightless = fast && (b == layout.palm || matches!(joint, BodyJoint::FingerBase));
        let rb = builder
            .gravity_scale(if weightless { 0.0 } else { 1.0 })
            .pose(pose_from_iso(base_pose))
            .additional_mass_properties(combined_mass_properties(&body_mass[b]))
            .build();
        handles.push(bodies.insert(rb));
    }
    handles
}

/// Step 4 of [`build_hand`]: the links' collision shapes on their bodies, colliding with the
/// table, the ground and the object (and, with self-collision, the hand links they are not
/// joined to); per link its colliders, and all of them.
fn insert_colliders(
    model: &HandModel,
    layout: &BodyLayout,
    material: HandMaterial,
    handles: &[RigidBodyHandle],
    sets: &mut RapierSets,
) -> Result<(Vec<Vec<ColliderHandle>>, Vec<ColliderHandle>), String> {
    let groups = hand_link_groups(
        model,
        material.self_collision,
        GROUP_HAND,
        GROUP_STATIC,
        GROUP_OBJECT,
    )?;
    let mut link_colliders: Vec<Vec<ColliderHandle>> = vec![Vec::new(); model.links.len()];
    let mut all_colliders = Vec::new();
    for (li, link) in model.links.iter().enumerate() {
        let (b, l_in_b) = match layout.placements[li] {
            LinkPlacement::InBody(b, l) => (b, l),
            LinkPlacement::BallPartial { .. } if link.collisions.is_empty() => continue,
            LinkPlacement::BallPartial { .. } => {
                return Err(format!(
                    "link '{}': collision shapes inside a ball joint's triple are not supported",
                    link.name
                ))
            }
        };
        let Some(link_groups) = groups[li] else {
            continue;
        };
        for col in &link.collisions {
            let shape_frame = l_in_b * isometry_from_xyz_rpy(col.origin.xyz, col.origin.rpy);
            // Mesh collision on the hand is not supported by the reference either (capsules).
            let Some((shape, correction)) = link_shape(&col.shape) else {
                continue;
            };
            let local = shape_frame * correction;
            let collider = ColliderBuilder::new(shape)
                .position(pose_from_iso(&local))
                .density(0.0)
                .friction(material.friction)
                .restitution(material.restitution)
                .collision_groups(link_groups)
                .active_hooks(if material.self_collision == SelfCollision::Off {
                    ActiveHooks::empty()
                } else {
                    // Hand–hand contacts keep their penetration (`sim::world::penetration`).
                    ActiveHooks::MODIFY_SOLVER_CONTACTS
                })
                .build();
            let h = sets
                .colliders
                .insert_with_parent(collider, handles[b], sets.bodies);
            link_colliders[li].push(h);
            all_colliders.push(h);
        }
    }
    Ok((link_colliders, all_colliders))
}

/// The joints of [`build_hand`] before they are resolved to multibody links.
struct JointSlots {
    /// Per model coordinate, in model order: (body, axis, prismatic, ball index).
    slot_body: Vec<(usize, usize, bool, Option<usize>)>,
    /// Per model coordinate: the description's passive damping.
    passive_damping: Vec<f64>,
    /// Per ball joint: its body and revolute triple.
    balls_body: Vec<(usize, [usize; 3])>,
    /// The finger-base bodies.
    bases_body: Vec<usize>,
}

/// Step 5 of [`build_hand`]: the joints, in model order (parents first) — welds for the finger
/// bases, one generic multibody joint per unit coordinate, one spherical joint per ball.
fn insert_joints(
    model: &HandModel,
    layout: &BodyLayout,
    base_in_palm: &Isometry3<f64>,
    handles: &[RigidBodyHandle],
    sets: &mut RapierSets,
) -> JointSlots {
    let mut slot_body: Vec<(usize, usize, bool, Option<usize>)> = Vec::new();
    let mut passive_damping = Vec::new();
    let mut balls_body = Vec::new();
    let mut bases_body = Vec::new();
    for (b, joint) in layout.body_joint.iter().enumerate() {
        match *joint {
            BodyJoint::Root => {}
            BodyJoint::FingerBase => {
                let weld = FixedJointBuilder::new()
                    .local_frame1(pose_from_iso(base_in_palm))
                    .local_frame2(Pose::IDENTITY)
                    .contacts_enabled(false)
                    .build();
                sets.impulse_joints
                    .insert(handles[layout.palm], handles[b], weld, true);
                bases_body.push(b);
            }
            BodyJoint::Unit(ji) => {
                let j = &model.joints[ji];
                let parent_link = model.link_index(&j.parent).expect("validated");
                let LinkPlacement::InBody(pb, p_in_b) = layout.placements[parent_link] else {
                    unreachable!("checked while grouping")
                };
                let origin = isometry_from_xyz_rpy(j.origin.xyz, j.origin.rpy);
                let align = align_x_to(Vector3::from(j.axis));
                let (mask, axis_enum, axis_index) = match j.kind {
                    JointKind::Revolute => {
                        (JointAxesMask::LOCKED_REVOLUTE_AXES, JointAxis::AngX, 3)
                    }
                    JointKind::Prismatic => {
                        (JointAxesMask::LOCKED_PRISMATIC_AXES, JointAxis::LinX, 0)
                    }
                    JointKind::Fixed => unreachable!("fixed joints merge bodies"),
                };
                let generic = GenericJointBuilder::new(mask)
                    .local_frame1(pose_from_iso(&(p_in_b * origin * align)))
                    .local_frame2(pose_from_iso(&align))
                    .limits(axis_enum, [j.limits[0] as f32, j.limits[1] as f32])
                    .contacts_enabled(false)
                    .build();
                sets.multibodies
                    .insert(handles[pb], handles[b], generic, true)
                    .expect("tree joints never close a loop");
                slot_body.push((b, axis_index, j.kind == JointKind::Prismatic, None));
                passive_damping.push(j.damping);
            }
            BodyJoint::Ball(t) => {
                let j = &model.joints[t[0]];
                let parent_link = model.link_index(&j.parent).expect("validated");
                let LinkPlacement::InBody(pb, p_in_b) = layout.placements[parent_link] else {
                    unreachable!("checked while grouping")
                };
                // A finger's first ball hangs from its base (the body just before it).
                let (parent_body, frame1) = if pb == layout.palm {
                    (b - 1, base_in_palm.inverse() * p_in_b)
                } else {
                    (pb, p_in_b)
                };
                let origin = isometry_from_xyz_rpy(j.origin.xyz, j.origin.rpy);
                let ball = GenericJointBuilder::new(JointAxesMask::LOCKED_SPHERICAL_AXES)
                    .local_frame1(pose_from_iso(&(frame1 * origin)))
                    .local_frame2(Pose::IDENTITY)
                    .contacts_enabled(false)
                    .build();
                sets.multibodies
                    .insert(handles[parent_body], handles[b], ball, true)
                    .expect("tree joints never close a loop");
                let index = balls_body.len();
                balls_body.push((b, t));
                for (k, &ji) in t.iter().enumerate() {
                    slot_body.push((b, 3 + k, false, Some(index)));
                    passive_damping.push(model.joints[ji].damping);
                }
            }
        }
    }
    JointSlots {
        slot_body,
        passive_damping,
        balls_body,
        bases_body,
    }
}

/// Step 6 of [`build_hand`], with every joint in place: the hand's multibodies (forward
/// kinematics run once, rapier's default damping cleared, self-contacts off) and each model
/// coordinate, ball and finger base located in them.
struct Located {
    multibodies: Vec<MultibodyIndex>,
    dofs: Vec<DofSlot>,
    balls: Vec<BallJoint>,
    finger_bases: Vec<FingerBase>,
}

fn locate_joints(
    model: &HandModel,
    handles: &[RigidBodyHandle],
    joints: &JointSlots,
    base_in_palm: &Isometry3<f64>,
    sets: &mut RapierSets,
) -> Located {
    // Resolve multibody links and velocity indices now that every joint exists. A fixed root
    // reports 6 DoF until the first forward kinematics: run it before reading indices.
    let mut mb_list: Vec<MultibodyIndex> = Vec::new();
    for &h in std::iter::once(&handles[0]).chain(joints.bases_body.iter().map(|&b| &handles[b])) {
        let idx = sets
            .multibodies
            .rigid_body_link(h)
            .expect("root is in a multibody")
            .multibody;
        let mb = sets
            .multibodies
            .get_multibody_mut(idx)
            .expect("multibody exists");
        mb.forward_kinematics(sets.bodies, true);
        // rapier gives every angular DoF a default damping of 0.1: the PD sets its own.
        mb.damping_mut().fill(0.0);
        mb.set_self_contacts_enabled(false);
        mb_list.push(idx);
    }
    let multibodies = &*sets.multibodies;
    let locate = |h: RigidBodyHandle| {
        let l = multibodies
            .rigid_body_link(h)
            .expect("body is a multibody link");
        let mb = multibodies
            .get_multibody(l.multibody)
            .expect("multibody exists");
        (
            l.multibody,
            l.id,
            mb.link(l.id).expect("link exists").assembly_id(),
        )
    };
    let dofs = joints
        .slot_body
        .iter()
        .map(|&(b, axis, prismatic, ball)| {
            let (multibody, link, assembly) = locate(handles[b]);
            DofSlot {
                multibody,
                link,
                axis,
                velocity_index: assembly + if ball.is_some() { axis - 3 } else { 0 },
                prismatic,
                ball,
            }
        })
        .collect();
    let mut dof_of_joint = std::collections::HashMap::new();
    for (k, &j) in model.dof_joints().iter().enumerate() {
        dof_of_joint.insert(j, k);
    }
    let balls = joints
        .balls_body
        .iter()
        .map(|&(b, t)| {
            let (multibody, link, velocity_index) = locate(handles[b]);
            BallJoint {
                multibody,
                link,
                velocity_index,
                dofs: t.map(|j| dof_of_joint[&j]),
            }
        })
        .collect();
    let finger_bases = joints
        .bases_body
        .iter()
        .map(|&b| FingerBase {
            body: handles[b],
            multibody: locate(handles[b]).0,
            in_palm: *base_in_palm,
        })
        .collect();
    Located {
        multibodies: mb_list,
        dofs,
        balls,
        finger_bases,
    }
}

/// The x-y-z revolute triples after the wrist: joint indices `[x, y, z]`, each a single chain
/// with coincident origins (the MANO layout), so one ball joint with Euler read-back is exact.
fn ball_triples(model: &HandModel) -> Result<Vec<[usize; 3]>, String> {
    let dof_joints = model.dof_joints();
    let mut out = Vec::new();
    let mut k = 6;
    while k < dof_joints.len() {
        if k + 2 >= dof_joints.len() {
            return Err(format!(
                "joint '{}': the fast articulation needs the coordinates after the wrist in x-y-z triples",
                model.joints[dof_joints[k]].name
            ));
        }
        let (j1, j2, j3) = (dof_joints[k], dof_joints[k + 1], dof_joints[k + 2]);
        let (a, b, c) = (&model.joints[j1], &model.joints[j2], &model.joints[j3]);
        let identity = |o: &crate::sim::hand_model::Origin| o.xyz == [0.0; 3] && o.rpy == [0.0; 3];
        let chained = b.parent == a.child && c.parent == b.child;
        let axes =
            a.axis == [1.0, 0.0, 0.0] && b.axis == [0.0, 1.0, 0.0] && c.axis == [0.0, 0.0, 1.0];
        let revolute = [a, b, c].iter().all(|j| j.kind == JointKind::Revolute);
        let single_child =
            |link: &str| model.joints.iter().filter(|j| j.parent == link).count() == 1;
        let simple = chained
            && axes
            && revolute
            && identity(&b.origin)
            && identity(&c.origin)
            && single_child(&a.child)
            && single_child(&b.child);
        if !simple {
            return Err(format!(
                "joints '{}', '{}', '{}': the fast articulation needs a chain of revolute joints about x, y, z with coincident origins",
                a.name, b.name, c.name
            ));
        }
        out.push([j1, j2, j3]);
        k += 3;
    }
    Ok(out)
}

/// Centre of mass of parts given in a common frame.
fn composite_com(parts: &[(Isometry3<f64>, Inertial)]) -> Vector3<f64> {
    let total: f64 = parts.iter().map(|(_, i)| i.mass).sum();
    if total <= 0.0 {
        return Vector3::zeros();
    }
    parts
        .iter()
        .map(|(l, i)| (l * Point3::from(Vector3::from(i.origin.xyz))).coords * i.mass)
        .sum::<Vector3<f64>>()
        / total
}

/// The same parts with mass and inertia scaled by `share`.
fn scaled(parts: &[(Isometry3<f64>, Inertial)], share: f64) -> Vec<(Isometry3<f64>, Inertial)> {
    parts
        .iter()
        .map(|(l, i)| {
            let mut i = *i;
            i.mass *= share;
            i.inertia = i.inertia.map(|v| v * share);
            (*l, i)
        })
        .collect()
}

/// Rotation taking the local x axis onto `axis` (identity when they coincide).
fn align_x_to(axis: Vector3<f64>) -> Isometry3<f64> {
    let rot = UnitQuaternion::rotation_between(&Vector3::x(), &axis).unwrap_or_else(|| {
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI)
    });
    Isometry3::from_parts(nalgebra::Translation3::identity(), rot)
}

/// Mass (kg) given to bodies the description leaves massless (rapier needs a positive mass).
const MIN_MASS: f32 = 1e-5;
/// Principal inertia (kg·m²) given to bodies the description leaves massless.
const MIN_INERTIA: f32 = 1e-9;

/// Sums the inertials of the links of one body into mass properties in the body frame.
fn combined_mass_properties(parts: &[(Isometry3<f64>, Inertial)]) -> MassProperties {
    let total: f64 = parts.iter().map(|(_, i)| i.mass).sum();
    if total <= 0.0 {
        return MassProperties::new(
            rapier3d::math::Vector::ZERO,
            MIN_MASS,
            rapier3d::math::Vector::splat(MIN_INERTIA),
        );
    }
    let com: Vector3<f64> = parts
        .iter()
        .map(|(l_in_b, i)| {
            let c = l_in_b * Point3::from(Vector3::from(i.origin.xyz));
            c.coords * i.mass
        })
        .sum::<Vector3<f64>>()
        / total;
    let mut inertia = Matrix3::zeros();
    for (l_in_b, i) in parts {
        let [ixx, ixy, ixz, iyy, iyz, izz] = i.inertia;
        let local = Matrix3::new(ixx, ixy, ixz, ixy, iyy, iyz, ixz, iyz, izz);
        let rot = l_in_b.rotation.to_rotation_matrix().into_inner() * rpy_to_matrix(i.origin.rpy);
        let rotated = rot * local * rot.transpose();
        let c = (l_in_b * Point3::from(Vector3::from(i.origin.xyz))).coords - com;
        // Parallel-axis theorem.
        let shift = Matrix3::identity() * c.norm_squared() - c * c.transpose();
        inertia += rotated + shift * i.mass;
    }
    // rapier inverts the inertia: the description's zero finger inertias get a tiny floor.
    inertia += Matrix3::identity() * MIN_INERTIA as f64;
    let m = rapier3d::math::Matrix::from_cols_array(&[
        inertia[(0, 0)] as f32,
        inertia[(1, 0)] as f32,
        inertia[(2, 0)] as f32,
        inertia[(0, 1)] as f32,
        inertia[(1, 1)] as f32,
        inertia[(2, 1)] as f32,
        inertia[(0, 2)] as f32,
        inertia[(1, 2)] as f32,
        inertia[(2, 2)] as f32,
    ]);
    MassProperties::with_inertia_matrix(
        rapier3d::math::Vector::new(com.x as f32, com.y as f32, com.z as f32),
        total as f32,
        m,
    )
}
