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
use crate::sim::rotation::{isometry_from_xyz_rpy, rpy_to_matrix};
use nalgebra::{Isometry3, Matrix3, Point3, UnitQuaternion, Vector3};
use rapier3d::prelude::*;

/// Collision group of hand colliders.
pub const GROUP_HAND: Group = Group::GROUP_1;
/// Collision group of the table and the ground.
pub const GROUP_STATIC: Group = Group::GROUP_2;
/// Collision group of the object.
pub const GROUP_OBJECT: Group = Group::GROUP_3;

/// Where one model coordinate lives in the multibody.
#[derive(Clone, Copy, Debug)]
pub struct DofSlot {
    /// Link index inside the multibody.
    pub link: usize,
    /// Spatial axis of the joint (0..3 linear, 3..6 angular).
    pub axis: usize,
    /// Index into the multibody's generalized velocity vector.
    pub velocity_index: usize,
    /// Whether the coordinate is a translation (m) rather than a rotation (rad).
    pub prismatic: bool,
}

/// The hand as built in a rapier world.
#[derive(Clone, Debug)]
pub struct HandArticulation {
    /// The fixed base body (the model's root link).
    pub base: RigidBodyHandle,
    /// Bodies, one per group of links joined by fixed joints; index 0 is the base.
    pub bodies: Vec<RigidBodyHandle>,
    /// Per model link: its body index and its frame in that body's frame.
    pub link_in_body: Vec<(usize, Isometry3<f64>)>,
    /// Per model coordinate: where it lives in the multibody.
    pub dofs: Vec<DofSlot>,
    /// Per contact link: its colliders.
    pub contact_colliders: Vec<Vec<ColliderHandle>>,
    /// Every hand collider.
    pub colliders: Vec<ColliderHandle>,
    /// Passive joint damping from the description, per coordinate.
    pub passive_damping: Vec<f64>,
}

/// Friction and restitution given to every hand collider.
#[derive(Clone, Copy, Debug)]
pub struct HandMaterial {
    /// Coulomb friction coefficient.
    pub friction: f32,
    /// Restitution coefficient.
    pub restitution: f32,
}

/// Inserts the hand into the given sets with the base at `base_pose` (world frame).
pub fn build_hand(
    model: &HandModel,
    base_pose: &Isometry3<f64>,
    material: HandMaterial,
    bodies: &mut RigidBodySet,
    colliders: &mut ColliderSet,
    multibodies: &mut MultibodyJointSet,
) -> HandArticulation {
    let n_links = model.links.len();
    let root = model.root_link();
    // Group links: a movable joint's child starts a new body, a fixed child joins its parent's.
    let mut link_in_body: Vec<Option<(usize, Isometry3<f64>)>> = vec![None; n_links];
    link_in_body[root] = Some((0, Isometry3::identity()));
    let mut body_joint: Vec<Option<usize>> = vec![None];
    for (ji, j) in model.joints.iter().enumerate() {
        let p = model.link_index(&j.parent).expect("validated");
        let c = model.link_index(&j.child).expect("validated");
        let (pb, p_in_b) = link_in_body[p].expect("parent listed first (validated)");
        if j.kind == JointKind::Fixed {
            let origin = isometry_from_xyz_rpy(j.origin.xyz, j.origin.rpy);
            link_in_body[c] = Some((pb, p_in_b * origin));
        } else {
            body_joint.push(Some(ji));
            link_in_body[c] = Some((body_joint.len() - 1, Isometry3::identity()));
        }
    }
    let link_in_body: Vec<(usize, Isometry3<f64>)> = link_in_body
        .into_iter()
        .map(|l| l.expect("every link reached"))
        .collect();
    let n_bodies = body_joint.len();

    // Mass properties and colliders per body.
    let mut body_mass: Vec<Vec<(Isometry3<f64>, Inertial)>> = vec![Vec::new(); n_bodies];
    for (li, link) in model.links.iter().enumerate() {
        if let Some(inertial) = &link.inertial {
            let (b, l_in_b) = link_in_body[li];
            body_mass[b].push((l_in_b, *inertial));
        }
    }

    // Body world poses at q = 0 (the multibody's forward kinematics moves them later).
    let mut handles = Vec::with_capacity(n_bodies);
    for (b, joint) in body_joint.iter().enumerate() {
        let builder = if joint.is_none() {
            RigidBodyBuilder::fixed()
        } else {
            // A sleeping hand would ignore new targets.
            RigidBodyBuilder::dynamic().can_sleep(false)
        };
        let mprops = combined_mass_properties(&body_mass[b]);
        let rb = builder
            .pose(pose_from_iso(base_pose))
            .additional_mass_properties(mprops)
            .build();
        handles.push(bodies.insert(rb));
    }

    let groups = InteractionGroups::new(
        GROUP_HAND,
        GROUP_STATIC | GROUP_OBJECT,
        InteractionTestMode::And,
    );
    let mut link_colliders: Vec<Vec<ColliderHandle>> = vec![Vec::new(); n_links];
    let mut all_colliders = Vec::new();
    for (li, link) in model.links.iter().enumerate() {
        let (b, l_in_b) = link_in_body[li];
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
                .collision_groups(groups)
                .build();
            let h = colliders.insert_with_parent(collider, handles[b], bodies);
            link_colliders[li].push(h);
            all_colliders.push(h);
        }
    }

    // Multibody joints, in model order (parents first).
    let mut dofs = Vec::new();
    let mut passive_damping = Vec::new();
    for (b, joint) in body_joint.iter().enumerate().skip(1) {
        let ji = joint.expect("non-base body has a joint");
        let j = &model.joints[ji];
        let parent_link = model.link_index(&j.parent).expect("validated");
        let (pb, p_in_b) = link_in_body[parent_link];
        let origin = isometry_from_xyz_rpy(j.origin.xyz, j.origin.rpy);
        let align = align_x_to(Vector3::from(j.axis));
        let frame1 = p_in_b * origin * align;
        let frame2 = align;
        let (mask, axis_enum, axis_index) = match j.kind {
            JointKind::Revolute => (JointAxesMask::LOCKED_REVOLUTE_AXES, JointAxis::AngX, 3),
            JointKind::Prismatic => (JointAxesMask::LOCKED_PRISMATIC_AXES, JointAxis::LinX, 0),
            JointKind::Fixed => unreachable!("fixed joints merge bodies"),
        };
        let generic = GenericJointBuilder::new(mask)
            .local_frame1(pose_from_iso(&frame1))
            .local_frame2(pose_from_iso(&frame2))
            .limits(axis_enum, [j.limits[0] as f32, j.limits[1] as f32])
            .contacts_enabled(false)
            .build();
        multibodies
            .insert(handles[pb], handles[b], generic, true)
            .expect("tree joints never close a loop");
        dofs.push(DofSlot {
            link: 0,
            axis: axis_index,
            velocity_index: 0,
            prismatic: j.kind == JointKind::Prismatic,
        });
        passive_damping.push(j.damping);
    }

    // Resolve multibody link ids and velocity indices now that every joint exists.
    let mb_index = multibodies
        .rigid_body_link(handles[0])
        .expect("base is in the multibody")
        .multibody;
    {
        let mb = multibodies
            .get_multibody_mut(mb_index)
            .expect("multibody exists");
        // A fixed root reports 6 DoF until the first forward kinematics: run it before reading
        // velocity indices.
        mb.forward_kinematics(bodies, true);
        for (k, h) in handles.iter().enumerate().skip(1) {
            let link_id = mb
                .links()
                .position(|l| l.rigid_body_handle() == *h)
                .expect("body is a link");
            let link = mb.link(link_id).expect("link exists");
            dofs[k - 1].link = link_id;
            dofs[k - 1].velocity_index = link.assembly_id();
        }
        // rapier gives every angular DoF a default damping of 0.1: the PD sets its own.
        mb.damping_mut().fill(0.0);
        mb.set_self_contacts_enabled(false);
    }

    let contact_colliders = model
        .contact_links
        .iter()
        .map(|c| link_colliders[model.link_index(&c.link).expect("validated")].clone())
        .collect();

    HandArticulation {
        base: handles[0],
        bodies: handles,
        link_in_body,
        dofs,
        contact_colliders,
        colliders: all_colliders,
        passive_damping,
    }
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
