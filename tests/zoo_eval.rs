//! `eval --policy ZOO`: a directory of per-object policies (`<id>_<name>/policy.json`) evaluates
//! each label with its object's policy, and names the objects it has no policy for; a shared
//! `all_objects/` policy acts for the objects without one; the zoo's sharded evaluation merges
//! into the unsharded one; the contact sheet of a label that
//! held.

mod cli_run;
mod common;
use cli_run::dgrasp_ok;
use common::copy_dir;
use std::path::Path;

fn eval(policy: &Path, json: &Path) -> serde_json::Value {
    dgrasp_ok([
        "eval".as_ref(),
        "--threads".as_ref(),
        "1".as_ref(),
        "--policy".as_ref(),
        policy.as_os_str(),
        "--json".as_ref(),
        json.as_os_str(),
    ]);
    serde_json::from_str(&std::fs::read_to_string(json).unwrap()).unwrap()
}

#[test]
fn a_zoo_evaluates_each_label_with_its_objects_policy() {
    let tmp = tempfile::tempdir().unwrap();
    let zoo = tmp.path().join("zoo");
    let demo = Path::new("assets/pretrained/demo");
    copy_dir(demo, &zoo.join("101_demo_box"));
    copy_dir(demo, &zoo.join("103_demo_block"));
    let by_zoo = eval(&zoo, &tmp.path().join("zoo.json"));
    let by_demo = eval(demo, &tmp.path().join("demo.json"));
    let expected: Vec<&serde_json::Value> = by_demo["per_label"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|r| r["object"] != 102)
        .collect();
    let got: Vec<&serde_json::Value> = by_zoo["per_label"].as_array().unwrap().iter().collect();
    assert_eq!(
        got, expected,
        "the zoo's records differ from the demo policy's"
    );
    assert_eq!(by_zoo["objects_without_policy"]["102"], 8);
    assert_eq!(by_zoo["total"]["n_labels"], 16);
    // Two shards of the zoo's evaluation merge into the unsharded report.
    let parts: Vec<std::path::PathBuf> = (0..2)
        .map(|i| {
            let part = tmp.path().join(format!("part{i}.json"));
            dgrasp_ok([
                "eval".as_ref(),
                "--threads".as_ref(),
                "1".as_ref(),
                "--policy".as_ref(),
                zoo.as_os_str(),
                "--shard".as_ref(),
                format!("{i}/2").as_ref(),
                "--json".as_ref(),
                part.as_os_str(),
            ]);
            part
        })
        .collect();
    let merged = tmp.path().join("merged.json");
    dgrasp_ok([
        "merge".as_ref(),
        parts[0].as_os_str(),
        parts[1].as_os_str(),
        "--json".as_ref(),
        merged.as_os_str(),
    ]);
    assert_eq!(
        std::fs::read(&merged).unwrap(),
        std::fs::read(tmp.path().join("zoo.json")).unwrap()
    );
}

#[test]
fn a_zoos_shared_policy_acts_for_the_objects_without_their_own() {
    let tmp = tempfile::tempdir().unwrap();
    let zoo = tmp.path().join("zoo");
    let demo = Path::new("assets/pretrained/demo");
    copy_dir(demo, &zoo.join("101_demo_box"));
    copy_dir(demo, &zoo.join("all_objects"));
    let by_zoo = eval(&zoo, &tmp.path().join("zoo.json"));
    let by_demo = eval(demo, &tmp.path().join("demo.json"));
    assert_eq!(
        by_zoo["per_label"], by_demo["per_label"],
        "the zoo with a shared policy evaluates every label as the demo policy does"
    );
    assert_eq!(by_zoo["total"]["n_labels"], 24);
    assert!(by_zoo.get("objects_without_policy").is_none());
    // The shared policy alone is a zoo too.
    std::fs::remove_dir_all(zoo.join("101_demo_box")).unwrap();
    let shared_only = eval(&zoo, &tmp.path().join("shared.json"));
    assert_eq!(shared_only["per_label"], by_demo["per_label"]);
}

#[test]
fn eval_draws_the_contact_sheet_of_a_label_that_held() {
    let tmp = tempfile::tempdir().unwrap();
    let png = tmp.path().join("sheet/held.png");
    let err = dgrasp_ok([
        "eval".as_ref(),
        "--threads".as_ref(),
        "1".as_ref(),
        "--policy".as_ref(),
        "assets/pretrained/demo".as_ref(),
        "--object".as_ref(),
        "103".as_ref(),
        "--contact-sheet".as_ref(),
        png.as_os_str(),
    ]);
    assert!(err.contains("held) written to"), "{err}");
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    // 3 × 240 by 2 × 180 pixels (the IHDR width and height).
    assert_eq!(u32::from_be_bytes(bytes[16..20].try_into().unwrap()), 720);
    assert_eq!(u32::from_be_bytes(bytes[20..24].try_into().unwrap()), 360);
}
