//! Evaluation reports: the JSON that `dgrasp eval` writes for the stability test
//! ([`GraspReport`]) and for motion ([`MotionReport`]), and the merge of the parts that sharded
//! evaluations write (`eval --shard I/N`) into exactly the report of the unsharded run: the same
//! per-label records in the same order, totals recomputed from them in that order, so the
//! merged file is byte for byte the unsharded one.

use crate::env::config::MotionController;
use crate::eval::grasp_test::{GraspTestResult, GraspTestTotals, StabilityProtocol};
use crate::eval::motion::{MotionResult, MotionTotals};
use crate::rl::checkpoint::PolicySnapshot;
use crate::shard::Shard;
use crate::sim::config::SimConfig;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// What was evaluated: the policy and label file by name and fingerprint, and the selection.
/// Merging refuses parts whose sources differ.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReportSource {
    /// The `--policy` argument (`gt-pd`, `gt-ik` or a path).
    pub policy: String,
    /// FNV-1a of the policy's parameters (with the learned ψ's when there is one); absent for
    /// the baselines.
    pub policy_fingerprint: Option<String>,
    /// FNV-1a of the label file's bytes.
    pub labels_fingerprint: String,
    /// `--object`, if given.
    pub object: Option<u32>,
    /// `--label`, if given.
    pub label: Option<usize>,
}

impl ReportSource {
    /// FNV-1a of a policy's parameters and observation statistics, and of the learned ψ's when
    /// given (as little-endian bytes).
    pub fn policy_fingerprint(policy: &PolicySnapshot, wrist: Option<&PolicySnapshot>) -> String {
        let mut bytes = Vec::new();
        for p in std::iter::once(policy).chain(wrist) {
            for x in &p.params {
                bytes.extend_from_slice(&x.to_le_bytes());
            }
            for x in p
                .normalizer
                .iter()
                .flat_map(|n| n.mean.iter().chain(&n.var))
            {
                bytes.extend_from_slice(&x.to_le_bytes());
            }
        }
        crate::io::json::fnv1a64(&bytes)
    }
}

/// The shard a partial report covers.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ShardPart {
    /// The shard.
    #[serde(flatten)]
    pub shard: Shard,
    /// Labels in the unsharded selection (the shard's labels are
    /// [`Shard::select`] of this many).
    pub selected_labels: usize,
}

/// The stability-test report (`eval --task grasp --json`).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct GraspReport {
    /// The stability-test protocol's name and version
    /// ([`PROTOCOL`](crate::eval::grasp_test::PROTOCOL)).
    pub protocol: String,
    /// Its schedule.
    pub schedule: StabilityProtocol,
    /// Seconds of hold the score covers after the table is lowered: the scored observations
    /// ([`StabilityProtocol::scored_observations`]) × the control step; 3.84 s under the
    /// reference's schedule. A success figure means "held this long" (NaN in reports written
    /// before it was recorded).
    #[serde(
        default = "not_recorded",
        deserialize_with = "crate::io::json::f64_or_nan"
    )]
    pub scored_seconds: f64,
    /// The simulator settings the episodes ran with (the policy's, with any `--set`).
    pub sim: SimConfig,
    /// The label file, as given.
    pub labels: String,
    /// Policy and labels by fingerprint, and the selection.
    pub source: ReportSource,
    /// The shard, for a partial report.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shard: Option<ShardPart>,
    /// Evaluating a zoo: labels per object that has no policy in it (not evaluated).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub objects_without_policy: BTreeMap<u32, usize>,
    /// Totals over all labels.
    pub total: GraspTestTotals,
    /// Totals per object id.
    pub per_object: BTreeMap<u32, GraspTestTotals>,
    /// Indices (in the label file) of the labels that held.
    pub successful_labels: Vec<usize>,
    /// One record per label, in the order of the label file.
    pub per_label: Vec<GraspTestResult>,
}

impl GraspReport {
    /// The report of `results` (one per label, in selection order).
    pub fn new(
        results: Vec<GraspTestResult>,
        protocol: &str,
        schedule: StabilityProtocol,
        sim: SimConfig,
        labels: &Path,
        source: ReportSource,
        shard: Option<ShardPart>,
    ) -> Self {
        let mut by_object: BTreeMap<u32, Vec<GraspTestResult>> = BTreeMap::new();
        for r in &results {
            by_object.entry(r.object).or_default().push(r.clone());
        }
        Self {
            protocol: protocol.into(),
            scored_seconds: schedule.scored_observations() as f64 * sim.control_dt(),
            schedule,
            sim,
            labels: labels.display().to_string(),
            source,
            shard,
            objects_without_policy: BTreeMap::new(),
            total: GraspTestTotals::of(&results),
            per_object: by_object
                .iter()
                .map(|(k, v)| (*k, GraspTestTotals::of(v)))
                .collect(),
            successful_labels: results
                .iter()
                .filter(|r| r.success)
                .map(|r| r.label)
                .collect(),
            per_label: results,
        }
    }
}

/// A figure a report written before it existed does not hold.
fn not_recorded() -> f64 {
    f64::NAN
}

/// The motion report (`eval --task motion --json`).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct MotionReport {
    /// The label file, as given.
    pub labels: String,
    /// The motion-target file.
    pub targets: String,
    /// Motion targets per label.
    pub targets_per_label: usize,
    /// Control steps of the grasp phase.
    pub grasp_steps: usize,
    /// Control steps of the motion phase.
    pub motion_steps: usize,
    /// Fingers frozen by PD in the motion phase.
    pub static_grasp: bool,
    /// What moved the wrist.
    pub controller: MotionController,
    /// The simulator settings the episodes ran with.
    pub sim: SimConfig,
    /// Policy and labels by fingerprint, and the selection.
    pub source: ReportSource,
    /// The shard, for a partial report.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shard: Option<ShardPart>,
    /// Totals over all episodes.
    pub total: MotionTotals,
    /// Totals per object id.
    pub per_object: BTreeMap<u32, MotionTotals>,
    /// One record per (label, target) episode: labels in file order, each label's targets in
    /// order.
    pub per_episode: Vec<MotionResult>,
}

impl MotionReport {
    /// Replaces the episodes and recomputes the totals from them.
    pub fn with_episodes(mut self, episodes: Vec<MotionResult>) -> Self {
        let mut by_object: BTreeMap<u32, Vec<MotionResult>> = BTreeMap::new();
        for r in &episodes {
            by_object.entry(r.object).or_default().push(r.clone());
        }
        self.total = MotionTotals::of(&episodes);
        self.per_object = by_object
            .iter()
            .map(|(k, v)| (*k, MotionTotals::of(v)))
            .collect();
        self.per_episode = episodes;
        self
    }
}

impl GraspReport {
    /// The per-object table `eval` prints: labels, success, SimDist (mm, with its spread),
    /// contact ratio, interpenetration (cm³, surface voxels) and intersection volume (cm³).
    pub fn table(&self) -> String {
        let mut out = format!(
            "{:>8} {:>7} {:>9} {:>18} {:>14} {:>11} {:>10}\n",
            "object",
            "labels",
            "success",
            "SimDist mm (std)",
            "contact ratio",
            "penetr cm3",
            "vol cm3"
        );
        let row = |name: String, t: &GraspTestTotals| {
            format!(
                "{name:>8} {:>7} {:>9.3} {:>10.2} ({:>5.2}) {:>14.3} {:>11.2} {:>10.2}\n",
                t.n_labels,
                t.success,
                t.sim_dist_mm,
                t.sim_dist_std_mm,
                t.contact_ratio,
                t.interpenetration_cm3,
                t.intersection_volume_cm3
            )
        };
        for (id, t) in &self.per_object {
            out += &row(id.to_string(), t);
        }
        for (id, n) in &self.objects_without_policy {
            out += &format!("{id:>8} {n:>7} {:>9}\n", "no policy");
        }
        out += &row("total".into(), &self.total);
        out += &format!(
            "held = no slip in {} observations after the table is lowered: {:.2} s of hold\n",
            self.schedule.scored_observations(),
            self.scored_seconds
        );
        // The reference's schedule scores 3.84 s (133 observations of 28.86 ms); a shorter
        // hold is a different test, whose success is not the paper's.
        if self.scored_seconds < REFERENCE_SCORED_SECONDS - 0.01 {
            out += &format!(
                "note: {:.2} s of hold is not the reference's {REFERENCE_SCORED_SECONDS} s \
                 (task.trail_steps, sim.dt × sim.substeps): these successes are not comparable \
                 with the paper's\n",
                self.scored_seconds
            );
        }
        out
    }

    /// The first label that held, in label order: its index in the file and its object.
    pub fn first_held(&self) -> Option<(usize, u32)> {
        self.per_label
            .iter()
            .find(|r| r.success)
            .map(|r| (r.label, r.object))
    }

    /// Writes the report as `eval --json` does.
    pub fn write(self, path: &Path) -> anyhow::Result<()> {
        EvalReport::Grasp(self).write(path)
    }
}

impl MotionReport {
    /// The per-object table `eval --task motion` prints: episodes, success, MPE (m), geodesic
    /// error (rad).
    pub fn table(&self) -> String {
        let mut out = format!(
            "{:>8} {:>9} {:>9} {:>9} {:>14}\n",
            "object", "episodes", "success", "MPE m", "geodesic rad"
        );
        let row = |name: &str, t: &MotionTotals| {
            format!(
                "{name:>8} {:>9} {:>9.3} {:>9.4} {:>14.4}\n",
                t.n_episodes, t.success, t.mpe_m, t.geodesic_rad
            )
        };
        for (id, t) in &self.per_object {
            out += &row(&id.to_string(), t);
        }
        out + &row("total", &self.total)
    }

    /// Writes the report as `eval --json` does.
    pub fn write(self, path: &Path) -> anyhow::Result<()> {
        EvalReport::Motion(self).write(path)
    }
}

/// A report of either task, as `dgrasp eval --json` wrote it.
#[derive(Clone, Debug)]
pub enum EvalReport {
    /// The stability test.
    Grasp(GraspReport),
    /// Motion synthesis.
    Motion(MotionReport),
}

/// Seconds of hold the reference's stability test scores (`runner.py`: 133 observations of
/// 13 × 2.22 ms after the table is lowered).
pub const REFERENCE_SCORED_SECONDS: f64 = 3.84;

impl EvalReport {
    /// Reads a report written by `eval --json`; errors name the file.
    pub fn read(path: &Path) -> anyhow::Result<Self> {
        let text = crate::io::input::read_input_text(path, crate::io::input::MAX_TEXT_BYTES)
            .map_err(|e| anyhow::anyhow!("{}: cannot read: {e}", path.display()))?;
        Self::from_json(&text, &path.display().to_string())
    }

    /// The report in the JSON `text` (named `name` in errors).
    pub fn from_json(text: &str, name: &str) -> anyhow::Result<Self> {
        let value: serde_json::Value =
            serde_json::from_str(text).map_err(|e| anyhow::anyhow!("{name}: not JSON: {e}"))?;
        let invalid = |e: serde_json::Error| {
            anyhow::anyhow!("{name}: not an evaluation report of dgrasp eval: {e}")
        };
        if value.get("per_label").is_some() {
            Ok(Self::Grasp(serde_json::from_value(value).map_err(invalid)?))
        } else if value.get("per_episode").is_some() {
            Ok(Self::Motion(
                serde_json::from_value(value).map_err(invalid)?,
            ))
        } else {
            anyhow::bail!(
                "{name}: not an evaluation report of dgrasp eval (neither `per_label` nor `per_episode`)"
            )
        }
    }

    /// Writes the report as pretty JSON, atomically.
    pub fn write(&self, path: &Path) -> anyhow::Result<()> {
        let text = match self {
            Self::Grasp(r) => serde_json::to_string_pretty(r)?,
            Self::Motion(r) => serde_json::to_string_pretty(r)?,
        };
        crate::io::write_atomic(path, (text + "\n").as_bytes())
    }

    /// Its size and success: `(labels or episodes, success, "labels" or "episodes")`.
    pub fn summary(&self) -> (usize, f64, &'static str) {
        match self {
            Self::Grasp(r) => (r.total.n_labels, r.total.success, "labels"),
            Self::Motion(r) => (r.total.n_episodes, r.total.success, "episodes"),
        }
    }

    fn shard(&self) -> Option<&ShardPart> {
        match self {
            Self::Grasp(r) => r.shard.as_ref(),
            Self::Motion(r) => r.shard.as_ref(),
        }
    }

    /// Everything but the shard and the results, as JSON: what all parts of one evaluation
    /// share.
    fn head(&self) -> serde_json::Value {
        let (value, results) = match self {
            Self::Grasp(r) => (serde_json::to_value(r), "per_label"),
            Self::Motion(r) => (serde_json::to_value(r), "per_episode"),
        };
        let mut value = value.unwrap_or_default();
        if let Some(m) = value.as_object_mut() {
            for key in [
                "shard",
                "objects_without_policy",
                "total",
                "per_object",
                "successful_labels",
                results,
            ] {
                m.remove(key);
            }
        }
        value
    }
}

/// Merges the parts of one sharded evaluation (`eval --shard i/N`, each shard once) into the
/// report the unsharded run writes. Refused: a part without a shard, parts of different tasks,
/// policies, label files, selections, protocols or settings (the differing key is named), shards
/// of different splits, a shard given twice, and missing shards (named).
pub fn merge(parts: &[(PathBuf, EvalReport)]) -> anyhow::Result<EvalReport> {
    let (first_path, first) = parts
        .first()
        .ok_or_else(|| anyhow::anyhow!("merge: no parts given"))?;
    let head = first.head();
    let mut shards = Vec::new();
    for (path, part) in parts {
        let shard = part.shard().ok_or_else(|| {
            anyhow::anyhow!(
                "{}: not a shard's part (no `shard`; write parts with eval --shard I/N)",
                path.display()
            )
        })?;
        if std::mem::discriminant(part) != std::mem::discriminant(first) {
            anyhow::bail!(
                "{} and {}: one is a grasp and the other a motion evaluation",
                first_path.display(),
                path.display()
            );
        }
        if let Some(key) = crate::io::json::differing_key(&head, &part.head()) {
            anyhow::bail!(
                "{} and {}: parts of different evaluations (`{key}` differs)",
                first_path.display(),
                path.display()
            );
        }
        shards.push((path.as_path(), shard));
    }
    check_shards(&shards)?;
    Ok(match first {
        EvalReport::Grasp(r) => {
            let results: Vec<&[GraspTestResult]> = parts
                .iter()
                .map(|(_, p)| match p {
                    EvalReport::Grasp(g) => g.per_label.as_slice(),
                    EvalReport::Motion(_) => &[],
                })
                .collect();
            let merged = in_label_order(&results, |r| r.label);
            let mut report = GraspReport::new(
                merged,
                &r.protocol,
                r.schedule,
                r.sim.clone(),
                Path::new(&r.labels),
                r.source.clone(),
                None,
            );
            for (_, p) in parts {
                if let EvalReport::Grasp(g) = p {
                    for (id, n) in &g.objects_without_policy {
                        *report.objects_without_policy.entry(*id).or_insert(0) += n;
                    }
                }
            }
            EvalReport::Grasp(report)
        }
        EvalReport::Motion(r) => {
            let results: Vec<&[MotionResult]> = parts
                .iter()
                .map(|(_, p)| match p {
                    EvalReport::Motion(m) => m.per_episode.as_slice(),
                    EvalReport::Grasp(_) => &[],
                })
                .collect();
            let merged = in_label_order(&results, |r| r.label);
            let mut m = r.clone().with_episodes(merged);
            m.shard = None;
            EvalReport::Motion(m)
        }
    })
}

/// Checks that the shards are one split (same count, order and selection), each index once and
/// none missing.
fn check_shards(shards: &[(&Path, &ShardPart)]) -> anyhow::Result<()> {
    let (first_path, first) = shards[0];
    let mut owner: BTreeMap<usize, usize> = BTreeMap::new();
    for (k, (path, s)) in shards.iter().enumerate() {
        anyhow::ensure!(
            s.shard.count >= 1 && s.shard.index < s.shard.count,
            "{}: `shard` is {}/{}: expected an index below a count of at least 1",
            path.display(),
            s.shard.index,
            s.shard.count
        );
        anyhow::ensure!(
            s.shard.count == first.shard.count
                && s.shard.order == first.shard.order
                && s.selected_labels == first.selected_labels,
            "{} is shard {}/{} ({}) of {} labels, {} shard {}/{} ({}) of {}: parts of different splits",
            path.display(),
            s.shard.index,
            s.shard.count,
            s.shard.order.name(),
            s.selected_labels,
            first_path.display(),
            first.shard.index,
            first.shard.count,
            first.shard.order.name(),
            first.selected_labels
        );
        if let Some(&j) = owner.get(&s.shard.index) {
            anyhow::bail!(
                "{} and {}: both are shard {}/{}",
                shards[j].0.display(),
                path.display(),
                s.shard.index,
                s.shard.count
            );
        }
        owner.insert(s.shard.index, k);
    }
    // Every shard index below the count is present once: with as many parts as shards, none is
    // missing (the count may be far beyond what could be listed, so count before listing).
    let count = first.shard.count;
    let absent = count - owner.len();
    if absent > 0 {
        let missing: Vec<String> = (0..count)
            .filter(|i| !owner.contains_key(i))
            .take(8)
            .map(|i| format!("{i}/{count}"))
            .collect();
        let more = absent - missing.len();
        anyhow::bail!(
            "merge: missing shard{} {}{} of {} (run eval --shard for {}, then merge all the parts)",
            if absent == 1 { "" } else { "s" },
            missing.join(", "),
            if more > 0 {
                format!(" and {more} more")
            } else {
                String::new()
            },
            count,
            if absent == 1 { "it" } else { "them" }
        );
    }
    Ok(())
}

/// The parts' records in the unsharded order: the unsharded run lists labels in the order of
/// the label file (ascending index), each label's targets in order, so a stable sort of all
/// parts' records by label index restores it.
fn in_label_order<T: Clone>(results: &[&[T]], label: impl Fn(&T) -> usize) -> Vec<T> {
    let mut merged: Vec<T> = results.iter().flat_map(|r| r.iter().cloned()).collect();
    merged.sort_by_key(|r| label(r));
    merged
}
