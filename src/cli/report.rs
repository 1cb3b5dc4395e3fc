//! `dgrasp report table1`: the paper's Table 1 measured on this machine
//! ([`crate::run::table1`]), printed as Markdown beside the paper's figures, per-object rows in
//! the JSON.

use crate::run::table1::{markdown, table1, Method, Table1Request, Table1Source};
use std::path::PathBuf;

/// `dgrasp report …`.
#[derive(clap::Subcommand, Debug)]
pub enum ReportCommand {
    /// Table 1 (static grasp evaluation): the PD baseline, GT+IK (MC) and our zoo on each label
    /// source's training and test labels under the stability test.
    Table1 {
        /// Reference data directory (default: DGRASP_DATA or ../shared/data).
        #[arg(long)]
        data: Option<PathBuf>,
        /// Label sources, comma-separated: mc (DexYCB), syn (GraspTTA), img (HO3D).
        #[arg(long, value_enum, value_delimiter = ',', default_value = "mc,syn,img")]
        sets: Vec<Table1Source>,
        /// Methods, comma-separated: pd, ik (MC only), ours.
        #[arg(long, value_enum, value_delimiter = ',', default_value = "pd,ik,ours")]
        methods: Vec<Method>,
        /// The directory of the zoos (`dexycb-mc/`, `dexycb-syn/`, `ho3d-img/`).
        #[arg(long, default_value = "assets/pretrained")]
        zoo_root: PathBuf,
        /// Only this object's labels.
        #[arg(long)]
        object: Option<u32>,
        /// Write the rows (per-object figures included) as JSON here.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
    },
}

/// Runs a report subcommand.
pub fn run(cmd: ReportCommand) -> anyhow::Result<()> {
    let ReportCommand::Table1 {
        data,
        sets,
        methods,
        zoo_root,
        object,
        json,
        threads,
    } = cmd;
    let data = data.or_else(crate::data::default_data_dir).ok_or_else(|| {
        anyhow::anyhow!("report table1 needs the reference data: give --data DIR or DGRASP_DATA")
    })?;
    let req = Table1Request {
        data,
        sources: sets,
        methods,
        zoo_root,
        object,
        threads: crate::cli::threads_or_all(threads),
    };
    let started = std::time::Instant::now();
    let rows = table1(&req, &mut |what| {
        eprintln!("[{:>6.0} s] {what}", started.elapsed().as_secs_f64());
    })?;
    print!("{}", markdown(&rows));
    if let Some(path) = json {
        let text = serde_json::to_string_pretty(&serde_json::json!({
            "protocol": crate::eval::grasp_test::PROTOCOL,
            "object": object,
            "rows": rows,
        }))? + "\n";
        crate::io::json::write_atomic(&path, text.as_bytes())?;
        eprintln!("wrote {}", path.display());
    }
    Ok(())
}
