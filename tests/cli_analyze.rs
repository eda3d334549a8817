//! The `assur analyze` command.

mod common;

use common::assur;

fn json(args: &[&str]) -> serde_json::Value {
    let out = assur(args);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    assert_eq!(text.trim().lines().count(), 1);
    serde_json::from_str(&text).unwrap()
}

#[test]
fn p6r_analysis_matches_the_closed_form() {
    let v = json(&[
        "analyze",
        "urdf/p6r.urdf",
        "--q",
        "0.1,0.3,0.8,-0.6,0.1,0.9,0",
        "--plane-angles",
        "0.3,-0.2",
        "--json",
    ]);
    let det = v["det"].as_f64().unwrap();
    let closed = v["det_closed_form"].as_f64().unwrap();
    assert!((det - closed).abs() < 1e-9 * closed.abs(), "{det} vs {closed}");
    for k in ["s3", "s6", "f3", "u_dot_y4"] {
        assert!(v["factors"][k].is_f64(), "{k}");
    }
    assert!((v["factors"]["s3"].as_f64().unwrap() - 0.8f64.sin()).abs() < 1e-15);
    assert_eq!(v["network_shape"], serde_json::json!([12, 19]));
    assert_eq!(v["kn_sa"].as_array().unwrap().len(), 7);
    assert_eq!(v["kn_sa"][0].as_array().unwrap().len(), 7);
    assert_eq!(v["kn_p"][0].as_array().unwrap().len(), 7);
    assert_eq!(v["reciprocal_screws"].as_array().unwrap().len(), 1);
    // The reciprocal screw's force part is the plane normal Rx(θx) Ry(θy) ẑ.
    let w = &v["reciprocal_screws"][0];
    let n = [
        (-0.2f64).sin(),
        -(0.3f64).sin() * (-0.2f64).cos(),
        0.3f64.cos() * (-0.2f64).cos(),
    ];
    for i in 0..3 {
        assert!((w[3 + i].as_f64().unwrap() - n[i]).abs() < 1e-12);
    }
    assert!(v["sigma_min"].as_f64().unwrap() > 0.0 && v["condition"].as_f64().unwrap() >= 1.0);
}

#[test]
fn singular_posture_reports_zero_det() {
    let v = json(&[
        "analyze",
        "urdf/p6r.urdf",
        "--q",
        "0,0.3,0,0.5,0.1,0.9,0",
        "--plane-angles",
        "0.3,-0.2",
        "--json",
    ]);
    assert!(v["det"].as_f64().unwrap().abs() < 1e-12);
    assert!(v["det_closed_form"].as_f64().unwrap().abs() < 1e-15);
}

#[test]
fn other_robots_need_an_attachment_and_get_null_closed_forms() {
    let args = [
        "analyze",
        "urdf/iiwa14.urdf",
        "--q",
        "0,0.3,0.8,-0.6,0.1,0.9,0",
        "--plane-angles",
        "0.3,-0.2",
    ];
    let out = assur(&args);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--attach LINK:x,y,z is required"));
    let mut with = args.to_vec();
    with.extend(["--attach", "iiwa_link_4:0,0.05,0.1", "--json"]);
    let v = json(&with);
    assert!(v["det_closed_form"].is_null() && v["factors"].is_null());
    assert!(v["det"].is_f64());
}

#[test]
fn analyze_errors_are_one_line_with_exit_code_2() {
    for (args, needle) in [
        (vec!["--plane-angles", "0.3"], "--plane-angles has 1 values"),
        (vec!["--plane-angles", "0.3,x"], "entry 2 `x` is not a number"),
        (
            vec!["--plane-angles", "0,0", "--attach", "nolink:0,0,0"],
            "no link named `nolink`",
        ),
        (
            vec!["--plane-angles", "0,0", "--attach", "link3:0,0"],
            "expected 3",
        ),
    ] {
        let mut all = vec!["analyze", "urdf/p6r.urdf", "--q", "0,0.3,0.8,-0.6,0.1,0.9,0"];
        all.extend(args);
        let out = assur(&all);
        assert_eq!(out.status.code(), Some(2));
        let err = String::from_utf8(out.stderr).unwrap();
        assert_eq!(err.trim().lines().count(), 1, "{err}");
        assert!(err.contains(needle), "{err} lacks {needle}");
    }
}
