//! The controller as a user calls it from their own loop: bad parameters and inputs are
//! refused by name, and an obstacle's velocity given by the caller reaches the chain as
//! feed-forward.

mod common;

use assur::control::task::Target;
use assur::davies::virtual_chain::TaskMask;
use assur::io::urdf;
use assur::spatial::screw::Pose;
use assur::world::{Geometry, MeshMode, Obstacle, RobotGeometry};
use assur::{ControlError, Controller, Params};
use common::crate_path;
use nalgebra::{Translation3, Vector3};

const Q: [f64; 7] = [0.0, 0.3, 1.2, -1.6, 0.1, 0.9, 0.0];

fn build(params: Params) -> Result<Controller, ControlError> {
    let robot = urdf::load(crate_path("urdf/p6r.urdf"), &Default::default()).unwrap();
    let shapes = RobotGeometry::new(&robot, MeshMode::ConvexHull).unwrap();
    Controller::new(robot, shapes, params)
}

/// The target that holds the tip where it is at `Q`, and the elbow (link 3's origin) there.
fn held_at_q(robot: &assur::kinematics::Robot) -> (Target, Vector3<f64>) {
    let k = robot.forward(&Q).unwrap();
    let target = Target {
        pose: robot.tip_pose(&k),
        rates: [0.0; 6],
    };
    let elbow = robot
        .link_pose(&k, robot.link_id("link3").unwrap())
        .translation
        .vector;
    (target, elbow)
}

fn key_of(e: ControlError) -> &'static str {
    match e {
        ControlError::BadParameter { key, .. } => key,
        other => panic!("expected a bad parameter, got {other}"),
    }
}

#[test]
fn bad_parameters_are_refused_by_name() {
    let mut p = Params::default();
    p.avoidance.influence_distance = p.avoidance.safety_distance;
    assert_eq!(key_of(build(p).unwrap_err()), "avoidance.influence_distance");
    let mut p = Params::default();
    p.avoidance.attach = assur::control::avoidance::Attachment::Fixed {
        link: "elbow".into(),
        point: [0.0; 3],
    };
    let e = build(p).unwrap_err();
    assert!(e.to_string().contains("no link named `elbow`"), "{e}");
    let p = Params {
        mask: TaskMask([true, true, true, true, true, false]),
        ..Params::default()
    };
    assert_eq!(key_of(build(p).unwrap_err()), "mask");
}

#[test]
fn bad_postures_and_targets_are_typed_errors() {
    let mut c = build(Params::default()).unwrap();
    let (target, _) = held_at_q(c.robot());
    let e = c.step(0.0, &Q[..6], &target, &[]).unwrap_err();
    assert!(matches!(e, ControlError::Kinematics(_)), "{e}");
    let mut q = Q;
    q[3] = f64::NAN;
    let e = c.step(0.0, &q, &target, &[]).unwrap_err();
    assert!(e.to_string().contains("j4"), "{e}");
    let bad = Target {
        rates: [0.0, f64::INFINITY, 0.0, 0.0, 0.0, 0.0],
        ..target
    };
    assert!(matches!(
        c.step(0.0, &Q, &bad, &[]),
        Err(ControlError::NonFinite("target rates"))
    ));
}

#[test]
fn the_obstacle_velocity_given_by_the_caller_is_fed_forward() {
    let mut c = build(Params::default()).unwrap();
    // A ball 0.1 m from the elbow, inside the influence distance.
    let (target, elbow) = held_at_q(c.robot());
    let centre = elbow + Vector3::new(0.0, -0.25, 0.0);
    let mut ball = Obstacle::new(
        "ball",
        Geometry::Sphere { radius: 0.1 },
        Pose::from_parts(Translation3::from(centre), Default::default()),
    )
    .unwrap();
    let robot = c.robot().clone();
    let still = c.step(0.0, &Q, &target, std::slice::from_ref(&ball)).unwrap();
    // Held target, ball at rest: nothing approaches, so the cap does not bind and no chain
    // is taken (DESIGN §4); the pair is within reach and guarded.
    assert!(still.report.chains.is_empty(), "{:?}", still.report.chains);
    let pair = still
        .report
        .pairs
        .iter()
        .filter(|p| robot.link(p.link).body > 0)
        .min_by(|a, b| a.distance.total_cmp(&b.distance))
        .copied()
        .unwrap();
    assert!(still.report.guards.iter().any(|g| g.contact.link == pair.link));
    assert_eq!(still.regime, assur::Regime::Tracking);
    let n = pair.normal;
    // The ball approaches the elbow along the normal at 0.2 m/s.
    let v = n * 0.2;
    ball.set_velocity(&v, &Vector3::zeros());
    let moving = c.step(0.0, &Q, &target, std::slice::from_ref(&ball)).unwrap();
    assert_eq!(moving.report.chains.len(), 1, "{:?}", moving.report.pairs);
    assert_eq!(moving.regime, assur::Regime::Avoiding);
    let chain = moving.report.chains[0];
    assert_eq!(chain.contact.link, pair.link);
    let qdot = moving.qdot.to_vec();
    // Velocity limits scale the whole rate vector.
    let scale = moving.report.velocity_scale.map_or(1.0, |(_, s)| s);
    assert_eq!(moving.status, assur::davies::solver::Status::Regular);
    assert!((chain.contact.obstacle_rate - 0.2).abs() < 1e-12);
    // Held target: the free motion does not move the elbow, so relative to the ball it
    // approaches at 0.2 m/s, faster than the damper allows; the attachment is commanded
    // the allowed approach plus the ball's own normal velocity, and the rates realise it.
    let expected = c.params().avoidance.z_rate(chain.contact.distance, -0.2) + 0.2;
    assert!(
        (chain.z_rate - expected).abs() < 1e-12,
        "{} vs {expected}",
        chain.z_rate
    );
    assert!(chain.z_rate > 0.1);
    let k = c.robot().forward(&Q).unwrap();
    let pv = c
        .robot()
        .point_velocity(&k, chain.contact.link, &chain.contact.local, &qdot)
        .unwrap();
    let realised = pv.dot(&n);
    assert!(
        (realised - chain.z_rate * scale).abs() < 1e-9,
        "{realised} vs {} × {scale}",
        chain.z_rate
    );
}

/// How far from the singular family a2 + a3c3 + a4c34 = 0 (the wrist centre at d4 from the
/// $2 axis: singular for the task alone, at the same angles whatever the arm's size) a P6R of
/// the given size is first damped, holding its pose, approaching it along θ3 under `scale`:
/// the distance in θ3 (rad), 0 if never.
fn damped_from(size: f64, scale: assur::davies::solver::SigmaScale) -> f64 {
    use assur::davies::p6r::{self, Dims};
    use assur::davies::solver::{Policy, Status};
    let dims = Dims {
        a2: 0.6 * size,
        a3: 0.5 * size,
        a4: 0.3 * size,
        d4: 0.1 * size,
    };
    let robot = assur::io::urdf::p6r(&dims).unwrap();
    let shapes = RobotGeometry::new(&robot, MeshMode::ConvexHull).unwrap();
    let params = Params {
        policy: Policy::Damp {
            threshold: 0.01,
            max_damping: 0.05,
        },
        sigma_scale: scale,
        rest_gain: 0.0,
        ..Params::default()
    };
    let mut c = Controller::new(robot, shapes, params).unwrap();
    let posture = |theta3: f64| [0.0, 0.3, theta3, -0.25, 0.3, 0.9, 0.0];
    // θ3* where the factor vanishes, by bisection (it is positive at 2.0, negative at 2.8).
    let f3 = |t: f64| p6r::factors(&dims, &posture(t), 0.0, 0.0).f3;
    let (mut lo, mut hi) = (2.0, 2.8);
    assert!(f3(lo) > 0.0 && f3(hi) < 0.0);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if f3(mid) > 0.0 { lo = mid } else { hi = mid }
    }
    // From 0.5 rad short of it, closer by 1 % a step: the first damped posture.
    let mut delta = 0.5;
    while delta > 1e-4 {
        let q = posture(lo - delta);
        let k = c.robot().forward(&q).unwrap();
        let target = Target {
            pose: c.robot().tip_pose(&k),
            rates: [0.0; 6],
        };
        if matches!(
            c.step(0.0, &q, &target, &[]).unwrap().status,
            Status::Damped { .. }
        ) {
            return delta;
        }
        delta *= 0.99;
    }
    0.0
}

/// Thresholds are scale-free (issue 9 item 1): an arm of the same shape at a fifth of the
/// seed's size is damped over about the same joint region; read as absolute σ, the same
/// threshold damps it over a far larger one.
#[test]
fn the_damping_threshold_follows_the_arm_size() {
    use assur::davies::solver::SigmaScale;
    let seed = damped_from(1.0, SigmaScale::Robot);
    let small = damped_from(0.2, SigmaScale::Robot);
    let small_absolute = damped_from(0.2, SigmaScale::Absolute);
    assert!(seed > 1e-3, "the seed size is damped near the family: {seed}");
    assert!(
        (small / seed - 1.0).abs() < 0.35,
        "same region: {small} rad vs {seed} rad"
    );
    assert!(
        small_absolute > 2.0 * seed,
        "absolute: {small_absolute} rad vs {seed} rad"
    );
    eprintln!(
        "damped from {seed:.4} rad short of the family (seed size), {small:.4} (a fifth), {small_absolute:.4} (a fifth, absolute σ)"
    );
}

#[test]
fn the_seed_chain_length_is_that_of_the_shipped_p6r() {
    let robot = urdf::load(crate_path("urdf/p6r.urdf"), &Default::default()).unwrap();
    let l = assur::control::self_collision::chain_length(&robot);
    assert_eq!(l, assur::davies::solver::SEED_CHAIN_LENGTH);
}

/// The condition number is an option of the monitor: with `condition` on, every step's
/// monitor has σ_max and σ_max/σ_min; off (the default), the steps' rates, det and σ_min are
/// the same bit for bit, and σ_max is absent wherever the monitor estimated (the SVD's
/// fallback brings it either way). Over a held pose with a ball approaching the elbow, so that
/// chains come and go (the look-ahead escape off: it swings the elbow away before a chain is
/// needed).
#[test]
fn the_condition_number_is_reported_when_asked() {
    let mut first_order = Params::default();
    first_order.avoidance.escape.enabled = false;
    let mut plain = build(first_order.clone()).unwrap();
    let mut asked = build(Params {
        condition: true,
        ..first_order
    })
    .unwrap();
    let robot = plain.robot().clone();
    let (target, elbow) = held_at_q(&robot);
    let mut q = Q.to_vec();
    let (mut with_chain, mut estimated) = (0, 0);
    for step in 0..200 {
        let t = 1e-3 * step as f64;
        let centre = elbow + Vector3::new(0.0, -0.3 + 0.5 * t, 0.0);
        let mut ball = Obstacle::new(
            "ball",
            Geometry::Sphere { radius: 0.1 },
            Pose::from_parts(Translation3::from(centre), Default::default()),
        )
        .unwrap();
        ball.set_velocity(&Vector3::new(0.0, 0.5, 0.0), &Vector3::zeros());
        let balls = std::slice::from_ref(&ball);
        let a = asked.step(t, &q, &target, balls).unwrap();
        let (a_qdot, a_monitor) = (a.qdot.to_vec(), a.monitor);
        let p = plain.step(t, &q, &target, balls).unwrap();
        assert_eq!(p.qdot, &a_qdot[..], "step {step}");
        assert_eq!(p.monitor.det, a_monitor.det, "step {step}");
        // The same σ_min iteration, unless σ_max's did not converge and the SVD gave both.
        if p.monitor.exact == a_monitor.exact {
            assert_eq!(p.monitor.sigma_min, a_monitor.sigma_min, "step {step}");
        } else {
            assert!(
                (p.monitor.sigma_min / a_monitor.sigma_min - 1.0).abs() < 1e-10,
                "step {step}"
            );
        }
        let sigma_max = a_monitor.sigma_max.expect("asked for");
        let condition = a_monitor.condition.expect("asked for");
        assert!(
            sigma_max >= a_monitor.sigma_min && sigma_max.is_finite(),
            "step {step}"
        );
        assert!((condition * a_monitor.sigma_min / sigma_max - 1.0).abs() < 1e-12);
        if !p.monitor.exact {
            assert_eq!((p.monitor.sigma_max, p.monitor.condition), (None, None));
            estimated += 1;
        }
        with_chain += usize::from(!p.report.chains.is_empty());
        for (qi, v) in q.iter_mut().zip(&a_qdot) {
            *qi += 1e-3 * v;
        }
    }
    assert!(
        with_chain >= 20 && estimated >= 100,
        "{with_chain} with a chain, {estimated} estimated"
    );
}

/// `Params::default()` is what a scene with only `[robot]`, `[task]` and `[sim]` gets, field
/// by field (compared serialised), and both pass the one validation.
#[test]
fn the_default_parameters_are_those_of_a_minimal_scene() {
    let text = r#"
        [robot]
        urdf = "urdf/p6r.urdf"
        initial = { j2 = 0.3, j3 = 1.2, j4 = -1.6, j5 = 0.1, j6 = 0.9 }
        [task]
        type = "hold"
        duration = 1.0
        [sim]
        dt = 0.01
        duration = 1.0
    "#;
    let scene = assur::io::scene::parse(text, &crate_path("minimal.toml")).unwrap();
    let as_json = |p: &Params| serde_json::to_value(p).unwrap();
    assert_eq!(as_json(&scene.params), as_json(&Params::default()));
    assert!(Params::default().validate(&scene.robot).is_ok());
    // The policy damps below 1e-2 for an arm of the seed's size, scaled by the arm's.
    assert_eq!(Params::default().policy.threshold(), 1e-2);
}

#[test]
fn every_parameter_is_checked_in_one_place() {
    let robot = urdf::load(crate_path("urdf/p6r.urdf"), &Default::default()).unwrap();
    let refused = |edit: fn(&mut Params)| {
        let mut p = Params::default();
        edit(&mut p);
        key_of(p.validate(&robot).unwrap_err())
    };
    assert_eq!(refused(|p| p.gain = -1.0), "gain");
    assert_eq!(refused(|p| p.gain = f64::INFINITY), "gain");
    assert_eq!(refused(|p| p.rest_gain = f64::NAN), "rest_gain");
    assert_eq!(refused(|p| p.gradient_gain = -0.5), "gradient_gain");
    assert_eq!(
        refused(|p| p.policy = assur::davies::solver::Policy::Stop { threshold: 0.0 }),
        "policy.threshold"
    );
    assert_eq!(
        refused(|p| {
            p.policy = assur::davies::solver::Policy::Damp {
                threshold: 1e-2,
                max_damping: -1.0,
            }
        }),
        "policy.max_damping"
    );
    assert_eq!(
        refused(|p| p.avoidance.disabled_pairs = Some(vec![["link2".into(), "link9".into()]])),
        "avoidance.disabled_pairs"
    );
    assert_eq!(
        refused(|p| p.mask = TaskMask([true, false, true, false, true, false])),
        "mask"
    );
}

/// A serial arm of `n` revolute joints (axes z, y, y, x, y, z, … repeating), 0.18 m links,
/// each a capsule collider.
fn chain_urdf(n: usize) -> String {
    let axes = ["0 0 1", "0 1 0", "0 1 0", "1 0 0", "0 1 0", "0 0 1"];
    let mut text = String::from(r#"<robot name="chain"><link name="l0"/>"#);
    for i in 1..=n {
        text += &format!(
            r#"<link name="l{i}"><collision><origin xyz="0 0 0.09"/><geometry><cylinder radius="0.03" length="0.18"/></geometry></collision></link>
<joint name="j{i}" type="revolute"><parent link="l{p}"/><child link="l{i}"/><origin xyz="0 0 {z}"/><axis xyz="{a}"/><limit lower="-3" upper="3" velocity="3" effort="10"/></joint>"#,
            p = i - 1,
            z = if i == 1 { 0.0 } else { 0.18 },
            a = axes[(i - 1) % axes.len()],
        );
    }
    text + "</robot>"
}

/// The tick at every size from 6 to 16 joints (the dense solver's fixed-size paths for 6, 7
/// and 8, its generic path beyond): with a ball near the middle of the arm, the rates are
/// finite, the tip moves with the task rates exactly (J q̇ = v, a pose hold with a small
/// offset to correct; the task neither relaxed nor scaled at any size), and from 8 joints on
/// a chain takes the ball coming at the arm (at 7, selection gives this pair no chain).
#[test]
fn the_tick_runs_at_every_size_from_6_to_16_joints() {
    for n in 6..=16 {
        let robot = urdf::load_str(&chain_urdf(n), None, &Default::default()).unwrap();
        assert_eq!(robot.dof(), n);
        let shapes = RobotGeometry::new(&robot, MeshMode::ConvexHull).unwrap();
        let mut c = Controller::new(robot, shapes, Params::default()).unwrap();
        let q: Vec<f64> = (0..n).map(|i| 0.3 + 0.1 * (i as f64).sin()).collect();
        let k = c.robot().forward(&q).unwrap();
        let tip = c.robot().tip_pose(&k);
        // The target 1 cm off along x, so the task rates are not zero.
        let target = Target {
            pose: Pose::from_parts(
                Translation3::from(tip.translation.vector + Vector3::new(0.01, 0.0, 0.0)),
                tip.rotation,
            ),
            rates: [0.0; 6],
        };
        let middle = c.robot().link_id(&format!("l{}", n / 2)).unwrap();
        let near = c.robot().link_pose(&k, middle).translation.vector + Vector3::new(0.0, 0.16, 0.09);
        let mut ball = Obstacle::new(
            "ball",
            Geometry::Sphere { radius: 0.05 },
            Pose::from_parts(Translation3::from(near), Default::default()),
        )
        .unwrap();
        // Coming at the arm faster than the damper allows: a chain takes it.
        ball.set_velocity(&Vector3::new(0.0, -0.3, 0.0), &Vector3::zeros());
        c.start(&q).unwrap();
        let cmd = c.step(0.0, &q, &target, std::slice::from_ref(&ball)).unwrap();
        assert!(
            cmd.qdot.iter().all(|v| v.is_finite()),
            "{n} joints: {:?}",
            cmd.qdot
        );
        let relaxed = matches!(cmd.regime, assur::Regime::TaskRelaxed { .. });
        let scaled = cmd.report.velocity_scale.is_some();
        assert!(!relaxed && !scaled, "{n} joints: {:?}", cmd.regime);
        if n >= 8 {
            assert!(!cmd.report.chains.is_empty(), "{n} joints: no chain");
        }
        let qdot = cmd.qdot.to_vec();
        let twist = c.robot().tip_twist(&k, &qdot).unwrap();
        // The task rates [v_tip; ω] of the feedback (gain 10 on the 1 cm error).
        let p = tip.translation.vector;
        let w = Vector3::new(twist[0], twist[1], twist[2]);
        let v_tip = Vector3::new(twist[3], twist[4], twist[5]) + w.cross(&p);
        assert!(
            (v_tip - Vector3::new(0.1, 0.0, 0.0)).norm() < 1e-9,
            "{n} joints: tip {v_tip:?}"
        );
        assert!(w.norm() < 1e-9, "{n} joints: ω {w:?}");
    }
}

/// A caller may hand the controller another obstacle at the same place of its slice between
/// ticks (a perception pipeline that rebuilds its list): the new one is measured as itself,
/// not through what was cached for the old one at the same pose (this panicked, a plane's
/// cache read for a capsule, and would have measured a ball of the old radius).
#[test]
fn another_obstacle_at_the_same_place_of_the_slice_is_measured_as_itself() {
    let mut c = build(Params::default()).unwrap();
    let (target, elbow) = held_at_q(c.robot());
    let at = Pose::from_parts(
        Translation3::from(elbow + Vector3::new(0.0, 0.0, 0.3)),
        Default::default(),
    );
    let below = Pose::from_parts(Translation3::new(0.0, 0.0, -0.2), Default::default());
    let sequence = [
        Obstacle::new("floor", Geometry::Plane, below).unwrap(),
        Obstacle::new(
            "pillar",
            Geometry::Capsule {
                radius: 0.05,
                length: 0.2,
            },
            below,
        )
        .unwrap(),
        Obstacle::new("small", Geometry::Sphere { radius: 0.05 }, at).unwrap(),
        Obstacle::new("large", Geometry::Sphere { radius: 0.15 }, at).unwrap(),
    ];
    for o in &sequence {
        let seen = c
            .step(0.0, &Q, &target, std::slice::from_ref(o))
            .unwrap()
            .clearance;
        let mut fresh = build(Params::default()).unwrap();
        let alone = fresh
            .step(0.0, &Q, &target, std::slice::from_ref(o))
            .unwrap()
            .clearance;
        assert_eq!(seen, alone, "{}", o.name);
    }
}
