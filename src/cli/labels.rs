//! `dgrasp labels …`: inspect and validate label files.

use crate::data::label_check::{check_label_file, CheckReport, Severity};
use crate::data::labels::LabelSource;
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
    }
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
