//! What the generated suites draw with, shared by `tests/generated.rs` and `benches/check.rs`
//! (which writes the same draw as scene files): a uniform random direction, an obstacle's
//! shape and place, and the clearance a drawn start has.

use assur::kinematics::Robot;
use assur::spatial::screw::Pose;
use assur::world::{Geometry, Obstacle, RobotGeometry};
use assur::{Controller, Params};
use nalgebra::{Rotation3, Translation3, Vector3};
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

/// An obstacle `gap` (m) from the point `p` of a link, on the side `u` points away from: a
/// plane facing `p` (normal `u`), a ball or a box of random size (equally likely).
pub fn obstacle_near(rng: &mut ChaCha8Rng, p: Vector3<f64>, u: Vector3<f64>, gap: f64) -> (Geometry, Pose) {
    let at = |centre: Vector3<f64>| Pose::from_parts(Translation3::from(centre), Default::default());
    match rng.random_range(0..3) {
        0 => {
            let rot = Rotation3::rotation_between(&Vector3::z(), &u).unwrap_or(Rotation3::identity());
            (
                Geometry::Plane,
                Pose::from_parts(Translation3::from(p - u * gap), rot),
            )
        }
        1 => {
            let r = rng.random_range(0.03..0.1);
            (Geometry::Sphere { radius: r }, at(p - u * (gap + r)))
        }
        _ => {
            let size = Vector3::new(
                rng.random_range(0.05..0.3),
                rng.random_range(0.05..0.3),
                rng.random_range(0.05..0.3),
            );
            let half = size.abs().max() / 2.0;
            (Geometry::Box { size }, at(p - u * (gap + half)))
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
