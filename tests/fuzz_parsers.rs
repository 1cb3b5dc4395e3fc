//! A short deterministic fuzzing run of every parser of untrusted input: no mutation of the
//! repository's files (and, when present, the reference data's small files) may panic. The long
//! run is `examples/fuzz_parsers.rs`; its figures are in `docs/RESULTS.md`.

mod common;
use dgrasp::run::fuzz::{fuzz, Parser};
use std::path::PathBuf;

/// Inputs per parser in this short run.
const INPUTS: u64 = 3_000;

/// Corpus files of `parser` that exist here: the repository's, then the reference data's.
fn corpus(parser: Parser) -> Vec<Vec<u8>> {
    let data = common::data_dir("fuzz_parsers: the reference files of the corpus");
    let mut files: Vec<PathBuf> = match parser {
        Parser::Arrays => vec!["assets/labels/demo_labels.npz".into()],
        Parser::HandJson => vec!["assets/hands/mano_mean.json".into()],
        Parser::Config => vec![
            "configs/train-grasp.json".into(),
            "assets/pretrained/demo/config.json".into(),
        ],
        Parser::ConfigSets => vec![
            "configs/train-grasp.json".into(),
            "configs/train-grasp-anchored.json".into(),
            "configs/train-grasp-label-search.json".into(),
        ],
        Parser::MergeParts => vec![
            "tests/fuzz_corpus/eval_part_0_of_2.json".into(),
            "tests/fuzz_corpus/eval_part_1_of_2.json".into(),
        ],
        Parser::Episode => vec!["tests/fuzz_corpus/episode_7_frames.npz".into()],
        _ => Vec::new(),
    };
    if let Some(d) = &data {
        let more: &[&str] = match parser {
            Parser::Arrays => &["dgrasp-original/motion_eval_dict_easy.pkl"],
            Parser::Pickle => &["dgrasp-original/motion_eval_dict_easy.pkl"],
            Parser::Torch => &["policies/005_tomatocan_dexycb.pt"],
            Parser::Urdf => &["mano/mano_mean.urdf"],
            Parser::Obj => &["ycb/003_cracker_box/textured_meshlab.obj"],
            Parser::Stl => &["mano/meshes/palm_mean.stl"],
            _ => &[],
        };
        files.extend(more.iter().map(|p| d.join(p)));
    }
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    files
        .iter()
        .map(|f| std::fs::read(root.join(f)).unwrap_or_else(|e| panic!("{}: {e}", f.display())))
        .collect()
}

#[test]
fn no_mutated_input_makes_a_parser_panic() {
    for parser in Parser::ALL {
        let corpus = corpus(parser);
        if corpus.is_empty() && !parser.generates_its_inputs() {
            eprintln!("SKIP {parser:?}: its corpus needs the reference data");
            continue;
        }
        let inputs = match parser {
            Parser::Torch | Parser::Episode => 300,
            _ => INPUTS,
        };
        let r = fuzz(parser, &corpus, inputs, 7);
        assert_eq!(
            r.panics, 0,
            "{parser:?}: {} of {inputs} inputs panicked",
            r.panics
        );
        assert_eq!(r.accepted + r.refused, inputs);
    }
}
