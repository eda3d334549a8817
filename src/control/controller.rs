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
//!   guards       every other pair within reach and every position limit as an inequality;
//!                when one binds, the prioritised solve (control::priority): self-motion
//!                first, else the task yields
//!   command      q̇ (borrowed), status, regime, monitor, the step's report
//! ```
//!
//! [`Controller::stage`] evaluates the rates at another posture and time with the chains of
//! the last step frozen (their normals, attachments and distances extrapolated along the
//! normal), for the intermediate stages of an integrator. A stage whose one chain makes
//! K N_sa square takes the free motion out of K N_sa's own factor (its null vector) instead of
//! a second factorisation, when the task rows are provably regular (`deferred_chain`); so does
//! a step, from the factor of the last step's chain, which selection nearly always keeps
//! (`Controller::free_motion`).
//!
//! Every buffer is allocated in [`Controller::new`]; a tick allocates nothing (tested with a
//! counting allocator) as long as the obstacles passed fit the capacity reserved with
//! [`Controller::reserve_obstacles`] (64 by default).

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::control::avoidance::{self, Avoidance, Selection};
use crate::control::extended::{self as rows, TaskRows};
use crate::control::kernel::{Kernel, MAX_DOF, Solved};
use crate::control::priority::{self, Outcome, Prioritised};
pub use crate::control::report::{Chain, Contact, Event, Guard, Regime, Report, SelfGuard};
use crate::control::self_collision::{self, SelfCollision};
use crate::control::task::{Target, task_rates_from_error};
use crate::davies::p6r::{self, Families};
use crate::davies::solver::{Monitor, Policy, SEED_CHAIN_LENGTH, SigmaScale, Status};
use crate::davies::virtual_chain::TaskMask;
use crate::kinematics::{JointId, Kinematics, KinematicsError, LinkId, Robot};
use crate::spatial::screw;
use crate::world::{Distances, GeometryError, Obstacle, Pair, RobotGeometry};

/// The authority below which a pair gets no collision chain (DESIGN §4: none below about
/// 0.05): relative, so scale-free.
pub const MIN_AUTHORITY: f64 = 0.05;

/// A guarded pair closer than `d_s + WITNESS_BAND (d_i − d_s)` has every witness point of its
/// contact manifold guarded, not only the nearest.
const WITNESS_BAND: f64 = 0.25;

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
    /// How the policy's threshold is read: relative to the robot's size (the default) or
    /// absolute. [`Controller::params`] returns the policy with the threshold resolved.
    pub sigma_scale: SigmaScale,
    /// Gain of the clearance gradient (`gradient_projection` only).
    pub gradient_gain: f64,
    /// Pair selection, the `ż_c` law and the report distance.
    pub avoidance: Avoidance,
    /// Gain (1/s) of the secondary objective toward the rest posture (the first posture
    /// stepped, or [`Controller::set_rest`]): `k (q_rest − q)` in what the task and the chains
    /// leave free, never disturbing them. The annihilator method only; 0 switches it off.
    pub rest_gain: f64,
    /// Whether the step's monitor also estimates σ_max and the condition number (det and
    /// σ_min, which the policy reads, always): off by default, since nothing the step decides
    /// reads them and σ_max's iteration costs about 5 % of a tick (see
    /// [`Kernel::set_condition`]).
    pub condition: bool,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            mask: TaskMask::POSE,
            gain: 10.0,
            method: Method::Annihilator,
            policy: Policy::default(),
            sigma_scale: SigmaScale::default(),
            gradient_gain: 1.0,
            avoidance: Avoidance::default(),
            rest_gain: 1.0,
            condition: false,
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

/// The result of a tick.
#[derive(Debug)]
pub struct Command<'a> {
    /// Joint rates, chain order (velocity limits applied).
    pub qdot: &'a [f64],
    /// How the solve went.
    pub status: Status,
    /// Which regime the step is in: tracking, avoiding, task relaxed, damped, collision.
    pub regime: Regime,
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
    /// How the prioritised solve went (`Exact` when nothing bound).
    outcome: Outcome,
    /// The task rates' norm, for the relaxation test.
    rates_norm: f64,
    /// Position-limit guards that bind.
    limits_binding: usize,
}

/// The solver buffers of one evaluation.
#[derive(Debug)]
struct Solvers {
    free: Kernel,
    full: Kernel,
    prio: Prioritised,
    gradient: Vec<f64>,
    /// The joints' velocity limits.
    velocity_limits: Vec<f64>,
    /// The rest objective's rates `k (q_rest − q)` at the posture solved (zero when off).
    bias: Vec<f64>,
    /// The slowest finite velocity limit (at most 10 rad/s) over the chain's length: a guard
    /// asks a pair to be pushed back out at most at this times |row|² (see `guard`).
    restore_rate: f64,
    /// Whether `free` holds the task rows at the posture evaluated (a deferred stage writes
    /// them only when it needs them), and whether the last evaluation was deferred.
    free_written: bool,
    deferred: bool,
    /// Each chain's distance at the posture evaluated (for the guards' check).
    chain_distance: Vec<f64>,
    /// The links' twists under some rates, by body (`n + 1`: see `extended::body_twists`).
    twists: Vec<[f64; 6]>,
    /// The free motion at the step, the one selection reads (from `free`, or from `full`'s
    /// factor: see `Controller::free_motion`).
    free_x: Vec<f64>,
    /// `w = A⁻¹ e_c` of the one-chain system factored in `full`: it spans the task's null
    /// space (see `deferred_chain`).
    null: Vec<f64>,
    /// The task's unit null vector for the prioritised solve (see `task_null`).
    unit_null: Vec<f64>,
    /// The pair whose one-chain system the step factored in `full` to take the free motion
    /// from, that solve and the chain's distance (`None` when the free motion came from
    /// `free`, or `full` was factored since).
    speculated: Option<(usize, Solved, f64)>,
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
    /// FK at the step's posture (kept for observers, with every link's pose: the distances
    /// read them all) and at the stages (without: a stage reads only the few links of its
    /// chains and guards, computed when read).
    data: Kinematics,
    stage_data: Kinematics,
    distances: Distances,
    /// The other witness points of a guarded pair.
    witnesses: Vec<Pair>,
    /// The self-collision pairs and their temporal coherence.
    self_collision: SelfCollision,
    /// Self pairs (candidate indices) inside at the last step, and now.
    self_inside: Vec<usize>,
    self_inside_now: Vec<usize>,
    solvers: Solvers,
    qdot: Vec<f64>,
    /// The rest posture of the secondary objective, once set (else the next posture stepped).
    rest: Vec<f64>,
    rest_set: bool,
    report: Report,
    previous: Vec<(LinkId, usize)>,
    /// Pairs below the safety distance at the last step, and whether inside.
    below: Vec<(LinkId, usize, bool)>,
    below_now: Vec<(LinkId, usize, bool)>,
    per_obstacle: Vec<(usize, usize)>,
    /// How urgently each pair needs a chain (infinite: not a candidate).
    urgency: Vec<f64>,
    selected: Vec<usize>,
    /// Authority of each selected pair, and the unit null-space parts of their rows.
    authority: Vec<Option<f64>>,
    basis: Vec<f64>,
    was_regular: bool,
    was_relaxed: bool,
    step_time: f64,
    monitor: Monitor,
    status: Status,
    regime: Regime,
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
        for (key, v) in [
            ("gain", params.gain),
            ("gradient_gain", params.gradient_gain),
            ("rest_gain", params.rest_gain),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(ControlError::BadParameter {
                    key,
                    reason: format!("{v} must be finite and ≥ 0"),
                });
            }
        }
        // Scale-free thresholds (DESIGN §4): the policy's threshold follows the arm's size.
        let mut params = params;
        if params.sigma_scale == SigmaScale::Robot {
            let factor = self_collision::chain_length(&robot) / SEED_CHAIN_LENGTH;
            params.policy = params.policy.scaled(factor);
            params.sigma_scale = SigmaScale::Absolute;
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
        let data = robot.workspace_with_link_poses();
        let mut c = Controller {
            redundancy: n - params.mask.count(),
            p6r: p6r::detect(&robot),
            attach,
            stage_data: robot.workspace(),
            data,
            distances: Distances::new(&shapes, 64),
            witnesses: Vec::with_capacity(16),
            self_collision: SelfCollision::new(&robot, &shapes, &params.avoidance)?,
            self_inside: Vec::new(),
            self_inside_now: Vec::new(),
            solvers: Solvers {
                free: Kernel::new(n),
                full: Kernel::new(n),
                prio: Prioritised::new(n, 5 * n),
                gradient: vec![0.0; n],
                velocity_limits: robot.joints.iter().map(|j| j.limits.velocity).collect(),
                bias: vec![0.0; n],
                restore_rate: robot
                    .joints
                    .iter()
                    .map(|j| j.limits.velocity)
                    .filter(|v| v.is_finite())
                    .fold(f64::INFINITY, f64::min)
                    .min(10.0)
                    / self_collision::chain_length(&robot),
                free_written: false,
                deferred: false,
                chain_distance: vec![0.0; n],
                twists: vec![[0.0; 6]; n + 1],
                free_x: vec![0.0; n],
                null: vec![0.0; n],
                unit_null: vec![0.0; n],
                speculated: None,
            },
            rest: vec![0.0; n],
            rest_set: false,
            qdot: vec![0.0; n],
            report: Report::default(),
            previous: Vec::with_capacity(n),
            below: Vec::new(),
            below_now: Vec::new(),
            per_obstacle: Vec::with_capacity(n),
            urgency: Vec::new(),
            selected: Vec::new(),
            authority: Vec::with_capacity(n + 1),
            basis: vec![0.0; (n + 1) * n],
            was_regular: true,
            was_relaxed: false,
            step_time: 0.0,
            monitor: Monitor {
                det: 1.0,
                sigma_min: f64::MAX,
                sigma_max: Some(0.0),
                condition: Some(1.0),
                exact: true,
            },
            status: Status::Regular,
            regime: Regime::Tracking,
            robot,
            shapes,
            params,
        };
        c.solvers.free.set_condition(c.params.condition);
        c.solvers.full.set_condition(c.params.condition);
        let m = c.self_collision.candidates().len();
        c.report.self_pairs.reserve(m);
        c.report.self_guards.reserve(m);
        c.self_inside.reserve(m);
        c.self_inside_now.reserve(m);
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
        let n = self.robot.dof();
        let r = &mut self.report;
        r.pairs.reserve(pairs.saturating_sub(r.pairs.len()));
        // A guarded pair near d_s guards up to four more witness points.
        r.guards.reserve((5 * pairs).saturating_sub(r.guards.len()));
        let rows = 5 * pairs + self.self_collision.candidates().len() + 5 * n;
        self.solvers.prio.reserve(rows);
        r.events
            .reserve((2 * pairs + 4 * n + 8).saturating_sub(r.events.len()));
        self.selected.reserve(pairs.saturating_sub(self.selected.len()));
        self.urgency.reserve(pairs.saturating_sub(self.urgency.len()));
        self.below.reserve(pairs.saturating_sub(self.below.len()));
        self.below_now.reserve(pairs.saturating_sub(self.below_now.len()));
        self.per_obstacle
            .reserve(count.saturating_sub(self.per_obstacle.len()));
        self.solvers.prio.reserve(pairs + 3 * n);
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

    /// Prepares the controller for a run starting at `q`: the rest posture of the secondary
    /// objective, and the self-collision pairs already closer than the self safety distance
    /// there (touching by design) dropped. Optional — the first [`Controller::step`] does the
    /// same when it was not called — but it may allocate (parry's penetration query on
    /// overlapping pairs), so call it before a loop that must not.
    pub fn start(&mut self, q: &[f64]) -> Result<(), ControlError> {
        self.set_rest(q)?;
        self.robot.update(q, &mut self.data)?;
        self.distances.measure(
            &self.robot,
            &self.data,
            &self.shapes,
            &[],
            self.params.avoidance.report_distance,
            &mut self.report.pairs,
        )?;
        self.collect_self_guards()?;
        self.report.pairs.clear();
        self.report.self_pairs.clear();
        self.report.self_guards.clear();
        Ok(())
    }

    /// Sets the rest posture of the secondary objective (by default the first posture
    /// stepped).
    pub fn set_rest(&mut self, q: &[f64]) -> Result<(), ControlError> {
        self.robot.check_vector("rest", q)?;
        self.rest.copy_from_slice(q);
        self.rest_set = true;
        Ok(())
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
        if !self.rest_set {
            self.rest.copy_from_slice(q);
            self.rest_set = true;
        }
        rest_bias(&self.params, &self.rest, q, &mut self.solvers.bias);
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
        let free = self.free_motion(target, obstacles)?;
        self.select_chains(obstacles);
        self.collect_guards(obstacles);
        self.collect_self_guards()?;
        let ev = evaluate(
            &self.robot,
            &self.params,
            &self.data,
            &mut self.report,
            0.0,
            free,
            &mut self.solvers,
            &mut self.qdot,
            true,
        )?;
        self.finish_step(ev);
        Ok(Command {
            qdot: &self.qdot,
            status: self.status,
            regime: self.regime,
            monitor: self.monitor,
            report: &self.report,
        })
    }

    /// The rates at time `t` and posture `q` with the chains and guards of the last
    /// [`Controller::step`] frozen, written into `out` (for an integrator's intermediate
    /// stages).
    pub fn stage(&mut self, t: f64, q: &[f64], target: &Target, out: &mut [f64]) -> Result<(), ControlError> {
        check_target(target)?;
        self.robot.check_vector("out", out)?;
        self.robot.update(q, &mut self.stage_data)?;
        rest_bias(&self.params, &self.rest, q, &mut self.solvers.bias);
        // One chain making the extended system square: the free motion comes out of that
        // system's own factor (see `deferred_chain`).
        let defer = self.params.method == Method::Annihilator
            && self.report.chains.len() == 1
            && self.params.mask.count() + 1 == self.robot.dof();
        let free = free_solve(
            &self.robot,
            &self.params,
            &self.stage_data,
            target,
            &mut self.solvers,
            defer,
        )?;
        evaluate(
            &self.robot,
            &self.params,
            &self.stage_data,
            &mut self.report,
            t - self.step_time,
            free,
            &mut self.solvers,
            out,
            false,
        )?;
        Ok(())
    }

    /// The task's error and rates at the step, and its free motion into `solvers.free_x`.
    /// When one chain makes the extended system square and the last step's one chain is
    /// still a candidate ([`Controller::speculative_pair`]), that pair's system is factored
    /// first ([`factor_chain`]): the free motion comes out of its factor, and when selection
    /// gives the pair its chain again (nearly every step of a run), that factor solves the
    /// step too (`deferred_chain`), one factorisation instead of the free solve's and the
    /// extended system's. Otherwise, or when that system is not regular, the free solve.
    fn free_motion(&mut self, target: &Target, obstacles: &[Obstacle]) -> Result<Free, ControlError> {
        let speculative = self.speculative_pair();
        let mut free = free_solve(
            &self.robot,
            &self.params,
            &self.data,
            target,
            &mut self.solvers,
            speculative.is_some(),
        )?;
        self.solvers.speculated = None;
        if let Some(i) = speculative {
            let contact = self.contact(i, obstacles);
            let s = &mut self.solvers;
            if let Some((solved, d)) = factor_chain(
                &self.robot,
                &self.params,
                &self.data,
                &free.rates,
                &contact,
                0.0,
                s,
                true,
            )? {
                let along = free_along(s);
                let (xp, w) = (s.full.x(), &s.null);
                s.free_x
                    .iter_mut()
                    .zip(xp.iter().zip(w))
                    .for_each(|(f, (x, wi))| *f = x + along * wi);
                s.speculated = Some((i, solved, d));
                return Ok(free);
            }
        }
        let s = &mut self.solvers;
        if free.solved.is_none() {
            free_rows(&self.robot, &self.params, &self.data, &free.rates, s);
            free.solved = Some(solve_free(&self.params, &s.bias, &mut s.free)?);
        }
        s.free_x.copy_from_slice(s.free.x());
        Ok(free)
    }

    /// The pair whose chain the step most likely gives: the last step's one chain, when one
    /// chain makes the extended system square (the annihilator, by authority) and the pair is
    /// still within reach.
    fn speculative_pair(&self) -> Option<usize> {
        let (params, a) = (&self.params, &self.params.avoidance);
        if params.method != Method::Annihilator
            || a.selection != Selection::Authority
            || params.mask.count() + 1 != self.robot.dof()
        {
            return None;
        }
        let [(link, obstacle)] = self.previous[..] else {
            return None;
        };
        self.report
            .pairs
            .iter()
            .position(|p| (p.link, p.obstacle) == (link, obstacle) && p.distance < a.reach())
    }

    /// The contact of pair `i` frozen at the step, attached per the parameters.
    fn contact(&self, i: usize, obstacles: &[Obstacle]) -> Contact {
        self.contact_at(i, self.report.pairs[i], obstacles)
    }

    /// The contact of pair `i` at the witness points of `p` (the pair's own, or another of
    /// its witnesses).
    fn contact_at(&self, i: usize, p: Pair, obstacles: &[Obstacle]) -> Contact {
        let (link, local, attachment) = match self.attach {
            Some((link, local)) if link == p.link => {
                (link, local, self.robot.point_on_link(&self.data, link, &local))
            }
            // The witness point itself, carried by the link.
            _ => (
                p.link,
                self.robot
                    .link_pose(&self.data, p.link)
                    .inverse_transform_point(&p.point_on_link.into())
                    .coords,
                p.point_on_link,
            ),
        };
        let obstacle_rate = p
            .normal
            .dot(&obstacles[p.obstacle].point_velocity(&p.point_on_obstacle));
        Contact {
            pair: i,
            link,
            local,
            attachment,
            normal: p.normal,
            distance: p.distance,
            obstacle_rate,
        }
    }

    /// Pair selection (DESIGN §4): the candidates and their urgency from the free motion
    /// (solved in `solvers.free`), most urgent first, a capped number per obstacle, up to the
    /// redundancy; under [`Selection::Authority`] only pairs whose row self-motion can move.
    /// Then the chains' frozen data and the activation events.
    fn select_chains(&mut self, obstacles: &[Obstacle]) {
        self.report.chains.clear();
        self.authority.clear();
        self.urgency.clear();
        let a = &self.params.avoidance;
        let method = self.params.method;
        // The baseline and the seed's rule take the nearest pairs, whatever their row.
        let nearest = method == Method::GradientProjection || a.selection == Selection::Nearest;
        if method != Method::Pseudoinverse {
            // The links' twists under the free motion: each pair's free rate without its row.
            let twists = &mut self.solvers.twists;
            rows::body_twists(&self.data, &self.solvers.free_x, twists);
            for p in &self.report.pairs {
                let moving = self.robot.link(p.link).body > 0;
                let attached = self.attach.is_none_or(|(link, _)| link == p.link);
                if !(moving && attached && p.distance < a.reach()) {
                    self.urgency.push(f64::INFINITY);
                    continue;
                }
                // The rate the free motion gives the pair, only where the rule asks for it.
                let d_dot_free = || {
                    let point = match self.attach {
                        Some((link, local)) => self.robot.point_on_link(&self.data, link, &local),
                        None => p.point_on_link,
                    };
                    let obstacle_rate = p
                        .normal
                        .dot(&obstacles[p.obstacle].point_velocity(&p.point_on_obstacle));
                    rows::normal_rate(&self.robot, twists, p.link, &point, &p.normal) - obstacle_rate
                };
                self.urgency.push(a.urgency(p.distance, nearest, d_dot_free));
            }
        }
        match method {
            Method::Pseudoinverse => self.selected.clear(),
            _ if nearest => a.select(
                &self.robot,
                self.attach.map(|(l, _)| l),
                &self.report.pairs,
                &self.urgency,
                self.redundancy,
                &mut self.per_obstacle,
                &mut self.selected,
                |_| true,
            ),
            // The annihilator by authority (the gradient baseline always takes the nearest).
            _ => self.select_by_authority(obstacles),
        }
        for ci in 0..self.selected.len() {
            let contact = self.contact(self.selected[ci], obstacles);
            self.report.chains.push(Chain {
                contact,
                z_rate: 0.0,
                authority: self.authority.get(ci).copied().flatten(),
            });
        }
        let report = &mut self.report;
        for c in &report.chains {
            let p = &report.pairs[c.contact.pair];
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
                let p = &report.pairs[c.contact.pair];
                (p.link, p.obstacle) == (link, obstacle)
            });
            if !still {
                report.events.push(Event::PairReleased { link, obstacle });
            }
        }
        self.previous.clear();
        for c in &report.chains {
            let p = &report.pairs[c.contact.pair];
            self.previous.push((p.link, p.obstacle));
        }
    }

    /// Authority: the part of a pair's row nᵀJ_p that neither the task rows nor the rows
    /// already chosen span, relative to the row's norm (DESIGN §4). A pair without it gets no
    /// chain: its distance is fixed by the task, and its row would make K N_sa singular.
    fn select_by_authority(&mut self, obstacles: &[Obstacle]) {
        let (robot, data, attach) = (&self.robot, &self.data, self.attach);
        let Solvers {
            velocity_limits: velocity,
            free,
            free_x,
            null,
            speculated,
            ..
        } = &mut self.solvers;
        // The task's null space: from the free solve's factor, or spanned by `w` of the
        // speculated one-chain system's.
        let null = speculated.map(|_| &*null);
        let mut project = |row: &mut [f64]| match null {
            Some(w) => {
                let along = dot(w, row) / dot(w, w);
                row.iter_mut().zip(w).for_each(|(r, wi)| *r = wi * along);
                true
            }
            None => free.project_out_row_space(row),
        };
        let free_x = &*free_x;
        let avoidance = &self.params.avoidance;
        let law = |d: f64, d_dot_free: f64| avoidance.z_rate(d, d_dot_free);
        let (basis, authority) = (&mut self.basis, &mut self.authority);
        let pairs = &self.report.pairs;
        self.params.avoidance.select(
            robot,
            attach.map(|(l, _)| l),
            pairs,
            &self.urgency,
            self.redundancy,
            &mut self.per_obstacle,
            &mut self.selected,
            |i| {
                let p = &pairs[i];
                let point = match attach {
                    Some((link, local)) => robot.point_on_link(data, link, &local),
                    None => p.point_on_link,
                };
                let n = robot.dof();
                let row = &mut basis[authority.len() * n..(authority.len() + 1) * n];
                rows::normal_row(robot, data, p.link, &point, &p.normal, row);
                let norm = row.iter().map(|v| v * v).sum::<f64>().sqrt();
                let obstacle_rate = p
                    .normal
                    .dot(&obstacles[p.obstacle].point_velocity(&p.point_on_obstacle));
                let d_dot_free = dot(row, free_x) - obstacle_rate;
                if !project(row) {
                    // Task rows singular: no null space to measure in; most urgent first.
                    authority.push(None);
                    return true;
                }
                let (done, row) = basis.split_at_mut(authority.len() * n);
                let row = &mut row[..n];
                for b in done.chunks_exact(n) {
                    let d = dot(b, row);
                    row.iter_mut().zip(b).for_each(|(r, x)| *r -= d * x);
                }
                let left = row.iter().map(|v| v * v).sum::<f64>().sqrt();
                let a = if norm > 0.0 { left / norm } else { 0.0 };
                if a < MIN_AUTHORITY {
                    return false;
                }
                row.iter_mut().for_each(|v| *v /= left);
                // Self-motion must reach the law's rate within the velocity limits: the
                // least change is (ż_c − ḋ_free)/|P r| along the unit row. A chain that would
                // need more is not given (its pair is guarded; the task yields instead of
                // the velocity limits slowing everything).
                let change = (law(p.distance, d_dot_free) - d_dot_free) / left;
                let within = (0..n).all(|j| (free_x[j] + change * row[j]).abs() <= velocity[j]);
                if !within {
                    return false;
                }
                authority.push(Some(a));
                true
            },
        );
    }

    /// Every pair within reach on a moving link that holds no chain gets a guard (the
    /// annihilator method only: the baselines are left unguarded, to compare against).
    fn collect_guards(&mut self, obstacles: &[Obstacle]) {
        self.report.guards.clear();
        if self.params.method != Method::Annihilator {
            return;
        }
        let reach = self.params.avoidance.reach();
        for i in 0..self.report.pairs.len() {
            let p = &self.report.pairs[i];
            if p.distance >= reach
                || self.robot.link(p.link).body == 0
                || self.report.chains.iter().any(|c| c.contact.pair == i)
            {
                continue;
            }
            let contact = self.contact(i, obstacles);
            self.report.guards.push(Guard {
                contact,
                bound: self.params.avoidance.guard_bound(contact.distance) + contact.obstacle_rate,
                binding: false,
            });
            // Near the safety distance, the pair's other witness points are guarded too (a
            // link side-on to a face: the nearest point jumps between its ends).
            let a = &self.params.avoidance;
            let near = a.safety_distance + WITNESS_BAND * (a.influence_distance - a.safety_distance);
            if self.attach.is_none() && p.distance < near {
                let p = *p;
                self.witnesses.clear();
                self.distances
                    .witnesses(&self.shapes, obstacles, &p, near, &mut self.witnesses);
                for w in 0..self.witnesses.len() {
                    let contact = self.contact_at(i, self.witnesses[w], obstacles);
                    self.report.guards.push(Guard {
                        contact,
                        bound: self.params.avoidance.guard_bound(contact.distance) + contact.obstacle_rate,
                        binding: false,
                    });
                }
            }
        }
    }

    /// Self-collision (DESIGN §4): the candidate pairs within reach are measured, and each
    /// gets a guard `nᵀ(J_a − J_b) q̇ ≥ bound(d)` about `self_safety_distance`. At the first
    /// step, pairs already closer than that are dropped (touching by design).
    fn collect_self_guards(&mut self) -> Result<(), ControlError> {
        self.report.self_pairs.clear();
        self.report.self_guards.clear();
        self.self_collision.measure(
            &self.robot,
            &self.shapes,
            &self.data.q,
            &self.params.avoidance,
            &self.distances,
            &mut self.report.self_pairs,
        )?;
        if self.params.method != Method::Annihilator {
            return Ok(());
        }
        for p in &self.report.self_pairs {
            let local = |link, point: &Vector3<f64>| {
                self.robot
                    .link_pose(&self.data, link)
                    .inverse_transform_point(&(*point).into())
                    .coords
            };
            self.report.self_guards.push(SelfGuard {
                a: p.a,
                local_a: local(p.a, &p.point_a),
                b: p.b,
                local_b: local(p.b, &p.point_b),
                attachment_a: p.point_a,
                attachment_b: p.point_b,
                normal: p.normal,
                distance: p.distance,
                binding: false,
            });
        }
        Ok(())
    }

    /// The candidate collider pairs still checked for self-collision.
    pub fn self_collision_candidates(&self) -> &[(usize, usize)] {
        self.self_collision.candidates()
    }

    /// Tracking errors, the regime, and the step's singularity, safety, relaxation and
    /// velocity-limit events.
    fn finish_step(&mut self, ev: Evaluated) {
        let err = ev.error;
        self.report.position_error = screw::linear(&err).norm();
        self.report.orientation_error = if self.params.mask == TaskMask::POSITION {
            0.0
        } else {
            screw::angular(&err).norm()
        };
        self.report.limits_binding = ev.limits_binding;
        self.status = ev.solved.status;
        self.monitor = ev.solved.monitor;
        let regular = self.status == Status::Regular;
        if !regular && self.was_regular {
            let families = match (self.p6r, self.report.chains.first()) {
                (Some(d), Some(c)) => {
                    let q7: [f64; 7] = std::array::from_fn(|i| self.data.q[i]);
                    let f = p6r::factors(&d, &q7, 0.0, 0.0);
                    let u_dot_y4 = c.contact.normal.dot(&p6r::y4(&q7));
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
        // Safety and collision, edge-triggered per pair (a start below d_s is reported too).
        let d_s = self.params.avoidance.safety_distance;
        self.below_now.clear();
        let mut inside = false;
        for p in self
            .report
            .pairs
            .iter()
            .filter(|p| self.robot.link(p.link).body > 0)
        {
            if p.distance >= d_s {
                continue;
            }
            let now_inside = p.distance < 0.0;
            inside |= now_inside;
            let before = self
                .below
                .iter()
                .find(|b| (b.0, b.1) == (p.link, p.obstacle))
                .map(|b| b.2);
            if before.is_none() {
                self.report.events.push(Event::SafetyEntered {
                    link: p.link,
                    obstacle: p.obstacle,
                    distance: p.distance,
                });
            }
            if now_inside && before != Some(true) {
                self.report.events.push(Event::Collision {
                    link: p.link,
                    obstacle: p.obstacle,
                    depth: -p.distance,
                });
            }
            self.below_now.push((p.link, p.obstacle, now_inside));
        }
        std::mem::swap(&mut self.below, &mut self.below_now);
        self.self_inside_now.clear();
        for p in self.report.self_pairs.iter().filter(|p| p.distance < 0.0) {
            inside = true;
            if !self.self_inside.contains(&p.candidate) {
                self.report.events.push(Event::SelfCollision {
                    a: p.a,
                    b: p.b,
                    depth: -p.distance,
                });
            }
            self.self_inside_now.push(p.candidate);
        }
        std::mem::swap(&mut self.self_inside, &mut self.self_inside_now);
        let relaxed = match ev.outcome {
            Outcome::Relaxed { residual, .. } if residual > relaxed_threshold(ev.rates_norm) => {
                Some(residual)
            }
            _ => None,
        };
        match (relaxed, self.was_relaxed) {
            (Some(residual), false) => self.report.events.push(Event::TaskRelaxed { residual }),
            (None, true) => self.report.events.push(Event::TaskRestored),
            _ => {}
        }
        self.was_relaxed = relaxed.is_some();
        let avoiding = !self.report.chains.is_empty()
            || ev.limits_binding > 0
            || self.report.guards.iter().any(|g| g.binding)
            || self.report.self_guards.iter().any(|g| g.binding);
        self.regime = if inside {
            Regime::Collision
        } else if !regular {
            Regime::Damped
        } else if let Some(residual) = relaxed {
            Regime::TaskRelaxed { residual }
        } else if avoiding {
            Regime::Avoiding
        } else {
            Regime::Tracking
        };
        self.report.velocity_scale = ev.velocity_scale.map(|(i, s)| (JointId(i), s));
        if let Some((joint, scale)) = self.report.velocity_scale {
            self.report.events.push(Event::VelocityLimited { joint, scale });
        }
    }
}

/// The task-rate residual above which a step counts as relaxed: far above the round-off and
/// the regularisation of the prioritised solve, far below a visible error.
fn relaxed_threshold(rates_norm: f64) -> f64 {
    1e-6 + 1e-4 * rates_norm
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

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// The task alone at the posture in `k`: its pose error, its rates (feed-forward plus
/// feedback) and the minimum-norm solution in `s.free`, the free motion of every pair —
/// `solved` is `None` when that solution is deferred (see `deferred_chain`; the rows are
/// then written only when needed, [`free_rows`]).
struct Free {
    error: screw::Screw,
    rates: [f64; 6],
    solved: Option<Solved>,
}

/// The task's error and rates at the posture in `k`, and unless `defer`, its rows written into
/// `s.free` and solved.
fn free_solve(
    robot: &Robot,
    params: &Params,
    k: &Kinematics,
    target: &Target,
    s: &mut Solvers,
    defer: bool,
) -> Result<Free, ControlError> {
    let error = screw::pose_error(&robot.tip_pose(k), &target.pose);
    let rates = task_rates_from_error(target, &error, params.gain);
    s.free_written = false;
    let solved = if defer {
        None
    } else {
        free_rows(robot, params, k, &rates, s);
        Some(solve_free(params, &s.bias, &mut s.free)?)
    };
    Ok(Free { error, rates, solved })
}

/// Writes the task rows for the task rates `rates` at the posture in `k` into `s.free`,
/// unless they already are.
fn free_rows(robot: &Robot, params: &Params, k: &Kinematics, rates: &[f64; 6], s: &mut Solvers) {
    if !s.free_written {
        s.free.reset(params.mask.count());
        rows::task_rows(
            robot,
            k,
            &params.mask,
            TaskRows::PointVelocity,
            rates,
            &mut s.free,
        );
        s.free_written = true;
    }
}

/// The minimum-norm (nearest to `bias`) solution of the task rows written in `free`.
fn solve_free(params: &Params, bias: &[f64], free: &mut Kernel) -> Result<Solved, ControlError> {
    solve_biased(free, bias, |f| f.solve_rates(&params.policy))
        .map_err(|_| ControlError::NonFinite("task rows"))
}

/// The rest objective's rates `k (q_rest − q)` (zero when off, and for the baselines).
fn rest_bias(params: &Params, rest: &[f64], q: &[f64], bias: &mut [f64]) {
    let on = params.method == Method::Annihilator && params.rest_gain > 0.0;
    for ((b, r), q) in bias.iter_mut().zip(rest).zip(q) {
        *b = if on { params.rest_gain * (r - q) } else { 0.0 };
    }
}

/// Solves `A x = b` as the solution nearest to `bias` rather than to 0 (the minimum-norm
/// solution of `A y = b − A bias`, plus `bias`): the rest objective projected into what the
/// rows leave free, without touching what they impose. A square system is unchanged.
fn solve_biased(
    kernel: &mut Kernel,
    bias: &[f64],
    solve: impl FnOnce(&mut Kernel) -> Result<Solved, usize>,
) -> Result<Solved, usize> {
    let biased = kernel.rows() < kernel.columns() && bias.iter().any(|&b| b != 0.0);
    let mut shifts = [0.0; MAX_DOF];
    let rows = kernel.rows();
    if biased {
        for (r, shift) in shifts[..rows].iter_mut().enumerate() {
            *shift = dot(kernel.row(r), bias);
            kernel.rhs_mut()[r] -= *shift;
        }
    }
    let solved = solve(kernel);
    if biased {
        // The right-hand side back as the rows impose it (the prioritised solve reads it).
        for (b, shift) in kernel.rhs_mut().iter_mut().zip(&shifts[..rows]) {
            *b += shift;
        }
        kernel.add_to_solution(bias);
    }
    solved
}

/// The rates at the posture in `k` (free motion solved in `s.free`), the chains and guards
/// frozen `dt` before, written into `out` with velocity limits applied. `at_step` records
/// the chains' `ż_c`, which guards bind and the monitor of the deciding system.
#[allow(clippy::too_many_arguments)]
fn evaluate(
    robot: &Robot,
    params: &Params,
    k: &Kinematics,
    report: &mut Report,
    dt: f64,
    free_part: Free,
    s: &mut Solvers,
    out: &mut [f64],
    at_step: bool,
) -> Result<Evaluated, ControlError> {
    let Free { error, rates, solved } = free_part;
    // A deferred free motion: the one chain's rates from the square system's own factor.
    let deferred = match solved {
        Some(_) => None,
        None => deferred_chain(robot, params, k, &rates, dt, &mut report.chains, s, out, at_step)?,
    };
    s.deferred = deferred.is_some();
    let solved = match deferred {
        Some(solved) => solved,
        None => {
            // Deferred, but the extended system is not regular: the free motion after all.
            let solved_free = match solved {
                Some(solved) => solved,
                None => {
                    free_rows(robot, params, k, &rates, s);
                    solve_free(params, &s.bias, &mut s.free)?
                }
            };
            solve_rates(
                robot,
                params,
                k,
                &mut report.chains,
                dt,
                &rates,
                solved_free,
                s,
                out,
                at_step,
            )?
        }
    };
    let mut outcome = Outcome::Exact;
    let mut limits_binding = 0;
    if params.method == Method::Annihilator {
        (outcome, limits_binding) = guard(
            robot,
            params,
            k,
            report,
            dt,
            &rates,
            s,
            out,
            solved.status,
            at_step,
        );
    }
    // Velocity limits: scale the whole rate vector so the task direction is kept.
    let mut velocity_scale = None;
    for (i, joint) in robot.joints.iter().enumerate() {
        // Only a rate beyond its limit is divided (`s < 1` exactly then).
        if out[i].abs() > joint.limits.velocity {
            let s = joint.limits.velocity / out[i].abs();
            if s < 1.0 && velocity_scale.is_none_or(|(_, best)| s < best) {
                velocity_scale = Some((i, s));
            }
        }
    }
    if let Some((_, s)) = velocity_scale {
        out.iter_mut().for_each(|v| *v *= s);
    }
    Ok(Evaluated {
        solved,
        error,
        velocity_scale,
        outcome,
        rates_norm: rates.iter().map(|v| v * v).sum::<f64>().sqrt(),
        limits_binding,
    })
}

/// The rates at the posture in `k` from the free motion solved in `s.free` (`solved_free`)
/// and the frozen chains, by the method of the parameters, into `out` (before the guards and
/// the velocity limits). At the step, records each chain's `ż_c` and completes the monitor
/// of the system that decides.
#[allow(clippy::too_many_arguments)]
fn solve_rates(
    robot: &Robot,
    params: &Params,
    k: &Kinematics,
    chains: &mut [Chain],
    dt: f64,
    rates: &[f64; 6],
    mut solved_free: Solved,
    s: &mut Solvers,
    out: &mut [f64],
    at_step: bool,
) -> Result<Solved, ControlError> {
    let (free, full) = (&mut s.free, &mut s.full);
    // The monitor is computed for the system that decides the step's rates, at the step only.
    if at_step && (params.method != Method::Annihilator || chains.is_empty()) {
        free.complete_monitor(&mut solved_free);
    }
    let a = &params.avoidance;
    let solved = match params.method {
        Method::Pseudoinverse => {
            out.copy_from_slice(free.x());
            solved_free
        }
        Method::GradientProjection => {
            out.copy_from_slice(free.x());
            if let Some(c) = chains.first() {
                let (pt, d) = c.contact.at(robot, k, dt);
                let activation =
                    ((a.influence_distance - d) / (a.influence_distance - a.safety_distance)).max(0.0);
                rows::normal_row(robot, k, c.contact.link, &pt, &c.contact.normal, &mut s.gradient);
                if free.project_out_row_space(&mut s.gradient) {
                    let g = params.gradient_gain * activation;
                    out.iter_mut()
                        .zip(s.gradient.iter())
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
            rows::task_rows(robot, k, &params.mask, TaskRows::Screw, rates, full);
            for (ci, c) in chains.iter_mut().enumerate() {
                let (pt, d) = c.contact.at(robot, k, dt);
                s.chain_distance[ci] = d;
                let r = task_rows + ci;
                rows::normal_row(robot, k, c.contact.link, &pt, &c.contact.normal, full.row_mut(r));
                let d_dot_free = dot(full.row(r), free.x()) - c.contact.obstacle_rate;
                let z_rate = chain_rate(a, c, d, d_dot_free);
                full.rhs_mut()[r] = z_rate;
                if at_step {
                    c.z_rate = z_rate;
                }
            }
            let solved = solve_biased(full, &s.bias, |f| {
                if at_step {
                    f.solve(&params.policy)
                } else {
                    f.solve_rates(&params.policy)
                }
            })
            .map_err(|_| ControlError::NonFinite("chain rows"))?;
            out.copy_from_slice(full.x());
            solved
        }
    };
    Ok(solved)
}

/// The last-resort constraint of chain `c` at distance `d` (at the posture evaluated), whose
/// extended-system right-hand side is `rhs`: `(bound, equality)` of `nᵀJ_p q̇ ≥ bound` (or
/// `= bound`). A chain weakened by its authority ramp is held by its pair's guard only; the
/// damper's by its cap line; the other laws' as the equality they command.
fn chain_constraint(params: &Params, c: &Chain, d: f64, rhs: f64) -> (f64, bool) {
    let a = &params.avoidance;
    if avoidance::strength(c.authority) < 1.0 {
        (a.guard_bound(d) + c.contact.obstacle_rate, false)
    } else if a.law == avoidance::Law::Damper {
        (a.cap(d) + c.contact.obstacle_rate, false)
    } else {
        (rhs, true)
    }
}

/// Whether the rates `x` meet every constraint of [`guard`] (chains, guards, self guards,
/// position limits) as the prioritised solve tests them, without writing the rows of the
/// guards: `nᵀJ_p x` of a point `p` on a link is `n·(V + Ω × p)` for the link's twist
/// `[Ω; V] = Σ x_j S_j` over the joints that move it (one pass over the screws for all
/// links, into `twists`). A guard whose bound is a push back out (capped by its row's norm)
/// has its row written into `scratch` (`n` long).
#[allow(clippy::too_many_arguments)]
fn met_without_rows(
    robot: &Robot,
    params: &Params,
    k: &Kinematics,
    report: &Report,
    dt: f64,
    full: &Kernel,
    chain_distance: &[f64],
    restore_rate: f64,
    (scratch, twists): (&mut [f64], &mut [[f64; 6]]),
    x: &[f64],
) -> bool {
    let a = &params.avoidance;
    let n = robot.dof();
    let task_rows = params.mask.count();
    rows::body_twists(k, x, twists);
    let twists = &*twists;
    let rate = |link: LinkId, p: &Vector3<f64>, normal: &Vector3<f64>| {
        rows::normal_rate(robot, twists, link, p, normal)
    };
    // A push back out, capped as `Prioritised::cap_last` caps it.
    let capped = |bound: f64, row: &[f64]| bound.min(restore_rate * row.iter().map(|v| v * v).sum::<f64>());
    for (ci, c) in report.chains.iter().enumerate() {
        let (bound, equality) = chain_constraint(params, c, chain_distance[ci], full.rhs()[task_rows + ci]);
        if !priority::is_met(bound, equality, dot(full.row(task_rows + ci), x)) {
            return false;
        }
    }
    for g in &report.guards {
        let (pt, d) = g.contact.at(robot, k, dt);
        let bound = a.guard_bound(d) + g.contact.obstacle_rate;
        let met = if bound > 0.0 {
            rows::normal_row(robot, k, g.contact.link, &pt, &g.contact.normal, scratch);
            priority::is_met(capped(bound, scratch), false, dot(scratch, x))
        } else {
            priority::is_met(bound, false, rate(g.contact.link, &pt, &g.contact.normal))
        };
        if !met {
            return false;
        }
    }
    for g in &report.self_guards {
        let (pa, pb, d) = g.at(robot, k);
        let bound = a.guard_bound_above(d, a.self_safety_distance);
        let met = if bound > 0.0 {
            let mut other = [0.0; MAX_DOF];
            rows::normal_row(robot, k, g.a, &pa, &g.normal, scratch);
            rows::normal_row(robot, k, g.b, &pb, &g.normal, &mut other[..n]);
            scratch.iter_mut().zip(&other).for_each(|(r, x)| *r -= x);
            priority::is_met(capped(bound, scratch), false, dot(scratch, x))
        } else {
            priority::is_met(
                bound,
                false,
                rate(g.a, &pa, &g.normal) - rate(g.b, &pb, &g.normal),
            )
        };
        if !met {
            return false;
        }
    }
    robot.joints.iter().enumerate().all(|(i, j)| {
        let (lo, hi) = (j.limits.lower, j.limits.upper);
        if !(lo.is_finite() && hi.is_finite() && hi > lo) {
            return true;
        }
        let q = k.q[i];
        priority::is_met(-(q - lo) / a.guard_horizon, false, x[i])
            && priority::is_met(-((hi - q) / a.guard_horizon), false, -x[i])
    })
}

/// The commanded normal rate of the attachment of chain `c` at distance `d` whose free motion
/// changes the distance at `d_dot_free`: `ż_c` plus the obstacle's own normal velocity. The
/// chain's strength ramps with its authority (DESIGN §4): a weak chain asks for a blend of
/// its law and the free rate (its pair keeps the last-resort guard, in `guard`).
fn chain_rate(a: &Avoidance, c: &Chain, d: f64, d_dot_free: f64) -> f64 {
    let w = avoidance::strength(c.authority);
    w * a.z_rate(d, d_dot_free) + (1.0 - w) * d_dot_free + c.contact.obstacle_rate
}

/// The rates of a stage (or a step) whose one chain makes the extended system `A = [J; nᵀJ_p]`
/// square, the free motion deferred. `A` is factored once ([`factor_chain`]; at the step
/// [`Controller::free_motion`] may have done it already for the same pair): `x_p` solves it for
/// the task with the chain at rest and `w = A⁻¹ e_c` for a unit chain rate, so `J w = 0`: `w`
/// spans the task's null space. The free motion, the task's solution nearest to the rest bias,
/// is `x_p + w wᵀ(bias − x_p)/|w|²`; from it the pair's free rate and `ż_c` ([`chain_rate`]),
/// and the rates `x_p + w (ż_c − a_c x_p)/(a_c w)` (`a_c` the chain row): the rates of solving
/// the free motion, then `A` with `ż_c` (Eq. 18), with one factorisation instead of two.
/// `None` when there is not exactly one chain or `A` is not regular: the caller solves as
/// usual. At the step, records `ż_c`.
#[allow(clippy::too_many_arguments)]
fn deferred_chain(
    robot: &Robot,
    params: &Params,
    k: &Kinematics,
    rates: &[f64; 6],
    dt: f64,
    chains: &mut [Chain],
    s: &mut Solvers,
    out: &mut [f64],
    at_step: bool,
) -> Result<Option<Solved>, ControlError> {
    let [c] = chains else {
        return Ok(None);
    };
    let (solved, d) = match s.speculated {
        Some((pair, solved, d)) if at_step && pair == c.contact.pair => (solved, d),
        _ => match factor_chain(robot, params, k, rates, &c.contact, dt, s, at_step)? {
            Some(factored) => factored,
            None => return Ok(None),
        },
    };
    s.chain_distance[0] = d;
    let task_rows = params.mask.count();
    let along = free_along(s);
    let (full, w) = (&mut s.full, &s.null);
    let (xp, row) = (full.x(), full.row(task_rows));
    let (row_xp, row_w) = (dot(row, xp), dot(row, w));
    let d_dot_free = row_xp + along * row_w - c.contact.obstacle_rate;
    let z_rate = chain_rate(&params.avoidance, c, d, d_dot_free);
    let scale = (z_rate - row_xp) / row_w;
    out.iter_mut()
        .zip(xp.iter().zip(w.iter()))
        .for_each(|(o, (x, wi))| *o = x + scale * wi);
    // The right-hand side the rates solve, as the guards read it (an equality chain's bound).
    full.rhs_mut()[task_rows] = z_rate;
    if at_step {
        c.z_rate = z_rate;
    }
    Ok(Some(solved))
}

/// Factors the square extended system `A = [J; nᵀJ_p]` of one chain on `contact` at the
/// posture in `k` (`dt` after the step) into `s.full`, its chain row at rest: `x_p` in
/// `full.x()`, `w = A⁻¹ e_c` in `s.null` (see [`deferred_chain`]); with the monitor at the
/// step. Returns the solve and the chain's distance; `None` unless `A` is regular and the
/// task rows alone are too, so that the free solve's decision is the same: by Cauchy's
/// interlacing `σ_min(J) ≥ σ_min(A)`, and the free layout's rows are `T J` with `σ_min(T)`
/// bounded ([`rows::point_velocity_factor`]); where that bound does not clear the threshold,
/// the free rows are written and their carried bound decides.
#[allow(clippy::too_many_arguments)]
fn factor_chain(
    robot: &Robot,
    params: &Params,
    k: &Kinematics,
    rates: &[f64; 6],
    contact: &Contact,
    dt: f64,
    s: &mut Solvers,
    at_step: bool,
) -> Result<Option<(Solved, f64)>, ControlError> {
    s.speculated = None;
    let task_rows = params.mask.count();
    let full = &mut s.full;
    full.reset(task_rows + 1);
    rows::task_rows(robot, k, &params.mask, TaskRows::Screw, rates, full);
    let (pt, d) = contact.at(robot, k, dt);
    rows::normal_row(
        robot,
        k,
        contact.link,
        &pt,
        &contact.normal,
        full.row_mut(task_rows),
    );
    full.rhs_mut()[task_rows] = 0.0;
    // `x_p` and `w` in one pass over the factor.
    let (solved, unit) = full
        .solve_and_unit(&params.policy, at_step, task_rows, &mut s.null)
        .map_err(|_| ControlError::NonFinite("chain rows"))?;
    if solved.status != Status::Regular || !unit {
        return Ok(None);
    }
    let threshold = params.policy.threshold();
    let tip = robot.tip_pose(k).translation.vector;
    let free_regular = full.proven_sigma_min() * rows::point_velocity_factor(&params.mask, &tip) >= threshold
        || {
            free_rows(robot, params, k, rates, s);
            s.free.carried_regular(&params.policy)
        };
    if !free_regular {
        return Ok(None);
    }
    Ok(Some((solved, d)))
}

/// How far along `w` the free motion lies from `x_p` (the one-chain factor in `s.full`, see
/// [`deferred_chain`]): `wᵀ(bias − x_p)/|w|²`.
fn free_along(s: &Solvers) -> f64 {
    let (xp, w) = (s.full.x(), &s.null);
    (dot(w, &s.bias) - dot(w, xp)) / dot(w, w)
}

/// The last-resort constraints of DESIGN §4 on the exact rates in `out`: the chains (the
/// damper's as `nᵀJ_p q̇ ≥ cap(d) + n·v_obs`, the others as equalities), every guard, and
/// the position limits (`q̇ ≥ −(q − q_lo)/τ`, `q̇ ≤ (q_hi − q)/τ`). When `out` meets them all it
/// is left unchanged; else the prioritised solve replaces it. Returns how that went and how
/// many limit rows bind.
#[allow(clippy::too_many_arguments)]
fn guard(
    robot: &Robot,
    params: &Params,
    k: &Kinematics,
    report: &mut Report,
    dt: f64,
    rates: &[f64; 6],
    s: &mut Solvers,
    out: &mut [f64],
    status: Status,
    at_step: bool,
) -> (Outcome, usize) {
    if met_without_rows(
        robot,
        params,
        k,
        report,
        dt,
        &s.full,
        &s.chain_distance,
        s.restore_rate,
        (&mut s.gradient, &mut s.twists),
        out,
    ) {
        // Nothing binds: the rates stay as solved (the prioritised solve would return them).
        if at_step {
            report.guards.iter_mut().for_each(|g| g.binding = false);
            report.self_guards.iter_mut().for_each(|g| g.binding = false);
        }
        return (Outcome::Exact, 0);
    }
    write_constraints(robot, params, k, report, dt, s);
    free_rows(robot, params, k, rates, s);
    let outcome = match status {
        Status::Regular => {
            let (prio, limits) = (&mut s.prio, &s.velocity_limits);
            let one_free = task_null(s.deferred, &s.null, &mut s.free, &mut s.unit_null);
            let free = &s.free;
            let null = one_free.then_some(&s.unit_null[..]);
            prio.solve(free.matrix(), free.rhs(), out, limits, null)
        }
        // Near a singular posture the task is only met in the least-squares sense, with the
        // solver's damping.
        Status::Damped { damping } => {
            let free = &s.free;
            s.prio.solve_relaxed(free.matrix(), free.rhs(), out, damping)
        }
        // Stopped: no motion.
        Status::Singular => Outcome::Exact,
    };
    let prio = &s.prio;
    if outcome != Outcome::Exact {
        out.copy_from_slice(prio.x());
    }
    let x = prio.x();
    let binding = |i: usize| outcome != Outcome::Exact && prio.violation(i, x) > -1e-7;
    if at_step {
        let first = report.chains.len();
        for (gi, g) in report.guards.iter_mut().enumerate() {
            g.binding = binding(first + gi);
        }
        let first = first + report.guards.len();
        for (gi, g) in report.self_guards.iter_mut().enumerate() {
            g.binding = binding(first + gi);
        }
    }
    let limits = match outcome {
        Outcome::Exact => 0,
        _ => prio
            .box_sides(x)
            .map(|(_, lower, upper)| usize::from(lower > -1e-7) + usize::from(upper > -1e-7))
            .sum(),
    };
    (outcome, limits)
}

/// Writes into `unit` the unit vector spanning the null space of the task rows when they
/// leave one free direction, for the prioritised solve's first stage: `w` of the one-chain
/// factor normalised when the free motion was `deferred` to it, else from the LQ of the free
/// rows in `free` (made unless the free solve made it). `false` (nothing written) when there
/// is no such direction.
fn task_null(deferred: bool, w: &[f64], free: &mut Kernel, unit: &mut [f64]) -> bool {
    if deferred {
        let norm = dot(w, w).sqrt();
        if !(norm > 0.0 && norm.is_finite()) {
            return false;
        }
        unit.iter_mut().zip(w).for_each(|(u, w)| *u = w / norm);
        return true;
    }
    free.null_direction().is_some_and(|v| {
        unit.copy_from_slice(v);
        true
    })
}

/// The constraints of [`guard`] written into `s.prio` (cleared first), in their order: the
/// chains, the guards, the self guards, then the position limits as boxes (the only boxes).
fn write_constraints(
    robot: &Robot,
    params: &Params,
    k: &Kinematics,
    report: &Report,
    dt: f64,
    s: &mut Solvers,
) {
    let (full, prio, gradient) = (&s.full, &mut s.prio, &mut s.gradient);
    let restore_rate = s.restore_rate;
    let a = &params.avoidance;
    let task_rows = params.mask.count();
    prio.clear();
    for (ci, c) in report.chains.iter().enumerate() {
        let (bound, equality) = chain_constraint(params, c, s.chain_distance[ci], full.rhs()[task_rows + ci]);
        prio.push(bound, equality)
            .copy_from_slice(full.row(task_rows + ci));
    }
    // A push back out (a positive bound) is asked at most at v_min |row|² / L (v_min the
    // slowest velocity limit, L the chain's length): a pair on a link with a full lever arm
    // (|row| ~ L) may be pushed out at about v_min |row|, one that no joint moves, or hardly
    // (a shoulder turning above a table: |row| ≪ L), is only kept from going deeper instead
    // of taking the whole task with it.
    for g in &report.guards {
        let (pt, d) = g.contact.at(robot, k, dt);
        let row = prio.push(a.guard_bound(d) + g.contact.obstacle_rate, false);
        rows::normal_row(robot, k, g.contact.link, &pt, &g.contact.normal, row);
        prio.cap_last(restore_rate);
    }
    for g in &report.self_guards {
        let (pa, pb, d) = g.at(robot, k);
        let row = prio.push(a.guard_bound_above(d, a.self_safety_distance), false);
        rows::normal_row(robot, k, g.a, &pa, &g.normal, row);
        rows::normal_row(robot, k, g.b, &pb, &g.normal, gradient);
        row.iter_mut().zip(gradient.iter()).for_each(|(r, x)| *r -= x);
        prio.cap_last(restore_rate);
    }
    for (i, j) in robot.joints.iter().enumerate() {
        let (lo, hi) = (j.limits.lower, j.limits.upper);
        if !(lo.is_finite() && hi.is_finite() && hi > lo) {
            continue;
        }
        let q = k.q[i];
        prio.push_box(i, -(q - lo) / a.guard_horizon, (hi - q) / a.guard_horizon);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::scene::{self, Scene};
    use crate::sim::{self, Observer, StepView};

    /// A step of a run: its time, posture and obstacles.
    type Sampled = (f64, Vec<f64>, Vec<Obstacle>);

    /// Every `every`-th step of a run whose report `keep` accepts.
    struct Steps {
        every: usize,
        keep: fn(&Report) -> bool,
        seen: Vec<Sampled>,
    }

    impl Observer for Steps {
        fn step(&mut self, _: &Scene, v: &StepView<'_>) {
            if v.step.is_multiple_of(self.every) && (self.keep)(v.report) {
                self.seen.push((v.t, v.q.to_vec(), v.obstacles.to_vec()));
            }
        }
    }

    /// The steps of the run of `s` that [`Steps`] keeps (at least `least` of them), and a
    /// controller for the scene started at its first posture, to replay them.
    fn replay(
        s: &Scene,
        every: usize,
        keep: fn(&Report) -> bool,
        least: usize,
    ) -> (Vec<Sampled>, Controller) {
        let mut steps = Steps {
            every,
            keep,
            seen: Vec::new(),
        };
        sim::run(s, Some(&mut steps)).unwrap();
        assert!(steps.seen.len() >= least, "{} steps kept", steps.seen.len());
        let mut ctl = Controller::new(s.robot.clone(), s.geometry.clone(), s.params.clone()).unwrap();
        ctl.start(&s.q0).unwrap();
        (steps.seen, ctl)
    }

    /// The check without rows says "met" exactly when the prioritised solve, given the rows
    /// written out, returns the rates unchanged: at guarded steps of three scenes (chains,
    /// guards with witness points, self guards, position limits), for the step's rates and
    /// rates pushed toward and across the constraints.
    #[test]
    fn the_check_without_rows_agrees_with_the_prioritised_solve() {
        let (mut met, mut missed) = (0, 0);
        for name in ["p6r_plane", "iiwa_boxes_spheres", "iiwa_self_collision"] {
            let path = format!("{}/scenes/{name}.toml", env!("CARGO_MANIFEST_DIR"));
            let s = scene::load(&path).unwrap();
            // Every 25th step with a chain or a guard.
            let guarded =
                |r: &Report| !(r.chains.is_empty() && r.guards.is_empty() && r.self_guards.is_empty());
            let (seen, mut ctl) = replay(&s, 25, guarded, 5);
            let n = ctl.robot.dof();
            for (t, q, obstacles) in &seen {
                let qdot = ctl
                    .step(*t, q, &s.trajectory.sample(*t), obstacles)
                    .unwrap()
                    .qdot
                    .to_vec();
                for trial in 0..40 {
                    let f = trial as f64;
                    let x: Vec<f64> = (0..n)
                        .map(|j| qdot[j] * (1.0 + 0.02 * f) + 0.01 * f * ((j as f64 + 1.0) * (f + 0.3)).sin())
                        .collect();
                    let s_ = &mut ctl.solvers;
                    let quick = met_without_rows(
                        &ctl.robot,
                        &ctl.params,
                        &ctl.data,
                        &ctl.report,
                        0.0,
                        &s_.full,
                        &s_.chain_distance,
                        s_.restore_rate,
                        (&mut s_.gradient, &mut s_.twists),
                        &x,
                    );
                    write_constraints(&ctl.robot, &ctl.params, &ctl.data, &ctl.report, 0.0, s_);
                    let solved =
                        s_.prio
                            .solve(s_.free.matrix(), s_.free.rhs(), &x, &s_.velocity_limits, None);
                    assert_eq!(
                        quick,
                        solved == Outcome::Exact,
                        "{name} t = {t}, trial {trial}: {solved:?}"
                    );
                    if quick {
                        met += 1;
                    } else {
                        missed += 1;
                    }
                }
            }
        }
        assert!(met >= 100 && missed >= 100, "{met} met, {missed} not");
    }

    /// The step and stage rates with the free motion deferred to the extended system's factor
    /// equal those of the two solves (free motion, then the extended system with its `ż_c`),
    /// at steps of the seed's scene and postures near them.
    #[test]
    fn a_deferred_free_motion_gives_the_rates_of_two_solves() {
        for law in [avoidance::Law::Damper, avoidance::Law::Track] {
            deferred_equals_two_solves(law);
        }
    }

    /// The rates of the two solves (the free motion, then the extended system with its
    /// `ż_c`) into `out`, at the posture of the last stage (`stage`) or step, `dt` after it.
    fn two_solves(ctl: &mut Controller, stage: bool, target: &Target, dt: f64, out: &mut [f64]) {
        let k = if stage { &ctl.stage_data } else { &ctl.data };
        let free = free_solve(&ctl.robot, &ctl.params, k, target, &mut ctl.solvers, false).unwrap();
        evaluate(
            &ctl.robot,
            &ctl.params,
            k,
            &mut ctl.report,
            dt,
            free,
            &mut ctl.solvers,
            out,
            false,
        )
        .unwrap();
    }

    /// [`a_deferred_free_motion_gives_the_rates_of_two_solves`] for one law (the track law's
    /// chain is an equality among the guards' constraints).
    fn deferred_equals_two_solves(law: avoidance::Law) {
        let mut s = scene::load(concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/p6r_plane.toml")).unwrap();
        s.params.avoidance.law = law;
        // Every 40th step with an active chain.
        let (seen, mut ctl) = replay(&s, 40, |r| !r.chains.is_empty(), 10);
        let n = ctl.robot.dof();
        let (mut deferred, mut two) = (vec![0.0; n], vec![0.0; n]);
        let close = |a: &[f64], b: &[f64], what: &str| {
            let scale = b.iter().fold(1.0_f64, |m, v| m.max(v.abs()));
            for (x, y) in a.iter().zip(b) {
                assert!((x - y).abs() <= 1e-12 * scale, "{law:?} {what}: {a:?} vs {b:?}");
            }
        };
        let (mut compared, mut steps, mut reused) = (0, 0, 0);
        for (t, q, obstacles) in &seen {
            let target = s.trajectory.sample(*t);
            // Where the step's chain is the last step's, its factor was taken for the free
            // motion and solves the step (else the chosen chain's factor does).
            let stepped = ctl.step(*t, q, &target, obstacles).unwrap().qdot.to_vec();
            assert_eq!(ctl.report.chains.len(), 1);
            if ctl.solvers.deferred {
                let speculated = ctl.solvers.speculated.map(|(pair, _, _)| pair);
                reused += usize::from(speculated == Some(ctl.report.chains[0].contact.pair));
                two_solves(&mut ctl, false, &target, 0.0, &mut two);
                close(&stepped, &two, &format!("step t = {t}"));
                steps += 1;
            }
            let at = t + 0.005;
            let q2: Vec<f64> = q
                .iter()
                .enumerate()
                .map(|(i, v)| v + 1e-3 * (i as f64 - 3.0))
                .collect();
            let target = s.trajectory.sample(at);
            ctl.stage(at, &q2, &target, &mut deferred).unwrap();
            if !ctl.solvers.deferred {
                continue;
            }
            let dt = at - ctl.step_time;
            two_solves(&mut ctl, true, &target, dt, &mut two);
            close(&deferred, &two, &format!("stage t = {at}"));
            compared += 1;
        }
        assert!(compared >= 10, "{law:?}: {compared} deferred stages compared");
        assert!(
            steps >= 20 && reused >= 20,
            "{law:?}: {steps} deferred steps compared, {reused} on the speculated factor"
        );
    }
}
