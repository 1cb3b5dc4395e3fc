//! Every bad input of the reliability issue, as a user would meet it through the binary: each
//! exits 1 with one `error:` line that names the option, key, file or field. (Resume's
//! behaviour is in `tests/grasp_task.rs`; the readers' limits also have unit tests beside the
//! readers; the fuzzing in `tests/fuzz_parsers.rs`.)

mod cli_run;
mod common;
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
    refused_usage(
        &["train-grasp", "--envs-per-label", "0", "--out", o],
        "--envs-per-label",
        "1..=10000",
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
    refused_usage(
        &["render", r, "--out", p, "--width", "0"],
        "--width",
        "16..=8192",
    );
    refused_usage(
        &[
            "render", r, "--out", p, "--width", "100000", "--height", "100000",
        ],
        "--width",
        "16..=8192",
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

/// `train-grasp` arguments of a run of the reference's recipe with no iteration (its start
/// checkpoint only), one environment a label, then `extra`.
fn empty_reference_run<'a>(extra: &[&'a str]) -> Vec<&'a str> {
    let mut args = vec![
        "train-grasp",
        "--recipe",
        "reference",
        "--iterations",
        "0",
        "--envs-per-label",
        "1",
    ];
    args.extend_from_slice(extra);
    args
}

/// A run directory is never mixed with another run: a fresh `--out` over a run is refused
/// (`--overwrite` starts afresh there), a second process on a run in use is refused, and
/// `import-policy` does not write into a directory that holds files.
#[test]
fn run_directories_are_not_overwritten_or_shared() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    let r = run.to_str().unwrap();
    dgrasp_ok(empty_reference_run(&["--out", r]));
    let config = std::fs::read(run.join("config.json")).unwrap();
    refused(
        &empty_reference_run(&["--out", r, "--seed", "9"]),
        &["--resume", "--overwrite"],
    );
    assert_eq!(std::fs::read(run.join("config.json")).unwrap(), config);
    dgrasp_ok(empty_reference_run(&[
        "--out",
        r,
        "--seed",
        "9",
        "--overwrite",
    ]));
    assert_ne!(std::fs::read(run.join("config.json")).unwrap(), config);
    // Files that are not a run's are never removed.
    std::fs::write(run.join("notes.txt"), "mine").unwrap();
    refused(
        &empty_reference_run(&["--out", r, "--overwrite"]),
        &["notes.txt"],
    );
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
    assert!(!table.contains("not the reference's"), "{table}");
    let (short, table) = seconds(&["--set", "task.trail_steps=4"]);
    assert!((short - 2.0 * 13.0 * 0.00222).abs() < 1e-9, "{short}");
    assert!(table.contains(": 0.06 s of hold"), "{table}");
    assert!(
        table.contains("0.06 s of hold is not the reference's 3.84 s"),
        "{table}"
    );
}

/// Runs `dgrasp args` under a 4 GiB address-space limit (`ulimit -v`), as a small machine
/// would, and asserts a clean refusal: exit 1, one `error:` line naming every `needles`.
fn refused_within_4_gib(args: &[&str], needles: &[&str]) {
    let o = std::process::Command::new("sh")
        .arg("-c")
        .arg("ulimit -v 4194304 && exec \"$0\" \"$@\"")
        .arg(env!("CARGO_BIN_EXE_dgrasp"))
        .args(args)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{args:?}: {err}");
    let errors: Vec<&str> = err.lines().filter(|l| l.starts_with("error:")).collect();
    assert_eq!(errors.len(), 1, "{args:?}: {err}");
    for n in needles {
        assert!(
            errors[0].contains(n),
            "{args:?}: `{n}` not in {}",
            errors[0]
        );
    }
}

/// A usage error from the parser: exit 2 and the flag's range named.
fn refused_usage(args: &[&str], flag: &str, range: &str) {
    let o = dgrasp(args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    assert!(err.contains(flag) && err.contains(range), "{args:?}: {err}");
}

/// The demo labels with `edit` applied to their arrays, written to `dir/name`.
fn demo_labels_with(
    dir: &Path,
    name: &str,
    edit: impl FnOnce(&mut dgrasp::io::ArrayFile),
) -> std::path::PathBuf {
    let mut f = dgrasp::io::ArrayFile::read(Path::new("assets/labels/demo_labels.npz")).unwrap();
    edit(&mut f);
    let p = dir.join(name);
    f.write_npz(&p, &[]).unwrap();
    p
}

/// A user mesh object `id` (`name`, `dims` in m, its OBJ at `mesh`) in `dir/NAME.json`, and the
/// demo labels all moved onto it (collision kind mesh) in `dir/NAME_labels.npz`: the paths.
fn labels_on_a_mesh_object(
    dir: &Path,
    id: u32,
    name: &str,
    dims: [f64; 3],
    mesh: &Path,
) -> (String, String) {
    let objects = dir.join(format!("{name}.json"));
    let o = serde_json::json!({"objects": [
        {"id": id, "name": name, "mass": 0.2, "collision": "mesh", "dims": dims, "mesh": mesh}
    ]});
    std::fs::write(&objects, o.to_string()).unwrap();
    let labels = demo_labels_with(dir, &format!("{name}_labels.npz"), |f| {
        for (k, v) in [
            ("obj_type_stacked", 2.0),
            ("obj_idx_stacked", f64::from(id)),
            ("label_object_id", f64::from(id)),
        ] {
            f.arrays.get_mut(k).unwrap().data.fill(v);
        }
    });
    (objects.display().to_string(), labels.display().to_string())
}

/// Values that used to be replaced or passed on silently are refused where they enter: a count
/// of 0, motion targets no hand reaches, a rotation of 1e300, a key given twice, a NaN episode.
#[test]
fn silent_substitutions_are_refused_where_they_enter() {
    let tmp = tempfile::tempdir().unwrap();
    let t = |n: &str| tmp.path().join(n).display().to_string();
    refused_usage(
        &[
            "eval",
            "--task",
            "motion",
            "--policy",
            "gt-pd",
            "--targets-per-label",
            "0",
        ],
        "--targets-per-label",
        "1..=100000",
    );
    refused_usage(
        &[
            "synth-labels",
            "--out",
            &t("s.npz"),
            "--grasps-per-object",
            "0",
        ],
        "--grasps-per-object",
        "1..=10000",
    );
    refused_usage(
        &[
            "generate",
            "--policy",
            "gt-pd",
            "--per-label",
            "1000000000",
            "--out",
            &t("g"),
        ],
        "--per-label",
        "1..=100000",
    );
    // Motion targets 1e300 m away.
    let mut targets = dgrasp::io::ArrayFile::default();
    for (k, v) in [("target_pos", 1e300), ("ang_noise", 0.0)] {
        targets.arrays.insert(
            k.into(),
            dgrasp::io::Array {
                shape: vec![4, 3],
                data: vec![v; 12],
            },
        );
    }
    targets.write_npz(&tmp.path().join("far.npz"), &[]).unwrap();
    refused(
        &[
            "eval",
            "--task",
            "motion",
            "--policy",
            "assets/pretrained/demo",
            "--targets",
            &t("far.npz"),
        ],
        &["far.npz", "target_pos", "row 0"],
    );
    // A MANO grasp rotated by 1e300 rad.
    let mut mano = dgrasp::io::ArrayFile::default();
    for (k, w, v) in [
        ("right_hand.trans", 3, vec![0.4, 0.0, 0.6]),
        ("right_hand.rot", 3, vec![1e300, 0.0, 0.0]),
        ("right_hand.pose", 45, vec![0.0; 45]),
        ("object.trans", 3, vec![0.5, 0.0, 0.55]),
        ("object.rot", 3, vec![0.0; 3]),
        ("object.id", 1, vec![101.0]),
    ] {
        mano.arrays.insert(
            k.into(),
            dgrasp::io::Array {
                shape: if w == 1 { vec![1] } else { vec![1, w] },
                data: v,
            },
        );
    }
    mano.write_npz(&tmp.path().join("mano.npz"), &[]).unwrap();
    refused(
        &[
            "labels",
            "from-mano",
            &t("mano.npz"),
            "--flat-hand-mean",
            "--out",
            &t("m.npz"),
        ],
        &["right_hand.rot", "row 0"],
    );
    assert!(!tmp.path().join("m.npz").exists());
    // A config that gives a key twice (the last used to win silently).
    let config = std::fs::read_to_string("configs/train-grasp.json").unwrap();
    let twice = config.replacen(
        "\"friction\": 0.8",
        "\"friction\": 0.8, \"friction\": 2.0",
        1,
    );
    assert_ne!(twice, config);
    std::fs::write(tmp.path().join("twice.json"), twice).unwrap();
    refused(
        &[
            "train-grasp",
            "--config",
            &t("twice.json"),
            "--iterations",
            "0",
            "--out",
            &t("r"),
        ],
        &["twice.json", "duplicate field `friction`"],
    );
    // An episode with a NaN pose is neither drawn nor exported.
    let rec = tmp.path().join("rec");
    dgrasp_ok([
        "rollout",
        "--label",
        "17",
        "--record",
        rec.to_str().unwrap(),
    ]);
    let episode = std::fs::read_dir(&rec)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|x| x == "npz"))
        .unwrap();
    let mut e = dgrasp::io::ArrayFile::read(&episode).unwrap();
    e.arrays.get_mut("qpos").unwrap().data[100] = f64::NAN;
    e.write_npz(&tmp.path().join("nan.npz"), &[]).unwrap();
    refused(
        &["export-gltf", &t("nan.npz"), "--out", &t("nan.glb")],
        &["nan.npz", "qpos", "NaN"],
    );
    refused(
        &["render", &t("nan.npz"), "--out", &t("png")],
        &["nan.npz", "qpos", "NaN"],
    );
    assert!(!tmp.path().join("nan.glb").exists());
    // Outputs that cannot be written are refused before the episodes run.
    refused(
        &["eval", "--policy", "gt-pd", "--record", &t("twice.json")],
        &["twice.json", "cannot create"],
    );
    refused(
        &["eval", "--policy", "gt-pd", "--json", &t("rec")],
        &["--json", "a directory"],
    );
}

/// Merge parts whose shard says what no split can be are refused, not indexed past their end
/// (and a count of 10¹⁸ allocates nothing per shard).
#[test]
fn merge_parts_with_impossible_shards_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    // Shard 0 of 2 of `eval --policy gt-pd --object 101` (the fuzzing corpus's part).
    let value: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string("tests/fuzz_corpus/eval_part_0_of_2.json").unwrap(),
    )
    .unwrap();
    let out = tmp.path().join("m.json");
    for (k, (index, count), needle) in [
        (0, (5u64, 2u64), "5/2"),
        (1, (0, 0), "0/0"),
        (
            2,
            (0, 1_000_000_000_000_000_000),
            "and 999999999999999991 more",
        ),
    ] {
        let mut v = value.clone();
        v["shard"]["index"] = index.into();
        v["shard"]["count"] = count.into();
        let p = tmp.path().join(format!("p{k}.json"));
        std::fs::write(&p, v.to_string()).unwrap();
        refused_within_4_gib(
            &[
                "merge",
                p.to_str().unwrap(),
                "--json",
                out.to_str().unwrap(),
            ],
            &[needle],
        );
    }
    assert!(!out.exists());
}

/// Sizes that would take more memory than the machine has are refused with the figure before
/// anything is allocated: environments, an interpenetration grid, an npy header's length.
#[test]
fn sizes_beyond_memory_are_refused_with_the_figure() {
    let tmp = tempfile::tempdir().unwrap();
    let t = |n: &str| tmp.path().join(n).display().to_string();
    refused_within_4_gib(
        &["train-grasp", "--envs-per-label", "10000", "--out", &t("r")],
        &["envs_per_label 10000", "GiB", "ulimit -v"],
    );
    // A 2 m cube mesh object: its 1 mm interpenetration grid is 8 × 10⁹ cells.
    let cube = dgrasp::data::mesh::TriMesh::cuboid([1.0; 3]);
    let mut obj = String::new();
    for v in &cube.vertices {
        obj += &format!("v {} {} {}\n", v[0], v[1], v[2]);
    }
    for f in &cube.triangles {
        obj += &format!("f {} {} {}\n", f[0] + 1, f[1] + 1, f[2] + 1);
    }
    std::fs::write(tmp.path().join("cube.obj"), obj).unwrap();
    let (objects, labels) = labels_on_a_mesh_object(
        tmp.path(),
        204,
        "cube",
        [2.0; 3],
        &tmp.path().join("cube.obj"),
    );
    refused_within_4_gib(
        &[
            "eval",
            "--policy",
            "gt-pd",
            "--objects",
            &objects,
            "--labels",
            &labels,
            "--label",
            "0",
        ],
        &["cube.obj", "interpenetration grid", "GiB"],
    );
    // An npy (version 2) whose header claims 4 GiB.
    {
        let mut z = zip::ZipWriter::new(std::fs::File::create(tmp.path().join("h.npz")).unwrap());
        z.start_file("final_qpos.npy", zip::write::FileOptions::default())
            .unwrap();
        let mut npy = b"\x93NUMPY\x02\x00".to_vec();
        npy.extend(0xFFFF_FFF0u32.to_le_bytes());
        npy.extend(b"{'descr'");
        std::io::Write::write_all(&mut z, &npy).unwrap();
        z.finish().unwrap();
    }
    refused_within_4_gib(
        &["eval", "--policy", "gt-pd", "--labels", &t("h.npz")],
        &["h.npz", "final_qpos", "declares"],
    );
}

/// Inputs that used to overflow the stack, block or read without end: a 50,000-link URDF chain,
/// a label file that is a FIFO, a mesh of hundreds of megabytes.
#[test]
fn deep_endless_or_huge_inputs_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let t = |n: &str| tmp.path().join(n).display().to_string();
    let n = 50_000;
    let mut urdf = String::from("<robot name=\"chain\">\n");
    for i in 0..n {
        urdf += &format!("<link name=\"l{i}\"/>\n");
    }
    for i in 0..n - 1 {
        urdf += &format!(
            "<joint name=\"j{i}\" type=\"revolute\"><parent link=\"l{i}\"/><child link=\"l{}\"/>\
             <axis xyz=\"0 0 1\"/><limit lower=\"-1\" upper=\"1\"/></joint>\n",
            i + 1
        );
    }
    urdf += "</robot>\n";
    std::fs::write(tmp.path().join("chain.urdf"), urdf).unwrap();
    refused(
        &["hand", "show", &t("chain.urdf")],
        &["chain.urdf", "50000 links", "1024"],
    );
    refused(
        &[
            "hand",
            "import-urdf",
            &t("chain.urdf"),
            "--out",
            &t("chain.json"),
        ],
        &["chain.urdf", "50000 links"],
    );
    assert!(std::process::Command::new("mkfifo")
        .arg(tmp.path().join("fifo.npz"))
        .status()
        .unwrap()
        .success());
    refused(
        &["eval", "--policy", "gt-pd", "--labels", &t("fifo.npz")],
        &["fifo.npz", "not a regular file"],
    );
    // A 100 MiB mesh (sparse: refused from its size, never read).
    std::fs::File::create(tmp.path().join("huge.obj"))
        .unwrap()
        .set_len(100 << 20)
        .unwrap();
    let (objects, labels) = labels_on_a_mesh_object(
        tmp.path(),
        203,
        "huge",
        [0.1; 3],
        &tmp.path().join("huge.obj"),
    );
    refused(
        &[
            "eval",
            "--policy",
            "gt-pd",
            "--objects",
            &objects,
            "--labels",
            &labels,
        ],
        &["huge.obj", "104857600 bytes", "at most 67108864"],
    );
}

/// What makes a network's output non-finite is named where it enters, not as "non-finite
/// target" deep in the simulator: NaN keypoints, 3e38 weights, a negative normaliser variance or
/// clip, a zero action scale, a resumed learning rate of 1e30, a network too large to run.
#[test]
fn causes_of_non_finite_actions_are_named_where_they_enter() {
    let tmp = tempfile::tempdir().unwrap();
    let t = |n: &str| tmp.path().join(n).display().to_string();
    let labels = demo_labels_with(tmp.path(), "nan_keypoints.npz", |f| {
        f.arrays.get_mut("final_ee").unwrap().data[2 * 63 + 5] = f64::NAN;
    });
    refused(
        &[
            "eval",
            "--policy",
            "assets/pretrained/demo",
            "--labels",
            labels.to_str().unwrap(),
        ],
        &["nan_keypoints.npz", "row 2", "final_ee (keypoints)"],
    );
    let policy = |name: &str, edit: &dyn Fn(&mut serde_json::Value)| {
        let d = tmp.path().join(name);
        std::fs::create_dir_all(&d).unwrap();
        std::fs::copy("assets/pretrained/demo/config.json", d.join("config.json")).unwrap();
        let mut p: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string("assets/pretrained/demo/policy.json").unwrap(),
        )
        .unwrap();
        edit(&mut p);
        std::fs::write(d.join("policy.json"), p.to_string()).unwrap();
        d.display().to_string()
    };
    let huge = policy("huge_weights", &|p| {
        p["params"][0] = 3e38.into();
    });
    refused(
        &["eval", "--policy", &huge],
        &["policy.json", "parameter 0", "±1000000"],
    );
    let obs = 279;
    for (name, var, clip, needle) in [
        ("negative_var", -1.0, 10.0, "normalizer.var[0]"),
        ("negative_clip", 1.0, -1.0, "normalizer.clip"),
    ] {
        let d = policy(name, &|p| {
            p["normalizer"] = serde_json::json!({
                "mean": vec![0.0; obs], "var": vec![var; obs], "count": 10.0, "clip": clip
            });
        });
        refused(&["eval", "--policy", &d], &["policy.json", needle]);
    }
    refused(
        &[
            "train-grasp",
            "--set",
            "task.finger_action_std=0",
            "--out",
            &t("a"),
        ],
        &["task.finger_action_std"],
    );
    refused(
        &[
            "train-grasp",
            "--set",
            "ppo.hidden=[4096,4096,4096,4096]",
            "--out",
            &t("b"),
        ],
        &["ppo.hidden", "weights"],
    );
    // A checkpoint whose learning rate is 1e30 is not resumed.
    let run = tmp.path().join("run");
    dgrasp_ok(empty_reference_run(&["--out", run.to_str().unwrap()]));
    for name in ["iter_00000.json", "latest.json"] {
        let ck = run.join("checkpoints").join(name);
        let mut c: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&ck).unwrap()).unwrap();
        c["learner"]["learning_rate"] = 1e30.into();
        std::fs::write(&ck, c.to_string()).unwrap();
    }
    let o = dgrasp([
        "train-grasp",
        "--resume",
        run.to_str().unwrap(),
        "--iterations",
        "1",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("learning_rate = 1000000000000000000000000000000"),
        "{err}"
    );
}

/// `import-policy` of a released checkpoint whose tensors are all NaN writes nothing: the
/// imported policy gets the check a policy file gets when `eval` reads it.
#[test]
fn a_checkpoint_with_nan_weights_is_not_imported() {
    let Some(data) = common::data_dir("a_checkpoint_with_nan_weights_is_not_imported") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let released = data.join("policies/005_tomatocan_dexycb.pt");
    let mut zin = zip::ZipArchive::new(std::fs::File::open(&released).unwrap()).unwrap();
    let nan = tmp.path().join("nan.pt");
    let mut zout = zip::ZipWriter::new(std::fs::File::create(&nan).unwrap());
    for i in 0..zin.len() {
        let mut entry = zin.by_index(i).unwrap();
        let name = entry.name().to_string();
        let mut bytes = Vec::new();
        std::io::Read::read_to_end(&mut entry, &mut bytes).unwrap();
        if name.contains("/data/") && bytes.len() % 4 == 0 {
            bytes = f32::NAN.to_le_bytes().repeat(bytes.len() / 4);
        }
        zout.start_file(name, zip::write::FileOptions::default())
            .unwrap();
        std::io::Write::write_all(&mut zout, &bytes).unwrap();
    }
    zout.finish().unwrap();
    let out = tmp.path().join("policy");
    refused(
        &[
            "import-policy",
            nan.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
        &["nan.pt", "not finite"],
    );
    assert!(!out.join("policy.json").exists());
}
