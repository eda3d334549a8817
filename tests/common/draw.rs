//! What the generated suites draw with, shared by `tests/generated.rs` and `benches/check.rs`
//! (which writes the same draw as scene files): a uniform random direction, and the clearance
//! a drawn start has.

use assur::kinematics::Robot;
use assur::world::{Obstacle, RobotGeometry};
use assur::{Controller, Params};
use nalgebra::Vector3;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// A uniform random unit vector (rejection from the cube).
pub fn unit(rng: &mut ChaCha8Rng) -> Vector3<f64> {
    loop {
        let v = Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        if let Some(u) = v.try_normalize(1e-3).filter(|_| v.norm() <= 1.0) {
            return u;
        }
    }
}

/// The smallest clearance of a moving link at t = 0 among `obstacles`.
pub fn start_clearance(robot: &Robot, geometry: &RobotGeometry, q0: &[f64], obstacles: &[Obstacle]) -> f64 {
    let mut c = Controller::new(robot.clone(), geometry.clone(), Params::default()).unwrap();
    let k = robot.forward(q0).unwrap();
    let target = assur::control::task::Target {
        pose: robot.tip_pose(&k),
        rates: [0.0; 6],
    };
    let cmd = c.step(0.0, q0, &target, obstacles).unwrap();
    cmd.report
        .pairs
        .iter()
        .filter(|p| robot.link(p.link).body > 0)
        .map(|p| p.distance)
        .fold(f64::INFINITY, f64::min)
}
