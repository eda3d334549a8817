//! The reachability oracle against brute force (issue 24): on the P6R with one plane, the
//! self-motion manifold of a pose task is one-dimensional; tracing every branch densely
//! gives its best clearance, which the oracle's bounded search must find to 1e-3 m.

mod common;

use assur::control::selfmotion::SelfMotion;
use assur::davies::virtual_chain::TaskMask;
use assur::reach::{ReachOptions, best_clearance};
use assur::world::Ahead;
use common::{Rng, crate_path};

/// Walks the one-dimensional manifold from `q` one way (`sign` along the unit null vector
/// first) in arc steps of `h` (rad, each projected back), handing each posture's clearance
/// to `visit` until it returns false, a joint limit, or `max` steps.
fn walk(
    scene: &assur::sim::Scene,
    sm: &mut SelfMotion,
    (target, q): (&assur::spatial::screw::Pose, &[f64]),
    (sign, h, max): (f64, f64, usize),
    mut visit: impl FnMut(f64) -> bool,
) {
    let robot = &scene.robot;
    let obstacles: Vec<_> = scene.obstacles.iter().map(|o| o.obstacle.clone()).collect();
    let now = Ahead {
        obstacles: &obstacles,
        seconds: 0.0,
    };
    let mut x = q.to_vec();
    let mut previous: Option<Vec<f64>> = None;
    for _ in 0..max {
        if !visit(sm.clearance(robot, &scene.geometry, &x, now, 1.0).unwrap()) {
            return;
        }
        assert_eq!(sm.basis(robot, &x), 1);
        let mut d = sm.direction(0).to_vec();
        // Keep walking the same way.
        let flip = match &previous {
            Some(p) => d.iter().zip(p).map(|(a, b)| a * b).sum::<f64>() < 0.0,
            None => sign < 0.0,
        };
        if flip {
            d.iter_mut().for_each(|v| *v = -*v);
        }
        let mut next: Vec<f64> = x.iter().zip(&d).map(|(x, d)| x + h * d).collect();
        let inside = next.iter().zip(&robot.joints).all(|(v, j)| j.limits.contains(*v));
        if !inside || !sm.project(robot, target, &mut next, 10, 1e-10).within(1e-9) {
            return;
        }
        previous = Some(d);
        x = next;
    }
}

/// The best clearance seen walking the manifold through `q` both ways in arc steps of `h`,
/// up to `max` steps each way.
fn trace(
    scene: &assur::sim::Scene,
    sm: &mut SelfMotion,
    target: &assur::spatial::screw::Pose,
    q: &[f64],
    h: f64,
    max: usize,
) -> f64 {
    let mut best = f64::NEG_INFINITY;
    for sign in [1.0, -1.0] {
        walk(scene, sm, (target, q), (sign, h, max), |c| {
            best = best.max(c);
            true
        });
    }
    best
}

/// The target of the scene's line at `t`, the scene's start brought onto it, its clearance,
/// and the oracle's answer from there (default options).
fn oracle_at(
    scene: &assur::sim::Scene,
    sm: &mut SelfMotion,
    t: f64,
) -> (assur::spatial::screw::Pose, Vec<f64>, f64, assur::reach::Reach) {
    let robot = &scene.robot;
    let obstacles: Vec<_> = scene.obstacles.iter().map(|o| o.obstacle.clone()).collect();
    let target = scene.trajectory.sample(t).pose;
    let mut q = scene.q0.clone();
    assert!(sm.project(robot, &target, &mut q, 100, 1e-10).within(1e-10));
    let reach = best_clearance(
        robot,
        &scene.geometry,
        &obstacles,
        &target,
        TaskMask::POSE,
        &q,
        &ReachOptions::default(),
    )
    .unwrap()
    .expect("the start is on the target");
    let now = Ahead {
        obstacles: &obstacles,
        seconds: 0.0,
    };
    let start = sm.clearance(robot, &scene.geometry, &q, now, 1.0).unwrap();
    (target, q, start, reach)
}

#[test]
fn the_oracle_finds_the_best_clearance_of_the_p6r_manifold() {
    let scene = assur::io::scene::load(crate_path("scenes/p6r_plane.toml")).unwrap();
    let robot = &scene.robot;
    let mut sm = SelfMotion::new(robot, &scene.geometry, TaskMask::POSE, 1);
    // The end of the seed's line: the elbow pushed toward the plane.
    let (target, q, start_clearance, reach) = oracle_at(&scene, &mut sm, 3.0);
    // Brute force: every branch reached from 48 starts in the limits, each traced densely.
    let mut rng = Rng::new(7);
    let mut brute = f64::NEG_INFINITY;
    let mut branches = 0;
    for start in 0..=48 {
        let mut x: Vec<f64> = if start == 0 {
            q.clone()
        } else {
            robot
                .joints
                .iter()
                .map(|j| rng.uniform(j.limits.lower, j.limits.upper))
                .collect()
        };
        if !sm.project(robot, &target, &mut x, 100, 1e-10).within(1e-10) {
            continue;
        }
        branches += 1;
        brute = brute.max(trace(&scene, &mut sm, &target, &x, 2e-3, 20_000));
    }
    assert!(branches >= 5, "only {branches} starts reached the target");
    eprintln!(
        "oracle {:.6} m, brute force {brute:.6} m over {branches} traced starts; the start's clearance {start_clearance:.6} m",
        reach.clearance,
    );
    assert!(
        (reach.clearance - brute).abs() <= 1e-3,
        "oracle {} vs brute force {brute}",
        reach.clearance
    );
    // From the posture given, the ascent stays on its branch: no lower than where it began,
    // no higher than that branch's best (traced), nor than the best of all.
    let own = reach.from_given.expect("the posture given is on the target");
    let branch = trace(&scene, &mut sm, &target, &q, 2e-3, 20_000);
    eprintln!(
        "from the posture given {own:.6} m: began at {start_clearance:.6}, its branch's best {branch:.6}"
    );
    assert!(
        own >= start_clearance - 1e-12,
        "{own} below the start's {start_clearance}"
    );
    assert!(
        own <= branch + 1e-3 && own <= reach.clearance + 1e-12,
        "{own} vs {branch}, {}",
        reach.clearance
    );
    // The posture returned is on the target, within the limits, and has that clearance.
    assert!(sm.task_error(robot, &reach.posture, &target).within(1e-6));
    assert!(
        reach
            .posture
            .iter()
            .zip(&robot.joints)
            .all(|(v, j)| j.limits.contains(*v))
    );
}

/// The last clearance walking the manifold from `q` one way (`sign` first) in arc steps of
/// `h` while the clearance does not fall: the local maximum a climb that way reaches.
fn climb_trace(
    scene: &assur::sim::Scene,
    sm: &mut SelfMotion,
    target: &assur::spatial::screw::Pose,
    q: &[f64],
    (sign, h): (f64, f64),
) -> f64 {
    let mut value = f64::NEG_INFINITY;
    walk(scene, sm, (target, q), (sign, h, 20_000), |c| {
        let up = c >= value;
        if up {
            value = c;
        }
        up
    });
    value
}

/// The climb from the posture given (steps of at most 0.05 rad, each posture at least as
/// clear as the last) against brute force on the P6R's one-dimensional manifold: it ends at
/// the local maximum a dense walk reaches one way or the other without the clearance
/// falling (to 1e-3 m), at several instants of the seed's line.
#[test]
fn the_climb_reaches_the_local_maximum_of_its_branch() {
    let scene = assur::io::scene::load(crate_path("scenes/p6r_plane.toml")).unwrap();
    let robot = &scene.robot;
    let mut sm = SelfMotion::new(robot, &scene.geometry, TaskMask::POSE, 1);
    let mut nontrivial = 0;
    for t in [0.0, 1.0, 2.0, 3.0] {
        let (target, q, start, reach) = oracle_at(&scene, &mut sm, t);
        let climb = reach
            .climb_from_given
            .expect("the posture given is on the target");
        let ways = [1.0, -1.0].map(|sign| climb_trace(&scene, &mut sm, &target, &q, (sign, 2e-3)));
        eprintln!(
            "t = {t}: climb {climb:.6} m, dense walks {:.6} / {:.6} m, start {start:.6} m",
            ways[0], ways[1]
        );
        assert!(
            ways.iter().any(|w| (climb - w).abs() <= 1e-3),
            "t = {t}: climb {climb} vs the walks {ways:?}"
        );
        assert!(climb <= reach.clearance + 1e-12);
        if climb > start + 1e-3 {
            nontrivial += 1;
        }
    }
    assert!(
        nontrivial >= 2,
        "only {nontrivial} instants where the climb went anywhere"
    );
}

/// A world whose target is held at one pose and whose obstacles stand still: the verdict in
/// time then reaches the whole clear arc of the self-motion through the start, given time.
struct Still<'a>(&'a assur::sim::Scene, assur::spatial::screw::Pose);

impl assur::reach::Timeline for Still<'_> {
    fn obstacles_at(&self, _: f64, obstacles: &mut [assur::world::Obstacle]) {
        for (o, s) in obstacles.iter_mut().zip(&self.0.obstacles) {
            *o = s.obstacle.clone();
        }
    }

    fn target_at(&self, _: f64) -> assur::spatial::screw::Pose {
        self.1
    }
}

/// The best clearance over the arc of the manifold through `q` that stays at least `floor`
/// clear, by dense walks both ways (steps of 2e-3 rad).
fn clear_arc_best(
    scene: &assur::sim::Scene,
    sm: &mut SelfMotion,
    target: &assur::spatial::screw::Pose,
    q: &[f64],
    floor: f64,
) -> f64 {
    let mut best = f64::NEG_INFINITY;
    for sign in [1.0, -1.0] {
        walk(scene, sm, (target, q), (sign, 2e-3, 20_000), |c| {
            best = best.max(c);
            c >= floor
        });
    }
    best
}

/// The verdict in time against brute force on the P6R and the seed's plane, the hand held
/// at its start pose: with 4 s it reaches the best clearance of the clear arc through the
/// start (a dense walk, to 2e-3 m: its samples are 0.02 rad apart); with the joints' speeds
/// cut to a hundredth it gets less far in the same time, and never below the start (as far
/// as with the option `speed_share` at 0.01). Each "kept" comes with a witness that holds
/// what it claims; one moved off the target, or held to slower joints, does not.
#[test]
fn the_verdict_in_time_reaches_the_clear_arc_through_the_start_as_the_speeds_allow() {
    use assur::reach::{InTimeOptions, in_time};
    let scene = assur::io::scene::load(crate_path("scenes/p6r_plane.toml")).unwrap();
    let robot = &scene.robot;
    let mut sm = SelfMotion::new(robot, &scene.geometry, TaskMask::POSE, 1);
    let (target, q, start, _) = oracle_at(&scene, &mut sm, 1.0);
    let obstacles: Vec<_> = scene.obstacles.iter().map(|o| o.obstacle.clone()).collect();
    let d_s = scene.params.avoidance.safety_distance;
    let options = InTimeOptions::default();
    let world = Still(&scene, target);
    let verdict = |robot: &assur::kinematics::Robot, t1: f64| {
        in_time(
            (robot, &scene.geometry),
            TaskMask::POSE,
            (&world, &obstacles),
            (0.0, t1),
            &q,
            d_s,
            &options,
        )
        .unwrap()
        .expect("the start is on the target")
    };
    let full = verdict(robot, 4.0);
    let dense = clear_arc_best(&scene, &mut sm, &target, &q, d_s - options.slack);
    eprintln!(
        "start {start:.6} m, in time {:?} ({} samples), dense walk of the clear arc {dense:.6} m",
        full.clearance, full.samples
    );
    assert_eq!(full.lost_at, None);
    let c = full.clearance.unwrap();
    assert!((c - dense).abs() <= 2e-3, "in time {c} vs the dense walk {dense}");
    assert!(
        c > start + 0.01,
        "the arc's best {c} is not above the start's {start}"
    );
    let mut slow = robot.clone();
    slow.joints.iter_mut().for_each(|j| j.limits.velocity *= 0.01);
    let cut = verdict(&slow, 4.0);
    let cc = cut.clearance.unwrap();
    eprintln!("speeds cut a hundredfold: {cc:.6} m ({} samples)", cut.samples);
    assert!(
        cc >= start - 1e-9 && cc < c - 1e-3,
        "{cc} vs start {start}, full {c}"
    );
    assert!(cut.samples < full.samples);
    let share = in_time(
        (robot, &scene.geometry),
        TaskMask::POSE,
        (&world, &obstacles),
        (0.0, 4.0),
        &q,
        d_s,
        &InTimeOptions {
            speed_share: 0.01,
            ..Default::default()
        },
    )
    .unwrap()
    .unwrap();
    assert!(
        (share.clearance.unwrap() - cc).abs() <= 1e-9,
        "speed_share 0.01: {:?} vs the slowed robot's {cc}",
        share.clearance
    );
    // Each "kept" comes with a motion that kept both, and the check of it can fail.
    let check = |v: &assur::reach::InTime, r: &assur::kinematics::Robot, t1| {
        common::witness::check(
            (r, &scene.geometry, TaskMask::POSE),
            (&world, &obstacles),
            (0.0, t1, d_s),
            &options,
            v,
        )
    };
    check(&full, robot, 4.0).unwrap();
    check(&cut, &slow, 4.0).unwrap();
    assert_eq!(full.witness.len(), 201, "a posture a slice over 4 s");
    let mut fast = full.clone();
    let mid = fast.witness.len() / 2;
    fast.witness[mid].1[3] += 0.5;
    assert!(
        check(&fast, robot, 4.0).is_err(),
        "a posture moved off the target passes"
    );
    let err = check(&full, &slow, 4.0).unwrap_err();
    assert!(err.contains("moved"), "{err}");
}

/// A ball 0.25 m in radius that arrives at the hand's target at t = 1 s (from 2 m away, at
/// 2 m/s) leaves no posture with the hand on target clear: the verdict in time loses the last
/// one no later than the slice after it arrives, and the instant's oracle agrees there.
#[test]
fn a_ball_that_swallows_the_hand_is_lost_by_the_time_it_arrives() {
    use assur::reach::{InTimeOptions, in_time};
    use assur::world::{Geometry, Obstacle};
    let mut scene = assur::io::scene::load(crate_path("scenes/p6r_plane.toml")).unwrap();
    let at = scene.trajectory.sample(1.0).pose.translation.vector;
    let pose =
        |c: nalgebra::Vector3<f64>| assur::spatial::screw::Pose::from_parts(c.into(), Default::default());
    let far = at + nalgebra::Vector3::new(2.0, 0.0, 0.0);
    let ball = Obstacle::new("ball", Geometry::Sphere { radius: 0.25 }, pose(far)).unwrap();
    scene.obstacles = vec![assur::sim::ScriptedObstacle {
        obstacle: ball,
        keys: vec![(0.0, pose(far)), (1.0, pose(at))],
    }];
    let obstacles: Vec<_> = scene.obstacles.iter().map(|o| o.obstacle.clone()).collect();
    let d_s = scene.params.avoidance.safety_distance;
    let options = InTimeOptions::default();
    let verdict = in_time(
        (&scene.robot, &scene.geometry),
        TaskMask::POSE,
        (&scene, &obstacles),
        (0.0, 2.0),
        &scene.q0,
        d_s,
        &options,
    )
    .unwrap()
    .expect("the start is on the target");
    eprintln!("{verdict:?}");
    let lost = verdict.lost_at.expect("lost");
    assert!(lost <= 1.0 + options.slice + 1e-9, "lost at {lost}");
    // The ball still 1 m off (its surface 0.75 m from the hand) at 0.5 s: not yet.
    assert!(lost > 0.5, "lost at {lost}");
    let mut there = obstacles.clone();
    assur::reach::Timeline::obstacles_at(&scene, lost, &mut there);
    let target = scene.trajectory.sample(lost).pose;
    let instant = best_clearance(
        &scene.robot,
        &scene.geometry,
        &there,
        &target,
        TaskMask::POSE,
        &scene.q0,
        &ReachOptions::default(),
    )
    .unwrap()
    .expect("postures on the target");
    assert!(
        instant.clearance < d_s,
        "the instant's oracle found {} m",
        instant.clearance
    );
}

/// The verdict in time follows one free direction: a task that leaves more is refused by
/// name, as are a span that runs backwards and a share of the speeds that is not positive.
#[test]
fn the_verdict_in_time_refuses_what_it_cannot_follow() {
    use assur::reach::{InTimeOptions, ReachError, in_time};
    let scene = assur::io::scene::load(crate_path("scenes/p6r_plane.toml")).unwrap();
    let obstacles: Vec<_> = scene.obstacles.iter().map(|o| o.obstacle.clone()).collect();
    let call = |mask, span, options: &InTimeOptions| {
        in_time(
            (&scene.robot, &scene.geometry),
            mask,
            (&scene, &obstacles),
            span,
            &scene.q0,
            0.05,
            options,
        )
    };
    let options = InTimeOptions::default();
    match call(TaskMask::POSITION, (0.0, 1.0), &options) {
        Err(ReachError::Option { key: "mask", reason }) => assert!(reason.contains("leaves 4"), "{reason}"),
        other => panic!("{other:?}"),
    }
    match call(TaskMask::POSE, (1.0, 0.5), &options) {
        Err(ReachError::Option { key: "t1", .. }) => {}
        other => panic!("{other:?}"),
    }
    for share in [0.0, -0.5, f64::NAN] {
        let options = InTimeOptions {
            speed_share: share,
            ..Default::default()
        };
        match call(TaskMask::POSE, (0.0, 1.0), &options) {
            Err(ReachError::Option {
                key: "speed_share", ..
            }) => {}
            other => panic!("speed_share {share}: {other:?}"),
        }
    }
}

/// The verdict in time is never "lost" where a run kept both: on the named scenes where the
/// default method completes (one free direction), the pseudo-inverse's violation is judged
/// avoidable at its instant and kept in time — the default's own run, from the same start
/// within the same limits, is a witness.
#[test]
fn the_verdict_in_time_keeps_what_the_default_method_kept() {
    use assur::control::Method;
    use assur::sim::RunStatus;
    for name in [
        "p6r_plane",
        "p6r_box",
        "p6r_two_obstacles",
        "p6r_moving_plane",
        "iiwa_boxes_spheres",
    ] {
        let mut s = assur::io::scene::load(crate_path(&format!("scenes/{name}.toml"))).unwrap();
        assert_eq!(
            s.robot.dof(),
            s.params.mask.count() + 1,
            "{name}: one free direction"
        );
        let default = assur::sim::run(&s, None).unwrap();
        assert_eq!(default.status, RunStatus::Completed, "{name}");
        s.params.method = Method::Pseudoinverse;
        let baseline = assur::sim::run(&s, None).unwrap();
        let a = baseline.avoidability.expect("the baseline violates");
        eprintln!(
            "{name}: pseudo-inverse {} at {:.3} s, avoidable {}, kept in time {:?}",
            baseline.status.as_str(),
            a.t,
            a.avoidable,
            a.kept_in_time
        );
        assert!(a.avoidable, "{name}");
        assert_eq!(
            a.kept_in_time,
            Some(true),
            "{name}: lost at {:?}",
            a.lost_in_time_at
        );
        // And the motion it kept is one: its witness holds what it claims, and judged again
        // (also within the escape's share of the speeds) it is the summary's.
        common::witness::rejudge(&s, &a).unwrap_or_else(|e| panic!("{name}: {e}"));
    }
}
