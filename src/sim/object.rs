//! The grasped object: collision geometry and mass properties (object frame, SI units).

use rapier3d::prelude::*;
use std::fmt;

/// How the object's rotational inertia is set.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObjectInertia {
    /// The reference sets every object's inertia to the identity matrix (1 kg·m²).
    Identity,
    /// Inertia of the collision shape at uniform density, scaled to the label's mass.
    Physical,
}

/// Collision geometry of an object, in the object frame.
#[derive(Clone)]
pub enum ObjectGeometry {
    /// Box.
    Box {
        /// Full side lengths (m).
        size: [f64; 3],
    },
    /// Cylinder along the object's z axis (RaiSim's convention).
    Cylinder {
        /// Radius (m).
        radius: f64,
        /// Full height (m).
        height: f64,
    },
    /// A prepared shape (convex hull, convex decomposition or triangle mesh of a mesh), object
    /// frame.
    Shape(SharedShape),
}

impl fmt::Debug for ObjectGeometry {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Box { size } => write!(f, "Box {size:?}"),
            Self::Cylinder { radius, height } => write!(f, "Cylinder r={radius} h={height}"),
            Self::Shape(s) => write!(f, "Shape({:?})", s.shape_type()),
        }
    }
}

/// An object to put in the world.
#[derive(Clone, Debug)]
pub struct ObjectSpec {
    /// Collision geometry.
    pub geometry: ObjectGeometry,
    /// Mass (kg).
    pub mass: f64,
    /// Inertia model.
    pub inertia: ObjectInertia,
}

impl ObjectSpec {
    /// The rapier shape of the geometry, in the object frame (a cylinder is turned from rapier's
    /// y axis onto z).
    pub fn shape(&self) -> SharedShape {
        match &self.geometry {
            ObjectGeometry::Box { size } => SharedShape::cuboid(
                size[0] as f32 / 2.0,
                size[1] as f32 / 2.0,
                size[2] as f32 / 2.0,
            ),
            ObjectGeometry::Cylinder { radius, height } => SharedShape::compound(vec![(
                Pose::from_rotation(Rotation::from_rotation_x(std::f32::consts::FRAC_PI_2)),
                SharedShape::cylinder(*height as f32 / 2.0, *radius as f32),
            )]),
            ObjectGeometry::Shape(s) => s.clone(),
        }
    }

    /// Mass properties with the centre of mass at the object origin (as the reference).
    pub fn mass_properties(&self, shape: &SharedShape) -> MassProperties {
        let m = self.mass as f32;
        match self.inertia {
            ObjectInertia::Identity => MassProperties::new(Vector::ZERO, m, Vector::splat(1.0)),
            ObjectInertia::Physical => {
                let unit = shape.mass_properties(1.0);
                let scale = if unit.mass() > 0.0 {
                    m / unit.mass()
                } else {
                    0.0
                };
                let inertia = unit.reconstruct_inertia_matrix() * scale;
                // Inertia about the origin (parallel-axis), the centre of mass kept at the origin.
                let c = unit.local_com;
                let shift = (Matrix::IDENTITY * c.length_squared()
                    - Matrix::from_cols(c * c.x, c * c.y, c * c.z))
                    * m;
                MassProperties::with_inertia_matrix(Vector::ZERO, m, inertia + shift)
            }
        }
    }
}
