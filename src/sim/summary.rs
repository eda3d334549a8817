//! The run summary (DESIGN §3): how a run ended, its extreme figures, and the scene's
//! `[expect]` judged against them. The [`Accumulator`] is an observer of the steps.

use serde::Serialize;

use crate::control::Method;
use crate::control::{Event, Regime};
use crate::davies::solver::Status;
use crate::kinematics::LinkId;
use crate::sim::Scene;
use crate::sim::StepView;
use crate::world::Obstacle;

/// How a run ended, the most severe first (DESIGN §4): `completed` only of a run that kept
/// every moving link at the safety distance (less the scene's clearance tolerance) and
/// tracked within the tolerances.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RunStatus {
    /// A moving link went inside an obstacle (see [`Summary::collision`]).
    Collision,
    /// A moving link came below the safety distance by more than the clearance tolerance.
    SafetyViolated,
    /// The task yielded to the constraints beyond the tracking tolerances at some step.
    TaskRelaxed,
    /// The `stop` policy halted the run at a singular posture.
    SingularStop,
    /// The target was reached, but the tracking error went beyond the tolerances on the way
    /// (velocity limits or damping held the arm back; see `velocity_limited_steps`).
    TrackingLost,
    /// The duration ran but the end-effector did not reach the target (out of reach, held
    /// by limits or damping).
    TargetUnreachable,
    /// The whole duration ran, clear of the obstacles and within the tolerances.
    Completed,
}

impl RunStatus {
    /// The snake-case name used in scenes and JSON.
    pub fn as_str(&self) -> &'static str {
        match self {
            RunStatus::Collision => "collision",
            RunStatus::SafetyViolated => "safety_violated",
            RunStatus::TaskRelaxed => "task_relaxed",
            RunStatus::Completed => "completed",
            RunStatus::SingularStop => "singular_stop",
            RunStatus::TrackingLost => "tracking_lost",
            RunStatus::TargetUnreachable => "target_unreachable",
        }
    }
}

/// The first time a moving link was inside an obstacle, and the deepest it went.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CollisionAt {
    /// Time of the first step inside (s).
    pub t: f64,
    /// Link name.
    pub link: String,
    /// Obstacle name.
    pub obstacle: String,
    /// Largest depth over the run (m, positive).
    pub depth: f64,
}

/// Seconds spent in each regime of the controller.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct RegimeTime {
    /// No constraint acted.
    pub tracking: f64,
    /// Chains or guards acted through self-motion, the task exact.
    pub avoiding: f64,
    /// The task yielded to the constraints.
    pub task_relaxed: f64,
    /// The solver damped.
    pub damped: f64,
    /// A link was inside an obstacle.
    pub collision: f64,
}

/// One expectation and how it went.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ExpectResult {
    /// The key of `[expect]`.
    pub key: String,
    /// What was expected.
    pub expected: String,
    /// What was measured.
    pub actual: String,
    /// Whether it held.
    pub pass: bool,
}

/// Where the smallest clearance happened.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ClearanceAt {
    /// Link name.
    pub link: String,
    /// Obstacle name.
    pub obstacle: String,
    /// Time (s).
    pub t: f64,
}

/// What the reachability oracle ([`crate::reach`]) says of a run's violation: at the instant
/// judged (the first step inside an obstacle, the smallest clearance, or the relaxed step
/// farthest off the target), whether a posture within the limits with the tip on the target
/// was clear of the safety distance.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Avoidability {
    /// The instant judged (s).
    pub t: f64,
    /// The oracle found a posture with the tip on target at least the safety distance from
    /// every obstacle.
    pub avoidable: bool,
    /// The best clearance it found (m; `None`: no posture reached the target).
    pub best_clearance: Option<f64>,
    /// How far that posture is from the run's posture at `t` (joint-space norm).
    pub joint_distance: Option<f64>,
    /// The clearance the oracle's ascent reaches from the run's own posture at `t` (brought
    /// onto the target): at least the safety distance means a clear posture lies on the
    /// run's own branch of the self-motion, reached from where the robot was by steps along
    /// it, each projected back onto the target (the steps grow after each gain, so crossing
    /// to another branch is not ruled out); below it, the clear posture found is elsewhere
    /// (another start: often another inverse-kinematics branch, which the self-motion
    /// cannot reach with the tip held). A local search, so a lower bound. `None`: that
    /// posture did not reach the target, or no answer.
    pub from_run_posture: Option<f64>,
    /// The clearance a climb from the run's own posture at `t` reaches: the same ascent with
    /// steps of at most 0.05 rad ([`crate::reach::CLIMB_STEP`]), through postures each at
    /// least as clear as the one before. At least the safety distance: even at that
    /// instant the robot's self-motion could reach a clear posture from where it was
    /// without coming closer first (the plainest misses of the controller's own); below it
    /// while `from_run_posture` is above, the clear posture on its branch lies past a dip
    /// at that instant (an earlier self-motion may still have got there: the escape's
    /// scenes with the escape off are such runs). `None` as for `from_run_posture`.
    pub climb_from_run_posture: Option<f64>,
    /// The verdict in time ([`crate::reach::in_time`]), judged where the oracle found a
    /// clear posture and the task leaves one free direction: from the scene's start posture,
    /// with the tip on the target at every instant and every joint within its velocity
    /// limit, `false` when no motion kept every moving link at the safety distance (less
    /// 2 mm) up to `t` — the violation was unavoidable in time, up to the sampling (every
    /// 0.02 s, 0.02 rad) — and `true` when a clear posture was still within reach at `t`.
    /// `None`: not judged.
    pub kept_in_time: Option<bool>,
    /// When the verdict in time lost the last clear posture within reach (s).
    pub lost_in_time_at: Option<f64>,
    /// Where kept in time: the verdict in time again, each joint held to the share of its
    /// velocity limit the escape fills ([`crate::control::avoidance::ESCAPE_HEADROOM`]),
    /// lost at this time (s) — only a motion faster than the controller allows itself kept
    /// the clearance. `None`: kept there too, or not judged.
    pub lost_in_time_within_headroom_at: Option<f64>,
    /// Where kept in time: the motion that kept task and clearance, a posture every 0.02 s
    /// from the start to `t` ([`crate::reach::InTime::witness`]; `assur run --witness`
    /// writes it as CSV). Not in the JSON.
    #[serde(skip)]
    pub witness: Vec<(f64, Vec<f64>)>,
}

/// Seconds spent in each solver status.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct StatusTime {
    /// Regular.
    pub regular: f64,
    /// Damped.
    pub damped: f64,
    /// Singular.
    pub singular: f64,
}

/// The run summary.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Summary {
    /// Scene name.
    pub scene: String,
    /// Method used.
    pub method: Method,
    /// How the run ended.
    pub status: RunStatus,
    /// Smallest clearance of a moving link over the run (m); `None` when no pair came
    /// within the report distance.
    pub min_clearance: Option<f64>,
    /// Where it happened.
    pub min_clearance_at: Option<ClearanceAt>,
    /// Smallest clearance of a moving link to each obstacle that came within the report
    /// distance, by obstacle name.
    pub min_clearance_by_obstacle: std::collections::BTreeMap<String, f64>,
    /// Largest end-effector position error (m).
    pub max_position_error: f64,
    /// Largest orientation error (rad).
    pub max_orientation_error: f64,
    /// Final position error (m).
    pub final_position_error: f64,
    /// Final orientation error (rad).
    pub final_orientation_error: f64,
    /// Smallest |det| of the solved system (det(K N_sa) when square; the product of the
    /// singular values when redundancy is left).
    pub min_abs_det: f64,
    /// Smallest σ_min.
    pub min_sigma: f64,
    /// Time in each solver status.
    pub time_in_status: StatusTime,
    /// Time in each regime of the controller.
    pub time_in_regime: RegimeTime,
    /// Smallest distance between two links of the robot checked for self-collision (m);
    /// `None` when no such pair came within reach.
    pub min_self_clearance: Option<f64>,
    /// Where it happened (`obstacle` names the second link).
    pub min_self_clearance_at: Option<ClearanceAt>,
    /// The first collision, if any (with an obstacle, or `"<link> (self)"`).
    pub collision: Option<CollisionAt>,
    /// Largest task-rate residual of a relaxed step (0: the task was never relaxed).
    pub max_task_residual: f64,
    /// Steps run.
    pub steps: usize,
    /// Steps with at least one active collision chain.
    pub steps_with_avoidance: usize,
    /// Most collision chains active at once.
    pub max_active_chains: usize,
    /// Position-limit events.
    pub limit_events: usize,
    /// Steps whose rates were scaled for a velocity limit.
    pub velocity_limited_steps: usize,
    /// Wall-clock time of the loop (s).
    pub wall_time: f64,
    /// For a run that ends `collision`, `safety_violated` (by an obstacle) or `task_relaxed`:
    /// whether the oracle calls its violation avoidable.
    pub avoidability: Option<Avoidability>,
    /// Each expectation with pass/fail.
    pub expect: Vec<ExpectResult>,
}

impl Summary {
    /// Whether every expectation held.
    pub fn passed(&self) -> bool {
        self.expect.iter().all(|e| e.pass)
    }
}

/// Gathers the summary step by step (no allocation per step).
#[derive(Debug)]
pub struct Accumulator {
    summary: Summary,
    /// Smallest clearance per obstacle (`f64::MAX`: never within the report distance).
    by_obstacle: Vec<f64>,
    /// Where the smallest clearance happened: link, obstacle, time.
    at: Option<(LinkId, usize, f64)>,
    /// First collision: link, obstacle, time; and the deepest penetration.
    hit: Option<(LinkId, usize, f64)>,
    depth: f64,
    /// Where the smallest self clearance happened, and the first self-collision.
    self_at: Option<(LinkId, LinkId, f64)>,
    self_hit: Option<(LinkId, LinkId, f64)>,
    /// Whether a relaxed step had a tracking error beyond the tolerances.
    relaxed_beyond: bool,
    stopped: bool,
    /// The postures at the instants the oracle may judge: the first step inside an obstacle,
    /// the smallest clearance, the relaxed step farthest off the target (with its time and
    /// position error).
    q_hit: Vec<f64>,
    q_min: Vec<f64>,
    q_relaxed: Vec<f64>,
    relaxed_at: Option<(f64, f64)>,
}

impl Accumulator {
    /// An empty summary for `scene`.
    pub fn new(scene: &Scene) -> Self {
        Accumulator {
            summary: Summary {
                scene: scene.name.clone(),
                method: scene.params.method,
                status: RunStatus::Completed,
                min_clearance: None,
                min_clearance_at: None,
                min_self_clearance: None,
                min_self_clearance_at: None,
                min_clearance_by_obstacle: Default::default(),
                max_position_error: 0.0,
                max_orientation_error: 0.0,
                final_position_error: 0.0,
                final_orientation_error: 0.0,
                min_abs_det: f64::MAX,
                min_sigma: f64::MAX,
                time_in_status: StatusTime::default(),
                time_in_regime: RegimeTime::default(),
                collision: None,
                max_task_residual: 0.0,
                steps: 0,
                steps_with_avoidance: 0,
                max_active_chains: 0,
                limit_events: 0,
                velocity_limited_steps: 0,
                wall_time: 0.0,
                avoidability: None,
                expect: Vec::new(),
            },
            by_obstacle: vec![f64::MAX; scene.obstacles.len()],
            at: None,
            hit: None,
            self_at: None,
            self_hit: None,
            depth: 0.0,
            relaxed_beyond: false,
            stopped: false,
            q_hit: scene.q0.clone(),
            q_min: scene.q0.clone(),
            q_relaxed: scene.q0.clone(),
            relaxed_at: None,
        }
    }

    /// Takes one step into account.
    pub fn step(&mut self, scene: &Scene, v: &StepView<'_>) {
        let s = &mut self.summary;
        let r = v.report;
        for c in r.pairs.iter().filter(|c| scene.robot.link(c.link).body > 0) {
            let by = &mut self.by_obstacle[c.obstacle];
            *by = by.min(c.distance);
            if s.min_clearance.is_none_or(|m| c.distance < m) {
                s.min_clearance = Some(c.distance);
                self.at = Some((c.link, c.obstacle, v.t));
                self.q_min.copy_from_slice(v.q);
            }
            if c.distance < 0.0 {
                if self.hit.is_none() {
                    self.q_hit.copy_from_slice(v.q);
                }
                self.hit.get_or_insert((c.link, c.obstacle, v.t));
                self.depth = self.depth.max(-c.distance);
            }
        }
        for p in &r.self_pairs {
            if s.min_self_clearance.is_none_or(|m| p.distance < m) {
                s.min_self_clearance = Some(p.distance);
                self.self_at = Some((p.a, p.b, v.t));
            }
            if p.distance < 0.0 {
                self.self_hit.get_or_insert((p.a, p.b, v.t));
                self.depth = self.depth.max(-p.distance);
            }
        }
        if let Regime::TaskRelaxed { residual } = v.regime {
            s.max_task_residual = s.max_task_residual.max(residual);
            if r.position_error > scene.position_tolerance
                || r.orientation_error > scene.orientation_tolerance
            {
                self.relaxed_beyond = true;
                if self.relaxed_at.is_none_or(|(_, e)| r.position_error > e) {
                    self.relaxed_at = Some((v.t, r.position_error));
                    self.q_relaxed.copy_from_slice(v.q);
                }
            }
        }
        s.max_position_error = s.max_position_error.max(r.position_error);
        s.max_orientation_error = s.max_orientation_error.max(r.orientation_error);
        s.final_position_error = r.position_error;
        s.final_orientation_error = r.orientation_error;
        s.min_abs_det = s.min_abs_det.min(v.monitor.det.abs());
        s.min_sigma = s.min_sigma.min(v.monitor.sigma_min);
        s.steps = v.step;
        if !r.chains.is_empty() {
            s.steps_with_avoidance += 1;
        }
        s.max_active_chains = s.max_active_chains.max(r.chains.len());
        if r.velocity_scale.is_some() {
            s.velocity_limited_steps += 1;
        }
        for e in v.events {
            match e {
                Event::LimitReached { .. } => s.limit_events += 1,
                Event::Stopped => self.stopped = true,
                _ => {}
            }
        }
        if v.advanced {
            let dt = scene.dt;
            match v.status {
                Status::Regular => s.time_in_status.regular += dt,
                Status::Damped { .. } => s.time_in_status.damped += dt,
                Status::Singular => s.time_in_status.singular += dt,
            }
            let r = &mut s.time_in_regime;
            match v.regime {
                Regime::Tracking => r.tracking += dt,
                Regime::Avoiding => r.avoiding += dt,
                Regime::TaskRelaxed { .. } => r.task_relaxed += dt,
                Regime::Damped => r.damped += dt,
                Regime::Collision => r.collision += dt,
            }
        }
    }

    /// The summary, with names resolved, the final status and the expectations judged.
    pub fn finish(mut self, scene: &Scene, obstacles: &[Obstacle], wall_time: f64) -> Summary {
        let s = &mut self.summary;
        for (o, d) in obstacles.iter().zip(&self.by_obstacle) {
            if *d < f64::MAX {
                s.min_clearance_by_obstacle.insert(o.name.clone(), *d);
            }
        }
        s.min_clearance_at = self.at.map(|(link, o, t)| ClearanceAt {
            link: scene.robot.link(link).name.clone(),
            obstacle: obstacles[o].name.clone(),
            t,
        });
        let name = |l: LinkId| scene.robot.link(l).name.clone();
        s.min_self_clearance_at = self.self_at.map(|(a, b, t)| ClearanceAt {
            link: name(a),
            obstacle: format!("{} (self)", name(b)),
            t,
        });
        let obstacle_hit = self.hit.map(|(link, o, t)| CollisionAt {
            t,
            link: name(link),
            obstacle: obstacles[o].name.clone(),
            depth: self.depth,
        });
        let self_hit = self.self_hit.map(|(a, b, t)| CollisionAt {
            t,
            link: name(a),
            obstacle: format!("{} (self)", name(b)),
            depth: self.depth,
        });
        // The earlier of the two.
        s.collision = match (obstacle_hit, self_hit) {
            (Some(o), Some(h)) => Some(if h.t < o.t { h } else { o }),
            (o, h) => o.or(h),
        };
        let floor = scene.params.avoidance.safety_distance - scene.clearance_tolerance;
        s.status = if s.collision.is_some() {
            RunStatus::Collision
        } else if s.min_clearance.is_some_and(|c| c < floor)
            || s.min_self_clearance
                .is_some_and(|c| c < scene.params.avoidance.self_safety_distance - scene.clearance_tolerance)
        {
            RunStatus::SafetyViolated
        } else if self.relaxed_beyond {
            RunStatus::TaskRelaxed
        } else if self.stopped {
            RunStatus::SingularStop
        } else if s.final_position_error <= scene.position_tolerance
            && s.final_orientation_error <= scene.orientation_tolerance
        {
            if s.max_position_error <= scene.position_tolerance
                && s.max_orientation_error <= scene.orientation_tolerance
            {
                RunStatus::Completed
            } else {
                RunStatus::TrackingLost
            }
        } else {
            RunStatus::TargetUnreachable
        };
        s.wall_time = wall_time;
        // The instant the oracle judges, by the status.
        let judged = match s.status {
            RunStatus::Collision => self.hit.map(|(_, o, t)| (t, o, &self.q_hit)),
            RunStatus::SafetyViolated => self
                .at
                .filter(|_| s.min_clearance.is_some_and(|c| c < floor))
                .map(|(_, o, t)| (t, o, &self.q_min)),
            // A relaxation the oracle can judge: an obstacle's guard was at its bound (one of
            // the robot's own pairs may have relaxed it instead, which the oracle does not see).
            RunStatus::TaskRelaxed
                if s.min_clearance.is_some_and(|c| {
                    c <= scene.params.avoidance.safety_distance + scene.clearance_tolerance
                }) =>
            {
                self.relaxed_at.map(|(t, _)| (t, 0, &self.q_relaxed))
            }
            _ => None,
        };
        s.avoidability = judged.and_then(|(t, _, q)| avoidability(scene, obstacles, t, q));
        s.expect = judge(scene, s);
        self.summary
    }
}

/// The oracle's verdict at time `t` of a run of `scene` at posture `q` (`obstacles` any
/// instance of the scene's, moved to `t` here); `None` when the oracle cannot answer (a
/// geometry query failed).
fn avoidability(scene: &Scene, obstacles: &[Obstacle], t: f64, q: &[f64]) -> Option<Avoidability> {
    let mut at_t = obstacles.to_vec();
    for (o, s) in at_t.iter_mut().zip(&scene.obstacles) {
        s.update(t, o);
    }
    let target = scene.trajectory.sample(t).pose;
    let safety = scene.params.avoidance.safety_distance;
    let a = &scene.params.avoidance;
    let options = crate::reach::ReachOptions {
        // Enough to call it avoidable: clear by the safety distance twice over.
        stop_at: 2.0 * safety,
        // A clear posture must not bring the robot's own links together either.
        self_pairs: crate::reach::self_pairs(&scene.robot, &scene.geometry, a, &scene.q0).ok()?,
        self_safety: a.self_safety_distance,
        ..Default::default()
    };
    let reach = crate::reach::best_clearance(
        &scene.robot,
        &scene.geometry,
        &at_t,
        &target,
        scene.params.mask,
        q,
        &options,
    )
    .ok()?;
    let avoidable = reach.as_ref().is_some_and(|r| r.clearance >= safety);
    let judged = avoidable && scene.robot.dof() == scene.params.mask.count() + 1;
    let mut in_time_options = crate::reach::InTimeOptions {
        self_pairs: options.self_pairs.clone(),
        self_safety: options.self_safety,
        ..Default::default()
    };
    let verdict = |o: &crate::reach::InTimeOptions| {
        crate::reach::in_time(
            (&scene.robot, &scene.geometry),
            scene.params.mask,
            (scene, obstacles),
            (0.0, t),
            &scene.q0,
            safety,
            o,
        )
        .ok()
        .flatten()
    };
    let in_time = if judged { verdict(&in_time_options) } else { None };
    // Kept with all of the speeds: judged again within the escape's share of them.
    let within_headroom = if in_time.as_ref().is_some_and(|v| v.lost_at.is_none()) {
        in_time_options.speed_share = crate::control::avoidance::ESCAPE_HEADROOM;
        verdict(&in_time_options).and_then(|v| v.lost_at)
    } else {
        None
    };
    Some(Avoidability {
        t,
        avoidable,
        kept_in_time: in_time.as_ref().map(|v| v.lost_at.is_none()),
        lost_in_time_at: in_time.as_ref().and_then(|v| v.lost_at),
        lost_in_time_within_headroom_at: within_headroom,
        witness: in_time.map(|v| v.witness).unwrap_or_default(),
        best_clearance: reach.as_ref().map(|r| r.clearance),
        joint_distance: reach.as_ref().map(|r| r.joint_distance),
        from_run_posture: reach.as_ref().and_then(|r| r.from_given),
        climb_from_run_posture: reach.as_ref().and_then(|r| r.climb_from_given),
    })
}

/// Judges the summary against the scene's `[expect]`.
pub fn judge(scene: &Scene, s: &Summary) -> Vec<ExpectResult> {
    let e = &scene.expect;
    let mut out = Vec::new();
    let mut push = |key: &str, expected: String, actual: String, pass: bool| {
        out.push(ExpectResult {
            key: key.to_string(),
            expected,
            actual,
            pass,
        })
    };
    // Clearances to obstacles and between the robot's own links, in that order.
    for (key, bound, actual) in [
        ("min_clearance", e.min_clearance, s.min_clearance),
        ("min_self_clearance", e.min_self_clearance, s.min_self_clearance),
    ] {
        if let Some(m) = bound {
            let shown = actual
                .map(|c| format!("{c:.6}"))
                .unwrap_or_else(|| "none in range".into());
            push(key, format!("≥ {m}"), shown, actual.is_none_or(|c| c >= m));
        }
    }
    if let Some(m) = e.max_position_error {
        push(
            "max_position_error",
            format!("≤ {m:e}"),
            format!("{:.3e}", s.max_position_error),
            s.max_position_error <= m,
        );
    }
    if let Some(m) = e.max_orientation_error {
        push(
            "max_orientation_error",
            format!("≤ {m:e}"),
            format!("{:.3e}", s.max_orientation_error),
            s.max_orientation_error <= m,
        );
    }
    if let Some(b) = e.no_singularity {
        let seen =
            s.time_in_status.damped + s.time_in_status.singular > 0.0 || s.status == RunStatus::SingularStop;
        push("no_singularity", b.to_string(), (!seen).to_string(), b != seen);
    }
    if let Some(b) = e.completes {
        let done = s.status == RunStatus::Completed;
        push("completes", b.to_string(), done.to_string(), b == done);
    }
    if let Some(b) = e.avoidable {
        let actual = s.avoidability.as_ref().map(|a| a.avoidable);
        push(
            "avoidable",
            b.to_string(),
            actual.map_or_else(|| "no violation judged".to_string(), |a| a.to_string()),
            actual == Some(b),
        );
    }
    if let Some(b) = e.avoidable_in_time {
        // Unavoidable at its instant is unavoidable in time; else the verdict in time, if
        // it judged.
        let actual = s
            .avoidability
            .as_ref()
            .and_then(|a| if a.avoidable { a.kept_in_time } else { Some(false) });
        push(
            "avoidable_in_time",
            b.to_string(),
            actual.map_or_else(|| "not judged in time".to_string(), |a| a.to_string()),
            actual == Some(b),
        );
    }
    if let Some(st) = &e.status {
        push(
            "status",
            st.as_str().to_string(),
            s.status.as_str().to_string(),
            *st == s.status,
        );
    }
    out
}
