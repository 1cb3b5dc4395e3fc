//! `dgrasp bench …`: throughput measurements.

use crate::cli::threads::Threads;
use crate::run::bench_ppo::ppo_update_times;
use crate::sim::config::SimConfig;
use crate::sim::hand_model::HandModel;
use crate::testbed::throughput::{measure_median, BenchScenario};
use anyhow::Context;
use clap::Subcommand;
use std::path::PathBuf;

/// The articulation `bench sim` measures, as the command line names it (the simulator's
/// [`crate::sim::articulation::ArticulationKind`] knows nothing of the command line).
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum SimModel {
    /// The 52-link multibody with the reference's dt 2.22 ms × 13.
    Reference,
    /// The split articulation of the default settings.
    Fast,
}

/// Benchmark subcommands.
#[derive(Subcommand, Debug)]
pub enum BenchCommand {
    /// Simulator throughput: `free` (random targets, no contact) and `holding` (hand holding a box),
    /// single thread and with all cores.
    Sim {
        /// Control steps per world (1 to 1,000,000).
        #[arg(long, default_value_t = 300)]
        steps: usize,
        #[command(flatten)]
        threads: Threads,
        /// Repetitions of each measurement; the median is reported (1 to 1,000).
        #[arg(long, default_value_t = 3)]
        rounds: usize,
        /// Also write the results as JSON to this file.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Articulation: `fast` (default settings) or `reference` (52-link multibody with the
        /// reference's dt 2.22 ms × 13).
        #[arg(long, value_enum, default_value_t = SimModel::Fast)]
        sim_model: SimModel,
        /// Override a simulator setting of the chosen articulation's defaults, e.g.
        /// `--set sim.substeps=7` (keys as in a config's `sim` section).
        #[arg(long = "set", value_name = "sim.KEY=VALUE")]
        sets: Vec<String>,
        /// Also measure the 52-link reference articulation (one thread, its defaults) in the same
        /// run and report the ratio of the measured setting to it (`vs_reference` in the JSON).
        #[arg(long)]
        vs_reference: bool,
    },
    /// One PPO update on the reference batch shape (default 200 envs × 195 steps, obs 279).
    Ppo {
        /// Environments (1 or more; environments × steps at most 1,000,000).
        #[arg(long, default_value_t = 200)]
        envs: usize,
        /// Steps per environment (1 or more).
        #[arg(long, default_value_t = 195)]
        steps: usize,
        /// Repetitions, median reported (1 to 1,000).
        #[arg(long, default_value_t = 3)]
        rounds: usize,
        /// Also time the same update in PyTorch with this Python interpreter (it needs `torch`
        /// and `numpy`; the script is `benches/ppo_update_torch.py`) and report burn / PyTorch.
        #[arg(long)]
        torch_python: Option<PathBuf>,
    },
}

/// `config` with the `--set sim.KEY=VALUE` overrides applied and validated.
fn sim_config_with(config: SimConfig, sets: &[String]) -> anyhow::Result<SimConfig> {
    let mut value = serde_json::json!({ "sim": config });
    for s in sets {
        crate::run::config::apply_set(&mut value, s)?;
    }
    let config: SimConfig = serde_json::from_value(value["sim"].take()).context("--set values")?;
    config.validate().map_err(anyhow::Error::msg)?;
    Ok(config)
}

/// `value` of `flag` if it lies in `lo..=hi`, else an error naming the flag and the range.
fn within(flag: &str, value: usize, lo: usize, hi: usize) -> anyhow::Result<usize> {
    anyhow::ensure!(
        (lo..=hi).contains(&value),
        "{flag}: expected {lo} to {hi}, got {value}"
    );
    Ok(value)
}

/// The most transitions (environments × steps) `bench ppo` builds: about 1.1 GB of
/// observations.
const MAX_PPO_BENCH_TRANSITIONS: usize = 1_000_000;

/// Runs a bench subcommand (its sizes checked first).
pub fn run(cmd: BenchCommand) -> anyhow::Result<()> {
    match &cmd {
        BenchCommand::Ppo {
            envs,
            steps,
            rounds,
            ..
        } => {
            within("--envs", *envs, 1, MAX_PPO_BENCH_TRANSITIONS)?;
            within("--steps", *steps, 1, MAX_PPO_BENCH_TRANSITIONS)?;
            within("--rounds", *rounds, 1, 1000)?;
            anyhow::ensure!(
                envs.saturating_mul(*steps) <= MAX_PPO_BENCH_TRANSITIONS,
                "--envs × --steps: {envs} × {steps} transitions would need {:.1} GB of \
                 observations; expected at most {MAX_PPO_BENCH_TRANSITIONS}",
                envs.saturating_mul(*steps) as f64 * 279.0 * 4.0 * 1e-9
            );
        }
        BenchCommand::Sim { steps, rounds, .. } => {
            within("--steps", *steps, 1, 1_000_000)?;
            within("--rounds", *rounds, 1, 1000)?;
        }
    }
    match cmd {
        BenchCommand::Ppo {
            envs,
            steps,
            rounds,
            torch_python,
        } => {
            let b = ppo_update_times(envs, steps, rounds, torch_python.as_deref())?;
            println!(
                "ppo update, {envs} envs × {steps} steps ({} transitions, obs {}), {} epochs × {} minibatches: median {:.3} s (min {:.3}, max {:.3}); acting {:.1} µs per env step",
                envs * steps,
                b.obs_dim,
                b.epochs,
                b.minibatches,
                b.median_s,
                b.min_s,
                b.max_s,
                b.act_us_per_step
            );
            if let Some(t) = &b.torch {
                println!("pytorch: {}", t.report);
                println!(
                    "burn {:.3} s / PyTorch {:.3} s = {:.2}× (same machine, same run)",
                    b.median_s,
                    t.median_s,
                    b.median_s / t.median_s
                );
            }
            Ok(())
        }
        BenchCommand::Sim {
            steps,
            threads,
            rounds,
            json,
            sim_model,
            sets,
            vs_reference,
        } => {
            let model = HandModel::builtin_mano();
            let defaults = match sim_model {
                SimModel::Fast => SimConfig::fast(),
                SimModel::Reference => SimConfig::reference(),
            };
            let config = sim_config_with(defaults, &sets)?;
            let all = threads.count()?;
            let mut report = serde_json::Map::new();
            println!(
                "simulator: {:?} articulation, dt {} s × {} substeps, {} solver iteration(s), {} PGS pass(es)",
                config.articulation,
                config.dt,
                config.substeps,
                config.solver_iterations,
                config.internal_pgs_iterations
            );
            for (name, scenario) in [
                ("free", BenchScenario::Free),
                ("holding", BenchScenario::Holding),
            ] {
                let (single, lo, hi) = measure_median(&model, &config, scenario, 1, steps, rounds)?;
                let (multi, _, _) = measure_median(&model, &config, scenario, all, steps, rounds)?;
                println!(
                    "{name:8} 1 thread: {:8.1} control steps/s/core (range {lo:.0}–{hi:.0}; {:9.1} physics steps/s) | {all} threads: {:8.1} control steps/s/core, {:8.1} total",
                    single.control_steps_per_s_per_core,
                    single.physics_steps_per_s_per_core,
                    multi.control_steps_per_s_per_core,
                    multi.control_steps_per_s_total
                );
                report.insert(
                    name.to_string(),
                    serde_json::json!({
                        "control_steps_per_s_per_core": single.control_steps_per_s_per_core,
                        "single_thread_range": [lo, hi],
                        "physics_steps_per_s_per_core": single.physics_steps_per_s_per_core,
                        "single_thread": single,
                        "all_threads": multi,
                    }),
                );
            }
            report.insert("config".into(), serde_json::to_value(&config)?);
            if vs_reference {
                let reference = SimConfig::reference();
                let mut ratios = serde_json::Map::new();
                for (name, scenario) in [
                    ("free", BenchScenario::Free),
                    ("holding", BenchScenario::Holding),
                ] {
                    let (r, _, _) = measure_median(&model, &reference, scenario, 1, steps, rounds)?;
                    let own = report[name]["control_steps_per_s_per_core"]
                        .as_f64()
                        .expect("measured above");
                    let ratio = own / r.control_steps_per_s_per_core;
                    println!(
                        "{name:8} reference articulation 1 thread: {:8.1} control steps/s/core; this setting {ratio:.2}×",
                        r.control_steps_per_s_per_core
                    );
                    ratios.insert(
                        name.to_string(),
                        serde_json::json!({
                            "reference_control_steps_per_s_per_core": r.control_steps_per_s_per_core,
                            "ratio": ratio,
                        }),
                    );
                }
                report.insert("vs_reference".into(), ratios.into());
            }
            if let Some(path) = json {
                std::fs::write(&path, serde_json::to_string_pretty(&report)? + "\n")
                    .with_context(|| format!("writing {}", path.display()))?;
                println!("wrote {}", path.display());
            }
            Ok(())
        }
    }
}
