//! A simple kinematic grasp synthesiser for the project's demo labels (`dgrasp synth-labels`).
//!
//! Per grasp: the object rests on the reference table; an approach direction and a roll about it
//! are sampled; the palm is turned to face the object and moved toward it until the open hand
//! touches; then every finger closes joint by joint (proximal, middle, distal flexion together)
//! and each joint stops at the first contact with the object or the table. Keypoints come from
//! forward kinematics and target contacts from the reference's rule (contact link closer than
//! 1.5 cm to the object). Grasps whose hand enters the table or that do not oppose the thumb to
//! at least two fingers are rejected and resampled. Output is the DexYCB motion-capture schema.

use crate::data::objects::{Catalogue, CollisionKind, ObjectInfo};
use crate::io::{Array, ArrayFile};
use crate::rng::Xorshift;
use crate::sim::hand_geometry::HandGeometry;
use crate::sim::hand_model::HandModel;
use crate::sim::kinematics::Kinematics;
use crate::sim::rotation::{matrix_to_euler_xyz, quat_to_wxyz};
use nalgebra::{Isometry3, Matrix3, Point3, Translation3, UnitQuaternion, Vector3};
use rapier3d::prelude::SharedShape;
use std::collections::BTreeMap;

/// Distance (m) below which a contact link is a target contact (the reference's rule).
pub const TARGET_CONTACT_DISTANCE: f64 = 0.015;
/// Distance (m) at which a closing joint stops: the link is touching.
const TOUCH_DISTANCE: f64 = 0.001;
/// Extra flexion (rad) given to every joint that stopped at a contact, so that the label presses
/// into the object a little as motion-capture labels do and PD at the label squeezes.
const SQUEEZE: f64 = 0.1;
/// Flexion increment (rad) while closing.
const CLOSE_STEP: f64 = 0.02;
/// Approach increment (m) while moving the open hand toward the object.
const APPROACH_STEP: f64 = 0.002;
/// How far (m) the episode's initial wrist sits behind the grasp, along the approach direction.
const INITIAL_BACKOFF: f64 = 0.06;
/// Table top height (m) of the reference world; objects rest on it.
const TABLE_TOP_Z: f64 = 0.5;

/// What to synthesise.
#[derive(Clone, Debug)]
pub struct SynthConfig {
    /// Catalogue ids of primitive objects (box or cylinder).
    pub objects: Vec<u32>,
    /// Accepted grasps per object.
    pub grasps_per_object: usize,
    /// Random seed.
    pub seed: u64,
    /// Attempts per object before giving up.
    pub max_attempts: usize,
}

/// Per object: grasps accepted and attempts made.
#[derive(Clone, Debug, PartialEq)]
pub struct SynthStats {
    /// Object id.
    pub object: u32,
    /// Accepted grasps.
    pub accepted: usize,
    /// Attempts (accepted + rejected).
    pub attempts: usize,
    /// Mean number of target contacts of the accepted grasps.
    pub mean_target_contacts: f64,
}

/// The flexion coordinates of each finger, proximal to distal (index, middle, ring, little,
/// thumb); the thumb closes about x (its J1 and J0).
const FINGER_FLEXION: [[usize; 3]; 5] = [
    [8, 11, 14],
    [17, 20, 23],
    [26, 29, 32],
    [35, 38, 41],
    [42, 45, 48],
];

/// Open pre-shape: slight flexion, thumb turned toward the palm.
fn preshape(n: usize) -> Vec<f64> {
    let mut q = vec![0.0; n];
    for f in &FINGER_FLEXION[..4] {
        for &c in f {
            q[c] = 0.1;
        }
    }
    q[42] = 0.9; // THJ2 about x: opposition
    q[43] = 0.3;
    q
}

struct Scene {
    object: SharedShape,
    object_pose: Isometry3<f64>,
    table: SharedShape,
    table_pose: Isometry3<f64>,
    height: f64,
}

fn scene(info: &ObjectInfo) -> Result<Scene, String> {
    let (object, correction, height) = match info.collision {
        CollisionKind::Box => (
            SharedShape::cuboid(
                info.dims[0] as f32 / 2.0,
                info.dims[1] as f32 / 2.0,
                info.dims[2] as f32 / 2.0,
            ),
            UnitQuaternion::identity(),
            info.dims[2],
        ),
        CollisionKind::Cylinder => (
            SharedShape::cylinder(info.dims[1] as f32 / 2.0, info.dims[0] as f32),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2),
            info.dims[1],
        ),
        k => {
            return Err(format!(
                "object {} ({}) has collision kind {}: synth-labels supports primitive boxes and cylinders",
                info.id,
                info.name,
                k.name()
            ))
        }
    };
    let object_pose = Isometry3::from_parts(
        Translation3::new(0.5, 0.0, TABLE_TOP_Z + height / 2.0),
        correction,
    );
    Ok(Scene {
        object,
        object_pose,
        table: SharedShape::cuboid(1.0, 0.5, 0.25),
        table_pose: Isometry3::translation(1.25, 0.0, 0.25),
        height,
    })
}

/// The hand-frame facts the placement needs, from forward kinematics at q = 0.
struct HandFrame {
    palm_center: Vector3<f64>,
    basis: Matrix3<f64>,
}

fn hand_frame(kin: &Kinematics) -> HandFrame {
    let kp = kin.keypoints(&Isometry3::identity(), &vec![0.0; kin.num_dofs()]);
    let wrist = kp[0].coords;
    let mcp: Vec<Vector3<f64>> = [1, 5, 9, 13].iter().map(|&i| kp[i].coords).collect();
    let palm_center = (wrist + mcp.iter().sum::<Vector3<f64>>()) / 5.0;
    let fingers = (mcp[1] - wrist).normalize();
    // The MANO palm faces −y in the hand frame (fingers flex toward −y).
    let normal = (-Vector3::y() - fingers * fingers.dot(&-Vector3::y())).normalize();
    HandFrame {
        palm_center,
        basis: Matrix3::from_columns(&[normal, fingers, normal.cross(&fingers)]),
    }
}

struct Synth<'a> {
    kin: Kinematics,
    geometry: HandGeometry,
    frame: HandFrame,
    /// Per coordinate: the links it moves (its joint's child and every descendant).
    moved_links: Vec<Vec<bool>>,
    model: &'a HandModel,
}

impl<'a> Synth<'a> {
    fn new(model: &'a HandModel) -> Self {
        let kin = Kinematics::new(model);
        let n_links = model.links.len();
        let mut moved_links = Vec::new();
        for &j in &model.dof_joints() {
            let mut moved = vec![false; n_links];
            moved[model.link_index(&model.joints[j].child).expect("validated")] = true;
            // Joints are listed parents first: one pass marks every descendant.
            for joint in &model.joints {
                let p = model.link_index(&joint.parent).expect("validated");
                if moved[p] {
                    moved[model.link_index(&joint.child).expect("validated")] = true;
                }
            }
            moved_links.push(moved);
        }
        Self {
            frame: hand_frame(&kin),
            geometry: HandGeometry::new(model),
            kin,
            moved_links,
            model,
        }
    }

    fn distances(&self, q: &[f64], s: &Scene, links: impl Fn(usize) -> bool + Copy) -> (f64, f64) {
        let poses = self.kin.link_poses(&Isometry3::identity(), q);
        (
            self.geometry
                .distance_to(&poses, links, &s.object, &s.object_pose),
            self.geometry
                .distance_to(&poses, links, &s.table, &s.table_pose),
        )
    }

    /// One attempt; `None` when rejected.
    fn attempt(&self, s: &Scene, rng: &mut Xorshift) -> Option<(Vec<f64>, Vec<f64>, Vec<f64>)> {
        let n = self.kin.num_dofs();
        let az = (rng.uniform() * 2.0 - 1.0) * std::f64::consts::PI;
        let el = rng.uniform() * 1.1;
        let roll = (rng.uniform() * 2.0 - 1.0) * std::f64::consts::PI;
        let along = (rng.uniform() * 2.0 - 1.0) * 0.25 * s.height;
        let d = Vector3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
        let e1 = d
            .cross(&Vector3::z())
            .try_normalize(1e-9)
            .unwrap_or(Vector3::x());
        let e2 = d.cross(&e1);
        let u = e1 * roll.cos() + e2 * roll.sin();
        let world = Matrix3::from_columns(&[-d, u, (-d).cross(&u)]);
        let rot = world * self.frame.basis.transpose();
        let aim = s.object_pose.translation.vector + Vector3::new(0.0, 0.0, along);

        let mut q = preshape(n);
        q[3..6].copy_from_slice(&matrix_to_euler_xyz(&rot));
        let set_wrist = |q: &mut Vec<f64>, dist: f64| {
            let p = aim + d * dist - rot * self.frame.palm_center;
            q[0..3].copy_from_slice(&[p.x, p.y, p.z]);
        };
        // Approach: from 25 cm away until the open hand touches the object.
        let mut dist = 0.25;
        set_wrist(&mut q, dist);
        if self.distances(&q, s, |_| true).0 < TOUCH_DISTANCE {
            return None;
        }
        loop {
            let mut next = q.clone();
            set_wrist(&mut next, dist - APPROACH_STEP);
            if self.distances(&next, s, |_| true).0 < TOUCH_DISTANCE || dist < -0.1 {
                break;
            }
            q = next;
            dist -= APPROACH_STEP;
        }
        if self.distances(&q, s, |_| true).1 < 0.0 {
            return None;
        }
        let open = q.clone();

        // Close: every finger's flexion joints step together; a joint stops when a link it
        // moves would touch the object or enter the table.
        let lim = self.model.dof_limits();
        let mut active: Vec<usize> = FINGER_FLEXION.iter().flatten().copied().collect();
        let mut stopped_at_contact = Vec::new();
        while !active.is_empty() {
            active.retain(|&c| {
                let target = (q[c] + CLOSE_STEP).min(lim[c][1]);
                if target <= q[c] {
                    return false;
                }
                let mut next = q.clone();
                next[c] = target;
                let moved = &self.moved_links[c];
                let (to_obj, to_table) = self.distances(&next, s, |l| moved[l]);
                if to_obj < TOUCH_DISTANCE || to_table < 0.0 {
                    if to_obj < TOUCH_DISTANCE {
                        stopped_at_contact.push(c);
                    }
                    return false;
                }
                q = next;
                true
            });
        }
        // Accept: the thumb and at least two other fingers touch, no link in the table.
        let touch_q = q.clone();
        for &c in &stopped_at_contact {
            q[c] = (q[c] + SQUEEZE).min(lim[c][1]);
        }
        let poses = self.kin.link_poses(&Isometry3::identity(), &touch_q);
        let dists = self
            .geometry
            .contact_link_distances(&poses, &s.object, &s.object_pose);
        let touching =
            |links: std::ops::Range<usize>| dists[links].iter().any(|&x| x < 2.0 * TOUCH_DISTANCE);
        let fingers = (0..4).filter(|f| touching(1 + 3 * f..4 + 3 * f)).count();
        if !touching(13..16) || fingers < 2 || self.distances(&touch_q, s, |_| true).1 < 0.0 {
            return None;
        }
        // The episode starts with the open hand backed off along the approach direction.
        let mut initial = open;
        for k in 0..3 {
            initial[k] += d[k] * INITIAL_BACKOFF;
        }
        Some((q, initial, dists))
    }
}

/// Synthesises labels for the configured objects (ids of `catalogue`); returns the label arrays
/// (DexYCB motion-capture schema) and per-object statistics.
pub fn synthesise(
    model: &HandModel,
    cfg: &SynthConfig,
    catalogue: &Catalogue,
) -> Result<(ArrayFile, Vec<SynthStats>), String> {
    let synth = Synth::new(model);
    let mut cols: BTreeMap<&str, Vec<f64>> = BTreeMap::new();
    let mut stats = Vec::new();
    let mut rows = 0;
    for &id in &cfg.objects {
        let info = catalogue
            .get(id)
            .ok_or_else(|| format!("unknown object id {id}"))?;
        let s = scene(info)?;
        let mut rng = Xorshift::new(cfg.seed ^ (id as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
        let (mut accepted, mut attempts, mut contacts_sum) = (0, 0, 0usize);
        while accepted < cfg.grasps_per_object && attempts < cfg.max_attempts {
            attempts += 1;
            let Some((q, initial, dists)) = synth.attempt(&s, &mut rng) else {
                continue;
            };
            accepted += 1;
            rows += 1;
            let contacts: Vec<f64> = dists
                .iter()
                .map(|&x| f64::from(u8::from(x < TARGET_CONTACT_DISTANCE)))
                .collect();
            contacts_sum += contacts.iter().filter(|&&c| c > 0.0).count();
            let kp = synth.kin.keypoints(&Isometry3::identity(), &q);
            let t = s.object_pose.translation.vector;
            // The object frame of a label: its resting pose with the primitive's own axes
            // (cylinder axis = object z), i.e. identity orientation on the table.
            let obj_quat = UnitQuaternion::identity();
            let obj: Vec<f64> = [t.x, t.y, t.z]
                .into_iter()
                .chain(quat_to_wxyz(&obj_quat))
                .collect();
            let rel: Vec<f64> = kp
                .iter()
                .flat_map(|p: &Point3<f64>| {
                    let r = obj_quat.inverse_transform_vector(&(p.coords - t));
                    [r.x, r.y, r.z]
                })
                .collect();
            cols.entry("final_qpos").or_default().extend(&q);
            cols.entry("final_pose").or_default().extend(&q[3..]);
            cols.entry("final_ee")
                .or_default()
                .extend(kp.iter().flat_map(|p| [p.x, p.y, p.z]));
            cols.entry("final_ee_rel").or_default().extend(rel);
            cols.entry("final_obj_pos").or_default().extend(&obj);
            cols.entry("final_contacts").or_default().extend(contacts);
            cols.entry("qpos_reset").or_default().extend(initial);
            cols.entry("obj_pose_reset").or_default().extend(&obj);
            cols.entry("obj_w_stacked").or_default().push(info.mass);
            cols.entry("obj_idx_stacked")
                .or_default()
                .push(f64::from(id - 1));
            cols.entry("obj_dim_stacked").or_default().extend(info.dims);
            cols.entry("obj_type_stacked")
                .or_default()
                .push(match info.collision {
                    CollisionKind::Cylinder => 0.0,
                    _ => 1.0,
                });
            cols.entry("label_object_id")
                .or_default()
                .push(f64::from(id));
        }
        if accepted < cfg.grasps_per_object {
            return Err(format!(
                "object {id} ({}): only {accepted} of {} grasps accepted in {attempts} attempts",
                info.name, cfg.grasps_per_object
            ));
        }
        stats.push(SynthStats {
            object: id,
            accepted,
            attempts,
            mean_target_contacts: contacts_sum as f64 / accepted.max(1) as f64,
        });
    }
    let mut file = ArrayFile::default();
    for (name, data) in cols {
        let w = data.len() / rows.max(1);
        let shape = if w == 1 { vec![rows] } else { vec![rows, w] };
        file.arrays.insert(name.to_string(), Array { shape, data });
    }
    Ok((file, stats))
}

/// The arrays stored as int32 in a written label file.
pub const INT32_FIELDS: [&str; 3] = ["obj_idx_stacked", "obj_type_stacked", "label_object_id"];
