//! The run configuration: everything a training run is configured by ([`TrainConfig`], written
//! resolved into the run directory as `config.json`), its `--set key.path=value` overrides and
//! its validation.

use crate::data::mesh::MeshCollision;
use crate::data::perturb::LabelPerturbation;
use crate::env::base_controller::BaseController;
use crate::env::config::{GraspTaskConfig, LabelBase};
use crate::eval::grasp_test::StabilityProtocol;
use crate::io::json::read_json;
use crate::rl::ppo_config::PpoConfig;
use crate::run::search::BaseSearch;
use crate::sim::config::SimConfig;
use anyhow::Context;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The least gravity (m/s²) a stability test or a grasp training runs under.
pub const MIN_TEST_GRAVITY: f64 = 1.0;

/// Everything a run is configured by (written resolved into the run dir).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// Simulator.
    pub sim: SimConfig,
    /// Task (reward, actions, episode, ablations).
    pub task: GraspTaskConfig,
    /// PPO.
    pub ppo: PpoConfig,
    /// Environments per label (reference: 10).
    pub envs_per_label: usize,
    /// PPO iterations.
    pub iterations: usize,
    /// Checkpoint every K iterations (and at the end; a fresh run also writes its start, 0).
    pub checkpoint_every: usize,
    /// Run the stability test on the training labels every K iterations (0: only at the end).
    pub eval_every: usize,
    /// Normalise observations (off in the reference).
    pub obs_normalization: bool,
    /// Mesh objects as convex hulls (`hull`), convex decompositions (`decomposition`) or the
    /// triangle mesh itself (`trimesh`, as the reference collides them).
    pub mesh_collision: String,
    /// Random seed.
    pub seed: u64,
    /// Start-state curriculum (off unless its share is above 0; configs without it read as off).
    #[serde(default)]
    pub curriculum: Curriculum,
    /// Behaviour cloning of the scripted expert before PPO (off unless its iterations are above
    /// 0; configs without it read as off).
    #[serde(default)]
    pub imitation: Imitation,
    /// Before a fresh run's first iteration, fit `task.base_residual.base` to the run's labels
    /// by the per-object search ([`crate::run::search::fit_base_controller`]; off unless its
    /// generations are above 0; configs without it read as off).
    #[serde(default)]
    pub base_search: BaseSearch,
    /// Train on perturbed copies of the labels: of each label's `envs_per_label` environments
    /// the first keeps the label, the others get a copy moved within these bounds
    /// ([`crate::data::perturb::perturb_label`], drawn once from the seed); the stability test
    /// during training scores the unperturbed ones (None, the default: every environment has
    /// the label).
    #[serde(default)]
    pub label_perturbation: Option<LabelPerturbation>,
}

/// Behaviour cloning of the scripted expert (`GraspEnv::expert_action`, set by `task.expert_*`)
/// before PPO: the first `iterations` iterations of a grasp run collect their episodes with the
/// expert's actions and update the networks by [`crate::rl::imitation::imitation_update`]
/// (actor toward the expert's actions, critic toward the returns of its episodes, with PPO's
/// minibatches, gradient clip and learning rate); PPO takes over from the next iteration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Imitation {
    /// Cloning iterations at the start of the run (0: none).
    pub iterations: usize,
    /// Passes over each cloning iteration's episodes.
    pub epochs: usize,
}

impl Default for Imitation {
    fn default() -> Self {
        Self {
            iterations: 0,
            epochs: 16,
        }
    }
}

/// The start-state (reverse) curriculum: at PPO iteration i (1-based), each training episode
/// starts at its label's grasp pose (hand at the label, object at its grasp pose, no approach)
/// with probability [`Curriculum::share_at`]`(i)`, else at the usual noisy reset. The share falls
/// linearly from `label_start_share` at iteration 1 to 0 after `anneal_iterations` (0: constant).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Curriculum {
    /// Share of episodes started at the label pose at the first iteration (0–1).
    pub label_start_share: f64,
    /// Iterations over which the share falls to 0 (0: it stays at `label_start_share`).
    pub anneal_iterations: usize,
}

impl Curriculum {
    /// The share of label-pose starts at PPO iteration `iteration` (1-based).
    pub fn share_at(&self, iteration: usize) -> f64 {
        if self.anneal_iterations == 0 {
            return self.label_start_share;
        }
        let done = iteration.saturating_sub(1) as f64 / self.anneal_iterations as f64;
        self.label_start_share * (1.0 - done).max(0.0)
    }

    fn validate(&self) -> Result<(), String> {
        let s = self.label_start_share;
        if !(0.0..=1.0).contains(&s) {
            return Err(format!(
                "curriculum.label_start_share: expected a share in [0, 1], got {s}"
            ));
        }
        Ok(())
    }
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            sim: SimConfig::default(),
            task: GraspTaskConfig::default(),
            ppo: PpoConfig::default(),
            envs_per_label: 10,
            iterations: 300,
            checkpoint_every: 10,
            eval_every: 50,
            obs_normalization: false,
            mesh_collision: "hull".into(),
            seed: 1,
            curriculum: Curriculum::default(),
            imitation: Imitation::default(),
            base_search: BaseSearch::default(),
            label_perturbation: None,
        }
    }
}

impl TrainConfig {
    /// Checks every setting (simulator, task, PPO, run) against its meaningful range, once,
    /// where a config is built or loaded; the error names the key and what was expected.
    pub fn validate(&self) -> anyhow::Result<()> {
        use crate::sim::config::check_count;
        self.sim
            .validate()
            .and_then(|()| self.task.validate())
            .and_then(|()| self.ppo.validate())
            .and_then(|()| check_count("envs_per_label", self.envs_per_label, 1, 10_000))
            .and_then(|()| check_count("iterations", self.iterations, 0, 10_000_000))
            .and_then(|()| self.curriculum.validate())
            .and_then(|()| {
                check_count(
                    "imitation.iterations",
                    self.imitation.iterations,
                    0,
                    10_000_000,
                )
            })
            .and_then(|()| check_count("imitation.epochs", self.imitation.epochs, 1, 10_000))
            .map_err(anyhow::Error::msg)?;
        mesh_collision(&self.mesh_collision)?;
        self.base_search.validate()?;
        if let Some(p) = &self.label_perturbation {
            anyhow::ensure!(
                (0.0..=0.1).contains(&p.wrist_m),
                "label_perturbation.wrist_m: expected 0 to 0.1 m, got {}",
                p.wrist_m
            );
            anyhow::ensure!(
                (0.0..=1.0).contains(&p.finger_rad),
                "label_perturbation.finger_rad: expected 0 to 1 rad, got {}",
                p.finger_rad
            );
        }
        anyhow::ensure!(
            self.base_search.generations == 0 || self.task.base_residual.is_some(),
            "base_search.generations: the search fits task.base_residual.base; set \
             task.base_residual (or base_search.generations = 0)"
        );
        if self.base_search.pick_unseen {
            self.unseen_pick_start()?;
        }
        Ok(())
    }

    /// What `base_search.pick_unseen` picks against: the per-label table of
    /// `task.base_residual` and the controller its `unseen` rule names; an error naming the key
    /// when there is no residual or the rule (`nearest_held`) names no controller.
    pub fn unseen_pick_start(&self) -> anyhow::Result<(&[LabelBase], BaseController)> {
        self.task
            .base_residual
            .as_ref()
            .and_then(|r| Some((r.per_label.as_slice(), r.unseen_controller()?)))
            .ok_or_else(|| {
                anyhow::anyhow!(
                    "base_search.pick_unseen: picks a controller against \
                     task.base_residual.unseen's; set task.base_residual with unseen base or \
                     {{\"controller\": …}} (nearest_held names none)"
                )
            })
    }

    /// The stability test's schedule for this config's episode and physics step. The test holds
    /// the object against gravity: below [`MIN_TEST_GRAVITY`] it would pass any grasp, so such
    /// a config is refused.
    pub fn stability_protocol(&self) -> anyhow::Result<StabilityProtocol> {
        anyhow::ensure!(
            self.sim.gravity >= MIN_TEST_GRAVITY,
            "sim.gravity: the stability test holds the object against gravity; {} m/s² makes \
             every grasp pass (expected at least {MIN_TEST_GRAVITY} m/s², Earth's is 9.81)",
            self.sim.gravity
        );
        StabilityProtocol::new(
            self.task.grasp_steps,
            self.task.trail_steps,
            self.sim.dt,
            self.sim.substeps,
        )
    }

    /// Whether `other` evaluates as this config does: the same simulator settings and the same
    /// stability-test schedule (what every policy of a zoo must share).
    pub fn evaluates_as(&self, other: &Self) -> anyhow::Result<bool> {
        Ok(self.sim == other.sim && self.stability_protocol()? == other.stability_protocol()?)
    }

    /// Reads and validates a config file (a run dir's `config.json` or a `--config`).
    pub fn read(path: &Path) -> anyhow::Result<Self> {
        let cfg: Self = read_json(path)?;
        cfg.validate()
            .with_context(|| format!("{}: invalid config", path.display()))?;
        Ok(cfg)
    }
}

/// The recipe a fresh run starts from when no config file is given.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Recipe {
    /// `configs/train-grasp-label-search.json`: a base controller searched in the simulator for
    /// every training label, served to an unseen label by a start controller; no PPO.
    LabelSearch,
    /// `configs/train-grasp.json`, the built-in defaults: the reference's PPO recipe
    /// (the release's `cfg.yaml` and `ppo.py` values).
    Reference,
}

/// The label-search preset, as committed.
const LABEL_SEARCH_PRESET: &str = include_str!("../../configs/train-grasp-label-search.json");

impl Recipe {
    /// The recipe's config.
    pub fn config(self) -> anyhow::Result<TrainConfig> {
        match self {
            Self::Reference => Ok(TrainConfig::default()),
            Self::LabelSearch => serde_json::from_str(LABEL_SEARCH_PRESET).context(
                "configs/train-grasp-label-search.json (built in): not a train-grasp config",
            ),
        }
    }
}

impl TrainConfig {
    /// The config read from `file` (default: `recipe`'s), with `sets` (`key.path=value`, in
    /// order) applied on top, not yet validated (the caller may still change fields).
    pub fn resolve(file: Option<&Path>, recipe: Recipe, sets: &[&str]) -> anyhow::Result<Self> {
        let base = match file {
            // Read as the config itself (not through a JSON value, which would keep the last
            // of two equal keys): a key given twice is refused, as in a run's config.json.
            Some(p) => read_json::<Self>(p)
                .with_context(|| format!("{}: not a train-grasp config", p.display()))?,
            None => recipe.config()?,
        };
        base.with_sets(sets)
    }

    /// This config with `sets` applied in order, not yet validated.
    pub fn with_sets(self, sets: &[&str]) -> anyhow::Result<Self> {
        if sets.is_empty() {
            return Ok(self);
        }
        let mut value = serde_json::to_value(self)?;
        for s in sets {
            apply_set(&mut value, s)?;
        }
        serde_json::from_value(value).context("--set values")
    }
}

/// Applies `key.path=value` to a JSON value (the value parsed as JSON, else taken as a string).
pub fn apply_set(config: &mut serde_json::Value, set: &str) -> anyhow::Result<()> {
    let (key, raw) = set
        .split_once('=')
        .ok_or_else(|| anyhow::anyhow!("--set {set}: expected KEY=VALUE"))?;
    let value: serde_json::Value =
        serde_json::from_str(raw).unwrap_or_else(|_| serde_json::Value::String(raw.to_string()));
    let mut node = config;
    let parts: Vec<&str> = key.split('.').collect();
    for (i, part) in parts.iter().enumerate() {
        let obj = node
            .as_object_mut()
            .ok_or_else(|| anyhow::anyhow!("--set {key}: '{part}' is not inside an object"))?;
        if !obj.contains_key(*part) {
            anyhow::bail!(
                "--set {key}: unknown key '{part}', expected one of {:?}",
                obj.keys().collect::<Vec<_>>()
            );
        }
        if i + 1 == parts.len() {
            obj.insert(part.to_string(), value);
            return Ok(());
        }
        node = obj.get_mut(*part).expect("checked");
    }
    unreachable!("split yields at least one part")
}

/// Parses the mesh-collision setting.
pub fn mesh_collision(name: &str) -> anyhow::Result<MeshCollision> {
    match name {
        "hull" => Ok(MeshCollision::ConvexHull),
        "decomposition" => Ok(MeshCollision::ConvexDecomposition),
        "trimesh" => Ok(MeshCollision::TriMesh),
        other => {
            anyhow::bail!("mesh_collision '{other}': expected 'hull', 'decomposition' or 'trimesh'")
        }
    }
}

#[cfg(test)]
mod tests {
    use super::{Curriculum, TrainConfig};

    #[test]
    fn the_curriculum_share_follows_its_linear_schedule() {
        let c = Curriculum {
            label_start_share: 0.5,
            anneal_iterations: 4,
        };
        let shares: Vec<f64> = (1..=6).map(|i| c.share_at(i)).collect();
        assert_eq!(shares, vec![0.5, 0.375, 0.25, 0.125, 0.0, 0.0]);
        let constant = Curriculum {
            label_start_share: 0.3,
            anneal_iterations: 0,
        };
        assert_eq!(constant.share_at(1000), 0.3);
        assert_eq!(Curriculum::default().share_at(1), 0.0);
        let mut cfg = TrainConfig::default();
        cfg.curriculum.label_start_share = 1.5;
        let e = cfg.validate().unwrap_err().to_string();
        assert!(e.contains("curriculum.label_start_share"), "{e}");
    }

    /// `base_search.pick_unseen` needs a per-label search and an unseen rule that names a
    /// controller to pick against; either missing is refused naming the key.
    #[test]
    fn picking_the_unseen_controller_needs_a_per_label_search_and_a_named_rule() {
        let preset = super::Recipe::LabelSearch.config().unwrap();
        let mut cfg = preset.clone();
        cfg.base_search.pick_unseen = true;
        cfg.validate().unwrap();
        cfg.task.base_residual.as_mut().unwrap().unseen =
            crate::env::config::UnseenLabels::NearestHeld;
        let e = cfg.validate().unwrap_err().to_string();
        assert!(
            e.contains("base_search.pick_unseen") && e.contains("nearest_held"),
            "{e}"
        );
        let mut cfg = preset;
        cfg.base_search.pick_unseen = true;
        cfg.base_search.per_label = false;
        cfg.base_search.colliders.clear();
        let e = cfg.validate().unwrap_err().to_string();
        assert!(
            e.contains("base_search.pick_unseen") && e.contains("per_label"),
            "{e}"
        );
    }

    /// `configs/train-grasp.json` spells out the built-in defaults (the reference's reward
    /// weights, PPO and simulator settings): it must stay equal to them.
    #[test]
    fn the_shipped_default_config_equals_the_built_in_defaults() {
        let shipped: TrainConfig =
            serde_json::from_str(include_str!("../../configs/train-grasp.json"))
                .expect("configs/train-grasp.json parses as a train-grasp config");
        assert_eq!(shipped, TrainConfig::default());
    }

    /// The label-search preset is the built-in settings with its recipe's keys only: a change of
    /// the defaults cannot leave it behind unnoticed.
    #[test]
    fn the_label_search_preset_differs_from_the_defaults_by_its_recipe_only() {
        let preset = super::Recipe::LabelSearch.config().unwrap();
        preset.validate().unwrap();
        assert!(preset.base_search.per_label && preset.base_search.generations > 0);
        assert_eq!(preset.iterations, 0);
        assert_eq!(preset.ppo.actor_output_gain, 0.0);
        let mut recipe = TrainConfig {
            iterations: preset.iterations,
            checkpoint_every: preset.checkpoint_every,
            eval_every: preset.eval_every,
            base_search: preset.base_search.clone(),
            envs_per_label: preset.envs_per_label,
            ppo: preset.ppo.clone(),
            ..TrainConfig::default()
        };
        recipe.task.base_residual = preset.task.base_residual.clone();
        recipe.task.test_phase_in_training = preset.task.test_phase_in_training;
        recipe.task.reward.hold = preset.task.reward.hold;
        assert_eq!(preset, recipe);
    }
}
