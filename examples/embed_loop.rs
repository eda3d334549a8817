//! The controller inside your own 1 kHz loop: your joint readings, your obstacle poses and
//! velocities (here a ball that falls past the P6R's elbow), one `Controller::step` per tick.
//! No scene file and no Rerun: `cargo run --release --no-default-features --example embed_loop`.
//! `tests/examples.rs` runs [`simulate`] and asserts what the README says this prints.

#[path = "support/exit.rs"]
mod exit;

use std::time::Instant;

use assur::spatial::screw::Pose;
use assur::world::{Geometry, MeshMode, Obstacle, RobotGeometry};
use assur::{Controller, Params, Regime, Target};
use nalgebra::{Translation3, Vector3};

/// What one printed tick reports.
#[derive(Clone, Copy, Debug)]
pub struct Sample {
    /// Time (s).
    pub t: f64,
    /// The safety verdict: the regime and the smallest clearance (m).
    pub regime: Regime,
    pub clearance: Option<f64>,
    /// Collision chains held.
    pub chains: usize,
    /// The tip's position error (m).
    pub tracking: f64,
    /// The singularity policy's status.
    pub status: &'static str,
    /// The look-ahead escape, when the tick takes one.
    pub escape: Option<assur::control::EscapeReport>,
}

/// Runs the 4 s loop, calling `sample` every `every` ticks; returns each tick's duration (s).
pub fn simulate(
    every: usize,
    mut sample: impl FnMut(&Sample),
) -> Result<Vec<f64>, Box<dyn std::error::Error>> {
    let urdf = concat!(env!("CARGO_MANIFEST_DIR"), "/urdf/p6r.urdf");
    let robot = assur::io::urdf::load(urdf, &Default::default())?;
    let shapes = RobotGeometry::new(&robot, MeshMode::ConvexHull)?;
    let mut params = Params::default();
    params.avoidance.safety_distance = 0.05;
    params.avoidance.influence_distance = 0.15;
    // The look-ahead escape over the self-motion (DESIGN §4) is on by default; without it
    // (`params.avoidance.escape.enabled = false`) the first-order avoidance lets this ball
    // reach the elbow.
    let mut controller = Controller::new(robot, shapes, params)?;

    // "Measured" posture: here integrated from the commands, on a real arm the encoders.
    let mut q = vec![0.0, 0.3, 1.2, -0.9, 0.4, 0.8, 0.0];
    // Before the loop: the rest posture and the self-collision pairs (may allocate).
    controller.start(&q)?;
    let k0 = controller.robot().forward(&q)?;
    let hold = controller.robot().tip_pose(&k0);
    let elbow = controller
        .robot()
        .link_pose(&k0, controller.robot().link_id("link3")?)
        .translation
        .vector;

    // A ball that passes by the elbow at 0.2 m/s, from "perception": pose and velocity.
    let velocity = Vector3::new(0.0, 0.0, -0.2);
    let start = elbow + Vector3::new(0.05, 0.25, 0.45);
    let mut ball = Obstacle::new(
        "ball",
        Geometry::Sphere { radius: 0.08 },
        Pose::from_parts(Translation3::from(start), Default::default()),
    )?;

    let dt = 1e-3;
    let mut tick_times = Vec::with_capacity(4000);
    for i in 0..4000 {
        let t = i as f64 * dt;
        ball.pose.translation = Translation3::from(start + velocity * t);
        ball.set_velocity(&velocity, &Vector3::zeros());
        let target = Target {
            pose: hold,
            rates: [0.0; 6],
        };
        let started = Instant::now();
        let command = controller.step(t, &q, &target, std::slice::from_ref(&ball))?;
        tick_times.push(started.elapsed().as_secs_f64());
        if i % every == 0 {
            sample(&Sample {
                t,
                regime: command.regime,
                clearance: command.clearance,
                chains: command.report.chains.len(),
                tracking: command.report.position_error,
                status: command.status.as_str(),
                escape: command.report.escape,
            });
        }
        // Send `command.qdot` to the drives; here, integrate it.
        for (qi, v) in q.iter_mut().zip(command.qdot) {
            *qi += v * dt;
        }
    }
    Ok(tick_times)
}

fn run() -> Result<(), Box<dyn std::error::Error>> {
    let mut tick_times = simulate(250, |s| {
        println!(
            "t = {:5.3} s  regime {:<12} clearance {:7.4} m  chains {}  tracking {:.1e} m  solver {}{}",
            s.t,
            s.regime.as_str(),
            s.clearance.unwrap_or(f64::INFINITY),
            s.chains,
            s.tracking,
            s.status,
            s.escape.map_or(String::new(), |e| format!(
                "  escaping (staying: {:.3} m ahead, escape +{:.3} m)",
                e.stay, e.gain
            )),
        )
    })?;
    tick_times.sort_by(f64::total_cmp);
    println!(
        "tick: median {:.2} µs, worst {:.2} µs over {} ticks",
        tick_times[tick_times.len() / 2] * 1e6,
        tick_times[tick_times.len() - 1] * 1e6,
        tick_times.len()
    );
    Ok(())
}

/// Errors as one line and exit code 2 (`support/exit.rs`).
fn main() -> std::process::ExitCode {
    exit::report(run(), |e| e)
}
