//! Throughput of `assur sweep` (the singularity-map issue's target: ≥ 10⁶ P6R cells per
//! second on this 2-core machine): the seed's posture and plane, a 512 × 512 map over
//! (θ3, θ4) computed in parallel (`sweep/p6r_512x512`, reported as cells per second), and one
//! cell on one thread (`sweep/p6r_cell`).
//!
//! `cargo bench --no-default-features --bench sweep`.

use std::hint::black_box;
use std::path::Path;

use assur::davies::p6r;
use assur::io::urdf;
use assur::sweep::{self, Axis, Evaluator, Spec};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};

fn spec(robot: &assur::kinematics::Robot, n: usize) -> Spec {
    Spec {
        q: vec![0.0, 0.3, 1.2, -1.6, 0.1, 0.9, 0.0],
        axes: [2, 3].map(|joint| Axis {
            joint,
            range: (-2.8, 2.8),
            points: n,
        }),
        plane_angles: (std::f64::consts::FRAC_PI_2, 0.15),
        attach: p6r::elbow(robot).unwrap(),
    }
}

fn maps(c: &mut Criterion) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("urdf/p6r.urdf");
    let robot = urdf::load(&path, &Default::default()).unwrap();
    let n = 512;
    let s = spec(&robot, n);
    let mut g = c.benchmark_group("sweep");
    g.throughput(Throughput::Elements((n * n) as u64));
    g.sample_size(20);
    g.bench_function("p6r_512x512", |b| {
        b.iter(|| black_box(sweep::sweep(&robot, &s).unwrap()))
    });
    g.throughput(Throughput::Elements(1));
    g.sample_size(100);
    let mut ev = Evaluator::new(&robot, &s).unwrap();
    let mut a = 0.0;
    g.bench_function("p6r_cell", |b| {
        b.iter(|| {
            a = if a > 2.0 { -2.0 } else { a + 1e-3 };
            black_box(ev.at(black_box(a), 0.4).unwrap())
        })
    });
    g.finish();
}

criterion_group!(benches, maps);
criterion_main!(benches);
