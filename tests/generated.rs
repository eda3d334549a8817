//! A generated suite (DESIGN §4, issue "Avoidance that holds where nobody tuned it"): 300
//! scenes built in code from a fixed seed over three robots — the P6R and the iiwa 14 with a
//! pose task, and a 6-DOF arm (the P6R without its rail) with a position task — among random
//! planes, boxes and spheres (some moving toward the arm), along random lines and circles.
//!
//! The rule for every scene: every number finite; a run that says `completed` kept every
//! moving link at the safety distance less 2 mm (measured here, step by step, not taken from
//! the summary); a link that went inside an obstacle is reported as `collision`, never as
//! anything milder; a violation the verdict in time calls lost at some time was given up by
//! the run itself by then (task off by 1e-4 m or clearance under d_s − 2 mm, within a slice:
//! the run is a motion from the same start within the same limits, a witness against a
//! wrong verdict); one it calls kept comes with a witness that holds what it claims (on the
//! target, clear, within the speeds: `common::witness`), and is judged again within the
//! escape's share of the speeds as the summary says. Every scene starts clear of the safety
//! distance. `cargo test --release --test generated -- --nocapture` prints the statuses by
//! robot and by fixed or moving obstacles (by aim, in the aimed suite), how many violations
//! the reachability oracle calls avoidable, and the collisions among fixed obstacles;
//! `ASSUR_SEED=n` draws both suites from another seed.

mod common;

use std::collections::BTreeMap;

use assur::control::task::{Circle, Line, TimeScaling, Trajectory};
use assur::io::urdf::{self, LoadOptions};
use assur::kinematics::{LinkId, Robot};
use assur::sim::{self, Observer, RunStatus, Scene, ScriptedObstacle, StepView};
use assur::spatial::screw::Pose;
use assur::world::{Geometry, MeshMode, Obstacle, RobotGeometry};
use common::crate_path;
use common::draw::{obstacle_near, start_clearance, unit};
use nalgebra::{Rotation3, Translation3, Unit, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const SAFETY: f64 = 0.04;
const SLACK: f64 = 0.002;

struct Arm {
    name: &'static str,
    robot: Robot,
    nominal: Vec<f64>,
    position_only: bool,
}

impl Arm {
    /// A start posture: the nominal one moved by up to `spread` on each joint, in the limits.
    fn start(&self, rng: &mut ChaCha8Rng, spread: f64) -> Vec<f64> {
        self.nominal
            .iter()
            .zip(&self.robot.joints)
            .map(|(q, j)| (q + rng.random_range(-spread..spread)).clamp(j.limits.lower, j.limits.upper))
            .collect()
    }

    /// The task mask: the tip's position, or its pose.
    fn mask(&self) -> assur::davies::virtual_chain::TaskMask {
        if self.position_only {
            assur::davies::virtual_chain::TaskMask::POSITION
        } else {
            assur::davies::virtual_chain::TaskMask::POSE
        }
    }
}

fn arms() -> Vec<Arm> {
    let p6r = std::fs::read_to_string(crate_path("urdf/p6r.urdf")).unwrap();
    let six = p6r.replace(
        r#"<joint name="j1" type="prismatic">"#,
        r#"<joint name="j1" type="fixed">"#,
    );
    let dir = crate_path("urdf");
    let load = |text: &str| urdf::load_str(text, Some(&dir), &LoadOptions::default()).unwrap();
    vec![
        Arm {
            name: "p6r (pose)",
            robot: load(&p6r),
            nominal: vec![0.0, 0.3, 1.2, -1.6, 0.1, 0.9, 0.0],
            position_only: false,
        },
        Arm {
            name: "iiwa14 (pose)",
            robot: urdf::load(crate_path("urdf/iiwa14.urdf"), &LoadOptions::default()).unwrap(),
            nominal: vec![0.2, 0.6, 0.3, -1.3, 0.2, 0.9, 0.0],
            position_only: false,
        },
        Arm {
            name: "6R (position)",
            robot: load(&six),
            nominal: vec![0.3, 1.2, -1.6, 0.1, 0.9, 0.0],
            position_only: true,
        },
    ]
}

/// One random scene for `arm`, or `None` when no clear start was drawn.
fn scene(arm: &Arm, geometry: &RobotGeometry, rng: &mut ChaCha8Rng, index: usize) -> Option<Scene> {
    let robot = &arm.robot;
    let q0 = arm.start(rng, 0.3);
    let k = robot.forward(&q0).unwrap();
    let start = robot.tip_pose(&k);
    let duration = rng.random_range(1.5..3.0);
    let trajectory = if rng.random_bool(0.6) {
        let by = unit(rng) * rng.random_range(0.05..0.2);
        let turn = if arm.position_only {
            Rotation3::identity()
        } else {
            Rotation3::from_scaled_axis(unit(rng) * rng.random_range(0.0..0.3))
        };
        Trajectory::Line(Line {
            start,
            end: Pose::from_parts(
                Translation3::from(start.translation.vector + by),
                turn * start.rotation,
            ),
            duration,
            scaling: TimeScaling::Quintic,
        })
    } else {
        let axis = Unit::new_normalize(unit(rng));
        let radial = axis.cross(&unit(rng)).try_normalize(1e-6).unwrap_or(Vector3::x());
        Trajectory::Circle(Circle {
            start,
            centre: start.translation.vector - radial * rng.random_range(0.03..0.08),
            axis,
            turns: 1.0,
            duration,
            scaling: TimeScaling::Quintic,
        })
    };
    let moving: Vec<LinkId> = (0..robot.links.len())
        .map(LinkId)
        .filter(|&l| robot.link(l).body > 0 && geometry.links().contains(&l))
        .collect();
    let count = rng.random_range(1..=3);
    let mut obstacles = Vec::new();
    for o in 0..count {
        let mut placed = None;
        for _ in 0..20 {
            let link = moving[rng.random_range(0..moving.len())];
            let p = robot.link_pose(&k, link).translation.vector;
            let u = unit(rng);
            let gap = rng.random_range(SAFETY + 0.02..0.2);
            let (kind, pose) = obstacle_near(rng, p, u, gap);
            let obstacle = Obstacle::new(format!("o{o}"), kind, pose).unwrap();
            let mut trial: Vec<Obstacle> = obstacles
                .iter()
                .map(|s: &ScriptedObstacle| s.obstacle.clone())
                .collect();
            trial.push(obstacle.clone());
            if start_clearance(robot, geometry, &q0, &trial) > SAFETY + 0.01 {
                // A third of the spheres and boxes advance on the arm.
                let keys = if !obstacle.is_plane() && rng.random_bool(0.33) {
                    let v = u * rng.random_range(0.02..0.08);
                    let end = Pose::from_parts(
                        Translation3::from(pose.translation.vector + v * duration),
                        pose.rotation,
                    );
                    vec![(0.0, pose), (duration, end)]
                } else {
                    Vec::new()
                };
                placed = Some(ScriptedObstacle { obstacle, keys });
                break;
            }
        }
        obstacles.push(placed?);
    }
    let mut s = Scene::new(
        format!("{}#{index}", arm.name),
        robot.clone(),
        geometry.clone(),
        q0,
        trajectory,
    );
    s.obstacles = obstacles;
    s.params.mask = arm.mask();
    s.params.avoidance.safety_distance = SAFETY;
    s.params.avoidance.influence_distance = 0.12;
    s.dt = 0.004;
    Some(s)
}

/// The smallest clearance of a moving link over the run, whether every number was finite,
/// and the first time the run gave up the task (off by more than 1e-4 m or 1e-3 rad) or
/// the clearance (below the safety distance less the slack); whether to print each step.
struct Watch(f64, bool, Option<f64>, bool);

impl Observer for Watch {
    fn step(&mut self, scene: &Scene, v: &StepView<'_>) {
        if self.3 {
            trace(scene, v);
        }
        for p in v
            .report
            .pairs
            .iter()
            .filter(|p| scene.robot.link(p.link).body > 0)
        {
            self.0 = self.0.min(p.distance);
        }
        let off = v.report.position_error > 1e-4 || v.report.orientation_error > 1e-3;
        if self.2.is_none() && (off || self.0 < SAFETY - SLACK) {
            self.2 = Some(v.t);
        }
        self.1 &= v.qdot.iter().chain(v.q).all(|x| x.is_finite())
            && v.report.position_error.is_finite()
            && v.report.orientation_error.is_finite();
    }
}

/// The share of the velocity limits the escape fills.
const HEADROOM: f64 = assur::control::avoidance::ESCAPE_HEADROOM;

/// One step of a traced scene: time, posture, joint-speed norm, nearest moving link and
/// its distance, task error, the chains (link, distance, authority), the guards (how many;
/// the binding ones and those on the nearest link, with distance, bound, the obstacle's
/// normal rate and the normal; `B` binding), the escape (staying, gain, scale).
fn trace(scene: &Scene, v: &StepView<'_>) {
    let robot = &scene.robot;
    let nearest = v
        .report
        .pairs
        .iter()
        .filter(|p| robot.link(p.link).body > 0)
        .min_by(|a, b| a.distance.total_cmp(&b.distance));
    let (near, near_link) = nearest.map_or((f64::INFINITY, "-"), |p| {
        (p.distance, robot.link(p.link).name.as_str())
    });
    let chains: Vec<String> = v
        .report
        .chains
        .iter()
        .map(|c| {
            let a = c.authority.map_or("-".into(), |a| format!("{a:.3}"));
            format!(
                "{} {:.4} {a}",
                robot.link(c.contact.link).name,
                c.contact.distance
            )
        })
        .collect();
    let guards: Vec<String> = v
        .report
        .guards
        .iter()
        .filter(|g| g.binding || nearest.is_some_and(|p| p.link == g.contact.link))
        .map(|g| {
            format!(
                "{} {:.4} bound {:.4} obstacle {:.4} n {:.2?}{}",
                robot.link(g.contact.link).name,
                g.contact.distance,
                g.bound,
                g.contact.obstacle_rate,
                g.contact.normal.as_slice(),
                if g.binding { " B" } else { "" }
            )
        })
        .collect();
    println!(
        "t {:.3} q {:.3?} |q̇| {:.3} nearest {near_link} {near:.4} position error {:.2e} chains [{}] guards {} [{}] escape {:?}",
        v.t,
        v.q,
        v.qdot.iter().map(|x| x * x).sum::<f64>().sqrt(),
        v.report.position_error,
        chains.join(", "),
        v.report.guards.len(),
        guards.join(", "),
        v.report.escape.map(|e| (e.stay, e.gain, e.scale))
    );
}

/// What a suite's runs gave: statuses by robot and kind (with how many the oracle calls
/// avoidable), the rule's failures, the collisions among fixed obstacles, the lowest
/// clearances.
#[derive(Default)]
struct Tally {
    /// The counts by (robot, kind, status).
    table: BTreeMap<(&'static str, &'static str, &'static str), Counts>,
    named: Vec<String>,
    /// The violations the oracle calls avoidable: scene, status, instant, best clearance,
    /// joint distance, clearance from the run's own posture and by a climb from it.
    avoidable: Vec<String>,
    failures: Vec<String>,
    fixed_collisions: Vec<String>,
    worst: Vec<(f64, String, &'static str)>,
    runs: usize,
}

/// Runs of one (robot, kind, status): how many, how many the oracle calls avoidable, of
/// those how many from the run's own posture and how many by a climb from it.
#[derive(Default)]
struct Counts {
    runs: usize,
    avoidable: usize,
    local: usize,
    climb: usize,
    /// Of the avoidable ones, how many the verdict in time proves lost from the start.
    lost_in_time: usize,
    /// Of those kept in time, how many are lost within the escape's share of the velocity
    /// limits (only a motion faster than the controller allows itself kept them).
    beyond_headroom: usize,
}

impl Tally {
    /// Runs `s` (of `arm`, tallied under `kind` when given, else fixed or moving obstacles)
    /// and checks the rule of the module docs.
    fn run(&mut self, arm: &'static str, kind: Option<&'static str>, s: &Scene) {
        // `ASSUR_TRACE="6R (position)#60"` prints that scene's steps: time, nearest moving
        // link, task error, chains and their authorities, guards (binding), the escape.
        let trace = std::env::var("ASSUR_TRACE").is_ok_and(|n| n == s.name);
        let mut watch = Watch(f64::INFINITY, true, None, trace);
        let summary = sim::run(s, Some(&mut watch)).unwrap();
        // `ASSUR_SCENE="6R (position)#15"` prints that scene's summary.
        if std::env::var("ASSUR_SCENE").is_ok_and(|n| n == s.name) {
            println!("{}", serde_json::to_string_pretty(&summary).unwrap());
            for o in &s.obstacles {
                println!(
                    "{:?} at {:?}, moving: {}",
                    o.obstacle.kind,
                    o.obstacle.pose.translation.vector,
                    !o.keys.is_empty()
                );
            }
        }
        self.runs += 1;
        let moving = s.obstacles.iter().any(|o| !o.keys.is_empty());
        if watch.0 < 0.0 && !moving {
            self.fixed_collisions
                .push(format!("{} ({:?})", s.name, summary.collision));
        }
        let kind = kind.unwrap_or(if moving {
            "moving obstacles"
        } else {
            "fixed obstacles"
        });
        let entry = self
            .table
            .entry((arm, kind, summary.status.as_str()))
            .or_default();
        entry.runs += 1;
        if let Some(a) = summary.avoidability.as_ref().filter(|a| a.avoidable) {
            entry.avoidable += 1;
            self.avoidable.push(format!(
                "{} {} at {:.3} s: best {:.4} m at {:.2} rad, own posture {}, climb {}, in time {}",
                s.name,
                summary.status.as_str(),
                a.t,
                a.best_clearance.unwrap_or(f64::NAN),
                a.joint_distance.unwrap_or(f64::NAN),
                a.from_run_posture.map_or("-".into(), |c| format!("{c:.4} m")),
                a.climb_from_run_posture
                    .map_or("-".into(), |c| format!("{c:.4} m")),
                match (a.kept_in_time, a.lost_in_time_at) {
                    (Some(false), Some(l)) => format!("lost at {l:.3} s"),
                    (Some(true), _) => "kept".into(),
                    _ => "-".into(),
                }
            ));
            if a.kept_in_time == Some(false) {
                entry.lost_in_time += 1;
                // The run is a motion from the same start within the same limits: if it
                // kept task and clearance past the time the verdict says no motion could,
                // the verdict is wrong.
                let lost = a.lost_in_time_at.unwrap_or(f64::NAN);
                if watch.2.is_none_or(|b| b > lost + 0.02 + s.dt + 1e-9) {
                    self.failures.push(format!(
                        "{}: lost in time at {lost:.3} s, yet the run kept task and clearance until {:?}",
                        s.name, watch.2
                    ));
                }
            }
            if a.kept_in_time == Some(true)
                && let Err(e) = common::witness::rejudge(s, a)
            {
                self.failures
                    .push(format!("{}: kept in time, but its witness: {e}", s.name));
            }
            if let Some(lost) = a.lost_in_time_within_headroom_at {
                entry.beyond_headroom += 1;
                let line = self.avoidable.last_mut().expect("pushed above");
                line.push_str(&format!(
                    " (lost at {lost:.3} s within {HEADROOM} of the velocity limits)"
                ));
            }
            let clear = |c: Option<f64>| c.is_some_and(|c| c >= s.params.avoidance.safety_distance);
            if clear(a.from_run_posture) {
                entry.local += 1;
            }
            if clear(a.climb_from_run_posture) {
                entry.climb += 1;
            }
        }
        if summary.status != RunStatus::Completed && !moving {
            self.named.push(format!("{} {}", s.name, summary.status.as_str()));
        }
        self.worst
            .push((watch.0, s.name.clone(), summary.status.as_str()));
        let finite = watch.1
            && summary.max_position_error.is_finite()
            && summary.min_sigma.is_finite()
            && summary.min_clearance.is_none_or(f64::is_finite);
        if !finite {
            self.failures.push(format!("{}: a non-finite number", s.name));
        }
        if summary.status == RunStatus::Completed && watch.0 < SAFETY - SLACK {
            self.failures
                .push(format!("{}: completed at clearance {:.4}", s.name, watch.0));
        }
        if watch.0 < 0.0 && summary.status != RunStatus::Collision {
            self.failures.push(format!(
                "{}: went {:.4} m inside, status {:?}",
                s.name, -watch.0, summary.status
            ));
        }
    }

    /// Prints the table and the lists, and asserts the rule held in every run.
    fn report(mut self) {
        println!("status by robot over {} scenes:", self.runs);
        let mut total = Counts::default();
        let mut violations = 0;
        for ((arm, kind, status), c) in &self.table {
            let Counts {
                runs: n,
                avoidable,
                local,
                climb,
                lost_in_time,
                beyond_headroom,
            } = c;
            println!(
                "  {arm:<17} {kind:<17} {status:<20} {n:>3}  ({avoidable} avoidable by the reach oracle, {local} from the run's own posture, {climb} by a climb, {lost_in_time} lost in time, {beyond_headroom} more within the escape's share of the speeds)"
            );
            if ["collision", "safety_violated", "task_relaxed"].contains(status) {
                violations += n;
                total.avoidable += avoidable;
                total.local += local;
                total.climb += climb;
                total.lost_in_time += lost_in_time;
                total.beyond_headroom += beyond_headroom;
            }
        }
        println!(
            "violations the oracle calls avoidable: {} of {violations}; {} of them from the run's own posture (its branch of the self-motion), {} by a climb from it (never closer on the way); {} of them unavoidable in time from the start (one free direction: no motion within the velocity limits kept task and clearance), {} more within {HEADROOM} of them (the escape's share)",
            total.avoidable, total.local, total.climb, total.lost_in_time, total.beyond_headroom
        );
        for line in &self.avoidable {
            println!("  avoidable: {line}");
        }
        println!("fixed-obstacle scenes not completed: {:?}", self.named);
        // Among fixed obstacles a collision is the controller's own doing; each is named.
        println!(
            "collisions with fixed obstacles only: {:?}",
            self.fixed_collisions
        );
        self.worst.sort_by(|a, b| a.0.total_cmp(&b.0));
        for (c, name, status) in self.worst.iter().take(5) {
            println!("  lowest clearance {c:.5} m in {name} ({status})");
        }
        assert!(
            self.failures.is_empty(),
            "{} of {} scenes:\n{}",
            self.failures.len(),
            self.runs,
            self.failures.join("\n")
        );
    }
}

/// The suite's seed: `default`, or `ASSUR_SEED` for another draw of the same kinds of scene
/// (a check on scenes nothing was tuned on: `ASSUR_SEED=7 cargo test --release --test
/// generated -- --nocapture`).
fn seed(default: u64) -> u64 {
    std::env::var("ASSUR_SEED").map_or(default, |s| s.parse().expect("ASSUR_SEED: an integer"))
}

#[test]
fn three_hundred_generated_scenes_never_violate_safety_silently() {
    let mut rng = ChaCha8Rng::seed_from_u64(seed(9));
    let arms = arms();
    let mut tally = Tally::default();
    let mut index = 0;
    while tally.runs < 300 {
        let arm = &arms[index % arms.len()];
        index += 1;
        assert!(index < 600, "too few clear starts were drawn");
        let geometry = RobotGeometry::new(&arm.robot, MeshMode::ConvexHull).unwrap();
        let Some(s) = scene(arm, &geometry, &mut rng, index) else {
            continue;
        };
        tally.run(arm.name, None, &s);
    }
    tally.report();
}

/// The aimed suite (issue 24): 120 scenes over four robots — the three above and the Panda
/// on its rail (8 joints, pose task) — each with one ball moving at a link, aimed relative to
/// the self-motion at the start: along it (`tangent`: the link's self-motion velocity),
/// orthogonal to it (`toward`: the normal the first-order authority cannot use, as a ball
/// aimed at an elbow's swing axis), or passing the link orthogonally to both (`along`). The
/// rule is the 300 scenes' rule; the table says how many violations the oracle calls
/// avoidable. `cargo test --release --test generated aimed -- --nocapture`.
#[test]
fn a_hundred_and_twenty_aimed_scenes_never_violate_safety_silently() {
    use assur::control::selfmotion::SelfMotion;
    let mut arms = arms();
    arms.push(Arm {
        name: "panda rail (pose)",
        robot: urdf::load(
            crate_path("urdf/panda_rail.urdf"),
            &LoadOptions {
                tip: Some("panda_hand".into()),
                ..Default::default()
            },
        )
        .unwrap(),
        nominal: vec![0.0, 0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785],
        position_only: false,
    });
    let mut rng = ChaCha8Rng::seed_from_u64(seed(24));
    let mut tally = Tally::default();
    let mut index = 0;
    while tally.runs < 120 {
        let arm = &arms[index % arms.len()];
        index += 1;
        assert!(index < 400, "too few clear starts were drawn");
        let geometry = RobotGeometry::new(&arm.robot, MeshMode::ConvexHull).unwrap();
        let robot = &arm.robot;
        let q0 = arm.start(&mut rng, 0.2);
        let k = robot.forward(&q0).unwrap();
        let mask = arm.mask();
        let mut sm = SelfMotion::new(robot, &geometry, mask, 1);
        let r = sm.basis(robot, &q0);
        let w: Vec<f64> = sm.direction(rng.random_range(0..r)).to_vec();
        // A moving link and its self-motion velocity at the link origin.
        let links: Vec<LinkId> = (0..robot.links.len())
            .map(LinkId)
            .filter(|&l| robot.link(l).body > 1 && geometry.links().contains(&l))
            .collect();
        let link = links[rng.random_range(0..links.len())];
        let p = robot.link_pose(&k, link).translation.vector;
        let jp = robot.point_jacobian(&k, link, &p);
        let s = jp * nalgebra::DVector::from_column_slice(&w);
        let Some(tangent) = s.try_normalize(1e-3) else {
            continue;
        };
        let other = tangent
            .cross(&unit(&mut rng))
            .try_normalize(1e-6)
            .unwrap_or(Vector3::z());
        let third = tangent.cross(&other);
        let family = index % 3;
        let radius = rng.random_range(0.04..0.08);
        let speed = rng.random_range(0.05..0.15);
        let duration = 3.0;
        let gap = rng.random_range(0.15..0.3);
        // Start and direction of the ball's motion.
        let (start, direction, name) = match family {
            0 => (p + tangent * (gap + radius), -tangent, "tangent"),
            1 => (p + other * (gap + radius), -other, "toward"),
            _ => (
                p + other * (SAFETY + radius + 0.03) - third * speed * duration / 2.0,
                third,
                "along",
            ),
        };
        let ball = Obstacle::new(
            "ball",
            Geometry::Sphere { radius },
            Pose::from_parts(Translation3::from(start), Default::default()),
        )
        .unwrap();
        if start_clearance(robot, &geometry, &q0, std::slice::from_ref(&ball)) <= SAFETY + 0.01 {
            continue;
        }
        let end = Pose::from_parts(
            Translation3::from(start + direction * speed * duration),
            Default::default(),
        );
        let mut s = Scene::new(
            format!("{} {name}#{index}", arm.name),
            robot.clone(),
            geometry.clone(),
            q0,
            Trajectory::Hold(robot.tip_pose(&k)),
        );
        s.obstacles = vec![ScriptedObstacle {
            obstacle: ball,
            keys: vec![(0.0, ball_pose(start)), (duration, end)],
        }];
        s.params.mask = mask;
        s.params.avoidance.safety_distance = SAFETY;
        s.params.avoidance.influence_distance = 0.12;
        s.duration = duration + 0.5;
        s.dt = 0.004;
        tally.run(arm.name, Some(name), &s);
    }
    tally.report();
}

fn ball_pose(at: Vector3<f64>) -> Pose {
    Pose::from_parts(Translation3::from(at), Default::default())
}
