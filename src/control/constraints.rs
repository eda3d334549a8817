//! The constraints of one evaluation as values (DESIGN §3, "Constraints as values"; §4,
//! "Priority"): each chain's cap, each obstacle guard, each self-collision guard and each
//! joint's position box is one [`Constraint`] that owns its bound (its rate law, evaluated
//! once when the list is built) and knows its row. The feasibility check of the exact rates,
//! the rows written for the prioritised solve, the binding flags of the report and the count
//! of binding limits all iterate the one list, so a law is written once.
//!
//! A constraint reads `a q̇ ≥ bound` (`= bound` for an equality chain); a box reads
//! `lower ≤ q̇_j ≤ upper`.

use nalgebra::Vector3;

use crate::control::avoidance::{self, Law};
use crate::control::dense::DenseSolver;
use crate::control::evaluation::At;
use crate::control::extended as rows;
use crate::control::linalg::dot;
use crate::control::priority::{self, Outcome, Prioritised};
use crate::control::report::{Chain, Report};
use crate::kinematics::LinkId;

/// A bound the prioritised solve counts as binding when the rates miss it by less than this
/// (m/s or rad/s): on the constraint, within round-off.
const BINDING: f64 = -1e-7;

/// What a constraint constrains: its row.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Kind {
    /// Collision chain `index`: its row of the extended system, row `task_rows + index` of
    /// the factored system.
    Chain {
        /// The chain, in [`Report::chains`].
        index: usize,
        /// Its row in the extended system.
        row: usize,
    },
    /// An obstacle guard `nᵀJ_p q̇ ≥ bound` at the attachment `point` (at the posture
    /// evaluated) of the guard's link, along its normal.
    Guard {
        /// The guard, in [`Report::guards`].
        index: usize,
        point: Vector3<f64>,
    },
    /// A self-collision guard `nᵀ(J_a(p_a) − J_b(p_b)) q̇ ≥ bound` (the links and the normal
    /// the guard's).
    SelfGuard {
        /// The guard, in [`Report::self_guards`].
        index: usize,
        point_a: Vector3<f64>,
        point_b: Vector3<f64>,
    },
    /// A joint's position limits as a damper in joint space: `bound ≤ q̇_joint ≤ upper`.
    JointBox {
        /// The joint.
        joint: usize,
        /// The upper side (the lower is the constraint's bound).
        upper: f64,
    },
}

/// Where the constraints' rows come from: the factored extended system (the chains' rows)
/// and the step's report (each guard's link and normal).
#[derive(Clone, Copy)]
pub(crate) struct Source<'a> {
    pub full: &'a DenseSolver,
    pub report: &'a Report,
}

/// One constraint of an evaluation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Constraint {
    /// Its row.
    pub kind: Kind,
    /// `a q̇ ≥ bound` (or `=`); a box's lower side. A guard's positive bound (a push back
    /// out) is capped by its row's norm when the row is known ([`Scratch::restore_rate`]).
    pub bound: f64,
    /// Whether it is an equality (a chain of the `hold` or `track` law).
    pub equality: bool,
}

/// The bound of chain `c` at distance `d` (at the posture evaluated) whose extended-system
/// right-hand side is `rhs`: `(bound, equality)`. A chain weakened by its authority ramp is
/// held by its pair's guard law only; the damper's by its cap line (DESIGN §4); the other
/// laws' as the equality they command.
fn chain_bound(at: &At, c: &Chain, d: f64, rhs: f64) -> (f64, bool) {
    let a = &at.params.avoidance;
    if avoidance::strength(c.authority) < 1.0 {
        (a.guard_bound(d) + c.contact.obstacle_rate, false)
    } else if a.law == Law::Damper {
        (a.cap(d) + c.contact.obstacle_rate, false)
    } else {
        (rhs, true)
    }
}

/// The constraint list of an evaluation and the buffers its checks use; nothing allocates
/// after [`Constraints::reserve`].
#[derive(Debug)]
pub(crate) struct Constraints {
    list: Vec<Constraint>,
    scratch: Scratch,
}

/// What the checks of the constraints use besides the list.
#[derive(Debug)]
struct Scratch {
    /// A push back out (a positive guard bound) is asked at most at `restore_rate |a|²`:
    /// `v_min / L`, the slowest finite velocity limit (at most 10 rad/s) over the chain's
    /// length. A pair on a link with a full lever arm (`|a| ~ L`) may be pushed out at about
    /// `v_min |a|`; one that no joint moves, or hardly, is only kept from going deeper
    /// instead of taking the whole task with it.
    restore_rate: f64,
    /// A row, and a second one (a self guard's other link), `n` long.
    row: Vec<f64>,
    other: Vec<f64>,
    /// The links' twists under the rates checked, by body (`n + 1`).
    twists: Vec<[f64; 6]>,
}

impl Constraints {
    /// An empty list for `n` joints, whose guards push back out at most at `restore_rate |a|²`.
    pub fn new(n: usize, restore_rate: f64) -> Self {
        Constraints {
            list: Vec::with_capacity(5 * n),
            scratch: Scratch {
                restore_rate,
                row: vec![0.0; n],
                other: vec![0.0; n],
                twists: vec![[0.0; 6]; n + 1],
            },
        }
    }

    /// Room for `count` constraints.
    pub fn reserve(&mut self, count: usize) {
        self.list.reserve(count.saturating_sub(self.list.len()));
    }

    /// The constraints built last.
    #[cfg(test)]
    pub fn list(&self) -> &[Constraint] {
        &self.list
    }

    /// The constraints of the evaluation `at`, in the order the prioritised solve numbers
    /// them: the chains (rows of `src.full`, their distances `chain_distance`), the guards, the
    /// self guards, then each joint's position box (`q̇ ≥ −(q − q_lo)/τ`, `q̇ ≤ (q_hi − q)/τ`).
    pub fn build(&mut self, at: &At, src: &Source, chain_distance: &[f64]) {
        let (report, full) = (src.report, src.full);
        let (robot, k, a) = (at.robot, at.k, &at.params.avoidance);
        let task_rows = at.params.mask.count();
        self.list.clear();
        for (index, c) in report.chains.iter().enumerate() {
            let row = task_rows + index;
            let (bound, equality) = chain_bound(at, c, chain_distance[index], full.rhs()[row]);
            self.list.push(Constraint {
                kind: Kind::Chain { index, row },
                bound,
                equality,
            });
        }
        for (index, g) in report.guards.iter().enumerate() {
            let (point, d) = g.contact.at(robot, k, at.dt);
            self.list.push(Constraint {
                kind: Kind::Guard { index, point },
                bound: a.guard_bound(d) + g.contact.obstacle_rate,
                equality: false,
            });
        }
        for (index, g) in report.self_guards.iter().enumerate() {
            let (point_a, point_b, d) = g.at(robot, k);
            self.list.push(Constraint {
                kind: Kind::SelfGuard {
                    index,
                    point_a,
                    point_b,
                },
                bound: a.guard_bound_above(d, a.self_safety_distance),
                equality: false,
            });
        }
        for (joint, j) in robot.joints.iter().enumerate() {
            let (lo, hi) = (j.limits.lower, j.limits.upper);
            if lo.is_finite() && hi.is_finite() && hi > lo {
                let q = k.q[joint];
                self.list.push(Constraint {
                    kind: Kind::JointBox {
                        joint,
                        upper: (hi - q) / a.guard_horizon,
                    },
                    bound: -(q - lo) / a.guard_horizon,
                    equality: false,
                });
            }
        }
    }

    /// Whether the rates `x` meet every constraint built, as the prioritised solve would
    /// find (it would return them unchanged).
    pub fn all_met(&mut self, at: &At, src: &Source, x: &[f64]) -> bool {
        rows::body_twists(at.k, x, &mut self.scratch.twists);
        let scratch = &mut self.scratch;
        self.list.iter().all(|c| scratch.meets(at, src, c, x))
    }

    /// Writes every constraint built into `prio` (cleared first), in the list's order: the
    /// rows, each guard's push back out capped, then the boxes.
    pub fn write(&mut self, at: &At, src: &Source, prio: &mut Prioritised) {
        prio.clear();
        for c in &self.list {
            if let Kind::JointBox { joint, upper } = c.kind {
                prio.push_box(joint, c.bound, upper);
                continue;
            }
            let row = prio.push(c.bound, c.equality);
            write_row(at, src, c, row, &mut self.scratch.other);
            if !matches!(c.kind, Kind::Chain { .. }) {
                prio.cap_last(self.scratch.restore_rate);
            }
        }
    }

    /// After the prioritised solve wrote its rates `x` (`outcome`): marks in `report` the
    /// guards and self guards that bind (at the step, `mark`), and returns how many sides of
    /// the joints' position boxes bind.
    pub fn binding(
        &self,
        prio: &Prioritised,
        x: &[f64],
        outcome: Outcome,
        report: Option<&mut Report>,
    ) -> usize {
        if outcome == Outcome::Exact {
            if let Some(report) = report {
                report.guards.iter_mut().for_each(|g| g.binding = false);
                report.self_guards.iter_mut().for_each(|g| g.binding = false);
            }
            return 0;
        }
        let mut limits = 0;
        let mut report = report;
        for (i, c) in self.list.iter().enumerate() {
            let binding = || prio.violation(i, x) > BINDING;
            match (c.kind, report.as_deref_mut()) {
                (Kind::Guard { index, .. }, Some(r)) => r.guards[index].binding = binding(),
                (Kind::SelfGuard { index, .. }, Some(r)) => r.self_guards[index].binding = binding(),
                (Kind::JointBox { joint, upper }, _) => {
                    limits += usize::from(priority::miss(c.bound, false, x[joint]) > BINDING)
                        + usize::from(priority::miss(-upper, false, -x[joint]) > BINDING);
                }
                _ => {}
            }
        }
        limits
    }
}

impl Scratch {
    /// Whether the rates `x` meet constraint `c`, as the prioritised solve tests it, with the
    /// links' twists under `x` in `self.twists`. A guard that only holds the line (bound ≤ 0)
    /// is checked from the twists, `n·(V + Ω × p)`, without writing its row; a push back out
    /// needs the row for its cap.
    fn meets(&mut self, at: &At, src: &Source, c: &Constraint, x: &[f64]) -> bool {
        let (robot, twists) = (at.robot, &self.twists);
        let rate = |link: LinkId, p: &Vector3<f64>, normal: &Vector3<f64>| {
            rows::normal_rate(robot, twists, link, p, normal)
        };
        match c.kind {
            Kind::Chain { row, .. } => priority::is_met(c.bound, c.equality, dot(src.full.row(row), x)),
            Kind::JointBox { joint, upper } => {
                priority::is_met(c.bound, false, x[joint]) && priority::is_met(-upper, false, -x[joint])
            }
            Kind::Guard { index, point } if c.bound <= 0.0 => {
                let g = &src.report.guards[index].contact;
                priority::is_met(c.bound, false, rate(g.link, &point, &g.normal))
            }
            Kind::SelfGuard {
                index,
                point_a,
                point_b,
            } if c.bound <= 0.0 => {
                let g = &src.report.self_guards[index];
                let value = rate(g.a, &point_a, &g.normal) - rate(g.b, &point_b, &g.normal);
                priority::is_met(c.bound, false, value)
            }
            Kind::Guard { .. } | Kind::SelfGuard { .. } => {
                write_row(at, src, c, &mut self.row, &mut self.other);
                let bound = c.bound.min(self.restore_rate * dot(&self.row, &self.row));
                priority::is_met(bound, false, dot(&self.row, x))
            }
        }
    }
}

/// Writes the row of constraint `c` (not a box) into `row`, `other` as scratch: a chain's
/// from the extended system, a guard's `nᵀJ_p`, a self guard's `nᵀ(J_a − J_b)`.
fn write_row(at: &At, src: &Source, c: &Constraint, row: &mut [f64], other: &mut [f64]) {
    let (robot, k) = (at.robot, at.k);
    match c.kind {
        Kind::Chain { row: r, .. } => row.copy_from_slice(src.full.row(r)),
        Kind::Guard { index, point } => {
            let g = &src.report.guards[index].contact;
            rows::normal_row(robot, k, g.link, &point, &g.normal, row)
        }
        Kind::SelfGuard {
            index,
            point_a,
            point_b,
        } => {
            let g = &src.report.self_guards[index];
            rows::normal_row(robot, k, g.a, &point_a, &g.normal, row);
            rows::normal_row(robot, k, g.b, &point_b, &g.normal, other);
            row.iter_mut().zip(other.iter()).for_each(|(r, x)| *r -= x);
        }
        Kind::JointBox { .. } => unreachable!("a box has no row"),
    }
}

/// The row of constraint `i` of the list built last, written as [`Constraints::write`] writes
/// it (`None` for a box), with its bound as the solve reads it (a push back out capped).
#[cfg(test)]
pub(crate) fn written(cs: &mut Constraints, at: &At, src: &Source, i: usize) -> Option<(Vec<f64>, f64)> {
    let c = cs.list[i];
    if matches!(c.kind, Kind::JointBox { .. }) {
        return None;
    }
    let mut row = vec![0.0; at.robot.dof()];
    let mut other = vec![0.0; at.robot.dof()];
    write_row(at, src, &c, &mut row, &mut other);
    let bound = match c.kind {
        Kind::Chain { .. } => c.bound,
        _ if c.bound > 0.0 => c.bound.min(cs.scratch.restore_rate * dot(&row, &row)),
        _ => c.bound,
    };
    Some((row, bound))
}

/// Whether constraint `i` of the list built last is met by `x`, as [`Constraints::all_met`]
/// checks it.
#[cfg(test)]
pub(crate) fn meets_one(cs: &mut Constraints, at: &At, src: &Source, i: usize, x: &[f64]) -> bool {
    rows::body_twists(at.k, x, &mut cs.scratch.twists);
    cs.scratch.meets(at, src, &cs.list[i], x)
}
