//! Benchmarks: one extended-Jacobian solve of the seed's system, one whole run of the seed
//! scene, and the same run logged to an in-memory Rerun recording (the logging cost).
//!
//! `cargo bench --bench step` (criterion; medians in target/criterion/*/new/estimates.json).

use std::hint::black_box;
use std::path::Path;

use assur::p6r;
use assur::solver::Policy;
use assur::system::RobotSystem;
use assur::virtual_chain::TaskMask;
use assur::{scene, sim, urdf};
use criterion::{Criterion, criterion_group, criterion_main};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn solve_step(c: &mut Criterion) {
    let robot = urdf::load(root().join("urdf/p6r.urdf"), &Default::default()).unwrap();
    let chain = p6r::elbow_chain(&robot, 0.3, -0.2).unwrap();
    let mut sys = RobotSystem::new(&robot, TaskMask::POSE, vec![chain]).unwrap();
    let q = [0.1, 0.3, 0.8, -0.6, 0.1, 0.9, 0.0];
    let mut k = robot.workspace();
    let task = [0.05, -0.02, 0.03, 0.1, 0.0, -0.1];
    let policy = Policy::default();
    c.bench_function("p6r_fk_and_annihilator_solve", |b| {
        b.iter(|| {
            robot.update(black_box(&q), &mut k).unwrap();
            let (_, s) = sys
                .solve_at(&robot, &k, black_box(&task), &[0.02], &policy)
                .unwrap();
            black_box(s.rates[0])
        })
    });
    let chain = sys.collisions[0].clone();
    let mut kernel = assur::kernel::Kernel::new(robot.dof());
    c.bench_function("p6r_fk_and_extended_solve", |b| {
        b.iter(|| {
            robot.update(black_box(&q), &mut k).unwrap();
            kernel.reset(7);
            assur::extended::task_rows(
                &robot,
                &k,
                &TaskMask::POSE,
                assur::extended::TaskRows::Screw,
                black_box(&task),
                &mut kernel,
            );
            let p = robot.point_on_link(&k, chain.link, &chain.local_point);
            let n = chain.frame * nalgebra::Vector3::z();
            assur::extended::normal_row(&robot, &k, chain.link, &p, &n, kernel.row_mut(6));
            kernel.rhs_mut()[6] = 0.02;
            let s = kernel.solve(&policy).unwrap();
            black_box((s.monitor.det, kernel.x()[0]))
        })
    });
    robot.update(&q, &mut k).unwrap();
    sys.update(&robot, &k);
    c.bench_function("p6r_analyze_only", |b| {
        b.iter(|| black_box(sys.analyze().unwrap().kn_sa[(0, 0)]))
    });
    let a = sys.analyze().unwrap();
    c.bench_function("p6r_monitor_only", |b| {
        b.iter(|| black_box(assur::solver::monitor(&a.kn_sa).det))
    });
    c.bench_function("p6r_fk_only", |b| {
        b.iter(|| {
            robot.update(black_box(&q), &mut k).unwrap();
            black_box(k.prefix[7].translation.vector.x)
        })
    });
}

fn scene_runs(c: &mut Criterion) {
    let s = scene::load(root().join("scenes/p6r_plane.toml")).unwrap();
    let mut g = c.benchmark_group("p6r_plane_scene");
    g.sample_size(20);
    g.bench_function("run_without_logging", |b| {
        b.iter(|| black_box(sim::run(&s, None).unwrap().steps))
    });
    #[cfg(feature = "rerun")]
    g.bench_function("run_logged_to_memory", |b| {
        b.iter(|| {
            let (rec, storage) = rerun::RecordingStreamBuilder::new("assur_bench")
                .memory()
                .unwrap();
            let mut logger = assur::log::RerunLogger::new(rec, 1);
            let steps = sim::run(&s, Some(&mut logger)).unwrap().steps;
            logger.finish().unwrap();
            black_box((steps, storage.take().len()))
        })
    });
    g.finish();
}

criterion_group!(benches, solve_step, scene_runs);
criterion_main!(benches);
