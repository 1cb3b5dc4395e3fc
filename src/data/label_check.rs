//! `dgrasp labels check`: validates a label file field by field and row by row, and measures the
//! forward-kinematics residual between each label's hand configuration and its stored keypoints.

use crate::data::labels::{LabelSet, LabelSource, NUM_CONTACT_LINKS, NUM_KEYPOINTS};
use crate::data::mesh::TriMesh;
use crate::data::objects::{Catalogue, CollisionKind, MAX_OBJECT_MASS_KG, MIN_OBJECT_MASS_KG};
use crate::io::ArrayFile;
use crate::sim::hand_model::HandModel;
use crate::sim::hand_model::MANO_COORDS;
use crate::sim::kinematics::Kinematics;
use nalgebra::{Isometry3, Vector3};
use std::collections::BTreeMap;
use std::fmt;
use std::path::Path;

/// Largest FK keypoint residual (m) a label may have.
pub const MAX_FK_RESIDUAL_M: f64 = 1e-4;
/// Largest deviation of a quaternion's norm from 1.
pub const QUATERNION_NORM_TOLERANCE: f64 = 1e-3;
/// Slack (rad) on joint limits before a value is reported.
const LIMIT_SLACK: f64 = 1e-6;

/// How bad a finding is: errors fail the check, warnings are reported only.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Severity {
    /// Fails the check.
    Error,
    /// Reported, not fatal (e.g. a joint value outside its limits).
    Warning,
}

/// One problem, naming file, row and field.
#[derive(Clone, Debug, PartialEq)]
pub struct Finding {
    /// Error or warning.
    pub severity: Severity,
    /// The label file.
    pub file: String,
    /// The row (label index in file order), when the problem is in one row.
    pub row: Option<usize>,
    /// The field, with a column index where it applies (e.g. `final_qpos[17]`).
    pub field: String,
    /// What was found and what was expected.
    pub message: String,
}

impl fmt::Display for Finding {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let sev = match self.severity {
            Severity::Error => "error",
            Severity::Warning => "warning",
        };
        match self.row {
            Some(r) => write!(
                f,
                "{sev}: {}: row {r}: {}: {}",
                self.file, self.field, self.message
            ),
            None => write!(f, "{sev}: {}: {}: {}", self.file, self.field, self.message),
        }
    }
}

/// Per-object summary line.
#[derive(Clone, Debug, PartialEq)]
pub struct ObjectSummary {
    /// Catalogue id.
    pub id: u32,
    /// Object name.
    pub name: String,
    /// Number of labels of this object.
    pub labels: usize,
    /// Mass (kg) of the first label of this object.
    pub mass: f64,
    /// Collision kind.
    pub collision: CollisionKind,
    /// Largest FK keypoint residual over this object's labels (m).
    pub max_fk_residual_m: f64,
}

/// The result of checking one file.
#[derive(Clone, Debug, PartialEq)]
pub struct CheckReport {
    /// The file.
    pub file: String,
    /// The schema recognised, if any.
    pub schema: Option<LabelSource>,
    /// Number of labels (rows).
    pub labels: usize,
    /// Per object, ascending id (empty when row errors prevent building labels).
    pub objects: Vec<ObjectSummary>,
    /// Every problem found, one per line.
    pub findings: Vec<Finding>,
}

impl CheckReport {
    /// True when no finding is an error.
    pub fn passed(&self) -> bool {
        self.findings.iter().all(|f| f.severity != Severity::Error)
    }

    /// Number of findings of a severity.
    pub fn count(&self, s: Severity) -> usize {
        self.findings.iter().filter(|f| f.severity == s).count()
    }
}

/// The fields a schema needs, with values per row.
fn schema_fields(schema: LabelSource) -> Vec<(&'static str, usize)> {
    match schema {
        LabelSource::MotionCapture => vec![
            ("final_qpos", MANO_COORDS),
            ("final_ee", NUM_KEYPOINTS * 3),
            ("final_obj_pos", 7),
            ("final_contacts", NUM_CONTACT_LINKS),
            ("qpos_reset", MANO_COORDS),
            ("obj_pose_reset", 7),
            ("obj_w_stacked", 1),
            ("obj_dim_stacked", 3),
            ("obj_type_stacked", 1),
            ("label_object_id", 1),
        ],
        LabelSource::Synthesised => vec![
            ("final_qpos", MANO_COORDS),
            ("final_wpos", NUM_KEYPOINTS * 3),
            ("final_obj", 7),
            ("final_contacts", NUM_CONTACT_LINKS),
            ("obj_w", 1),
            ("obj_dim", 3),
            ("obj_type", 1),
            ("label_object_id", 1),
        ],
    }
}

/// Checks one label file (npz or joblib pickle) whose object ids refer to `catalogue`. Meshes of
/// mesh-kind objects are the catalogue's explicit file or `data_dir/ycb/<name>/…`.
pub fn check_label_file(
    path: &Path,
    data_dir: Option<&Path>,
    hand: &HandModel,
    catalogue: &Catalogue,
) -> CheckReport {
    let file = path.display().to_string();
    let mut report = CheckReport {
        file: file.clone(),
        schema: None,
        labels: 0,
        objects: Vec::new(),
        findings: Vec::new(),
    };
    let arrays = match ArrayFile::read(path) {
        Ok(a) => a,
        Err(e) => {
            report
                .findings
                .push(error(&file, None, &e.field, e.message));
            return report;
        }
    };
    let schema = if arrays.arrays.contains_key("final_ee") {
        LabelSource::MotionCapture
    } else if arrays.arrays.contains_key("final_wpos") {
        LabelSource::Synthesised
    } else {
        report.findings.push(error(
            &file,
            None,
            "archive",
            "not a label file: expected 'final_ee' (DexYCB schema) or 'final_wpos' (synthesised schema)".into(),
        ));
        return report;
    };
    report.schema = Some(schema);
    let n = arrays.arrays.get("final_qpos").map_or(0, |a| a.rows());
    report.labels = n;
    for (field, width) in schema_fields(schema) {
        match arrays.arrays.get(field) {
            None => report
                .findings
                .push(error(&file, None, field, "missing array".into())),
            Some(a) if a.rows() != n || a.row_len() != width || a.data.len() != n * width => {
                report.findings.push(error(
                    &file,
                    None,
                    field,
                    format!("expected shape ({n}, {width}), got {:?}", a.shape),
                ))
            }
            Some(_) => {}
        }
    }
    if !report.passed() {
        return report;
    }
    check_rows(&arrays, schema, n, hand, catalogue, &mut report);
    if !report.passed() {
        return report;
    }
    let set = match LabelSet::from_arrays(&arrays, catalogue) {
        Ok(s) => s,
        Err(e) => {
            report
                .findings
                .push(error(&file, None, &e.field, e.message));
            return report;
        }
    };
    // The loader's own validator (what eval and train-grasp refuse), beyond the row checks:
    // e.g. a wrist out of reach of its object.
    for (row, l) in set.labels.iter().enumerate() {
        if let Err((field, message)) = l.check_simulable() {
            report
                .findings
                .push(error(&file, Some(row), field, message));
        }
    }
    if !report.passed() {
        return report;
    }
    summarise(&set, schema, data_dir, hand, &mut report);
    report
}

fn error(file: &str, row: Option<usize>, field: &str, message: String) -> Finding {
    Finding {
        severity: Severity::Error,
        file: file.to_string(),
        row,
        field: field.to_string(),
        message,
    }
}

fn check_rows(
    arrays: &ArrayFile,
    schema: LabelSource,
    n: usize,
    hand: &HandModel,
    catalogue: &Catalogue,
    report: &mut CheckReport,
) {
    let file = report.file.clone();
    let get = |f: &str| &arrays.arrays[f];
    let (pose_fields, mass_f, type_f, qpos_fields): (&[&str], _, _, &[&str]) = match schema {
        LabelSource::MotionCapture => (
            &["final_obj_pos", "obj_pose_reset"],
            "obj_w_stacked",
            "obj_type_stacked",
            &["final_qpos", "qpos_reset"],
        ),
        LabelSource::Synthesised => (&["final_obj"], "obj_w", "obj_type", &["final_qpos"]),
    };
    let limits = hand.dof_limits();
    // (field, coordinate) → (rows outside, worst row, its value, its excess).
    let mut violations: BTreeMap<(&str, usize), (usize, usize, f64, f64)> = BTreeMap::new();
    for row in 0..n {
        for (field, _) in schema_fields(schema) {
            if let Some(c) = get(field).row(row).iter().position(|v| !v.is_finite()) {
                let v = get(field).row(row)[c];
                report.findings.push(error(
                    &file,
                    Some(row),
                    &format!("{field}[{c}]"),
                    format!("{v} is not finite"),
                ));
            }
        }
        for field in pose_fields {
            let q = &get(field).row(row)[3..7];
            let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
            if (norm - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
                report.findings.push(error(
                    &file,
                    Some(row),
                    &format!("{field}[3..7]"),
                    format!("quaternion norm {norm:.6}, expected 1 (±{QUATERNION_NORM_TOLERANCE})"),
                ));
            }
        }
        let id = get("label_object_id").row(row)[0];
        if id.fract() != 0.0 || id < 1.0 || catalogue.get(id as u32).is_none() {
            report.findings.push(error(
                &file,
                Some(row),
                "label_object_id",
                format!("unknown object id {id}: expected a catalogue id (1..=21 DexYCB, 101..=103 demo)"),
            ));
        }
        let kind = get(type_f).row(row)[0];
        if CollisionKind::from_code(kind as i64).is_none() || kind.fract() != 0.0 {
            report.findings.push(error(
                &file,
                Some(row),
                type_f,
                format!("unknown collision kind {kind}: expected 0 (cylinder), 1 (box), 2 (mesh) or 3 (aligned mesh)"),
            ));
        }
        let mass = get(mass_f).row(row)[0];
        if !(MIN_OBJECT_MASS_KG..=MAX_OBJECT_MASS_KG).contains(&mass) {
            report.findings.push(error(
                &file,
                Some(row),
                mass_f,
                format!("mass {mass} kg: expected {MIN_OBJECT_MASS_KG} to {MAX_OBJECT_MASS_KG} kg"),
            ));
        }
        if let Some(c) = get("final_contacts")
            .row(row)
            .iter()
            .position(|&v| v != 0.0 && v != 1.0)
        {
            report.findings.push(error(
                &file,
                Some(row),
                &format!("final_contacts[{c}]"),
                format!("{} : expected 0 or 1", get("final_contacts").row(row)[c]),
            ));
        }
        // Wrist coordinates are world-frame in a label; only the finger joints have meaningful
        // limits here. Violations are gathered per coordinate (see below).
        for field in qpos_fields {
            for (c, &v) in get(field).row(row).iter().enumerate().skip(6) {
                let [lo, hi] = limits[c];
                let excess = (lo - v).max(v - hi);
                if excess > LIMIT_SLACK {
                    let e = violations.entry((field, c)).or_insert((0, row, v, 0.0));
                    e.0 += 1;
                    if excess > e.3 {
                        (e.1, e.2, e.3) = (row, v, excess);
                    }
                }
            }
        }
    }
    let names = hand.dof_names();
    for ((field, c), (count, row, v, _)) in violations {
        let [lo, hi] = limits[c];
        report.findings.push(Finding {
            severity: Severity::Warning,
            file: file.clone(),
            row: Some(row),
            field: format!("{field}[{c}] ({})", names[c]),
            message: format!(
                "{count} of {n} rows outside the joint limits [{lo:.3}, {hi:.3}], worst {v:.4} rad in this row (reported, not fatal)"
            ),
        });
    }
}

fn summarise(
    set: &LabelSet,
    schema: LabelSource,
    data_dir: Option<&Path>,
    hand: &HandModel,
    report: &mut CheckReport,
) {
    let file = report.file.clone();
    let kin = Kinematics::new(hand);
    let keypoint_field = match schema {
        LabelSource::MotionCapture => "final_ee",
        LabelSource::Synthesised => "final_wpos",
    };
    let mut per_object: BTreeMap<u32, ObjectSummary> = BTreeMap::new();
    for (row, l) in set.labels.iter().enumerate() {
        let kp = kin.keypoints(&Isometry3::identity(), &l.grasp_qpos);
        let residual = kp
            .iter()
            .zip(&l.keypoints_world)
            .map(|(p, q)| (p.coords - Vector3::from(*q)).norm())
            .fold(0.0, f64::max);
        if residual > MAX_FK_RESIDUAL_M {
            report.findings.push(error(
                &file,
                Some(row),
                keypoint_field,
                format!(
                    "forward kinematics of final_qpos is {residual:.3e} m from the stored keypoints, expected ≤ {MAX_FK_RESIDUAL_M:e} m"
                ),
            ));
        }
        let s = per_object.entry(l.object.id).or_insert_with(|| {
            let mut finding = None;
            if let Some(mesh) = l.object.collision.mesh_file() {
                let rel = match &l.object.mesh {
                    Some(p) => p.display().to_string(),
                    None => format!("ycb/{}/{mesh}", l.object.name),
                };
                let path = match (&l.object.mesh, data_dir) {
                    (Some(p), _) => Some(p.clone()),
                    (None, Some(d)) => Some(d.join(&rel)),
                    (None, None) => None,
                };
                let message = match path {
                    None => Some("object needs a mesh but no data directory was given (--data DIR or DGRASP_DATA)".to_string()),
                    Some(p) => TriMesh::read_obj(&p).err().map(|e| format!("{}: {}", e.file, e.message)),
                };
                finding = message.map(|m| error(&file, Some(row), &format!("mesh {rel}"), m));
            }
            if let Some(f) = finding {
                report.findings.push(f);
            }
            ObjectSummary {
                id: l.object.id,
                name: l.object.name.clone(),
                labels: 0,
                mass: l.object.mass,
                collision: l.object.collision,
                max_fk_residual_m: 0.0,
            }
        });
        s.labels += 1;
        s.max_fk_residual_m = s.max_fk_residual_m.max(residual);
    }
    report.objects = per_object.into_values().collect();
}
