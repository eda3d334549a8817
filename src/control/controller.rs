//! The controller: one allocation-free call per control tick (DESIGN §3) that turns the
//! measured posture, the task target and the obstacles of that instant into joint rates.
//!
//! ```text
//! step(t, q, target, obstacles):
//!   kinematics   FK once at q
//!   world        signed distances of every (link, obstacle) pair within the report distance
//!   selection    pairs that get a 3P3R collision chain (DESIGN §4), up to the redundancy
//!   law          ż_c per chain from the free motion (Eq. 22 with z_c primary)
//!   solve        K N_sa q̇ = −K N_p q̇_p (Eq. 18), det and σ_min, policy damp / stop
//!   command      q̇ (borrowed), status, monitor, the step's report
//! ```
//!
//! [`Controller::stage`] evaluates the rates at another posture and time with the chains of
//! the last step frozen (their normals, attachments and distances extrapolated along the
//! normal), for the intermediate stages of an integrator.
//!
//! Every buffer is allocated in [`Controller::new`]; a tick allocates nothing (tested with a
//! counting allocator) as long as the obstacles passed fit the capacity reserved with
//! [`Controller::reserve_obstacles`] (64 by default).

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::control::avoidance::{Avoidance, Selection};
use crate::control::extended::{self as rows, TaskRows};
use crate::control::kernel::{Kernel, MAX_DOF, Solved};
use crate::control::task::{Target, task_rates_from_error};
use crate::davies::p6r::{self, Families};
use crate::davies::solver::{Monitor, Policy, Status};
use crate::davies::virtual_chain::TaskMask;
use crate::kinematics::{JointId, Kinematics, KinematicsError, LinkId, Robot};
use crate::spatial::screw;
use crate::world::{Distances, GeometryError, Obstacle, Pair, RobotGeometry};

/// The authority below which a pair gets no collision chain (DESIGN §4: none below about
/// 0.05): relative, so scale-free.
pub const MIN_AUTHORITY: f64 = 0.05;

/// Which redundancy resolution the controller runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// The seed's method: collision chains through the annihilator (Eq. 18).
    #[default]
    Annihilator,
    /// Minimum-norm task solution, no avoidance (baseline).
    Pseudoinverse,
    /// Minimum norm plus the null-space projection of the clearance gradient (baseline).
    GradientProjection,
}

/// Everything the controller is tuned by (serde; absent keys take [`Params::default`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Params {
    /// Commanded task components: the full pose or the position of the tip.
    pub mask: TaskMask,
    /// Pose feedback gain (1/s).
    pub gain: f64,
    /// Redundancy resolution.
    pub method: Method,
    /// Policy near singular postures.
    pub policy: Policy,
    /// Gain of the clearance gradient (`gradient_projection` only).
    pub gradient_gain: f64,
    /// Pair selection, the `ż_c` law and the report distance.
    pub avoidance: Avoidance,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            mask: TaskMask::POSE,
            gain: 10.0,
            method: Method::Annihilator,
            policy: Policy::default(),
            gradient_gain: 1.0,
            avoidance: Avoidance::default(),
        }
    }
}

/// Why the controller cannot be built or cannot tick.
#[derive(Debug, Error)]
pub enum ControlError {
    /// The posture has the wrong length or a non-finite entry.
    #[error(transparent)]
    Kinematics(#[from] KinematicsError),
    /// A distance query failed.
    #[error(transparent)]
    Geometry(#[from] GeometryError),
    /// A parameter that cannot be used.
    #[error("controller parameter `{key}`: {reason}")]
    BadParameter {
        /// The parameter.
        key: &'static str,
        /// Why.
        reason: String,
    },
    /// The target or a commanded rate is NaN or infinite.
    #[error("the {0} is not finite")]
    NonFinite(&'static str),
}

/// A pair that holds a collision chain this step: the chain's attachment, its normal (the
/// direction of `z_c`) and what is frozen for the integrator's stages.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Chain {
    /// Index of the measured pair in [`Report::pairs`].
    pub pair: usize,
    /// The link carrying the attachment.
    pub link: LinkId,
    /// The attachment in the link frame.
    pub local: Vector3<f64>,
    /// The attachment in the base frame at the step's posture.
    pub attachment: Vector3<f64>,
    /// Unit normal from the obstacle to the link.
    pub normal: Vector3<f64>,
    /// Signed distance at the step (m).
    pub distance: f64,
    /// The obstacle's own velocity along the normal at its witness point (m/s).
    pub obstacle_rate: f64,
    /// Commanded rate of the attachment along the normal at the step (m/s): `ż_c` plus the
    /// obstacle's normal velocity.
    pub z_rate: f64,
    /// The chain's authority in `[0, 1]` under [`Selection::Authority`]: the share of its row
    /// that self-motion can move (not spanned by the task rows and the chains chosen before
    /// it); `None` when not measured (nearest-first selection, or singular task rows).
    pub authority: Option<f64>,
}

/// Something worth a line in the log; links, joints and obstacles by id (the obstacle as
/// its index in the slice given to the step).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum Event {
    /// A pair got a collision chain.
    PairActivated {
        /// The link.
        link: LinkId,
        /// The obstacle.
        obstacle: usize,
        /// Its distance (m).
        distance: f64,
    },
    /// A pair lost its collision chain.
    PairReleased {
        /// The link.
        link: LinkId,
        /// The obstacle.
        obstacle: usize,
    },
    /// Joint rates were scaled down to respect a velocity limit.
    VelocityLimited {
        /// The binding joint.
        joint: JointId,
        /// The scale applied (< 1).
        scale: f64,
    },
    /// The solver left the regular regime (damped or singular).
    SingularityEntered {
        /// Damped or singular.
        status: Status,
        /// σ_min at that step.
        sigma_min: f64,
        /// For the P6R: the singular families whose factor is small.
        families: Families,
    },
    /// The solver is regular again.
    SingularityLeft,
    /// A joint reached a position limit and was held there (reported by the integrator).
    LimitReached {
        /// The joint.
        joint: JointId,
        /// The limit value.
        value: f64,
    },
    /// The `stop` policy ended the run (reported by the loop).
    Stopped,
}

impl Event {
    /// One line naming the links, joints and obstacles (`obstacles`: those given to the step).
    pub fn describe(&self, robot: &Robot, obstacles: &[Obstacle]) -> String {
        let link = |l: &LinkId| robot.links.get(l.0).map_or("?", |l| l.name.as_str());
        let joint = |j: &JointId| robot.joints.get(j.0).map_or("?", |j| j.name.as_str());
        let obstacle = |o: &usize| obstacles.get(*o).map_or("?", |o| o.name.as_str());
        match self {
            Event::PairActivated {
                link: l,
                obstacle: o,
                distance,
            } => format!("pair activated: {} ↔ {} at {distance:.4} m", link(l), obstacle(o)),
            Event::PairReleased { link: l, obstacle: o } => {
                format!("pair released: {} ↔ {}", link(l), obstacle(o))
            }
            Event::LimitReached { joint: j, value } => {
                format!("limit reached: {} held at {value:.4}", joint(j))
            }
            Event::VelocityLimited { joint: j, scale } => {
                format!("velocity limit: {} binds, rates scaled by {scale:.3}", joint(j))
            }
            Event::SingularityEntered {
                status,
                sigma_min,
                families,
            } => {
                let name = match status {
                    Status::Regular => "regular",
                    Status::Damped { .. } => "damped",
                    Status::Singular => "singular",
                };
                let list: Vec<_> = families.iter().collect();
                format!("singular family entered ({name}): σ_min = {sigma_min:.3e}, families {list:?}")
            }
            Event::SingularityLeft => "singularity left: solver regular again".to_string(),
            Event::Stopped => "stop: singular posture, run halted".to_string(),
        }
    }
}

/// What one tick measured and decided, for observers (borrowed from the controller).
#[derive(Clone, Debug, Default)]
pub struct Report {
    /// Every (link, obstacle) pair within the report distance, nearest collider of the link.
    pub pairs: Vec<Pair>,
    /// The pairs holding a collision chain.
    pub chains: Vec<Chain>,
    /// Events of this tick.
    pub events: Vec<Event>,
    /// End-effector position error (m).
    pub position_error: f64,
    /// End-effector orientation error (rad; 0 for position-only tasks).
    pub orientation_error: f64,
    /// The joint whose velocity limit scaled the rates, and the scale.
    pub velocity_scale: Option<(JointId, f64)>,
}

/// The result of a tick.
#[derive(Debug)]
pub struct Command<'a> {
    /// Joint rates, chain order (velocity limits applied).
    pub qdot: &'a [f64],
    /// How the solve went.
    pub status: Status,
    /// The singularity monitor of the solved system.
    pub monitor: Monitor,
    /// What the tick measured.
    pub report: &'a Report,
}

/// The rates of one evaluation.
struct Evaluated {
    solved: Solved,
    /// The pose error `[ω; v]` at the evaluated posture.
    error: screw::Screw,
    velocity_scale: Option<(usize, f64)>,
}

/// The controller (see the module docs).
#[derive(Debug)]
pub struct Controller {
    robot: Robot,
    shapes: RobotGeometry,
    params: Params,
    redundancy: usize,
    p6r: Option<p6r::Dims>,
    /// The fixed attachment, resolved (None: the witness point).
    attach: Option<(LinkId, Vector3<f64>)>,
    /// FK at the step's posture (kept for observers) and at the stages.
    data: Kinematics,
    stage_data: Kinematics,
    distances: Distances,
    free: Kernel,
    full: Kernel,
    qdot: Vec<f64>,
    gradient: Vec<f64>,
    report: Report,
    previous: Vec<(LinkId, usize)>,
    per_obstacle: Vec<(usize, usize)>,
    selected: Vec<usize>,
    /// Authority of each selected pair, and the unit null-space parts of their rows.
    authority: Vec<Option<f64>>,
    basis: Vec<f64>,
    was_regular: bool,
    step_time: f64,
    monitor: Monitor,
    status: Status,
}

impl Controller {
    /// Builds the controller and every buffer it will use.
    pub fn new(robot: Robot, shapes: RobotGeometry, params: Params) -> Result<Self, ControlError> {
        let n = robot.dof();
        if n > MAX_DOF {
            return Err(ControlError::BadParameter {
                key: "robot",
                reason: format!("{n} moving joints; the controller handles up to {MAX_DOF}"),
            });
        }
        if !rows::supports(&params.mask) {
            return Err(ControlError::BadParameter {
                key: "mask",
                reason: "the controller tracks the full pose or the position of the tip (other masks: davies::RobotSystem)".into(),
            });
        }
        if params.mask.count() > n {
            return Err(ControlError::BadParameter {
                key: "mask",
                reason: format!(
                    "the task needs {} joints but the robot has {n}",
                    params.mask.count()
                ),
            });
        }
        if let Err((key, reason)) = params.avoidance.validate() {
            return Err(ControlError::BadParameter { key, reason });
        }
        let attach =
            params
                .avoidance
                .attach
                .resolve(&robot)
                .map_err(|reason| ControlError::BadParameter {
                    key: "avoidance.attach.link",
                    reason,
                })?;
        let links = robot.links.len();
        let data = robot.workspace();
        let mut c = Controller {
            redundancy: n - params.mask.count(),
            p6r: p6r::detect(&robot),
            attach,
            stage_data: data.clone(),
            data,
            distances: Distances::new(&shapes, 64),
            free: Kernel::new(n),
            full: Kernel::new(n),
            qdot: vec![0.0; n],
            gradient: vec![0.0; n],
            report: Report::default(),
            previous: Vec::with_capacity(n),
            per_obstacle: Vec::with_capacity(n),
            selected: Vec::new(),
            authority: Vec::with_capacity(n + 1),
            basis: vec![0.0; (n + 1) * n],
            was_regular: true,
            step_time: 0.0,
            monitor: Monitor {
                det: 1.0,
                sigma_min: f64::MAX,
                sigma_max: 0.0,
                condition: 1.0,
                exact: true,
            },
            status: Status::Regular,
            robot,
            shapes,
            params,
        };
        c.report.chains.reserve(n);
        c.report.events.reserve(4 * n + 8);
        c.reserve_obstacles(64.max(links));
        Ok(c)
    }

    /// Reserves room for `count` obstacles, so that ticks with up to that many allocate
    /// nothing.
    pub fn reserve_obstacles(&mut self, count: usize) {
        let links = self.robot.links.len();
        let pairs = count * links;
        self.report
            .pairs
            .reserve(pairs.saturating_sub(self.report.pairs.len()));
        self.selected.reserve(pairs.saturating_sub(self.selected.len()));
        self.per_obstacle
            .reserve(count.saturating_sub(self.per_obstacle.len()));
        self.distances.reserve(count);
    }

    /// The robot.
    pub fn robot(&self) -> &Robot {
        &self.robot
    }

    /// The robot's collision shapes.
    pub fn shapes(&self) -> &RobotGeometry {
        &self.shapes
    }

    /// The parameters.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// The kinematics at the last step's posture.
    pub fn kinematics(&self) -> &Kinematics {
        &self.data
    }

    /// The last step's report.
    pub fn report(&self) -> &Report {
        &self.report
    }

    /// The degrees of freedom the task leaves free.
    pub fn redundancy(&self) -> usize {
        self.redundancy
    }

    /// One control tick at time `t` (s) and measured posture `q` (chain order), toward
    /// `target`, among `obstacles` (their current poses and twists).
    ///
    /// ```
    /// use assur::{Controller, Params};
    /// use assur::world::{MeshMode, Obstacle, Geometry, RobotGeometry};
    /// use assur::control::task::Target;
    ///
    /// let robot = assur::io::urdf::load(concat!(env!("CARGO_MANIFEST_DIR"), "/urdf/p6r.urdf"), &Default::default())?;
    /// let shapes = RobotGeometry::new(&robot, MeshMode::ConvexHull)?;
    /// let mut controller = Controller::new(robot, shapes, Params::default())?;
    /// let q = [0.0, 0.3, 1.2, -0.9, 0.4, 0.8, 0.0];
    /// let start = controller.robot().tip_pose(&controller.robot().forward(&q)?);
    /// let ball = Obstacle::new("ball", Geometry::Sphere { radius: 0.1 }, start)?;
    /// // Hold the tip where it is, with a ball sitting on it.
    /// let target = Target { pose: start, rates: [0.0; 6] };
    /// let command = controller.step(0.0, &q, &target, std::slice::from_ref(&ball))?;
    /// assert_eq!(command.qdot.len(), 7);
    /// assert!(command.qdot.iter().all(|v| v.is_finite()));
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn step(
        &mut self,
        t: f64,
        q: &[f64],
        target: &Target,
        obstacles: &[Obstacle],
    ) -> Result<Command<'_>, ControlError> {
        check_target(target)?;
        self.robot.update(q, &mut self.data)?;
        self.step_time = t;
        self.report.events.clear();
        self.distances.measure(
            &self.robot,
            &self.data,
            &self.shapes,
            obstacles,
            self.params.avoidance.report_distance,
            &mut self.report.pairs,
        )?;
        self.select_chains(obstacles);
        let ev = evaluate(
            &self.robot,
            &self.params,
            &self.data,
            &mut self.report.chains,
            t,
            t,
            target,
            &mut self.free,
            &mut self.full,
            &mut self.gradient,
            &mut self.qdot,
            true,
        )?;
        self.finish_step(ev);
        Ok(Command {
            qdot: &self.qdot,
            status: self.status,
            monitor: self.monitor,
            report: &self.report,
        })
    }

    /// The rates at time `t` and posture `q` with the chains of the last [`Controller::step`]
    /// frozen, written into `out` (for an integrator's intermediate stages).
    pub fn stage(&mut self, t: f64, q: &[f64], target: &Target, out: &mut [f64]) -> Result<(), ControlError> {
        check_target(target)?;
        self.robot.check_vector("out", out)?;
        self.robot.update(q, &mut self.stage_data)?;
        evaluate(
            &self.robot,
            &self.params,
            &self.stage_data,
            &mut self.report.chains,
            t,
            self.step_time,
            target,
            &mut self.free,
            &mut self.full,
            &mut self.gradient,
            out,
            false,
        )?;
        Ok(())
    }

    /// Pair selection (DESIGN §4 as of this version: nearest first, a capped number per
    /// obstacle, up to the redundancy), the chains' frozen data and the activation events.
    fn select_chains(&mut self, obstacles: &[Obstacle]) {
        let report = &mut self.report;
        report.chains.clear();
        self.authority.clear();
        match self.params.method {
            Method::Pseudoinverse => self.selected.clear(),
            Method::GradientProjection | Method::Annihilator
                if self.params.avoidance.selection == Selection::Nearest =>
            {
                self.params.avoidance.select(
                    &self.robot,
                    self.attach.map(|(l, _)| l),
                    &report.pairs,
                    self.redundancy,
                    &mut self.per_obstacle,
                    &mut self.selected,
                    |_| true,
                )
            }
            Method::GradientProjection | Method::Annihilator => {
                // Authority: the part of a pair's row nᵀJ_p that neither the task rows nor the
                // rows already chosen span, relative to the row's norm (DESIGN §4). A pair
                // without it gets no chain: its distance is fixed by the task, and its row
                // would make K N_sa singular.
                let (robot, data, attach) = (&self.robot, &self.data, self.attach);
                let (free, basis, authority) = (&mut self.free, &mut self.basis, &mut self.authority);
                let mask = self.params.mask;
                let mut factored = None;
                let pairs = &report.pairs;
                self.params.avoidance.select(
                    robot,
                    attach.map(|(l, _)| l),
                    pairs,
                    self.redundancy,
                    &mut self.per_obstacle,
                    &mut self.selected,
                    |i| {
                        let ok = *factored.get_or_insert_with(|| {
                            free.reset(mask.count());
                            rows::task_rows(robot, data, &mask, TaskRows::PointVelocity, &[0.0; 6], free);
                            free.factor()
                        });
                        let p = &pairs[i];
                        let point = match attach {
                            Some((link, local)) => robot.point_on_link(data, link, &local),
                            None => p.point_on_link,
                        };
                        let n = robot.dof();
                        let row = &mut basis[authority.len() * n..(authority.len() + 1) * n];
                        rows::normal_row(robot, data, p.link, &point, &p.normal, row);
                        let norm = row.iter().map(|v| v * v).sum::<f64>().sqrt();
                        if !ok {
                            // Task rows singular: no null space to measure in; nearest first.
                            authority.push(None);
                            return true;
                        }
                        free.project_out_row_space(row);
                        let (done, row) = basis.split_at_mut(authority.len() * n);
                        let row = &mut row[..n];
                        for b in done.chunks_exact(n) {
                            let d: f64 = b.iter().zip(row.iter()).map(|(x, y)| x * y).sum();
                            row.iter_mut().zip(b).for_each(|(r, x)| *r -= d * x);
                        }
                        let left = row.iter().map(|v| v * v).sum::<f64>().sqrt();
                        let a = if norm > 0.0 { left / norm } else { 0.0 };
                        if a < MIN_AUTHORITY {
                            return false;
                        }
                        row.iter_mut().for_each(|v| *v /= left);
                        authority.push(Some(a));
                        true
                    },
                );
            }
        }
        for (ci, &i) in self.selected.iter().enumerate() {
            let p = report.pairs[i];
            let (link, local) = match self.attach {
                Some(fixed) => fixed,
                None => (
                    p.link,
                    self.robot
                        .link_pose(&self.data, p.link)
                        .inverse_transform_point(&p.point_on_link.into())
                        .coords,
                ),
            };
            let attachment = self.robot.point_on_link(&self.data, link, &local);
            let obstacle_rate = p
                .normal
                .dot(&obstacles[p.obstacle].point_velocity(&p.point_on_obstacle));
            report.chains.push(Chain {
                pair: i,
                link,
                local,
                attachment,
                normal: p.normal,
                distance: p.distance,
                obstacle_rate,
                z_rate: 0.0,
                authority: self.authority.get(ci).copied().flatten(),
            });
        }
        for c in &report.chains {
            let p = &report.pairs[c.pair];
            if !self.previous.contains(&(p.link, p.obstacle)) {
                report.events.push(Event::PairActivated {
                    link: p.link,
                    obstacle: p.obstacle,
                    distance: p.distance,
                });
            }
        }
        for &(link, obstacle) in &self.previous {
            let still = report.chains.iter().any(|c| {
                let p = &report.pairs[c.pair];
                (p.link, p.obstacle) == (link, obstacle)
            });
            if !still {
                report.events.push(Event::PairReleased { link, obstacle });
            }
        }
        self.previous.clear();
        for c in &report.chains {
            let p = &report.pairs[c.pair];
            self.previous.push((p.link, p.obstacle));
        }
    }

    /// Tracking errors, the singularity events and the velocity-limit event of the step.
    fn finish_step(&mut self, ev: Evaluated) {
        let err = ev.error;
        self.report.position_error = screw::linear(&err).norm();
        self.report.orientation_error = if self.params.mask == TaskMask::POSITION {
            0.0
        } else {
            screw::angular(&err).norm()
        };
        self.status = ev.solved.status;
        self.monitor = ev.solved.monitor;
        let regular = self.status == Status::Regular;
        if !regular && self.was_regular {
            let families = match (self.p6r, self.report.chains.first()) {
                (Some(d), Some(c)) => {
                    let q7: [f64; 7] = std::array::from_fn(|i| self.data.q[i]);
                    let f = p6r::factors(&d, &q7, 0.0, 0.0);
                    let u_dot_y4 = c.normal.dot(&p6r::y4(&q7));
                    p6r::families(&p6r::Factors { u_dot_y4, ..f }, 0.05)
                }
                _ => Families::default(),
            };
            self.report.events.push(Event::SingularityEntered {
                status: self.status,
                sigma_min: self.monitor.sigma_min,
                families,
            });
        } else if regular && !self.was_regular {
            self.report.events.push(Event::SingularityLeft);
        }
        self.was_regular = regular;
        self.report.velocity_scale = ev.velocity_scale.map(|(i, s)| (JointId(i), s));
        if let Some((joint, scale)) = self.report.velocity_scale {
            self.report.events.push(Event::VelocityLimited { joint, scale });
        }
    }
}

fn check_target(target: &Target) -> Result<(), ControlError> {
    let p = &target.pose;
    if p.translation
        .vector
        .iter()
        .chain(p.rotation.matrix().iter())
        .any(|v| !v.is_finite())
    {
        return Err(ControlError::NonFinite("target pose"));
    }
    if target.rates.iter().any(|v| !v.is_finite()) {
        return Err(ControlError::NonFinite("target rates"));
    }
    Ok(())
}

/// The rates at the posture held in `k` and time `t`, the chains frozen at time `t0`,
/// written into `out` with velocity limits applied. `at_step` records the chains' `ż_c`.
#[allow(clippy::too_many_arguments)]
fn evaluate(
    robot: &Robot,
    params: &Params,
    k: &Kinematics,
    chains: &mut [Chain],
    t: f64,
    t0: f64,
    target: &Target,
    free: &mut Kernel,
    full: &mut Kernel,
    gradient: &mut [f64],
    out: &mut [f64],
    at_step: bool,
) -> Result<Evaluated, ControlError> {
    let error = screw::pose_error(&robot.tip_pose(k), &target.pose);
    let rates = task_rates_from_error(target, &error, params.gain);
    free.reset(params.mask.count());
    rows::task_rows(robot, k, &params.mask, TaskRows::PointVelocity, &rates, free);
    // The monitor is computed for the system that decides the step's rates, at the step only.
    let free_reported = at_step && (params.method != Method::Annihilator || chains.is_empty());
    let solve = |kernel: &mut Kernel, report: bool| {
        if report {
            kernel.solve(&params.policy)
        } else {
            kernel.solve_rates(&params.policy)
        }
    };
    let solved_free = solve(free, free_reported).map_err(|_| ControlError::NonFinite("task rows"))?;
    let solved = match params.method {
        Method::Pseudoinverse => {
            out.copy_from_slice(free.x());
            solved_free
        }
        Method::GradientProjection => {
            out.copy_from_slice(free.x());
            if let Some(c) = chains.first() {
                let a = &params.avoidance;
                let pt = robot.point_on_link(k, c.link, &c.local);
                let d = c.distance + c.normal.dot(&(pt - c.attachment)) - c.obstacle_rate * (t - t0);
                let activation =
                    ((a.influence_distance - d) / (a.influence_distance - a.safety_distance)).max(0.0);
                rows::normal_row(robot, k, c.link, &pt, &c.normal, gradient);
                if free.project_out_row_space(gradient) {
                    let g = params.gradient_gain * activation;
                    out.iter_mut()
                        .zip(gradient.iter())
                        .for_each(|(o, gi)| *o += gi * g);
                }
            }
            solved_free
        }
        Method::Annihilator if chains.is_empty() => {
            out.copy_from_slice(free.x());
            solved_free
        }
        Method::Annihilator => {
            let task_rows = params.mask.count();
            full.reset(task_rows + chains.len());
            rows::task_rows(robot, k, &params.mask, TaskRows::Screw, &rates, full);
            for (ci, c) in chains.iter_mut().enumerate() {
                let pt = robot.point_on_link(k, c.link, &c.local);
                let d = c.distance + c.normal.dot(&(pt - c.attachment)) - c.obstacle_rate * (t - t0);
                let r = task_rows + ci;
                rows::normal_row(robot, k, c.link, &pt, &c.normal, full.row_mut(r));
                let d_dot_free: f64 =
                    full.row(r).iter().zip(free.x()).map(|(a, b)| a * b).sum::<f64>() - c.obstacle_rate;
                // The chain commands the attachment's normal velocity: ż_c plus the obstacle's
                // own normal velocity.
                let z_rate = params.avoidance.z_rate(d, d_dot_free) + c.obstacle_rate;
                full.rhs_mut()[r] = z_rate;
                if at_step {
                    c.z_rate = z_rate;
                }
            }
            let solved = solve(full, at_step).map_err(|_| ControlError::NonFinite("chain rows"))?;
            out.copy_from_slice(full.x());
            solved
        }
    };
    // Velocity limits: scale the whole rate vector so the task direction is kept.
    let mut velocity_scale = None;
    for (i, joint) in robot.joints.iter().enumerate() {
        let s = joint.limits.velocity / out[i].abs();
        if s < 1.0 && velocity_scale.is_none_or(|(_, best)| s < best) {
            velocity_scale = Some((i, s));
        }
    }
    if let Some((_, s)) = velocity_scale {
        out.iter_mut().for_each(|v| *v *= s);
    }
    Ok(Evaluated {
        solved,
        error,
        velocity_scale,
    })
}
