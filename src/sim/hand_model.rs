//! The hand description: a kinematic tree of links and joints (URDF-like), plus the D-Grasp
//! annotations that a URDF does not carry (keypoint frames and contact links).
//!
//! Units: metres, kilograms, radians; every `origin` is the child frame in the parent frame.
//! The built-in MANO mean-shape hand is `assets/hands/mano_mean.json` ([`HandModel::builtin_mano`]);
//! [`urdf`](super::urdf) builds the same structure from a URDF file.

use serde::{Deserialize, Serialize};
use std::collections::HashSet;
use std::path::Path;

/// Most links a hand description may have (the MANO hand has 52; a larger tree is a crafted or
/// a wrong file, and every pass over the tree grows with it).
pub const MAX_HAND_LINKS: usize = 1024;

/// Refuses a hand of more than [`MAX_HAND_LINKS`] links (`element` names where they are listed).
pub fn check_link_count(file: &str, element: &str, links: usize) -> Result<(), HandModelError> {
    if links > MAX_HAND_LINKS {
        return Err(HandModelError::new(
            file,
            element,
            format!("{links} links: expected at most {MAX_HAND_LINKS} (the MANO hand has 52)"),
        ));
    }
    Ok(())
}

/// Generalised coordinates of the reference's MANO hand: the wrist's 3 translations and 3
/// rotations (x, y, z, roll, pitch, yaw; m and rad), then 15 finger joints × 3 revolute axes (rad),
/// in the order of `rsc/mano_double/mano.urdf`. Labels, recordings and the simulator speak it.
pub const MANO_COORDS: usize = 51;

/// A rigid transform written as translation (m) and URDF fixed-axis roll-pitch-yaw (rad).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Origin {
    /// Translation in the parent frame (m).
    pub xyz: [f64; 3],
    /// Rotation as fixed-axis roll, pitch, yaw (rad): `Rz(yaw)·Ry(pitch)·Rx(roll)`.
    pub rpy: [f64; 3],
}

/// Mass properties of one link, in the link frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Inertial {
    /// Mass (kg).
    pub mass: f64,
    /// Centre-of-mass frame in the link frame.
    pub origin: Origin,
    /// Inertia about the centre of mass in the centre-of-mass frame (kg·m²): ixx, ixy, ixz, iyy, iyz, izz.
    pub inertia: [f64; 6],
}

/// A collision or visual shape, in its own frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Shape {
    /// Box.
    Box {
        /// Full side lengths (m).
        size: [f64; 3],
    },
    /// Capsule along the local z axis.
    Capsule {
        /// Radius (m).
        radius: f64,
        /// Length of the cylindrical part (m).
        length: f64,
    },
    /// Cylinder along the local z axis.
    Cylinder {
        /// Radius (m).
        radius: f64,
        /// Full length (m).
        length: f64,
    },
    /// Sphere.
    Sphere {
        /// Radius (m).
        radius: f64,
    },
    /// Triangle mesh file.
    Mesh {
        /// Path relative to the description file's folder.
        file: String,
        /// Per-axis scale.
        scale: [f64; 3],
    },
}

/// One collision shape of a link.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Collision {
    /// Shape frame in the link frame.
    pub origin: Origin,
    /// The shape.
    pub shape: Shape,
}

/// A rigid link of the tree.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Link {
    /// Unique link name.
    pub name: String,
    /// Mass properties; `None` is a massless link.
    #[serde(default)]
    pub inertial: Option<Inertial>,
    /// Collision shapes (may be empty).
    #[serde(default)]
    pub collisions: Vec<Collision>,
    /// Visual shapes (meshes for rendering and interpenetration), may be empty.
    #[serde(default)]
    pub visuals: Vec<Collision>,
}

/// Joint type.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum JointKind {
    /// Rigid attachment.
    Fixed,
    /// Rotation about `axis` (rad).
    Revolute,
    /// Translation along `axis` (m).
    Prismatic,
}

/// A joint connecting a parent link to a child link.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Joint {
    /// Unique joint name.
    pub name: String,
    /// Joint type.
    pub kind: JointKind,
    /// Parent link name.
    pub parent: String,
    /// Child link name.
    pub child: String,
    /// Joint frame in the parent link frame (the child link frame at q = 0).
    pub origin: Origin,
    /// Unit axis in the joint frame (ignored for fixed joints).
    #[serde(default)]
    pub axis: [f64; 3],
    /// Lower and upper position limits (rad or m); ignored for fixed joints.
    #[serde(default)]
    pub limits: [f64; 2],
    /// Passive viscous damping from the description (N·m·s/rad or N·s/m).
    #[serde(default)]
    pub damping: f64,
    /// Effort limit (N·m or N).
    #[serde(default)]
    pub effort: f64,
}

/// A named keypoint: the origin of a frame (a link frame, or a joint's child frame).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Keypoint {
    /// Keypoint name (e.g. `WRJ0rz`, `FFTip`).
    pub name: String,
    /// The link whose frame origin is the keypoint.
    pub link: String,
}

/// A contact link of the D-Grasp task: the link whose collision shapes count as that hand part.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ContactLink {
    /// Task name of the part (e.g. `palm`, `ff_proximal`).
    pub name: String,
    /// The link carrying that part's collision shapes.
    pub link: String,
}

/// A whole hand: kinematic tree, its coordinate order, keypoints and contact links.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HandModel {
    /// Model name.
    pub name: String,
    /// Links, in description order.
    pub links: Vec<Link>,
    /// Joints, in description order. Movable joints in this order define the coordinates q.
    pub joints: Vec<Joint>,
    /// Keypoint frames in output order (21 for MANO).
    pub keypoints: Vec<Keypoint>,
    /// Contact links in output order (16 for MANO).
    pub contact_links: Vec<ContactLink>,
}

/// An error in a hand description, naming the file and the element.
#[derive(Debug, thiserror::Error)]
#[error("{file}: {element}: {message}")]
pub struct HandModelError {
    /// The description file.
    pub file: String,
    /// The element at fault (link, joint, keypoint …).
    pub element: String,
    /// What was expected.
    pub message: String,
}

impl HandModelError {
    /// Builds an error for `file`, naming `element`.
    pub fn new(file: &str, element: impl Into<String>, message: impl Into<String>) -> Self {
        Self {
            file: file.to_string(),
            element: element.into(),
            message: message.into(),
        }
    }
}

/// The built-in MANO mean-shape description, embedded at compile time.
const BUILTIN_MANO_JSON: &str = include_str!("../../assets/hands/mano_mean.json");

impl HandModel {
    /// The project's built-in MANO mean-shape hand (51 DoF, capsule/box colliders).
    pub fn builtin_mano() -> Self {
        let model: HandModel = serde_json::from_str(BUILTIN_MANO_JSON)
            .expect("built-in hand description is valid JSON");
        model
            .validate("assets/hands/mano_mean.json")
            .expect("built-in hand description is valid");
        model
    }

    /// Reads a JSON hand description (the built-in format) and validates it.
    pub fn from_json_file(path: &Path) -> Result<Self, HandModelError> {
        let file = path.display().to_string();
        let text = crate::io::input::read_input_text(path, crate::io::input::MAX_TEXT_BYTES)
            .map_err(|e| HandModelError::new(&file, "file", format!("cannot read: {e}")))?;
        Self::from_json_str(&text, &file)
    }

    /// Parses and validates a JSON hand description; `file` names it in errors.
    pub fn from_json_str(text: &str, file: &str) -> Result<Self, HandModelError> {
        let model: HandModel = serde_json::from_str(text)
            .map_err(|e| HandModelError::new(file, format!("line {}", e.line()), e.to_string()))?;
        model.validate(file)?;
        Ok(model)
    }

    /// Index of a link by name.
    pub fn link_index(&self, name: &str) -> Option<usize> {
        self.links.iter().position(|l| l.name == name)
    }

    /// Indices of the movable joints, in coordinate order (one coordinate each).
    pub fn dof_joints(&self) -> Vec<usize> {
        (0..self.joints.len())
            .filter(|&j| self.joints[j].kind != JointKind::Fixed)
            .collect()
    }

    /// Number of coordinates (51 for MANO).
    pub fn num_dofs(&self) -> usize {
        self.dof_joints().len()
    }

    /// The joint name of every coordinate, in coordinate order.
    pub fn dof_names(&self) -> Vec<String> {
        self.dof_joints()
            .iter()
            .map(|&j| self.joints[j].name.clone())
            .collect()
    }

    /// Lower and upper limits of every coordinate, in coordinate order.
    pub fn dof_limits(&self) -> Vec<[f64; 2]> {
        self.dof_joints()
            .iter()
            .map(|&j| self.joints[j].limits)
            .collect()
    }

    /// The root link: the one link that is no joint's child.
    pub fn root_link(&self) -> usize {
        (0..self.links.len())
            .find(|&l| !self.joints.iter().any(|j| j.child == self.links[l].name))
            .expect("validated model has a root")
    }

    /// Checks that the tree is well formed: unique names, every joint's links exist, exactly one
    /// root, no link with two parents, joints listed parent-before-child, unit axes, ordered
    /// limits, finite numbers, keypoints and contact links naming existing links.
    pub fn validate(&self, file: &str) -> Result<(), HandModelError> {
        check_link_count(file, "links", self.links.len())?;
        let names = self.validate_links(file)?;
        self.validate_tree(file, &names)?;
        for j in &self.joints {
            check_joint_numbers(file, j)?;
        }
        for k in &self.keypoints {
            if !names.contains(k.link.as_str()) {
                return Err(HandModelError::new(
                    file,
                    format!("keypoint '{}'", k.name),
                    format!("link '{}' does not exist", k.link),
                ));
            }
        }
        for c in &self.contact_links {
            if !names.contains(c.link.as_str()) {
                return Err(HandModelError::new(
                    file,
                    format!("contact link '{}'", c.name),
                    format!("link '{}' does not exist", c.link),
                ));
            }
        }
        Ok(())
    }

    /// Unique link names, finite non-negative masses and valid shapes; the set of link names.
    fn validate_links(&self, file: &str) -> Result<HashSet<&str>, HandModelError> {
        let mut names = HashSet::new();
        for l in &self.links {
            if !names.insert(l.name.as_str()) {
                return Err(HandModelError::new(
                    file,
                    format!("link '{}'", l.name),
                    "duplicate link name",
                ));
            }
            if let Some(i) = &l.inertial {
                if !(i.mass.is_finite() && i.mass >= 0.0) {
                    return Err(HandModelError::new(
                        file,
                        format!("link '{}' inertial mass", l.name),
                        format!("expected a finite mass ≥ 0, got {}", i.mass),
                    ));
                }
            }
            for c in l.collisions.iter().chain(&l.visuals) {
                check_shape(file, &l.name, &c.shape)?;
            }
        }
        Ok(names)
    }

    /// Exactly one root, every joint's links existing, no link with two parents, joints listed
    /// parent before child, unique joint names.
    fn validate_tree(&self, file: &str, names: &HashSet<&str>) -> Result<(), HandModelError> {
        let mut children = HashSet::new();
        let mut seen_links: HashSet<&str> = HashSet::new();
        let mut joint_names = HashSet::new();
        let all_children: HashSet<&str> = self.joints.iter().map(|j| j.child.as_str()).collect();
        let root_candidates: Vec<&str> = self
            .links
            .iter()
            .map(|l| l.name.as_str())
            .filter(|n| !all_children.contains(n))
            .collect();
        if root_candidates.len() != 1 {
            return Err(HandModelError::new(
                file,
                "robot",
                format!(
                    "expected exactly one root link, found {:?}",
                    root_candidates
                ),
            ));
        }
        seen_links.insert(root_candidates[0]);
        for j in &self.joints {
            let el = format!("joint '{}'", j.name);
            if !joint_names.insert(j.name.as_str()) {
                return Err(HandModelError::new(file, el, "duplicate joint name"));
            }
            if !names.contains(j.parent.as_str()) {
                return Err(HandModelError::new(
                    file,
                    el,
                    format!("parent link '{}' does not exist", j.parent),
                ));
            }
            if !names.contains(j.child.as_str()) {
                return Err(HandModelError::new(
                    file,
                    el,
                    format!("child link '{}' does not exist", j.child),
                ));
            }
            if !children.insert(j.child.as_str()) {
                return Err(HandModelError::new(
                    file,
                    el,
                    format!("link '{}' has two parents", j.child),
                ));
            }
            if !seen_links.contains(j.parent.as_str()) {
                return Err(HandModelError::new(
                    file,
                    el,
                    format!("parent link '{}' is not reached from the root before this joint (joints must be listed parent first)", j.parent),
                ));
            }
            seen_links.insert(j.child.as_str());
        }
        Ok(())
    }
}

/// A joint's origin, axis and limits: finite numbers, a unit axis and ordered limits (for
/// moving joints).
fn check_joint_numbers(file: &str, j: &Joint) -> Result<(), HandModelError> {
    let el = format!("joint '{}'", j.name);
    let finite = j
        .origin
        .xyz
        .iter()
        .chain(&j.origin.rpy)
        .chain(&j.axis)
        .chain(&j.limits)
        .all(|v| v.is_finite());
    if !finite {
        return Err(HandModelError::new(
            file,
            el,
            "non-finite number in origin, axis or limits",
        ));
    }
    if j.kind != JointKind::Fixed {
        let n = (j.axis[0].powi(2) + j.axis[1].powi(2) + j.axis[2].powi(2)).sqrt();
        if (n - 1.0).abs() > 1e-6 {
            return Err(HandModelError::new(
                file,
                format!("{el} axis"),
                format!("expected a unit axis, got {:?}", j.axis),
            ));
        }
        if j.limits[0] > j.limits[1] {
            return Err(HandModelError::new(
                file,
                format!("{el} limits"),
                format!("lower {} > upper {}", j.limits[0], j.limits[1]),
            ));
        }
    }
    Ok(())
}

fn check_shape(file: &str, link: &str, shape: &Shape) -> Result<(), HandModelError> {
    let el = format!("link '{link}' shape");
    let positive = |v: f64| v.is_finite() && v > 0.0;
    let ok = match shape {
        Shape::Box { size } => size.iter().all(|&s| positive(s)),
        Shape::Capsule { radius, length } => {
            positive(*radius) && length.is_finite() && *length >= 0.0
        }
        Shape::Cylinder { radius, length } => positive(*radius) && positive(*length),
        Shape::Sphere { radius } => positive(*radius),
        Shape::Mesh { file: f, scale } => !f.is_empty() && scale.iter().all(|&s| positive(s)),
    };
    if ok {
        Ok(())
    } else {
        Err(HandModelError::new(
            file,
            el,
            format!("expected positive finite dimensions, got {shape:?}"),
        ))
    }
}
