//! Closed-loop screw integration: a 2 s straight line of the P6R end-effector with the
//! seed's collision chain held (ż_c = 0, obstacle far), Euler and RK4.

mod common;

use assur::control::task::{Line, TimeScaling, task_rates};
use assur::davies::p6r;
use assur::davies::solver::{Policy, Status};
use assur::davies::system::{RobotSystem, SystemError};
use assur::davies::virtual_chain::TaskMask;
use assur::io::urdf::{self, LoadOptions};
use assur::sim::integrate::{self, Integrator};
use assur::spatial::screw::{self, Pose};
use common::crate_path;
use nalgebra::{Rotation3, Translation3, Vector3};

/// Runs the line and returns the final position and orientation errors, the worst position
/// error during the motion and the smallest σ_min met.
///
/// With z_c held, the elbow cannot move along the plane normal, and many lines from this
/// start run into the s3 = 0 family (θ3 → 0); this one stays clear of all four families,
/// which the σ_min bound below checks.
fn run_line(integrator: Integrator, dt: f64) -> (f64, f64, f64, f64) {
    let robot = urdf::load(crate_path("urdf/p6r.urdf"), &LoadOptions::default()).unwrap();
    let chain = p6r::elbow_chain(&robot, 0.3, -0.2).unwrap();
    let mut sys = RobotSystem::new(&robot, TaskMask::POSE, vec![chain]).unwrap();
    let mut q = vec![0.0, 0.3, 0.8, -0.6, 0.1, 0.9, 0.0];
    let mut k = robot.forward(&q).unwrap();
    let start = robot.tip_pose(&k);
    let end = Pose::from_parts(
        Translation3::from(start.translation.vector + Vector3::new(-0.10, 0.10, 0.05)),
        Rotation3::from_scaled_axis(Vector3::new(0.1, -0.05, 0.15)) * start.rotation,
    );
    let line = Line {
        start,
        end,
        duration: 2.0,
        scaling: TimeScaling::Quintic,
    };
    let policy = Policy::Stop { threshold: 1e-6 };
    let steps = (2.0 / dt).round() as usize;
    let mut worst_during = 0.0f64;
    let mut stages = integrate::Stages::new(q.len());
    let mut sigma_min = f64::MAX;
    for i in 0..steps {
        let t = i as f64 * dt;
        let mut rate = |t: f64, q: &[f64], out: &mut [f64]| -> Result<(), SystemError> {
            robot.update(q, &mut k).unwrap();
            let rates = task_rates(&line.sample(t), &robot.tip_pose(&k), 10.0);
            let (_, sol) = sys.solve_at(&robot, &k, &rates, &[0.0], &policy)?;
            assert_eq!(sol.status, Status::Regular);
            sigma_min = sigma_min.min(sol.monitor.sigma_min);
            out.copy_from_slice(sol.rates.as_slice());
            Ok(())
        };
        let mut k1 = vec![0.0; q.len()];
        rate(t, &q, &mut k1).unwrap();
        integrate::step(integrator, t, dt, &mut q, &mut stages, &k1, rate).unwrap();
        robot.update(&q, &mut k).unwrap();
        let e = screw::pose_error(&robot.tip_pose(&k), &line.sample(t + dt).pose);
        worst_during = worst_during.max(screw::linear(&e).norm());
    }
    let e = screw::pose_error(&robot.tip_pose(&k), &end);
    (
        screw::linear(&e).norm(),
        screw::angular(&e).norm(),
        worst_during,
        sigma_min,
    )
}

#[test]
fn rk4_line_ends_on_target() {
    let (pos, rot, during, smin) = run_line(Integrator::Rk4, 0.01);
    eprintln!("RK4 dt=10ms: final {pos:e} m, {rot:e} rad; worst during {during:e} m; min σ {smin:e}");
    assert!(
        smin > 0.01,
        "the line must stay clear of singular postures: σ_min {smin:e}"
    );
    assert!(pos < 1e-6 && rot < 1e-6, "final error {pos:e} m, {rot:e} rad");
    assert!(during < 1e-6, "tracking error during the line {during:e} m");
}

#[test]
fn euler_line_with_a_tenth_of_a_millisecond_ends_on_target() {
    let (pos, rot, during, smin) = run_line(Integrator::Euler, 1e-4);
    eprintln!("Euler dt=0.1ms: final {pos:e} m, {rot:e} rad; worst during {during:e} m; min σ {smin:e}");
    assert!(smin > 0.01);
    assert!(pos < 1e-6 && rot < 1e-6, "final error {pos:e} m, {rot:e} rad");
}
