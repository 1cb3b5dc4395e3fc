//! The hand's collision shapes as parry shapes, and kinematic collision queries (no dynamics):
//! given link poses from forward kinematics, distances from contact links to another shape.

use crate::sim::convert::pose_from_iso;
use crate::sim::hand_model::{HandModel, Shape};
use crate::sim::rotation::isometry_from_xyz_rpy;
use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
use rapier3d::parry::query;
use rapier3d::prelude::SharedShape;

/// The parry shape of a description shape and the correction from the description's shape frame
/// to parry's (cylinders: parry's axis is y, the description's z). `None` for meshes, which the
/// hand does not collide with (the reference uses capsules and boxes only).
pub fn link_shape(shape: &Shape) -> Option<(SharedShape, Isometry3<f64>)> {
    let id = Isometry3::identity();
    Some(match shape {
        Shape::Box { size } => (
            SharedShape::cuboid(
                size[0] as f32 / 2.0,
                size[1] as f32 / 2.0,
                size[2] as f32 / 2.0,
            ),
            id,
        ),
        Shape::Capsule { radius, length } => (
            SharedShape::capsule_z(*length as f32 / 2.0, *radius as f32),
            id,
        ),
        Shape::Cylinder { radius, length } => (
            SharedShape::cylinder(*length as f32 / 2.0, *radius as f32),
            Isometry3::from_parts(
                nalgebra::Translation3::identity(),
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2),
            ),
        ),
        Shape::Sphere { radius } => (SharedShape::ball(*radius as f32), id),
        Shape::Mesh { .. } => return None,
    })
}

/// The closest points between a link and another shape (world frame, m).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Witness {
    /// The point on the link.
    pub on_link: Point3<f64>,
    /// The point on the other shape.
    pub on_other: Point3<f64>,
    /// Signed distance (m; negative when penetrating).
    pub distance: f64,
}

/// Every collision shape of a hand with its link and its frame in the link frame.
#[derive(Clone)]
pub struct HandGeometry {
    /// (link index, shape frame in the link frame, shape).
    shapes: Vec<(usize, Isometry3<f64>, SharedShape)>,
    /// Per contact link (description order): its link index.
    contact_links: Vec<usize>,
}

impl HandGeometry {
    /// Collects the shapes of a validated model.
    pub fn new(model: &HandModel) -> Self {
        let mut shapes = Vec::new();
        for (li, link) in model.links.iter().enumerate() {
            for col in &link.collisions {
                if let Some((shape, corr)) = link_shape(&col.shape) {
                    let frame = isometry_from_xyz_rpy(col.origin.xyz, col.origin.rpy) * corr;
                    shapes.push((li, frame, shape));
                }
            }
        }
        let contact_links = model
            .contact_links
            .iter()
            .map(|c| model.link_index(&c.link).expect("validated"))
            .collect();
        Self {
            shapes,
            contact_links,
        }
    }

    /// Signed distance (m; negative when penetrating, by the penetration depth) from the shapes
    /// of the links selected by `links` to `other` at `other_pose`, given world link poses;
    /// `f64::INFINITY` when no selected link has a shape.
    pub fn distance_to(
        &self,
        link_poses: &[Isometry3<f64>],
        links: impl Fn(usize) -> bool,
        other: &SharedShape,
        other_pose: &Isometry3<f64>,
    ) -> f64 {
        let op = pose_from_iso(other_pose);
        let mut best = f64::INFINITY;
        for (li, frame, shape) in &self.shapes {
            if !links(*li) {
                continue;
            }
            let p = pose_from_iso(&(link_poses[*li] * frame));
            let d = match query::contact(&p, shape.as_ref(), &op, other.as_ref(), 0.0) {
                Ok(Some(c)) => c.dist as f64,
                _ => query::distance(&p, shape.as_ref(), &op, other.as_ref())
                    .map(|d| d.distance as f64)
                    .unwrap_or(f64::INFINITY),
            };
            best = best.min(d);
        }
        best
    }

    /// Per contact link: signed distance (m) to `other` (see [`Self::distance_to`]).
    pub fn contact_link_distances(
        &self,
        link_poses: &[Isometry3<f64>],
        other: &SharedShape,
        other_pose: &Isometry3<f64>,
    ) -> Vec<f64> {
        self.contact_links
            .iter()
            .map(|&cl| self.distance_to(link_poses, |l| l == cl, other, other_pose))
            .collect()
    }

    /// Model link index of every contact link (description order).
    pub fn contact_link_indices(&self) -> &[usize] {
        &self.contact_links
    }

    /// Per contact link: the closest pair of points to `other` (world frame: on the link, on
    /// `other`) and their signed distance (m, negative when penetrating), when within `margin`
    /// (m) of it; `None` for links farther away or without a shape.
    pub fn contact_link_witnesses(
        &self,
        link_poses: &[Isometry3<f64>],
        other: &SharedShape,
        other_pose: &Isometry3<f64>,
        margin: f64,
    ) -> Vec<Option<Witness>> {
        let op = pose_from_iso(other_pose);
        self.contact_links
            .iter()
            .map(|&cl| {
                let mut best: Option<Witness> = None;
                for (li, frame, shape) in &self.shapes {
                    if *li != cl {
                        continue;
                    }
                    let p = pose_from_iso(&(link_poses[*li] * frame));
                    if let Ok(Some(c)) =
                        query::contact(&p, shape.as_ref(), &op, other.as_ref(), margin as f32)
                    {
                        let d = c.dist as f64;
                        if best.is_none_or(|b| d < b.distance) {
                            let a = c.point1;
                            let b = c.point2;
                            best = Some(Witness {
                                on_link: Point3::new(a.x as f64, a.y as f64, a.z as f64),
                                on_other: Point3::new(b.x as f64, b.y as f64, b.z as f64),
                                distance: d,
                            });
                        }
                    }
                }
                best
            })
            .collect()
    }
}
