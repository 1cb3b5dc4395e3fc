//! The ceiling search (`dgrasp search`): for one object's training labels, fit a label-tied base
//! controller ([`BaseController`]) directly in the simulator by the cross-entropy method, scored
//! by the stability test itself.
//!
//! Three figures come out of one run:
//! - **per label** (the ceiling): each training label gets its own search; the share of labels
//!   some controller holds bounds what any learner of this controller family reaches there;
//! - **per object**: one controller for all training labels (the mean score over them), then
//!   run on the test labels — a controller that needs nothing of an unseen label but the label;
//! - **nearest label**: each test label run with the controller a label-search policy serves it
//!   (that of the nearest training label, keypoints in the object frame, whose controller held);
//!   and, on the training labels alone, the same rule with each label's own entry left out.

use crate::data::episode::EpisodeRecord;
use crate::data::labels::GraspLabel;
use crate::env::base_controller::{BaseController, BASE_PARAMETERS, FINGERS};
use crate::env::config::LabelBase;
use crate::eval::grasp_test::{GraspTestResult, StabilityProtocol};
use crate::eval::runner::{grasp_stability, Controller};
use crate::rl::cem::Cem;
use crate::rng::Rng;
use crate::run::config::{mesh_collision, Recipe, TrainConfig};
use crate::run::labels::load_label_selection;
use crate::sim::hand_model::HandModel;
use anyhow::Context;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The search's start without a run's base controller: the scripted expert that closes at step
/// 35 with a 0.15 rad squeeze of the four fingers (the best expert setting on the MC training
/// labels, `docs/RESULTS.md`).
pub const START_CLOSE_STEP: usize = 35;
/// The start's squeeze of the index, middle, ring and little fingers (rad).
pub const START_SQUEEZE_RAD: f64 = 0.15;

/// What to search and how long.
#[derive(Clone, Debug)]
pub struct SearchRequest {
    /// The training label file.
    pub train_labels: PathBuf,
    /// The test label file (the per-object and nearest-label controllers are run on it).
    pub test_labels: Option<PathBuf>,
    /// The reference data directory (meshes).
    pub data: Option<PathBuf>,
    /// A user objects file the labels' objects are also looked up in.
    pub objects: Option<PathBuf>,
    /// The object whose labels are searched.
    pub object: u32,
    /// A train-grasp config file the settings come from (default: the built-in ones); its base
    /// controller, if it has one, is the start.
    pub config: Option<PathBuf>,
    /// `--set` overrides of the config (physics, task schedule, approach fingers).
    pub sets: Vec<String>,
    /// Environment threads.
    pub threads: usize,
    /// Seed of the search's samples.
    pub seed: u64,
    /// Candidates per generation (per label in the per-label search).
    pub population: usize,
    /// Candidates the mean and spread are refitted to.
    pub elite: usize,
    /// Generations of the per-label search (it stops early once every label holds).
    pub label_generations: usize,
    /// Generations of the per-object search (0: none).
    pub object_generations: usize,
    /// Record every training label's episode under its best controller into this directory
    /// (`episode_NNNN.npz`, NNNN the label's index in the file).
    pub record: Option<PathBuf>,
}

/// One training label's search.
#[derive(Clone, Debug, Serialize)]
pub struct LabelSearch {
    /// The label's index in the training file.
    pub label: usize,
    /// Some controller held the object through the test.
    pub held: bool,
    /// The best score ([`search_score`]): 2 when held.
    pub score: f64,
    /// The best controller found.
    pub controller: BaseController,
    /// The generation (0-based) whose population first held.
    pub held_at_generation: Option<usize>,
    /// Environment steps this label's search had taken when it first held.
    pub env_steps_to_hold: Option<u64>,
}

/// A controller's stability test on a label set.
#[derive(Clone, Debug, Serialize)]
pub struct SetScore {
    /// Labels held.
    pub held: usize,
    /// Labels run.
    pub labels: usize,
    /// `held / labels`.
    pub success: f64,
    /// Indices (in their file) of the labels held.
    pub held_labels: Vec<usize>,
}

/// What `dgrasp search` writes.
#[derive(Clone, Debug, Serialize)]
pub struct SearchReport {
    /// The object searched.
    pub object: u32,
    /// The training label file.
    pub train_labels: String,
    /// The test label file.
    pub test_labels: Option<String>,
    /// The settings the episodes ran with.
    pub config: TrainConfig,
    /// The request's search sizes: population, elite, generations per label and per object.
    pub population: usize,
    /// Candidates refitted to.
    pub elite: usize,
    /// Per-label generations asked for.
    pub label_generations: usize,
    /// Per-object generations asked for.
    pub object_generations: usize,
    /// The start controller (the search's initial mean) on the training and test labels.
    pub start: BaseController,
    /// The start on the training labels.
    pub start_train: SetScore,
    /// The start on the test labels.
    pub start_test: Option<SetScore>,
    /// Every training label's own search.
    pub per_label: Vec<LabelSearch>,
    /// Share of training labels some controller held: the ceiling.
    pub ceiling: f64,
    /// Environment steps of the per-label search.
    pub per_label_env_steps: u64,
    /// Wall-clock seconds of the per-label search.
    pub per_label_seconds: f64,
    /// The per-object controller (None without a per-object search).
    pub object_controller: Option<BaseController>,
    /// It on the training labels.
    pub object_train: Option<SetScore>,
    /// It on the test labels.
    pub object_test: Option<SetScore>,
    /// Environment steps of the per-object search.
    pub object_env_steps: u64,
    /// Wall-clock seconds of the per-object search.
    pub object_seconds: f64,
    /// Test labels run with the controller the label-search policy serves them
    /// ([`LabelBase::serve`]: the nearest training label's that held).
    pub nearest_label_test: Option<SetScore>,
    /// Each training label run with the controller the others' table serves it (its own entry
    /// left out), by the nearest other label whatever it held: how the serving rule generalises,
    /// measured on training labels only.
    pub leave_one_out_nearest: SetScore,
    /// The same, by the nearest other label whose controller held ([`LabelBase::serve`], the
    /// rule a label-search policy uses).
    pub leave_one_out_nearest_held: SetScore,
}

/// The stability-test score a search maximises: 2 for a label held, else the share of the
/// scored window it was held for plus a quarter of the label's target contacts made at the
/// end of the grasp phase (at most 1.25, so a hold always ranks first; the contacts give the
/// search a slope where every candidate drops the object at once).
pub fn search_score(result: &GraspTestResult, protocol: &StabilityProtocol) -> f64 {
    if result.success {
        2.0
    } else {
        let contacts = if result.contact_ratio.is_finite() {
            result.contact_ratio
        } else {
            0.0
        };
        result.held_steps as f64 / protocol.window.max(1) as f64 + 0.25 * contacts
    }
}

/// The search's context: the settings, the hand, the schedule.
struct Episodes<'a> {
    cfg: TrainConfig,
    /// The search's start: the run's base controller (`task.base_residual.base`), else the
    /// expert of [`START_CLOSE_STEP`] and [`START_SQUEEZE_RAD`] approaching as the task's
    /// expert does; its close step within the grasp phase.
    start: BaseController,
    model: HandModel,
    protocol: StabilityProtocol,
    data: Option<&'a Path>,
    threads: usize,
}

impl<'a> Episodes<'a> {
    /// The episodes of `cfg` (its physics, task and stability-test schedule), meshes from
    /// `data`, on `threads` threads. The candidates act directly: a run's
    /// `task.base_residual` (the policy's mapping around the base it is searching) is left out;
    /// its base controller is the start.
    fn new(cfg: &TrainConfig, data: Option<&'a Path>, threads: usize) -> anyhow::Result<Self> {
        let mut cfg = cfg.clone();
        let mut start = match cfg.task.base_residual.take() {
            Some(r) => r.base,
            None => {
                let s = START_SQUEEZE_RAD;
                BaseController {
                    close_step: START_CLOSE_STEP,
                    squeeze_rad: [s, s, s, s, 0.0],
                    wrist_offset_m: [0.0; 3],
                    approach: cfg.task.expert_approach_fingers,
                    rotation_guidance: 0.0,
                    translation_gain: 0.0,
                    approach_open_rad: 0.0,
                }
            }
        };
        let protocol = cfg.stability_protocol()?;
        start.close_step = start.close_step.min(protocol.grasp_steps);
        Ok(Self {
            start,
            protocol,
            cfg,
            model: HandModel::builtin_mano(),
            data,
            threads,
        })
    }

    /// The controllers of search vectors `candidates`; what a vector leaves out is the start's.
    fn controllers<'v>(
        &self,
        candidates: impl IntoIterator<Item = &'v Vec<f64>>,
    ) -> Vec<BaseController> {
        candidates
            .into_iter()
            .map(|v| BaseController::from_vector(&to_array(v), &self.start))
            .collect()
    }

    /// The search's initial mean (the start), spread and bounds (close step, five squeezes,
    /// wrist offset, rotation guidance).
    fn search_space(&self) -> Cem {
        let grasp_steps = self.protocol.grasp_steps;
        let mean = self.start.to_vector().to_vec();
        let mut std = vec![10.0];
        std.extend([0.1; FINGERS]);
        std.extend([0.01; 3]);
        std.push(0.3);
        let mut lower = vec![0.0];
        lower.extend([-0.2; FINGERS]);
        lower.extend([-0.04; 3]);
        lower.push(0.0);
        let mut upper = vec![grasp_steps as f64];
        upper.extend([0.6; FINGERS]);
        upper.extend([0.04; 3]);
        upper.push(1.0);
        Cem::new(mean, std, lower, upper)
    }

    /// Control steps of one stability-test episode.
    fn steps(&self) -> u64 {
        (self.protocol.grasp_steps + self.protocol.test_steps) as u64
    }

    /// Runs `labels[i]` under `controllers[i]` for every i: one stability test each.
    fn run(
        &self,
        labels: &[GraspLabel],
        controllers: &[BaseController],
    ) -> anyhow::Result<Vec<GraspTestResult>> {
        Ok(self.run_recorded(labels, controllers, false)?.0)
    }

    /// As [`Self::run`], with every episode's record when `record`.
    fn run_recorded(
        &self,
        labels: &[GraspLabel],
        controllers: &[BaseController],
        record: bool,
    ) -> anyhow::Result<(Vec<GraspTestResult>, Vec<EpisodeRecord>)> {
        let mut venv = crate::env::vec_env::VecEnv::new(
            &self.model,
            &self.cfg.sim,
            &self.cfg.task,
            labels,
            1,
            self.data,
            mesh_collision(&self.cfg.mesh_collision)?,
            self.threads,
            self.cfg.seed,
        )?;
        Ok(grasp_stability(
            &mut venv,
            &Controller::Base(controllers),
            &self.protocol,
            |i| i,
            None,
            record,
        )?)
    }

    /// `controller` on every label of `labels` (file indices `index`).
    fn score_set(
        &self,
        labels: &[GraspLabel],
        index: &[usize],
        controllers: &[BaseController],
    ) -> anyhow::Result<SetScore> {
        let r = self.run(labels, controllers)?;
        let held_labels: Vec<usize> = r
            .iter()
            .zip(index)
            .filter(|(r, _)| r.success)
            .map(|(_, &k)| k)
            .collect();
        Ok(SetScore {
            held: held_labels.len(),
            labels: labels.len(),
            success: held_labels.len() as f64 / labels.len().max(1) as f64,
            held_labels,
        })
    }
}

fn to_array(v: &[f64]) -> [f64; BASE_PARAMETERS] {
    let mut a = [0.0; BASE_PARAMETERS];
    a.copy_from_slice(v);
    a
}

/// The per-object search's sizes (`base_search` of a run's config).
#[derive(Clone, Debug, PartialEq, Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BaseSearch {
    /// Generations (0: no search).
    pub generations: usize,
    /// Candidates per generation.
    pub population: usize,
    /// Candidates the mean and spread are refitted to.
    pub elite: usize,
    /// Search every label for its own controller (`task.base_residual.per_label`; each
    /// environment then acts around its nearest label's) instead of one for all of them.
    pub per_label: bool,
    /// Mesh colliders (`mesh_collision` names) the per-label search runs with, one search each;
    /// the run keeps the one whose search held the most training labels (the first listed on a
    /// tie) as its `mesh_collision`. Empty, or an object without a mesh: the run's
    /// `mesh_collision` alone.
    pub colliders: Vec<String>,
    /// Run each generation's candidates in rounds of doubling size (1, 1, 2, 4, …) and drop a
    /// label from the generation at its first hold. The controllers found are the same as with
    /// the whole population in one batch (a held label keeps its first holding candidate, and a
    /// held label is never searched again), for fewer environment steps; `false` runs a
    /// generation as one batch (more environments in flight, which suits many threads).
    pub stop_at_first_hold: bool,
    /// After the per-label search, pick the controller an unseen label is served
    /// (`task.base_residual.unseen`) on the training labels: each held label's controller and
    /// the configured unseen one run as one controller for all of them, and the one that holds
    /// the most (the configured one on a tie) is written as `unseen: {"controller": …}`
    /// ([`pick_unseen_controller`]). Off: the configured rule stays.
    pub pick_unseen: bool,
}

impl Default for BaseSearch {
    fn default() -> Self {
        Self {
            generations: 0,
            population: 16,
            elite: 4,
            per_label: false,
            colliders: Vec::new(),
            stop_at_first_hold: true,
            pick_unseen: false,
        }
    }
}

impl BaseSearch {
    /// Checks the sizes; the error names the key.
    pub fn validate(&self) -> anyhow::Result<()> {
        anyhow::ensure!(
            self.generations <= 1000,
            "base_search.generations: expected 0 to 1000, got {}",
            self.generations
        );
        anyhow::ensure!(
            (2..=10_000).contains(&self.population),
            "base_search.population: expected 2 to 10000 candidates a generation, got {}",
            self.population
        );
        anyhow::ensure!(
            (1..=self.population).contains(&self.elite),
            "base_search.elite: expected 1 to base_search.population ({}), got {}",
            self.population,
            self.elite
        );
        for name in &self.colliders {
            mesh_collision(name).context("base_search.colliders")?;
        }
        anyhow::ensure!(
            !self.pick_unseen || self.per_label,
            "base_search.pick_unseen: the unseen labels' controller is picked from the per-label \
             search's; set base_search.per_label = true or pick_unseen = false"
        );
        anyhow::ensure!(
            self.colliders.is_empty() || self.per_label,
            "base_search.colliders: a collider is chosen by the per-label search; set \
             base_search.per_label = true or leave colliders empty"
        );
        Ok(())
    }
}

/// What the per-object search found.
#[derive(Clone, Debug)]
pub struct ObjectFit {
    /// The best controller.
    pub controller: BaseController,
    /// Its mean score over the labels ([`search_score`]).
    pub score: f64,
    /// Environment steps the search took.
    pub env_steps: u64,
    /// Wall-clock seconds it took.
    pub seconds: f64,
}

/// What the per-label search of a training run found.
#[derive(Clone, Debug)]
pub struct LabelFit {
    /// Each label's controller and its keypoints, in `labels`' order.
    pub per_label: Vec<LabelBase>,
    /// Labels some controller held.
    pub held: usize,
    /// Environment steps the search took.
    pub env_steps: u64,
    /// Wall-clock seconds it took.
    pub seconds: f64,
}

/// Fits every label of `labels` its own base controller ([`search_labels`], `search`'s sizes),
/// scored by the stability test with `cfg`'s settings, physics and schedule.
fn fit_label_controllers(
    cfg: &TrainConfig,
    labels: &[GraspLabel],
    data: Option<&Path>,
    threads: usize,
    search: &BaseSearch,
    log: &mut dyn FnMut(&str),
) -> anyhow::Result<LabelFit> {
    let clock = Instant::now();
    let ctx = Episodes::new(cfg, data, threads)?;
    let index: Vec<usize> = (0..labels.len()).collect();
    let (found, env_steps) =
        search_labels(&ctx, labels, &index, search, &mut Rng::new(cfg.seed), log)?;
    Ok(LabelFit {
        held: found.iter().filter(|s| s.held).count(),
        per_label: label_table(labels, &found),
        env_steps,
        seconds: clock.elapsed().as_secs_f64(),
    })
}

/// [`fit_label_controllers`] once per collider of `search.colliders` when a label's object is
/// a mesh (else, or with no colliders listed, once with `cfg.mesh_collision`). Returns the fit
/// that held the most labels (the first listed on a tie) and its collider's name.
pub fn fit_label_controllers_and_collider(
    cfg: &TrainConfig,
    labels: &[GraspLabel],
    data: Option<&Path>,
    threads: usize,
    search: &BaseSearch,
    log: &mut dyn FnMut(&str),
) -> anyhow::Result<(LabelFit, String)> {
    let meshes = labels
        .iter()
        .any(|l| l.object.collision.mesh_file().is_some());
    let colliders = if meshes && !search.colliders.is_empty() {
        search.colliders.clone()
    } else {
        vec![cfg.mesh_collision.clone()]
    };
    let mut best: Option<(LabelFit, String)> = None;
    let (mut env_steps, mut seconds) = (0, 0.0);
    for name in colliders {
        let mut with = cfg.clone();
        with.mesh_collision = name.clone();
        let fit = fit_label_controllers(&with, labels, data, threads, search, log)?;
        log(&format!(
            "collider {name}: {}/{} labels held, {} env steps, {:.0} s",
            fit.held,
            labels.len(),
            fit.env_steps,
            fit.seconds
        ));
        env_steps += fit.env_steps;
        seconds += fit.seconds;
        if best.as_ref().is_none_or(|(b, _)| fit.held > b.held) {
            best = Some((fit, name));
        }
    }
    let (mut fit, name) = best.expect("at least one collider");
    // Every collider's search counts toward the run's cost.
    fit.env_steps = env_steps;
    fit.seconds = seconds;
    Ok((fit, name))
}

/// The controller [`pick_unseen_controller`] chose for unseen labels.
#[derive(Clone, Debug)]
pub struct UnseenPick {
    /// The chosen controller.
    pub controller: BaseController,
    /// The training label whose searched controller it is (None: the configured one).
    pub from_label: Option<usize>,
    /// Training labels it holds as one controller for all of them.
    pub held: usize,
    /// Training labels the configured unseen controller holds so.
    pub configured_held: usize,
    /// Environment steps the pick took.
    pub env_steps: u64,
    /// Wall-clock seconds it took.
    pub seconds: f64,
}

/// Picks the controller for the labels that `cfg`'s per-label table (`task.base_residual`, its
/// entries in `labels`' order) was not searched for: the configured unseen controller
/// ([`TrainConfig::unseen_pick_start`]) and the controller of every held
/// entry, each run on all of `labels` as one controller for all with `cfg`'s settings, physics
/// and schedule; the one that holds the most labels wins, the configured one on a tie, else the
/// earlier label. Chosen on the training labels only.
pub fn pick_unseen_controller(
    cfg: &TrainConfig,
    labels: &[GraspLabel],
    data: Option<&Path>,
    threads: usize,
) -> anyhow::Result<UnseenPick> {
    let (table, configured) = cfg.unseen_pick_start()?;
    let clock = Instant::now();
    let ctx = Episodes::new(cfg, data, threads)?;
    let index: Vec<usize> = (0..labels.len()).collect();
    let candidates: Vec<(Option<usize>, BaseController)> = std::iter::once((None, configured))
        .chain(
            table
                .iter()
                .enumerate()
                .filter(|(_, b)| b.held && b.controller != configured)
                .map(|(k, b)| (Some(k), b.controller)),
        )
        .collect();
    let mut best: Option<(usize, Option<usize>, BaseController)> = None;
    let mut configured_held = 0;
    for (from, c) in &candidates {
        let held = ctx.score_set(labels, &index, &vec![*c; labels.len()])?.held;
        if from.is_none() {
            configured_held = held;
        }
        if best.is_none_or(|(h, _, _)| held > h) {
            best = Some((held, *from, *c));
        }
    }
    let (held, from_label, controller) = best.expect("the configured controller is a candidate");
    Ok(UnseenPick {
        controller,
        from_label,
        held,
        configured_held,
        env_steps: candidates.len() as u64 * labels.len() as u64 * ctx.steps(),
        seconds: clock.elapsed().as_secs_f64(),
    })
}

/// The per-label table of `labels` and their searches (in the same order): what a label-search
/// policy serves from.
fn label_table(labels: &[GraspLabel], found: &[LabelSearch]) -> Vec<LabelBase> {
    labels
        .iter()
        .zip(found)
        .map(|(l, s)| LabelBase {
            keypoints_object: l.keypoints_object.clone(),
            controller: s.controller,
            held: s.held,
        })
        .collect()
}

/// Fits one base controller to all of `labels` (mean [`search_score`] over them) by `search`'s
/// generations of the cross-entropy method from the start controller; the settings, physics and
/// schedule are `cfg`'s.
pub fn fit_base_controller(
    cfg: &TrainConfig,
    labels: &[GraspLabel],
    data: Option<&Path>,
    threads: usize,
    search: &BaseSearch,
    log: &mut dyn FnMut(&str),
) -> anyhow::Result<ObjectFit> {
    let ctx = Episodes::new(cfg, data, threads)?;
    fit_object(&ctx, labels, search, &mut Rng::new(cfg.seed), log)
}

fn fit_object(
    ctx: &Episodes,
    train: &[GraspLabel],
    search: &BaseSearch,
    rng: &mut Rng,
    log: &mut dyn FnMut(&str),
) -> anyhow::Result<ObjectFit> {
    let clock = Instant::now();
    let mut cem = ctx.search_space();
    let start = ctx.start;
    let mut env_steps = 0u64;
    let mut best: Option<(f64, BaseController)> = None;
    for generation in 0..search.generations {
        let candidates = cem.sample(search.population, rng);
        let controllers = ctx.controllers(&candidates);
        let labels: Vec<GraspLabel> = controllers
            .iter()
            .flat_map(|_| train.iter().cloned())
            .collect();
        let each: Vec<BaseController> = controllers
            .iter()
            .flat_map(|c| std::iter::repeat_n(*c, train.len()))
            .collect();
        let results = ctx.run(&labels, &each)?;
        env_steps += labels.len() as u64 * ctx.steps();
        let scores: Vec<f64> = results
            .chunks(train.len().max(1))
            .map(|r| {
                r.iter()
                    .map(|r| search_score(r, &ctx.protocol))
                    .sum::<f64>()
                    / r.len() as f64
            })
            .collect();
        for (j, &score) in scores.iter().enumerate() {
            if best.is_none_or(|(b, _)| score > b) {
                best = Some((score, controllers[j]));
            }
        }
        cem.update(&candidates, &scores, search.elite);
        log(&format!(
            "base search, generation {generation}: best mean score {:.3}, {:.2} M env steps, {:.0} s",
            best.map_or(0.0, |b| b.0),
            env_steps as f64 * 1e-6,
            clock.elapsed().as_secs_f64()
        ));
    }
    let (score, controller) = best.unwrap_or((0.0, start));
    Ok(ObjectFit {
        controller,
        score,
        env_steps,
        seconds: clock.elapsed().as_secs_f64(),
    })
}

/// Searches every label of `train` (file indices `index`) for its own controller: `sizes`'
/// generations of the cross-entropy method from the start controller, each label's population
/// in batches of environments ([`candidate_rounds`]), a label leaving the search once it holds.
/// Returns each label's best and the environment steps taken.
fn search_labels(
    ctx: &Episodes,
    train: &[GraspLabel],
    index: &[usize],
    sizes: &BaseSearch,
    rng: &mut Rng,
    log: &mut dyn FnMut(&str),
) -> anyhow::Result<(Vec<LabelSearch>, u64)> {
    let clock = Instant::now();
    let space = ctx.search_space();
    let start = ctx.start;
    let p = sizes.population;
    let mut searches: Vec<Cem> = vec![space; train.len()];
    let mut per_label: Vec<LabelSearch> = index
        .iter()
        .map(|&label| LabelSearch {
            label,
            held: false,
            score: f64::NEG_INFINITY,
            controller: start,
            held_at_generation: None,
            env_steps_to_hold: None,
        })
        .collect();
    let mut env_steps = 0u64;
    for generation in 0..sizes.generations {
        // Labels already held are done: only the others get a population.
        let open: Vec<usize> = (0..train.len()).filter(|&k| !per_label[k].held).collect();
        if open.is_empty() {
            break;
        }
        let candidates: Vec<Vec<Vec<f64>>> =
            open.iter().map(|&k| searches[k].sample(p, rng)).collect();
        let controllers: Vec<Vec<BaseController>> =
            candidates.iter().map(|c| ctx.controllers(c)).collect();
        let mut scores: Vec<Vec<f64>> = vec![Vec::with_capacity(p); open.len()];
        for round in candidate_rounds(p, sizes.stop_at_first_hold) {
            // This generation's labels not yet held (indices into `open`).
            let live: Vec<usize> = (0..open.len())
                .filter(|&j| !per_label[open[j]].held)
                .collect();
            if live.is_empty() {
                break;
            }
            let n = round.len();
            let batch: Vec<GraspLabel> = live
                .iter()
                .flat_map(|&j| std::iter::repeat_n(train[open[j]].clone(), n))
                .collect();
            let acting: Vec<BaseController> = live
                .iter()
                .flat_map(|&j| controllers[j][round.clone()].iter().copied())
                .collect();
            let results = ctx.run(&batch, &acting)?;
            env_steps += batch.len() as u64 * ctx.steps();
            for (b, &j) in live.iter().enumerate() {
                let s = &mut per_label[open[j]];
                for (i, r) in round.clone().zip(&results[b * n..(b + 1) * n]) {
                    let score = search_score(r, &ctx.protocol);
                    scores[j].push(score);
                    if score > s.score {
                        s.score = score;
                        s.controller = controllers[j][i];
                    }
                    if score >= 2.0 && !s.held {
                        s.held = true;
                        s.held_at_generation = Some(generation);
                        let run = (generation * p + round.end) as u64;
                        s.env_steps_to_hold = Some(run * ctx.steps());
                    }
                }
            }
        }
        // A held label leaves the search, so only the others' spreads are refitted (each of
        // them scored its whole population).
        for (j, &k) in open.iter().enumerate() {
            if !per_label[k].held {
                searches[k].update(&candidates[j], &scores[j], sizes.elite);
            }
        }
        let held = per_label.iter().filter(|s| s.held).count();
        log(&format!(
            "per label, generation {generation}: {held}/{} held, {:.2} M env steps, {:.0} s",
            train.len(),
            env_steps as f64 * 1e-6,
            clock.elapsed().as_secs_f64()
        ));
    }
    Ok((per_label, env_steps))
}

/// The candidate ranges (0-based, in sampling order) a generation of `population` runs as one
/// batch each: with `stop_at_first_hold` rounds of doubling size, 0..1, 1..2, 2..4, 4..8, …
/// (the last cut at `population`), else the whole population at once.
fn candidate_rounds(population: usize, stop_at_first_hold: bool) -> Vec<std::ops::Range<usize>> {
    let mut rounds = Vec::new();
    let mut start = 0;
    while start < population {
        let end = if stop_at_first_hold {
            (2 * start).clamp(start + 1, population)
        } else {
            population
        };
        rounds.push(start..end);
        start = end;
    }
    rounds
}

/// Runs the search of `req`; `log` receives one line per generation.
pub fn search(req: &SearchRequest, log: &mut dyn FnMut(&str)) -> anyhow::Result<SearchReport> {
    let sets: Vec<&str> = req.sets.iter().map(String::as_str).collect();
    let cfg = TrainConfig::resolve(req.config.as_deref(), Recipe::Reference, &sets)?;
    cfg.validate()?;
    anyhow::ensure!(
        req.population >= 2,
        "--population: expected at least 2 candidates a generation, got {}",
        req.population
    );
    anyhow::ensure!(
        (1..=req.population).contains(&req.elite),
        "--elite: expected 1 to --population ({}), got {}",
        req.population,
        req.elite
    );
    let objects = req.objects.as_deref();
    let (train_index, train) =
        load_label_selection(&req.train_labels, Some(req.object), None, objects)?;
    let test = match &req.test_labels {
        Some(p) => Some(load_label_selection(p, Some(req.object), None, objects)?),
        None => None,
    };
    let ctx = Episodes::new(&cfg, req.data.as_deref(), req.threads)?;
    let start = ctx.start;
    let start_train = ctx.score_set(&train, &train_index, &vec![start; train.len()])?;
    let start_test = match &test {
        Some((idx, l)) => Some(ctx.score_set(l, idx, &vec![start; l.len()])?),
        None => None,
    };
    log(&format!(
        "object {}: start controller holds {}/{} training labels{}",
        req.object,
        start_train.held,
        start_train.labels,
        start_test.as_ref().map_or(String::new(), |s| format!(
            ", {}/{} test labels",
            s.held, s.labels
        ))
    ));

    // Per label: every label's population in one batch of environments.
    let clock = Instant::now();
    let mut rng = Rng::new(req.seed);
    let p = req.population;
    let sizes = BaseSearch {
        generations: req.label_generations,
        population: p,
        elite: req.elite,
        per_label: true,
        ..BaseSearch::default()
    };
    let (per_label, per_label_env_steps) =
        search_labels(&ctx, &train, &train_index, &sizes, &mut rng, log)?;
    let per_label_seconds = clock.elapsed().as_secs_f64();
    if let Some(dir) = &req.record {
        std::fs::create_dir_all(dir).with_context(|| format!("{}", dir.display()))?;
        let best: Vec<BaseController> = per_label.iter().map(|s| s.controller).collect();
        let (_, records) = ctx.run_recorded(&train, &best, true)?;
        for (mut r, &label) in records.into_iter().zip(&train_index) {
            r.label = label;
            let path = dir.join(format!("episode_{label:04}.npz"));
            r.write(&path)
                .with_context(|| format!("{}: writing the episode", path.display()))?;
        }
    }
    let ceiling =
        per_label.iter().filter(|s| s.held).count() as f64 / per_label.len().max(1) as f64;

    // Per object: one controller scored on every training label.
    let fit = if req.object_generations > 0 {
        let search = BaseSearch {
            generations: req.object_generations,
            population: p,
            elite: req.elite,
            ..BaseSearch::default()
        };
        Some(fit_object(&ctx, &train, &search, &mut rng, log)?)
    } else {
        None
    };
    let object_seconds = fit.as_ref().map_or(0.0, |f| f.seconds);
    let object_env_steps = fit.as_ref().map_or(0, |f| f.env_steps);
    let object_controller = fit.map(|f| f.controller);
    let object_train = match object_controller {
        Some(c) => Some(ctx.score_set(&train, &train_index, &vec![c; train.len()])?),
        None => None,
    };
    let table = label_table(&train, &per_label);
    let (object_test, nearest_label_test) = match (&test, object_controller) {
        (Some((idx, l)), c) => {
            let object_test = match c {
                Some(c) => Some(ctx.score_set(l, idx, &vec![c; l.len()])?),
                None => None,
            };
            let nearest: Vec<BaseController> = l
                .iter()
                .map(|t| LabelBase::serve(&table, &t.keypoints_object).unwrap_or(start))
                .collect();
            (object_test, Some(ctx.score_set(l, idx, &nearest)?))
        }
        (None, _) => (None, None),
    };
    let leave_one_out = |held_only: bool| -> anyhow::Result<SetScore> {
        let served: Vec<BaseController> = (0..train.len())
            .map(|k| {
                let others: Vec<LabelBase> = table
                    .iter()
                    .enumerate()
                    .filter(|&(i, _)| i != k)
                    .map(|(_, b)| LabelBase {
                        held: b.held || !held_only,
                        ..b.clone()
                    })
                    .collect();
                LabelBase::serve(&others, &train[k].keypoints_object).unwrap_or(start)
            })
            .collect();
        ctx.score_set(&train, &train_index, &served)
    };
    let leave_one_out_nearest = leave_one_out(false)?;
    let leave_one_out_nearest_held = leave_one_out(true)?;
    Ok(SearchReport {
        object: req.object,
        train_labels: req.train_labels.display().to_string(),
        test_labels: req.test_labels.as_ref().map(|p| p.display().to_string()),
        config: cfg.clone(),
        population: req.population,
        elite: req.elite,
        label_generations: req.label_generations,
        object_generations: req.object_generations,
        start,
        start_train,
        start_test,
        per_label,
        ceiling,
        per_label_env_steps,
        per_label_seconds,
        object_controller,
        object_train,
        object_test,
        object_env_steps,
        object_seconds,
        nearest_label_test,
        leave_one_out_nearest,
        leave_one_out_nearest_held,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn result(success: bool, held_steps: usize, contact_ratio: f64) -> GraspTestResult {
        GraspTestResult {
            label: 0,
            object: 1,
            success,
            sim_dist_mm: 0.0,
            contact_ratio,
            held_steps,
            interpenetration_cm3: f64::NAN,
            intersection_volume_cm3: f64::NAN,
            label_interpenetration_cm3: f64::NAN,
            label_intersection_volume_cm3: f64::NAN,
        }
    }

    #[test]
    fn a_hold_outranks_every_drop_and_contacts_break_ties_between_drops() {
        let protocol = StabilityProtocol::new(60, 135, 0.00222, 13).unwrap();
        let held = search_score(&result(true, 133, 0.0), &protocol);
        let best_drop = search_score(&result(false, protocol.window, 1.0), &protocol);
        assert!(held > best_drop, "{held} vs {best_drop}");
        let early = search_score(&result(false, 2, 0.2), &protocol);
        let early_more_contacts = search_score(&result(false, 2, 0.8), &protocol);
        assert!(early_more_contacts > early);
        let nan_contacts = search_score(&result(false, 2, f64::NAN), &protocol);
        assert!(nan_contacts.is_finite());
    }

    #[test]
    fn candidate_rounds_double_and_cover_the_population_once() {
        let whole = candidate_rounds(40, false);
        assert_eq!((whole.len(), whole[0].clone()), (1, 0..40));
        assert_eq!(
            candidate_rounds(40, true),
            [0..1, 1..2, 2..4, 4..8, 8..16, 16..32, 32..40]
        );
        assert_eq!(candidate_rounds(2, true), [0..1, 1..2]);
    }

    #[test]
    fn colliders_must_be_mesh_collision_names_for_a_per_label_search() {
        let mut search = BaseSearch {
            generations: 1,
            per_label: true,
            colliders: vec!["hull".into(), "trimesh".into()],
            ..BaseSearch::default()
        };
        search.validate().unwrap();
        search.colliders.push("box".into());
        let e = format!("{:#}", search.validate().unwrap_err());
        assert!(
            e.contains("base_search.colliders") && e.contains("'box'"),
            "{e}"
        );
        search.colliders.pop();
        search.per_label = false;
        let e = search.validate().unwrap_err().to_string();
        assert!(e.contains("base_search.per_label"), "{e}");
    }
}
