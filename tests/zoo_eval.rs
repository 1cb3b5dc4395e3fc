//! `eval --policy ZOO`: a directory of per-object policies (`<id>_<name>/policy.json`) evaluates
//! each label with its object's policy, and names the objects it has no policy for.

mod cli_run;
use cli_run::dgrasp_ok;
use std::path::Path;

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        if e.path().is_file() {
            std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
        }
    }
}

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
}
