//! `dgrasp report table1|table2`: the paper's Tables 1 and 2 measured on this machine
//! ([`crate::run::table1`], [`crate::run::table2`]), printed as Markdown beside the paper's
//! figures, per-object rows in the JSON.

use crate::cli::threads::Threads;
use crate::run::table1::{markdown, table1, Method, Table1Request, Table1Row, Table1Source};
use crate::run::table2;
use std::path::{Path, PathBuf};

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
        /// The directory of the zoos (`dexycb-mc-label-search/`, `dexycb-syn-label-search/`,
        /// `ho3d-img-label-search/`).
        #[arg(long, default_value = "assets/pretrained")]
        zoo_root: PathBuf,
        /// Only this object's labels.
        #[arg(long)]
        object: Option<u32>,
        /// Write the rows (per-object figures included) as JSON here.
        #[arg(long)]
        json: Option<PathBuf>,
        #[command(flatten)]
        threads: Threads,
    },
    /// Table 2 (generalisation to unseen objects) for the baselines: the paper's six held-out
    /// sets of three DexYCB objects, each object over its MC training and test labels, averaged
    /// per set and over the sets.
    Table2 {
        /// Reference data directory (default: DGRASP_DATA or ../shared/data).
        #[arg(long)]
        data: Option<PathBuf>,
        /// Methods, comma-separated: pd, ik.
        #[arg(long, value_enum, value_delimiter = ',', default_value = "pd,ik")]
        methods: Vec<Method>,
        /// Write the rows (per-set and per-object figures included) as JSON here.
        #[arg(long)]
        json: Option<PathBuf>,
        #[command(flatten)]
        threads: Threads,
    },
}

/// Runs a report subcommand.
pub fn run(cmd: ReportCommand) -> anyhow::Result<()> {
    match cmd {
        ReportCommand::Table1 {
            data,
            sets,
            methods,
            zoo_root,
            object,
            json,
            threads,
        } => {
            let req = Table1Request {
                data: data_dir(data, "table1")?,
                sources: sets,
                methods,
                zoo_root,
                object,
                threads: threads.count()?,
            };
            let rows = measure(&req)?;
            print!("{}", markdown(&rows));
            write_json(
                json.as_deref(),
                crate::run::table1::report_json(object, &rows)?,
            )
        }
        ReportCommand::Table2 {
            data,
            methods,
            json,
            threads,
        } => {
            anyhow::ensure!(
                !methods.contains(&Method::Ours),
                "--methods: `ours` in Table 2 needs one policy per held-out set trained without \
                 the set's objects, which the zoo does not hold; expected pd and/or ik"
            );
            let req = Table1Request {
                data: data_dir(data, "table2")?,
                sources: vec![Table1Source::Mc],
                methods,
                zoo_root: PathBuf::new(),
                object: None,
                threads: threads.count()?,
            };
            let rows: Vec<table2::Table2Row> = measure(&req)?
                .iter()
                .filter_map(table2::generalisation)
                .collect();
            print!("{}", table2::markdown(&rows));
            write_json(json.as_deref(), table2::report_json(&rows)?)
        }
    }
}

/// `--data`, else DGRASP_DATA or ../shared/data.
fn data_dir(data: Option<PathBuf>, table: &str) -> anyhow::Result<PathBuf> {
    data.or_else(crate::data::default_data_dir).ok_or_else(|| {
        anyhow::anyhow!("report {table} needs the reference data: give --data DIR or DGRASP_DATA")
    })
}

/// Table 1's rows of `req`, with progress on stderr.
fn measure(req: &Table1Request) -> anyhow::Result<Vec<Table1Row>> {
    let started = std::time::Instant::now();
    table1(req, &mut |what| {
        eprintln!("[{:>6.0} s] {what}", started.elapsed().as_secs_f64());
    })
}

/// Writes `value` as pretty JSON to `path`, if given.
fn write_json(path: Option<&Path>, value: serde_json::Value) -> anyhow::Result<()> {
    if let Some(path) = path {
        let text = serde_json::to_string_pretty(&value)? + "\n";
        crate::io::write_atomic(path, text.as_bytes())?;
        eprintln!("wrote {}", path.display());
    }
    Ok(())
}
