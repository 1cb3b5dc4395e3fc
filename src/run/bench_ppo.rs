//! `bench ppo`: the time of one PPO update of the reference's batch shape on a synthetic
//! rollout, and optionally of the same update in PyTorch.

use crate::env::features::FEATURE_DIM;
use crate::env::ACTION_DIM;
use crate::rl::optimizer::LearnerState;
use crate::rl::ppo::{update, Rollout};
use crate::rl::ppo_config::PpoConfig;
use crate::rng::Rng;
use anyhow::Context;
use std::path::Path;
use std::time::Instant;

/// The PyTorch side of `bench ppo --torch-python`.
const TORCH_PPO_SCRIPT: &str = include_str!("../../benches/ppo_update_torch.py");

/// One PyTorch PPO update of the same shape, run by `python`: its report and median seconds.
fn torch_ppo_median(
    python: &Path,
    envs: usize,
    steps: usize,
    obs_dim: usize,
    rounds: usize,
) -> anyhow::Result<TorchBench> {
    // Created exclusively with a random name: a file planted at a guessable path is never
    // followed or overwritten. Removed when `file` drops.
    let mut file = tempfile::Builder::new()
        .prefix("dgrasp_ppo_update_torch_")
        .suffix(".py")
        .tempfile()
        .context("creating the PyTorch script's temp file")?;
    std::io::Write::write_all(&mut file, TORCH_PPO_SCRIPT.as_bytes())
        .with_context(|| format!("writing {}", file.path().display()))?;
    let script = file.path().to_path_buf();
    let out = std::process::Command::new(python)
        .arg(&script)
        .args(["--envs", &envs.to_string(), "--steps", &steps.to_string()])
        .args([
            "--obs",
            &obs_dim.to_string(),
            "--rounds",
            &rounds.to_string(),
        ])
        .output()
        .with_context(|| format!("running {}", python.display()));
    drop(file);
    let out = out?;
    anyhow::ensure!(
        out.status.success(),
        "{} {}: {}",
        python.display(),
        script.display(),
        String::from_utf8_lossy(&out.stderr).trim_end()
    );
    let report: serde_json::Value = serde_json::from_slice(&out.stdout)
        .with_context(|| format!("reading the JSON printed by {}", python.display()))?;
    let median_s = report["median_s"]
        .as_f64()
        .context("the PyTorch report has no number `median_s`")?;
    Ok(TorchBench { report, median_s })
}

/// What `bench ppo` measured: one update's median, fastest and slowest time over the rounds,
/// the acting time, and the PyTorch side when asked for.
#[derive(Clone, Debug)]
pub struct PpoBench {
    /// Observation length (φ's).
    pub obs_dim: usize,
    /// Epochs of the update.
    pub epochs: usize,
    /// Minibatches per epoch.
    pub minibatches: usize,
    /// Median seconds of one update.
    pub median_s: f64,
    /// Fastest update (s).
    pub min_s: f64,
    /// Slowest update (s).
    pub max_s: f64,
    /// Microseconds of acting per environment step.
    pub act_us_per_step: f64,
    /// The PyTorch update of the same shape, with `--torch-python`.
    pub torch: Option<TorchBench>,
}

/// The PyTorch side of `bench ppo`.
#[derive(Clone, Debug)]
pub struct TorchBench {
    /// The script's JSON report.
    pub report: serde_json::Value,
    /// Its median seconds per update.
    pub median_s: f64,
}

/// Times one PPO update (the reference's settings, φ's observation length) on a synthetic
/// rollout of `envs × steps`, `rounds` times, and optionally the same update in PyTorch run by
/// `torch_python` (same machine, same run: the ratio is the figure).
pub fn ppo_update_times(
    envs: usize,
    steps: usize,
    rounds: usize,
    torch_python: Option<&Path>,
) -> anyhow::Result<PpoBench> {
    let obs_dim = FEATURE_DIM;
    let cfg = PpoConfig::default();
    let mut rng = Rng::new(1);
    let learner = LearnerState::new(obs_dim, ACTION_DIM, &cfg, &mut rng);
    let mut rollout = Rollout::new(envs, cfg.sampling_std(&learner));
    let t = Instant::now();
    for _ in 0..steps {
        let obs: Vec<f32> = (0..envs * obs_dim).map(|_| rng.normal() as f32).collect();
        rollout.act(&learner, &obs, &mut rng);
        let rewards: Vec<f64> = (0..envs).map(|_| rng.normal()).collect();
        rollout.record(&rewards, &vec![false; envs]);
    }
    let act_s = t.elapsed().as_secs_f64();
    let mut times = Vec::new();
    for _ in 0..rounds.max(1) {
        let mut l = learner.clone();
        let t = Instant::now();
        update(&mut l, &rollout, &vec![0.0; envs], &cfg, &mut rng);
        times.push(t.elapsed().as_secs_f64());
    }
    times.sort_by(f64::total_cmp);
    let torch = match torch_python {
        Some(python) => Some(torch_ppo_median(python, envs, steps, obs_dim, rounds)?),
        None => None,
    };
    Ok(PpoBench {
        obs_dim,
        epochs: cfg.epochs,
        minibatches: cfg.minibatches,
        median_s: times[times.len() / 2],
        min_s: times[0],
        max_s: times[times.len() - 1],
        act_us_per_step: act_s / (envs * steps).max(1) as f64 * 1e6,
        torch,
    })
}
