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
//! normal), for the intermediate stages of an integrator.
//!
//! The parts of a tick live in their own modules: the parameters
//! ([`crate::control::params`]), pair selection (`selection`), the constraint list
//! (`constraints`), the solve (`solve`), the buffers (`workspace`) and the events and regime
//! (`events`).
//!
//! Every buffer is allocated in [`Controller::new`]; a tick allocates nothing (tested with a
//! counting allocator) as long as the obstacles passed fit the capacity reserved with
//! [`Controller::reserve_obstacles`] (64 by default).

use nalgebra::Vector3;

use crate::control::escape::Escape;
use crate::control::evaluation::{At, Evaluation};
use crate::control::events::{Verdict, Watch};
use crate::control::priority::Outcome;
use crate::control::report::{Regime, Report, SelfGuard};
use crate::control::selection::Selector;
use crate::control::self_collision::SelfCollision;
use crate::control::solve::{self, Free, FreeMotion};
use crate::control::task::Target;
use crate::control::workspace::Workspace;
use crate::control::{ControlError, Method, Params};
use crate::davies::solver::{Monitor, Status};
use crate::kinematics::{Kinematics, Robot};
use crate::world::{Distances, Obstacle, RobotGeometry};

/// The result of a tick.
#[derive(Debug)]
pub struct Command<'a> {
    /// Joint rates, chain order (velocity limits applied).
    pub qdot: &'a [f64],
    /// How the singularity policy went (regular, damped, singular): the solve's status, not
    /// the safety state (that is [`Command::regime`] and [`Command::clearance`]).
    pub status: Status,
    /// Which regime the step is in: tracking, avoiding, task relaxed, damped, collision.
    pub regime: Regime,
    /// The smallest signed distance of a moving link to an obstacle or to another link (m),
    /// among the pairs measured (`None`: none within the report distance).
    pub clearance: Option<f64>,
    /// The singularity monitor of the solved system.
    pub monitor: Monitor,
    /// What the tick measured.
    pub report: &'a Report,
}

/// The controller (see the module docs).
#[derive(Debug)]
pub struct Controller {
    robot: Robot,
    shapes: RobotGeometry,
    params: Params,
    /// FK at the step's posture (kept for observers, with every link's pose: the distances
    /// read them all) and at the stages (without: a stage reads only the few links of its
    /// chains and guards, computed when read).
    data: Kinematics,
    stage_data: Kinematics,
    distances: Distances,
    /// The self-collision pairs and their temporal coherence.
    self_collision: SelfCollision,
    selector: Selector,
    /// The look-ahead escape over the self-motion.
    escape: Escape,
    watch: Watch,
    ws: Workspace,
    qdot: Vec<f64>,
    /// The rest posture of the secondary objective, once set (else the next posture stepped).
    rest: Vec<f64>,
    rest_set: bool,
    report: Report,
    step_time: f64,
    verdict: Verdict,
}

impl Controller {
    /// Builds the controller and every buffer it will use; `params` are checked first
    /// ([`Params::validate`]).
    pub fn new(robot: Robot, shapes: RobotGeometry, params: Params) -> Result<Self, ControlError> {
        let attach = params.validated(&robot)?;
        let params = params.resolved(&robot);
        let (n, links) = (robot.dof(), robot.links.len());
        let self_collision = SelfCollision::new(&robot, &shapes, &params.avoidance)?;
        let m = self_collision.candidates().len();
        let mut report = Report::default();
        report.self_pairs.reserve(m);
        report.self_guards.reserve(m);
        report.chains.reserve(n);
        report.events.reserve(4 * n + 8);
        let mut ws = Workspace::new(&robot, 5 * n);
        ws.free.set_condition(params.condition);
        ws.full.set_condition(params.condition);
        let mut c = Controller {
            selector: Selector::new(&robot, &params, attach),
            escape: Escape::new(&robot, &shapes, params.mask),
            watch: Watch::new(&robot),
            stage_data: robot.workspace(),
            data: robot.workspace_with_link_poses(),
            distances: {
                // What a decision reads is within reach; farther pairs are reported with a
                // bound.
                let mut d = Distances::new(&shapes, 64);
                d.set_exact_within(Some(params.avoidance.reach()));
                d
            },
            self_collision,
            ws,
            rest: vec![0.0; n],
            rest_set: false,
            qdot: vec![0.0; n],
            report,
            step_time: 0.0,
            verdict: Verdict {
                status: Status::Regular,
                monitor: Monitor {
                    det: 1.0,
                    sigma_min: f64::MAX,
                    sigma_max: Some(0.0),
                    condition: Some(1.0),
                    exact: true,
                },
                regime: Regime::Tracking,
                clearance: None,
            },
            robot,
            shapes,
            params,
        };
        c.reserve_obstacles(64.max(links));
        Ok(c)
    }

    /// Reserves room for `count` obstacles, so that ticks with up to that many allocate
    /// nothing.
    pub fn reserve_obstacles(&mut self, count: usize) {
        let links = self.robot.links.len();
        let pairs = count * links;
        let n = self.robot.dof();
        let self_pairs = self.self_collision.candidates().len();
        let r = &mut self.report;
        r.pairs.reserve(pairs.saturating_sub(r.pairs.len()));
        // A guarded pair near d_s guards up to four more witness points.
        r.guards.reserve((5 * pairs).saturating_sub(r.guards.len()));
        r.events
            .reserve((2 * pairs + 4 * n + 8).saturating_sub(r.events.len()));
        self.ws.reserve(5 * pairs + self_pairs + 5 * n);
        self.selector.reserve(pairs, count);
        self.escape.reserve(&self.robot, count);
        self.watch.reserve(pairs, self_pairs);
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

    /// The parameters (the policy's threshold resolved for the robot's size).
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
        self.escape.reset();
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
        self.selector.redundancy()
    }

    /// The candidate collider pairs still checked for self-collision.
    pub fn self_collision_candidates(&self) -> &[(usize, usize)] {
        self.self_collision.candidates()
    }

    /// One control tick at time `t` (s) and measured posture `q` (chain order), toward
    /// `target`, among `obstacles` (their current poses and twists).
    ///
    /// ```
    /// use assur::{Controller, Params, Target};
    /// use assur::world::{MeshMode, Obstacle, Geometry, RobotGeometry};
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
    /// assert!(command.clearance.is_some_and(|d| d < 0.0)); // the tip is inside the ball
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
        solve::rest_bias(&self.params, &self.rest, q, &mut self.ws.bias);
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
        // The self pairs first: nothing of the obstacles' selection reads them.
        self.collect_self_guards()?;
        let at = At {
            robot: &self.robot,
            params: &self.params,
            k: &self.data,
            dt: 0.0,
            evaluation: Evaluation::Step,
        };
        let mut free = free_motion(&at, &self.selector, &self.report, target, obstacles, &mut self.ws)?;
        // The escape (DESIGN §4): searched when due, scaled to the headroom the free motion
        // leaves, then part of the preferred rates of every solve of the step.
        self.report.escape = None;
        if self.params.method == Method::Annihilator && self.selector.redundancy() > 0 {
            let a = &self.params.avoidance;
            // The step's smallest moving-link distance (the escape's staying, obstacles still).
            let now = self.report.nearest_moving(&self.robot);
            self.escape.update(
                t,
                &self.robot,
                &self.shapes,
                (q, now, &target.rates),
                (obstacles, self.self_collision.candidates()),
                a,
            )?;
            if self.escape.active() {
                let ws = &mut self.ws;
                self.escape
                    .set_scale(a.escape.speed, &ws.bias, &ws.free_x, &ws.velocity_limits);
                self.escape.apply(a.escape.speed, &mut ws.bias);
                self.report.escape = self.escape.report();
                free = free_motion(&at, &self.selector, &self.report, target, obstacles, ws)?;
            }
        }
        // An escape keeps one direction of the self-motion from the chains.
        self.selector
            .reserve_for_escape(usize::from(self.report.escape.is_some()));
        let factored = matches!(free.motion, FreeMotion::Factored { .. });
        self.selector
            .select_chains(&at, &mut self.report, obstacles, &mut self.ws, factored);
        self.selector.collect_guards(
            &at,
            &mut self.report,
            obstacles,
            &mut self.distances,
            &self.shapes,
        );
        let evaluated = solve::evaluate(&at, &mut self.report, free, &mut self.ws, &mut self.qdot)?;
        // The escape ranks below the task: a step whose task yielded while escaping stops the
        // escape until the next search.
        if self.report.escape.is_some() && matches!(evaluated.outcome, Outcome::Relaxed { .. }) {
            self.escape.yield_to_task();
        }
        self.verdict = self.watch.finish(
            &self.robot,
            &self.params,
            &self.data,
            &mut self.report,
            &evaluated,
        );
        Ok(self.last())
    }

    /// The command of the last [`Controller::step`] again (before the first: zero rates,
    /// `Regular`, `Tracking`, an empty report).
    pub fn last(&self) -> Command<'_> {
        Command {
            qdot: &self.qdot,
            status: self.verdict.status,
            regime: self.verdict.regime,
            clearance: self.verdict.clearance,
            monitor: self.verdict.monitor,
            report: &self.report,
        }
    }

    /// The rates at time `t` and posture `q` with the chains and guards of the last
    /// [`Controller::step`] frozen, written into `out` (for an integrator's intermediate
    /// stages).
    pub fn stage(&mut self, t: f64, q: &[f64], target: &Target, out: &mut [f64]) -> Result<(), ControlError> {
        check_target(target)?;
        self.robot.check_vector("out", out)?;
        self.robot.update(q, &mut self.stage_data)?;
        solve::rest_bias(&self.params, &self.rest, q, &mut self.ws.bias);
        if self.report.escape.is_some() {
            self.escape
                .apply(self.params.avoidance.escape.speed, &mut self.ws.bias);
        }
        let at = At {
            robot: &self.robot,
            params: &self.params,
            k: &self.stage_data,
            dt: t - self.step_time,
            evaluation: Evaluation::Stage,
        };
        // One chain making the extended system square: the free motion comes out of that
        // system's own factor.
        let defer = self.params.method == Method::Annihilator
            && self.report.chains.len() == 1
            && self.params.mask.count() + 1 == self.robot.dof();
        let free = solve::free_solve(&at, target, &mut self.ws, defer)?;
        solve::evaluate(&at, &mut self.report, free, &mut self.ws, out)?;
        Ok(())
    }

    /// Self-collision (DESIGN §4): the candidate pairs within reach are measured, and each
    /// gets a guard `nᵀ(J_a − J_b) q̇ ≥ bound(d)` about `self_safety_distance`. At the first
    /// step, pairs already closer than that are dropped (touching by design).
    fn collect_self_guards(&mut self) -> Result<(), ControlError> {
        let report = &mut self.report;
        report.self_pairs.clear();
        report.self_guards.clear();
        self.self_collision.measure(
            &self.robot,
            &self.shapes,
            &self.data.q,
            &self.params.avoidance,
            &self.distances,
            &mut report.self_pairs,
        )?;
        if self.params.method != Method::Annihilator {
            return Ok(());
        }
        let (robot, data) = (&self.robot, &self.data);
        let local = |link, point: &Vector3<f64>| {
            robot
                .link_pose(data, link)
                .inverse_transform_point(&(*point).into())
                .coords
        };
        for p in &report.self_pairs {
            report.self_guards.push(SelfGuard {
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
}

/// The task's error and rates at the step, and its free motion into `ws.free_x`. When one
/// chain makes the extended system square and the last step's one chain is still a
/// candidate ([`Selector::speculative_pair`]), that pair's system is factored first: the
/// free motion comes out of its factor, and when selection gives the pair its chain again
/// (nearly every step of a run), that factor solves the step too, one factorisation instead
/// of the free solve's and the extended system's. Otherwise, or when that system is not
/// regular, the free solve.
fn free_motion(
    at: &At,
    selector: &Selector,
    report: &Report,
    target: &Target,
    obstacles: &[Obstacle],
    ws: &mut Workspace,
) -> Result<Free, ControlError> {
    let speculative = selector.speculative_pair(at.robot, at.params, &report.pairs);
    let mut free = solve::free_solve(at, target, ws, speculative.is_some())?;
    if let Some(pair) = speculative {
        let contact = selector.contact(at.robot, at.k, pair, report.pairs[pair], obstacles);
        if let Some((solved, distance)) = solve::factor_chain(at, &free.rates, &contact, ws)? {
            let along = solve::free_along(ws);
            let (xp, w) = (ws.full.x(), &ws.null);
            ws.free_x
                .iter_mut()
                .zip(xp.iter().zip(w))
                .for_each(|(f, (x, wi))| *f = x + along * wi);
            free.motion = FreeMotion::Factored {
                pair,
                solved,
                distance,
            };
            return Ok(free);
        }
    }
    if free.motion == FreeMotion::Deferred {
        solve::free_rows(at, &free.rates, ws);
        free.motion = FreeMotion::Solved(solve::solve_free(at.params, &ws.bias, &mut ws.free)?);
    }
    ws.free_x.copy_from_slice(ws.free.x());
    Ok(free)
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::avoidance::Law;
    use crate::control::constraints::{self, Kind, Source};
    use crate::control::priority::Outcome;
    use crate::io::scene::{self, Scene};
    use crate::sim::{self, Observer, StepView};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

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

    /// The evaluation of the last step of `ctl`.
    fn at_step(ctl: &Controller) -> At<'_> {
        At {
            robot: &ctl.robot,
            params: &ctl.params,
            k: &ctl.data,
            dt: 0.0,
            evaluation: Evaluation::Step,
        }
    }

    /// The rates of a step of `ctl` and its workspace taken out (put it back after), with the
    /// constraint list of the step built.
    fn stepped(
        ctl: &mut Controller,
        t: f64,
        q: &[f64],
        target: &Target,
        obstacles: &[Obstacle],
    ) -> (Vec<f64>, Workspace) {
        let qdot = ctl.step(t, q, target, obstacles).unwrap().qdot.to_vec();
        let mut ws = std::mem::replace(&mut ctl.ws, Workspace::new(&ctl.robot, 0));
        ws.constraints.build(
            &at_step(ctl),
            &Source {
                full: &ws.full,
                report: &ctl.report,
            },
            &ws.chain_distance,
        );
        (qdot, ws)
    }

    /// A step with a chain, a guard or a self guard.
    fn guarded(r: &Report) -> bool {
        !(r.chains.is_empty() && r.guards.is_empty() && r.self_guards.is_empty())
    }

    /// The constraint list's check says "met" exactly when the prioritised solve, given the
    /// rows the list writes, returns the rates unchanged: at guarded steps of three scenes
    /// (chains, guards with witness points, self guards, position limits), for the step's
    /// rates and rates pushed toward and across the constraints.
    #[test]
    fn the_check_agrees_with_the_prioritised_solve() {
        let (mut met, mut missed) = (0, 0);
        for name in ["p6r_plane", "iiwa_boxes_spheres", "iiwa_self_collision"] {
            let path = format!("{}/scenes/{name}.toml", env!("CARGO_MANIFEST_DIR"));
            let s = scene::load(&path).unwrap();
            let (seen, mut ctl) = replay(&s, 25, guarded, 5);
            let n = ctl.robot.dof();
            for (t, q, obstacles) in &seen {
                let (qdot, mut ws) = stepped(&mut ctl, *t, q, &s.trajectory.sample(*t), obstacles);
                let at = at_step(&ctl);
                for trial in 0..40 {
                    let f = trial as f64;
                    let x: Vec<f64> = (0..n)
                        .map(|j| qdot[j] * (1.0 + 0.02 * f) + 0.01 * f * ((j as f64 + 1.0) * (f + 0.3)).sin())
                        .collect();
                    let src = Source {
                        full: &ws.full,
                        report: &ctl.report,
                    };
                    let quick = ws.constraints.all_met(&at, &src, &x);
                    ws.constraints.write(&at, &src, &mut ws.prio);
                    let solved =
                        ws.prio
                            .solve(ws.free.matrix(), ws.free.rhs(), &x, &ws.velocity_limits, None);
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
                ctl.ws = ws;
            }
        }
        assert!(met >= 100 && missed >= 100, "{met} met, {missed} not");
    }

    /// For each kind of constraint (chain cap, obstacle guard, self guard, joint box), the
    /// check of one constraint agrees with the row and bound the list writes for the
    /// prioritised solve, at random postures near the guarded steps of three scenes and for
    /// random rates on both sides of each constraint.
    #[test]
    fn each_constraint_kind_checks_what_its_row_says() {
        let mut rng = ChaCha8Rng::seed_from_u64(23);
        // Per kind: (met, not met).
        let mut seen = [(0usize, 0usize); 4];
        for name in [
            "p6r_plane",
            "iiwa_boxes_spheres",
            "iiwa_self_collision",
            "p6r_task_locked_link",
        ] {
            let path = format!("{}/scenes/{name}.toml", env!("CARGO_MANIFEST_DIR"));
            let s = scene::load(&path).unwrap();
            let (samples, mut ctl) = replay(&s, 40, guarded, 3);
            let n = ctl.robot.dof();
            for (t, q, obstacles) in &samples {
                let q: Vec<f64> = q.iter().map(|v| v + rng.random_range(-0.02..0.02)).collect();
                let (qdot, mut ws) = stepped(&mut ctl, *t, &q, &s.trajectory.sample(*t), obstacles);
                let at = at_step(&ctl);
                let src = Source {
                    full: &ws.full,
                    report: &ctl.report,
                };
                ws.constraints.write(&at, &src, &mut ws.prio);
                let rows = ws.prio.len() - 2 * boxes(ws.constraints.list());
                for _ in 0..20 {
                    let spread = rng.random_range(0.0..0.5);
                    let x: Vec<f64> = qdot
                        .iter()
                        .map(|v| v + spread * rng.random_range(-1.0..1.0))
                        .collect();
                    let mut next_box = rows;
                    for i in 0..ws.constraints.list().len() {
                        let kind = ws.constraints.list()[i].kind;
                        let check = constraints::meets_one(&mut ws.constraints, &at, &src, i, &x);
                        let (slot, written) = match kind {
                            Kind::JointBox { .. } => {
                                let both = ws.prio.violation(next_box, &x) <= 0.0
                                    && ws.prio.violation(next_box + 1, &x) <= 0.0;
                                next_box += 2;
                                (3, both)
                            }
                            _ => {
                                let (row, bound) =
                                    constraints::written(&mut ws.constraints, &at, &src, i).unwrap();
                                assert_eq!(&row[..], ws.prio.row(i), "{name}: row {i} of {kind:?}");
                                let slot = match kind {
                                    Kind::Chain { .. } => 0,
                                    Kind::Guard { .. } => 1,
                                    _ => 2,
                                };
                                let equality = ws.constraints.list()[i].equality;
                                (
                                    slot,
                                    crate::control::priority::is_met(
                                        bound,
                                        equality,
                                        crate::control::linalg::dot(&row, &x),
                                    ),
                                )
                            }
                        };
                        assert_eq!(check, written, "{name} t = {t}: constraint {i} ({kind:?})");
                        if check {
                            seen[slot].0 += 1;
                        } else {
                            seen[slot].1 += 1;
                        }
                    }
                }
                ctl.ws = ws;
                let _ = n;
            }
        }
        for (kind, (met, not)) in ["chain", "guard", "self guard", "joint box"].iter().zip(seen) {
            assert!(met >= 10 && not >= 10, "{kind}: {met} met, {not} not met");
        }
    }

    fn boxes(list: &[constraints::Constraint]) -> usize {
        list.iter()
            .filter(|c| matches!(c.kind, Kind::JointBox { .. }))
            .count()
    }

    /// The step and stage rates with the free motion deferred to the extended system's factor
    /// equal those of the two solves (free motion, then the extended system with its `ż_c`),
    /// at steps of the seed's scene and postures near them.
    #[test]
    fn a_deferred_free_motion_gives_the_rates_of_two_solves() {
        for law in [Law::Damper, Law::Track] {
            deferred_equals_two_solves(law);
        }
    }

    /// The rates of the two solves (the free motion, then the extended system with its
    /// `ż_c`) into `out`, at the posture of the last stage (`stage`) or step, `dt` after it.
    fn two_solves(ctl: &mut Controller, stage: bool, target: &Target, dt: f64, out: &mut [f64]) {
        let at = At {
            robot: &ctl.robot,
            params: &ctl.params,
            k: if stage { &ctl.stage_data } else { &ctl.data },
            dt,
            evaluation: Evaluation::Stage,
        };
        let free = solve::free_solve(&at, target, &mut ctl.ws, false).unwrap();
        solve::evaluate(&at, &mut ctl.report, free, &mut ctl.ws, out).unwrap();
    }

    /// [`a_deferred_free_motion_gives_the_rates_of_two_solves`] for one law (the track law's
    /// chain is an equality among the constraints).
    fn deferred_equals_two_solves(law: Law) {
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
            if ctl.ws.deferred {
                reused += usize::from(ctl.ws.reused);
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
            if !ctl.ws.deferred {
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
