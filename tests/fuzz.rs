//! Property-driven fuzzing (issue 10): the scene parser and the loop, the URDF loader and the
//! controller step, fed random inputs over many orders of magnitude within the documented
//! ranges (and mutated text beyond them). None may panic; every output is finite or a typed
//! error. `PROPTEST_CASES` raises the case counts for a longer run.

use assur::control::task::Target;
use assur::io::{scene, urdf};
use assur::kinematics::Geometry;
use assur::sim;
use assur::world::{MeshMode, Obstacle, RobotGeometry};
use assur::{Controller, Params};
use nalgebra::{Translation3, Vector3};
use proptest::prelude::*;

const DIR: &str = env!("CARGO_MANIFEST_DIR");

/// A magnitude spread over orders of magnitude: 10^e for e in [lo, hi], with a sign.
fn magnitude(lo: f64, hi: f64) -> impl Strategy<Value = f64> {
    (lo..hi, any::<bool>()).prop_map(|(e, neg)| if neg { -(10f64.powf(e)) } else { 10f64.powf(e) })
}

fn size() -> impl Strategy<Value = f64> {
    (-6.0..3.0f64).prop_map(|e| 10f64.powf(e))
}

fn shape() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("{ type = \"plane\" }".to_string()),
        (size(), size(), size())
            .prop_map(|(x, y, z)| format!("{{ type = \"box\", size = [{x:e}, {y:e}, {z:e}] }}")),
        size().prop_map(|r| format!("{{ type = \"sphere\", radius = {r:e} }}")),
        (size(), size())
            .prop_map(|(r, l)| format!("{{ type = \"cylinder\", radius = {r:e}, length = {l:e} }}")),
        (size(), size())
            .prop_map(|(r, l)| format!("{{ type = \"capsule\", radius = {r:e}, length = {l:e} }}")),
    ]
}

fn summary_is_finite(s: &sim::Summary) -> Result<(), String> {
    let text = serde_json::to_string(s).map_err(|e| e.to_string())?;
    // serde_json writes NaN and infinities as null; no summary field is optional-and-null
    // except those that say "none" (min_clearance and its place, collision, the oracle's
    // verdict of a run without a violation).
    let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| e.to_string())?;
    let allowed = [
        "min_clearance",
        "min_clearance_at",
        "collision",
        "min_self_clearance",
        "min_self_clearance_at",
        "avoidability",
    ];
    for (k, x) in v.as_object().unwrap() {
        if x.is_null() && !allowed.contains(&k.as_str()) {
            return Err(format!("{k} is null (NaN or infinite) in {text}"));
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(
        std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(96)
    ))]

    /// Random scenes through the parser and a short run.
    #[test]
    fn scenes_parse_and_run_without_panic_or_nan(
        shape in shape(),
        position in (magnitude(-3.0, 3.0), magnitude(-3.0, 3.0), magnitude(-3.0, 3.0)),
        rpy in (-10.0..10.0f64, -10.0..10.0f64, -10.0..10.0f64),
        by in (magnitude(-6.0, 3.0), magnitude(-6.0, 3.0), magnitude(-6.0, 3.0)),
        task_duration in (-2.0..2.0f64).prop_map(|e| 10f64.powf(e)),
        dt in (-3.0..-1.3f64).prop_map(|e| 10f64.powf(e)),
        method in prop_oneof![Just("annihilator"), Just("pseudoinverse"), Just("gradient_projection")],
        law in prop_oneof![Just("damper"), Just("hold"), Just("track")],
        safety in (-3.0..-1.0f64).prop_map(|e| 10f64.powf(e)),
        mask in prop_oneof![Just("pose"), Just("position")],
    ) {
        let placement = if shape.contains("plane") {
            format!("plane_angles = [{:e}, {:e}]", rpy.0, rpy.1)
        } else {
            format!("rpy = [{:e}, {:e}, {:e}]", rpy.0, rpy.1, rpy.2)
        };
        let text = format!(
            "[robot]\nurdf = \"{DIR}/urdf/p6r.urdf\"\ninitial = {{ j2 = 0.3, j3 = 1.2, j4 = -1.6, j6 = 0.9 }}\n\n\
             [[obstacles]]\nname = \"o\"\nshape = {shape}\n{placement}\nposition = [{:e}, {:e}, {:e}]\n\n\
             [task]\ntype = \"line\"\nby = [{:e}, {:e}, {:e}]\nduration = {task_duration:e}\nmask = \"{mask}\"\n\n\
             [avoidance]\nlaw = \"{law}\"\nsafety_distance = {safety:e}\ninfluence_distance = {:e}\n\n\
             [solver]\nmethod = \"{method}\"\n\n[sim]\ndt = {dt:e}\nduration = {:e}\n",
            position.0, position.1, position.2, by.0, by.1, by.2, safety * 3.0, dt * 30.0
        );
        let parsed = scene::parse(&text, std::path::Path::new("fuzz.toml"));
        if std::env::var_os("FUZZ_STATS").is_some() {
            eprintln!("scene: {}", match &parsed { Ok(_) => "parsed".to_string(), Err(e) => e.to_string() });
        }
        if let Ok(s) = parsed
            && let Ok(summary) = sim::run(&s, None)
        {
            let finite = summary_is_finite(&summary);
            prop_assert!(finite.is_ok(), "{}\n{text}", finite.unwrap_err());
        }
    }

    /// The P6R's URDF with random spans deleted, duplicated or replaced by odd numbers.
    #[test]
    fn mutated_urdfs_load_or_fail_without_panic(
        start in 0.0..1.0f64,
        len in 0usize..200,
        op in 0u8..3,
        junk in prop_oneof![Just("nan"), Just("1e308"), Just("-1e308"), Just("1e-320"), Just(""), Just("abc"), Just("<"), Just("\"")],
    ) {
        let text = std::fs::read_to_string(format!("{DIR}/urdf/p6r.urdf")).unwrap();
        let b = text.as_bytes();
        let at = ((b.len() as f64) * start) as usize;
        let end = (at + len).min(b.len());
        let mut out = Vec::with_capacity(b.len() + 200);
        out.extend_from_slice(&b[..at]);
        match op {
            0 => {}
            1 => { out.extend_from_slice(&b[at..end]); out.extend_from_slice(&b[at..end]); }
            _ => out.extend_from_slice(junk.as_bytes()),
        }
        out.extend_from_slice(&b[end..]);
        let mutated = String::from_utf8_lossy(&out).into_owned();
        if let Ok(robot) = urdf::load_str(&mutated, None, &Default::default()) {
            let q = vec![0.0; robot.dof()];
            if let Ok(k) = robot.forward(&q) {
                let tip = robot.tip_pose(&k).translation.vector;
                prop_assert!(tip.iter().all(|v| v.is_finite()), "{tip}");
            }
            let _ = RobotGeometry::new(&robot, MeshMode::ConvexHull);
        }
    }

    /// The controller step at random postures, obstacles and targets.
    #[test]
    fn controller_steps_are_finite_or_typed_errors(
        q in proptest::collection::vec(-3.0..3.0f64, 7),
        radius in size(),
        centre in (magnitude(-3.0, 3.0), magnitude(-3.0, 3.0), magnitude(-3.0, 3.0)),
        offset in (magnitude(-6.0, 3.0), magnitude(-6.0, 3.0), magnitude(-6.0, 3.0)),
        rates in proptest::collection::vec(-10.0..10.0f64, 6),
        velocity in (-10.0..10.0f64, -10.0..10.0f64, -10.0..10.0f64),
    ) {
        let robot = urdf::load(format!("{DIR}/urdf/p6r.urdf"), &Default::default()).unwrap();
        let shapes = RobotGeometry::new(&robot, MeshMode::ConvexHull).unwrap();
        let q: Vec<f64> = robot.joints.iter().zip(&q).map(|(j, v)| v.clamp(j.limits.lower.max(-3.0), j.limits.upper.min(3.0))).collect();
        let start = robot.tip_pose(&robot.forward(&q).unwrap());
        let mut c = Controller::new(robot, shapes, Params::default()).unwrap();
        let pose = assur::spatial::screw::Pose::from_parts(Translation3::new(centre.0, centre.1, centre.2), Default::default());
        let Ok(mut ball) = Obstacle::new("ball", Geometry::Sphere { radius }, pose) else { return Ok(()); };
        ball.set_velocity(&Vector3::new(velocity.0, velocity.1, velocity.2), &Vector3::zeros());
        let mut target_pose = start;
        target_pose.translation.vector += Vector3::new(offset.0, offset.1, offset.2);
        let mut r = [0.0; 6];
        r.copy_from_slice(&rates);
        let target = Target { pose: target_pose, rates: r };
        for i in 0..3 {
            match c.step(i as f64 * 0.002, &q, &target, std::slice::from_ref(&ball)) {
                Ok(cmd) => {
                    prop_assert!(cmd.qdot.iter().all(|v| v.is_finite()), "{:?}", cmd.qdot);
                    prop_assert!(cmd.monitor.det.is_finite(), "{:?}", cmd.monitor);
                }
                Err(_) => break,
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(
        std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse::<u32>().ok()).map_or(48, |n| n / 10 + 1)
    ))]

    /// `assur analyze` and `assur fk` at random postures (including the joint limits' ends and
    /// beyond them), plane angles over ±10⁶ rad and attachments up to 10³ m away: a finite JSON
    /// object (no null) and exit 0, or one line and exit 2.
    #[test]
    fn analyze_and_fk_print_no_nan(
        q in proptest::collection::vec(prop_oneof![-4.0..4.0f64, Just(0.0), Just(std::f64::consts::PI), Just(-std::f64::consts::PI)], 7),
        angles in (magnitude(-6.0, 6.0), magnitude(-6.0, 6.0)),
        point in proptest::option::of((magnitude(-3.0, 3.0), magnitude(-3.0, 3.0), magnitude(-3.0, 3.0))),
    ) {
        let q_arg = q.iter().map(|v| format!("{v:e}")).collect::<Vec<_>>().join(",");
        let plane = format!("{:e},{:e}", angles.0, angles.1);
        let mut args = vec!["analyze", "urdf/p6r.urdf", "--q", &q_arg, "--plane-angles", &plane, "--json"];
        let attach = point.map(|p| format!("link4:{:e},{:e},{:e}", p.0, p.1, p.2));
        if let Some(a) = &attach {
            args.push("--attach");
            args.push(a);
        }
        for args in [args.clone(), vec!["fk", "urdf/p6r.urdf", "--q", &q_arg, "--json"]] {
            let out = std::process::Command::new(env!("CARGO_BIN_EXE_assur"))
                .args(&args)
                .current_dir(DIR)
                .output()
                .unwrap();
            let stdout = String::from_utf8_lossy(&out.stdout);
            let stderr = String::from_utf8_lossy(&out.stderr);
            match out.status.code() {
                Some(0) => {
                    // serde_json prints NaN as null; the closed form and its factors are
                    // null by design off the seed's elbow.
                    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
                    let optional = ["det_closed_form", "factors"];
                    let bad = v.as_object().unwrap().iter().find(|(k, x)| {
                        !optional.contains(&k.as_str()) && x.to_string().contains("null")
                    });
                    prop_assert!(bad.is_none(), "{args:?}: {stdout}");
                }
                Some(2) => prop_assert_eq!(stderr.trim().lines().count(), 1, "{:?}: {}", args, stderr),
                c => prop_assert!(false, "{args:?}: exit {c:?}: {stderr}"),
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(
        std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse::<u32>().ok()).map_or(64, |n| n / 10 + 1)
    ))]

    /// Singularity maps at random held postures, plane angles over ±10⁶ rad, attachments up to
    /// 10³ m away and random sub-ranges of the limits: every cell finite (a singular cell has
    /// det 0 and σ_min 0, never NaN).
    #[test]
    fn sweep_maps_are_finite(
        q in proptest::collection::vec(-2.8..2.8f64, 7),
        angles in (magnitude(-6.0, 6.0), magnitude(-6.0, 6.0)),
        point in (magnitude(-3.0, 3.0), magnitude(-3.0, 3.0), magnitude(-3.0, 3.0)),
        joints in (0usize..7, 1usize..7),
        ends in (0.0..1.0f64, 0.0..1.0f64),
        points in (2usize..9, 2usize..9),
    ) {
        use assur::sweep::{self, Axis, Spec};
        let robot = urdf::load(
            concat!(env!("CARGO_MANIFEST_DIR"), "/urdf/p6r.urdf"),
            &Default::default(),
        ).unwrap();
        let (a, b) = (joints.0, (joints.0 + joints.1) % 7);
        let axis = |joint: usize, points: usize| {
            let l = robot.joints[joint].limits;
            let (t0, t1) = (ends.0.min(ends.1), ends.0.max(ends.1).max(ends.0.min(ends.1) + 1e-3));
            let at = |t: f64| l.lower + (l.upper - l.lower) * t.min(1.0);
            Axis { joint, range: (at(t0), at(t1)), points }
        };
        let mut q = q;
        q[0] = q[0].clamp(-1.0, 1.0);
        let spec = Spec {
            q,
            axes: [axis(a, points.0), axis(b, points.1)],
            plane_angles: angles,
            attach: (robot.link_id("link4").unwrap(), Vector3::new(point.0, point.1, point.2)),
        };
        let map = sweep::sweep(&robot, &spec).unwrap();
        prop_assert!(map.det.iter().chain(&map.sigma_min).all(|v| v.is_finite()));
        prop_assert!(map.sigma_min.iter().all(|s| *s >= 0.0));
    }
}
