//! Runs the grasp stability test on vectorised environments with a policy acting
//! deterministically (the Gaussian mean).

use crate::env::vec_env::VecEnv;
use crate::eval::grasp_test::{FallTracker, GraspTestResult};
use crate::rl::checkpoint::PolicySnapshot;
use crate::sim::world::SimError;

/// Grasp phase (`grasp_steps` of the task config), then `test_steps` in test mode; one result
/// per environment, `label_of(env)` naming its label index.
pub fn grasp_stability(
    venv: &mut VecEnv,
    policy: &PolicySnapshot,
    test_steps: usize,
    label_of: impl Fn(usize) -> usize,
) -> Result<Vec<GraspTestResult>, SimError> {
    let n = venv.len();
    let grasp_steps = venv.envs().first().map_or(0, |e| e.config().grasp_steps);
    venv.reset(false)?;
    let mut obs = Vec::new();
    for _ in 0..grasp_steps {
        venv.observe(&mut obs);
        let a = policy.act_mean(&obs, n);
        venv.step(&a)?;
    }
    let contact_ratio: Vec<f64> = venv
        .envs()
        .iter()
        .map(|e| {
            let target: f64 = e.goal().contacts.iter().sum();
            let achieved: f64 = e.state().achieved_contacts(e.goal()).iter().sum();
            if target > 0.0 {
                achieved / target
            } else {
                0.0
            }
        })
        .collect();
    venv.enter_test_mode()?;
    let mut trackers = vec![FallTracker::default(); n];
    for _ in 0..test_steps {
        venv.observe(&mut obs);
        let a = policy.act_mean(&obs, n);
        venv.step(&a)?;
        for (t, e) in trackers.iter_mut().zip(venv.envs()) {
            let p = e.state().object_pose;
            t.observe(
                [p[0], p[1], p[2]],
                e.world().contacts().object_touches_table,
            );
        }
    }
    Ok(trackers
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
        })
        .collect())
}
