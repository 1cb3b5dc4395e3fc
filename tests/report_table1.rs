//! `report table1`: the rows equal what `eval` gives for the same policy and labels, a source
//! without a zoo says so, and the Markdown carries the paper's figures.

mod cli_run;
mod common;
use cli_run::dgrasp_ok;
use std::path::Path;

#[test]
fn table1_rows_are_the_evaluations_of_their_policies() {
    let Some(data) = common::data_dir("table1_rows_are_the_evaluations_of_their_policies") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let json = tmp.path().join("t1.json");
    // A zoo root with the MC zoo's tomato-can entry only: SYN has no zoo there.
    let zoos = tmp.path().join("zoos");
    let entry = "dexycb-mc-label-search/4_005_tomato_soup_can";
    common::copy_dir(
        &Path::new("assets/pretrained").join(entry),
        &zoos.join(entry),
    );
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_dgrasp"))
        .args([
            "report",
            "table1",
            "--sets",
            "mc,syn",
            "--methods",
            "pd,ours",
        ])
        .args(["--object", "4", "--threads", "1", "--data"])
        .arg(&data)
        .arg("--zoo-root")
        .arg(&zoos)
        .arg("--json")
        .arg(&json)
        .output()
        .unwrap();
    let table = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        table.contains("| DexYCB MC | ours | 0.762 / 0.500 | 0.70 / 0.63 |"),
        "{table}"
    );
    let no_syn_zoo = format!(
        "no zoo at {}",
        zoos.join("dexycb-syn-label-search").display()
    );
    assert!(table.contains(&no_syn_zoo), "{table}");
    let rows: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let pd = &rows["rows"][0];
    assert_eq!(pd["method"], "pd");
    let eval_json = tmp.path().join("pd.json");
    let npz = data.join("labels/dexycb_train_labels.npz");
    dgrasp_ok([
        "eval".as_ref(),
        "--policy".as_ref(),
        "gt-pd".as_ref(),
        "--labels".as_ref(),
        npz.as_os_str(),
        "--object".as_ref(),
        "4".as_ref(),
        "--threads".as_ref(),
        "1".as_ref(),
        "--hand-meshes".as_ref(),
        data.join("mano/mano_mean.urdf").as_os_str(),
        "--json".as_ref(),
        eval_json.as_os_str(),
    ]);
    let eval: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&eval_json).unwrap()).unwrap();
    assert_eq!(pd["train"]["total"], eval["total"]);
}
