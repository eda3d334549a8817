//! The `assur fk` command: JSON shape, chain order, and one-line errors with exit code 2.

mod common;

use common::{assur, crate_path};

#[test]
fn fk_json_is_one_object_in_chain_order() {
    let out = assur(&["fk", "urdf/p6r.urdf", "--q", "0,0.3,0.8,-0.6,0.1,0.9,0", "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    assert_eq!(text.trim().lines().count(), 1);
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let joints: Vec<&str> = v["joints"]
        .as_array()
        .unwrap()
        .iter()
        .map(|j| j.as_str().unwrap())
        .collect();
    assert_eq!(joints, ["j1", "j2", "j3", "j4", "j5", "j6", "j7"]);
    assert_eq!(v["tip"], "tool0");
    assert_eq!(v["screws"].as_array().unwrap().len(), 7);
    assert_eq!(v["screws"][0].as_array().unwrap().len(), 6);
    assert_eq!(v["pose"]["rotation"].as_array().unwrap().len(), 3);
    // The pose agrees with the library and with the tool0 entry of `links`.
    let robot = assur::io::urdf::load(crate_path("urdf/p6r.urdf"), &Default::default()).unwrap();
    let k = robot.forward(&[0.0, 0.3, 0.8, -0.6, 0.1, 0.9, 0.0]).unwrap();
    let t = robot.tip_pose(&k).translation.vector;
    for i in 0..3 {
        assert!((v["pose"]["translation"][i].as_f64().unwrap() - t[i]).abs() < 1e-12);
        assert_eq!(v["pose"]["translation"][i], v["links"]["tool0"]["translation"][i]);
    }
    assert!(v["links"].as_object().unwrap().contains_key("link3"));
}

#[test]
fn fk_negative_values_and_text_output() {
    let out = assur(&["fk", "urdf/iiwa14.urdf", "--q", "-0.5,0.3,0,-1.2,0,0.4,0"]);
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains("tip position"));
}

fn assert_one_line_error(args: &[&str], needle: &str) {
    let out = assur(args);
    assert_eq!(out.status.code(), Some(2), "{args:?}");
    let err = String::from_utf8(out.stderr).unwrap();
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains(needle), "{err} lacks {needle}");
    assert!(!err.contains("panicked"));
}

#[test]
fn fk_errors_are_one_line_with_exit_code_2() {
    let dir = std::env::temp_dir().join(format!("assur-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.urdf");
    std::fs::write(&bad, "<robot name=\"x\"><link name=\"a\"></robot>").unwrap();
    assert_one_line_error(&["fk", bad.to_str().unwrap(), "--q", "0"], "malformed XML");
    assert_one_line_error(
        &["fk", "urdf/p6r.urdf", "--q", "0,0,0"],
        "--q has 3 values but the chain has 7",
    );
    assert_one_line_error(
        &["fk", "urdf/p6r.urdf", "--q", "0,0,x,0,0,0,0"],
        "entry 3 `x` is not a number",
    );
    assert_one_line_error(&["fk", "urdf/p6r.urdf", "--q", "0,0,nan,0,0,0,0"], "not finite");
    assert_one_line_error(
        &["fk", "urdf/p6r.urdf", "--tip", "hand", "--q", "0"],
        "unknown tip link `hand`",
    );
    assert_one_line_error(&["fk", "urdf/missing.urdf", "--q", "0"], "cannot read URDF");
    std::fs::remove_dir_all(&dir).ok();
}
