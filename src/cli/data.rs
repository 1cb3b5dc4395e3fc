//! `dgrasp data check`: what a data directory holds (label files with their counts, meshes per
//! object, the hand, released policies) and what is missing ([`DataInventory`]).

use crate::data::data_dir::DataInventory;
use std::path::PathBuf;

/// `dgrasp data …`.
#[derive(clap::Subcommand, Debug)]
pub enum DataCommand {
    /// List what the data directory holds and what is missing (either layout: the project's,
    /// or a clone of the reference release).
    Check {
        /// The data directory (default: DGRASP_DATA or ../shared/data).
        #[arg(long)]
        data: Option<PathBuf>,
    },
}

/// Runs a data subcommand.
pub fn run(cmd: DataCommand) -> anyhow::Result<()> {
    let DataCommand::Check { data } = cmd;
    let root = data.or_else(crate::data::default_data_dir).ok_or_else(|| {
        anyhow::anyhow!(
            "no data directory: give --data DIR or DGRASP_DATA (e.g. a clone of christsa/dgrasp)"
        )
    })?;
    let inv = DataInventory::of(&root)?;
    println!("{} ({})", inv.root.display(), inv.layout.name());
    println!("label files:");
    for f in &inv.label_files {
        let what = match (&f.contents, f.motion_targets) {
            (Ok((n, _)), true) => format!("{n} motion targets"),
            (Ok((n, objects)), false) => format!("{n} labels, {objects} objects"),
            (Err(e), _) => format!("does not read: {e}"),
        };
        println!("  {}: {what}", f.path.display());
    }
    let complete = inv
        .meshes
        .iter()
        .filter(|m| m.simulation.is_none_or(|(_, there)| there) && m.full_resolution)
        .count();
    println!(
        "meshes: {complete} of the {} DexYCB objects complete (simulation mesh where needed, and textured_meshlab.obj)",
        inv.meshes.len()
    );
    println!(
        "hand: {}",
        match &inv.hand_urdf {
            Some(p) => format!("{} ({} link meshes)", p.display(), inv.hand_meshes),
            None => "mano_mean.urdf not found".into(),
        }
    );
    println!("released policies: {}", inv.policies.len());
    for p in &inv.policies {
        println!("  {}", p.display());
    }
    let mut missing: Vec<String> = inv
        .missing_label_files
        .iter()
        .map(|n| format!("label file {n}"))
        .collect();
    for m in &inv.meshes {
        if let Some((file, false)) = m.simulation {
            missing.push(format!("{} {}: {file} (its simulation mesh)", m.id, m.name));
        }
        if !m.full_resolution {
            missing.push(format!(
                "{} {}: textured_meshlab.obj (interpenetration, viewing)",
                m.id, m.name
            ));
        }
    }
    if inv.hand_urdf.is_none() {
        missing.push("the MANO URDF (mano_mean.urdf)".into());
    }
    if missing.is_empty() {
        println!("missing: nothing");
    } else {
        println!("missing ({}):", missing.len());
        for m in &missing {
            println!("  {m}");
        }
    }
    Ok(())
}
