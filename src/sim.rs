//! The run loop (DESIGN §3): per step, kinematics → parry distances → active pairs →
//! collision chains → annihilator solve (or a baseline) → joint limits → integration, with
//! per-step metrics for an [`Observer`] and a run [`Summary`] judged against the scene's
//! expectations.

use std::time::Instant;

use nalgebra::{DMatrix, DVector, Vector3};
use serde::Serialize;
use thiserror::Error;

use crate::extended::{self, CollisionRow};
use crate::geometry::{self, GeometryError, Obstacle, Proximity};
use crate::integrate;
use crate::p6r::{self, Family};
use crate::robot::{Kinematics, LinkId, Robot};
use crate::scene::{Method, Scene};
use crate::screw;
use crate::solver::{self, Monitor, Policy, Solution, SolverError, Status};
pub use crate::summary::{ClearanceAt, ExpectResult, RunStatus, StatusTime, Summary, judge};
use crate::system::{RobotSystem, SystemError};
use crate::task::task_rates;
use crate::virtual_chain::{CollisionChain, frame_from_normal};

/// Why a run could not proceed (bad numbers are caught before; this is geometry or solver
/// failure).
#[derive(Debug, Error)]
pub enum SimError {
    /// A distance query failed.
    #[error(transparent)]
    Geometry(#[from] GeometryError),
    /// The system could not be built or solved.
    #[error(transparent)]
    System(#[from] SystemError),
    /// The solver rejected its input.
    #[error(transparent)]
    Solver(#[from] SolverError),
    /// A posture the kinematics rejected (non-finite after a step).
    #[error(transparent)]
    Kinematics(#[from] crate::robot::KinematicsError),
}

/// Something worth a line in the log.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum Event {
    /// A pair got a collision chain.
    PairActivated {
        /// Link name.
        link: String,
        /// Obstacle name.
        obstacle: String,
        /// Its distance (m).
        distance: f64,
    },
    /// A pair lost its collision chain.
    PairReleased {
        /// Link name.
        link: String,
        /// Obstacle name.
        obstacle: String,
    },
    /// A joint reached a position limit and was held there.
    LimitReached {
        /// Joint name.
        joint: String,
        /// The limit value.
        value: f64,
    },
    /// Joint rates were scaled down to respect a velocity limit.
    VelocityLimited {
        /// The binding joint.
        joint: String,
        /// The scale applied (< 1).
        scale: f64,
    },
    /// The solver left the regular regime (damped or singular).
    SingularityEntered {
        /// `damped` or `singular`.
        status: String,
        /// σ_min at that step.
        sigma_min: f64,
        /// For the P6R: the singular families whose factor is small.
        families: Vec<Family>,
    },
    /// The solver is regular again.
    SingularityLeft,
    /// The `stop` policy ended the run.
    Stopped,
}

/// An active collision chain at one step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ActivePair {
    /// The proximity that activated it.
    pub proximity: Proximity,
    /// Attachment point (base frame).
    pub attachment: Vector3<f64>,
    /// Commanded `ż_c` (m/s).
    pub z_rate: f64,
}

/// Everything measured at one step.
#[derive(Clone, Debug, PartialEq)]
pub struct StepRecord {
    /// Step index.
    pub step: usize,
    /// Time at the start of the step (s).
    pub t: f64,
    /// Posture at the start of the step.
    pub q: Vec<f64>,
    /// Joint rates used for the step (first stage).
    pub qdot: Vec<f64>,
    /// The measured pairs (within the report distance) with their witness points.
    pub clearances: Vec<Proximity>,
    /// Active collision chains.
    pub active: Vec<ActivePair>,
    /// Singularity monitor of the solved system.
    pub monitor: Monitor,
    /// Solver status.
    pub status: Status,
    /// End-effector position error (m).
    pub position_error: f64,
    /// End-effector orientation error (rad; 0 for position-only tasks).
    pub orientation_error: f64,
    /// Desired end-effector pose.
    pub target: screw::Pose,
    /// Events of this step.
    pub events: Vec<Event>,
}

/// Receives every step of a run (logging, plotting).
pub trait Observer {
    /// Called once before the first step.
    fn start(&mut self, _scene: &Scene) {}
    /// Called after each step is measured; `k` holds the kinematics at `record.q` and
    /// `obstacles` the obstacles at `record.t`.
    fn step(&mut self, scene: &Scene, k: &Kinematics, obstacles: &[Obstacle], record: &StepRecord);
}

/// Pair data frozen for the stages of one integration step, and the buffers of the
/// written-out extended Jacobian.
struct Frozen {
    pairs: Vec<FrozenPair>,
    /// The graph-built system, for task masks [`extended`] does not cover.
    system: Option<RobotSystem>,
    rows: Vec<CollisionRow>,
    a: DMatrix<f64>,
    b: DVector<f64>,
}

#[derive(Clone, Copy)]
struct FrozenPair {
    link: LinkId,
    local: Vector3<f64>,
    normal: Vector3<f64>,
    d0: f64,
    p0: Vector3<f64>,
    obstacle_velocity: Vector3<f64>,
}

/// Rows of the task Jacobian for the commanded components `[v of the tip point; ω]`.
fn task_jacobian(robot: &Robot, k: &Kinematics, mask: &[bool; 6]) -> DMatrix<f64> {
    let tip = robot.tip_pose(k).translation.vector;
    let jp = robot.point_jacobian(k, robot.tip, &tip);
    let rows: Vec<usize> = (0..6).filter(|&i| mask[i]).collect();
    DMatrix::from_fn(rows.len(), robot.dof(), |r, c| {
        let i = rows[r];
        if i < 3 { jp[(i, c)] } else { k.screws[(i - 3, c)] }
    })
}

struct Evaluation {
    qdot: DVector<f64>,
    solution: Solution,
    z_rates: Vec<f64>,
    velocity_scale: Option<(usize, f64)>,
}

/// The rates at `(t, q)` with the pairs frozen in `frozen`.
fn evaluate(
    scene: &Scene,
    k: &mut Kinematics,
    frozen: &mut Frozen,
    t: f64,
    t0: f64,
    q: &[f64],
) -> Result<Evaluation, SimError> {
    let robot = &scene.robot;
    robot.update(q, k)?;
    let sample = scene.trajectory.sample(t);
    let rates = task_rates(&sample, &robot.tip_pose(k), scene.gain);
    let commanded: Vec<f64> = (0..6).filter(|&i| scene.mask.0[i]).map(|i| rates[i]).collect();
    let j = task_jacobian(robot, k, &scene.mask.0);
    let free = solver::solve_min_norm(&j, &DVector::from_column_slice(&commanded), &scene.solver.policy)?;
    let mut z_rates = Vec::new();
    let solution = match scene.solver.method {
        Method::Pseudoinverse => free,
        Method::GradientProjection => {
            let mut s = free;
            if let Some(p) = frozen.pairs.first() {
                let a = &scene.avoidance;
                let pt = robot.point_on_link(k, p.link, &p.local);
                let d = p.d0 + p.normal.dot(&(pt - p.p0)) - p.normal.dot(&p.obstacle_velocity) * (t - t0);
                let activation =
                    ((a.influence_distance - d) / (a.influence_distance - a.safety_distance)).max(0.0);
                let grad = robot.point_jacobian(k, p.link, &pt).transpose() * p.normal;
                // Null-space projector of the task Jacobian: I − J⁺J.
                let jpinv = j
                    .clone()
                    .pseudo_inverse(1e-12)
                    .unwrap_or_else(|_| DMatrix::zeros(j.ncols(), j.nrows()));
                let proj = DMatrix::identity(j.ncols(), j.ncols()) - &jpinv * &j;
                s.rates += proj * grad * (scene.solver.gradient_gain * activation);
            }
            s
        }
        Method::Annihilator if frozen.pairs.is_empty() => free,
        Method::Annihilator => {
            frozen.rows.clear();
            for p in &frozen.pairs {
                let pt = robot.point_on_link(k, p.link, &p.local);
                let n_v_obs = p.normal.dot(&p.obstacle_velocity);
                let d = p.d0 + p.normal.dot(&(pt - p.p0)) - n_v_obs * (t - t0);
                let jp = robot.point_jacobian(k, p.link, &pt);
                let d_dot_free = p.normal.dot(&(jp * &free.rates)) - n_v_obs;
                // The chain commands the link point's normal velocity: ż_c plus the
                // obstacle's own normal velocity.
                let z_rate = scene.avoidance.z_rate(d, d_dot_free) + n_v_obs;
                z_rates.push(z_rate);
                frozen.rows.push(CollisionRow {
                    link: p.link,
                    point: pt,
                    normal: p.normal,
                    z_rate,
                });
            }
            let policy = &scene.solver.policy;
            match frozen.system.as_mut() {
                Some(system) => system.solve_at(robot, k, &rates, &z_rates, policy)?.1,
                None => {
                    extended::rows_into(
                        robot,
                        k,
                        &scene.mask,
                        &rates,
                        &frozen.rows,
                        &mut frozen.a,
                        &mut frozen.b,
                    );
                    solver::solve_min_norm(&frozen.a, &frozen.b, policy)?
                }
            }
        }
    };
    let mut qdot = solution.rates.clone();
    // Velocity limits: scale the whole rate vector so the task direction is kept.
    let mut velocity_scale = None;
    for (i, joint) in robot.joints.iter().enumerate() {
        let s = joint.limits.velocity / qdot[i].abs();
        if s < 1.0 && velocity_scale.is_none_or(|(_, best)| s < best) {
            velocity_scale = Some((i, s));
        }
    }
    if let Some((_, s)) = velocity_scale {
        qdot *= s;
    }
    Ok(Evaluation {
        qdot,
        solution,
        z_rates,
        velocity_scale,
    })
}

fn status_name(s: &Status) -> &'static str {
    match s {
        Status::Regular => "regular",
        Status::Damped { .. } => "damped",
        Status::Singular => "singular",
    }
}

/// Runs `scene`, feeding every step to `observer`.
pub fn run(scene: &Scene, mut observer: Option<&mut dyn Observer>) -> Result<Summary, SimError> {
    let started = Instant::now();
    let robot = &scene.robot;
    let mut q = scene.q0.clone();
    let mut k = robot.workspace();
    let mut obstacles: Vec<Obstacle> = scene.obstacles.iter().map(|o| o.obstacle.clone()).collect();
    let mut proximities = Vec::new();
    let mut selected = Vec::new();
    let mut previous_active: Vec<(LinkId, usize)> = Vec::new();
    let mut at_limit = vec![false; robot.dof()];
    let mut was_regular = true;
    let redundancy = robot.dof().saturating_sub(scene.mask.count());
    let p6r_dims = p6r::detect(robot);
    let steps = (scene.duration / scene.dt).round() as usize;
    let mut summary = Summary {
        scene: scene.name.clone(),
        method: scene.solver.method,
        status: RunStatus::Completed,
        min_clearance: None,
        min_clearance_at: None,
        min_clearance_by_obstacle: Default::default(),
        max_position_error: 0.0,
        max_orientation_error: 0.0,
        final_position_error: 0.0,
        final_orientation_error: 0.0,
        min_abs_det: f64::MAX,
        min_sigma: f64::MAX,
        time_in_status: StatusTime::default(),
        steps: 0,
        steps_with_avoidance: 0,
        max_active_chains: 0,
        limit_events: 0,
        velocity_limited_steps: 0,
        wall_time: 0.0,
        expect: Vec::new(),
    };
    if let Some(o) = observer.as_deref_mut() {
        o.start(scene);
    }
    let position_only = !scene.mask.0[3..].iter().any(|&b| b);
    let mut stopped = false;
    for step in 0..=steps {
        let t = step as f64 * scene.dt;
        for (o, s) in obstacles.iter_mut().zip(&scene.obstacles) {
            o.pose = s.pose_at(t);
        }
        robot.update(&q, &mut k)?;
        geometry::proximities(
            robot,
            &k,
            &scene.geometry,
            &obstacles,
            scene.report_distance,
            &mut proximities,
        )?;
        let mut events = Vec::new();

        // Pair selection and the frozen chain data for this step.
        let avoiding = scene.solver.method != Method::Pseudoinverse;
        if avoiding {
            scene
                .avoidance
                .select(robot, &proximities, redundancy, &mut selected);
        } else {
            selected.clear();
        }
        let pairs: Vec<FrozenPair> = selected
            .iter()
            .map(|&i| {
                let p = proximities[i];
                let (link, local) = match scene.avoidance.attach {
                    crate::avoidance::Attachment::Fixed { link, point } => (link, point),
                    crate::avoidance::Attachment::Witness => (
                        p.link,
                        robot
                            .link_pose(&k, p.link)
                            .inverse_transform_point(&p.point_on_link.into())
                            .coords,
                    ),
                };
                let p0 = robot.point_on_link(&k, link, &local);
                FrozenPair {
                    link,
                    local,
                    normal: p.normal,
                    d0: p.distance,
                    p0,
                    obstacle_velocity: scene.obstacles[p.obstacle].point_velocity(t, &p.point_on_obstacle),
                }
            })
            .collect();
        let system = if scene.solver.method == Method::Annihilator
            && !pairs.is_empty()
            && !extended::supports(&scene.mask)
        {
            let chains = pairs
                .iter()
                .map(|p| CollisionChain {
                    link: p.link,
                    local_point: p.local,
                    frame: frame_from_normal(&nalgebra::Unit::new_normalize(p.normal)),
                })
                .collect();
            Some(RobotSystem::redundant(robot, scene.mask, chains)?)
        } else {
            None
        };
        let mut frozen = Frozen {
            pairs,
            system,
            rows: Vec::new(),
            a: DMatrix::zeros(0, 0),
            b: DVector::zeros(0),
        };
        let now_active: Vec<(LinkId, usize)> = selected
            .iter()
            .map(|&i| (proximities[i].link, proximities[i].obstacle))
            .collect();
        for &(l, o) in &now_active {
            if !previous_active.contains(&(l, o)) {
                let d = proximities
                    .iter()
                    .find(|p| p.link == l && p.obstacle == o)
                    .map(|p| p.distance)
                    .unwrap_or(0.0);
                events.push(Event::PairActivated {
                    link: robot.link(l).name.clone(),
                    obstacle: obstacles[o].name.clone(),
                    distance: d,
                });
            }
        }
        for &(l, o) in &previous_active {
            if !now_active.contains(&(l, o)) {
                events.push(Event::PairReleased {
                    link: robot.link(l).name.clone(),
                    obstacle: obstacles[o].name.clone(),
                });
            }
        }
        previous_active = now_active;

        // The rates at the start of the step (also the record's).
        // `evaluate` leaves `k` at the posture `q`.
        let first = evaluate(scene, &mut k, &mut frozen, t, t, &q)?;
        let sample = scene.trajectory.sample(t);
        let err = screw::pose_error(&robot.tip_pose(&k), &sample.pose);
        let position_error = screw::linear(&err).norm();
        let orientation_error = if position_only {
            0.0
        } else {
            screw::angular(&err).norm()
        };
        let status = first.solution.status;
        let regular = status == Status::Regular;
        if !regular && was_regular {
            let families = match (p6r_dims, frozen.pairs.first()) {
                (Some(d), Some(p)) if q.len() == 7 => {
                    let q7: [f64; 7] = std::array::from_fn(|i| q[i]);
                    let f = p6r::factors(&d, &q7, 0.0, 0.0);
                    let u_dot_y4 = p.normal.dot(&p6r::y4(&q7));
                    p6r::families(&p6r::Factors { u_dot_y4, ..f }, 0.05)
                }
                _ => Vec::new(),
            };
            events.push(Event::SingularityEntered {
                status: status_name(&status).to_string(),
                sigma_min: first.solution.monitor.sigma_min,
                families,
            });
        } else if regular && !was_regular {
            events.push(Event::SingularityLeft);
        }
        was_regular = regular;
        if let Some((i, scale)) = first.velocity_scale {
            summary.velocity_limited_steps += 1;
            events.push(Event::VelocityLimited {
                joint: robot.joints[i].name.clone(),
                scale,
            });
        }
        let active: Vec<ActivePair> = frozen
            .pairs
            .iter()
            .zip(selected.iter())
            .enumerate()
            .map(|(ci, (fp, &pi))| ActivePair {
                proximity: proximities[pi],
                attachment: fp.p0,
                z_rate: first.z_rates.get(ci).copied().unwrap_or(0.0),
            })
            .collect();
        let clearances = proximities.clone();
        for c in clearances.iter().filter(|c| robot.link(c.link).body > 0) {
            let by = summary
                .min_clearance_by_obstacle
                .entry(obstacles[c.obstacle].name.clone())
                .or_insert(f64::MAX);
            *by = by.min(c.distance);
            if summary.min_clearance.is_none_or(|m| c.distance < m) {
                summary.min_clearance = Some(c.distance);
                summary.min_clearance_at = Some(ClearanceAt {
                    link: robot.link(c.link).name.clone(),
                    obstacle: obstacles[c.obstacle].name.clone(),
                    t,
                });
            }
        }
        summary.max_position_error = summary.max_position_error.max(position_error);
        summary.max_orientation_error = summary.max_orientation_error.max(orientation_error);
        summary.final_position_error = position_error;
        summary.final_orientation_error = orientation_error;
        summary.min_abs_det = summary.min_abs_det.min(first.solution.monitor.det.abs());
        summary.min_sigma = summary.min_sigma.min(first.solution.monitor.sigma_min);
        summary.steps = step;
        if !active.is_empty() {
            summary.steps_with_avoidance += 1;
        }
        summary.max_active_chains = summary.max_active_chains.max(active.len());
        let last = step == steps;
        if status == Status::Singular && matches!(scene.solver.policy, Policy::Stop { .. }) {
            events.push(Event::Stopped);
            stopped = true;
        }
        if !last && !stopped {
            match status {
                Status::Regular => summary.time_in_status.regular += scene.dt,
                Status::Damped { .. } => summary.time_in_status.damped += scene.dt,
                Status::Singular => summary.time_in_status.singular += scene.dt,
            }
        }

        // Integrate (the first stage is reused for Euler).
        let mut q_next = q.clone();
        if !last && !stopped {
            let mut first_rates = Some(first.qdot.clone());
            integrate::step(
                scene.solver.integrator,
                t,
                scene.dt,
                &mut q_next,
                |ts, qs, out| {
                    let r = match first_rates.take() {
                        Some(r) if ts == t => r,
                        _ => evaluate(scene, &mut k, &mut frozen, ts, t, qs)?.qdot,
                    };
                    out.copy_from_slice(r.as_slice());
                    Ok::<(), SimError>(())
                },
            )?;
            // Position limits: held, and reported when a joint first reaches one.
            let hits = robot.clamp_to_limits(&mut q_next);
            for (i, held) in at_limit.iter_mut().enumerate() {
                let hit = hits.iter().any(|j| j.0 == i);
                if hit && !*held {
                    summary.limit_events += 1;
                    events.push(Event::LimitReached {
                        joint: robot.joints[i].name.clone(),
                        value: q_next[i],
                    });
                }
                *held = hit;
            }
        }

        robot.update(&q, &mut k)?;
        let record = StepRecord {
            step,
            t,
            q: q.clone(),
            qdot: first.qdot.iter().copied().collect(),
            clearances,
            active,
            monitor: first.solution.monitor,
            status,
            position_error,
            orientation_error,
            target: sample.pose,
            events,
        };
        if let Some(o) = observer.as_deref_mut() {
            o.step(scene, &k, &obstacles, &record);
        }
        if stopped {
            summary.status = RunStatus::SingularStop;
            break;
        }
        q = q_next;
    }
    if !stopped {
        summary.status = if summary.final_position_error <= scene.position_tolerance
            && summary.final_orientation_error <= scene.orientation_tolerance
        {
            RunStatus::Completed
        } else {
            RunStatus::TargetUnreachable
        };
    }
    summary.wall_time = started.elapsed().as_secs_f64();
    summary.expect = judge(scene, &summary);
    Ok(summary)
}
