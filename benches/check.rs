//! `assur check` at suite scale (the CI issue's targets): the generated 300-scene suite of
//! `tests/generated.rs` — the same draw (seed 9, the P6R and the iiwa 14 under a pose task,
//! the 6R under a position task, 1–3 planes, boxes and spheres, a third of them advancing)
//! — written to scene files, then
//!
//! - `check/300_scenes/jobs_1` and `jobs_2`: the suite checked on one and on two workers
//!   (`suite::run_all`, what `assur check --jobs N` runs). Target: jobs 2 ≤ 0.6 × jobs 1.
//! - `check/report_300`: the HTML report of the 300 results (target ≤ 1 s and ≤ 5 MB; the
//!   size is printed), and `check/junit_300` the JUnit XML.
//!
//! `cargo bench --no-default-features --bench check`. The files stay in
//! `$CARGO_TARGET_DIR/generated-suite` (or `target/`): `assur check` them by hand to compare.

use std::fmt::Write as _;
use std::hint::black_box;
use std::path::{Path, PathBuf};

use assur::io::urdf::{self, LoadOptions};
use assur::kinematics::{LinkId, Robot};
use assur::spatial::screw::Pose;
use assur::suite;
use assur::world::{Geometry, MeshMode, Obstacle, RobotGeometry};
use criterion::{Criterion, criterion_group, criterion_main};
use draw::{obstacle_near, start_clearance, unit};
use nalgebra::{Rotation3, Translation3, Unit, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[path = "../tests/common/draw.rs"]
mod draw;

const SAFETY: f64 = 0.04;

struct Arm {
    name: &'static str,
    urdf: PathBuf,
    robot: Robot,
    geometry: RobotGeometry,
    nominal: Vec<f64>,
    position_only: bool,
}

fn crate_path(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

/// The three arms of `tests/generated.rs`; the 6R's URDF (the P6R with its rail fixed) is
/// written into `dir`.
fn arms(dir: &Path) -> Vec<Arm> {
    let p6r = std::fs::read_to_string(crate_path("urdf/p6r.urdf")).unwrap();
    let six = p6r.replace(
        r#"<joint name="j1" type="prismatic">"#,
        r#"<joint name="j1" type="fixed">"#,
    );
    let six_path = dir.join("six_r.urdf");
    std::fs::write(&six_path, six).unwrap();
    let arm = |name, urdf: PathBuf, nominal: Vec<f64>, position_only| {
        let robot = urdf::load(&urdf, &LoadOptions::default()).unwrap();
        let geometry = RobotGeometry::new(&robot, MeshMode::ConvexHull).unwrap();
        Arm {
            name,
            urdf,
            robot,
            geometry,
            nominal,
            position_only,
        }
    };
    vec![
        arm(
            "p6r",
            crate_path("urdf/p6r.urdf"),
            vec![0.0, 0.3, 1.2, -1.6, 0.1, 0.9, 0.0],
            false,
        ),
        arm(
            "iiwa14",
            crate_path("urdf/iiwa14.urdf"),
            vec![0.2, 0.6, 0.3, -1.3, 0.2, 0.9, 0.0],
            false,
        ),
        arm("six_r", six_path, vec![0.3, 1.2, -1.6, 0.1, 0.9, 0.0], true),
    ]
}

fn v3(v: &Vector3<f64>) -> String {
    format!("[{}, {}, {}]", v.x, v.y, v.z)
}

/// One scene file's text, drawn as `tests/generated.rs` draws its scenes, or `None` when no
/// clear start was drawn.
fn scene(arm: &Arm, rng: &mut ChaCha8Rng, index: usize) -> Option<String> {
    let robot = &arm.robot;
    let q0: Vec<f64> = arm
        .nominal
        .iter()
        .zip(&robot.joints)
        .map(|(q, j)| (q + rng.random_range(-0.3..0.3)).clamp(j.limits.lower, j.limits.upper))
        .collect();
    let k = robot.forward(&q0).unwrap();
    let start = robot.tip_pose(&k);
    let duration = rng.random_range(1.5..3.0);
    let mut text = format!(
        "name = \"{}_{index}\"\n\n[robot]\nurdf = \"{}\"\ninitial = {{ {} }}\n",
        arm.name,
        arm.urdf.display(),
        robot
            .joints
            .iter()
            .zip(&q0)
            .map(|(j, q)| format!("{} = {q}", j.name))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let mut task = String::from("\n[task]\n");
    if arm.position_only {
        task.push_str("mask = \"position\"\n");
    }
    if rng.random_bool(0.6) {
        let by = unit(rng) * rng.random_range(0.05..0.2);
        let rotate = if arm.position_only {
            Vector3::zeros()
        } else {
            unit(rng) * rng.random_range(0.0..0.3)
        };
        let _ = write!(
            task,
            "type = \"line\"\nby = {}\nrotate = {}\nduration = {duration}\n",
            v3(&by),
            v3(&rotate)
        );
    } else {
        let axis = Unit::new_normalize(unit(rng));
        let radial = axis.cross(&unit(rng)).try_normalize(1e-6).unwrap_or(Vector3::x());
        let centre = start.translation.vector - radial * rng.random_range(0.03..0.08);
        let _ = write!(
            task,
            "type = \"circle\"\ncentre = {}\naxis = {}\nturns = 1.0\nduration = {duration}\n",
            v3(&centre),
            v3(&axis)
        );
    }
    let moving: Vec<LinkId> = (0..robot.links.len())
        .map(LinkId)
        .filter(|&l| robot.link(l).body > 0 && arm.geometry.links().contains(&l))
        .collect();
    let count = rng.random_range(1..=3);
    let mut obstacles: Vec<Obstacle> = Vec::new();
    for o in 0..count {
        let mut placed = None;
        for _ in 0..20 {
            let link = moving[rng.random_range(0..moving.len())];
            let p = robot.link_pose(&k, link).translation.vector;
            let u = unit(rng);
            let gap = rng.random_range(SAFETY + 0.02..0.2);
            let (kind, drawn) = obstacle_near(rng, p, u, gap);
            // As the file gives it: a plane's rotation as roll, pitch, yaw.
            let position = drawn.translation.vector;
            let (shape, rpy) = match &kind {
                Geometry::Plane => {
                    let (r, p_, y) = drawn.rotation.euler_angles();
                    ("{ type = \"plane\" }".to_string(), Some(Vector3::new(r, p_, y)))
                }
                Geometry::Sphere { radius } => (format!("{{ type = \"sphere\", radius = {radius} }}"), None),
                Geometry::Box { size } => (format!("{{ type = \"box\", size = {} }}", v3(size)), None),
                other => unreachable!("not drawn: {other:?}"),
            };
            let rotation = rpy.map_or(Rotation3::identity(), |a| {
                Rotation3::from_euler_angles(a.x, a.y, a.z)
            });
            let pose = Pose::from_parts(Translation3::from(position), rotation);
            let obstacle = Obstacle::new(format!("o{o}"), kind, pose).unwrap();
            let mut trial = obstacles.clone();
            trial.push(obstacle.clone());
            if start_clearance(&arm.robot, &arm.geometry, &q0, &trial) > SAFETY + 0.01 {
                let mut block = format!(
                    "\n[[obstacles]]\nname = \"o{o}\"\nshape = {shape}\nposition = {}\n",
                    v3(&position)
                );
                if let Some(a) = rpy {
                    let _ = writeln!(block, "rpy = {}", v3(&a));
                }
                // A third of the spheres and boxes advance on the arm.
                if !obstacle.is_plane() && rng.random_bool(0.33) {
                    let end = position + u * rng.random_range(0.02..0.08) * duration;
                    let _ = write!(
                        block,
                        "motion = [\n  {{ t = 0.0, position = {} }},\n  {{ t = {duration}, position = {} }},\n]\n",
                        v3(&position),
                        v3(&end)
                    );
                }
                placed = Some((obstacle, block));
                break;
            }
        }
        let (obstacle, block) = placed?;
        obstacles.push(obstacle);
        text.push_str(&block);
    }
    text.push_str(&task);
    let _ = write!(
        text,
        "\n[avoidance]\nsafety_distance = {SAFETY}\ninfluence_distance = 0.12\n\n[sim]\ndt = 0.004\nduration = {}\n",
        duration + 0.5
    );
    Some(text)
}

/// Writes the 300 scenes into a fresh folder and returns their paths.
fn write_suite() -> Vec<PathBuf> {
    let target = std::env::var_os("CARGO_TARGET_DIR").map_or_else(|| crate_path("target"), PathBuf::from);
    let dir = target.join("generated-suite");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let arms = arms(&dir);
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let mut files = Vec::new();
    let mut index = 0;
    while files.len() < 300 {
        let arm = &arms[index % arms.len()];
        index += 1;
        assert!(index < 600, "too few clear starts were drawn");
        if let Some(text) = scene(arm, &mut rng, index) {
            let path = dir.join(format!("{}_{index:03}.toml", arm.name));
            std::fs::write(&path, text).unwrap();
            files.push(path);
        }
    }
    eprintln!("300 scenes in {}", dir.display());
    files
}

fn check(c: &mut Criterion) {
    let files = write_suite();
    let results = suite::run_all(&files, 1, u64::MAX, &|_| {}).unwrap();
    let errors: Vec<String> = results
        .iter()
        .filter_map(|r| match &r.outcome {
            suite::Outcome::Error(e) => Some(format!("{}: {e}", r.name)),
            suite::Outcome::Ran(_) => None,
        })
        .collect();
    assert!(errors.is_empty(), "scenes that do not run: {errors:#?}");
    let mut g = c.benchmark_group("check");
    g.sample_size(10);
    for jobs in [1, 2] {
        g.bench_function(format!("300_scenes/jobs_{jobs}"), |b| {
            b.iter(|| black_box(suite::run_all(&files, jobs, u64::MAX, &|_| {}).unwrap()))
        });
    }
    let page = suite::report::html("generated", &results).unwrap();
    eprintln!("report of 300 scenes: {:.2} MB", page.len() as f64 / 1e6);
    g.bench_function("report_300", |b| {
        b.iter(|| black_box(suite::report::html("generated", &results).unwrap()))
    });
    g.bench_function("junit_300", |b| {
        b.iter(|| black_box(suite::junit::document("generated", &results).unwrap()))
    });
    g.finish();
}

criterion_group!(benches, check);
criterion_main!(benches);
