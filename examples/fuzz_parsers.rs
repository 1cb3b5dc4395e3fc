//! Fuzzes dgrasp's parsers of untrusted input (`dgrasp::run::fuzz`) with mutations of a
//! corpus of real files and prints one JSON line per parser; panicking inputs are written to
//! `--findings DIR`. Run it under a memory limit so that an allocation bomb ends as an error:
//!
//!     ulimit -v 4000000
//!     cargo run --release --example fuzz_parsers -- --inputs 1000000 --data ../shared/data
//!
//! The default corpus per parser is the repository's assets and, with `--data`, the reference
//! release's small files (see `corpus`).

use clap::Parser as _;
use dgrasp::run::fuzz::{fuzz, Parser};
use std::path::{Path, PathBuf};

#[derive(clap::Parser, Debug)]
struct Args {
    /// Parsers to fuzz (repeatable; default: all with a corpus).
    #[arg(long = "parser", value_enum)]
    parsers: Vec<Parser>,
    /// Inputs per parser.
    #[arg(long, default_value_t = 10_000)]
    inputs: u64,
    /// Seed of the mutations.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// The reference data directory (adds its small files to the corpus).
    #[arg(long)]
    data: Option<PathBuf>,
    /// Corpus files to use instead of the defaults (for one `--parser`).
    #[arg(long)]
    corpus: Vec<PathBuf>,
    /// Directory for panicking inputs (`<parser>_<k>.bin`).
    #[arg(long)]
    findings: Option<PathBuf>,
}

/// The default corpus of `parser`: repository files, and small reference-release files under
/// `data` when given.
fn corpus(parser: Parser, data: Option<&Path>) -> Vec<PathBuf> {
    let repo = |p: &str| PathBuf::from(p);
    let mut files = match parser {
        Parser::Arrays => vec![repo("assets/labels/demo_labels.npz")],
        Parser::HandJson => vec![repo("assets/hands/mano_mean.json")],
        Parser::Config => vec![
            repo("configs/train-grasp.json"),
            repo("assets/pretrained/demo/config.json"),
            repo("assets/pretrained/tomato-soup-can-holding/config.json"),
        ],
        Parser::ConfigSets => vec![
            repo("configs/train-grasp.json"),
            repo("configs/train-grasp-anchored.json"),
        ],
        Parser::MergeParts => vec![
            repo("tests/fuzz_corpus/eval_part_0_of_2.json"),
            repo("tests/fuzz_corpus/eval_part_1_of_2.json"),
        ],
        Parser::Episode => vec![repo("tests/fuzz_corpus/episode_7_frames.npz")],
        _ => Vec::new(),
    };
    if let Some(d) = data {
        let more: &[&str] = match parser {
            Parser::Arrays => &[
                "labels/motion_eval_dict_easy.npz",
                "dgrasp-original/motion_eval_dict_easy.pkl",
                "policies/005_tomatocan_dexycb_success_idxs.npy",
            ],
            Parser::Pickle => &[
                "dgrasp-original/motion_eval_dict_easy.pkl",
                "dgrasp-original/motion_eval_dict_hard.pkl",
            ],
            Parser::Torch => &["policies/005_tomatocan_dexycb.pt"],
            Parser::Urdf => &["mano/mano_mean.urdf"],
            Parser::Obj => &["ycb/003_cracker_box/textured_meshlab.obj"],
            Parser::Stl => &["mano/meshes/ffprox_mean.stl", "mano/meshes/palm_mean.stl"],
            _ => &[],
        };
        files.extend(more.iter().map(|p| d.join(p)).filter(|p| p.exists()));
    }
    files
}

fn main() -> anyhow::Result<()> {
    let a = Args::parse();
    let parsers = if a.parsers.is_empty() {
        Parser::ALL.to_vec()
    } else {
        a.parsers.clone()
    };
    for parser in parsers {
        let files = if a.corpus.is_empty() {
            corpus(parser, a.data.as_deref())
        } else {
            a.corpus.clone()
        };
        if files.is_empty() && !parser.generates_its_inputs() {
            eprintln!("{parser:?}: no corpus (give --data or --corpus), skipped");
            continue;
        }
        let bytes = files
            .iter()
            .map(|f| std::fs::read(f).map_err(|e| anyhow::anyhow!("{}: {e}", f.display())))
            .collect::<anyhow::Result<Vec<_>>>()?;
        let report = fuzz(parser, &bytes, a.inputs, a.seed);
        if let Some(dir) = &a.findings {
            std::fs::create_dir_all(dir)?;
            for (k, input) in report.findings.iter().enumerate() {
                let name = format!(
                    "{}_{k}.bin",
                    serde_json::to_value(parser)?.as_str().unwrap_or("parser")
                );
                std::fs::write(dir.join(name), input)?;
            }
        }
        let mut line = serde_json::to_value(&report)?;
        line["corpus"] = serde_json::json!(files);
        line["seed"] = serde_json::json!(a.seed);
        println!("{line}");
    }
    Ok(())
}
