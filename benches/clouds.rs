//! Point-cloud obstacles (issue 26's targets), one criterion group, one run:
//!
//! * `clouds/iiwa_4_primitives`: one iiwa `Controller::step` replaying its own closed loop
//!   among `scenes/iiwa_boxes_spheres.toml`'s shelf and two balls and a post (4 primitives);
//! * `clouds/iiwa_cloud_100k`: the same with the four replaced by one cloud of 10⁵ points on
//!   their surfaces (2 mm noise, 5 mm radius), replaying that run's own loop (target: ≤ 3 ×
//!   the primitives' tick);
//! * `clouds/iiwa_cloud_100k_distances`: the distances of every link to that cloud alone at
//!   the loop's postures, as the controller asks them (target ≤ 30 µs);
//! * `clouds/set_points_100k`: replacing the cloud's 10⁵ points and rebuilding its index
//!   (target ≤ 3 ms);
//! * `clouds/panda_ball` and `clouds/panda_cloud_20k`: a mesh robot (convex hulls) replaying
//!   `scenes/panda_ball.toml`'s loop, and the same with its ball as 2·10⁴ points.

use std::hint::black_box;
use std::path::Path;

use assur::Controller;
use assur::control::task::Target;
use assur::io::scene::{self, Scene};
use assur::sim::{self, Observer, ScriptedObstacle, StepView};
use assur::spatial::screw::Pose;
use assur::world::{Distances, Geometry, Obstacle};
use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Translation3, Vector3};

#[path = "../tests/common/mod.rs"]
mod common;

use common::cloud::{ball_surface, box_surface};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// The closed loop of a run: time, posture, target at every step.
#[derive(Default)]
struct Loop(Vec<(f64, Vec<f64>, Target)>);

impl Observer for Loop {
    fn step(&mut self, _: &Scene, v: &StepView<'_>) {
        self.0.push((v.t, v.q.to_vec(), *v.target));
    }
}

/// The post added as the fourth primitive: a 0.1 × 0.1 × 0.6 m box behind the arm.
fn post() -> Obstacle {
    let pose = Pose::from_parts(Translation3::new(-0.35, -0.35, 0.3), Default::default());
    let size = Vector3::new(0.1, 0.1, 0.6);
    Obstacle::new("post", Geometry::Box { size }, pose).unwrap()
}

/// Points on the surfaces of `obstacles` (boxes and balls), about `total` of them spread by
/// area, in the base frame.
fn sample(obstacles: &[Obstacle], total: usize) -> Vec<[f64; 3]> {
    let area = |o: &Obstacle| match &o.kind {
        Geometry::Box { size } => 2.0 * (size.x * size.y + size.y * size.z + size.z * size.x),
        Geometry::Sphere { radius } => 4.0 * std::f64::consts::PI * radius * radius,
        other => panic!("no sampling for {other:?}"),
    };
    let all: f64 = obstacles.iter().map(area).sum();
    let mut points = Vec::with_capacity(total + 1000);
    for (i, o) in obstacles.iter().enumerate() {
        let share = area(o) / all * total as f64;
        let local = match &o.kind {
            Geometry::Box { size } => box_surface(
                [size.x, size.y, size.z],
                (area(o) / share).sqrt(),
                0.002,
                i as u64,
            ),
            Geometry::Sphere { radius } => ball_surface([0.0; 3], *radius, share as usize, 0.002, i as u64),
            _ => unreachable!(),
        };
        points.extend(local.iter().map(|p| {
            let w = o.pose * nalgebra::Point3::from(*p);
            [w.x, w.y, w.z]
        }));
    }
    points
}

/// The scene with its obstacles replaced by `obstacles` (fixed).
fn with_obstacles(s: &Scene, obstacles: Vec<Obstacle>) -> Scene {
    let mut s = s.clone();
    s.obstacles = obstacles
        .into_iter()
        .map(|obstacle| ScriptedObstacle {
            obstacle,
            keys: Vec::new(),
        })
        .collect();
    s
}

/// One tick per call of a controller for `s`, the run's own loop in order.
fn replay(g: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>, name: &str, s: &Scene) {
    let mut run = Loop::default();
    let summary = sim::run(s, Some(&mut run)).unwrap();
    eprintln!(
        "{name}: {:?}, min clearance {:?} m, max position error {:.1e} m, {} steps",
        summary.status,
        summary.min_clearance,
        summary.max_position_error,
        run.0.len()
    );
    let obstacles: Vec<Obstacle> = s.obstacles.iter().map(|o| o.obstacle.clone()).collect();
    let mut ctl = Controller::new(s.robot.clone(), s.geometry.clone(), s.params.clone()).unwrap();
    ctl.reserve_obstacles(obstacles.len());
    ctl.start(&s.q0).unwrap();
    let mut next = 0;
    g.bench_function(name, |b| {
        b.iter(|| {
            let (t, q, target) = &run.0[next];
            next = (next + 1) % run.0.len();
            let cmd = ctl.step(*t, black_box(q), target, &obstacles).unwrap();
            black_box(cmd.qdot[0])
        })
    });
}

fn clouds(c: &mut Criterion) {
    let s = scene::load(root().join("scenes/iiwa_boxes_spheres.toml")).unwrap();
    let mut primitives: Vec<Obstacle> = s.obstacles.iter().map(|o| o.obstacle.clone()).collect();
    primitives.push(post());
    let points = sample(&primitives, 100_000);
    let cloud = Obstacle::points("cloud", &points, 0.005, Pose::identity()).unwrap();
    eprintln!("cloud: {} points", cloud.cloud().unwrap().len());
    let four = with_obstacles(&s, primitives.clone());
    let clouded = with_obstacles(&s, vec![cloud.clone()]);

    let mut g = c.benchmark_group("clouds");
    replay(&mut g, "iiwa_4_primitives", &four);
    replay(&mut g, "iiwa_cloud_100k", &clouded);

    // A mesh robot: the Panda's ball as 2·10⁴ points (hull colliders: projections by GJK).
    let panda = scene::load(root().join("scenes/panda_ball.toml")).unwrap();
    let ball = &panda.obstacles[0].obstacle;
    let Geometry::Sphere { radius } = ball.kind else {
        panic!("panda_ball's obstacle is a ball")
    };
    let surface = ball_surface([0.0; 3], radius, 20_000, 0.002, 7);
    let panda_cloud = Obstacle::points("ball_cloud", &surface, 0.004, ball.pose).unwrap();
    replay(&mut g, "panda_ball", &panda);
    replay(
        &mut g,
        "panda_cloud_20k",
        &with_obstacles(&panda, vec![panda_cloud]),
    );

    // The distances alone, as the controller measures them, at the cloud run's postures.
    let mut run = Loop::default();
    sim::run(&clouded, Some(&mut run)).unwrap();
    let ks: Vec<_> = run
        .0
        .iter()
        .map(|(_, q, _)| s.robot.forward(q).unwrap())
        .collect();
    let mut d = Distances::new(&s.geometry, 1);
    d.set_exact_within(Some(s.params.avoidance.reach()));
    let obstacles = [cloud.clone()];
    let mut pairs = Vec::new();
    let mut next = 0;
    g.bench_function("iiwa_cloud_100k_distances", |b| {
        b.iter(|| {
            let k = &ks[next];
            next = (next + 1) % ks.len();
            d.measure(
                &s.robot,
                k,
                &s.geometry,
                &obstacles,
                s.params.avoidance.report_distance,
                &mut pairs,
            )
            .unwrap();
            black_box(pairs.len())
        })
    });

    // Replacing the points: two clouds of 10⁵ in turn (the second shifted 1 cm).
    let shifted: Vec<[f64; 3]> = points.iter().map(|p| [p[0] + 0.01, p[1], p[2]]).collect();
    let mut live = Obstacle::points_with_capacity("live", &points, 0.005, 120_000, Pose::identity()).unwrap();
    let mut flip = false;
    g.bench_function("set_points_100k", |b| {
        b.iter(|| {
            flip = !flip;
            live.set_points(if flip { &shifted } else { &points }).unwrap();
            black_box(live.cloud().unwrap().len())
        })
    });
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = clouds
}
criterion_main!(benches);
