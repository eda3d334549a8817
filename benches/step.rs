//! Benchmarks with the targets of the controller issue (criterion; medians in
//! `target/criterion/<group>/<name>/new/estimates.json`), all single-threaded:
//!
//! * `kernel/p6r_assur`: FK + the written-out rows with one chain + LU solve + det + σ_min;
//!   `kernel/p6r_k_crate`: the `k` crate's FK + Jacobian + SVD pseudo-inverse step on the
//!   same URDF, for the ratio (target ≤ 1.0 µs and ≤ 0.2 × k);
//! * `controller/p6r_seed_plane`: one `Controller::step` of the seed's scene with its chain
//!   active (target ≤ 3 µs), the same posture every call (a standstill);
//!   `controller/p6r_seed_plane_moving`: the run's ticks in their order, one per call (a
//!   moving loop: the warm starts see a posture that changes);
//!   `controller/p6r_guard_binding`: a tick of `scenes/p6r_task_locked_link.toml` where the
//!   guard of link7 (fixed by the pose task, so guarded and not chained) binds and the
//!   prioritised solve runs (the avoidance issue's budget: within 2 × the tick's 3 µs);
//! * `controller/panda_rail_8_joints` against `controller/panda_7_joints`: the Panda on its
//!   rail and without it, the same balls and line (target: 8 joints ≤ 1.5 × 7);
//! * `scene/p6r_plane_rk4`: the whole `scenes/p6r_plane.toml` run (1751 RK4 steps) through
//!   `sim::run`, reported per step (target ≤ 8 µs), and the same logged to memory;
//! * `obstacles/iiwa_4` and `obstacles/iiwa_256`: one iiwa tick among its scene's obstacles
//!   plus far ones (target: 256 ≤ 3 × 4);
//! * `escape/p6r_falling_ball_escaping`: the ticks of `scenes/p6r_falling_ball.toml` where
//!   the look-ahead escape runs, in order (a search every 20 ms, the direction reused in
//!   between), against `escape/p6r_falling_ball_without_escape` at the same postures (target:
//!   ≤ 3 ×), and `escape/p6r_falling_ball_search_every_tick` (a search always under way:
//!   the tick that takes one path of it, and the one that also predicts staying);
//! * `kernel/p6r_rates_only` (the same without the σ estimates: what an RK4 stage pays) and
//!   `kernel/p6r_rows_only` (FK + rows), to split the kernel's time;
//! * `meshes/panda_ball`, `meshes/ur5_ball`, `meshes/kinova_ball`: a tick of each mesh
//!   robot's ball scene, its own loop replayed in order, against `meshes/p6r_seed_plane`
//!   (target: ≤ 3 ×);
//! * the general graph path and the exact monitor, for reference.
//!
//! `cargo bench --bench step`.

use std::hint::black_box;
use std::path::Path;

use assur::control::dense::DenseSolver;
use assur::control::extended::{self, TaskRows};
use assur::control::task::Target;
use assur::davies::p6r;
use assur::davies::solver::Policy;
use assur::davies::system::RobotSystem;
use assur::davies::virtual_chain::TaskMask;
use assur::io::scene::Scene;
use assur::io::{scene, urdf};
use assur::sim::{self, Observer, StepView};
use assur::spatial::screw::Pose;
use assur::world::{Geometry, MeshMode, Obstacle, RobotGeometry};
use assur::{Controller, Report};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use nalgebra::{Translation3, Vector3};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

const Q: [f64; 7] = [0.1, 0.3, 0.8, -0.6, 0.1, 0.9, 0.0];
const TASK: [f64; 6] = [0.05, -0.02, 0.03, 0.1, 0.0, -0.1];

fn kernel(c: &mut Criterion) {
    let path = root().join("urdf/p6r.urdf");
    let robot = urdf::load(&path, &Default::default()).unwrap();
    let (link, local) = p6r::elbow(&robot).unwrap();
    let normal = p6r::plane_normal(0.3, -0.2);
    let mut k = robot.workspace();
    let mut kernel = DenseSolver::new(robot.dof());
    let policy = Policy::default();
    // FK and the written-out rows of the seed's system (pose task + the elbow chain).
    let mut fill = |kernel: &mut DenseSolver| {
        robot.update(black_box(&Q), &mut k).unwrap();
        kernel.reset(7);
        extended::task_rows(&robot, &k, &TaskMask::POSE, TaskRows::Screw, &TASK, kernel);
        let p = robot.point_on_link(&k, link, &local);
        extended::normal_row(&robot, &k, link, &p, &normal, kernel.row_mut(6));
        kernel.rhs_mut()[6] = 0.02;
    };
    let mut g = c.benchmark_group("kernel");
    g.bench_function("p6r_assur", |b| {
        b.iter(|| {
            fill(&mut kernel);
            let s = kernel.solve(&policy).unwrap();
            black_box((s.monitor.det, s.monitor.sigma_min, kernel.x()[0]))
        })
    });
    g.bench_function("p6r_rates_only", |b| {
        b.iter(|| {
            fill(&mut kernel);
            let s = kernel.solve_rates(&policy).unwrap();
            black_box((s.monitor.det, kernel.x()[0]))
        })
    });
    g.bench_function("p6r_rows_only", |b| {
        b.iter(|| {
            fill(&mut kernel);
            black_box(kernel.row(3)[2])
        })
    });
    let chain = k::Chain::<f64>::from_urdf_file(&path).unwrap();
    let arm = k::SerialChain::from_end(chain.find("j7").unwrap());
    let twist = k::nalgebra::DVector::from_column_slice(&TASK);
    g.bench_function("p6r_k_crate", |b| {
        b.iter(|| {
            arm.set_joint_positions_unchecked(black_box(&Q));
            arm.update_transforms();
            let j = k::jacobian(&arm);
            let pinv = j.pseudo_inverse(1e-12).unwrap();
            black_box((pinv * &twist)[0])
        })
    });
    g.finish();

    let chain = p6r::elbow_chain(&robot, 0.3, -0.2).unwrap();
    let mut sys = RobotSystem::new(&robot, TaskMask::POSE, vec![chain]).unwrap();
    let mut g = c.benchmark_group("reference");
    g.bench_function("p6r_graph_path_solve", |b| {
        b.iter(|| {
            robot.update(black_box(&Q), &mut k).unwrap();
            let (_, s) = sys.solve_at(&robot, &k, &TASK, &[0.02], &policy).unwrap();
            black_box(s.rates[0])
        })
    });
    robot.update(&Q, &mut k).unwrap();
    sys.update(&robot, &k);
    let a = sys.analyze().unwrap();
    g.bench_function("p6r_exact_svd_monitor", |b| {
        b.iter(|| black_box(assur::davies::solver::monitor(&a.kn_sa).det))
    });
    g.bench_function("p6r_fk", |b| {
        b.iter(|| {
            robot.update(black_box(&Q), &mut k).unwrap();
            black_box(k.prefix[7].translation.vector.x)
        })
    });
    g.finish();
}

/// The posture, time and obstacles of the step where the scene's smallest clearance
/// happened (a chain is active there), among the steps where a guard binds when `binding`.
struct Nearest {
    binding: bool,
    best: f64,
    q: Vec<f64>,
    t: f64,
    obstacles: Vec<Obstacle>,
}

impl Observer for Nearest {
    fn step(&mut self, _: &Scene, v: &StepView<'_>) {
        let d = v.report.pairs.iter().map(|p| p.distance).fold(f64::MAX, f64::min);
        let binding = v.report.guards.iter().any(|g| g.binding);
        if d < self.best && !v.report.chains.is_empty() && (binding || !self.binding) {
            self.best = d;
            self.q = v.q.to_vec();
            self.t = v.t;
            self.obstacles = v.obstacles.to_vec();
        }
    }
}

/// The time, posture, target and obstacles of every step whose report `keep` accepts, in
/// order.
struct Recorded {
    keep: fn(&Report) -> bool,
    steps: Vec<(f64, Vec<f64>, Target, Vec<Obstacle>)>,
}

impl Recorded {
    /// The steps of a run of `s` that `keep` accepts.
    fn run(s: &Scene, keep: fn(&Report) -> bool) -> Self {
        let mut r = Recorded {
            keep,
            steps: Vec::new(),
        };
        sim::run(s, Some(&mut r)).unwrap();
        r
    }

    /// One tick of `ctl` per call, the recorded steps in their order (back to the first after
    /// the last: one jump per pass), as benchmark `name` of `g`.
    fn replay(
        &self,
        g: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
        name: &str,
        ctl: &mut Controller,
    ) {
        let mut next = 0;
        g.bench_function(name, |b| {
            b.iter(|| {
                let (t, q, target, obstacles) = &self.steps[next];
                next = (next + 1) % self.steps.len();
                let cmd = ctl.step(*t, black_box(q), target, obstacles).unwrap();
                black_box(cmd.qdot[0])
            })
        });
    }
}

impl Observer for Recorded {
    fn step(&mut self, _: &Scene, v: &StepView<'_>) {
        if (self.keep)(v.report) {
            self.steps
                .push((v.t, v.q.to_vec(), *v.target, v.obstacles.to_vec()));
        }
    }
}

fn nearest_step(s: &Scene, binding: bool) -> Nearest {
    let mut n = Nearest {
        binding,
        best: f64::MAX,
        q: Vec::new(),
        t: 0.0,
        obstacles: Vec::new(),
    };
    sim::run(s, Some(&mut n)).unwrap();
    n
}

/// One tick at the scene's nearest step with a chain (where a guard binds, when `binding`:
/// the prioritised solve then runs), the same posture every call.
fn tick(c: &mut Criterion, group: &str, name: &str, s: &Scene, extra: Vec<Obstacle>, binding: bool) {
    let at = nearest_step(s, binding);
    let mut obstacles = at.obstacles.clone();
    obstacles.extend(extra);
    let mut ctl = Controller::new(s.robot.clone(), s.geometry.clone(), s.params.clone()).unwrap();
    ctl.reserve_obstacles(obstacles.len());
    // The rest posture of the run (the scene's start), so the tick sees the run's free rates.
    ctl.start(&s.q0).unwrap();
    let target: Target = s.trajectory.sample(at.t);
    let report = &ctl.step(at.t, &at.q, &target, &obstacles).unwrap().report;
    assert!(
        !report.chains.is_empty(),
        "{name}: the benchmarked tick has an active chain"
    );
    assert_eq!(
        report.guards.iter().any(|g| g.binding),
        binding,
        "{name}: a guard binds in the benchmarked tick exactly when asked"
    );
    let mut g = c.benchmark_group(group);
    g.bench_function(name, |b| {
        b.iter(|| {
            let cmd = ctl.step(at.t, black_box(&at.q), &target, &obstacles).unwrap();
            black_box(cmd.qdot[0])
        })
    });
    g.finish();
}

fn controller(c: &mut Criterion) {
    let mut s = scene::load(root().join("scenes/p6r_plane.toml")).unwrap();
    tick(c, "controller", "p6r_seed_plane", &s, Vec::new(), false);
    // A P6R tick where a guard binds, so that the prioritised solve runs.
    let locked = scene::load(root().join("scenes/p6r_task_locked_link.toml")).unwrap();
    tick(c, "controller", "p6r_guard_binding", &locked, Vec::new(), true);
    // The run's ticks in order.
    let run = Recorded::run(&s, |_| true);
    let mut ctl = Controller::new(s.robot.clone(), s.geometry.clone(), s.params.clone()).unwrap();
    ctl.reserve_obstacles(s.obstacles.len());
    ctl.start(&s.q0).unwrap();
    let mut g = c.benchmark_group("controller");
    run.replay(&mut g, "p6r_seed_plane_moving", &mut ctl);
    g.finish();
    // The Panda on its rail (8 joints) and the same Panda without it (7 joints), the same
    // balls and line (the rail at 0 puts the base where the Panda's is): the dense solver's
    // generic path against its fixed-size 7-joint one.
    let rail = scene::load(root().join("scenes/panda_rail_two_balls.toml")).unwrap();
    tick(c, "controller", "panda_rail_8_joints", &rail, Vec::new(), false);
    let mut arm = rail.clone();
    let options = urdf::LoadOptions {
        tip: Some("panda_hand".into()),
        ..Default::default()
    };
    arm.robot = urdf::load(
        root().join("urdf/example-robot-data/robots/panda_description/urdf/panda.urdf"),
        &options,
    )
    .unwrap();
    arm.geometry = RobotGeometry::new(&arm.robot, MeshMode::ConvexHull).unwrap();
    arm.q0 = rail.q0[1..].to_vec();
    tick(c, "controller", "panda_7_joints", &arm, Vec::new(), false);
    // The same tick without the self-collision checks (what they cost).
    s.params.avoidance.self_collision = false;
    tick(
        c,
        "controller",
        "p6r_seed_plane_no_self_collision",
        &s,
        Vec::new(),
        false,
    );
}

/// The ticks of `p6r_falling_ball` (the P6R holds its pose while a ball falls past its
/// elbow) where the escape runs, replayed in order: with the escape (searching every 20 ms,
/// one path a tick, its direction reused in between), without it at the same postures, and
/// with a search always under way (what a searching tick costs).
fn escape(c: &mut Criterion) {
    let s = scene::load(root().join("scenes/p6r_falling_ball.toml")).unwrap();
    let run = Recorded::run(&s, |r| r.escape.is_some());
    assert!(run.steps.len() > 500, "{} escaping ticks", run.steps.len());
    let mut g = c.benchmark_group("escape");
    for (name, enabled, refresh) in [
        ("p6r_falling_ball_escaping", true, 0.02),
        ("p6r_falling_ball_without_escape", false, 0.02),
        ("p6r_falling_ball_search_every_tick", true, 1e-9),
    ] {
        let mut params = s.params.clone();
        params.avoidance.escape.enabled = enabled;
        params.avoidance.escape.refresh = refresh;
        let mut ctl = Controller::new(s.robot.clone(), s.geometry.clone(), params).unwrap();
        ctl.reserve_obstacles(s.obstacles.len());
        ctl.start(&s.q0).unwrap();
        run.replay(&mut g, name, &mut ctl);
    }
    g.finish();
}

/// `count` spheres 3–8 m from the base, scattered on a spiral: far from every link.
fn far_obstacles(count: usize) -> Vec<Obstacle> {
    (0..count)
        .map(|i| {
            let a = i as f64 * 2.399;
            let r = 3.0 + 5.0 * (i as f64 / count.max(1) as f64);
            let p = Vector3::new(r * a.cos(), r * a.sin(), (i % 7) as f64 * 0.3);
            let shape = if i % 2 == 0 {
                Geometry::Sphere { radius: 0.1 }
            } else {
                Geometry::Box {
                    size: Vector3::new(0.2, 0.3, 0.1),
                }
            };
            Obstacle::new(
                format!("far{i}"),
                shape,
                Pose::from_parts(Translation3::from(p), Default::default()),
            )
            .unwrap()
        })
        .collect()
}

fn obstacles(c: &mut Criterion) {
    let s = scene::load(root().join("scenes/iiwa_boxes_spheres.toml")).unwrap();
    let own = s.obstacles.len();
    tick(c, "obstacles", "iiwa_4", &s, far_obstacles(4 - own), false);
    tick(c, "obstacles", "iiwa_256", &s, far_obstacles(256 - own), false);
}

/// The mesh-robot issue's target: one `Controller::step` of each mesh robot's ball scene,
/// replaying its own closed loop in order, against the P6R seed scene's loop in the same
/// group (target: each ≤ 3 × `meshes/p6r_seed_plane`).
fn meshes(c: &mut Criterion) {
    let mut g = c.benchmark_group("meshes");
    for (name, file) in [
        ("p6r_seed_plane", "scenes/p6r_plane.toml"),
        ("panda_ball", "scenes/panda_ball.toml"),
        ("ur5_ball", "scenes/ur5_ball.toml"),
        ("kinova_ball", "scenes/kinova_ball.toml"),
    ] {
        let s = scene::load(root().join(file)).unwrap();
        let run = Recorded::run(&s, |_| true);
        let mut ctl = Controller::new(s.robot.clone(), s.geometry.clone(), s.params.clone()).unwrap();
        ctl.reserve_obstacles(s.obstacles.len());
        ctl.start(&s.q0).unwrap();
        run.replay(&mut g, name, &mut ctl);
    }
    g.finish();
}

fn scene_runs(c: &mut Criterion) {
    let s = scene::load(root().join("scenes/p6r_plane.toml")).unwrap();
    let steps = sim::step_count(&s) as u64 + 1;
    let mut g = c.benchmark_group("scene");
    g.sample_size(20);
    g.throughput(Throughput::Elements(steps));
    g.bench_function("p6r_plane_rk4", |b| {
        b.iter(|| black_box(sim::run(&s, None).unwrap().steps))
    });
    #[cfg(feature = "rerun")]
    g.bench_function("p6r_plane_rk4_logged_to_memory", |b| {
        b.iter(|| {
            let (rec, storage) = rerun::RecordingStreamBuilder::new("assur_bench")
                .memory()
                .unwrap();
            let mut logger = assur::io::log::RerunLogger::new(rec, 1);
            let steps = sim::run(&s, Some(&mut logger)).unwrap().steps;
            logger.finish().unwrap();
            black_box((steps, storage.take().len()))
        })
    });
    g.finish();
}

criterion_group!(benches, kernel, controller, escape, obstacles, meshes, scene_runs);
criterion_main!(benches);
