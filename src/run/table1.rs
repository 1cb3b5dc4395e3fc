//! The paper's Table 1 (static grasp evaluation) as one job: for each label source — DexYCB
//! motion capture (MC), GraspTTA (SYN), HO3D ContactOpt (IMG) — the PD baseline, GT+IK (MC),
//! and our per-object policies (a zoo under `assets/pretrained/`), each on the training and the
//! test labels under the stability test, beside the paper's figures.

use crate::data::data_dir::{hand_dir, resolve_label_file};
use crate::eval::grasp_test::GraspTestTotals;
use crate::run::evaluate::{stability_test, EvalInputs, StabilityRequest};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A label source of Table 1.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Table1Source {
    /// DexYCB motion capture (`dexycb_{train,test}_labels`).
    Mc,
    /// GraspTTA synthesised grasps on DexYCB (`dexycb_grasptta_{train,test}`).
    Syn,
    /// HO3D ContactOpt image-based grasps (`contact_opt_{train,test}`).
    Img,
}

impl Table1Source {
    /// The training and test label files by short name.
    pub fn label_files(self) -> (&'static str, &'static str) {
        match self {
            Self::Mc => ("dexycb_train_labels", "dexycb_test_labels"),
            Self::Syn => ("dexycb_grasptta_train", "dexycb_grasptta_test"),
            Self::Img => ("contact_opt_train", "contact_opt_test"),
        }
    }

    /// The zoo directory of our policies for this source (under the zoo root): the label-search
    /// recipe's zoos (`dexycb-mc/`, `dexycb-syn/` and `ho3d-img/` are the PPO zoos of the
    /// reference's recipe).
    pub fn zoo(self) -> &'static str {
        match self {
            Self::Mc => "dexycb-mc-label-search",
            Self::Syn => "dexycb-syn-label-search",
            Self::Img => "ho3d-img-label-search",
        }
    }

    /// The paper's name of the row.
    pub fn title(self) -> &'static str {
        match self {
            Self::Mc => "DexYCB MC",
            Self::Syn => "DexYCB SYN",
            Self::Img => "HO3D IMG",
        }
    }
}

/// A method of Table 1.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// The label held by PD (the paper's GT+PD, Jiang+PD, Grady+PD).
    Pd,
    /// The label corrected by IK, then held by PD (MC only).
    Ik,
    /// Our per-object policies.
    Ours,
}

/// The paper's success rates (train, test) of a method on a source (Table 1; `None`: no such
/// row).
pub fn paper_success(source: Table1Source, method: Method) -> Option<(f64, f64)> {
    match (source, method) {
        (Table1Source::Mc, Method::Pd) => Some((0.31, 0.35)),
        (Table1Source::Mc, Method::Ik) => Some((0.39, 0.50)),
        (Table1Source::Mc, Method::Ours) => Some((0.70, 0.63)),
        (Table1Source::Syn, Method::Pd) => Some((0.25, 0.24)),
        (Table1Source::Syn, Method::Ours) => Some((0.75, 0.73)),
        (Table1Source::Img, Method::Pd) => Some((0.67, 0.60)),
        (Table1Source::Img, Method::Ours) => Some((0.88, 0.81)),
        (_, Method::Ik) => None,
    }
}

/// One split's figures of a row.
#[derive(Clone, Debug, Serialize)]
pub struct SplitFigures {
    /// The label file.
    pub labels: String,
    /// Totals over the evaluated labels.
    pub total: GraspTestTotals,
    /// Totals per object.
    pub per_object: BTreeMap<u32, GraspTestTotals>,
    /// Labels per object without a policy (ours only; not evaluated).
    pub objects_without_policy: BTreeMap<u32, usize>,
}

/// One row of the table.
#[derive(Clone, Debug, Serialize)]
pub struct Table1Row {
    /// The label source.
    pub source: Table1Source,
    /// The method.
    pub method: Method,
    /// What was evaluated (`gt-pd`, `gt-ik` or the zoo's directory).
    pub policy: String,
    /// Training labels.
    pub train: Option<SplitFigures>,
    /// Test labels.
    pub test: Option<SplitFigures>,
    /// The paper's success rates (train, test).
    pub paper_success: Option<(f64, f64)>,
    /// Why a split is missing, if one is.
    pub note: Option<String>,
}

/// What to measure.
#[derive(Clone, Debug)]
pub struct Table1Request {
    /// The reference data directory.
    pub data: PathBuf,
    /// Label sources, in order.
    pub sources: Vec<Table1Source>,
    /// Methods, in order.
    pub methods: Vec<Method>,
    /// The directory holding the zoos (`dexycb-mc-label-search/`, `dexycb-syn-label-search/`,
    /// `ho3d-img-label-search/`).
    pub zoo_root: PathBuf,
    /// Only this object's labels.
    pub object: Option<u32>,
    /// Environment threads.
    pub threads: usize,
}

/// Measures every row of `req`; `progress(row, split)` is told which evaluation starts.
pub fn table1(
    req: &Table1Request,
    progress: &mut dyn FnMut(&str),
) -> anyhow::Result<Vec<Table1Row>> {
    let urdf = hand_dir(&req.data).join("mano_mean.urdf");
    let hand_meshes = urdf.is_file().then_some(urdf);
    let mut rows = Vec::new();
    for &source in &req.sources {
        for &method in &req.methods {
            let Some(paper) = paper_success(source, method) else {
                continue;
            };
            let policy = match method {
                Method::Pd => PathBuf::from("gt-pd"),
                Method::Ik => PathBuf::from("gt-ik"),
                Method::Ours => req.zoo_root.join(source.zoo()),
            };
            let mut row = Table1Row {
                source,
                method,
                policy: policy.display().to_string(),
                train: None,
                test: None,
                paper_success: Some(paper),
                note: None,
            };
            if method == Method::Ours && !policy.is_dir() {
                row.note = Some(format!("no zoo at {}", policy.display()));
                rows.push(row);
                continue;
            }
            let (train, test) = source.label_files();
            for (split, name) in [("train", train), ("test", test)] {
                progress(&format!("{} {method:?} {split}", source.title()));
                let labels = resolve_label_file(Path::new(name), Some(&req.data))?;
                let figures = split_figures(req, &policy, &labels, hand_meshes.as_deref());
                let figures = match figures {
                    Ok(f) => Some(f),
                    Err(e) => {
                        row.note = Some(format!("{split}: {e:#}"));
                        None
                    }
                };
                match split {
                    "train" => row.train = figures,
                    _ => row.test = figures,
                }
            }
            rows.push(row);
        }
    }
    Ok(rows)
}

/// One split of one row: the stability test of `policy` on `labels`.
fn split_figures(
    req: &Table1Request,
    policy: &Path,
    labels: &Path,
    hand_meshes: Option<&Path>,
) -> anyhow::Result<SplitFigures> {
    let request = StabilityRequest {
        inputs: EvalInputs {
            policy: policy.to_path_buf(),
            labels: labels.to_path_buf(),
            data: Some(req.data.clone()),
            object: req.object,
            label: None,
            objects: None,
            sets: Vec::new(),
            threads: req.threads,
            batch: 32,
            shard: None,
        },
        hand_meshes: hand_meshes.map(Path::to_path_buf),
        penetration_resolution_mm: 1.0,
        record: false,
    };
    let (report, _) = stability_test(&request, &mut |_, _, _| {})?;
    Ok(SplitFigures {
        labels: labels.display().to_string(),
        total: report.total,
        per_object: report.per_object,
        objects_without_policy: report.objects_without_policy,
    })
}

/// The JSON of `report table1 --json`: the protocol, the object filter and the rows.
pub fn report_json(object: Option<u32>, rows: &[Table1Row]) -> anyhow::Result<serde_json::Value> {
    Ok(serde_json::json!({
        "protocol": crate::eval::grasp_test::PROTOCOL,
        "object": object,
        "rows": serde_json::to_value(rows)?,
    }))
}

/// The rows as a Markdown table: success, SimDist (std) and interpenetration (the paper's
/// surface-voxel cm³) train / test, beside the paper's success.
pub fn markdown(rows: &[Table1Row]) -> String {
    let mut out = String::from(
        "| labels | method | success train / test | paper | SimDist mm train / test (std) | interp. cm³ train / test | labels train / test |\n\
         | --- | --- | --- | --- | --- | --- | --- |\n",
    );
    let f = |s: &Option<SplitFigures>, g: &dyn Fn(&SplitFigures) -> String| {
        s.as_ref().map_or("–".to_string(), g)
    };
    for r in rows {
        let method = match (r.method, r.source) {
            (Method::Pd, Table1Source::Mc) => "GT+PD",
            (Method::Pd, Table1Source::Syn) => "Jiang+PD (GT+PD)",
            (Method::Pd, Table1Source::Img) => "Grady+PD (GT+PD)",
            (Method::Ik, _) => "GT+IK",
            (Method::Ours, _) => "ours",
        };
        let missing = |s: &Option<SplitFigures>| {
            s.as_ref()
                .map_or(0, |s| s.objects_without_policy.values().sum::<usize>())
        };
        let (mt, ms) = (missing(&r.train), missing(&r.test));
        out += &format!(
            "| {} | {method}{} | {} / {} | {} | {} / {} | {} / {} | {} / {} |\n",
            r.source.title(),
            match (&r.note, mt + ms) {
                (Some(n), _) => format!(" ({n})"),
                (None, 0) => String::new(),
                (None, _) => format!(" ({mt} / {ms} labels without a policy)"),
            },
            f(&r.train, &|s| format!("{:.3}", s.total.success)),
            f(&r.test, &|s| format!("{:.3}", s.total.success)),
            r.paper_success
                .map_or("–".into(), |(a, b)| format!("{a:.2} / {b:.2}")),
            f(&r.train, &|s| format!(
                "{:.2} ({:.2})",
                s.total.sim_dist_mm, s.total.sim_dist_std_mm
            )),
            f(&r.test, &|s| format!(
                "{:.2} ({:.2})",
                s.total.sim_dist_mm, s.total.sim_dist_std_mm
            )),
            f(&r.train, &|s| format!(
                "{:.2}",
                s.total.interpenetration_cm3
            )),
            f(&r.test, &|s| format!("{:.2}", s.total.interpenetration_cm3)),
            f(&r.train, &|s| s.total.n_labels.to_string()),
            f(&r.test, &|s| s.total.n_labels.to_string()),
        );
    }
    out
}
