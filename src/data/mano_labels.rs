//! Grasp labels from MANO parameters and back (`dgrasp labels from-mano`, `labels to-mano`).
//!
//! The MANO side is the GraspXL-style layout `EpisodeRecord::to_graspxl` writes, one row per
//! grasp: `right_hand.trans` (N×3, the wrist joint's world position, m), `right_hand.rot` (N×3,
//! the global wrist rotation, axis-angle), `right_hand.pose` (N×45, the 15 finger joints as
//! axis-angle in MANO's joint order: index, middle, little, ring, thumb, each proximal →
//! distal), `object.trans` (N×3, m) and `object.rot` (N×3, axis-angle) the object's world pose,
//! `object.id` (N, catalogue id). Optional: `right_hand.betas` (N×10, MANO shape; the hand here
//! is the mean shape) and an initial hand `init_right_hand.{trans,rot,pose}`.
//!
//! Each joint's rotation is our joint's intrinsic XYZ Euler triple (the MANO URDF's three
//! revolute joints about x, y, z), so a label's `final_qpos` is the Euler decomposition of the
//! axis-angles ([`crate::sim::rotation::matrix_to_euler_xyz`], middle angle in [−π/2, π/2]).
//! Keypoints come from our forward kinematics, target contacts from the hand–object distances
//! (a contact link closer than [`TARGET_CONTACT_DISTANCE`]), the initial hand, when not given,
//! from the reference's rule for labels without one (the grasp moved back along the
//! object-to-wrist direction, `qpos_reset[0:3] = q[0:3] − (t_obj − q[0:3])`).

use crate::data::episode::MANO_FROM_OURS;
use crate::data::grasp_synth::TARGET_CONTACT_DISTANCE;
use crate::data::labels::GraspLabel;
use crate::data::objects::{Catalogue, CollisionKind};
use crate::io::{Array, ArrayFile};
use crate::sim::hand_geometry::HandGeometry;
use crate::sim::hand_model::{HandModel, MANO_COORDS};
use crate::sim::kinematics::Kinematics;
use crate::sim::rotation::{euler_xyz_to_quat, matrix_to_euler_xyz, quat_to_wxyz};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use std::path::Path;

/// Largest |β| still taken as the mean shape.
pub const MEAN_SHAPE_TOLERANCE: f64 = 1e-6;

/// The 51 coordinates (wrist translation, wrist Euler XYZ, 45 finger Euler angles in our
/// finger order) of a MANO hand: wrist joint position `trans` (m, world), global rotation `rot`
/// and finger joints `pose` (axis-angle, MANO order, absolute: the mean pose already added).
pub fn qpos_from_mano(trans: &[f64], rot: &[f64], pose: &[f64]) -> Vec<f64> {
    let euler = |aa: &[f64]| {
        let q = UnitQuaternion::from_scaled_axis(Vector3::new(aa[0], aa[1], aa[2]));
        matrix_to_euler_xyz(q.to_rotation_matrix().matrix())
    };
    let mut q = vec![0.0; MANO_COORDS];
    q[0..3].copy_from_slice(&trans[0..3]);
    q[3..6].copy_from_slice(&euler(rot));
    for (block, &finger) in MANO_FROM_OURS.iter().enumerate() {
        for joint in 0..3 {
            let m = block * 9 + joint * 3;
            let i = 6 + finger * 9 + joint * 3;
            q[i..i + 3].copy_from_slice(&euler(&pose[m..m + 3]));
        }
    }
    q
}

/// A label's grasp as MANO parameters (one row of the layout above): trans, rot, pose.
pub fn mano_from_qpos(q: &[f64]) -> ([f64; 3], [f64; 3], Vec<f64>) {
    let rot = euler_xyz_to_quat([q[3], q[4], q[5]]).scaled_axis();
    (
        [q[0], q[1], q[2]],
        [rot.x, rot.y, rot.z],
        crate::data::episode::mano_finger_pose(q),
    )
}

/// The labels' grasps in the MANO layout (`labels to-mano`), with their objects' poses and ids.
pub fn labels_to_mano(labels: &[GraspLabel]) -> ArrayFile {
    let mut cols: Vec<(&str, usize, Vec<f64>)> = [
        ("right_hand.trans", 3),
        ("right_hand.rot", 3),
        ("right_hand.pose", 45),
        ("object.trans", 3),
        ("object.rot", 3),
        ("object.id", 1),
    ]
    .into_iter()
    .map(|(n, w)| (n, w, Vec::new()))
    .collect();
    for l in labels {
        let (t, r, p) = mano_from_qpos(&l.grasp_qpos);
        let o = &l.object_grasp_pose;
        let orot = o.isometry().rotation.scaled_axis();
        cols[0].2.extend(t);
        cols[1].2.extend(r);
        cols[2].2.extend(p);
        cols[3].2.extend(o.position);
        cols[4].2.extend([orot.x, orot.y, orot.z]);
        cols[5].2.push(f64::from(l.object.id));
    }
    let mut f = ArrayFile::default();
    for (name, w, data) in cols {
        let shape = if w == 1 {
            vec![labels.len()]
        } else {
            vec![labels.len(), w]
        };
        f.arrays.insert(name.into(), Array { shape, data });
    }
    f
}

/// How `labels_from_mano` reads the pose and shape.
#[derive(Clone, Debug, Default)]
pub struct ManoOptions {
    /// MANO's `hands_mean` (45, axis-angle, MANO order), added to every pose row; `None`: the
    /// poses are absolute (`flat_hand_mean`).
    pub hands_mean: Option<Vec<f64>>,
    /// The object of every row when the file has no `object.id`.
    pub object: Option<u32>,
    /// Accept shapes other than the mean (the labels are made with the mean hand anyway).
    pub accept_shape: bool,
}

/// The per-grasp arrays of a MANO-parameter file, checked (widths, row counts, finite values,
/// the mean shape), the finger poses made absolute.
struct ManoGrasps {
    n: usize,
    trans: Vec<f64>,
    rot: Vec<f64>,
    pose: Vec<f64>,
    otrans: Vec<f64>,
    orot: Vec<f64>,
    ids: Vec<u32>,
    /// The initial hand (`init_right_hand.*`: trans, rot, pose), when given.
    init: Option<(Vec<f64>, Vec<f64>, Vec<f64>)>,
}

/// Largest translation coordinate a MANO grasp may give (m).
pub const MAX_MANO_TRANSLATION_M: f64 = 10.0;

/// Largest axis-angle component a MANO grasp may give (rad, two turns).
pub const MAX_MANO_ROTATION_RAD: f64 = 4.0 * std::f64::consts::PI;

impl ManoGrasps {
    /// Reads the arrays of `mano` (named `name` in errors); warnings for accepted non-mean shapes.
    fn read(
        mano: &ArrayFile,
        name: &str,
        opts: &ManoOptions,
    ) -> anyhow::Result<(Self, Vec<String>)> {
        let field = |f: &str, w: usize| -> anyhow::Result<Vec<f64>> {
            let a = mano
                .arrays
                .get(f)
                .ok_or_else(|| anyhow::anyhow!("{name}: `{f}`: missing array"))?;
            let width: usize = a.shape.iter().skip(1).product();
            let rows = a.shape.first().copied().unwrap_or(0);
            anyhow::ensure!(
                width.max(1) == w && a.data.len() == rows * w,
                "{name}: `{f}`: expected N×{w} values, got shape {:?}",
                a.shape
            );
            if let Some(i) = a.data.iter().position(|x| !x.is_finite()) {
                anyhow::bail!(
                    "{name}: `{f}`: row {}: value {} is not finite",
                    i / w,
                    a.data[i]
                );
            }
            // Rotations (axis-angle) of at most a few turns and translations within a
            // workspace: larger values are a units error (sin/cos of 1e300 are noise).
            let bound = if f.ends_with(".trans") {
                MAX_MANO_TRANSLATION_M
            } else if f.ends_with(".rot") || f.ends_with(".pose") {
                MAX_MANO_ROTATION_RAD
            } else {
                f64::INFINITY
            };
            if let Some(i) = a.data.iter().position(|x| x.abs() > bound) {
                anyhow::bail!(
                    "{name}: `{f}`: row {}: value {} is beyond ±{bound}",
                    i / w,
                    a.data[i]
                );
            }
            Ok(a.data.clone())
        };
        let trans = field("right_hand.trans", 3)?;
        let n = trans.len() / 3;
        let rows = |f: &str, w: usize| -> anyhow::Result<Vec<f64>> {
            let v = field(f, w)?;
            anyhow::ensure!(
                v.len() == n * w,
                "{name}: `{f}`: {} rows, `right_hand.trans` has {n}",
                v.len() / w
            );
            Ok(v)
        };
        let rot = rows("right_hand.rot", 3)?;
        let mut pose = rows("right_hand.pose", 45)?;
        let otrans = rows("object.trans", 3)?;
        let orot = rows("object.rot", 3)?;
        let ids: Vec<u32> = if mano.arrays.contains_key("object.id") {
            rows("object.id", 1)?.iter().map(|&x| x as u32).collect()
        } else {
            let id = opts.object.ok_or_else(|| {
                anyhow::anyhow!(
                    "{name}: no `object.id`: give the object of every grasp with --object ID"
                )
            })?;
            vec![id; n]
        };
        let mut warnings = Vec::new();
        if mano.arrays.contains_key("right_hand.betas") {
            let betas = rows("right_hand.betas", 10)?;
            if let Some(i) = betas.iter().position(|b| b.abs() > MEAN_SHAPE_TOLERANCE) {
                let msg = format!(
                    "{name}: `right_hand.betas`: row {}: β{} = {} is not the mean shape; the simulated hand is MANO's mean shape",
                    i / 10,
                    i % 10,
                    betas[i]
                );
                anyhow::ensure!(
                    opts.accept_shape,
                    "{msg} (--accept-shape takes the grasps anyway)"
                );
                warnings.push(msg + ": taken with the mean hand");
            }
        }
        if let Some(mean) = &opts.hands_mean {
            anyhow::ensure!(
                mean.len() == 45,
                "the hands mean: expected 45 values, got {}",
                mean.len()
            );
            for (k, p) in pose.iter_mut().enumerate() {
                *p += mean[k % 45];
            }
        }
        let init = match mano.arrays.contains_key("init_right_hand.trans") {
            true => Some((
                rows("init_right_hand.trans", 3)?,
                rows("init_right_hand.rot", 3)?,
                rows("init_right_hand.pose", 45)?,
            )),
            false => None,
        };
        Ok((
            Self {
                n,
                trans,
                rot,
                pose,
                otrans,
                orot,
                ids,
                init,
            },
            warnings,
        ))
    }
}

/// What turning one grasp into a label needs besides the grasp.
struct RowContext<'a> {
    name: &'a str,
    opts: &'a ManoOptions,
    catalogue: &'a Catalogue,
    data: Option<&'a Path>,
    kin: Kinematics,
    geometry: HandGeometry,
}

/// The label columns of grasp `i` of `g`, pushed onto `push(column, values)`.
fn label_row(
    g: &ManoGrasps,
    i: usize,
    ctx: &RowContext,
    push: &mut dyn FnMut(&'static str, &[f64]),
) -> anyhow::Result<()> {
    let name = ctx.name;
    let r3 = |v: &[f64]| [v[3 * i], v[3 * i + 1], v[3 * i + 2]];
    let info = ctx.catalogue.get(g.ids[i]).ok_or_else(|| {
        anyhow::anyhow!(
            "{name}: row {i}: unknown object id {} (not in the catalogue)",
            g.ids[i]
        )
    })?;
    let q = qpos_from_mano(&r3(&g.trans), &r3(&g.rot), &g.pose[45 * i..45 * i + 45]);
    let object_rot = UnitQuaternion::from_scaled_axis(Vector3::from(r3(&g.orot)));
    let object_pose =
        Isometry3::from_parts(Translation3::from(Vector3::from(r3(&g.otrans))), object_rot);
    let obj: Vec<f64> = r3(&g.otrans)
        .into_iter()
        .chain(quat_to_wxyz(&object_rot))
        .collect();
    let keypoints = ctx.kin.keypoints(&Isometry3::identity(), &q);
    let rel: Vec<f64> = keypoints
        .iter()
        .flat_map(|p| {
            let r = object_pose.inverse_transform_point(p);
            [r.x, r.y, r.z]
        })
        .collect();
    let spec = crate::data::mesh::object_spec(
        &crate::data::labels::LabelObject::from_info(info),
        ctx.data,
        crate::data::mesh::MeshCollision::ConvexHull,
        crate::sim::object::ObjectInertia::Identity,
    )
    .map_err(|e| anyhow::anyhow!("{name}: row {i}: object {}: {e}", info.id))?;
    let dists = ctx.geometry.contact_link_distances(
        &ctx.kin.link_poses(&Isometry3::identity(), &q),
        &spec.shape(),
        &object_pose,
    );
    let contacts: Vec<f64> = dists
        .iter()
        .map(|&d| f64::from(u8::from(d < TARGET_CONTACT_DISTANCE)))
        .collect();
    let initial = match &g.init {
        Some((t, r, p)) => {
            let mut p = p[45 * i..45 * i + 45].to_vec();
            if let Some(mean) = &ctx.opts.hands_mean {
                for (k, x) in p.iter_mut().enumerate() {
                    *x += mean[k];
                }
            }
            qpos_from_mano(&r3(t), &r3(r), &p)
        }
        None => {
            let mut initial = q.clone();
            for k in 0..3 {
                initial[k] = q[k] - (obj[k] - q[k]);
            }
            initial
        }
    };
    push("final_qpos", &q);
    push("final_pose", &q[3..]);
    push(
        "final_ee",
        &keypoints
            .iter()
            .flat_map(|p| [p.x, p.y, p.z])
            .collect::<Vec<_>>(),
    );
    push("final_ee_rel", &rel);
    push("final_obj_pos", &obj);
    push("final_contacts", &contacts);
    push("qpos_reset", &initial);
    // The object rests where the grasp holds it: its grasp pose starts the episode.
    push("obj_pose_reset", &obj);
    push("obj_w_stacked", &[info.mass]);
    push("obj_idx_stacked", &[f64::from(info.id) - 1.0]);
    push("obj_dim_stacked", &info.dims);
    push(
        "obj_type_stacked",
        &[match info.collision {
            CollisionKind::Cylinder => 0.0,
            CollisionKind::Box => 1.0,
            CollisionKind::Mesh => 2.0,
            CollisionKind::AlignedMesh => 3.0,
        }],
    );
    push("label_object_id", &[f64::from(info.id)]);
    Ok(())
}

/// Label arrays (the DexYCB motion-capture schema `eval` and `train-grasp` read) from the MANO
/// layout in `mano` (file `name` for messages). Meshes of mesh objects come from `data`.
/// Returns the arrays and warnings (accepted non-mean shapes).
pub fn labels_from_mano(
    mano: &ArrayFile,
    name: &str,
    opts: &ManoOptions,
    catalogue: &Catalogue,
    data: Option<&Path>,
) -> anyhow::Result<(ArrayFile, Vec<String>)> {
    let (g, warnings) = ManoGrasps::read(mano, name, opts)?;
    let n = g.n;
    let model = HandModel::builtin_mano();
    let ctx = RowContext {
        name,
        opts,
        catalogue,
        data,
        kin: Kinematics::new(&model),
        geometry: HandGeometry::new(&model),
    };
    let mut cols: Vec<(&'static str, Vec<f64>)> = Vec::new();
    let mut push = |k: &'static str, v: &[f64]| match cols.iter_mut().find(|(n, _)| *n == k) {
        Some((_, c)) => c.extend_from_slice(v),
        None => cols.push((k, v.to_vec())),
    };
    for i in 0..n {
        label_row(&g, i, &ctx, &mut push)?;
    }
    let mut file = ArrayFile::default();
    for (k, data) in cols {
        let w = data.len() / n.max(1);
        let shape = if w == 1 { vec![n] } else { vec![n, w] };
        file.arrays.insert(k.to_string(), Array { shape, data });
    }
    Ok((file, warnings))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axis_angles_computed_by_hand_give_their_euler_angles() {
        let h = std::f64::consts::FRAC_PI_2;
        let mut pose = vec![0.0; 45];
        // MANO block 0 (index MCP): axis-angle (0, 0, π/2) is Rz(π/2).
        pose[2] = h;
        // MANO block 2 is our little finger (our finger 3): Rx(0.3) at its MCP.
        pose[18] = 0.3;
        // MANO block 3 is our ring finger (our finger 2): Ry(−0.4) at its PIP (joint 1).
        pose[27 + 3 + 1] = -0.4;
        let q = qpos_from_mano(&[0.1, 0.2, 0.3], &[0.0, 0.0, 0.0], &pose);
        let close = |a: &[f64], b: [f64; 3]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-12);
        assert!(close(&q[0..3], [0.1, 0.2, 0.3]));
        assert!(close(&q[6..9], [0.0, 0.0, h]), "{:?}", &q[6..9]);
        assert!(close(&q[33..36], [0.3, 0.0, 0.0]), "{:?}", &q[33..36]);
        assert!(close(&q[27..30], [0.0, -0.4, 0.0]), "{:?}", &q[27..30]);
        let others: f64 = q[9..27].iter().chain(&q[36..51]).map(|x| x.abs()).sum();
        assert!(others < 1e-12);
    }
}
