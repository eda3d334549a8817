//! Forward kinematics by screws against the URDF's own transform chain, Table 1, and the
//! Jacobian and point velocities against finite differences.

mod common;

use assur::io::urdf::{self, LoadOptions};
use assur::kinematics::Robot;
use assur::spatial::screw::{self, Screw};
use common::{Rng, crate_path, pose_diff, random_posture, urdf_chain_fk};
use nalgebra::Vector3;

fn load(rel: &str) -> (Robot, urdf_rs::Robot) {
    let path = crate_path(rel);
    let robot = urdf::load(&path, &LoadOptions::default()).expect("loads");
    let raw = urdf_rs::read_file(&path).expect("urdf-rs reads it");
    (robot, raw)
}

fn fk_matches_urdf_chain(rel: &str, seed: u64) {
    let (robot, raw) = load(rel);
    let mut rng = Rng::new(seed);
    let mut k = robot.workspace();
    let mut worst = 0.0f64;
    for _ in 0..500 {
        let q = random_posture(&robot, &mut rng);
        robot.update(&q, &mut k).unwrap();
        // Every link of the chain, not only the tip.
        for (i, link) in robot.links.iter().enumerate() {
            let q_upto = &q[..link.body];
            let reference = urdf_chain_fk(&raw, &link.name, q_upto);
            let ours = robot.link_pose(&k, assur::kinematics::LinkId(i));
            worst = worst.max(pose_diff(&ours, &reference));
        }
    }
    assert!(worst < 1e-12, "{rel}: worst FK difference {worst:e}");
}

#[test]
fn p6r_fk_by_screws_equals_urdf_chain_at_500_postures() {
    fk_matches_urdf_chain("urdf/p6r.urdf", 1);
}

#[test]
fn iiwa_fk_by_screws_equals_urdf_chain_at_500_postures() {
    fk_matches_urdf_chain("urdf/iiwa14.urdf", 2);
}

/// Table 1 gives s_i and s_oi in the frame at the wrist centre; the base frame sits at the
/// rail joint, `(a2 + a3 + a4, 0, −d4)` away from it.
#[test]
fn p6r_zero_posture_screws_equal_table_1() {
    let (robot, _) = load("urdf/p6r.urdf");
    let (a2, a3, a4, d4) = (0.60, 0.50, 0.30, 0.10);
    let shift = Vector3::new(a2 + a3 + a4, 0.0, -d4);
    let table: [([f64; 3], [f64; 3], bool); 7] = [
        ([0.0, -1.0, 0.0], [-(a2 + a3 + a4), 0.0, d4], true),
        ([0.0, -1.0, 0.0], [-(a2 + a3 + a4), 0.0, d4], false),
        ([0.0, 0.0, 1.0], [-(a3 + a4), 0.0, d4], false),
        ([0.0, 0.0, 1.0], [-a4, 0.0, d4], false),
        ([1.0, 0.0, 0.0], [0.0, 0.0, 0.0], false),
        ([0.0, 0.0, 1.0], [0.0, 0.0, 0.0], false),
        ([1.0, 0.0, 0.0], [0.0, 0.0, 0.0], false),
    ];
    let k = robot.workspace();
    for (i, (s, s0, prismatic)) in table.iter().enumerate() {
        let s = Vector3::from(*s);
        let s0 = Vector3::from(*s0) + shift;
        let expected: Screw = if *prismatic {
            screw::stack(&Vector3::zeros(), &s)
        } else {
            screw::stack(&s, &s0.cross(&s))
        };
        let got = k.screws.column(i);
        assert!(
            (got - expected).abs().max() < 1e-12,
            "joint {}: {got} vs {expected}",
            i + 1
        );
        assert!((robot.joints[i].screw - expected).abs().max() < 1e-12);
    }
    // The wrist centre at (a2 + a3 + a4, 0, −d4).
    let wc = robot
        .link_pose(&k, robot.link_id("link5").unwrap())
        .translation
        .vector;
    assert!((wc - shift).norm() < 1e-12);
}

fn fd_jacobian_check(rel: &str, seed: u64) {
    let (robot, _) = load(rel);
    let mut rng = Rng::new(seed);
    let h = 1e-6;
    for _ in 0..50 {
        let q = random_posture(&robot, &mut rng);
        let k = robot.forward(&q).unwrap();
        let tip = robot.tip_pose(&k);
        for i in 0..robot.dof() {
            let mut qp = q.clone();
            let mut qm = q.clone();
            qp[i] += h;
            qm[i] -= h;
            let tp = robot.tip_pose(&robot.forward(&qp).unwrap());
            let tm = robot.tip_pose(&robot.forward(&qm).unwrap());
            // Spatial twist from the derivative of T: [ω]× = Ṙ Rᵀ, v = ṗ − ω × p.
            let rdot = (tp.rotation.matrix() - tm.rotation.matrix()) / (2.0 * h);
            let wx = rdot * tip.rotation.matrix().transpose();
            let w = Vector3::new(wx[(2, 1)], wx[(0, 2)], wx[(1, 0)]);
            let pdot = (tp.translation.vector - tm.translation.vector) / (2.0 * h);
            let v = pdot - w.cross(&tip.translation.vector);
            let fd = screw::stack(&w, &v);
            let col = k.screws.column(i);
            assert!((col - fd).abs().max() < 1e-6, "{rel} joint {i}: {col} vs {fd}");
        }
        // Point velocity of a point on every link.
        let qdot: Vec<f64> = (0..robot.dof()).map(|_| rng.uniform(-1.0, 1.0)).collect();
        for (li, _) in robot.links.iter().enumerate() {
            let link = assur::kinematics::LinkId(li);
            let local = Vector3::new(
                rng.uniform(-0.2, 0.2),
                rng.uniform(-0.2, 0.2),
                rng.uniform(-0.2, 0.2),
            );
            let v = robot.point_velocity(&k, link, &local, &qdot).unwrap();
            let step = |sign: f64| {
                let qs: Vec<f64> = q.iter().zip(&qdot).map(|(a, b)| a + sign * h * b).collect();
                robot.point_on_link(&robot.forward(&qs).unwrap(), link, &local)
            };
            let fd = (step(1.0) - step(-1.0)) / (2.0 * h);
            assert!((v - fd).norm() < 1e-6, "{rel} link {li}: {v} vs {fd}");
            // The point Jacobian gives the same velocity.
            let p = robot.point_on_link(&k, link, &local);
            let jp = robot.point_jacobian(&k, link, &p);
            let vj = jp * nalgebra::DVector::from_column_slice(&qdot);
            assert!((vj - v).norm() < 1e-12);
        }
    }
}

#[test]
fn jacobian_and_point_velocities_match_finite_differences_p6r() {
    fd_jacobian_check("urdf/p6r.urdf", 3);
}

#[test]
fn jacobian_and_point_velocities_match_finite_differences_iiwa() {
    fd_jacobian_check("urdf/iiwa14.urdf", 4);
}

#[test]
fn tip_twist_is_the_jacobian_times_rates() {
    let (robot, _) = load("urdf/iiwa14.urdf");
    let q = vec![0.1, -0.4, 0.3, 1.1, -0.2, 0.5, 0.9];
    let qdot = vec![0.3, 0.2, -0.1, 0.4, 0.5, -0.6, 0.7];
    let k = robot.forward(&q).unwrap();
    let t = robot.tip_twist(&k, &qdot).unwrap();
    let j = &k.screws * nalgebra::DVector::from_column_slice(&qdot);
    assert!((t - j).norm() < 1e-14);
}

#[test]
fn wrong_length_and_non_finite_postures_are_typed_errors() {
    let (robot, _) = load("urdf/p6r.urdf");
    assert_eq!(
        robot.forward(&[0.0; 3]).unwrap_err(),
        assur::kinematics::KinematicsError::WrongLength {
            what: "q",
            expected: 7,
            got: 3
        }
    );
    let mut q = vec![0.0; 7];
    q[4] = f64::NAN;
    match robot.forward(&q).unwrap_err() {
        assur::kinematics::KinematicsError::NonFinite { index, joint, .. } => {
            assert_eq!(index, 4);
            assert_eq!(joint, "j5");
        }
        e => panic!("unexpected {e}"),
    }
}
