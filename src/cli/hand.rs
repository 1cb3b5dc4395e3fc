//! `dgrasp hand …`: hand descriptions.

use crate::sim::hand_model::HandModel;
use crate::sim::urdf::{load_urdf, HandAnnotations};
use anyhow::Context;
use clap::Subcommand;
use std::path::PathBuf;

/// Hand description subcommands.
#[derive(Subcommand, Debug)]
pub enum HandCommand {
    /// Read a URDF (MANO keypoint/contact-link convention) and write it in the project's JSON format.
    ImportUrdf {
        /// The URDF file.
        urdf: PathBuf,
        /// Output JSON file.
        #[arg(long)]
        out: PathBuf,
        /// Drop visual meshes (they reference files next to the URDF).
        #[arg(long)]
        drop_visuals: bool,
    },
    /// Print a summary of a hand description (built-in when no file is given).
    Show {
        /// A URDF or JSON description.
        file: Option<PathBuf>,
    },
}

/// Loads a hand from a `.urdf` (MANO annotations) or `.json` file.
pub fn load_hand(path: &std::path::Path) -> anyhow::Result<HandModel> {
    let is_urdf = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("urdf"));
    if is_urdf {
        Ok(load_urdf(path, &HandAnnotations::mano())?)
    } else {
        Ok(HandModel::from_json_file(path)?)
    }
}

/// Runs a hand subcommand.
pub fn run(cmd: HandCommand) -> anyhow::Result<()> {
    match cmd {
        HandCommand::ImportUrdf {
            urdf,
            out,
            drop_visuals,
        } => {
            let mut model = load_urdf(&urdf, &HandAnnotations::mano())?;
            if drop_visuals {
                for l in &mut model.links {
                    l.visuals.clear();
                }
            }
            let json = serde_json::to_string_pretty(&model)?;
            std::fs::write(&out, json + "\n")
                .with_context(|| format!("writing {}", out.display()))?;
            println!(
                "wrote {} ({} links, {} joints, {} coordinates)",
                out.display(),
                model.links.len(),
                model.joints.len(),
                model.num_dofs()
            );
            Ok(())
        }
        HandCommand::Show { file } => {
            let model = match file {
                Some(f) => load_hand(&f)?,
                None => HandModel::builtin_mano(),
            };
            let mass: f64 = model
                .links
                .iter()
                .filter_map(|l| l.inertial.map(|i| i.mass))
                .sum();
            let ncol: usize = model.links.iter().map(|l| l.collisions.len()).sum();
            println!("hand '{}': {} links, {} joints, {} coordinates, {ncol} collision shapes, mass {mass:.4} kg", model.name, model.links.len(), model.joints.len(), model.num_dofs());
            println!("coordinates:");
            for (i, j) in model.dof_joints().iter().enumerate() {
                let jt = &model.joints[*j];
                println!(
                    "  {i:2} {:10} {:?} limits [{:+.3}, {:+.3}]",
                    jt.name, jt.kind, jt.limits[0], jt.limits[1]
                );
            }
            println!(
                "keypoints: {}",
                model
                    .keypoints
                    .iter()
                    .map(|k| k.name.as_str())
                    .collect::<Vec<_>>()
                    .join(" ")
            );
            println!(
                "contact links: {}",
                model
                    .contact_links
                    .iter()
                    .map(|k| k.name.as_str())
                    .collect::<Vec<_>>()
                    .join(" ")
            );
            Ok(())
        }
    }
}
