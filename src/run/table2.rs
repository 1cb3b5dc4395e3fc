//! The paper's Table 2 (generalisation to unseen objects) for the baselines: the six held-out
//! sets of three DexYCB objects of the paper's supplementary Table 13, each object's figures over
//! its training and test labels together, averaged over the set's objects and then over the six
//! sets (the paper's "average over all test sets"). GT+PD and GT+IK do not learn, so their rows
//! are a regrouping of Table 1's MC rows; the paper's own row needs one policy per set trained
//! without the set's objects.

use crate::eval::grasp_test::GraspTestTotals;
use crate::run::table1::{Method, SplitFigures, Table1Row};
use serde::Serialize;

/// The held-out sets of the paper's supplementary Table 13, as DexYCB catalogue ids (1-based:
/// 3 = 004_sugar_box, 4 = 005_tomato_soup_can, 20 = 052_extra_large_clamp, …). Objects 4 and 20
/// are each in two sets, as in the paper.
pub const HELD_OUT_SETS: [[u32; 3]; 6] = [
    [3, 4, 5],   // 004 sugar box, 005 tomato soup can, 006 mustard bottle
    [21, 9, 20], // 061 foam brick, 010 potted meat can, 052 extra large clamp
    [2, 6, 10],  // 003 cracker box, 007 tuna fish can, 011 banana
    [1, 16, 20], // 002 master chef can, 036 wood block, 052 extra large clamp
    [7, 11, 15], // 008 pudding box, 019 pitcher base, 035 power drill
    [4, 17, 18], // 005 tomato soup can, 037 scissors, 040 large marker
];

/// The paper's Table 2 row of a method: success, SimDist (mm), interpenetration (cm³).
pub fn paper_row(method: Method) -> [f64; 3] {
    match method {
        Method::Pd => [0.30, 13.7, 4.41],
        Method::Ik => [0.38, 11.7, 9.08],
        Method::Ours => [0.56, 9.0, 1.74],
    }
}

/// Figures of one object or the mean of several: success rate, mean SimDist (mm) and mean
/// surface-voxel interpenetration (cm³).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Figures {
    /// Success rate.
    pub success: f64,
    /// Mean SimDist (mm).
    pub sim_dist_mm: f64,
    /// Mean surface-voxel interpenetration at the end of the grasp phase (cm³).
    pub interpenetration_cm3: f64,
}

impl Figures {
    /// The unweighted mean of `items` (the paper averages objects, then sets, not labels).
    fn mean(items: &[Figures]) -> Figures {
        let n = items.len() as f64;
        let avg = |f: fn(&Figures) -> f64| items.iter().map(f).sum::<f64>() / n;
        Figures {
            success: avg(|f| f.success),
            sim_dist_mm: avg(|f| f.sim_dist_mm),
            interpenetration_cm3: avg(|f| f.interpenetration_cm3),
        }
    }
}

/// One object of a set: its training and test labels together.
#[derive(Clone, Debug, Serialize)]
pub struct ObjectFigures {
    /// DexYCB catalogue id.
    pub object: u32,
    /// Labels (training plus test).
    pub n_labels: usize,
    /// The label-weighted figures over both splits.
    pub figures: Figures,
}

/// One held-out set.
#[derive(Clone, Debug, Serialize)]
pub struct SetFigures {
    /// Its objects that have labels.
    pub objects: Vec<ObjectFigures>,
    /// Objects of the set with no label in either split (left out of the mean).
    pub missing: Vec<u32>,
    /// The mean over `objects`.
    pub mean: Figures,
}

/// One row of Table 2.
#[derive(Clone, Debug, Serialize)]
pub struct Table2Row {
    /// The method.
    pub method: Method,
    /// The six sets, in the order of [`HELD_OUT_SETS`].
    pub sets: Vec<SetFigures>,
    /// The mean over the sets.
    pub mean: Figures,
    /// The paper's figures (success, SimDist mm, interpenetration cm³).
    pub paper: [f64; 3],
}

/// The label-weighted figures of `object` over the splits that hold it; `None` when none does.
fn object_figures(object: u32, splits: &[&SplitFigures]) -> Option<ObjectFigures> {
    let parts: Vec<&GraspTestTotals> = splits
        .iter()
        .filter_map(|s| s.per_object.get(&object))
        .filter(|t| t.n_labels > 0)
        .collect();
    let n: usize = parts.iter().map(|t| t.n_labels).sum();
    if n == 0 {
        return None;
    }
    let weighted = |f: fn(&GraspTestTotals) -> f64| {
        parts.iter().map(|t| f(t) * t.n_labels as f64).sum::<f64>() / n as f64
    };
    Some(ObjectFigures {
        object,
        n_labels: n,
        figures: Figures {
            success: weighted(|t| t.success),
            sim_dist_mm: weighted(|t| t.sim_dist_mm),
            interpenetration_cm3: weighted(|t| t.interpenetration_cm3),
        },
    })
}

/// Table 2's row of a Table 1 MC row (its training and test splits regrouped by held-out set);
/// `None` when the row has neither split.
pub fn generalisation(row: &Table1Row) -> Option<Table2Row> {
    let splits: Vec<&SplitFigures> = row.train.iter().chain(row.test.iter()).collect();
    if splits.is_empty() {
        return None;
    }
    let sets: Vec<SetFigures> = HELD_OUT_SETS
        .iter()
        .map(|set| {
            let (mut objects, mut missing) = (Vec::new(), Vec::new());
            for &o in set {
                match object_figures(o, &splits) {
                    Some(f) => objects.push(f),
                    None => missing.push(o),
                }
            }
            let figures: Vec<Figures> = objects.iter().map(|o| o.figures).collect();
            SetFigures {
                mean: Figures::mean(&figures),
                objects,
                missing,
            }
        })
        .collect();
    let means: Vec<Figures> = sets
        .iter()
        .filter(|s| !s.objects.is_empty())
        .map(|s| s.mean)
        .collect();
    Some(Table2Row {
        method: row.method,
        mean: Figures::mean(&means),
        sets,
        paper: paper_row(row.method),
    })
}

/// The JSON of `report table2 --json`: the protocol, the held-out sets and the rows.
pub fn report_json(rows: &[Table2Row]) -> anyhow::Result<serde_json::Value> {
    Ok(serde_json::json!({
        "protocol": crate::eval::grasp_test::PROTOCOL,
        "held_out_sets": HELD_OUT_SETS,
        "rows": serde_json::to_value(rows)?,
    }))
}

/// The rows as a Markdown table beside the paper's figures.
pub fn markdown(rows: &[Table2Row]) -> String {
    let mut out = String::from(
        "| method | success | paper | SimDist mm | paper | interp. cm³ | paper | per set (success) |\n\
         | --- | --- | --- | --- | --- | --- | --- | --- |\n",
    );
    for r in rows {
        let name = match r.method {
            Method::Pd => "GT+PD",
            Method::Ik => "GT+IK",
            Method::Ours => "ours",
        };
        let per_set: Vec<String> = r
            .sets
            .iter()
            .map(|s| format!("{:.2}", s.mean.success))
            .collect();
        out += &format!(
            "| {name} | {:.3} | {:.2} | {:.2} | {:.1} | {:.2} | {:.2} | {} |\n",
            r.mean.success,
            r.paper[0],
            r.mean.sim_dist_mm,
            r.paper[1],
            r.mean.interpenetration_cm3,
            r.paper[2],
            per_set.join(" / "),
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run::table1::Table1Source;
    use std::collections::BTreeMap;

    fn totals(success: f64, sim_dist_mm: f64, n_labels: usize) -> GraspTestTotals {
        GraspTestTotals {
            success,
            sim_dist_mm,
            sim_dist_std_mm: 0.0,
            contact_ratio: 0.0,
            interpenetration_cm3: 2.0,
            intersection_volume_cm3: 0.0,
            label_interpenetration_cm3: 0.0,
            label_intersection_volume_cm3: 0.0,
            n_labels,
        }
    }

    fn split(per_object: &[(u32, GraspTestTotals)]) -> SplitFigures {
        SplitFigures {
            labels: "x".into(),
            total: totals(0.0, 0.0, 0),
            per_object: per_object.iter().cloned().collect::<BTreeMap<_, _>>(),
            objects_without_policy: BTreeMap::new(),
        }
    }

    #[test]
    fn objects_weigh_their_labels_and_sets_weigh_their_objects() {
        // Every object of every set at success 0.5 over 10 labels, except object 3 (set 1):
        // 3 of 4 training labels and 1 of 4 test labels held → 4 / 8 = 0.5 as well, and
        // object 5 (set 1): 8 of 8 training labels, no test labels → 1.0.
        let all: Vec<u32> = (1..=21).collect();
        let mut train: Vec<(u32, GraspTestTotals)> =
            all.iter().map(|&o| (o, totals(0.5, 10.0, 10))).collect();
        train[2] = (3, totals(0.75, 4.0, 4));
        train[4] = (5, totals(1.0, 1.0, 8));
        let mut test: Vec<(u32, GraspTestTotals)> = vec![(3, totals(0.25, 8.0, 4))];
        // Object 18 (set 6) has no labels anywhere.
        train.retain(|(o, _)| *o != 18);
        test.retain(|(o, _)| *o != 18);
        let row = Table1Row {
            source: Table1Source::Mc,
            method: Method::Pd,
            policy: "gt-pd".into(),
            train: Some(split(&train)),
            test: Some(split(&test)),
            paper_success: None,
            note: None,
        };
        let t = generalisation(&row).unwrap();
        let set1 = &t.sets[0];
        assert_eq!(set1.objects[0].object, 3);
        assert_eq!(set1.objects[0].n_labels, 8);
        assert!((set1.objects[0].figures.success - 0.5).abs() < 1e-15);
        assert!((set1.objects[0].figures.sim_dist_mm - 6.0).abs() < 1e-15);
        // Set 1: (0.5 + 0.5 + 1.0) / 3.
        assert!((set1.mean.success - 2.0 / 3.0).abs() < 1e-15);
        // Set 6 without object 18: the mean of its two other objects.
        assert_eq!(t.sets[5].missing, vec![18]);
        assert_eq!(t.sets[5].objects.len(), 2);
        assert!((t.sets[5].mean.success - 0.5).abs() < 1e-15);
        // Over the sets: (2/3 + 5 × 0.5) / 6.
        assert!((t.mean.success - (2.0 / 3.0 + 2.5) / 6.0).abs() < 1e-15);
        assert!((t.mean.interpenetration_cm3 - 2.0).abs() < 1e-15);
        assert_eq!(t.paper, [0.30, 13.7, 4.41]);
        assert!(markdown(&[t]).contains("| GT+PD | 0.528 | 0.30 |"));
    }
}
