//! Runs the grasp stability test on vectorised environments with a policy acting
//! deterministically (the Gaussian mean).

use crate::data::episode::EpisodeRecord;
use crate::env::base_controller::BaseController;
use crate::env::grasp_env::{Episode, Phase};
use crate::env::vec_env::VecEnv;
use crate::env::ACTION_DIM;
use crate::eval::grasp_test::{GraspTestResult, SlipTracker, StabilityProtocol};
use crate::eval::interpenetration::{Interpenetration, InterpenetrationProbe};
use crate::rl::checkpoint::PolicySnapshot;
use crate::sim::pose::Pose;
use crate::sim::world::SimError;
use rayon::prelude::*;

/// Control steps the GT+PD baseline holds the label pose with the table up before the test
/// (lets the PD settle the label's penetrations). The reference's GT+PD evaluation is not in
/// its release; this settle is our reading of the paper's "place the object into the hand via
/// the grasp label, then maintain the grasp using PD control".
pub const GT_PD_SETTLE_STEPS: usize = 10;

/// What acts during the test.
pub enum Controller<'a> {
    /// A trained policy (deterministic: the Gaussian mean), starting from the label's initial
    /// state and running the configured grasp phase.
    Policy(&'a PolicySnapshot),
    /// GT+PD: the hand placed at the label's grasp pose with the object at its grasp pose, held
    /// by PD at that configuration for [`GT_PD_SETTLE_STEPS`].
    HoldLabel,
    /// The scripted expert ([`crate::env::grasp_env::GraspEnv::expert_action`]): from the
    /// label's initial state like a policy, the wrist guided, the fingers driven to the label.
    Expert,
    /// A label-tied base controller per environment (in environment order), from the label's
    /// initial state like a policy.
    Base(&'a [BaseController]),
}

impl Controller<'_> {
    /// Actions for the environments of `venv`, whose observations are `obs` (the mean for a
    /// policy, zeros for GT+PD, the expert's action for the expert).
    pub fn act(&self, venv: &VecEnv, obs: &[f32]) -> Vec<f32> {
        match self {
            Self::Policy(p) => p.act_mean(obs, venv.len()),
            Self::HoldLabel => vec![0.0; venv.len() * ACTION_DIM],
            Self::Expert => venv.expert_actions(),
            Self::Base(c) => venv
                .envs()
                .iter()
                .zip(c.iter())
                .flat_map(|(e, c)| c.action(e))
                .collect(),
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
        r.phase.push(match e.phase_of_last_step() {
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
        .map(|(i, e)| EpisodeRecord {
            label: label_of(i),
            object: e.label().object.id,
            control_dt: e.world().config().control_dt(),
            base_pose: Pose::from_isometry(&e.initial_wrist()),
            target_keypoints_object: e
                .label()
                .keypoints_object
                .iter()
                .flatten()
                .copied()
                .collect(),
            ..Default::default()
        })
        .collect()
}

/// The stability test under `protocol`: `protocol.grasp_steps` of grasp phase (for GT+PD the
/// settle, [`GT_PD_SETTLE_STEPS`] by [`StabilityProtocol::with_grasp_steps`]), then
/// `protocol.test_steps` in test mode, scored as `dgrasp_test/runner.py` scores them; one result
/// per environment, `label_of(env)` naming its label index. With `probe`, the interpenetration
/// at the end of the grasp phase is measured, and for GT+PD also at the label pose before any
/// step (else it is reported as NaN). With `record`, every control step of every episode is
/// recorded.
pub fn grasp_stability(
    venv: &mut VecEnv,
    controller: &Controller,
    protocol: &StabilityProtocol,
    label_of: impl Fn(usize) -> usize,
    probe: Option<&InterpenetrationProbe>,
    record: bool,
) -> Result<(Vec<GraspTestResult>, Vec<EpisodeRecord>), SimError> {
    let n = venv.len();
    let episode = Episode::StabilityTest {
        grasp_steps: protocol.grasp_steps,
    };
    match controller {
        Controller::Policy(_) | Controller::Expert | Controller::Base(_) => {
            venv.reset(episode, false)?
        }
        Controller::HoldLabel => venv.reset_at_labels(episode)?,
    }
    let at_label = match (controller, probe) {
        (Controller::HoldLabel, Some(p)) => measure_all(venv, p),
        _ => vec![Interpenetration::NOT_MEASURED; n],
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
    for _ in 0..protocol.grasp_steps {
        venv.observe(&mut obs);
        let a = controller.act(venv, &obs);
        venv.step(&a)?;
        if record {
            record_step(venv, &mut records);
        }
    }
    let contact_ratio: Vec<f64> = venv.envs().iter().map(|e| e.contact_ratio()).collect();
    let interpenetration = match probe {
        Some(p) => measure_all(venv, p),
        None => vec![Interpenetration::NOT_MEASURED; n],
    };
    let position = |e: &crate::env::grasp_env::GraspEnv| e.state().object_pose.position;
    let mut trackers: Vec<SlipTracker> = venv
        .envs()
        .iter()
        .map(|e| SlipTracker::start(position(e)))
        .collect();
    for k in 0..protocol.test_steps {
        venv.observe(&mut obs);
        let a = controller.act(venv, &obs);
        venv.step(&a)?;
        // runner.py observes at the top of its loop: the state after the last test step is
        // never scored (`runner.py:299-316`).
        if k + 1 < protocol.test_steps {
            for (t, e) in trackers.iter_mut().zip(venv.envs()) {
                t.observe(position(e), e.world().contacts().object_touches_table);
            }
        }
        if record {
            record_step(venv, &mut records);
        }
    }
    let results = trackers
        .iter()
        .zip(venv.envs())
        .enumerate()
        .map(|(i, (t, e))| {
            let score = t.score(protocol.window);
            GraspTestResult {
                label: label_of(i),
                object: e.label().object.id,
                success: score.success,
                sim_dist_mm: score.sim_dist_mm,
                contact_ratio: contact_ratio[i],
                held_steps: score.held_steps,
                interpenetration_cm3: interpenetration[i].surface_voxels_cm3,
                intersection_volume_cm3: interpenetration[i].volume_cm3,
                label_interpenetration_cm3: at_label[i].surface_voxels_cm3,
                label_intersection_volume_cm3: at_label[i].volume_cm3,
            }
        })
        .collect();
    Ok((results, records))
}

/// Both interpenetration measures of every environment's current pose.
fn measure_all(venv: &VecEnv, probe: &InterpenetrationProbe) -> Vec<Interpenetration> {
    venv.envs()
        .par_iter()
        .map(|e| {
            probe.measure(
                e.label().object.id,
                &e.world().link_poses(),
                e.state().object_pose,
            )
        })
        .collect()
}
