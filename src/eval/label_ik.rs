//! The GT+IK baseline's offline label correction: small hand-object gaps and penetrations are
//! removed by moving contact links onto the object surface with damped least squares IK on the
//! finger joints (the wrist stays at the label).
//!
//! Per iteration, every contact link that the label marks as touching and that lies within
//! `max_gap` of the object, and every other contact link that penetrates it, gets the task
//! "move your closest point onto the object's closest point" (along the surface normal; the
//! witness pair from parry). The finger coordinates then move by
//! Δq = Jᵀ (J Jᵀ + λ² I)⁻¹ Δx with J the position Jacobian of those points (finite differences
//! of forward kinematics), clipped to the joint limits.

use crate::data::labels::{to_object_frame, GraspLabel};
use crate::sim::hand_geometry::{HandGeometry, Witness};
use crate::sim::kinematics::Kinematics;
use nalgebra::{DMatrix, DVector, Isometry3, Point3};
use rapier3d::prelude::SharedShape;

/// Settings of the correction.
#[derive(Clone, Copy, Debug)]
pub struct LabelIkConfig {
    /// Gauss-Newton iterations.
    pub iterations: usize,
    /// Damping λ of the least squares (m).
    pub damping: f64,
    /// Largest gap (m) of a touching link that is closed; farther links are left alone.
    pub max_gap: f64,
    /// Residual (m) under which a link counts as on the surface.
    pub tolerance: f64,
}

impl Default for LabelIkConfig {
    fn default() -> Self {
        Self {
            iterations: 30,
            damping: 0.01,
            max_gap: 0.02,
            tolerance: 0.0005,
        }
    }
}

/// What the correction did to one label.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LabelIkOutcome {
    /// Largest |gap or penetration| (m) over the constrained links before.
    pub residual_before: f64,
    /// The same after.
    pub residual_after: f64,
}

/// Corrects `label` against `object` (its simulation shape, object frame) at the label's object
/// grasp pose; finger coordinates stay within `limits` (model order, 51). Returns the corrected
/// label (grasp coordinates and keypoints) and the residuals.
pub fn correct_label(
    label: &GraspLabel,
    kin: &Kinematics,
    geometry: &HandGeometry,
    object: &SharedShape,
    limits: &[[f64; 2]],
    cfg: &LabelIkConfig,
) -> (GraspLabel, LabelIkOutcome) {
    let object_pose = label.object_grasp_pose.isometry();
    let base = Isometry3::identity();
    let mut q = label.grasp_qpos.clone();
    let tasks = |q: &[f64]| -> Vec<(usize, Witness)> {
        let poses = kin.link_poses(&base, q);
        geometry
            .contact_link_witnesses(&poses, object, &object_pose, cfg.max_gap)
            .into_iter()
            .enumerate()
            .filter_map(|(c, w)| {
                let w = w?;
                let wanted = label.target_contacts.get(c).copied().unwrap_or(false);
                (wanted || w.distance < 0.0).then_some((c, w))
            })
            .collect()
    };
    let residual =
        |t: &[(usize, Witness)]| t.iter().map(|x| x.1.distance.abs()).fold(0.0, f64::max);
    let before = residual(&tasks(&q));
    let contact_links = geometry.contact_link_indices();
    for _ in 0..cfg.iterations {
        let t = tasks(&q);
        if t.is_empty() || residual(&t) < cfg.tolerance {
            break;
        }
        let poses = kin.link_poses(&base, &q);
        // Task points fixed in their links' frames.
        let local: Vec<(usize, Point3<f64>)> = t
            .iter()
            .map(|(c, w)| {
                let l = contact_links[*c];
                (l, poses[l].inverse_transform_point(&w.on_link))
            })
            .collect();
        let m = 3 * t.len();
        let dofs: Vec<usize> = (6..q.len()).collect();
        let mut jac = DMatrix::zeros(m, dofs.len());
        let eps = 1e-6;
        for (col, &d) in dofs.iter().enumerate() {
            let mut qp = q.clone();
            qp[d] += eps;
            let pp = kin.link_poses(&base, &qp);
            for (row, (l, pl)) in local.iter().enumerate() {
                let delta = (pp[*l] * pl - poses[*l] * pl) / eps;
                for a in 0..3 {
                    jac[(3 * row + a, col)] = delta[a];
                }
            }
        }
        let mut dx = DVector::zeros(m);
        for (row, (_, w)) in t.iter().enumerate() {
            let e = w.on_other - w.on_link;
            for a in 0..3 {
                dx[3 * row + a] = e[a];
            }
        }
        let jjt = &jac * jac.transpose() + DMatrix::identity(m, m) * cfg.damping.powi(2);
        let Some(solved) = jjt.lu().solve(&dx) else {
            break;
        };
        let dq = jac.transpose() * solved;
        for (col, &d) in dofs.iter().enumerate() {
            let [lo, hi] = limits[d];
            q[d] = (q[d] + dq[col]).clamp(lo.min(label.grasp_qpos[d]), hi.max(label.grasp_qpos[d]));
        }
    }
    let after = residual(&tasks(&q));
    let mut out = label.clone();
    out.keypoints_world = kin
        .keypoints(&base, &q)
        .iter()
        .map(|p| [p.x, p.y, p.z])
        .collect();
    out.keypoints_object = to_object_frame(&out.keypoints_world, &label.object_grasp_pose);
    out.grasp_qpos = q;
    (
        out,
        LabelIkOutcome {
            residual_before: before,
            residual_after: after,
        },
    )
}
