//! Every bad input of the reliability issue, as a user would meet it through the binary: each
//! exits 1 with one `error:` line that names the option, key, file or field. (Resume's
//! behaviour is in `tests/grasp_task.rs`; the readers' limits also have unit tests beside the
//! readers; the fuzzing in `tests/fuzz_parsers.rs`.)

mod cli_run;
use cli_run::{dgrasp, dgrasp_ok};
use std::path::Path;

/// Runs `dgrasp args`, asserts exit 1 and a single `error:` line containing every `needles`.
fn refused(args: &[&str], needles: &[&str]) {
    let o = dgrasp(args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{args:?}: {err}");
    let errors: Vec<&str> = err.lines().filter(|l| l.starts_with("error:")).collect();
    assert_eq!(errors.len(), 1, "{args:?}: expected one error line:\n{err}");
    for n in needles {
        assert!(
            errors[0].contains(n),
            "{args:?}: `{n}` not in {:?}",
            errors[0]
        );
    }
}

#[test]
fn physics_and_counts_out_of_range_are_refused_before_anything_runs() {
    fn eval(set: &str) -> Vec<&str> {
        vec!["eval", "--policy", "gt-pd", "--object", "101", "--set", set]
    }
    refused(&eval("sim.dt=-1"), &["sim.dt"]);
    refused(&eval("sim.dt=0"), &["sim.dt"]);
    refused(&eval("sim.substeps=0"), &["sim.substeps"]);
    refused(&eval("sim.friction=-0.5"), &["sim.friction"]);
    refused(&eval("sim.gains.kp_translation=-1"), &["kp_translation"]);
    refused(&eval("sim.dtt=0.002"), &["dtt"]);
    // Without gravity the stability test passes every grasp.
    refused(&eval("sim.gravity=0"), &["sim.gravity"]);
    refused(&eval("sim.gravity=0.5"), &["sim.gravity"]);
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("r");
    let o = out.to_str().unwrap();
    refused(
        &["train-grasp", "--set", "sim.dt=-1", "--out", o],
        &["sim.dt"],
    );
    refused(
        &["train-grasp", "--envs-per-label", "0", "--out", o],
        &["envs_per_label"],
    );
    refused(
        &["train-grasp", "--set", "ppo.minibatches=0", "--out", o],
        &["ppo.minibatches"],
    );
    let cfg = tmp.path().join("nested.json");
    std::fs::write(&cfg, r#"{"sim": {"dtt": 0.002}}"#).unwrap();
    refused(
        &["train-grasp", "--config", cfg.to_str().unwrap(), "--out", o],
        &["dtt"],
    );
    refused(
        &[
            "eval",
            "--policy",
            "gt-pd",
            "--object",
            "101",
            "--penetration-resolution-mm",
            "0.001",
        ],
        &["--penetration-resolution-mm"],
    );
}

#[test]
fn labels_and_policies_that_cannot_be_simulated_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    // The demo labels with a negative mass in row 3.
    let mut f = dgrasp::io::ArrayFile::read(Path::new("assets/labels/demo_labels.npz")).unwrap();
    f.arrays.get_mut("obj_w_stacked").unwrap().data[3] = -0.2;
    let bad = tmp.path().join("negative_mass.npz");
    f.write_npz(&bad, &dgrasp::data::grasp_synth::INT32_FIELDS)
        .unwrap();
    let b = bad.to_str().unwrap();
    refused(
        &["eval", "--policy", "gt-pd", "--labels", b],
        &["row 3", "mass"],
    );
    refused(
        &[
            "train-grasp",
            "--labels",
            b,
            "--out",
            tmp.path().join("t").to_str().unwrap(),
        ],
        &["row 3", "mass"],
    );
    // A policy whose parameter vector is shorter than its layout.
    let short = tmp.path().join("short");
    std::fs::create_dir_all(&short).unwrap();
    std::fs::copy(
        "assets/pretrained/demo/config.json",
        short.join("config.json"),
    )
    .unwrap();
    let mut p: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string("assets/pretrained/demo/policy.json").unwrap(),
    )
    .unwrap();
    p["params"].as_array_mut().unwrap().truncate(100);
    std::fs::write(short.join("policy.json"), p.to_string()).unwrap();
    refused(
        &["eval", "--policy", short.to_str().unwrap()],
        &["policy.json"],
    );
}

#[test]
fn crafted_archives_and_pickles_are_refused_not_crashed_on() {
    let tmp = tempfile::tempdir().unwrap();
    // A pickle nested 200,000 tuples deep.
    let mut deep = vec![0x80, 0x02, b')'];
    deep.extend(std::iter::repeat_n(0x85u8, 200_000));
    deep.push(b'.');
    let pkl = tmp.path().join("deep.pkl");
    std::fs::write(&pkl, deep).unwrap();
    refused(
        &[
            "eval",
            "--policy",
            "gt-pd",
            "--labels",
            pkl.to_str().unwrap(),
        ],
        &["deep.pkl", "nest"],
    );
    // An npz whose 150-byte member declares a 10⁵ × 10⁵ float64 array (80 GB).
    let npz = tmp.path().join("huge.npz");
    {
        let mut z = zip::ZipWriter::new(std::fs::File::create(&npz).unwrap());
        z.start_file("final_qpos.npy", zip::write::FileOptions::default())
            .unwrap();
        let header = "{'descr': '<f8', 'fortran_order': False, 'shape': (100000, 100000), }";
        let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
        let pad = 64 - (10 + header.len() + 1) % 64;
        let len = (header.len() + pad + 1) as u16;
        bytes.extend(len.to_le_bytes());
        bytes.extend(header.bytes());
        bytes.extend(std::iter::repeat_n(b' ', pad));
        bytes.push(b'\n');
        bytes.extend([0u8; 64]);
        std::io::Write::write_all(&mut z, &bytes).unwrap();
        z.finish().unwrap();
    }
    refused(
        &[
            "eval",
            "--policy",
            "gt-pd",
            "--labels",
            npz.to_str().unwrap(),
        ],
        &["huge.npz", "final_qpos"],
    );
    // A deflate bomb: a member that inflates beyond the 512 MiB limit from half a megabyte.
    let bomb = tmp.path().join("bomb.npz");
    {
        let mut z = zip::ZipWriter::new(std::fs::File::create(&bomb).unwrap());
        let opts = zip::write::FileOptions::default()
            .compression_method(zip::CompressionMethod::Deflated)
            .large_file(true);
        z.start_file("final_qpos.npy", opts).unwrap();
        let zeros = vec![0u8; 1 << 20];
        for _ in 0..520 {
            std::io::Write::write_all(&mut z, &zeros).unwrap();
        }
        z.finish().unwrap();
    }
    assert!(std::fs::metadata(&bomb).unwrap().len() < 1 << 20);
    refused(
        &[
            "eval",
            "--policy",
            "gt-pd",
            "--labels",
            bomb.to_str().unwrap(),
        ],
        &["bomb.npz"],
    );
}

#[test]
fn render_sizes_beyond_their_bounds_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let rec = tmp.path().join("rec");
    dgrasp_ok([
        "rollout",
        "--label",
        "17",
        "--record",
        rec.to_str().unwrap(),
    ]);
    let png = tmp.path().join("png");
    let p = png.to_str().unwrap();
    let r = rec.to_str().unwrap();
    refused(&["render", r, "--out", p, "--width", "0"], &["--width"]);
    refused(
        &[
            "render", r, "--out", p, "--width", "100000", "--height", "100000",
        ],
        &["--width"],
    );
}

/// Names that become path components (here a user object's, which names its zoo directory
/// `<id>_<name>/`) are one segment; masses and sizes a user object gives are physical.
#[test]
fn user_objects_that_would_escape_out_or_mean_nothing_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let write = |name: &str, mass: f64, dims: [f64; 3]| {
        let f = tmp.path().join(format!(
            "objects_{}.json",
            mass.to_bits() ^ dims[0].to_bits()
        ));
        let o = serde_json::json!({"objects": [
            {"id": 201, "name": name, "mass": mass, "collision": "box", "dims": dims}
        ]});
        std::fs::write(&f, o.to_string()).unwrap();
        f
    };
    let out = tmp.path().join("zoo");
    for (file, needle) in [
        (write("../escape", 0.2, [0.05; 3]), "object name"),
        (write("a/b", 0.2, [0.05; 3]), "object name"),
        (write("..", 0.2, [0.05; 3]), "object name"),
        (write("tiny", 1e-300, [0.05; 3]), "mass"),
        (write("huge", 1e6, [0.05; 3]), "mass"),
        (write("inside_out", 0.2, [-0.05, 0.05, 0.05]), "dims[0]"),
    ] {
        let f = file.to_str().unwrap();
        refused(
            &[
                "eval",
                "--policy",
                "gt-pd",
                "--objects",
                f,
                "--object",
                "101",
            ],
            &[needle],
        );
        refused(
            &[
                "train-grasp",
                "--objects",
                f,
                "--shard",
                "0/1",
                "--out",
                out.to_str().unwrap(),
            ],
            &[needle],
        );
    }
    assert!(!tmp.path().join("escape").exists());
    assert!(!out.exists(), "nothing written for a refused objects file");
}

/// A run directory is never mixed with another run: a fresh `--out` over a run is refused
/// (`--overwrite` starts afresh there), a second process on a run in use is refused, and
/// `import-policy` does not write into a directory that holds files.
#[test]
fn run_directories_are_not_overwritten_or_shared() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    let r = run.to_str().unwrap();
    fn train<'a>(extra: &[&'a str]) -> Vec<&'a str> {
        let mut args = vec!["train-grasp", "--iterations", "0", "--envs-per-label", "1"];
        args.extend_from_slice(extra);
        args
    }
    dgrasp_ok(train(&["--out", r]));
    let config = std::fs::read(run.join("config.json")).unwrap();
    refused(
        &train(&["--out", r, "--seed", "9"]),
        &["--resume", "--overwrite"],
    );
    assert_eq!(std::fs::read(run.join("config.json")).unwrap(), config);
    dgrasp_ok(train(&["--out", r, "--seed", "9", "--overwrite"]));
    assert_ne!(std::fs::read(run.join("config.json")).unwrap(), config);
    // Files that are not a run's are never removed.
    std::fs::write(run.join("notes.txt"), "mine").unwrap();
    refused(&train(&["--out", r, "--overwrite"]), &["notes.txt"]);
    assert!(run.join("notes.txt").exists());
    std::fs::remove_file(run.join("notes.txt")).unwrap();
    // Another process holds the run: resuming it is refused.
    let held = dgrasp::run::run_dir::RunLock::acquire(&run).unwrap();
    refused(&["train-grasp", "--resume", r], &["another dgrasp process"]);
    drop(held);
    dgrasp_ok(["train-grasp", "--resume", r, "--iterations", "0"]);
    // import-policy into a directory that holds files.
    refused(
        &[
            "import-policy",
            "../shared/data/policies/missing.pt",
            "--out",
            r,
        ],
        &["already holds files"],
    );
}

/// `bench ppo --torch-python` hands the interpreter a script it created exclusively under a
/// random name (no planted file at a guessable path is followed) and removes it afterwards.
#[test]
fn the_torch_bench_script_is_an_exclusive_temp_file() {
    use std::os::unix::fs::PermissionsExt;
    let tmp = tempfile::tempdir().unwrap();
    let seen = tmp.path().join("seen.txt");
    let fake = tmp.path().join("python");
    std::fs::write(
        &fake,
        format!(
            "#!/bin/sh\nif [ -f \"$1\" ] && [ ! -L \"$1\" ]; then echo \"$1\" > {}; fi\nexit 3\n",
            seen.display()
        ),
    )
    .unwrap();
    std::fs::set_permissions(&fake, std::fs::Permissions::from_mode(0o755)).unwrap();
    let o = dgrasp([
        "bench",
        "ppo",
        "--envs",
        "2",
        "--steps",
        "4",
        "--rounds",
        "1",
        "--torch-python",
        fake.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    let script = std::fs::read_to_string(&seen).expect("the script was a regular file");
    let script = Path::new(script.trim());
    let name = script.file_name().unwrap().to_string_lossy().into_owned();
    assert!(name.starts_with("dgrasp_ppo_update_torch_") && name.ends_with(".py"));
    assert!(!script.exists(), "the script is removed after the run");
}

/// A label file that `labels check` refuses is refused by `eval` too, naming the field: a
/// collision kind that is not a whole number (never rounded to one), a contact flag that is
/// neither 0 nor 1, a mass no hand lifts or no gravity pulls.
#[test]
fn label_values_labels_check_refuses_are_refused_by_eval_too() {
    let tmp = tempfile::tempdir().unwrap();
    let cases: [(&str, usize, f64, &str); 5] = [
        ("obj_type_stacked", 2, f64::NAN, "obj_type"),
        ("obj_type_stacked", 2, 1.9, "obj_type"),
        ("final_contacts", 5, 0.7, "final_contacts"),
        ("obj_w_stacked", 4, 1e-300, "mass"),
        ("obj_w_stacked", 4, 5e3, "mass"),
    ];
    for (k, (field, at, value, needle)) in cases.into_iter().enumerate() {
        let mut f =
            dgrasp::io::ArrayFile::read(Path::new("assets/labels/demo_labels.npz")).unwrap();
        f.arrays.get_mut(field).unwrap().data[at] = value;
        let bad = tmp.path().join(format!("bad_{k}.npz"));
        // Every array as f8, so that a kind of 1.9 stays 1.9 in the file.
        f.write_npz(&bad, &[]).unwrap();
        let b = bad.to_str().unwrap();
        refused(&["eval", "--policy", "gt-pd", "--labels", b], &[needle]);
        let check = dgrasp(["labels", "check", b]);
        assert_ne!(
            check.status.code(),
            Some(0),
            "labels check passed {field} = {value}"
        );
    }
}

/// Benchmark sizes that would divide by zero, panic in the thread pool or allocate past memory
/// are refused, naming the flag; a shard of a huge count selects what its arithmetic says.
#[test]
fn bench_sizes_and_huge_shard_counts_are_bounded() {
    refused(&["bench", "ppo", "--envs", "0"], &["--envs"]);
    refused(&["bench", "ppo", "--steps", "0"], &["--steps"]);
    refused(
        &["bench", "ppo", "--envs", "100000", "--steps", "195"],
        &["--envs × --steps"],
    );
    refused(&["bench", "sim", "--threads", "100000"], &["--threads"]);
    refused(&["bench", "sim", "--threads", "0"], &["--threads"]);
    refused(&["bench", "sim", "--steps", "0"], &["--steps"]);
    refused(&["bench", "sim", "--rounds", "0"], &["--rounds"]);
    // One `--threads` for every command, with one range.
    refused(
        &["eval", "--policy", "gt-pd", "--threads", "0"],
        &["--threads", "1 to 1024"],
    );
    refused(
        &["search", "--object", "101", "--threads", "5000"],
        &["--threads", "1 to 1024"],
    );
    let tmp = tempfile::tempdir().unwrap();
    let json = tmp.path().join("last.json");
    dgrasp_ok([
        "eval",
        "--policy",
        "gt-pd",
        "--object",
        "101",
        "--shard",
        "18446744073709551614/18446744073709551615",
        "--json",
        json.to_str().unwrap(),
    ]);
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let labels: Vec<u64> = r["per_label"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| l["label"].as_u64().unwrap())
        .collect();
    assert_eq!(
        labels,
        vec![7],
        "the last of 2⁶⁴ − 1 shards holds the last label"
    );
}

/// A success figure says how long it held: the report states the seconds its score covers, the
/// reference's 3.84 s by default and a fraction of a second when `task.trail_steps` shrinks the
/// test (a schedule the paper's figures are not comparable with).
#[test]
fn the_report_states_the_seconds_of_hold_it_scores() {
    let tmp = tempfile::tempdir().unwrap();
    let seconds = |sets: &[&str]| -> (f64, String) {
        let json = tmp.path().join("r.json");
        let mut args = vec!["eval", "--policy", "gt-pd", "--object", "101"];
        args.extend_from_slice(sets);
        args.extend(["--json", json.to_str().unwrap()]);
        let o = dgrasp(&args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let r: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        (
            r["scored_seconds"].as_f64().unwrap(),
            String::from_utf8_lossy(&o.stdout).into_owned(),
        )
    };
    let (default, table) = seconds(&[]);
    assert!((default - 133.0 * 13.0 * 0.00222).abs() < 1e-9, "{default}");
    assert!(
        table.contains("133 observations after the table is lowered: 3.84 s"),
        "{table}"
    );
    let (short, table) = seconds(&["--set", "task.trail_steps=4"]);
    assert!((short - 2.0 * 13.0 * 0.00222).abs() < 1e-9, "{short}");
    assert!(table.contains(": 0.06 s of hold"), "{table}");
}
