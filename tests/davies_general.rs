//! Davies' method beyond the P6R: a four-bar built in code, the 7-DOF arm with a partial task
//! and several collision chains, and typed errors for ill-posed systems.

mod common;

use assur::davies::graph::{EdgeId, Graph};
use assur::davies::mechanism::Mechanism;
use assur::davies::partition::{Partition, PartitionError, Role};
use assur::davies::solver::{Policy, SolverError, Status};
use assur::davies::system::{RobotSystem, SystemError};
use assur::davies::virtual_chain::{CollisionChain, TaskMask, frame_from_normal};
use assur::io::urdf::{self, LoadOptions};
use assur::spatial::screw;
use common::{Rng, crate_path};
use nalgebra::{DVector, Unit, Vector3};

/// Crank a, coupler b, rocker c, ground d; crank angle θ. Returns the joint points A, B, C, D
/// and the coupler and rocker angles.
fn four_bar(a: f64, b: f64, c: f64, d: f64, theta: f64) -> Option<([Vector3<f64>; 4], f64, f64)> {
    let pa = Vector3::zeros();
    let pd = Vector3::new(d, 0.0, 0.0);
    let pb = Vector3::new(a * theta.cos(), a * theta.sin(), 0.0);
    // C: intersection of the circles |C − B| = b and |C − D| = c (upper branch).
    let bd = pd - pb;
    let l = bd.norm();
    if l > b + c || l < (b - c).abs() {
        return None;
    }
    let x = (b * b - c * c + l * l) / (2.0 * l);
    let h = (b * b - x * x).sqrt();
    let u = bd / l;
    let perp = Vector3::new(-u.y, u.x, 0.0);
    let pc = pb + u * x + perp * h;
    let phi_b = (pc.y - pb.y).atan2(pc.x - pb.x);
    let phi_c = (pc.y - pd.y).atan2(pc.x - pd.x);
    Some(([pa, pb, pc, pd], phi_b, phi_c))
}

#[test]
fn four_bar_velocity_ratio_equals_the_closed_form() {
    let (a, b, c, d) = (0.3, 0.9, 0.7, 1.0);
    let z = Vector3::z_axis();
    let mut checked = 0;
    for i in 0..120 {
        let theta = -std::f64::consts::PI + i as f64 * (2.0 * std::f64::consts::PI / 120.0);
        let Some((p, phi_b, phi_c)) = four_bar(a, b, c, d, theta) else {
            continue;
        };
        // Links: 0 ground, 1 crank, 2 coupler, 3 rocker. Joints A (0→1), B (1→2), C (2→3),
        // D (0→3): one circuit.
        let mut g = Graph::new(4);
        let ja = g.add_edge("A", 0, 1, screw::revolute(&z, &p[0])).unwrap();
        let jb = g.add_edge("B", 1, 2, screw::revolute(&z, &p[1])).unwrap();
        let jc = g.add_edge("C", 2, 3, screw::revolute(&z, &p[2])).unwrap();
        let jd = g.add_edge("D", 0, 3, screw::revolute(&z, &p[3])).unwrap();
        let roles = [
            (ja, Role::Primary),
            (jb, Role::Active),
            (jc, Role::Active),
            (jd, Role::Active),
        ];
        let m = Mechanism::new(g, Partition::new(4, &roles).unwrap()).unwrap();
        assert_eq!(m.circuits.len(), 1);
        let n = m.network_matrix();
        let rates = m.davies(&n, &DVector::from_element(1, 1.0)).unwrap();
        // Secondary order: B, C, D. D's rate is the rocker's angular velocity.
        let ratio = rates[2];
        let closed = a * (theta - phi_b).sin() / (c * (phi_c - phi_b).sin());
        assert!(
            (ratio - closed).abs() < 1e-10 * closed.abs().max(1.0),
            "θ={theta}: {ratio} vs {closed}"
        );
        // The circuit closes.
        let all = DVector::from_vec(vec![1.0, rates[0], rates[1], rates[2]]);
        assert!((&n * all).amax() < 1e-12);
        checked += 1;
    }
    assert!(checked >= 100, "only {checked} crank angles assemble");
}

fn iiwa() -> assur::kinematics::Robot {
    urdf::load(crate_path("urdf/iiwa14.urdf"), &LoadOptions::default()).unwrap()
}

fn chain_on(robot: &assur::kinematics::Robot, link: &str, normal: Vector3<f64>) -> CollisionChain {
    CollisionChain {
        link: robot.link_id(link).unwrap(),
        local_point: Vector3::new(0.0, 0.05, 0.1),
        frame: frame_from_normal(&Unit::new_normalize(normal)),
    }
}

#[test]
fn position_task_on_the_7dof_arm_leaves_4_degrees_for_up_to_4_collision_chains() {
    let robot = iiwa();
    // Joint 7 turns about an axis through the tip point, so a position task alone never sees
    // it: one chain sits on link 7 (attachment off that axis), or K N_sa is singular.
    let links = ["iiwa_link_3", "iiwa_link_4", "iiwa_link_5", "iiwa_link_7"];
    let normals = [
        Vector3::new(1.0, 0.0, 0.0),
        Vector3::new(0.0, 1.0, 0.2),
        Vector3::new(-0.3, 0.0, 1.0),
        Vector3::new(0.5, -1.0, 0.0),
    ];
    assert_eq!(robot.dof() - TaskMask::POSITION.count(), 4);
    let q = [0.3, 0.7, -0.4, -1.2, 0.5, 0.8, -0.3];
    let k = robot.forward(&q).unwrap();
    let mut rng = Rng::new(5);
    // Four collision chains use the four degrees of redundancy; fewer or more are rejected
    // (constraint_count_must_match_the_active_joints).
    let m = 4;
    let chains: Vec<_> = (0..m).map(|i| chain_on(&robot, links[i], normals[i])).collect();
    let mut sys = RobotSystem::new(&robot, TaskMask::POSITION, chains.clone()).unwrap();
    sys.update(&robot, &k);
    let a = sys.analyze().unwrap();
    assert_eq!(a.kn_sa.shape(), (7, 7));
    // Task block: 3 reciprocal screws (forces through the tip point), one per collision chain.
    assert_eq!(a.annihilator.blocks[0].reciprocal.len(), 3);
    assert!(a.annihilator.blocks[1..].iter().all(|b| b.reciprocal.len() == 1));
    for _ in 0..20 {
        let v: Vec<f64> = (0..3).map(|_| rng.uniform(-0.1, 0.1)).collect();
        let z: Vec<f64> = (0..m).map(|_| rng.uniform(-0.05, 0.05)).collect();
        let qdot_p = sys.primary_rates(&v, &z).unwrap();
        let sol = a.solve(&qdot_p, &Policy::default()).unwrap();
        assert_eq!(sol.status, Status::Regular);
        let all = sys.mechanism.all_rates(&a.n, &qdot_p, &sol.rates);
        assert!((&a.n * &all).amax() < 1e-10);
        // The tip point moves with the commanded velocity; each attachment point moves along
        // its normal at the commanded ż_c.
        let tip = robot.tip_pose(&k).translation.vector;
        let vt = robot.point_jacobian(&k, robot.tip, &tip) * &sol.rates;
        assert!((vt - Vector3::from_column_slice(&v)).amax() < 1e-10);
        for (i, c) in chains.iter().enumerate() {
            let p = sys.attachment(&robot, &k, i);
            let vp = robot.point_jacobian(&k, c.link, &p) * &sol.rates;
            assert!((c.frame.matrix().column(2).dot(&vp) - z[i]).abs() < 1e-10);
        }
    }
}

#[test]
fn constraint_count_must_match_the_active_joints() {
    let robot = iiwa();
    let normals = [
        Vector3::x(),
        Vector3::y(),
        Vector3::z(),
        -Vector3::x(),
        -Vector3::y(),
    ];
    for m in [0usize, 1, 2, 3, 5] {
        let chains: Vec<_> = (0..m)
            .map(|i| chain_on(&robot, "iiwa_link_4", normals[i]))
            .collect();
        match RobotSystem::new(&robot, TaskMask::POSITION, chains) {
            Err(SystemError::Solver(SolverError::NotSquare {
                constraint_rows,
                active_joints,
            })) => {
                assert_eq!((constraint_rows, active_joints), (3 + m, 7));
                let msg = SolverError::NotSquare {
                    constraint_rows,
                    active_joints,
                }
                .to_string();
                assert!(msg.contains(&format!("{} constraint rows for 7 active joints", 3 + m)));
            }
            other => panic!("{m} chains: expected NotSquare, got {other:?}"),
        }
    }
    // A full pose task on the 7-DOF arm takes exactly one collision chain.
    assert!(
        RobotSystem::new(
            &robot,
            TaskMask::POSE,
            vec![chain_on(&robot, "iiwa_link_4", Vector3::z())]
        )
        .is_ok()
    );
    assert!(RobotSystem::new(&robot, TaskMask::POSE, vec![]).is_err());
}

#[test]
fn a_joint_given_two_roles_is_an_error() {
    let e = Partition::new(
        3,
        &[
            (EdgeId(0), Role::Primary),
            (EdgeId(1), Role::Active),
            (EdgeId(0), Role::Passive),
        ],
    );
    assert_eq!(
        e.unwrap_err(),
        PartitionError::TwoRoles {
            edge: EdgeId(0),
            first: Role::Primary,
            second: Role::Passive
        }
    );
    assert_eq!(
        Partition::new(2, &[(EdgeId(0), Role::Primary)]).unwrap_err(),
        PartitionError::NoRole(EdgeId(1))
    );
}

#[test]
fn mismatched_lengths_and_non_finite_input_are_errors() {
    let robot = iiwa();
    let mut sys = RobotSystem::new(
        &robot,
        TaskMask::POSE,
        vec![chain_on(&robot, "iiwa_link_4", Vector3::z())],
    )
    .unwrap();
    // Before the first update every screw is zero: the analysis says the system is not square.
    assert!(matches!(
        sys.analyze(),
        Err(SystemError::Solver(SolverError::NotSquare { .. }))
    ));
    sys.update(
        &robot,
        &robot.forward(&[0.3, 0.7, -0.4, -1.2, 0.5, 0.8, -0.3]).unwrap(),
    );
    assert!(matches!(
        sys.primary_rates(&[0.0; 5], &[0.0]),
        Err(SolverError::LengthMismatch {
            what: "task rates",
            expected: 6,
            got: 5
        })
    ));
    assert!(matches!(
        sys.primary_rates(&[0.0; 6], &[]),
        Err(SolverError::LengthMismatch {
            what: "z_c rates",
            expected: 1,
            got: 0
        })
    ));
    assert!(matches!(
        sys.primary_rates(&[0.0, f64::NAN, 0.0, 0.0, 0.0, 0.0], &[0.0]),
        Err(SolverError::NonFinite(_))
    ));
    let a = sys.analyze().unwrap();
    assert!(matches!(
        a.solve(&DVector::zeros(3), &Policy::default()),
        Err(SolverError::LengthMismatch { .. })
    ));
    let mut bad = DVector::zeros(7);
    bad[2] = f64::INFINITY;
    assert!(matches!(
        a.solve(&bad, &Policy::default()),
        Err(SolverError::NonFinite(_))
    ));
    // A non-square matrix handed straight to the solver.
    let rect = nalgebra::DMatrix::<f64>::zeros(6, 7);
    assert_eq!(
        assur::davies::solver::solve(&rect, &DVector::zeros(6), &Policy::default()).unwrap_err(),
        SolverError::NotSquare {
            constraint_rows: 6,
            active_joints: 7
        }
    );
    // A robot posture with NaN.
    assert!(robot.forward(&[0.0, f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0]).is_err());
    // A collision chain with a non-finite point.
    let mut c = chain_on(&robot, "iiwa_link_4", Vector3::z());
    c.local_point.x = f64::NAN;
    assert!(matches!(
        RobotSystem::new(&robot, TaskMask::POSE, vec![c]),
        Err(SystemError::NonFiniteChain(0))
    ));
}
