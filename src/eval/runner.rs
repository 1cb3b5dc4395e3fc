//! Runs the grasp stability test on vectorised environments with a policy acting
//! deterministically (the Gaussian mean).

use crate::data::episode::EpisodeRecord;
use crate::env::base_controller::BaseController;
use crate::env::driver::{run_episodes, Agent};
use crate::env::grasp_env::{Episode, Phase, Start};
use crate::env::vec_env::{VecEnv, VecStep};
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
    let start = match controller {
        Controller::Policy(_) | Controller::Expert | Controller::Base(_) => {
            Start::Approach { noise: false }
        }
        Controller::HoldLabel => Start::HeldLabelPose,
    };
    let episode = Episode::StabilityTest {
        grasp_steps: protocol.grasp_steps,
        test_steps: protocol.test_steps,
    };
    let mut test = StabilityTest {
        controller,
        probe,
        label_of: &label_of,
        record,
        records: Vec::new(),
        at_label: vec![Interpenetration::NOT_MEASURED; n],
        at_switch: vec![Interpenetration::NOT_MEASURED; n],
        contact_ratio: vec![f64::NAN; n],
        trackers: Vec::new(),
    };
    run_episodes(venv, start, |_| episode, &mut test)?;
    let results = test
        .trackers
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
                contact_ratio: test.contact_ratio[i],
                held_steps: score.held_steps,
                interpenetration_cm3: test.at_switch[i].surface_voxels_cm3,
                intersection_volume_cm3: test.at_switch[i].volume_cm3,
                label_interpenetration_cm3: test.at_label[i].surface_voxels_cm3,
                label_intersection_volume_cm3: test.at_label[i].volume_cm3,
            }
        })
        .collect();
    Ok((results, test.records))
}

/// The stability test as an agent: the controller acts; at the end of the grasp phase the
/// contact ratio and the interpenetration are taken and the slip trackers start; each test step
/// but the last is scored.
struct StabilityTest<'a, L> {
    controller: &'a Controller<'a>,
    probe: Option<&'a InterpenetrationProbe>,
    label_of: &'a L,
    record: bool,
    records: Vec<EpisodeRecord>,
    at_label: Vec<Interpenetration>,
    at_switch: Vec<Interpenetration>,
    contact_ratio: Vec<f64>,
    trackers: Vec<SlipTracker>,
}

impl<L: Fn(usize) -> usize> StabilityTest<'_, L> {
    /// The grasp phase is over: what the test reads at the switch.
    fn grasp_phase_over(&mut self, venv: &VecEnv) {
        self.contact_ratio = venv.envs().iter().map(|e| e.contact_ratio()).collect();
        if let Some(p) = self.probe {
            self.at_switch = measure_all(venv, p);
        }
        self.trackers = venv
            .envs()
            .iter()
            .map(|e| SlipTracker::start(e.state().object_pose.position))
            .collect();
    }
}

impl<L: Fn(usize) -> usize> Agent for StabilityTest<'_, L> {
    fn started(&mut self, venv: &VecEnv) {
        if let (Controller::HoldLabel, Some(p)) = (self.controller, self.probe) {
            self.at_label = measure_all(venv, p);
        }
        if self.record {
            self.records = new_records(venv, self.label_of);
            record_step(venv, &mut self.records);
        }
        if venv.phase_at(0) != Phase::Grasp {
            self.grasp_phase_over(venv);
        }
    }

    fn act(&mut self, venv: &VecEnv, observations: &[f32], _k: usize) -> Vec<f32> {
        self.controller.act(venv, observations)
    }

    fn stepped(&mut self, venv: &VecEnv, _outcome: &VecStep, k: usize) {
        if venv.phase_at(k) == Phase::Grasp && venv.phase_at(k + 1) != Phase::Grasp {
            self.grasp_phase_over(venv);
        }
        // runner.py observes at the top of its loop: the state after the last test step is
        // never scored (`runner.py:299-316`).
        if venv.phase_at(k) == Phase::Test && k + 1 < venv.episode_steps() {
            for (t, e) in self.trackers.iter_mut().zip(venv.envs()) {
                t.observe(
                    e.state().object_pose.position,
                    e.world().contacts().object_touches_table,
                );
            }
        }
        if self.record {
            record_step(venv, &mut self.records);
        }
    }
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
