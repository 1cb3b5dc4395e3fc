//! `dgrasp labels …`: inspect and validate label files; convert labels to and from MANO
//! parameters ([`crate::data::mano_labels`]).

use crate::data::grasp_synth::INT32_FIELDS;
use crate::data::label_check::{check_label_file, CheckReport, Severity};
use crate::data::labels::LabelSource;
use crate::data::mano_labels::{labels_from_mano, labels_to_mano, ManoOptions};
use crate::data::objects::Catalogue;
use crate::sim::hand_model::HandModel;
use clap::Subcommand;
use std::path::PathBuf;

/// Label-file subcommands.
#[derive(Subcommand, Debug)]
pub enum LabelsCommand {
    /// Validate label files (npz or joblib pickle): shapes, NaN/inf, quaternion norms, object
    /// ids, meshes, joint limits (warned), and the FK residual per object. Exits 1 on any error.
    Check {
        /// Label files.
        #[arg(required = true)]
        files: Vec<PathBuf>,
        /// Reference data directory holding `ycb/<name>/` meshes (default: DGRASP_DATA or
        /// ../shared/data).
        #[arg(long)]
        data: Option<PathBuf>,
        /// A JSON file of extra objects (e.g. arbitrary OBJ meshes) the labels may refer to.
        #[arg(long)]
        objects: Option<PathBuf>,
    },
    /// Labels from MANO parameters: an npz in the GraspXL-style layout (`right_hand.trans`
    /// wrist joint position, `right_hand.rot` and `right_hand.pose` axis-angles in MANO order,
    /// `object.trans`, `object.rot`, `object.id`; optional `right_hand.betas`,
    /// `init_right_hand.*`) → a label file `eval` and `train-grasp` read (keypoints by forward
    /// kinematics, target contacts: links within 1.5 cm of the object).
    FromMano {
        /// The MANO npz.
        file: PathBuf,
        /// The label file to write (npz).
        #[arg(long)]
        out: PathBuf,
        /// The poses are absolute (MANO's `flat_hand_mean=True`); without it give the mean pose
        /// with `--hands-mean`.
        #[arg(long)]
        flat_hand_mean: bool,
        /// MANO's `hands_mean` (45 values, axis-angle, MANO order) as npy, or npz with one array
        /// or a `hands_mean` array; added to every pose (`flat_hand_mean=False`).
        #[arg(long)]
        hands_mean: Option<PathBuf>,
        /// The object of every grasp when the file has no `object.id`.
        #[arg(long)]
        object: Option<u32>,
        /// Take grasps whose `right_hand.betas` are not the mean shape (with a warning; the hand
        /// simulated is the mean shape).
        #[arg(long)]
        accept_shape: bool,
        /// Reference data directory (meshes of mesh objects, for the contacts).
        #[arg(long)]
        data: Option<PathBuf>,
        /// A JSON file of extra objects `object.id` may name (e.g. one's own OBJ meshes, as for
        /// `labels check`); `eval` and `train-grasp` then read the labels with the same
        /// `--objects`.
        #[arg(long)]
        objects: Option<PathBuf>,
    },
    /// Labels → MANO parameters in the layout `from-mano` reads (one row per label).
    ToMano {
        /// The label file (a path or a short name of the data directory).
        file: PathBuf,
        /// The npz to write.
        #[arg(long)]
        out: PathBuf,
        /// Reference data directory (default: DGRASP_DATA or ../shared/data).
        #[arg(long)]
        data: Option<PathBuf>,
    },
}

/// Runs a labels subcommand.
pub fn run(cmd: LabelsCommand) -> anyhow::Result<()> {
    match cmd {
        LabelsCommand::Check {
            files,
            data,
            objects,
        } => {
            let data = data.or_else(crate::data::default_data_dir);
            let catalogue = match objects {
                Some(f) => Catalogue::builtin().with_user_file(&f)?,
                None => Catalogue::builtin(),
            };
            let hand = HandModel::builtin_mano();
            let mut failed = 0;
            for f in &files {
                let f = crate::data::data_dir::resolve_label_file(f, data.as_deref())?;
                let report = check_label_file(&f, data.as_deref(), &hand, &catalogue);
                print_report(&report);
                failed += usize::from(!report.passed());
            }
            if failed > 0 {
                anyhow::bail!("{failed} of {} label files failed the check", files.len());
            }
            Ok(())
        }
        LabelsCommand::FromMano {
            file,
            out,
            flat_hand_mean,
            hands_mean,
            object,
            accept_shape,
            data,
            objects,
        } => {
            let data = data.or_else(crate::data::default_data_dir);
            let hands_mean = match (flat_hand_mean, hands_mean) {
                (true, None) => None,
                (false, Some(f)) => Some(read_hands_mean(&f)?),
                (true, Some(_)) => anyhow::bail!(
                    "--flat-hand-mean and --hands-mean contradict each other: the poses are either absolute or relative to the mean"
                ),
                (false, None) => anyhow::bail!(
                    "the poses are relative to MANO's mean pose unless --flat-hand-mean: give the mean with --hands-mean FILE (MANO's hands_mean, 45 values), or --flat-hand-mean"
                ),
            };
            let mano = crate::io::ArrayFile::read(&file)?;
            let opts = ManoOptions {
                hands_mean,
                object,
                accept_shape,
            };
            let (labels, warnings) = labels_from_mano(
                &mano,
                &file.display().to_string(),
                &opts,
                &crate::run::labels::catalogue(objects.as_deref())?,
                data.as_deref(),
            )?;
            for w in &warnings {
                eprintln!("warning: {w}");
            }
            labels
                .write_npz(&out, &INT32_FIELDS)
                .map_err(|e| anyhow::anyhow!("{}: cannot write: {e}", out.display()))?;
            println!(
                "{}: {} labels from {}",
                out.display(),
                labels.arrays["final_qpos"].shape[0],
                file.display()
            );
            Ok(())
        }
        LabelsCommand::ToMano { file, out, data } => {
            let data = data.or_else(crate::data::default_data_dir);
            let file = crate::data::data_dir::resolve_label_file(&file, data.as_deref())?;
            let labels = crate::run::labels::load_labels(&file, None, None)?;
            labels_to_mano(&labels)
                .write_npz(&out, &[])
                .map_err(|e| anyhow::anyhow!("{}: cannot write: {e}", out.display()))?;
            println!(
                "{}: {} grasps from {}",
                out.display(),
                labels.len(),
                file.display()
            );
            Ok(())
        }
    }
}

/// MANO's mean pose from `path`: an npy, or an npz with one array or a `hands_mean` array; 45
/// finite values.
fn read_hands_mean(path: &std::path::Path) -> anyhow::Result<Vec<f64>> {
    let f = crate::io::ArrayFile::read(path)?;
    let a = match f.arrays.get("hands_mean") {
        Some(a) => a,
        None if f.arrays.len() == 1 => f.arrays.values().next().expect("one array"),
        None => anyhow::bail!(
            "{}: expected one array or a `hands_mean` array, found {}",
            path.display(),
            f.arrays.keys().cloned().collect::<Vec<_>>().join(", ")
        ),
    };
    anyhow::ensure!(
        a.data.len() == 45 && a.data.iter().all(|x| x.is_finite()),
        "{}: the mean pose: expected 45 finite values, got {} values",
        path.display(),
        a.data.len()
    );
    Ok(a.data.clone())
}

fn print_report(r: &CheckReport) {
    let schema = match r.schema {
        Some(LabelSource::MotionCapture) => "DexYCB motion-capture schema",
        Some(LabelSource::Synthesised) => "synthesised schema",
        None => "unknown schema",
    };
    println!(
        "{}: {} labels, {schema}, {} objects",
        r.file,
        r.labels,
        r.objects.len()
    );
    if !r.objects.is_empty() {
        println!(
            "  {:>4}  {:<24} {:>6} {:>8}  {:<12} {:>14}",
            "id", "object", "labels", "mass_kg", "collision", "max_fk_resid_m"
        );
        for o in &r.objects {
            println!(
                "  {:>4}  {:<24} {:>6} {:>8.3}  {:<12} {:>14.3e}",
                o.id,
                o.name,
                o.labels,
                o.mass,
                o.collision.name(),
                o.max_fk_residual_m
            );
        }
    }
    for f in &r.findings {
        println!("{f}");
    }
    println!(
        "{}: {} ({} errors, {} warnings)",
        r.file,
        if r.passed() { "PASS" } else { "FAIL" },
        r.count(Severity::Error),
        r.count(Severity::Warning)
    );
}
