//! Runs the grasp stability test on vectorised environments with a policy acting
//! deterministically (the Gaussian mean).

use crate::env::grasp_env::Phase;
use crate::env::vec_env::VecEnv;
use crate::eval::grasp_test::{FallTracker, GraspTestResult};
use crate::eval::interpenetration::InterpenetrationProbe;
use crate::eval::recording::EpisodeRecord;
use crate::rl::checkpoint::PolicySnapshot;
use crate::sim::world::SimError;
use rayon::prelude::*;

/// Control steps the GT+PD baseline holds the label pose with the table up before the test
/// (lets the PD settle the label's penetrations, as the probe in `docs/sim-design.md`).
pub const GT_PD_SETTLE_STEPS: usize = 10;

/// What acts during the test.
pub enum Controller<'a> {
    /// A trained policy (deterministic: the Gaussian mean), starting from the label's initial
    /// state and running the configured grasp phase.
    Policy(&'a PolicySnapshot),
    /// GT+PD: the hand placed at the label's grasp pose with the object at its grasp pose, held
    /// by PD at that configuration for [`GT_PD_SETTLE_STEPS`].
    HoldLabel,
}

impl Controller<'_> {
    /// Actions for a batch of `n` observations (the mean for a policy, zeros for GT+PD).
    pub fn act(&self, obs: &[f32], n: usize) -> Vec<f32> {
        match self {
            Self::Policy(p) => p.act_mean(obs, n),
            Self::HoldLabel => vec![0.0; n * 51],
        }
    }
}

/// Appends the current step of every environment to its record.
pub(crate) fn record_step(venv: &VecEnv, records: &mut [EpisodeRecord]) {
    for (r, e) in records.iter_mut().zip(venv.envs()) {
        let s = e.state();
        r.qpos.push(s.q.clone());
        r.keypoints.push(s.keypoints_world.clone());
        r.object_pose.push(s.object_pose);
        r.contacts.push(s.touching.clone());
        r.impulses.push(s.impulses.clone());
        r.phase.push(match e.phase() {
            Phase::Grasp => 0.0,
            Phase::Test => 1.0,
            Phase::Motion => 2.0,
        });
    }
}

/// Empty records of the episodes now starting in `venv` (label `label_of(env)`, base pose,
/// target keypoints).
pub(crate) fn new_records(venv: &VecEnv, label_of: &impl Fn(usize) -> usize) -> Vec<EpisodeRecord> {
    venv.envs()
        .iter()
        .enumerate()
        .map(|(i, e)| {
            let b = e.initial_wrist();
            let t = b.translation.vector;
            let q = crate::sim::rotation::quat_to_wxyz(&b.rotation);
            EpisodeRecord {
                label: label_of(i),
                object: e.label().object.id,
                base_pose: [t.x, t.y, t.z, q[0], q[1], q[2], q[3]],
                target_keypoints_object: e
                    .label()
                    .keypoints_object
                    .iter()
                    .flatten()
                    .copied()
                    .collect(),
                ..Default::default()
            }
        })
        .collect()
}

/// Grasp phase, then `test_steps` in test mode; one result per environment, `label_of(env)`
/// naming its label index. With `probe`, the interpenetration at the end of the grasp phase is
/// measured (else it is reported as NaN). With `record`, every control step of every episode is
/// recorded.
pub fn grasp_stability(
    venv: &mut VecEnv,
    controller: &Controller,
    test_steps: usize,
    label_of: impl Fn(usize) -> usize,
    probe: Option<&InterpenetrationProbe>,
    record: bool,
) -> Result<(Vec<GraspTestResult>, Vec<EpisodeRecord>), SimError> {
    let n = venv.len();
    let grasp_steps = match controller {
        Controller::Policy(_) => {
            venv.reset(false)?;
            venv.envs().first().map_or(0, |e| e.config().grasp_steps)
        }
        Controller::HoldLabel => {
            venv.reset_at_labels()?;
            GT_PD_SETTLE_STEPS
        }
    };
    let mut records = if record {
        new_records(venv, &label_of)
    } else {
        Vec::new()
    };
    if record {
        record_step(venv, &mut records);
    }
    let mut obs = Vec::new();
    for _ in 0..grasp_steps {
        venv.observe(&mut obs);
        let a = controller.act(&obs, n);
        venv.step(&a)?;
        if record {
            record_step(venv, &mut records);
        }
    }
    let contact_ratio: Vec<f64> = venv
        .envs()
        .iter()
        .map(|e| {
            let touching: Vec<bool> = e.state().touching.iter().map(|&t| t > 0.5).collect();
            crate::eval::grasp_test::contact_ratio(&e.label().target_contacts, &touching)
        })
        .collect();
    let interpenetration: Vec<f64> = venv
        .envs()
        .par_iter()
        .map(|e| {
            probe.map_or(f64::NAN, |p| {
                p.measure_cm3(
                    e.label().object.id,
                    &e.world().link_poses(),
                    e.state().object_pose,
                )
            })
        })
        .collect();
    venv.enter_test_mode()?;
    let mut trackers = vec![FallTracker::default(); n];
    for _ in 0..test_steps {
        venv.observe(&mut obs);
        let a = controller.act(&obs, n);
        venv.step(&a)?;
        for (t, e) in trackers.iter_mut().zip(venv.envs()) {
            let p = e.state().object_pose;
            t.observe(
                [p[0], p[1], p[2]],
                e.world().contacts().object_touches_table,
            );
        }
        if record {
            record_step(venv, &mut records);
        }
    }
    let results = trackers
        .iter()
        .zip(venv.envs())
        .enumerate()
        .map(|(i, (t, e))| GraspTestResult {
            label: label_of(i),
            object: e.label().object.id,
            success: !t.fallen(),
            sim_dist_mm: t.sim_dist_mm(),
            contact_ratio: contact_ratio[i],
            held_steps: t.held_steps(),
            interpenetration_cm3: interpenetration[i],
        })
        .collect();
    Ok((results, records))
}
