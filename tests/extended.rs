//! The extended Jacobian written out for the standard chains equals the one Davies' method
//! and the numerical annihilator build from the graph.

mod common;

use assur::control::dense::DenseSolver;
use assur::control::extended::{self, TaskRows};
use assur::davies::p6r;
use assur::davies::solver::{self, Policy};
use assur::davies::system::RobotSystem;
use assur::davies::virtual_chain::{CollisionChain, TaskMask, frame_from_normal};
use assur::io::urdf::{self, LoadOptions};
use assur::kinematics::{Kinematics, LinkId, Robot};
use common::{Rng, crate_path, random_dims, random_posture};
use nalgebra::{DMatrix, DVector, Unit, Vector3};

/// The written-out system (task rows as K N_sa, then one row per chain) in a kernel, and as
/// matrices.
fn written_out(
    robot: &Robot,
    k: &Kinematics,
    mask: &TaskMask,
    task: &[f64; 6],
    chains: &[(LinkId, Vector3<f64>, Vector3<f64>, f64)],
) -> (DenseSolver, DMatrix<f64>, DVector<f64>) {
    let mut kernel = DenseSolver::new(robot.dof());
    let m = mask.count() + chains.len();
    kernel.reset(m);
    extended::task_rows(robot, k, mask, TaskRows::Screw, task, &mut kernel);
    for (i, (link, p, n, z)) in chains.iter().enumerate() {
        extended::normal_row(robot, k, *link, p, n, kernel.row_mut(mask.count() + i));
        kernel.rhs_mut()[mask.count() + i] = *z;
    }
    let a = DMatrix::from_fn(m, robot.dof(), |r, c| kernel.row(r)[c]);
    let b = DVector::from_fn(m, |r, _| kernel.rhs_mut()[r]);
    (kernel, a, b)
}

#[test]
fn pose_task_rows_equal_k_n_sa_of_the_seed_system() {
    let mut rng = Rng::new(77);
    for _ in 0..300 {
        let dims = random_dims(&mut rng);
        let (tx, ty) = (rng.uniform(-1.4, 1.4), rng.uniform(-1.4, 1.4));
        let robot = assur::io::urdf::p6r(&dims).unwrap();
        let chain = p6r::elbow_chain(&robot, tx, ty).unwrap();
        let mut sys = RobotSystem::new(&robot, TaskMask::POSE, vec![chain.clone()]).unwrap();
        let q = random_posture(&robot, &mut rng);
        let k = robot.forward(&q).unwrap();
        let task: [f64; 6] = std::array::from_fn(|_| rng.uniform(-0.2, 0.2));
        let z = rng.uniform(-0.1, 0.1);
        let (general, _) = sys.solve_at(&robot, &k, &task, &[z], &Policy::default()).unwrap();
        let p = robot.point_on_link(&k, chain.link, &chain.local_point);
        let (mut kernel, a, b) = written_out(
            &robot,
            &k,
            &TaskMask::POSE,
            &task,
            &[(chain.link, p, chain.frame * Vector3::z(), z)],
        );
        assert!((&a - &general.kn_sa).amax() < 1e-12);
        let rhs = -(&general.kn_p * sys.primary_from_twist(&task, &[z]).unwrap());
        assert!((&b - rhs).amax() < 1e-12);
        let (d1, d2) = (
            a.determinant(),
            p6r::det_closed_form(&dims, &std::array::from_fn(|i| q[i]), tx, ty),
        );
        assert!((d1 - d2).abs() <= 1e-9 * d2.abs().max(1e-12), "{d1} vs {d2}");
        // The kernel's det (from its LU) and σ_min (estimated or exact) against nalgebra.
        let solved = kernel.solve(&Policy::Stop { threshold: 1e-9 }).unwrap();
        assert!((solved.monitor.det - d1).abs() <= 1e-10 * d1.abs().max(1e-12));
        let smin = a.singular_values().min();
        assert!(
            (solved.monitor.sigma_min - smin).abs() <= 1e-10 * smin.max(1e-6),
            "σ_min {} vs {smin}",
            solved.monitor.sigma_min
        );
    }
}

#[test]
fn position_task_rows_give_the_general_solution_and_singular_values() {
    let robot = urdf::load(crate_path("urdf/iiwa14.urdf"), &LoadOptions::default()).unwrap();
    let mut rng = Rng::new(78);
    let links = ["iiwa_link_3", "iiwa_link_4", "iiwa_link_5", "iiwa_link_7"];
    for _ in 0..100 {
        let q = random_posture(&robot, &mut rng);
        let k = robot.forward(&q).unwrap();
        let chains: Vec<CollisionChain> = links
            .iter()
            .map(|l| CollisionChain {
                link: robot.link_id(l).unwrap(),
                local_point: Vector3::new(rng.uniform(-0.05, 0.05), 0.06, rng.uniform(0.0, 0.1)),
                frame: frame_from_normal(&Unit::new_normalize(Vector3::new(
                    rng.uniform(-1.0, 1.0),
                    rng.uniform(-1.0, 1.0),
                    rng.uniform(-1.0, 1.0),
                ))),
            })
            .collect();
        let mut sys = RobotSystem::new(&robot, TaskMask::POSITION, chains.clone()).unwrap();
        let task: [f64; 6] = std::array::from_fn(|_| rng.uniform(-0.2, 0.2));
        let z: Vec<f64> = (0..4).map(|_| rng.uniform(-0.05, 0.05)).collect();
        let policy = Policy::Stop { threshold: 1e-9 };
        let (general, sol) = sys.solve_at(&robot, &k, &task, &z, &policy).unwrap();
        let rows: Vec<_> = chains
            .iter()
            .zip(&z)
            .map(|(c, &z_rate)| {
                (
                    c.link,
                    robot.point_on_link(&k, c.link, &c.local_point),
                    c.frame * Vector3::z(),
                    z_rate,
                )
            })
            .collect();
        let (_, a, b) = written_out(&robot, &k, &TaskMask::POSITION, &task, &rows);
        let fast = solver::solve(&a, &b, &policy).unwrap();
        let scale = sol.rates.amax().max(1.0);
        assert!(
            (&fast.rates - &sol.rates).amax() < 1e-9 * scale,
            "{} vs {}",
            fast.rates,
            sol.rates
        );
        let (s1, s2) = (a.singular_values(), general.kn_sa.singular_values());
        let mut s1: Vec<f64> = s1.iter().copied().collect();
        let mut s2: Vec<f64> = s2.iter().copied().collect();
        s1.sort_by(f64::total_cmp);
        s2.sort_by(f64::total_cmp);
        for (x, y) in s1.iter().zip(&s2) {
            assert!((x - y).abs() < 1e-10, "{s1:?} vs {s2:?}");
        }
        assert!((a.determinant().abs() - general.kn_sa.determinant().abs()).abs() < 1e-10);
    }
}

#[test]
fn other_masks_are_left_to_the_general_solver() {
    let mask = TaskMask([true, true, true, true, true, false]);
    assert!(!extended::supports(&mask));
    assert!(extended::supports(&TaskMask::POSE) && extended::supports(&TaskMask::POSITION));
}

/// A pair's normal rate from the links' twists equals its collision row times the rates, for
/// every link of random P6Rs at random postures, points, normals and rates.
#[test]
fn normal_rates_from_body_twists_equal_the_rows_times_the_rates() {
    let mut rng = Rng::new(91);
    for _ in 0..200 {
        let robot = assur::io::urdf::p6r(&random_dims(&mut rng)).unwrap();
        let k = robot.forward(&random_posture(&robot, &mut rng)).unwrap();
        let x: Vec<f64> = (0..robot.dof()).map(|_| rng.uniform(-2.0, 2.0)).collect();
        let mut twists = [[0.0; 6]; assur::control::dense::MAX_DOF + 1];
        extended::body_twists(&k, &x, &mut twists);
        let mut row = vec![0.0; robot.dof()];
        for link in 0..robot.links.len() {
            let link = LinkId(link);
            let p = Vector3::new(
                rng.uniform(-1.0, 1.0),
                rng.uniform(-1.0, 1.0),
                rng.uniform(0.0, 1.5),
            );
            let n = Unit::new_normalize(Vector3::new(rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0), 0.5));
            extended::normal_row(&robot, &k, link, &p, &n, &mut row);
            let by_row: f64 = row.iter().zip(&x).map(|(a, b)| a * b).sum();
            let by_twist = extended::normal_rate(&robot, &twists, link, &p, &n);
            assert!(
                (by_row - by_twist).abs() <= 1e-12 * (1.0 + by_row.abs()),
                "{by_row} vs {by_twist}"
            );
        }
    }
}

/// The bound that lets a deferred stage skip the free rows: the point-velocity layout's
/// σ_min is at least `point_velocity_factor` times the σ_min of the square system the task's
/// screw rows make with any chain row (interlacing), and the factor is `σ_min(T)` exactly.
#[test]
fn the_point_velocity_factor_bounds_the_free_rows_by_the_extended_system() {
    let sv = |rows: &[f64], m: usize, n: usize| {
        let s = DMatrix::from_row_slice(m, n, rows).singular_values();
        s.iter().copied().fold(f64::MAX, f64::min)
    };
    let mut rng = Rng::new(17);
    for _ in 0..200 {
        let robot = assur::io::urdf::p6r(&random_dims(&mut rng)).unwrap();
        let k = robot.forward(&random_posture(&robot, &mut rng)).unwrap();
        let n = robot.dof();
        let task = [0.0; 6];
        let (mut pv, mut full) = (DenseSolver::new(n), DenseSolver::new(n));
        pv.reset(6);
        extended::task_rows(
            &robot,
            &k,
            &TaskMask::POSE,
            TaskRows::PointVelocity,
            &task,
            &mut pv,
        );
        full.reset(7);
        extended::task_rows(&robot, &k, &TaskMask::POSE, TaskRows::Screw, &task, &mut full);
        let link = LinkId((rng.next_u64() % robot.links.len() as u64) as usize);
        let p = Vector3::new(
            rng.uniform(-1.0, 1.0),
            rng.uniform(-1.0, 1.0),
            rng.uniform(0.0, 1.5),
        );
        let normal = Unit::new_normalize(Vector3::new(rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0), 0.5));
        extended::normal_row(&robot, &k, link, &p, &normal, full.row_mut(6));
        let tip = robot.tip_pose(&k).translation.vector;
        let factor = extended::point_velocity_factor(&TaskMask::POSE, &tip);
        let (free_min, full_min) = (sv(pv.matrix(), 6, n), sv(full.matrix(), 7, n));
        assert!(
            free_min >= factor * full_min * (1.0 - 1e-12),
            "{free_min} < {factor} × {full_min}"
        );
        // T [ω; v] = [v − p × ω; ω] as a matrix: its smallest singular value is the factor.
        let mut t = DMatrix::zeros(6, 6);
        let skew = tip.cross_matrix();
        for r in 0..3 {
            for c in 0..3 {
                t[(r, c)] = -skew[(r, c)];
            }
            t[(r, r + 3)] = 1.0;
            t[(r + 3, r)] = 1.0;
        }
        let t_min = t.singular_values().iter().copied().fold(f64::MAX, f64::min);
        assert!((t_min - factor).abs() <= 1e-12, "σ_min(T) {t_min} vs {factor}");
    }
    assert_eq!(
        extended::point_velocity_factor(&TaskMask::POSITION, &Vector3::new(3.0, 0.0, 1.0)),
        1.0
    );
}

/// The null-space projection `(I − A⁺A) g` of the kernel equals the SVD's, for the task rows
/// of random P6Rs: 6 × 7 (one free direction: the LQ's last reflector, kept between calls
/// and made again after each factorisation) and 3 × 7 (a position task: the general path).
#[test]
fn the_null_space_projection_is_the_svds() {
    let mut rng = Rng::new(29);
    let mut compared = 0;
    // One kernel per mask for all the robots: a null vector kept from the last system fails.
    let mut kernels = [DenseSolver::new(7), DenseSolver::new(7)];
    for _ in 0..100 {
        let robot = assur::io::urdf::p6r(&random_dims(&mut rng)).unwrap();
        let k = robot.forward(&random_posture(&robot, &mut rng)).unwrap();
        let n = robot.dof();
        for (mask, kernel) in [TaskMask::POSE, TaskMask::POSITION].iter().zip(&mut kernels) {
            let m = mask.count();
            kernel.reset(m);
            extended::task_rows(&robot, &k, mask, TaskRows::PointVelocity, &[0.0; 6], kernel);
            assert!(kernel.factor());
            let a = DMatrix::from_row_slice(m, n, kernel.matrix());
            let svd = a.clone().svd(false, true);
            let vt = svd.v_t.unwrap();
            for _ in 0..3 {
                let g: Vec<f64> = (0..n).map(|_| rng.uniform(-1.0, 1.0)).collect();
                let gv = DVector::from_column_slice(&g);
                let row_space = vt.rows(0, m).transpose() * (vt.rows(0, m) * &gv);
                let expected = &gv - row_space;
                let mut ours = g.clone();
                assert!(kernel.project_out_row_space(&mut ours));
                let ours = DVector::from_column_slice(&ours);
                assert!(
                    (&ours - &expected).norm() <= 1e-12 * gv.norm(),
                    "{m} rows: {ours} vs {expected}"
                );
                assert!((&a * &ours).norm() <= 1e-12 * gv.norm());
                compared += 1;
            }
        }
    }
    assert_eq!(compared, 600);
}

/// The task's unit null vector (`DenseSolver::null_direction`) is the SVD's (up to sign), for the pose rows of random P6Rs written into one kernel without an
/// explicit factorisation: writing rows drops the factor of the last robot's, so the vector
/// is made from the new rows. A position task (3 × 7) has none.
#[test]
fn the_null_direction_is_the_svds_after_each_rewrite() {
    let mut rng = Rng::new(31);
    let mut kernel = DenseSolver::new(7);
    for _ in 0..50 {
        let robot = assur::io::urdf::p6r(&random_dims(&mut rng)).unwrap();
        let k = robot.forward(&random_posture(&robot, &mut rng)).unwrap();
        kernel.reset(6);
        let rates = [0.0; 6];
        extended::task_rows(
            &robot,
            &k,
            &TaskMask::POSE,
            TaskRows::PointVelocity,
            &rates,
            &mut kernel,
        );
        let a = DMatrix::from_row_slice(6, 7, kernel.matrix());
        let vt = a.clone().svd(false, true).v_t.unwrap();
        let w = DVector::from_column_slice(kernel.null_direction().expect("a regular 6 × 7 task"));
        assert!((w.norm() - 1.0).abs() < 1e-12, "|w| = {}", w.norm());
        // Unit and orthogonal to the SVD's row space: the null vector, up to sign.
        assert!((&vt * &w).norm() < 1e-12, "{}", &vt * &w);
        assert!((&a * &w).norm() < 1e-12 * a.norm());
        kernel.reset(3);
        extended::task_rows(
            &robot,
            &k,
            &TaskMask::POSITION,
            TaskRows::PointVelocity,
            &rates,
            &mut kernel,
        );
        assert!(kernel.null_direction().is_none());
    }
}

/// The monitor's warm start along a moving posture: one kernel follows a P6R with one chain
/// in small steps (as a run's ticks do), with a jump to a new posture and robot every 100
/// steps (rates up to 1 rad/s, 2 ms apart). σ_min and σ_max equal the SVD's to 1e-10 at every
/// step, jumps included, and in the small steps the extrapolated start lets σ_min's inverse
/// iteration stop after fewer than three passes on average (2.4 here; starting from the last
/// vector alone it takes 4.5). A second kernel solving the same systems without the condition
/// number (the default) reports the same det and σ_min and no σ_max where it estimated.
#[test]
fn the_warm_started_monitor_follows_a_moving_posture() {
    let mut rng = Rng::new(41);
    let mut kernel = DenseSolver::new(7);
    kernel.set_condition(true);
    let mut plain = DenseSolver::new(7);
    let (mut moving_passes, mut moving_steps) = (0, 0);
    for _ in 0..4 {
        let dims = random_dims(&mut rng);
        let robot = assur::io::urdf::p6r(&dims).unwrap();
        let chain = p6r::elbow_chain(&robot, rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0)).unwrap();
        let q0 = random_posture(&robot, &mut rng);
        let rates: Vec<f64> = (0..robot.dof()).map(|_| rng.uniform(-1.0, 1.0)).collect();
        let mut k = robot.workspace();
        for step in 0..100 {
            let t = 2e-3 * step as f64;
            let q: Vec<f64> = q0
                .iter()
                .zip(&rates)
                .map(|(q, r)| q + r * t + 0.3 * r * t * t)
                .collect();
            robot.update(&q, &mut k).unwrap();
            let p = robot.point_on_link(&k, chain.link, &chain.local_point);
            kernel.reset(7);
            extended::task_rows(
                &robot,
                &k,
                &TaskMask::POSE,
                TaskRows::Screw,
                &[0.1; 6],
                &mut kernel,
            );
            extended::normal_row(
                &robot,
                &k,
                chain.link,
                &p,
                &(chain.frame * Vector3::z()),
                kernel.row_mut(6),
            );
            let a = DMatrix::from_row_slice(7, 7, kernel.matrix());
            plain.reset(7);
            plain.matrix_mut().copy_from_slice(kernel.matrix());
            plain.rhs_mut().copy_from_slice(kernel.rhs());
            let without = plain.solve(&Policy::Stop { threshold: 1e-9 }).unwrap().monitor;
            let solved = kernel.solve(&Policy::Stop { threshold: 1e-9 }).unwrap();
            let sv = a.singular_values();
            let (smin, smax) = (sv.min(), sv.max());
            let m = solved.monitor;
            assert!(
                (m.sigma_min - smin).abs() <= 1e-10 * smin,
                "step {step}: σ_min {} vs {smin}",
                m.sigma_min
            );
            let sigma_max = m.sigma_max.expect("asked for");
            assert!(
                (sigma_max - smax).abs() <= 1e-10 * smax,
                "step {step}: σ_max {sigma_max} vs {smax}"
            );
            let condition = m.condition.expect("asked for");
            assert!(
                (condition * m.sigma_min / sigma_max - 1.0).abs() < 1e-14,
                "step {step}"
            );
            // The same σ_min iteration, unless σ_max's did not converge and the SVD gave both.
            assert_eq!(without.det, m.det, "step {step}");
            if without.exact == m.exact {
                assert_eq!(without.sigma_min, m.sigma_min, "step {step}");
            }
            assert_eq!(without.sigma_max.is_none(), !without.exact, "step {step}");
            if step >= 2 && !m.exact {
                moving_passes += kernel.estimate_passes()[0];
                moving_steps += 1;
            }
        }
    }
    assert!(moving_steps >= 300, "{moving_steps} estimated steps");
    let mean = moving_passes as f64 / moving_steps as f64;
    assert!(mean < 3.0, "σ_min took {mean} passes per step");
}

/// `solve_and_unit` gives, bit for bit, the solution and `A⁻¹ e_r` of `solve_rates` followed by
/// `unit_solution`, for the sizes with a fixed-size pass (6, 7) and one without (5), for every
/// row `r`; a singular system (a repeated row) writes no unit solution.
#[test]
fn the_paired_unit_solve_equals_the_two_solves() {
    let mut rng = Rng::new(7);
    let policy = Policy::Stop { threshold: 1e-9 };
    let mut compared = 0;
    for n in [5, 6, 7] {
        let (mut paired, mut single) = (DenseSolver::new(n), DenseSolver::new(n));
        for trial in 0..20 {
            let a: Vec<f64> = (0..n * n).map(|_| rng.uniform(-1.0, 1.0)).collect();
            let b: Vec<f64> = (0..n).map(|_| rng.uniform(-1.0, 1.0)).collect();
            let r = trial % n;
            for kernel in [&mut paired, &mut single] {
                kernel.reset(n);
                kernel.matrix_mut().copy_from_slice(&a);
                kernel.rhs_mut().copy_from_slice(&b);
            }
            let (mut w_paired, mut w_single) = (vec![0.0; n], vec![0.0; n]);
            let (solved, written) = paired.solve_and_unit(&policy, false, r, &mut w_paired).unwrap();
            let alone = single.solve_rates(&policy).unwrap();
            assert!(single.unit_solution(r, &mut w_single));
            assert!(written, "n {n} trial {trial}");
            assert_eq!((solved.status, paired.x()), (alone.status, single.x()), "n {n}");
            assert_eq!(w_paired, w_single, "n {n} trial {trial}");
            compared += 1;
        }
        // Row 1 repeated: no factor, no unit solution.
        let mut a: Vec<f64> = (0..n * n).map(|_| rng.uniform(-1.0, 1.0)).collect();
        a.copy_within(0..n, n);
        paired.reset(n);
        paired.matrix_mut().copy_from_slice(&a);
        paired.rhs_mut().fill(0.5);
        let mut w = vec![7.0; n];
        let (solved, written) = paired.solve_and_unit(&policy, false, 0, &mut w).unwrap();
        assert_ne!(solved.status, assur::davies::solver::Status::Regular);
        assert!(!written && w.iter().all(|v| *v == 7.0));
    }
    assert_eq!(compared, 60);
}
