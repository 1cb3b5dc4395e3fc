//! A structure-aware mutation fuzzer for every parser of untrusted input: npz/npy archives,
//! joblib pickles, `torch.save` zips, URDF, OBJ and STL meshes, hand descriptions and run configs.
//!
//! Inputs are real files (the corpus) mutated by byte flips, interesting values, chunk
//! deletion, duplication and splicing, truncation and, for text, numeric tokens replaced by
//! extreme ones; zip archives are opened and one member is mutated before re-zipping, so the
//! parsers behind the zip layer see mutated content. A parser passes when every input returns
//! (an `Ok` or an error); a panic is a finding. Stack overflows and out-of-memory aborts end the
//! process: run it under a memory limit (`ulimit -v`) and a short seed range to find the input.
//!
//! Four targets build their inputs from structure rather than bytes alone: URDF trees generated
//! whole (chains, forests, cycles, missing links, extreme numbers), run configs with a layer of
//! `--set` overrides on real keys, pairs of sharded evaluation parts to merge, and recorded
//! episodes read, turned into a scene, exported as glTF and drawn.

use crate::data::episode::EpisodeRecord;
use crate::data::mesh::TriMesh;
use crate::data::objects::Catalogue;
use crate::eval::report::{merge, EvalReport};
use crate::io::pickle::{parse_joblib, parse_torch};
use crate::io::ArrayFile;
use crate::rl::torch_import::torch_tensors_from_bytes;
use crate::rng::Xorshift;
use crate::run::config::TrainConfig;
use crate::sim::hand_model::HandModel;
use crate::sim::urdf::{parse_urdf, HandAnnotations};
use crate::view::gltf::episode_glb;
use crate::view::raster::Camera;
use crate::view::render::render_frame;
use crate::view::scene::EpisodeScene;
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
    /// Generated URDF trees (any shape and size, extreme numbers), parsed and validated.
    UrdfTree,
    /// A run config (mutated) with generated `--set KEY=VALUE` overrides on its real keys, then
    /// validated: what `train-grasp --config F --set …` does.
    ConfigSets,
    /// Two evaluation parts (one mutated) merged as `dgrasp merge` merges them.
    MergeParts,
    /// Recorded episodes (npz members mutated) read, made a scene, exported as glTF and drawn.
    Episode,
}

impl Parser {
    /// Every parser.
    pub const ALL: [Parser; 12] = [
        Parser::Arrays,
        Parser::Pickle,
        Parser::Torch,
        Parser::Urdf,
        Parser::Obj,
        Parser::Stl,
        Parser::HandJson,
        Parser::Config,
        Parser::UrdfTree,
        Parser::ConfigSets,
        Parser::MergeParts,
        Parser::Episode,
    ];

    /// Whether the target needs no corpus (it generates its inputs whole).
    pub fn generates_its_inputs(self) -> bool {
        matches!(self, Parser::UrdfTree)
    }

    /// Whether inputs are zip archives whose members are mutated.
    fn zipped(self) -> bool {
        matches!(self, Parser::Torch | Parser::Episode)
    }

    /// Whether inputs are text (numeric tokens are mutated too).
    fn text(self) -> bool {
        matches!(
            self,
            Parser::Urdf
                | Parser::Obj
                | Parser::HandJson
                | Parser::Config
                | Parser::ConfigSets
                | Parser::MergeParts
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
            Parser::UrdfTree => {
                let bare = HandAnnotations {
                    keypoint_joints: Vec::new(),
                    contact_links: Vec::new(),
                };
                parse_urdf(&text(), "fuzz", &bare).is_ok()
            }
            Parser::ConfigSets => config_with_sets(bytes).is_ok(),
            Parser::MergeParts => merge_pair(bytes).is_ok(),
            Parser::Episode => draw_episode(bytes).is_ok(),
        }
    }

    /// One input for this target from `corpus` (a mutation, or a generated input).
    fn input(self, corpus: &[Vec<u8>], rng: &mut Xorshift) -> Vec<u8> {
        let base = |rng: &mut Xorshift| corpus[pick(rng, corpus.len())].clone();
        match self {
            Parser::UrdfTree => urdf_tree(rng),
            Parser::ConfigSets => {
                let base = base(rng);
                let mut out = match pick(rng, 3) {
                    0 => mutate(&base, corpus, true, rng),
                    1 => mutate_json(&base, rng),
                    _ => base,
                };
                out.extend(SETS_MARKER);
                out.extend(generated_sets(corpus, rng).join("\n").bytes());
                out
            }
            Parser::MergeParts => {
                // Mostly two different parts of one split, one of them changed.
                let i = pick(rng, corpus.len());
                let j = if pick(rng, 4) == 0 {
                    i
                } else {
                    (i + 1) % corpus.len()
                };
                let mut out = if pick(rng, 2) == 0 {
                    mutate(&corpus[i], corpus, true, rng)
                } else {
                    mutate_json(&corpus[i], rng)
                };
                out.push(0);
                out.extend(&corpus[j]);
                out
            }
            _ if self.zipped() => {
                let b = base(rng);
                mutate_zip(&b, corpus, self.text(), rng)
            }
            _ => {
                let b = base(rng);
                mutate(&b, corpus, self.text(), rng)
            }
        }
    }
}

/// Separates a config from its `--set` lines in a [`Parser::ConfigSets`] input.
const SETS_MARKER: &[u8] = b"\n\0SETS\n";

/// The config of a [`Parser::ConfigSets`] input with its `--set` lines applied, validated.
fn config_with_sets(bytes: &[u8]) -> anyhow::Result<TrainConfig> {
    let at = bytes
        .windows(SETS_MARKER.len())
        .position(|w| w == SETS_MARKER)
        .unwrap_or(bytes.len());
    let cfg: TrainConfig = serde_json::from_slice(&bytes[..at])?;
    let sets =
        String::from_utf8_lossy(bytes.get(at + SETS_MARKER.len()..).unwrap_or(&[])).into_owned();
    let sets: Vec<&str> = sets.lines().filter(|l| !l.is_empty()).collect();
    let cfg = cfg.with_sets(&sets)?;
    cfg.validate()?;
    Ok(cfg)
}

/// One to four `KEY=VALUE` overrides: a key path of the first corpus config's leaves (or, one
/// time in eight, a made-up one) and an extreme, wrong-typed or structured value.
fn generated_sets(corpus: &[Vec<u8>], rng: &mut Xorshift) -> Vec<String> {
    let mut keys = Vec::new();
    if let Ok(v) = serde_json::from_slice::<serde_json::Value>(&corpus[0]) {
        leaf_keys(&v, String::new(), &mut keys);
    }
    const VALUES: [&str; 16] = [
        "0",
        "-1",
        "1e308",
        "-1e308",
        "NaN",
        "inf",
        "1e-320",
        "18446744073709551616",
        "true",
        "null",
        "\"\"",
        "[]",
        "{}",
        "[1e9,1e9,1e9,1e9]",
        "\"trimesh\"",
        "0.5",
    ];
    (0..1 + pick(rng, 4))
        .map(|_| {
            let key = if keys.is_empty() || pick(rng, 8) == 0 {
                ["sim", "task.reward.nope", "ppo..hidden", "=", "a.b.c.d"][pick(rng, 5)].to_string()
            } else {
                keys[pick(rng, keys.len())].clone()
            };
            format!("{key}={}", VALUES[pick(rng, VALUES.len())])
        })
        .collect()
}

/// A JSON document with one to three of its values changed: a leaf (number, string, flag)
/// replaced by an extreme or wrong-typed value, a key removed, or an array element repeated.
/// Bytes that are not JSON are returned as they are.
fn mutate_json(bytes: &[u8], rng: &mut Xorshift) -> Vec<u8> {
    let Ok(mut v) = serde_json::from_slice::<serde_json::Value>(bytes) else {
        return bytes.to_vec();
    };
    for _ in 0..1 + pick(rng, 3) {
        let mut pointers = Vec::new();
        json_pointers(&v, String::new(), &mut pointers);
        if pointers.is_empty() {
            break;
        }
        let at = pointers[pick(rng, pointers.len())].clone();
        let (parent, key) = at.rsplit_once('/').unwrap_or(("", at.as_str()));
        let what = pick(rng, 4);
        let Some(node) = v.pointer_mut(parent) else {
            continue;
        };
        match (node, what) {
            (serde_json::Value::Object(m), 0) => {
                m.remove(key);
            }
            (serde_json::Value::Array(a), 0) => {
                if let Ok(k) = key.parse::<usize>() {
                    if k < a.len() {
                        let copy = a[k].clone();
                        for _ in 0..1 + pick(rng, 8) {
                            a.insert(k, copy.clone());
                        }
                    }
                }
            }
            (node, _) => {
                const VALUES: [&str; 14] = [
                    "0",
                    "-1",
                    "1",
                    "2",
                    "1e308",
                    "-1e308",
                    "1e-320",
                    "18446744073709551615",
                    "true",
                    "null",
                    "\"\"",
                    "[]",
                    "{}",
                    "\"x\"",
                ];
                let new: serde_json::Value =
                    serde_json::from_str(VALUES[pick(rng, VALUES.len())]).unwrap_or_default();
                match node {
                    serde_json::Value::Object(m) => {
                        m.insert(key.to_string(), new);
                    }
                    serde_json::Value::Array(a) => {
                        if let Some(slot) = key.parse::<usize>().ok().and_then(|k| a.get_mut(k)) {
                            *slot = new;
                        }
                    }
                    _ => {}
                }
            }
        }
    }
    v.to_string().into_bytes()
}

/// JSON pointers (`/a/0/b`) of every value below the root of `v`.
fn json_pointers(v: &serde_json::Value, prefix: String, out: &mut Vec<String>) {
    let children: Vec<(String, &serde_json::Value)> = match v {
        serde_json::Value::Object(m) => m.iter().map(|(k, c)| (k.clone(), c)).collect(),
        serde_json::Value::Array(a) => a
            .iter()
            .enumerate()
            .map(|(k, c)| (k.to_string(), c))
            .collect(),
        _ => return,
    };
    for (k, c) in children {
        let p = format!("{prefix}/{k}");
        out.push(p.clone());
        json_pointers(c, p, out);
    }
}

/// Dotted paths of every leaf (and every object) of `v`.
fn leaf_keys(v: &serde_json::Value, prefix: String, out: &mut Vec<String>) {
    if let serde_json::Value::Object(m) = v {
        for (k, child) in m {
            let key = if prefix.is_empty() {
                k.clone()
            } else {
                format!("{prefix}.{k}")
            };
            out.push(key.clone());
            leaf_keys(child, key, out);
        }
    }
}

/// The two NUL-separated reports of a [`Parser::MergeParts`] input, merged.
fn merge_pair(bytes: &[u8]) -> anyhow::Result<EvalReport> {
    let (a, b) = match bytes.iter().position(|&c| c == 0) {
        Some(i) => (&bytes[..i], &bytes[i + 1..]),
        None => (bytes, &[][..]),
    };
    let parts = [("a.json", a), ("b.json", b)]
        .into_iter()
        .map(|(name, t)| {
            Ok((
                std::path::PathBuf::from(name),
                EvalReport::from_json(&String::from_utf8_lossy(t), name)?,
            ))
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    merge(&parts)
}

/// A recorded episode read from npz `bytes`, built into a scene (primitive objects only: no data
/// directory), exported as glTF and its first and last frames drawn at 32 × 24 pixels.
fn draw_episode(bytes: &[u8]) -> anyhow::Result<usize> {
    static HAND: std::sync::OnceLock<HandModel> = std::sync::OnceLock::new();
    let hand = HAND.get_or_init(HandModel::builtin_mano);
    let record = EpisodeRecord::from_arrays(&ArrayFile::from_bytes(bytes, "fuzz")?)?;
    let scene = EpisodeScene::build(&record, hand, &Catalogue::builtin(), None)?;
    let glb = episode_glb(&scene);
    let camera = Camera::orbit(scene.focus(), 0.55, -1.0, 0.5);
    for f in [0, record.len() - 1] {
        render_frame(&scene, f, &camera, 32, 24);
    }
    Ok(glb.len())
}

/// A URDF of 0 to 2,000 links: joints whose parents are earlier links (a tree), any link (cycles
/// and forests) or missing ones; names that repeat; joint kinds valid and not; origins, axes,
/// limits and shapes with ordinary and extreme numbers; one time in 64 a chain of 1,000 to 1,099
/// links (on both sides of the 1,024-link bound).
fn urdf_tree(rng: &mut Xorshift) -> Vec<u8> {
    const NUMBERS: [&str; 10] = [
        "0", "1", "-1", "0.01", "1e308", "-1e308", "NaN", "inf", "1e-320", "x",
    ];
    let chain = pick(rng, 64) == 0;
    let n = if chain {
        1000 + pick(rng, 100)
    } else {
        pick(rng, 64)
    };
    let num = |rng: &mut Xorshift| {
        if pick(rng, 16) == 0 {
            NUMBERS[pick(rng, NUMBERS.len())].to_string()
        } else {
            format!("{:.3}", rng.uniform() - 0.5)
        }
    };
    let triple = |rng: &mut Xorshift| format!("{} {} {}", num(rng), num(rng), num(rng));
    let odd_num = |rng: &mut Xorshift| {
        if pick(rng, 16) == 0 {
            NUMBERS[pick(rng, NUMBERS.len())].to_string()
        } else {
            format!("{:.3}", 0.01 + rng.uniform() * 0.02)
        }
    };
    let name = |rng: &mut Xorshift, i: usize| {
        if pick(rng, 256) == 0 {
            format!("l{}", pick(rng, n.max(1)))
        } else {
            format!("l{i}")
        }
    };
    let odd = |rng: &mut Xorshift, usual: &str| {
        if pick(rng, 16) == 0 {
            NUMBERS[pick(rng, NUMBERS.len())].to_string()
        } else {
            usual.to_string()
        }
    };
    let mut s = String::from("<robot name=\"fuzz\">\n");
    for i in 0..n {
        let geometry = match pick(rng, 16) {
            0 => format!("<box size=\"{}\"/>", triple(rng)),
            1 => format!("<mesh filename=\"m{i}.stl\" scale=\"{}\"/>", triple(rng)),
            2 => String::new(),
            3..=7 => format!(
                "<cylinder radius=\"{}\" length=\"{}\"/>",
                odd_num(rng),
                odd_num(rng)
            ),
            _ => format!("<sphere radius=\"{}\"/>", odd_num(rng)),
        };
        let link = name(rng, i);
        s += &format!(
            "<link name=\"{link}\"><inertial><mass value=\"{}\"/></inertial><collision><origin xyz=\"{}\" rpy=\"{}\"/><geometry>{geometry}</geometry></collision></link>\n",
            odd(rng, "0.01"),
            triple(rng),
            triple(rng)
        );
    }
    const KINDS: [&str; 7] = [
        "revolute",
        "fixed",
        "prismatic",
        "continuous",
        "floating",
        "planar",
        "bogus",
    ];
    for i in 1..n.max(1) {
        let parent = match (chain, pick(rng, 32)) {
            (true, _) => i - 1,
            (false, 0) => pick(rng, n + 2), // any link, or one that does not exist
            _ => pick(rng, i),
        };
        let child = if pick(rng, 64) == 0 {
            pick(rng, n + 2)
        } else {
            i
        };
        let axis = ["0 0 1", "1 0 0", "0 1 0"][pick(rng, 3)];
        s += &format!(
            "<joint name=\"j{}\" type=\"{}\"><parent link=\"l{parent}\"/><child link=\"l{child}\"/><origin xyz=\"{}\" rpy=\"{}\"/><axis xyz=\"{}\"/><limit lower=\"{}\" upper=\"{}\"/></joint>\n",
            if pick(rng, 64) == 0 { pick(rng, i) } else { i },
            KINDS[if pick(rng, 8) == 0 { pick(rng, KINDS.len()) } else { pick(rng, 3) }],
            triple(rng),
            triple(rng),
            if pick(rng, 16) == 0 { triple(rng) } else { axis.to_string() },
            odd(rng, "-1"),
            odd(rng, "1")
        );
    }
    s += "</robot>\n";
    s.into_bytes()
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
    assert!(
        !corpus.is_empty() || parser.generates_its_inputs(),
        "fuzz needs at least one corpus file"
    );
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
        let input = parser.input(corpus, &mut rng);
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
