//! Real-world URDF features load unchanged; bad URDFs give typed errors naming the element.

mod common;

use assur::io::urdf::{self, LoadOptions, UrdfError};
use assur::io::urdf_xml::XmlError;
use assur::kinematics::{Geometry, JointKind, Kinematics, LinkId, Robot};
use common::{Rng, crate_path, pose_diff};

const TREE: &str = "tests/fixtures/demo_pkg/urdf/torso_two_arms.urdf";

fn opts(base: Option<&str>, tip: Option<&str>) -> LoadOptions {
    LoadOptions {
        base: base.map(String::from),
        tip: tip.map(String::from),
        ..Default::default()
    }
}

#[test]
fn tree_robot_needs_a_tip_and_names_the_leaves() {
    match urdf::load(crate_path(TREE), &LoadOptions::default()).unwrap_err() {
        UrdfError::AmbiguousTip { base, leaves } => {
            assert_eq!(base, "world");
            for l in ["camera", "l_finger_a_link", "l_finger_b_link", "r_hand"] {
                assert!(leaves.contains(&l.to_string()), "{leaves:?}");
            }
        }
        e => panic!("unexpected {e}"),
    }
}

#[test]
fn branch_to_the_left_finger_loads_with_meshes_fixed_links_and_continuous_joint() {
    let robot = urdf::load(crate_path(TREE), &opts(None, Some("l_finger_a_link"))).unwrap();
    let names: Vec<&str> = robot.joints.iter().map(|j| j.name.as_str()).collect();
    assert_eq!(
        names,
        ["torso_lift", "l_shoulder", "l_elbow", "l_wrist", "l_finger_a"]
    );
    assert_eq!(robot.joints[0].kind, JointKind::Prismatic);
    // The axis "0 0 2" is normalised.
    assert!((robot.joints[0].axis.norm() - 1.0).abs() < 1e-15);
    let elbow = &robot.joints[2];
    assert!(elbow.continuous && elbow.limits.lower.is_infinite() && elbow.limits.upper.is_infinite());
    // The camera hangs on a fixed joint of the chest: it moves with the lift.
    let camera = robot.link(robot.link_id("camera").unwrap());
    assert_eq!(camera.body, 1);
    // package:// visual and relative collision meshes resolve to the same file.
    let torso = robot.link(robot.link_id("torso").unwrap());
    let path_of = |g: &Geometry| match g {
        Geometry::Mesh { path, .. } => path.clone(),
        _ => None,
    };
    let visual = path_of(&torso.visuals[0].geometry).expect("package:// resolved");
    let collision = path_of(&torso.collisions[0].geometry).expect("relative path resolved");
    assert_eq!(visual.canonicalize().unwrap(), collision.canonicalize().unwrap());
    // The missing camera mesh is a warning, not an error; off-chain branches are reported.
    assert!(
        robot.warnings.iter().any(|w| w.contains("missing_camera.dae")),
        "{:?}",
        robot.warnings
    );
    assert!(
        robot.warnings.iter().any(|w| w.contains("r_shoulder")),
        "{:?}",
        robot.warnings
    );
    // Links without geometry load.
    assert!(robot.link(robot.link_id("chest").unwrap()).collisions.is_empty());
}

#[test]
fn tree_robot_fk_equals_urdf_chain() {
    let path = crate_path(TREE);
    let raw = urdf_rs::read_file(&path).unwrap();
    let mut rng = Rng::new(9);
    for tip in ["l_finger_a_link", "r_hand", "camera"] {
        let robot = urdf::load(&path, &opts(None, Some(tip))).unwrap();
        for _ in 0..100 {
            let q = common::random_posture(&robot, &mut rng);
            let k = robot.forward(&q).unwrap();
            // Every link, including those behind off-chain joints (held at 0, or at the limit
            // nearest 0).
            let value = |j: &urdf_rs::Joint| match robot.joint_id(&j.name) {
                Ok(id) => q[id.0],
                Err(_) => 0.0_f64.clamp(j.limit.lower, j.limit.upper),
            };
            for (i, l) in robot.links.iter().enumerate() {
                let d = pose_diff(
                    &robot.link_pose(&k, LinkId(i)),
                    &common::urdf_tree_fk(&raw, &l.name, value),
                );
                assert!(d < 1e-12, "{tip}/{}: {d:e}", l.name);
            }
        }
    }
}

#[test]
fn base_other_than_root_puts_the_base_frame_there() {
    let robot = urdf::load(crate_path(TREE), &opts(Some("chest"), Some("r_hand"))).unwrap();
    assert_eq!(robot.dof(), 2);
    assert_eq!(robot.link(robot.base).name, "chest");
    let k = robot.forward(&[0.0, 0.0]).unwrap();
    let hand = robot.tip_pose(&k).translation.vector;
    // r_shoulder at (0, −0.25, 0.1) in the chest frame, rotated +90° about x, then 0.3 along z.
    assert!(
        (hand - nalgebra::Vector3::new(0.0, -0.25 - 0.3, 0.1)).norm() < 1e-6,
        "{hand}"
    );
}

#[test]
fn mimic_joint_in_the_chain_is_a_typed_error() {
    match urdf::load(crate_path(TREE), &opts(None, Some("l_finger_b_link"))).unwrap_err() {
        UrdfError::MimicInChain { joint, source_joint } => {
            assert_eq!(
                (joint.as_str(), source_joint.as_str()),
                ("l_finger_b", "l_finger_a")
            );
        }
        e => panic!("unexpected {e}"),
    }
}

#[test]
fn unknown_base_or_tip_and_tip_not_below_base() {
    let path = crate_path(TREE);
    assert!(
        matches!(urdf::load(&path, &opts(Some("nope"), None)), Err(UrdfError::UnknownBase { name, .. }) if name == "nope")
    );
    assert!(
        matches!(urdf::load(&path, &opts(None, Some("nope"))), Err(UrdfError::UnknownTip { name, .. }) if name == "nope")
    );
    assert!(matches!(
        urdf::load(&path, &opts(Some("r_upper"), Some("l_hand"))),
        Err(UrdfError::TipNotBelowBase { .. })
    ));
}

fn wrap(body: &str) -> String {
    format!("<?xml version=\"1.0\"?><robot name=\"bad\">{body}</robot>")
}

fn rev(name: &str, parent: &str, child: &str, extra: &str) -> String {
    format!(
        "<joint name=\"{name}\" type=\"revolute\"><parent link=\"{parent}\"/><child link=\"{child}\"/>{extra}<limit lower=\"-1\" upper=\"1\" effort=\"1\" velocity=\"1\"/></joint>"
    )
}

fn load_err(body: &str) -> UrdfError {
    urdf::load_str(&wrap(body), None, &LoadOptions::default()).unwrap_err()
}

#[test]
fn malformed_xml() {
    let e = urdf::load_str(
        "<robot name=\"x\"><link name=\"a\"></robot>",
        None,
        &LoadOptions::default(),
    )
    .unwrap_err();
    // Refused by the XML check, with the line and column.
    assert!(
        matches!(&e, UrdfError::Xml(x) if matches!(**x, XmlError::Malformed { .. })),
        "{e}"
    );
    assert!(e.to_string().contains("1:"), "{e}");
}

#[test]
fn link_reached_twice() {
    let body = format!(
        "<link name=\"a\"/><link name=\"b\"/><link name=\"c\"/>{}{}{}",
        rev("j1", "a", "b", ""),
        rev("j2", "a", "c", ""),
        rev("j3", "c", "b", "")
    );
    match load_err(&body) {
        UrdfError::LinkReachedTwice { link, first, second } => {
            assert_eq!(
                (link.as_str(), first.as_str(), second.as_str()),
                ("b", "j1", "j3")
            );
        }
        e => panic!("unexpected {e}"),
    }
}

#[test]
fn link_not_reachable_from_the_root() {
    let body = format!(
        "<link name=\"root\"/><link name=\"a\"/><link name=\"x\"/><link name=\"y\"/>{}{}{}",
        rev("j0", "root", "a", ""),
        rev("j1", "x", "y", ""),
        rev("j2", "y", "x", "")
    );
    match load_err(&body) {
        UrdfError::Unreachable(links) => assert_eq!(links, ["x", "y"]),
        e => panic!("unexpected {e}"),
    }
}

#[test]
fn two_roots() {
    let body = format!(
        "<link name=\"a\"/><link name=\"b\"/><link name=\"c\"/>{}",
        rev("j1", "a", "b", "")
    );
    match load_err(&body) {
        UrdfError::MultipleRoots(r) => assert_eq!(r, ["a", "c"]),
        e => panic!("unexpected {e}"),
    }
}

#[test]
fn undefined_link() {
    let body = format!("<link name=\"a\"/>{}", rev("j1", "a", "ghost", ""));
    assert!(
        matches!(load_err(&body), UrdfError::UndefinedLink { joint, role: "child", link } if joint == "j1" && link == "ghost")
    );
}

#[test]
fn floating_and_planar_joints_in_the_chain() {
    for kind in ["floating", "planar"] {
        let body = format!(
            "<link name=\"a\"/><link name=\"b\"/><joint name=\"free\" type=\"{kind}\"><parent link=\"a\"/><child link=\"b\"/></joint>"
        );
        match load_err(&body) {
            UrdfError::UnsupportedJoint { joint, kind: k } => assert_eq!((joint.as_str(), k), ("free", kind)),
            e => panic!("unexpected {e}"),
        }
    }
}

#[test]
fn zero_length_axis() {
    let body = format!(
        "<link name=\"a\"/><link name=\"b\"/>{}",
        rev("j1", "a", "b", "<axis xyz=\"0 0 0\"/>")
    );
    assert!(matches!(load_err(&body), UrdfError::ZeroAxis(j) if j == "j1"));
}

#[test]
fn nan_and_inf_in_an_origin() {
    for bad in ["nan", "inf"] {
        let origin = format!("<origin xyz=\"0 {bad} 0\"/>");
        let body = format!(
            "<link name=\"a\"/><link name=\"b\"/>{}",
            rev("j1", "a", "b", &origin)
        );
        // The XML check names the element, its joint, the attribute and the text.
        let e = load_err(&body);
        let UrdfError::Xml(x) = &e else {
            panic!("unexpected {e}");
        };
        match x.as_ref() {
            XmlError::BadNumber {
                element,
                name,
                attribute,
                value,
                ..
            } => {
                assert_eq!(element, "origin");
                assert_eq!(name, " of joint `j1`");
                assert_eq!(attribute, "xyz");
                assert_eq!(value, &format!("0 {bad} 0"));
            }
            e => panic!("unexpected {e}"),
        }
    }
}

#[test]
fn inverted_limits_and_bad_geometry() {
    let body = "<link name=\"a\"/><link name=\"b\"/><joint name=\"j1\" type=\"revolute\"><parent link=\"a\"/><child link=\"b\"/><limit lower=\"1\" upper=\"-1\" effort=\"1\" velocity=\"1\"/></joint>";
    assert!(matches!(load_err(body), UrdfError::InvertedLimits { joint, .. } if joint == "j1"));
    let body = format!(
        "<link name=\"a\"><collision><geometry><sphere radius=\"-0.1\"/></geometry></collision></link><link name=\"b\"/>{}",
        rev("j1", "a", "b", "")
    );
    assert!(
        matches!(load_err(&body), UrdfError::BadGeometry { link, what: "sphere radius", .. } if link == "a")
    );
}

const PANDA: &str = "urdf/example-robot-data/robots/panda_description/urdf/panda.urdf";

fn panda(held: &[(&str, f64)]) -> Result<Robot, UrdfError> {
    urdf::load(
        crate_path(PANDA),
        &LoadOptions {
            tip: Some("panda_hand".into()),
            held: held.iter().map(|(n, v)| (n.to_string(), *v)).collect(),
            ..Default::default()
        },
    )
}

/// Links behind off-chain joints (the Panda's fingers) are kept, held at 0 or at the value
/// given, and move with their parent; the mimic finger follows its source.
#[test]
fn off_chain_fingers_are_held_and_move_with_the_hand() {
    let open = panda(&[("panda_finger_joint1", 0.03)]).unwrap();
    let closed = panda(&[]).unwrap();
    assert_eq!(open.dof(), 7);
    let q = [0.3, -0.5, 0.2, -2.0, 0.1, 1.6, 0.7];
    let (ko, kc) = (open.forward(&q).unwrap(), closed.forward(&q).unwrap());
    let hand = |r: &Robot, k: &Kinematics| r.link_pose(k, r.link_id("panda_hand").unwrap());
    let finger =
        |r: &Robot, k: &Kinematics, n: &str| r.link_pose(k, r.link_id(n).unwrap()).translation.vector;
    assert!(pose_diff(&hand(&open, &ko), &hand(&closed, &kc)) < 1e-12);
    for name in ["panda_leftfinger", "panda_rightfinger"] {
        let moved = (finger(&open, &ko, name) - finger(&closed, &kc, name)).norm();
        assert!((moved - 0.03).abs() < 1e-12, "{name} moved {moved}");
    }
    // The two fingers open away from each other.
    let gap = |r: &Robot, k: &Kinematics| {
        (finger(r, k, "panda_leftfinger") - finger(r, k, "panda_rightfinger")).norm()
    };
    assert!((gap(&open, &ko) - gap(&closed, &kc) - 0.06).abs() < 1e-12);
}

#[test]
fn held_values_are_checked_by_name() {
    let e = panda(&[("panda_finger_joint1", 1.0)]).unwrap_err();
    assert!(matches!(e, UrdfError::HeldOutsideLimits { .. }), "{e}");
    assert!(e.to_string().contains("panda_finger_joint1"), "{e}");
    let e = panda(&[("panda_joint1", 0.1)]).unwrap_err();
    assert!(matches!(e, UrdfError::NotHeld(..)), "{e}");
    assert!(e.to_string().contains("panda_finger_joint2"), "{e}");
}
