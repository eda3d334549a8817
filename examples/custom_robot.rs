//! Any URDF, a scene built in code (no TOML), an obstacle next to the elbow, a run, a
//! recording: `cargo run --release --example custom_robot -- [URDF] [TIP]` (default: the
//! iiwa 14), then `rerun custom_robot.rrd`.

#[path = "support/exit.rs"]
mod exit;

use assur::control::task::{Line, TimeScaling, Trajectory};
use assur::io::log::RerunLogger;
use assur::io::urdf::{self, LoadOptions};
use assur::kinematics::LinkId;
use assur::sim::{self, Scene, ScriptedObstacle};
use assur::spatial::screw::Pose;
use assur::world::{Geometry, MeshMode, Obstacle, RobotGeometry};
use nalgebra::{Translation3, Vector3};

fn run() -> Result<(), Box<dyn std::error::Error>> {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let args: Vec<String> = std::env::args().skip(1).collect();
    let path = args
        .first()
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| root.join("urdf/iiwa14.urdf"));
    let options = LoadOptions {
        tip: args.get(1).cloned(),
        ..Default::default()
    };
    let robot = urdf::load(&path, &options)?;
    let geometry = RobotGeometry::new(&robot, MeshMode::ConvexHull)?;
    // Bend the arm (alternating joints ±0.7 rad, within limits) so that it has an elbow.
    let q0: Vec<f64> = robot
        .joints
        .iter()
        .enumerate()
        .map(|(i, j)| {
            let want: f64 = match (i % 2, (i / 2) % 2) {
                (1, 0) => 0.7,
                (1, _) => -0.7,
                _ => 0.2,
            };
            want.clamp(j.limits.lower, j.limits.upper)
        })
        .collect();
    let k = robot.forward(&q0)?;
    let start = robot.tip_pose(&k);
    let end = Pose::from_parts(
        Translation3::from(start.translation.vector + Vector3::new(-0.05, 0.12, -0.10)),
        start.rotation,
    );
    let line = Trajectory::Line(Line {
        start,
        end,
        duration: 2.0,
        scaling: TimeScaling::Quintic,
    });

    // The ball goes off the plane of shoulder, elbow and wrist: the self-motion (the elbow
    // swivel) moves the elbow along that plane's normal, so it can keep clear of the ball. A
    // ball in the plane would sit in the "collision direction unreachable" family.
    let n = robot.links.len();
    let at = |i: usize| robot.link_pose(&k, LinkId(i)).translation.vector;
    let (shoulder, elbow, wrist) = (at(n / 4), at(n / 2), at(3 * n / 4));
    let off_plane = (elbow - shoulder)
        .cross(&(wrist - elbow))
        .try_normalize(1e-9)
        .unwrap_or(Vector3::y());
    let ball = Obstacle::new(
        "ball",
        Geometry::Sphere { radius: 0.05 },
        Pose::from_parts(Translation3::from(elbow + off_plane * 0.2), Default::default()),
    )?;

    let mut scene = Scene::new("custom_robot", robot, geometry, q0, line);
    scene.obstacles.push(ScriptedObstacle {
        obstacle: ball,
        keys: Vec::new(),
    });
    scene.params.avoidance.safety_distance = 0.04;
    scene.params.avoidance.influence_distance = 0.12;

    let rec = rerun::RecordingStreamBuilder::new("assur_custom_robot").save("custom_robot.rrd")?;
    let mut logger = RerunLogger::new(rec, 2);
    let summary = sim::run(&scene, Some(&mut logger))?;
    logger.finish()?;
    println!("{}", serde_json::to_string_pretty(&summary)?);
    Ok(())
}

/// Errors as one line and exit code 2 (`support/exit.rs`); this example takes the tip as its
/// second argument, not as `--tip`.
fn main() -> std::process::ExitCode {
    exit::report(run(), |e| {
        e.replace(
            "choose one with --tip",
            "give one as the second argument: custom_robot URDF TIP",
        )
    })
}
