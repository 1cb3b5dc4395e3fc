//! A structure-aware mutation fuzzer for every parser of untrusted input: npz/npy archives,
//! joblib pickles, `torch.save` zips, URDF, OBJ and STL meshes, hand descriptions and run configs.
//!
//! Inputs are real files (the corpus) mutated by byte flips, interesting values, chunk
//! deletion, duplication and splicing, truncation and, for text, numeric tokens replaced by
//! extreme ones; zip archives are opened and one member is mutated before re-zipping, so the
//! parsers behind the zip layer see mutated content. A parser passes when every input returns
//! (an `Ok` or an error); a panic is a finding. Stack overflows and out-of-memory aborts end the
//! process: run it under a memory limit (`ulimit -v`) and a short seed range to find the input.

use crate::data::mesh::TriMesh;
use crate::io::pickle::{parse_joblib, parse_torch};
use crate::io::ArrayFile;
use crate::rl::torch_import::torch_tensors_from_bytes;
use crate::rng::Xorshift;
use crate::run::config::TrainConfig;
use crate::sim::hand_model::HandModel;
use crate::sim::urdf::{parse_urdf, HandAnnotations};
use std::io::{Read, Write};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::time::Instant;

/// A parser of untrusted input.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Parser {
    /// `ArrayFile::from_bytes`: npz archives (npy members) and joblib pickles of arrays.
    Arrays,
    /// The safe pickle reader, joblib and torch subsets.
    Pickle,
    /// `torch.save` zips read into tensors.
    Torch,
    /// URDF hand descriptions.
    Urdf,
    /// OBJ meshes.
    Obj,
    /// STL meshes (binary and ASCII).
    Stl,
    /// JSON hand descriptions.
    HandJson,
    /// Run configs (`config.json`), parsed and validated.
    Config,
}

impl Parser {
    /// Every parser.
    pub const ALL: [Parser; 8] = [
        Parser::Arrays,
        Parser::Pickle,
        Parser::Torch,
        Parser::Urdf,
        Parser::Obj,
        Parser::Stl,
        Parser::HandJson,
        Parser::Config,
    ];

    /// Whether inputs are zip archives whose members are mutated.
    fn zipped(self) -> bool {
        matches!(self, Parser::Torch)
    }

    /// Whether inputs are text (numeric tokens are mutated too).
    fn text(self) -> bool {
        matches!(
            self,
            Parser::Urdf | Parser::Obj | Parser::HandJson | Parser::Config
        )
    }

    /// Runs the parser on `bytes`; `Ok(true)` when it accepted the input, `Ok(false)` when it
    /// returned an error.
    fn run(self, bytes: &[u8]) -> bool {
        let text = || String::from_utf8_lossy(bytes);
        match self {
            Parser::Arrays => ArrayFile::from_bytes(bytes, "fuzz").is_ok(),
            Parser::Pickle => parse_joblib(bytes).is_ok() | parse_torch(bytes).is_ok(),
            Parser::Torch => torch_tensors_from_bytes(bytes.to_vec(), "fuzz").is_ok(),
            Parser::Urdf => parse_urdf(&text(), "fuzz", &HandAnnotations::mano()).is_ok(),
            Parser::Obj => TriMesh::parse_obj(&text(), "fuzz").is_ok(),
            Parser::Stl => TriMesh::parse_stl(bytes, "fuzz").is_ok(),
            Parser::HandJson => HandModel::from_json_str(&text(), "fuzz").is_ok(),
            Parser::Config => serde_json::from_slice::<TrainConfig>(bytes)
                .map_err(anyhow::Error::from)
                .and_then(|c| c.validate())
                .is_ok(),
        }
    }
}

/// What a fuzzing run found.
#[derive(Clone, Debug, serde::Serialize)]
pub struct FuzzReport {
    /// The parser.
    pub parser: Parser,
    /// Inputs tried.
    pub inputs: u64,
    /// Inputs the parser accepted.
    pub accepted: u64,
    /// Inputs it refused with an error.
    pub refused: u64,
    /// Inputs on which it panicked (findings).
    pub panics: u64,
    /// The first panicking inputs (at most [`KEPT_FINDINGS`]).
    #[serde(skip)]
    pub findings: Vec<Vec<u8>>,
    /// Wall-clock seconds.
    pub seconds: f64,
}

/// Panicking inputs kept per run.
pub const KEPT_FINDINGS: usize = 10;

/// Largest mutated input (bytes): larger results are cut to it.
pub const MAX_INPUT_BYTES: usize = 8 << 20;

/// Fuzzes `parser` with `inputs` mutations of the `corpus` files (contents), seeded by `seed`.
/// Panics inside the parser are caught and counted; the panic message is not printed.
pub fn fuzz(parser: Parser, corpus: &[Vec<u8>], inputs: u64, seed: u64) -> FuzzReport {
    assert!(!corpus.is_empty(), "fuzz needs at least one corpus file");
    let mut rng = Xorshift::new(seed);
    let start = Instant::now();
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    let mut report = FuzzReport {
        parser,
        inputs,
        accepted: 0,
        refused: 0,
        panics: 0,
        findings: Vec::new(),
        seconds: 0.0,
    };
    for _ in 0..inputs {
        let base = &corpus[pick(&mut rng, corpus.len())];
        let input = if parser.zipped() {
            mutate_zip(base, corpus, parser.text(), &mut rng)
        } else {
            mutate(base, corpus, parser.text(), &mut rng)
        };
        match catch_unwind(AssertUnwindSafe(|| parser.run(&input))) {
            Ok(true) => report.accepted += 1,
            Ok(false) => report.refused += 1,
            Err(_) => {
                report.panics += 1;
                if report.findings.len() < KEPT_FINDINGS {
                    report.findings.push(input);
                }
            }
        }
    }
    std::panic::set_hook(hook);
    report.seconds = start.elapsed().as_secs_f64();
    report
}

/// Uniform index below `n` (n > 0).
fn pick(rng: &mut Xorshift, n: usize) -> usize {
    ((rng.uniform() * n as f64) as usize).min(n - 1)
}

/// Bytes that often sit on parser boundaries.
const INTERESTING_BYTES: [u8; 8] = [0x00, 0x01, 0x7f, 0x80, 0xff, b'{', b'<', b'\n'];

/// Numeric tokens that often break range checks.
const INTERESTING_NUMBERS: [&str; 10] = [
    "0",
    "-1",
    "1e308",
    "-1e308",
    "NaN",
    "nan",
    "inf",
    "1e-320",
    "4294967296",
    "99999999999999999999",
];

/// One to four mutations of `base`; `others` are splice sources.
fn mutate(base: &[u8], others: &[Vec<u8>], text: bool, rng: &mut Xorshift) -> Vec<u8> {
    let mut out = base.to_vec();
    let rounds = 1 + pick(rng, 4);
    for _ in 0..rounds {
        let kinds = if text { 8 } else { 7 };
        match pick(rng, kinds) {
            0 if !out.is_empty() => {
                let i = pick(rng, out.len());
                out[i] ^= 1 << pick(rng, 8);
            }
            1 if !out.is_empty() => {
                let i = pick(rng, out.len());
                out[i] = INTERESTING_BYTES[pick(rng, INTERESTING_BYTES.len())];
            }
            2 if !out.is_empty() => {
                let i = pick(rng, out.len());
                let n = (1 + pick(rng, 64)).min(out.len() - i);
                out.drain(i..i + n);
            }
            3 if !out.is_empty() => {
                let i = pick(rng, out.len());
                let n = (1 + pick(rng, 256)).min(out.len() - i);
                let chunk = out[i..i + n].to_vec();
                let times = 1 + pick(rng, 16);
                let at = pick(rng, out.len() + 1);
                for _ in 0..times {
                    out.splice(at..at, chunk.iter().copied());
                }
            }
            4 if !out.is_empty() => {
                out.truncate(pick(rng, out.len()));
            }
            5 => {
                let src = &others[pick(rng, others.len())];
                if !src.is_empty() {
                    let i = pick(rng, src.len());
                    let n = (1 + pick(rng, 512)).min(src.len() - i);
                    let at = pick(rng, out.len() + 1);
                    out.splice(at..at, src[i..i + n].iter().copied());
                }
            }
            6 => {
                let at = pick(rng, out.len() + 1);
                let n = 1 + pick(rng, 16);
                let bytes: Vec<u8> = (0..n).map(|_| pick(rng, 256) as u8).collect();
                out.splice(at..at, bytes);
            }
            7 => replace_number(&mut out, rng),
            _ => {}
        }
    }
    out.truncate(MAX_INPUT_BYTES);
    out
}

/// Replaces one numeric token of a text input by an extreme one.
fn replace_number(out: &mut Vec<u8>, rng: &mut Xorshift) {
    if out.is_empty() {
        return;
    }
    let start = pick(rng, out.len());
    let Some(i) = (start..out.len()).find(|&k| out[k].is_ascii_digit()) else {
        return;
    };
    let mut s = i;
    while s > 0 && (out[s - 1].is_ascii_digit() || b".-+eE".contains(&out[s - 1])) {
        s -= 1;
    }
    let mut e = i;
    while e < out.len() && (out[e].is_ascii_digit() || b".-+eE".contains(&out[e])) {
        e += 1;
    }
    let with = INTERESTING_NUMBERS[pick(rng, INTERESTING_NUMBERS.len())];
    out.splice(s..e, with.bytes());
}

/// Opens `base` as a zip, mutates one member (or, one time in eight, the archive bytes
/// themselves) and writes the archive back, stored.
fn mutate_zip(base: &[u8], others: &[Vec<u8>], text: bool, rng: &mut Xorshift) -> Vec<u8> {
    let members = match read_zip_members(base) {
        Some(m) if !m.is_empty() && pick(rng, 8) != 0 => m,
        _ => return mutate(base, others, text, rng),
    };
    let target = pick(rng, members.len());
    let mut w = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let options =
        zip::write::FileOptions::default().compression_method(zip::CompressionMethod::Stored);
    for (k, (name, data)) in members.iter().enumerate() {
        let data = if k == target {
            mutate(data, others, text, rng)
        } else {
            data.clone()
        };
        if w.start_file(name.as_str(), options).is_err() || w.write_all(&data).is_err() {
            return mutate(base, others, text, rng);
        }
    }
    match w.finish() {
        Ok(c) => c.into_inner(),
        Err(_) => mutate(base, others, text, rng),
    }
}

/// The members of a zip (name, bytes), when it reads and is at most [`MAX_INPUT_BYTES`]
/// uncompressed.
fn read_zip_members(bytes: &[u8]) -> Option<Vec<(String, Vec<u8>)>> {
    let mut zip = zip::ZipArchive::new(std::io::Cursor::new(bytes)).ok()?;
    let mut out = Vec::new();
    let mut total = 0usize;
    for i in 0..zip.len() {
        let mut f = zip.by_index(i).ok()?;
        let name = f.name().to_string();
        let mut data = Vec::new();
        f.by_ref()
            .take((MAX_INPUT_BYTES - total) as u64)
            .read_to_end(&mut data)
            .ok()?;
        total += data.len();
        out.push((name, data));
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mutations_are_deterministic_and_change_the_input() {
        let base = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n".to_vec();
        let corpus = vec![base.clone()];
        let run = |seed| {
            let mut rng = Xorshift::new(seed);
            (0..50)
                .map(|_| mutate(&base, &corpus, true, &mut rng))
                .collect::<Vec<_>>()
        };
        assert_eq!(run(3), run(3));
        assert!(run(3).iter().any(|m| *m != base));
    }

    #[test]
    fn every_input_is_counted_once() {
        // The OBJ parser accepts the seed and refuses some mutations of it.
        let corpus = vec![b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n".to_vec()];
        let r = fuzz(Parser::Obj, &corpus, 200, 1);
        assert_eq!(r.accepted + r.refused + r.panics, 200);
        assert!(r.accepted > 0 && r.refused > 0);
    }
}
