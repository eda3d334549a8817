//! The seed's P6R system: the general Davies/annihilator solver against the closed form of
//! Eq. 31 (corrected), the singular families, circuit closure and the Eq. 12 cross-check.

mod common;

use assur::davies::p6r::{self, Dims, Family};
use assur::davies::solver::{Policy, Status};
use assur::davies::system::RobotSystem;
use assur::davies::virtual_chain::TaskMask;
use common::{Rng, random_dims};

fn seed_system(dims: &Dims, theta_x: f64, theta_y: f64) -> (assur::kinematics::Robot, RobotSystem) {
    let robot = assur::io::urdf::p6r(dims).unwrap();
    let chain = p6r::elbow_chain(&robot, theta_x, theta_y).unwrap();
    let sys = RobotSystem::new(&robot, TaskMask::POSE, vec![chain]).unwrap();
    (robot, sys)
}

fn random_q(rng: &mut Rng) -> [f64; 7] {
    let mut q = [0.0; 7];
    q[0] = rng.uniform(-1.0, 1.0);
    for v in q.iter_mut().skip(1) {
        *v = rng.uniform(-std::f64::consts::PI, std::f64::consts::PI);
    }
    q
}

#[test]
fn general_det_equals_closed_form_over_1000_random_cases() {
    let mut rng = Rng::new(31);
    let mut worst = 0.0f64;
    for _ in 0..1000 {
        let dims = random_dims(&mut rng);
        let (tx, ty) = (rng.uniform(-1.4, 1.4), rng.uniform(-1.4, 1.4));
        let q = random_q(&mut rng);
        let (robot, mut sys) = seed_system(&dims, tx, ty);
        let k = robot.forward(&q).unwrap();
        sys.update(&robot, &k);
        let a = sys.analyze().unwrap();
        let det = a.kn_sa.determinant();
        let closed = p6r::det_closed_form(&dims, &q, tx, ty);
        let rel = (det - closed).abs() / closed.abs().max(1e-300);
        worst = worst.max(rel);
        assert!(
            rel < 1e-9,
            "det {det:e} vs closed form {closed:e} (rel {rel:e}) at q={q:?} dims={dims:?}"
        );
    }
    eprintln!("worst relative difference over 1000 cases: {worst:e}");
}

/// Exact postures of each singular family (reference dimensions) with the plane angles used.
fn family_postures() -> Vec<(Family, [f64; 7], f64, f64)> {
    let d = Dims::REFERENCE;
    // a2 + a3 c3 + a4 c34 = 0: pick θ3, solve c34.
    let t3: f64 = 2.5;
    let c34 = -(d.a2 + d.a3 * t3.cos()) / d.a4;
    let t4 = c34.acos() - t3;
    vec![
        (
            Family::ElbowAligned,
            [0.2, 0.4, 0.0, 0.7, 0.3, 0.9, -0.2],
            0.3,
            -0.4,
        ),
        (
            Family::WristAligned,
            [0.1, -0.3, 0.8, -0.5, 0.6, 0.0, 0.4],
            0.3,
            -0.4,
        ),
        (
            Family::WristCentreOnAxis2,
            [-0.3, 0.5, t3, t4, 0.2, 1.1, 0.3],
            0.3,
            -0.4,
        ),
        // u = ẑ (θx = θy = 0) and θ2 = 0: y4 = (−s34, c34, 0) ⟂ u.
        (
            Family::CollisionDirectionUnreachable,
            [0.0, 0.0, 0.9, 0.4, 0.2, 1.0, 0.1],
            0.0,
            0.0,
        ),
    ]
}

#[test]
fn each_singular_family_has_zero_det_and_the_solver_reacts() {
    let d = Dims::REFERENCE;
    for (family, q, tx, ty) in family_postures() {
        let f = p6r::factors(&d, &q, tx, ty);
        assert_eq!(
            p6r::families(&f, 1e-12).iter().collect::<Vec<_>>(),
            vec![family],
            "{f:?}"
        );
        let (robot, mut sys) = seed_system(&d, tx, ty);
        sys.update(&robot, &robot.forward(&q).unwrap());
        let a = sys.analyze().unwrap();
        let det = a.kn_sa.determinant();
        assert!(det.abs() < 1e-12, "{family:?}: det {det:e}");
        let qdot_p = sys
            .primary_from_twist(&[0.05, -0.02, 0.03, 0.1, 0.0, -0.1], &[0.02])
            .unwrap();
        let stop = a.solve(&qdot_p, &Policy::Stop { threshold: 1e-6 }).unwrap();
        assert_eq!(stop.status, Status::Singular, "{family:?}");
        assert!(stop.rates.iter().all(|x| *x == 0.0));
        assert!(stop.monitor.sigma_min < 1e-12 && stop.monitor.condition.is_some_and(f64::is_finite));
        let damp = a
            .solve(
                &qdot_p,
                &Policy::Damp {
                    threshold: 1e-3,
                    max_damping: 0.05,
                },
            )
            .unwrap();
        match damp.status {
            Status::Damped { damping } => assert!(damping > 0.04 && damping <= 0.05, "{damping}"),
            s => panic!("{family:?}: expected damping, got {s:?}"),
        }
        assert!(damp.rates.iter().all(|x| x.is_finite()));
        assert!(
            damp.rates.norm() < 100.0,
            "damped rates stay bounded: {}",
            damp.rates.norm()
        );
    }
}

#[test]
fn solution_closes_every_circuit_and_equals_the_davies_solve() {
    let mut rng = Rng::new(12);
    let d = Dims::REFERENCE;
    let mut worst_closure = 0.0f64;
    let mut worst_davies = 0.0f64;
    for _ in 0..300 {
        let (tx, ty) = (rng.uniform(-1.2, 1.2), rng.uniform(-1.2, 1.2));
        let q = random_q(&mut rng);
        let (robot, mut sys) = seed_system(&d, tx, ty);
        sys.update(&robot, &robot.forward(&q).unwrap());
        let a = sys.analyze().unwrap();
        let twist: [f64; 6] = std::array::from_fn(|_| rng.uniform(-0.2, 0.2));
        let qdot_p = sys.primary_from_twist(&twist, &[rng.uniform(-0.1, 0.1)]).unwrap();
        let sol = a.solve(&qdot_p, &Policy::Stop { threshold: 1e-9 }).unwrap();
        assert_eq!(sol.status, Status::Regular);
        let all = sys.mechanism.all_rates(&a.n, &qdot_p, &sol.rates);
        let residual = (&a.n * &all).amax();
        // N_s is 12 × 12 here (7 robot joints and 5 passive virtual joints): Eq. 12 applies.
        let davies = sys.mechanism.davies(&a.n, &qdot_p).unwrap();
        let diff = (davies.rows(0, 7) - &sol.rates).amax();
        // Scale by the rates' size: near-singular random postures have large rates.
        let scale = sol.rates.amax().max(1.0);
        worst_closure = worst_closure.max(residual / scale);
        worst_davies = worst_davies.max(diff / scale);
        assert!(residual < 1e-10 * scale, "N q̇ = {residual:e}");
        assert!(diff < 1e-10 * scale, "Eq. 12 vs Eq. 18: {diff:e}");
    }
    eprintln!("worst |N q̇|: {worst_closure:e}, worst Eq. 12 vs Eq. 18: {worst_davies:e}");
}

#[test]
fn reciprocal_screw_is_the_unit_force_along_the_plane_normal_through_the_elbow() {
    let d = Dims::REFERENCE;
    let (tx, ty) = (0.4, -0.25);
    let (robot, mut sys) = seed_system(&d, tx, ty);
    let q = [0.1, 0.3, 0.8, -0.6, 0.1, 0.9, 0.0];
    let k = robot.forward(&q).unwrap();
    sys.update(&robot, &k);
    let a = sys.analyze().unwrap();
    let block = &a.annihilator.blocks[1];
    assert_eq!(block.reciprocal.len(), 1);
    let w = block.reciprocal[0];
    let n = p6r::plane_normal(tx, ty);
    let p = sys.attachment(&robot, &k, 0);
    let expected = assur::spatial::screw::stack(&p.cross(&n), &n);
    assert!((w - expected).amax() < 1e-12, "{w} vs {expected}");
    // The extra row of K N_sa is n · (velocity of p per joint rate).
    let jp = robot.point_jacobian(&k, sys.collisions[0].link, &p);
    let row = n.transpose() * jp;
    assert!((a.kn_sa.row(6) - row).amax() < 1e-12);
    assert_eq!(a.annihilator.k.shape(), (7, 12));
}

#[test]
fn annihilator_removes_every_passive_column() {
    // Eq. 15, K N_sp = 0, checked here in release builds too (mechanism.rs also asserts it in
    // debug builds), for the full-pose seed system and a position-only task.
    let mut rng = Rng::new(15);
    let d = Dims::REFERENCE;
    let mut worst = 0.0f64;
    for i in 0..300 {
        let (tx, ty) = (rng.uniform(-1.2, 1.2), rng.uniform(-1.2, 1.2));
        let q = random_q(&mut rng);
        let robot = assur::io::urdf::p6r(&d).unwrap();
        let chain = p6r::elbow_chain(&robot, tx, ty).unwrap();
        let (mask, chains) = if i % 2 == 0 {
            (TaskMask::POSE, vec![chain])
        } else {
            let mut other = chain.clone();
            other.link = robot.link_id("link5").unwrap();
            (TaskMask::POSITION, vec![chain, other])
        };
        let mut sys = RobotSystem::redundant(&robot, mask, chains).unwrap();
        sys.update(&robot, &robot.forward(&q).unwrap());
        let a = sys.mechanism.analyze();
        let kn_sp =
            &a.annihilator.k * assur::davies::mechanism::columns(&a.n, &sys.mechanism.partition.passive);
        worst = worst.max(kn_sp.amax());
    }
    assert!(worst < 1e-12, "max |K N_sp| = {worst:e}");
}
