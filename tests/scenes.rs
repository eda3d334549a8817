//! The scene suite: every scene in `scenes/` meets its `[expect]`, the seed's contrast
//! between the pseudo-inverse and the annihilator, the damper guarantee, and bad scenes.

mod common;

use assur::Method;
use assur::control::avoidance::Law;
use assur::io::scene::{self, SceneError};
use assur::sim::{self, RunStatus};
use common::crate_path;

fn suite() -> Vec<std::path::PathBuf> {
    let mut v: Vec<_> = std::fs::read_dir(crate_path("scenes"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    v.sort();
    v
}

#[test]
fn every_suite_scene_meets_its_expectations() {
    let files = suite();
    assert!(files.len() >= 8, "the suite has {} scenes", files.len());
    let mut failures = Vec::new();
    for f in &files {
        let s = scene::load(f).unwrap_or_else(|e| panic!("{e}"));
        assert!(
            s.expect != Default::default(),
            "{}: every suite scene states expectations",
            f.display()
        );
        let summary = sim::run(&s, None).unwrap();
        for e in summary.expect.iter().filter(|e| !e.pass) {
            failures.push(format!(
                "{}: {} expected {}, got {}",
                s.name, e.key, e.expected, e.actual
            ));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

#[test]
fn p6r_plane_pseudoinverse_crosses_the_plane_and_the_annihilator_does_not() {
    let mut s = scene::load(crate_path("scenes/p6r_plane.toml")).unwrap();
    assert_eq!(s.params.method, Method::Annihilator);
    let ann = sim::run(&s, None).unwrap();
    s.params.method = Method::Pseudoinverse;
    let pinv = sim::run(&s, None).unwrap();
    let crossing = pinv.min_clearance.unwrap();
    assert!(
        crossing < 0.0,
        "pseudoinverse: the elbow must cross the plane, clearance {crossing}"
    );
    let kept = ann.min_clearance.unwrap();
    assert!(
        kept >= s.params.avoidance.safety_distance,
        "annihilator clearance {kept}"
    );
    assert!(
        ann.max_position_error <= 1e-4,
        "tracking {:e}",
        ann.max_position_error
    );
    assert_eq!(ann.status, RunStatus::Completed);
    // The same task is tracked by both: the difference is what the redundancy does.
    assert!(pinv.max_position_error <= 1e-4);
    assert!(ann.steps_with_avoidance > 0 && pinv.steps_with_avoidance == 0);
}

/// Robots written by others (example-robot-data 6.0.0, vendored under `urdf/`): the
/// minimum-norm baseline goes inside the ball, the default method never comes below the
/// safety distance (less the clearance tolerance). The UR5, the Panda (its wrist) and the
/// Kinova (COLLADA meshes; its upper arm) also track to 1 mm; where the colliding link is a
/// finger, rigid with the tool (`panda_fingers`, `kinova_ball`), the task yields, and the
/// status says so.
#[test]
fn vendored_robots_baseline_hits_and_the_default_keeps_the_safety_distance() {
    for (file, status) in [
        ("scenes/ur5_ball.toml", RunStatus::Completed),
        ("scenes/panda_ball.toml", RunStatus::Completed),
        ("scenes/kinova_arm.toml", RunStatus::Completed),
        ("scenes/panda_fingers.toml", RunStatus::TaskRelaxed),
        ("scenes/kinova_ball.toml", RunStatus::TaskRelaxed),
    ] {
        let (s, ann, pinv) = common::default_and_baseline(file);
        assert_eq!(pinv.status, RunStatus::Collision, "{file}: the baseline must hit");
        let floor = s.params.avoidance.safety_distance - s.clearance_tolerance;
        let kept = ann.min_clearance.unwrap();
        assert!(kept >= floor, "{file}: clearance {kept}");
        assert_eq!(ann.status, status, "{file}");
        if status == RunStatus::Completed {
            assert!(
                ann.max_position_error <= 1e-3,
                "{file}: {:e}",
                ann.max_position_error
            );
        }
    }
}

/// Self-collision (issue 9 item 5): the baseline drives link 5 into the base; the default
/// guards keep every pair of links two joints apart at the self safety distance; switched
/// off, the same method collides with itself too.
#[test]
fn self_collision_guards_keep_the_links_apart() {
    let mut s = scene::load(crate_path("scenes/iiwa_self_collision.toml")).unwrap();
    let ann = sim::run(&s, None).unwrap();
    let floor = s.params.avoidance.self_safety_distance - s.clearance_tolerance;
    let kept = ann.min_self_clearance.unwrap();
    assert!(kept >= floor, "self clearance {kept}");
    assert!(ann.collision.is_none());
    assert_eq!(ann.status, RunStatus::TaskRelaxed);
    s.params.method = Method::Pseudoinverse;
    let pinv = sim::run(&s, None).unwrap();
    let hit = pinv.collision.expect("the baseline collides with itself");
    assert!(hit.obstacle.ends_with("(self)"), "{hit:?}");
    assert_eq!(pinv.status, RunStatus::Collision);
    s.params.method = Method::Annihilator;
    s.params.avoidance.self_collision = false;
    let off = sim::run(&s, None).unwrap();
    assert!(off.min_self_clearance.is_none(), "switched off: nothing measured");
}

#[test]
fn damper_keeps_every_suite_scene_above_the_safety_distance() {
    let mut checked = 0;
    for f in suite() {
        let s = scene::load(&f).unwrap();
        // A scene that starts inside (expecting `collision`) cannot be above it everywhere.
        if s.params.avoidance.law != Law::Damper
            || s.params.method != Method::Annihilator
            || s.obstacles.is_empty()
            || s.expect.status == Some(RunStatus::Collision)
        {
            continue;
        }
        let summary = sim::run(&s, None).unwrap();
        let c = summary.min_clearance.unwrap_or(f64::INFINITY);
        // Primitive colliders against primitive obstacles hold the safety distance itself; a
        // convex-hull mesh (the vendored robots) may dip by a fraction of a millimetre when
        // the nearest vertex changes, and so may a link near a point cloud when the nearest
        // point changes: within the scene's clearance tolerance (what `completed` allows).
        let meshes = s
            .robot
            .links
            .iter()
            .flat_map(|l| &l.collisions)
            .any(|c| matches!(c.geometry, assur::kinematics::Geometry::Mesh { .. }));
        let clouds = s.obstacles.iter().any(|o| o.obstacle.cloud().is_some());
        let floor = if meshes || clouds {
            s.params.avoidance.safety_distance - s.clearance_tolerance
        } else {
            s.params.avoidance.safety_distance
        };
        assert!(c >= floor, "{}: clearance {c} < {floor}", s.name);
        checked += 1;
    }
    assert!(checked >= 5, "only {checked} damper scenes");
}

#[test]
fn iiwa_position_only_task_carries_two_chains_at_once() {
    // Nearest first: a chain for every pair within the influence distance, two at once here.
    // (By authority, the default, a pair holds a chain only while its cap binds: one at a time
    // on this path, the other pair guarded.)
    let mut s = scene::load(crate_path("scenes/iiwa_position_two_chains.toml")).unwrap();
    s.params.avoidance.selection = assur::control::avoidance::Selection::Nearest;
    let summary = sim::run(&s, None).unwrap();
    assert_eq!(summary.max_active_chains, 2);
    assert!(summary.min_clearance.unwrap() >= 0.04);
}

const GOOD: &str = r#"
[robot]
urdf = "URDF_DIR/urdf/p6r.urdf"
initial = { j2 = 0.3, j3 = 1.2, j4 = -1.6, j6 = 0.9 }

[[obstacles]]
name = "plane"
shape = { type = "plane" }
plane_angles = [1.5707963267948966, 0.15]
position = [0.746, 0.60, 0.231]

[task]
type = "line"
by = [-0.15, 0.14, -0.05]
duration = 1.0

[avoidance]
safety_distance = 0.05
influence_distance = 0.15

[sim]
dt = 0.01
duration = 1.0
"#;

/// Writes `text` as a scene in a temporary folder, with the crate's URDF path filled in.
fn write_scene(name: &str, text: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("assur-scenes-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(format!("{name}.toml"));
    std::fs::write(&p, text.replace("URDF_DIR", env!("CARGO_MANIFEST_DIR"))).unwrap();
    p
}

fn bad(name: &str, from: &str, to: &str) -> (std::path::PathBuf, SceneError) {
    let text = GOOD.replacen(from, to, 1);
    assert_ne!(text, GOOD, "{name}: the edit must apply");
    let p = write_scene(name, &text);
    let e = scene::load(&p).unwrap_err();
    (p, e)
}

fn cli_error(path: &std::path::Path) -> String {
    let out = common::assur(&["run", path.to_str().unwrap()]);
    assert_eq!(
        out.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    let err = String::from_utf8(out.stderr).unwrap();
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    err
}

#[test]
fn the_good_scene_loads_and_runs() {
    let p = write_scene("good", GOOD);
    let s = scene::load(&p).unwrap();
    assert_eq!(s.q0[2], 1.2);
    assert!(sim::run(&s, None).is_ok());
}

#[test]
fn bad_scenes_name_the_file_the_key_and_the_reason() {
    let cases: Vec<(&str, &str, &str, Vec<&str>)> = vec![
        (
            "unknown_key",
            "[sim]\ndt",
            "[sim]\nspeed = 2\ndt",
            vec!["unknown field `speed`"],
        ),
        (
            "missing_urdf",
            "urdf/p6r.urdf",
            "urdf/nope.urdf",
            vec!["robot.urdf", "cannot read URDF"],
        ),
        (
            "unknown_joint",
            "j2 = 0.3",
            "elbow = 0.3",
            vec!["robot.initial.elbow", "no moving joint `elbow`"],
        ),
        (
            "negative_dt",
            "dt = 0.01",
            "dt = -0.01",
            vec!["sim.dt", "must be positive"],
        ),
        (
            "influence_le_safety",
            "influence_distance = 0.15",
            "influence_distance = 0.05",
            vec!["avoidance.influence_distance", "greater than safety_distance"],
        ),
        (
            "nan",
            "by = [-0.15, 0.14, -0.05]",
            "by = [-0.15, nan, -0.05]",
            vec!["task.by[1]", "not a finite number"],
        ),
        (
            "unknown_link",
            "influence_distance = 0.15",
            "influence_distance = 0.15\nattach = { link = \"elbow\", point = [0, 0, 0] }",
            vec!["avoidance.attach.link", "no link named `elbow`"],
        ),
        (
            "default_outside_limits",
            "urdf/p6r.urdf\"",
            "tests/fixtures/p6r_rail_offset.urdf\"",
            vec!["robot.initial.j1", "default 0 is outside the joint limits"],
        ),
        (
            "attach_unknown_key",
            "influence_distance = 0.15",
            "influence_distance = 0.15\nattach = { link = \"link3\", point = [0, 0, 0], size = 1 }",
            vec!["unknown field `size`"],
        ),
        (
            "attach_not_witness",
            "influence_distance = 0.15",
            "influence_distance = 0.15\nattach = \"nearest\"",
            vec!["`nearest` is not \"witness\""],
        ),
        (
            "srdf_unknown_link",
            "initial = {",
            "srdf = \"URDF_DIR/tests/fixtures/bad_link.srdf\"\ninitial = {",
            vec!["robot.srdf", "link `gripper`"],
        ),
        (
            "disabled_pair_unknown_link",
            "influence_distance = 0.15",
            "influence_distance = 0.15\ndisabled_pairs = [[\"link2\", \"link9\"]]",
            vec!["avoidance.disabled_pairs", "`link9`"],
        ),
        (
            "negative_rest_gain",
            "[sim]",
            "[solver]\nrest_gain = -1.0\n[sim]",
            vec!["solver.rest_gain", "must not be negative"],
        ),
        (
            "negative_max_damping_under_stop",
            "[sim]",
            "[solver]\npolicy = \"stop\"\nmax_damping = -1.0\n[sim]",
            vec!["solver.max_damping", "must not be negative"],
        ),
        (
            "negative_track_gain",
            "influence_distance = 0.15",
            "influence_distance = 0.15\ntrack_gain = -1.0",
            vec!["avoidance.track_gain", "≥ 0"],
        ),
        (
            "bad_expected_status",
            "[sim]",
            "[expect]\nstatus = \"done\"\n[sim]",
            vec!["unknown variant `done`"],
        ),
        (
            "inf",
            "duration = 1.0\n",
            "duration = inf\n",
            vec!["not a finite number"],
        ),
    ];
    for (name, from, to, needles) in cases {
        let (path, e) = bad(name, from, to);
        let msg = e.to_string();
        assert!(
            msg.contains(&path.display().to_string()),
            "{name}: {msg} lacks the file"
        );
        for n in &needles {
            assert!(msg.contains(n), "{name}: `{msg}` lacks `{n}`");
        }
        let cli = cli_error(&path);
        for n in &needles {
            assert!(cli.contains(n), "{name} (CLI): `{cli}` lacks `{n}`");
        }
    }
}

#[test]
fn check_prints_a_table_and_fails_on_a_failed_expectation() {
    let out = common::assur(&["check", "scenes"]);
    let text = String::from_utf8(out.stdout).unwrap();
    assert_eq!(out.status.code(), Some(0), "{text}");
    assert!(text.contains("p6r_plane") && text.contains("all expectations hold"));
    // The same scene with an impossible expectation fails with exit code 1.
    let strict = GOOD.to_string() + "\n[expect]\nmin_clearance = 0.5\n";
    let p = write_scene("strict", &strict);
    let out = common::assur(&["check", p.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8(out.stdout).unwrap().contains("FAIL"));
}

#[test]
fn check_of_a_folder_without_scenes_is_an_error() {
    let dir = std::env::temp_dir().join(format!("assur_empty_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = common::assur(&["check", dir.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(err.contains("no scene files"), "{err}");
}

#[cfg(unix)]
#[test]
fn a_closed_stdout_ends_the_run_quietly() {
    use std::io::Read;
    use std::process::{Command, Stdio};
    let mut child = Command::new(env!("CARGO_BIN_EXE_assur"))
        .args(["check", "scenes"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Close the reading end at once, as `| head -0` would.
    drop(child.stdout.take());
    let status = child.wait().unwrap();
    let mut err = String::new();
    child.stderr.take().unwrap().read_to_string(&mut err).unwrap();
    assert!(!err.contains("panicked"), "{err}");
    assert_ne!(status.code(), Some(101), "{err}");
}

#[test]
fn run_json_holds_the_summary_fields() {
    let p = write_scene("json", GOOD);
    let j = p.with_extension("json");
    let out = common::assur(&[
        "run",
        p.to_str().unwrap(),
        "--quiet",
        "--json",
        j.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(out.stdout.is_empty(), "--quiet prints nothing");
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&j).unwrap()).unwrap();
    for k in [
        "min_clearance",
        "max_position_error",
        "max_orientation_error",
        "min_abs_det",
        "status",
        "steps",
        "expect",
    ] {
        assert!(v.get(k).is_some(), "missing {k}");
    }
    assert_eq!(v["steps"], 100);
}

#[test]
fn joint_limits_hold_and_are_reported() {
    let mut s = scene::load(crate_path("scenes/p6r_plane.toml")).unwrap();
    // Tighten the rail so the self-motion runs into it.
    let rail = s.robot.joint_id("j1").unwrap();
    s.robot.joints[rail.0].limits.lower = -0.02;
    s.robot.joints[rail.0].limits.upper = 0.02;
    struct Watch(f64, usize);
    impl sim::Observer for Watch {
        fn step(&mut self, _: &scene::Scene, r: &sim::StepView<'_>) {
            self.0 = self.0.max(r.q[0].abs());
            self.1 += r
                .events
                .iter()
                .filter(|e| matches!(e, assur::Event::LimitReached { .. }))
                .count();
        }
    }
    let mut w = Watch(0.0, 0);
    let summary = sim::run(&s, Some(&mut w)).unwrap();
    assert!(summary.limit_events > 0, "the rail limit must bind");
    assert_eq!(w.1, summary.limit_events);
    assert!(w.0 <= 0.02 + 1e-15, "rail at {} beyond its limit", w.0);
}

/// The seed's scene with the plane 2 cm closer: nearest-first gives the chain to link7, which
/// the pose task fixes (its row lies in the task rows' span), so K N_sa turns singular and
/// the solver damps for over a second; selection by authority (the default) keeps the chain
/// where the self-motion can act and the system regular, and link7's guard holds it at the
/// safety distance by relaxing the task.
#[test]
fn authority_selection_keeps_the_extended_jacobian_regular() {
    use assur::control::MIN_AUTHORITY;
    use assur::control::avoidance::Selection;
    let mut s = scene::load(crate_path("scenes/p6r_plane.toml")).unwrap();
    s.obstacles[0].obstacle.pose.translation.vector.y -= 0.02;
    s.params.avoidance.selection = Selection::Nearest;
    let nearest = sim::run(&s, None).unwrap();
    assert!(
        nearest.min_sigma < 1e-9,
        "nearest first: σ_min {}",
        nearest.min_sigma
    );
    assert!(
        nearest.time_in_status.damped > 0.5,
        "{:?}",
        nearest.time_in_status
    );

    struct Authorities(f64, usize);
    impl sim::Observer for Authorities {
        fn step(&mut self, _: &scene::Scene, v: &sim::StepView<'_>) {
            for c in &v.report.chains {
                self.0 = self.0.min(c.authority.unwrap_or(f64::NAN));
                self.1 += 1;
            }
        }
    }
    s.params.avoidance.selection = Selection::Authority;
    let mut seen = Authorities(f64::INFINITY, 0);
    let by_authority = sim::run(&s, Some(&mut seen)).unwrap();
    assert!(seen.1 > 100, "chains were active in {} steps", seen.1);
    assert!(
        seen.0 >= MIN_AUTHORITY,
        "smallest authority of a chain {}",
        seen.0
    );
    assert!(by_authority.min_sigma > 0.05, "σ_min {}", by_authority.min_sigma);
    assert_eq!(by_authority.time_in_status.damped, 0.0);
    let clearance = by_authority.min_clearance.unwrap();
    assert!(clearance >= 0.05, "clearance {clearance}");
    // The line would take link7 to about 0.04 m: the task yields, visibly, and says so.
    assert!(
        by_authority.max_position_error > 1e-3,
        "{}",
        by_authority.max_position_error
    );
    assert_eq!(by_authority.status, RunStatus::TaskRelaxed);
}

/// The look-ahead escape (issue 24, DESIGN §4) on the situations where first-order authority
/// sees no way: the P6R under a falling ball (`examples/embed_loop.rs`), the Panda with a
/// ball coming at its elbow toward the shoulder–wrist axis and along it, and the P6R with a
/// ball coming at its upper arm, where the clearing direction's last substep leaves the
/// self-motion (the path stops there and is still scored). The minimum-norm baseline goes
/// inside the ball; the default method with the escape completes (clearance ≥ d_s − 1 mm,
/// pose within 1e-3 m); without the escape it does not, and the reachability oracle calls
/// that violation avoidable, from the run's own posture (its branch of the self-motion,
/// where the escape goes).
#[test]
fn the_escape_keeps_task_and_clearance_where_first_order_authority_fails() {
    for file in [
        "scenes/p6r_falling_ball.toml",
        "scenes/panda_elbow_toward.toml",
        "scenes/panda_elbow_along.toml",
        "scenes/p6r_ball_toward_arm.toml",
    ] {
        let mut s = scene::load(crate_path(file)).unwrap();
        assert!(s.params.avoidance.escape.enabled, "{file}");
        let d_s = s.params.avoidance.safety_distance;
        let with = sim::run(&s, None).unwrap();
        assert_eq!(with.status, RunStatus::Completed, "{file}: {with:?}");
        assert!(
            with.min_clearance.is_some_and(|c| c >= d_s - 1e-3),
            "{file}: {:?}",
            with.min_clearance
        );
        assert!(
            with.max_position_error <= 1e-3,
            "{file}: {}",
            with.max_position_error
        );
        s.params.avoidance.escape.enabled = false;
        let without = sim::run(&s, None).unwrap();
        assert_ne!(
            without.status,
            RunStatus::Completed,
            "{file}: first order alone completed"
        );
        let verdict = without.avoidability.as_ref().expect("a violation is judged");
        assert!(verdict.avoidable, "{file}: {verdict:?}");
        // And on the run's own branch of the self-motion: where the escape can go.
        assert!(
            verdict.from_run_posture.is_some_and(|c| c >= d_s),
            "{file}: {verdict:?}"
        );
        s.params.method = Method::Pseudoinverse;
        let baseline = sim::run(&s, None).unwrap();
        assert!(
            baseline.min_clearance.is_some_and(|c| c < 0.0),
            "{file}: the baseline stays out at {:?}",
            baseline.min_clearance
        );
    }
}

/// Below the safety distance with redundancy left, the link is pushed back out (issue 24):
/// the UR5 (6 joints) under a position task (redundancy 3) holds its tip while a ball sits
/// 3 mm inside the safety distance of the nearest link. Within 0.5 s the clearance is back
/// above d_s less the tolerance, and it stays there; the tip holds to 1e-3 m.
#[test]
fn a_link_started_inside_the_safety_distance_is_pushed_back_out() {
    use assur::control::task::Trajectory;
    use assur::world::{Distances, Geometry, Obstacle};
    let mut s = scene::load(crate_path("scenes/ur5_ball.toml")).unwrap();
    let (robot, d_s) = (&s.robot, s.params.avoidance.safety_distance);
    let k = robot.forward(&s.q0).unwrap();
    s.trajectory = Trajectory::Hold(robot.tip_pose(&k));
    // A ball placed by the forearm, then moved along the pair's normal to d_s − 3 mm.
    let forearm = robot.link_id("forearm_link").unwrap();
    let centre = robot.link_pose(&k, forearm).translation.vector + nalgebra::Vector3::new(0.0, 0.25, 0.1);
    let radius = 0.05;
    let place = |c: nalgebra::Vector3<f64>| {
        Obstacle::new(
            "ball",
            Geometry::Sphere { radius },
            assur::spatial::screw::Pose::from_parts(c.into(), Default::default()),
        )
        .unwrap()
    };
    let mut distances = Distances::new(&s.geometry, 1);
    let mut pairs = Vec::new();
    let mut c = centre;
    for _ in 0..20 {
        distances
            .measure(robot, &k, &s.geometry, &[place(c)], 1.0, &mut pairs)
            .unwrap();
        let p = pairs
            .iter()
            .filter(|p| robot.link(p.link).body > 0)
            .min_by(|a, b| a.distance.total_cmp(&b.distance))
            .copied()
            .unwrap();
        c += p.normal * (p.distance - (d_s - 0.003));
    }
    s.obstacles[0].obstacle = place(c);
    s.duration = 2.0;
    let mut seen = common::Clearances::default();
    let summary = sim::run(&s, Some(&mut seen)).unwrap();
    let start = seen.0[0].1;
    assert!((start - (d_s - 0.003)).abs() < 1e-6, "starts at {start}");
    let floor = d_s - s.clearance_tolerance;
    let back = seen.0.iter().find(|(_, d)| *d >= floor).map(|(t, _)| *t);
    assert!(back.is_some_and(|t| t <= 0.5), "back above {floor} m at {back:?}");
    let after = seen
        .0
        .iter()
        .filter(|(t, _)| *t >= back.unwrap())
        .map(|(_, d)| *d)
        .fold(f64::INFINITY, f64::min);
    assert!(after >= floor, "came back down to {after} m");
    assert!(
        summary.max_position_error <= 1e-3,
        "tip {}",
        summary.max_position_error
    );
}

/// The Panda on a 1.4 m rail (8 joints, redundancy 2 under the pose task) carries its hand
/// along the rail past two balls (issue 24): the baseline drives the elbow into its ball; the
/// default keeps both balls at the safety distance less 1 mm and the pose within 1e-3 m, the
/// chains' self-motion giving way within the velocity limits before the task would.
#[test]
fn the_panda_on_a_rail_passes_two_balls_with_the_pose_held() {
    let mut s = scene::load(crate_path("scenes/panda_rail_two_balls.toml")).unwrap();
    assert_eq!(s.robot.dof(), 8);
    let d_s = s.params.avoidance.safety_distance;
    let run = sim::run(&s, None).unwrap();
    assert_eq!(run.status, RunStatus::Completed, "{run:?}");
    assert!(run.min_clearance.is_some_and(|c| c >= d_s - 1e-3));
    assert!(run.max_position_error <= 1e-3 && run.max_orientation_error <= 1e-3);
    assert!(
        run.max_active_chains == 2,
        "two chains: {}",
        run.max_active_chains
    );
    s.params.method = Method::Pseudoinverse;
    let baseline = sim::run(&s, None).unwrap();
    assert!(
        baseline.min_clearance.is_some_and(|c| c < 0.0),
        "{:?}",
        baseline.min_clearance
    );
}

/// `assur run` gives the oracle's verdict from the run's own posture beside the best found
/// anywhere: the P6R with two obstacles and one degree of redundancy gives its task up
/// (`task_relaxed`); a clear posture exists elsewhere on the target, but the ascent from
/// where the robot was stays below the safety distance, and so does the climb from there.
/// The text and `--json` say the same.
#[test]
fn assur_run_prints_the_verdict_from_the_runs_own_posture() {
    let file = "scenes/p6r_two_obstacles_one_dof.toml";
    let out = common::assur(&["run", file, "--quiet", "--json", "-"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let verdict = &json["avoidability"];
    let safety = scene::load(crate_path(file))
        .unwrap()
        .params
        .avoidance
        .safety_distance;
    let (best, own) = (
        verdict["best_clearance"].as_f64().unwrap(),
        verdict["from_run_posture"].as_f64().unwrap(),
    );
    assert_eq!(verdict["avoidable"], serde_json::Value::Bool(true), "{verdict}");
    assert!(best >= safety && own < safety && own <= best, "{verdict}");
    let text = common::assur(&["run", file]);
    let text = String::from_utf8_lossy(&text.stdout);
    let line = text
        .lines()
        .find(|l| l.trim_start().starts_with("from own posture"))
        .unwrap_or_else(|| panic!("no line from the run's own posture in:\n{text}"));
    assert!(line.contains(&format!("{own:.4} m")), "{line}");
    // The climb from it: below the safety distance too, never clearer than the best, and
    // printed as written.
    let climb = verdict["climb_from_run_posture"].as_f64().unwrap();
    assert!(climb <= best && climb < safety, "{verdict}");
    let line = text
        .lines()
        .find(|l| l.trim_start().starts_with("by a climb"))
        .unwrap_or_else(|| panic!("no line of the climb in:\n{text}"));
    assert!(line.contains(&format!("{climb:.4} m")), "{line}");
    // The verdict in time (one free direction): from the start, within the velocity limits,
    // a clear posture was still within reach at that instant — the run's own posture was
    // on a branch without one, yet another motion from the start had one.
    assert_eq!(verdict["kept_in_time"], serde_json::json!(true), "{verdict}");
    assert!(verdict["lost_in_time_at"].is_null(), "{verdict}");
    let line = text
        .lines()
        .find(|l| l.trim_start().starts_with("in time"))
        .unwrap_or_else(|| panic!("no line of the verdict in time in:\n{text}"));
    assert!(line.contains("a clear posture was within reach"), "{line}");
    // Kept within the escape's share of the speeds too: no line of the headroom.
    assert!(verdict["lost_in_time_within_headroom_at"].is_null(), "{verdict}");
    assert!(!text.contains("within headroom"), "{text}");
}

/// `assur run --witness F` writes the motion the verdict in time kept (the summary's
/// witness, number for number: `t` and the joints by name, a row every 0.02 s from the
/// start posture to the violation's instant); where the violation was lost in time, the
/// header alone and a note on stderr saying why.
#[test]
fn assur_run_writes_the_witness_of_a_violation_kept_in_time() {
    let dir = std::env::temp_dir().join(format!("assur-witness-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = "scenes/p6r_two_obstacles_one_dof.toml";
    let csv = dir.join("kept.csv");
    let out = common::assur(&["run", file, "--quiet", "--witness", csv.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let s = scene::load(crate_path(file)).unwrap();
    let a = sim::run(&s, None).unwrap().avoidability.expect("judged");
    assert_eq!(a.kept_in_time, Some(true));
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    let names: Vec<&str> = s.robot.joints.iter().map(|j| j.name.as_str()).collect();
    assert_eq!(lines.next(), Some(format!("t,{}", names.join(",")).as_str()));
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), a.witness.len());
    assert_eq!(
        rows.len(),
        (a.t / 0.02).ceil() as usize + 1,
        "a row a slice to t = {}",
        a.t
    );
    for (row, (t, q)) in rows.iter().zip(&a.witness) {
        assert_eq!(row[0], *t);
        assert_eq!(&row[1..], &q[..]);
    }
    assert_eq!(&rows[0][1..], &s.q0[..], "it starts at the scene's posture");
    assert_eq!(rows.last().unwrap()[0], a.t, "it ends at the violation's instant");
    let lost = dir.join("lost.csv");
    let out = common::assur(&[
        "run",
        "scenes/p6r_falling_ball_fast.toml",
        "--quiet",
        "--witness",
        lost.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(std::fs::read_to_string(&lost).unwrap().lines().count(), 1);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("unavoidable in time"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `scenes/p6r_falling_ball_fast.toml`: the ball ten times as fast hits the upper arm; the
/// instant's oracle calls the collision avoidable (a clear posture with the hand on target
/// exists then), the verdict in time proves it was not (no motion from the start within the
/// velocity limits stayed clear), before the collision, and the scene's `[expect]` of both
/// holds; asked the other way, the expectation fails.
#[test]
fn a_ball_too_fast_is_avoidable_at_its_instant_and_not_in_time() {
    let mut s = scene::load(crate_path("scenes/p6r_falling_ball_fast.toml")).unwrap();
    let summary = sim::run(&s, None).unwrap();
    assert_eq!(summary.status, RunStatus::Collision);
    let a = summary.avoidability.clone().expect("judged");
    assert!(a.avoidable, "{a:?}");
    assert_eq!(a.kept_in_time, Some(false), "{a:?}");
    let lost = a.lost_in_time_at.unwrap();
    let hit = summary.collision.as_ref().expect("a collision").t;
    assert!(lost <= hit, "lost at {lost} s, the collision at {hit} s");
    assert!(summary.expect.iter().all(|e| e.pass), "{:?}", summary.expect);
    s.expect.avoidable_in_time = Some(true);
    let judged = sim::judge(&s, &summary);
    let e = judged.iter().find(|e| e.key == "avoidable_in_time").unwrap();
    assert!(!e.pass && e.actual == "false", "{e:?}");
}
