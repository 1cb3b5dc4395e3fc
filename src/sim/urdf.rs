//! URDF loader: reads a URDF robot description into a [`HandModel`], so a user can bring another
//! hand (MANO variants, Shadow, Allegro).
//!
//! Accepted: `link` (`inertial`, `collision`, `visual` with `box`, `cylinder`, `sphere`, `mesh`
//! and RaiSim's `capsule`), `joint` of type fixed, revolute, continuous or prismatic with
//! `origin`, `axis`, `limit` (`velocity` optional, unlike rapier3d-urdf) and `dynamics`
//! damping. The XML declaration is skipped (the reference file declares version "0.0").
//! Keypoints and contact links are not part of URDF: they come from [`HandAnnotations`].

use crate::sim::hand_model::{
    check_link_count, Collision, ContactLink, HandModel, HandModelError, Inertial, Joint,
    JointKind, Keypoint, Link, Origin, Shape,
};
use std::collections::{HashMap, HashSet};
use std::path::Path;

/// The D-Grasp annotations of a hand that a URDF lacks.
#[derive(Clone, Debug)]
pub struct HandAnnotations {
    /// Keypoints as (name, joint name): the keypoint is the origin of that joint's child frame.
    pub keypoint_joints: Vec<String>,
    /// Contact links as (task name, link name).
    pub contact_links: Vec<(String, String)>,
}

impl HandAnnotations {
    /// The MANO convention of the reference (data README): keypoints `WRJ0rz` then per finger
    /// (index, middle, ring, little, thumb) `J2, J1, J0, Tip`; contact links palm then per finger
    /// proximal, middle, distal.
    pub fn mano() -> Self {
        let fingers = ["FF", "MF", "RF", "LF", "TH"];
        let mut keypoint_joints = vec!["WRJ0rz".to_string()];
        for f in fingers {
            for j in ["J2", "J1", "J0", "Tip"] {
                keypoint_joints.push(format!("{f}{j}"));
            }
        }
        let mut contact_links = vec![("palm".to_string(), "link_palm_rz".to_string())];
        for f in fingers {
            let lf = f.to_lowercase();
            for (part, short) in [("proximal", "pm"), ("middle", "md"), ("distal", "dd")] {
                contact_links.push((format!("{lf}_{part}"), format!("link_{lf}_{short}_z")));
            }
        }
        Self {
            keypoint_joints,
            contact_links,
        }
    }
}

/// Loads a URDF file into a validated [`HandModel`] with the given annotations.
///
/// Mesh paths are kept relative to the URDF's folder. Errors name the file and the element.
pub fn load_urdf(path: &Path, annotations: &HandAnnotations) -> Result<HandModel, HandModelError> {
    let file = path.display().to_string();
    let text = crate::io::input::read_input_text(path, crate::io::input::MAX_TEXT_BYTES)
        .map_err(|e| HandModelError::new(&file, "file", format!("cannot read: {e}")))?;
    parse_urdf(&text, &file, annotations)
}

/// Parses URDF text; `file` is used in error messages.
pub fn parse_urdf(
    text: &str,
    file: &str,
    annotations: &HandAnnotations,
) -> Result<HandModel, HandModelError> {
    let body = strip_xml_declaration(text);
    let doc = roxmltree::Document::parse(body)
        .map_err(|e| HandModelError::new(file, "xml", e.to_string()))?;
    let robot = doc.root_element();
    if robot.tag_name().name() != "robot" {
        return Err(HandModelError::new(
            file,
            format!("<{}>", robot.tag_name().name()),
            "expected the root element <robot>",
        ));
    }
    let name = robot.attribute("name").unwrap_or("robot").to_string();
    let mut links = Vec::new();
    let mut joints = Vec::new();
    for node in robot.children().filter(|n| n.is_element()) {
        match node.tag_name().name() {
            "link" => links.push(parse_link(node, file)?),
            "joint" => joints.push(parse_joint(node, file)?),
            _ => {}
        }
    }
    // Bounded before the tree is walked (a forest of many links would list every root).
    check_link_count(file, "robot", links.len())?;
    let joints = order_joints_depth_first(joints, &links, file)?;

    let child_of: HashMap<&str, &str> = joints
        .iter()
        .map(|j| (j.name.as_str(), j.child.as_str()))
        .collect();
    let mut keypoints = Vec::new();
    for k in &annotations.keypoint_joints {
        let link = child_of.get(k.as_str()).ok_or_else(|| {
            HandModelError::new(file, format!("keypoint '{k}'"), "no joint of that name")
        })?;
        keypoints.push(Keypoint {
            name: k.clone(),
            link: link.to_string(),
        });
    }
    let contact_links = annotations
        .contact_links
        .iter()
        .map(|(n, l)| ContactLink {
            name: n.clone(),
            link: l.clone(),
        })
        .collect();
    let model = HandModel {
        name,
        links,
        joints,
        keypoints,
        contact_links,
    };
    model.validate(file)?;
    Ok(model)
}

fn strip_xml_declaration(text: &str) -> &str {
    let t = text.trim_start_matches('\u{feff}').trim_start();
    if t.starts_with("<?xml") {
        if let Some(end) = t.find("?>") {
            return &t[end + 2..];
        }
    }
    t
}

/// Orders joints so that coordinates follow a depth-first walk of the tree from the root, children
/// in file order (RaiSim's generalized-coordinate order).
fn order_joints_depth_first(
    joints: Vec<Joint>,
    links: &[Link],
    file: &str,
) -> Result<Vec<Joint>, HandModelError> {
    for j in &joints {
        for (role, name) in [("parent", &j.parent), ("child", &j.child)] {
            if !links.iter().any(|l| &l.name == name) {
                return Err(HandModelError::new(
                    file,
                    format!("joint '{}' <{role}>", j.name),
                    format!("link '{name}' does not exist"),
                ));
            }
        }
    }
    let children: HashSet<&str> = joints.iter().map(|j| j.child.as_str()).collect();
    let roots: Vec<&Link> = links
        .iter()
        .filter(|l| !children.contains(l.name.as_str()))
        .collect();
    if roots.len() != 1 {
        let names: Vec<&str> = roots.iter().map(|l| l.name.as_str()).collect();
        return Err(HandModelError::new(
            file,
            "robot",
            format!("expected exactly one root link, found {names:?}"),
        ));
    }
    let ordered = depth_first_order(&roots[0].name, &joints, file)?;
    let mut used = vec![false; joints.len()];
    for &i in &ordered {
        used[i] = true;
    }
    if let Some(i) = used.iter().position(|u| !u) {
        return Err(HandModelError::new(
            file,
            format!("joint '{}'", joints[i].name),
            format!(
                "parent link '{}' is not connected to the root",
                joints[i].parent
            ),
        ));
    }
    Ok(ordered.into_iter().map(|i| joints[i].clone()).collect())
}

/// Pre-order walk from `root`: each joint below a link in file order, then the subtree of its
/// child; the joints' indices. Iterative (a chain of any length needs no stack depth); a joint
/// reached twice means the joint graph has a cycle.
fn depth_first_order(
    root: &str,
    joints: &[Joint],
    file: &str,
) -> Result<Vec<usize>, HandModelError> {
    let mut below: HashMap<&str, Vec<usize>> = HashMap::new();
    for (i, j) in joints.iter().enumerate() {
        below.entry(j.parent.as_str()).or_default().push(i);
    }
    let mut used = vec![false; joints.len()];
    let mut ordered = Vec::with_capacity(joints.len());
    let mut stack: Vec<usize> = below
        .get(root)
        .into_iter()
        .flatten()
        .rev()
        .copied()
        .collect();
    while let Some(i) = stack.pop() {
        if used[i] {
            return Err(HandModelError::new(
                file,
                format!("joint '{}'", joints[i].name),
                "the joint graph has a cycle",
            ));
        }
        used[i] = true;
        ordered.push(i);
        if let Some(next) = below.get(joints[i].child.as_str()) {
            stack.extend(next.iter().rev());
        }
    }
    Ok(ordered)
}

fn parse_vec3(
    node: roxmltree::Node,
    attr: &str,
    default: [f64; 3],
    file: &str,
    el: &str,
) -> Result<[f64; 3], HandModelError> {
    match node.attribute(attr) {
        None => Ok(default),
        Some(s) => {
            let v: Vec<f64> = s
                .split_whitespace()
                .map(|t| t.parse::<f64>())
                .collect::<Result<_, _>>()
                .map_err(|_| {
                    HandModelError::new(
                        file,
                        format!("{el} @{attr}"),
                        format!("expected three numbers, got '{s}'"),
                    )
                })?;
            if v.len() != 3 || v.iter().any(|x| !x.is_finite()) {
                return Err(HandModelError::new(
                    file,
                    format!("{el} @{attr}"),
                    format!("expected three finite numbers, got '{s}'"),
                ));
            }
            Ok([v[0], v[1], v[2]])
        }
    }
}

fn parse_f64(
    node: roxmltree::Node,
    attr: &str,
    file: &str,
    el: &str,
) -> Result<f64, HandModelError> {
    let s = node
        .attribute(attr)
        .ok_or_else(|| HandModelError::new(file, el, format!("missing attribute '{attr}'")))?;
    let v = s.trim().parse::<f64>().map_err(|_| {
        HandModelError::new(
            file,
            format!("{el} @{attr}"),
            format!("expected a number, got '{s}'"),
        )
    })?;
    if !v.is_finite() {
        return Err(HandModelError::new(
            file,
            format!("{el} @{attr}"),
            format!("expected a finite number, got '{s}'"),
        ));
    }
    Ok(v)
}

fn child<'a, 'i>(node: roxmltree::Node<'a, 'i>, tag: &str) -> Option<roxmltree::Node<'a, 'i>> {
    node.children()
        .find(|n| n.is_element() && n.tag_name().name() == tag)
}

fn parse_origin(node: roxmltree::Node, file: &str, el: &str) -> Result<Origin, HandModelError> {
    match child(node, "origin") {
        None => Ok(Origin::default()),
        Some(o) => Ok(Origin {
            xyz: parse_vec3(o, "xyz", [0.0; 3], file, &format!("{el} <origin>"))?,
            rpy: parse_vec3(o, "rpy", [0.0; 3], file, &format!("{el} <origin>"))?,
        }),
    }
}

fn parse_geometry(node: roxmltree::Node, file: &str, el: &str) -> Result<Shape, HandModelError> {
    let g = child(node, "geometry")
        .ok_or_else(|| HandModelError::new(file, el, "missing <geometry>"))?;
    let shape_node = g
        .children()
        .find(|n| n.is_element())
        .ok_or_else(|| HandModelError::new(file, format!("{el} <geometry>"), "empty geometry"))?;
    let sel = format!("{el} <{}>", shape_node.tag_name().name());
    let shape = match shape_node.tag_name().name() {
        "box" => Shape::Box {
            size: parse_vec3(shape_node, "size", [f64::NAN; 3], file, &sel)?,
        },
        "capsule" => Shape::Capsule {
            radius: parse_f64(shape_node, "radius", file, &sel)?,
            length: parse_f64(shape_node, "length", file, &sel)?,
        },
        "cylinder" => Shape::Cylinder {
            radius: parse_f64(shape_node, "radius", file, &sel)?,
            length: parse_f64(shape_node, "length", file, &sel)?,
        },
        "sphere" => Shape::Sphere {
            radius: parse_f64(shape_node, "radius", file, &sel)?,
        },
        "mesh" => Shape::Mesh {
            file: shape_node
                .attribute("filename")
                .ok_or_else(|| HandModelError::new(file, &sel, "missing attribute 'filename'"))?
                .to_string(),
            scale: parse_vec3(shape_node, "scale", [1.0; 3], file, &sel)?,
        },
        other => {
            return Err(HandModelError::new(
                file,
                format!("{el} <geometry>"),
                format!("unknown shape <{other}>; expected box, capsule, cylinder, sphere or mesh"),
            ))
        }
    };
    if let Shape::Box { size } = &shape {
        if size.iter().any(|v| v.is_nan()) {
            return Err(HandModelError::new(file, sel, "missing attribute 'size'"));
        }
    }
    Ok(shape)
}

fn parse_link(node: roxmltree::Node, file: &str) -> Result<Link, HandModelError> {
    let name = node
        .attribute("name")
        .ok_or_else(|| HandModelError::new(file, "<link>", "missing attribute 'name'"))?
        .to_string();
    let el = format!("link '{name}'");
    let inertial = match child(node, "inertial") {
        None => None,
        Some(i) => {
            let iel = format!("{el} <inertial>");
            let mass_node = child(i, "mass")
                .ok_or_else(|| HandModelError::new(file, &iel, "missing <mass>"))?;
            let mass = parse_f64(mass_node, "value", file, &format!("{iel} <mass>"))?;
            let inertia = match child(i, "inertia") {
                None => [0.0; 6],
                Some(t) => {
                    let tel = format!("{iel} <inertia>");
                    let mut v = [0.0; 6];
                    for (k, a) in ["ixx", "ixy", "ixz", "iyy", "iyz", "izz"]
                        .iter()
                        .enumerate()
                    {
                        v[k] = parse_f64(t, a, file, &tel)?;
                    }
                    v
                }
            };
            Some(Inertial {
                mass,
                origin: parse_origin(i, file, &iel)?,
                inertia,
            })
        }
    };
    let mut collisions = Vec::new();
    let mut visuals = Vec::new();
    for c in node.children().filter(|n| n.is_element()) {
        let tag = c.tag_name().name();
        if tag == "collision" || tag == "visual" {
            let cel = format!("{el} <{tag}>");
            let item = Collision {
                origin: parse_origin(c, file, &cel)?,
                shape: parse_geometry(c, file, &cel)?,
            };
            if tag == "collision" {
                collisions.push(item);
            } else {
                visuals.push(item);
            }
        }
    }
    Ok(Link {
        name,
        inertial,
        collisions,
        visuals,
    })
}

fn parse_joint(node: roxmltree::Node, file: &str) -> Result<Joint, HandModelError> {
    let name = node
        .attribute("name")
        .ok_or_else(|| HandModelError::new(file, "<joint>", "missing attribute 'name'"))?
        .to_string();
    let el = format!("joint '{name}'");
    let ty = node
        .attribute("type")
        .ok_or_else(|| HandModelError::new(file, &el, "missing attribute 'type'"))?;
    let kind = match ty {
        "fixed" => JointKind::Fixed,
        "revolute" | "continuous" => JointKind::Revolute,
        "prismatic" => JointKind::Prismatic,
        other => {
            return Err(HandModelError::new(
                file,
                &el,
                format!(
                "unknown joint type '{other}'; expected fixed, revolute, continuous or prismatic"
            ),
            ))
        }
    };
    let link_attr = |tag: &str| -> Result<String, HandModelError> {
        child(node, tag)
            .and_then(|n| n.attribute("link"))
            .map(str::to_string)
            .ok_or_else(|| {
                HandModelError::new(
                    file,
                    format!("{el} <{tag}>"),
                    format!("missing <{tag} link=…>"),
                )
            })
    };
    let parent = link_attr("parent")?;
    let child_link = link_attr("child")?;
    let origin = parse_origin(node, file, &el)?;
    let mut axis = [0.0; 3];
    let mut limits = [0.0; 2];
    let mut effort = 0.0;
    if kind != JointKind::Fixed {
        let a = match child(node, "axis") {
            Some(a) => parse_vec3(a, "xyz", [1.0, 0.0, 0.0], file, &format!("{el} <axis>"))?,
            None => [1.0, 0.0, 0.0],
        };
        let n = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
        if n < 1e-9 {
            return Err(HandModelError::new(
                file,
                format!("{el} <axis>"),
                "zero axis",
            ));
        }
        axis = [a[0] / n, a[1] / n, a[2] / n];
        if ty == "continuous" {
            limits = [-1e6, 1e6];
        } else {
            let l = child(node, "limit").ok_or_else(|| {
                HandModelError::new(file, &el, format!("{ty} joint without <limit lower upper>"))
            })?;
            let lel = format!("{el} <limit>");
            limits = [
                parse_f64(l, "lower", file, &lel)?,
                parse_f64(l, "upper", file, &lel)?,
            ];
            if l.attribute("effort").is_some() {
                effort = parse_f64(l, "effort", file, &lel)?;
            }
        }
    }
    let damping = match child(node, "dynamics") {
        Some(d) if d.attribute("damping").is_some() => {
            parse_f64(d, "damping", file, &format!("{el} <dynamics>"))?
        }
        _ => 0.0,
    };
    Ok(Joint {
        name,
        kind,
        parent,
        child: child_link,
        origin,
        axis,
        limits,
        damping,
        effort,
    })
}
