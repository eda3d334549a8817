//! The seed's P6R system: the general Davies/annihilator solver against the closed form of
//! Eq. 31 (corrected), the singular families, circuit closure and the Eq. 12 cross-check.

mod common;

use assur::p6r::{self, Dims, Family};
use assur::solver::{Policy, Status};
use assur::system::RobotSystem;
use assur::virtual_chain::TaskMask;
use common::Rng;
use nalgebra::DVector;

fn seed_system(dims: &Dims, theta_x: f64, theta_y: f64) -> (assur::robot::Robot, RobotSystem) {
    let robot = p6r::robot(dims).unwrap();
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
        let dims = Dims {
            a2: rng.uniform(0.2, 1.5),
            a3: rng.uniform(0.2, 1.5),
            a4: rng.uniform(0.05, 1.0),
            d4: rng.uniform(-0.3, 0.3),
        };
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
        assert!(rel < 1e-9, "det {det:e} vs closed form {closed:e} (rel {rel:e}) at q={q:?} dims={dims:?}");
    }
    eprintln!("worst relative difference over 1000 cases: {worst:e}");
}
