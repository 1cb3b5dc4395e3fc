//! Simulator throughput measurement shared by `dgrasp bench sim` and the criterion bench.

use crate::rng::Xorshift;
use crate::sim::config::{PdGains, SimConfig};
use crate::sim::hand_model::HandModel;
use crate::sim::world::{HandWorld, SimError};
use crate::testbed::scenes::{
    palm_hold_targets, random_finger_targets, reset_free, reset_palm_hold,
};
use rayon::prelude::*;
use std::time::Instant;

/// Which scenario to time.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BenchScenario {
    /// Hand tracking random finger targets (new targets every 5 control steps), no contact.
    Free,
    /// Hand holding a 0.3 kg box on its upturned palm with the fingers closed, wrist lifted.
    Holding,
}

/// Prepares `world` for `scenario`: reset, then 20 control steps of settling for `Holding`.
pub fn prepare(
    world: &mut HandWorld,
    model: &HandModel,
    scenario: BenchScenario,
) -> Result<(), SimError> {
    match scenario {
        BenchScenario::Free => reset_free(world),
        BenchScenario::Holding => {
            reset_palm_hold(world, 0.3)?;
            world.set_gains(PdGains {
                kp_translation: 500.0,
                ..world.config().gains
            });
            world.set_targets(&palm_hold_targets(model, 0.7))?;
            for _ in 0..20 {
                world.step_control()?;
            }
            Ok(())
        }
    }
}

/// Runs `steps` control steps of `scenario` in `world` (already prepared).
pub fn run_steps(
    world: &mut HandWorld,
    model: &HandModel,
    scenario: BenchScenario,
    steps: usize,
    rng: &mut Xorshift,
) -> Result<(), SimError> {
    for s in 0..steps {
        if scenario == BenchScenario::Free && s % 5 == 0 {
            world.set_targets(&random_finger_targets(model, rng))?;
        }
        world.step_control()?;
    }
    Ok(())
}

/// One throughput measurement.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Throughput {
    /// Control steps per second per core.
    pub control_steps_per_s_per_core: f64,
    /// Physics steps per second per core.
    pub physics_steps_per_s_per_core: f64,
    /// Control steps per second over all threads together.
    pub control_steps_per_s_total: f64,
    /// Threads used.
    pub threads: usize,
    /// Worlds stepped (one per thread).
    pub worlds: usize,
    /// Control steps per world.
    pub steps_per_world: usize,
}

/// The median-throughput run of `rounds` repetitions of [`measure`] (shared machines are noisy),
/// with the slowest and fastest per-core rates seen.
pub fn measure_median(
    model: &HandModel,
    config: &SimConfig,
    scenario: BenchScenario,
    threads: usize,
    steps: usize,
    rounds: usize,
) -> anyhow::Result<(Throughput, f64, f64)> {
    let mut runs = (0..rounds.max(1))
        .map(|_| measure(model, config, scenario, threads, steps))
        .collect::<Result<Vec<_>, _>>()?;
    runs.sort_by(|a, b| {
        a.control_steps_per_s_per_core
            .total_cmp(&b.control_steps_per_s_per_core)
    });
    let (lo, hi) = (
        runs[0].control_steps_per_s_per_core,
        runs[runs.len() - 1].control_steps_per_s_per_core,
    );
    Ok((runs.swap_remove(runs.len() / 2), lo, hi))
}

/// Times `steps` control steps in each of `threads` worlds stepped in parallel.
pub fn measure(
    model: &HandModel,
    config: &SimConfig,
    scenario: BenchScenario,
    threads: usize,
    steps: usize,
) -> anyhow::Result<Throughput> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| anyhow::anyhow!("--threads {threads}: cannot start the thread pool: {e}"))?;
    let mut worlds: Vec<HandWorld> = (0..threads)
        .map(|_| HandWorld::new(model, config.clone()))
        .collect::<Result<_, _>>()?;
    pool.install(|| {
        worlds
            .par_iter_mut()
            .try_for_each(|w| prepare(w, model, scenario))
    })?;
    let start = Instant::now();
    pool.install(|| {
        worlds.par_iter_mut().enumerate().try_for_each(|(i, w)| {
            let mut rng = Xorshift::new(1 + i as u64);
            run_steps(w, model, scenario, steps, &mut rng)
        })
    })?;
    let secs = start.elapsed().as_secs_f64();
    let total = (threads * steps) as f64 / secs;
    Ok(Throughput {
        control_steps_per_s_per_core: total / threads as f64,
        physics_steps_per_s_per_core: total / threads as f64 * config.substeps as f64,
        control_steps_per_s_total: total,
        threads,
        worlds: threads,
        steps_per_world: steps,
    })
}
