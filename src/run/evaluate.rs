//! Evaluations as the run layer runs them for `eval` and `report`: which labels (the selection,
//! a shard of it), which policy (one, a zoo, or a baseline) and the stability test over them in
//! batches, returning the report ([`GraspReport`]) and, when asked, every episode's record.

use crate::data::episode::EpisodeRecord;
use crate::data::labels::GraspLabel;
use crate::data::mesh::object_spec;
use crate::eval::grasp_test::{GraspTestResult, StabilityProtocol, PROTOCOL};
use crate::eval::interpenetration::{HandSolids, HandVolumeSource, InterpenetrationProbe};
use crate::eval::label_ik::{correct_label, LabelIkConfig, LabelIkOutcome};
use crate::eval::report::{EvalReport, GraspReport, ReportSource, ShardPart};
use crate::eval::runner::{grasp_stability, Controller, GT_PD_SETTLE_STEPS};
use crate::rl::checkpoint::PolicySnapshot;
use crate::run::config::{mesh_collision, TrainConfig};
use crate::run::labels::load_label_selection;
use crate::run::policy::{eval_env, load_policy};
use crate::run::zoo::{zoo_groups, zoo_policies, PolicyGroup, Zoo};
use crate::shard::Shard;
use crate::sim::hand_geometry::HandGeometry;
use crate::sim::hand_model::HandModel;
use crate::sim::kinematics::Kinematics;
use rayon::prelude::*;
use std::path::{Path, PathBuf};

/// The labels an evaluation runs: the file's selection (`--object`, `--label`), narrowed to a
/// shard.
pub struct Selection {
    /// The labels, in file order.
    pub labels: Vec<GraspLabel>,
    /// Each label's index in the file.
    pub file_index: Vec<usize>,
    /// Each label's position in the unsharded selection.
    pub positions: Vec<usize>,
    /// The shard, when one was asked for.
    pub shard: Option<ShardPart>,
}

impl Selection {
    /// The labels of `path` (optionally one object's, or one label) and, with `shard`, the
    /// shard's part of them; objects also looked up in the user objects file `objects`.
    pub fn of(
        path: &Path,
        object: Option<u32>,
        label: Option<usize>,
        shard: Option<Shard>,
        objects: Option<&Path>,
    ) -> anyhow::Result<Self> {
        let (file_index, labels) = load_label_selection(path, object, label, objects)?;
        let (part, positions) = match shard {
            Some(shard) => {
                let part = ShardPart {
                    shard,
                    selected_labels: labels.len(),
                };
                (Some(part), shard.select(labels.len()))
            }
            None => (None, (0..labels.len()).collect()),
        };
        Ok(Self {
            file_index: positions.iter().map(|&p| file_index[p]).collect(),
            labels: positions.iter().map(|&p| labels[p].clone()).collect(),
            positions,
            shard: part,
        })
    }
}

/// What every evaluation runs over, the stability test and the motion task alike: the policy,
/// the labels (a selection of a file, a shard of it), the settings and the batching.
#[derive(Clone, Debug)]
pub struct EvalInputs {
    /// `gt-pd`, `gt-ik`, `expert` (the scripted expert from the approach), a policy (run or
    /// policy directory, or a policy/checkpoint file), or a zoo of per-object policies (the
    /// motion task takes a policy only).
    pub policy: PathBuf,
    /// The label file (resolved).
    pub labels: PathBuf,
    /// The reference data directory.
    pub data: Option<PathBuf>,
    /// Only this object's labels.
    pub object: Option<u32>,
    /// Only this label (its index in the file).
    pub label: Option<usize>,
    /// A user objects file the labels' objects are also looked up in.
    pub objects: Option<PathBuf>,
    /// `--set` overrides of the config (the policy's, or the default one for the baselines).
    pub sets: Vec<String>,
    /// Environment threads.
    pub threads: usize,
    /// Labels (episodes) simulated together.
    pub batch: usize,
    /// Evaluate one shard of the selection.
    pub shard: Option<Shard>,
}

impl EvalInputs {
    /// The `--set` overrides as string slices.
    pub fn sets(&self) -> Vec<&str> {
        self.sets.iter().map(String::as_str).collect()
    }

    /// The labels of this evaluation (the selection, then the shard).
    pub fn selection(&self) -> anyhow::Result<Selection> {
        Selection::of(
            &self.labels,
            self.object,
            self.label,
            self.shard,
            self.objects.as_deref(),
        )
    }

    /// The report's `source`: the policy with `policy_fingerprint`, the label file by its
    /// fingerprint, the selection.
    pub fn source(&self, policy_fingerprint: Option<String>) -> anyhow::Result<ReportSource> {
        Ok(ReportSource {
            policy: self.policy.display().to_string(),
            policy_fingerprint,
            labels_fingerprint: crate::io::json::file_fingerprint(&self.labels)?,
            object: self.object,
            label: self.label,
        })
    }
}

/// What to evaluate with the stability test, and how.
#[derive(Clone, Debug)]
pub struct StabilityRequest {
    /// The policy, labels and batching.
    pub inputs: EvalInputs,
    /// The URDF whose visual meshes measure interpenetration (None: the collision shapes).
    pub hand_meshes: Option<PathBuf>,
    /// Interpenetration sampling spacing (mm, 0.25–20).
    pub penetration_resolution_mm: f64,
    /// Keep every episode's record.
    pub record: bool,
}

/// What a stability test evaluates: a baseline (GT+PD, GT+IK), one policy or a zoo, with the
/// settings the run takes (the policy's config, the zoo's first policy's, or the defaults for
/// the baselines), `--set` applied.
struct Subject {
    gt_pd: bool,
    gt_ik: bool,
    /// The scripted expert (`--policy expert`).
    expert: bool,
    zoo: Option<Zoo>,
    policy: Option<PolicySnapshot>,
    cfg: TrainConfig,
}

impl Subject {
    fn load(inputs: &EvalInputs) -> anyhow::Result<Self> {
        let policy_path = &inputs.policy;
        let gt_ik = policy_path.as_os_str() == "gt-ik";
        let gt_pd = gt_ik || policy_path.as_os_str() == "gt-pd";
        let expert = policy_path.as_os_str() == "expert";
        let zoo = if gt_pd || expert {
            None
        } else {
            zoo_policies(policy_path)?
        };
        let (policy, cfg) = match &zoo {
            _ if gt_pd || expert => (None, TrainConfig::default()),
            // The zoo's first policy's config stands for the run's settings (all must agree).
            Some(z) => (None, load_policy(z.first())?.1),
            None => {
                let (p, c) = load_policy(policy_path)?;
                (Some(p), c)
            }
        };
        let cfg = cfg.with_sets(&inputs.sets())?;
        cfg.validate()?;
        Ok(Self {
            gt_pd,
            gt_ik,
            expert,
            zoo,
            policy,
            cfg,
        })
    }

    /// The evaluated policies' fingerprint (none for the baselines).
    fn fingerprint(&self) -> anyhow::Result<Option<String>> {
        Ok(match &self.zoo {
            Some(z) => Some(zoo_fingerprint(z)?),
            None => self
                .policy
                .as_ref()
                .map(|p| ReportSource::policy_fingerprint(p, None)),
        })
    }

    /// The test's schedule: the policy's grasp phase, or the baselines' short PD settle.
    fn protocol(&self) -> anyhow::Result<StabilityProtocol> {
        let protocol = self.cfg.stability_protocol()?;
        Ok(if self.gt_pd {
            protocol.with_grasp_steps(GT_PD_SETTLE_STEPS)
        } else {
            protocol
        })
    }

    /// The groups of labels that share a policy (one group but for a zoo).
    fn groups(&self, labels: &[GraspLabel], sets: &[&str]) -> anyhow::Result<Vec<PolicyGroup>> {
        Ok(match &self.zoo {
            Some(z) => zoo_groups(z, labels, &self.cfg, sets)?,
            None => vec![PolicyGroup {
                policy: self.policy.clone(),
                dir: None,
                cfg: self.cfg.clone(),
                members: (0..labels.len()).collect(),
            }],
        })
    }

    fn name(&self) -> &'static str {
        match (self.gt_ik, self.gt_pd, self.expert) {
            (true, _, _) => "GT+IK settle",
            (false, true, _) => "GT+PD settle",
            (false, false, true) => "scripted expert, grasp",
            _ => "grasp",
        }
    }
}

/// Runs the stability test of `req`: the report and, with `req.record`, every episode's record
/// (in evaluation order). `progress(done, total, held)` is called after every batch.
pub fn stability_test(
    req: &StabilityRequest,
    progress: &mut dyn FnMut(usize, usize, usize),
) -> anyhow::Result<(GraspReport, Vec<EpisodeRecord>)> {
    let inputs = &req.inputs;
    let subject = Subject::load(inputs)?;
    let Selection {
        mut labels,
        file_index,
        shard,
        ..
    } = inputs.selection()?;
    let source = inputs.source(subject.fingerprint()?)?;
    let data = inputs.data.as_deref();
    let model = HandModel::builtin_mano();
    if subject.gt_ik {
        labels = correct_labels(&model, &labels, data, &subject.cfg)?;
    }
    let probe = interpenetration_probe(req, &model, &labels)?;
    let protocol = subject.protocol()?;
    eprintln!(
        "eval ({PROTOCOL}): {} labels of {}, {} {} then test {} steps (window {}, scoring {} observations = {:.2} s of hold)",
        labels.len(),
        inputs.labels.display(),
        subject.name(),
        protocol.grasp_steps,
        protocol.test_steps,
        protocol.window,
        protocol.scored_observations(),
        protocol.scored_observations() as f64 * subject.cfg.sim.control_dt()
    );
    let groups = subject.groups(&labels, &inputs.sets())?;
    let mut results = Vec::new();
    let mut records = Vec::new();
    for group in &groups {
        let controller = match (&group.policy, subject.expert) {
            (Some(p), _) => Controller::Policy(p),
            (None, true) => Controller::Expert,
            (None, false) => Controller::HoldLabel,
        };
        for chunk in group.members.chunks(inputs.batch.max(1)) {
            let part: Vec<GraspLabel> = chunk.iter().map(|&k| labels[k].clone()).collect();
            let mut venv = eval_env(
                &model,
                &group.cfg,
                &part,
                data,
                inputs.threads,
                group.policy.as_ref(),
            )?;
            let (r, rec) = grasp_stability(
                &mut venv,
                &controller,
                &protocol,
                |i| file_index[chunk[i]],
                Some(&probe),
                req.record,
            )?;
            results.extend(chunk.iter().copied().zip(r));
            records.extend(rec);
            let held = results.iter().filter(|(_, r)| r.success).count();
            progress(results.len(), labels.len(), held);
        }
    }
    // Back into the order of the label file (a zoo evaluates object by object).
    results.sort_by_key(|(k, _)| *k);
    let results: Vec<GraspTestResult> = results.into_iter().map(|(_, r)| r).collect();
    let mut report = GraspReport::new(
        results,
        PROTOCOL,
        protocol,
        subject.cfg.sim.clone(),
        &inputs.labels,
        source,
        shard,
    );
    if let Some(z) = &subject.zoo {
        report.objects_without_policy = z.objects_without_policy(&labels);
    }
    Ok((report, records))
}

/// The interpenetration probe of `req` for the objects of `labels`.
fn interpenetration_probe(
    req: &StabilityRequest,
    model: &HandModel,
    labels: &[GraspLabel],
) -> anyhow::Result<InterpenetrationProbe> {
    // The cost grows as h⁻³: below 0.25 mm one label takes minutes.
    anyhow::ensure!(
        (0.25..=20.0).contains(&req.penetration_resolution_mm),
        "--penetration-resolution-mm: expected 0.25 to 20 millimetres, got {}",
        req.penetration_resolution_mm
    );
    let h = req.penetration_resolution_mm * 1e-3;
    Ok(InterpenetrationProbe::new(
        hand_solids(req.hand_meshes.as_deref(), model, h)?,
        labels.iter().map(|l| &l.object),
        req.inputs.data.as_deref(),
        h,
    )?)
}

/// FNV-1a over a zoo's objects and their policies' fingerprints (and its shared policy's).
fn zoo_fingerprint(zoo: &Zoo) -> anyhow::Result<String> {
    let mut text = String::new();
    for (id, dir) in &zoo.objects {
        let (p, _) = load_policy(dir)?;
        text += &format!("{id}:{};", ReportSource::policy_fingerprint(&p, None));
    }
    if let Some(dir) = &zoo.shared {
        let (p, _) = load_policy(dir)?;
        text += &format!("shared:{};", ReportSource::policy_fingerprint(&p, None));
    }
    Ok(crate::io::json::fnv1a64(text.as_bytes()))
}

/// The hand's solids for the interpenetration measures: the visual meshes of the MANO URDF
/// `hand_meshes` (checked to be the built-in hand's links), else the collision capsules; voxel
/// size `h` (m).
fn hand_solids(
    hand_meshes: Option<&Path>,
    model: &HandModel,
    h: f64,
) -> anyhow::Result<HandSolids> {
    Ok(match hand_meshes {
        Some(urdf) => {
            let m = crate::sim::urdf::load_urdf(urdf, &crate::sim::urdf::HandAnnotations::mano())?;
            anyhow::ensure!(
                m.links.len() == model.links.len()
                    && m.links
                        .iter()
                        .zip(&model.links)
                        .all(|(x, y)| x.name == y.name),
                "{}: its links differ from the built-in hand's; expected the MANO mean hand",
                urdf.display()
            );
            let dir = urdf.parent().unwrap_or(Path::new("."));
            HandSolids::from_model(&m, HandVolumeSource::Visual, dir, h)?
        }
        None => HandSolids::from_model(model, HandVolumeSource::Collision, Path::new("."), h)?,
    })
}

/// The GT+IK correction of every label against its simulation object; prints the residuals.
fn correct_labels(
    model: &HandModel,
    labels: &[GraspLabel],
    data: Option<&Path>,
    cfg: &TrainConfig,
) -> anyhow::Result<Vec<GraspLabel>> {
    let kin = Kinematics::new(model);
    let geometry = HandGeometry::new(model);
    let limits = model.dof_limits();
    let ik = LabelIkConfig::default();
    let mode = mesh_collision(&cfg.mesh_collision)?;
    let corrected: Vec<(GraspLabel, LabelIkOutcome)> = labels
        .par_iter()
        .map(|l| {
            let shape = object_spec(&l.object, data, mode, cfg.sim.object_inertia)?.shape();
            Ok(correct_label(l, &kin, &geometry, &shape, &limits, &ik))
        })
        .collect::<anyhow::Result<_>>()?;
    let n = corrected.len() as f64;
    let before = corrected.iter().map(|c| c.1.residual_before).sum::<f64>() / n;
    let after = corrected.iter().map(|c| c.1.residual_after).sum::<f64>() / n;
    eprintln!(
        "GT+IK: mean largest gap/penetration of the constrained contact links {:.2} mm → {:.2} mm",
        before * 1e3,
        after * 1e3
    );
    Ok(corrected.into_iter().map(|c| c.0).collect())
}
/// `dgrasp merge`: reads the parts of a sharded evaluation (`eval --shard I/N --json`, in any
/// order), merges them into the unsharded run's report ([`crate::eval::report::merge`]) and
/// writes it to `out`.
pub fn merge_parts(parts: &[PathBuf], out: &Path) -> anyhow::Result<EvalReport> {
    let parts = parts
        .iter()
        .map(|p| Ok((p.clone(), EvalReport::read(p)?)))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let merged = crate::eval::report::merge(&parts)?;
    merged.write(out)?;
    Ok(merged)
}
