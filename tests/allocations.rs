//! The control tick allocates nothing after construction: a counting global allocator (per
//! thread, so other tests in this binary do not disturb it) around hundreds of ticks with
//! the integrator's stages, on the P6R and the iiwa, with chains active, inactive and
//! damped; and a whole scene run allocates the same for N and 2N steps.

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use assur::Controller;
use assur::davies::solver::{Policy, Status};
use assur::io::scene;
use assur::sim;
use assur::sim::integrate::{self, Stages};
use common::crate_path;

struct Counting;

thread_local! {
    static COUNT: Cell<u64> = const { Cell::new(0) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        COUNT.with(|c| c.set(c.get() + 1));
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        COUNT.with(|c| c.set(c.get() + 1));
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations() -> u64 {
    COUNT.with(|c| c.get())
}

/// What the ticks of one scene went through.
#[derive(Default, Debug)]
struct Seen {
    ticks: usize,
    with_chains: usize,
    without_chains: usize,
    damped: usize,
    /// Ticks where a guard binds (the prioritised solve runs).
    binding: usize,
    /// Ticks that take the look-ahead escape.
    escaping: usize,
    allocations: u64,
}

/// Integrates `q` over one step of `s` from `t` with the tick's rates `qdot`, the controller
/// giving the rates of the integrator's stages (what `sim::run` does).
fn advance(s: &scene::Scene, c: &mut Controller, t: f64, q: &mut [f64], stages: &mut Stages, qdot: &[f64]) {
    integrate::step(s.integrator, t, s.dt, q, stages, qdot, |ts, qs, out| {
        c.stage(ts, qs, &s.trajectory.sample(ts), out)
    })
    .unwrap();
}

/// Runs `ticks` control ticks of `scene` (RK4 stages included) outside `sim::run`, counting
/// the allocations of the ticks alone.
/// The smallest distance of `pairs` (infinite when there are none).
fn nearest_pair(pairs: &[assur::world::Pair]) -> f64 {
    pairs.iter().map(|p| p.distance).fold(f64::INFINITY, f64::min)
}

fn tick_scene(file: &str, ticks: usize, damp: bool, authority: bool, escape: bool) -> Seen {
    let mut s = scene::load(crate_path(file)).unwrap();
    s.params.avoidance.escape.enabled = escape;
    if authority {
        s.params.avoidance.selection = assur::control::avoidance::Selection::Authority;
    }
    if damp && let Policy::Stop { threshold } = s.params.policy {
        s.params.policy = Policy::Damp {
            threshold,
            max_damping: 0.05,
        };
    }
    let mut c = Controller::new(s.robot.clone(), s.geometry.clone(), s.params.clone()).unwrap();
    let mut obstacles: Vec<_> = s.obstacles.iter().map(|o| o.obstacle.clone()).collect();
    let n = s.robot.dof();
    let (mut q, mut qdot, mut stages) = (s.q0.clone(), vec![0.0; n], Stages::new(n));
    c.start(&s.q0).unwrap();
    let mut seen = Seen::default();
    let before = allocations();
    for i in 0..ticks {
        let t = i as f64 * s.dt;
        for (o, so) in obstacles.iter_mut().zip(&s.obstacles) {
            so.update(t, o);
        }
        let target = s.trajectory.sample(t);
        let cmd = c.step(t, &q, &target, &obstacles).unwrap();
        qdot.copy_from_slice(cmd.qdot);
        seen.ticks += 1;
        if cmd.report.chains.is_empty() {
            seen.without_chains += 1;
        } else {
            seen.with_chains += 1;
        }
        if matches!(cmd.status, Status::Damped { .. }) {
            seen.damped += 1;
        }
        if cmd.report.guards.iter().any(|g| g.binding) {
            seen.binding += 1;
        }
        if cmd.report.escape.is_some() {
            seen.escaping += 1;
        }
        advance(&s, &mut c, t, &mut q, &mut stages, &qdot);
    }
    seen.allocations = allocations() - before;
    seen
}

#[test]
fn ticks_allocate_nothing_with_chains_active_inactive_and_damped() {
    let runs = [
        ("scenes/p6r_plane.toml", 1500, false, false, false),
        ("scenes/p6r_singular_stop.toml", 1200, true, false, false),
        ("scenes/iiwa_boxes_spheres.toml", 800, false, false, false),
        ("scenes/iiwa_position_two_chains.toml", 800, false, false, false),
        ("scenes/p6r_moving_plane.toml", 800, false, false, false),
        // Selection by authority (its projections and Gram–Schmidt basis) allocates nothing.
        ("scenes/p6r_plane.toml", 1500, false, true, false),
        ("scenes/iiwa_position_two_chains.toml", 800, false, true, false),
        // A guard binding (link7, fixed by the task): the prioritised solve with its boxes.
        ("scenes/p6r_task_locked_link.toml", 1500, false, false, false),
        // The look-ahead escape searching and steering (opt-in).
        ("scenes/p6r_falling_ball.toml", 1500, false, false, true),
        ("scenes/iiwa_position_two_chains.toml", 1500, false, false, true),
        // Mesh robots (convex hulls of example-robot-data's meshes): the climbing hulls,
        // warm starts and far-pair bounds.
        ("scenes/panda_ball.toml", 1200, false, false, false),
        ("scenes/ur5_ball.toml", 1200, false, false, false),
        ("scenes/kinova_ball.toml", 1200, false, false, false),
        // A point cloud (its tree's branch and bound, warm-started).
        ("scenes/p6r_box_cloud.toml", 1500, false, false, false),
    ];
    let mut total = Seen::default();
    for (file, ticks, damp, authority, escape) in runs {
        let seen = tick_scene(file, ticks, damp, authority, escape);
        assert_eq!(seen.allocations, 0, "{file}: {seen:?}");
        total.ticks += seen.ticks;
        total.with_chains += seen.with_chains;
        total.without_chains += seen.without_chains;
        total.damped += seen.damped;
        total.binding += seen.binding;
        total.escaping += seen.escaping;
    }
    println!("allocation-free ticks: {total:?}");
    assert!(
        total.with_chains > 100
            && total.without_chains > 100
            && total.damped > 10
            && total.binding > 100
            && total.escaping > 100,
        "the runs must cover chains active, inactive and damped, guards binding and escapes: {total:?}"
    );
}

#[test]
fn a_scene_run_allocates_the_same_for_n_and_2n_steps() {
    let count = |duration: f64| {
        let mut s = scene::load(crate_path("scenes/p6r_plane.toml")).unwrap();
        s.duration = duration;
        let before = allocations();
        let summary = sim::run(&s, None).unwrap();
        (allocations() - before, summary.steps)
    };
    let (a, na) = count(1.0);
    let (b, nb) = count(2.0);
    assert_eq!(nb, 2 * na);
    assert_eq!(a, b, "{a} allocations for {na} steps, {b} for {nb}");
}

#[test]
fn sweep_cells_allocate_nothing() {
    use assur::sweep::{Axis, Evaluator, Spec};
    let robot = assur::io::urdf::load(crate_path("urdf/p6r.urdf"), &Default::default()).unwrap();
    let spec = Spec {
        q: vec![0.0, 0.3, 1.2, -1.6, 0.1, 0.9, 0.0],
        axes: [2, 3].map(|joint| Axis {
            joint,
            range: (-2.8, 2.8),
            points: 40,
        }),
        plane_angles: (1.2, 0.15),
        attach: assur::davies::p6r::elbow(&robot).unwrap(),
    };
    let mut ev = Evaluator::new(&robot, &spec).unwrap();
    ev.at(0.1, 0.2).unwrap();
    let before = allocations();
    let mut singular = 0;
    for i in 0..40 {
        for j in 0..40 {
            // The grid crosses θ3 = 0 exactly (every cell there singular: the SVD path).
            let m = ev
                .at(
                    spec.axes[0].value(i) * (i != 20) as u8 as f64,
                    spec.axes[1].value(j),
                )
                .unwrap();
            singular += usize::from(m.sigma_min < 1e-12);
        }
    }
    assert_eq!(allocations() - before, 0);
    assert!(singular >= 40, "the singular path was taken: {singular}");
}

/// A sensor's cloud replaced every tick within its capacity (a cloud drifting 0.1 mm per
/// tick, its size changing between half and all of the capacity), the controller ticking
/// against it with chains active: no allocation, and the distances follow the new points.
#[test]
fn cloud_updates_within_capacity_and_their_ticks_allocate_nothing() {
    use assur::world::Obstacle;
    use nalgebra::{Point3, Vector3};
    let s = scene::load(crate_path("scenes/p6r_box_cloud.toml")).unwrap();
    let shipped = s.obstacles[0].obstacle.cloud().unwrap();
    let base: Vec<Point3<f64>> = shipped
        .points()
        .iter()
        .map(|p| Point3::new(p.x, p.y, p.z))
        .collect();
    let mut cloud = Obstacle::points_with_capacity(
        "camera",
        &base,
        shipped.radius(),
        base.len(),
        s.obstacles[0].obstacle.pose,
    )
    .unwrap();
    let mut c = Controller::new(s.robot.clone(), s.geometry.clone(), s.params.clone()).unwrap();
    c.reserve_obstacles(1);
    c.start(&s.q0).unwrap();
    let n = s.robot.dof();
    let (mut q, mut qdot, mut stages) = (s.q0.clone(), vec![0.0; n], Stages::new(n));
    let mut frame = base.clone();
    let (mut with_chains, mut nearest) = (0, f64::INFINITY);
    let before = allocations();
    for i in 0..1500 {
        let t = i as f64 * s.dt;
        let count = base.len() / 2 + (i * 37) % (base.len() / 2 + 1);
        let drift = Vector3::new(0.0, 1e-4 * i as f64, 0.0);
        for (f, b) in frame.iter_mut().zip(&base) {
            *f = b - drift;
        }
        // A prefix of the points in the index's order: part of the box, then all of it.
        cloud.set_points(&frame[..count]).unwrap();
        let obstacles = std::slice::from_ref(&cloud);
        let target = s.trajectory.sample(t);
        let cmd = c.step(t, &q, &target, obstacles).unwrap();
        qdot.copy_from_slice(cmd.qdot);
        with_chains += usize::from(!cmd.report.chains.is_empty());
        nearest = nearest.min(nearest_pair(&cmd.report.pairs));
        advance(&s, &mut c, t, &mut q, &mut stages, &qdot);
    }
    assert_eq!(allocations() - before, 0);
    assert!(with_chains > 100, "chains active in {with_chains} ticks");
    assert!(nearest.is_finite() && nearest < 0.1, "nearest pair {nearest}");
    let over = vec![Point3::origin(); base.len() + 1];
    let e = cloud.set_points(&over).unwrap_err().to_string();
    assert!(e.contains("`camera`") && e.contains("capacity"), "{e}");
}

/// A mesh robot's hull with cloud points inside it (a cloud filling a box across the
/// Panda's forearm at the start, the escape on): the inside points' projections are the
/// nearest face planes', not parry's EPA (which allocates), so the ticks allocate nothing
/// while the pair is measured in penetration.
#[test]
fn ticks_with_cloud_points_inside_a_hull_allocate_nothing() {
    use assur::world::Obstacle;
    let mut s = scene::load(crate_path("scenes/panda_ball.toml")).unwrap();
    s.params.avoidance.escape.enabled = true;
    let k = s.robot.forward(&s.q0).unwrap();
    let link = s.robot.link_id("panda_link5").unwrap();
    let centre = s.robot.link_pose(&k, link).translation.vector;
    let points: Vec<[f64; 3]> = (0..4000)
        .map(|i| {
            let f = |m: usize| ((i * m) % 997) as f64 / 997.0 - 0.5;
            [
                centre.x + 0.2 * f(31),
                centre.y + 0.2 * f(67),
                centre.z + 0.2 * f(101),
            ]
        })
        .collect();
    let cloud = Obstacle::points("inside", &points, 0.004, assur::spatial::screw::Pose::identity()).unwrap();
    let mut c = Controller::new(s.robot.clone(), s.geometry.clone(), s.params.clone()).unwrap();
    c.reserve_obstacles(1);
    c.start(&s.q0).unwrap();
    let n = s.robot.dof();
    let (mut q, mut qdot, mut stages) = (s.q0.clone(), vec![0.0; n], Stages::new(n));
    let obstacles = std::slice::from_ref(&cloud);
    // The first tick sizes the buffers.
    let target = s.trajectory.sample(0.0);
    c.step(0.0, &q, &target, obstacles).unwrap();
    let (before, mut deepest) = (allocations(), f64::INFINITY);
    for i in 1..300 {
        let t = i as f64 * s.dt;
        let target = s.trajectory.sample(t);
        let cmd = c.step(t, &q, &target, obstacles).unwrap();
        qdot.copy_from_slice(cmd.qdot);
        deepest = deepest.min(nearest_pair(&cmd.report.pairs));
        advance(&s, &mut c, t, &mut q, &mut stages, &qdot);
    }
    assert_eq!(allocations() - before, 0);
    assert!(deepest < -0.01, "a link inside the cloud: deepest pair {deepest}");
}
