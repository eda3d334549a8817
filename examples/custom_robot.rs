//! Any URDF, an obstacle added in code, a run, a recording:
//! `cargo run --release --example custom_robot -- [URDF] [TIP]` (default: the iiwa 14).
//!
//! The scene is written in TOML in memory and parsed by the same validator as scene files;
//! the obstacle is built in code next to the robot's elbow.

use assur::io::log::RerunLogger;
use assur::io::scene::{self, ScriptedObstacle};
use assur::sim;
use assur::spatial::screw::Pose;
use assur::world::{Geometry, Obstacle};
use nalgebra::{Translation3, Vector3};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let args: Vec<String> = std::env::args().skip(1).collect();
    let urdf = args
        .first()
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| root.join("urdf/iiwa14.urdf"));
    let tip = args.get(1).map(|t| format!("tip = \"{t}\"")).unwrap_or_default();
    // Bend the arm (alternating joints ±0.7 rad, within limits) so that it has an elbow.
    let options = assur::io::urdf::LoadOptions {
        tip: args.get(1).cloned(),
        ..Default::default()
    };
    let robot = assur::io::urdf::load(&urdf, &options)?;
    let initial: Vec<String> = robot
        .joints
        .iter()
        .enumerate()
        .map(|(i, j)| {
            let want: f64 = if i % 2 == 1 {
                if (i / 2) % 2 == 0 { 0.7 } else { -0.7 }
            } else {
                0.2
            };
            format!("{} = {}", j.name, want.clamp(j.limits.lower, j.limits.upper))
        })
        .collect();
    let text = format!(
        r#"
[robot]
urdf = "{}"
{tip}
initial = {{ {} }}
[task]
type = "line"
by = [-0.05, 0.12, -0.10]
duration = 2.0
[avoidance]
safety_distance = 0.04
influence_distance = 0.12
[sim]
dt = 0.002
duration = 2.5
"#,
        urdf.display(),
        initial.join(", ")
    );
    let mut scene = scene::parse(&text, &root.join("custom.toml"))?;
    // The ball goes off the plane of shoulder, elbow and wrist: the self-motion (the elbow
    // swivel) moves the elbow along that plane's normal, so it can keep clear of the ball. A
    // ball in the plane would sit in the "collision direction unreachable" family.
    let k = scene.robot.forward(&scene.q0)?;
    let n = scene.robot.links.len();
    let at = |i: usize| {
        scene
            .robot
            .link_pose(&k, assur::kinematics::LinkId(i))
            .translation
            .vector
    };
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
    scene.obstacles = vec![ScriptedObstacle {
        obstacle: ball,
        keys: Vec::new(),
    }];
    let rec = rerun::RecordingStreamBuilder::new("assur_custom_robot").save("custom_robot.rrd")?;
    let mut logger = RerunLogger::new(rec, 2);
    let summary = sim::run(&scene, Some(&mut logger))?;
    logger.finish()?;
    println!("{}", serde_json::to_string_pretty(&summary)?);
    Ok(())
}
