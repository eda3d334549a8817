//! The solve of one evaluation (a step, or an integrator's stage): the free motion (the
//! task alone), the extended system with the collision chains (Eq. 18), the one-chain system
//! solved from a single factor, the constraints checked and, when one binds, the prioritised
//! solve; then the velocity limits.
//!
//! ```text
//! free motion   J q̇ = v nearest to the rest bias     (or deferred to the one-chain factor)
//! chains        [J; nᵀJ_p] q̇ = [v; ż_c]               ż_c from the free motion (law)
//! constraints   the list built, checked on q̇         (prioritised solve when one binds)
//! limits        the whole q̇ scaled to the velocity limits
//! ```

use crate::control::avoidance::{self, Avoidance};
use crate::control::constraints::{Constraints, Source};
use crate::control::dense::{DenseSolver, MAX_DOF, Solved};
use crate::control::evaluation::At;
use crate::control::extended::{self as rows, TaskRows};
use crate::control::linalg::dot;
use crate::control::priority::Outcome;
use crate::control::report::{Chain, Contact, Report};
use crate::control::task::{Target, task_rates_from_error};
use crate::control::workspace::Workspace;
use crate::control::{ControlError, Method, Params};
use crate::davies::solver::Status;
use crate::kinematics::Robot;
use crate::spatial::screw;

/// How the free motion (the task alone, nearest to the rest bias) was obtained.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum FreeMotion {
    /// Solved from the task rows written into the workspace's free solver.
    Solved(Solved),
    /// Not yet: the one chain's square system will give it (see [`deferred_chain`]).
    Deferred,
    /// From the one-chain system of pair `pair` factored at the step (`solved`, the chain at
    /// `distance`): that factor solves the step too if selection keeps the pair.
    Factored {
        /// The pair, in the report's pairs.
        pair: usize,
        /// The factored system's solve.
        solved: Solved,
        /// The chain's distance at the step.
        distance: f64,
    },
}

/// The task at the posture evaluated: its pose error and rates (feed-forward plus feedback),
/// and how its free motion was obtained.
pub(crate) struct Free {
    pub error: screw::Screw,
    pub rates: [f64; 6],
    pub motion: FreeMotion,
}

/// The rates of one evaluation, and what the step reports of them.
pub(crate) struct Evaluated {
    pub solved: Solved,
    /// The pose error `[ω; v]` at the evaluated posture.
    pub error: screw::Screw,
    pub velocity_scale: Option<(usize, f64)>,
    /// How the prioritised solve went (`Exact` when nothing bound).
    pub outcome: Outcome,
    /// The task rates' norm, for the relaxation test.
    pub rates_norm: f64,
    /// Sides of the position-limit boxes that bind.
    pub limits_binding: usize,
}

/// The task's error and rates at the posture of `at`; its rows written and solved now unless
/// `defer` (then [`FreeMotion::Deferred`]).
pub(crate) fn free_solve(
    at: &At,
    target: &Target,
    ws: &mut Workspace,
    defer: bool,
) -> Result<Free, ControlError> {
    let error = screw::pose_error(&at.robot.tip_pose(at.k), &target.pose);
    let rates = task_rates_from_error(target, &error, at.params.gain);
    ws.free_written = false;
    let motion = if defer {
        FreeMotion::Deferred
    } else {
        free_rows(at, &rates, ws);
        FreeMotion::Solved(solve_free(at.params, &ws.bias, &mut ws.free)?)
    };
    Ok(Free { error, rates, motion })
}

/// Writes the task rows for the task rates `rates` at the posture of `at` into `ws.free`,
/// unless they already are.
pub(crate) fn free_rows(at: &At, rates: &[f64; 6], ws: &mut Workspace) {
    if !ws.free_written {
        ws.free.reset(at.params.mask.count());
        rows::task_rows(
            at.robot,
            at.k,
            &at.params.mask,
            TaskRows::PointVelocity,
            rates,
            &mut ws.free,
        );
        ws.free_written = true;
    }
}

/// The minimum-norm (nearest to `bias`) solution of the task rows written in `free`.
pub(crate) fn solve_free(
    params: &Params,
    bias: &[f64],
    free: &mut DenseSolver,
) -> Result<Solved, ControlError> {
    solve_biased(free, bias, |f| f.solve_rates(&params.policy))
        .map_err(|_| ControlError::NonFinite("task rows"))
}

/// The rest objective's rates `k (q_rest − q)` (zero when off, and for the baselines).
pub(crate) fn rest_bias(params: &Params, rest: &[f64], q: &[f64], bias: &mut [f64]) {
    let on = params.method == Method::Annihilator && params.rest_gain > 0.0;
    for ((b, r), q) in bias.iter_mut().zip(rest).zip(q) {
        *b = if on { params.rest_gain * (r - q) } else { 0.0 };
    }
}

/// Solves `A x = b` as the solution nearest to `bias` rather than to 0 (the minimum-norm
/// solution of `A y = b − A bias`, plus `bias`): the rest objective projected into what the
/// rows leave free, without touching what they impose. A square system is unchanged.
fn solve_biased(
    kernel: &mut DenseSolver,
    bias: &[f64],
    solve: impl FnOnce(&mut DenseSolver) -> Result<Solved, usize>,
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

/// The rates at the posture of `at` from the free motion `free` and the chains of `report`,
/// written into `out`: the method's solve, the constraints (the annihilator method only) and
/// the velocity limits. At the step, records each chain's `ż_c` and which guards bind.
pub(crate) fn evaluate(
    at: &At,
    report: &mut Report,
    free: Free,
    ws: &mut Workspace,
    out: &mut [f64],
) -> Result<Evaluated, ControlError> {
    let Free { error, rates, motion } = free;
    // A deferred free motion: the one chain's rates from the square system's own factor.
    let deferred = match motion {
        FreeMotion::Solved(_) => None,
        _ => deferred_chain(at, &rates, motion, &mut report.chains, ws, out)?,
    };
    let one_factor = deferred.is_some();
    ws.deferred = one_factor;
    let solved = match (deferred, motion) {
        (Some(solved), _) => solved,
        (None, FreeMotion::Solved(solved_free)) => {
            solve_rates(at, &mut report.chains, &rates, solved_free, ws, out)?
        }
        // Deferred, but the extended system is not regular: the free motion after all.
        (None, _) => {
            free_rows(at, &rates, ws);
            let solved_free = solve_free(at.params, &ws.bias, &mut ws.free)?;
            solve_rates(at, &mut report.chains, &rates, solved_free, ws, out)?
        }
    };
    let (outcome, limits_binding) = if at.params.method == Method::Annihilator {
        enforce(at, report, &rates, ws, out, (solved.status, one_factor))
    } else {
        (Outcome::Exact, 0)
    };
    let velocity_scale = velocity_limit(at.robot, out);
    Ok(Evaluated {
        solved,
        error,
        velocity_scale,
        outcome,
        rates_norm: rates.iter().map(|v| v * v).sum::<f64>().sqrt(),
        limits_binding,
    })
}

/// A rate within this share beyond its velocity limit is at the limit: the prioritised solve
/// keeps the limits as constraints, to rounding (a rate 1 ulp over it was scaled by
/// 0.9999999999999999 and reported as the limit binding).
const AT_LIMIT: f64 = 1e-9;

/// Velocity limits: the whole rate vector `out` scaled so the task direction is kept.
/// Returns the joint that binds and the scale, if one does. A rate beyond its limit by no
/// more than [`AT_LIMIT`] of it is set to the limit instead.
fn velocity_limit(robot: &Robot, out: &mut [f64]) -> Option<(usize, f64)> {
    let mut velocity_scale = None;
    for (i, joint) in robot.joints.iter().enumerate() {
        let limit = joint.limits.velocity;
        if out[i].abs() > limit && out[i].abs() <= limit * (1.0 + AT_LIMIT) {
            out[i] = limit.copysign(out[i]);
        }
        // Only a rate beyond its limit is divided (`s < 1` exactly then).
        if out[i].abs() > limit {
            let s = limit / out[i].abs();
            if s < 1.0 && velocity_scale.is_none_or(|(_, best)| s < best) {
                velocity_scale = Some((i, s));
            }
        }
    }
    if let Some((_, s)) = velocity_scale {
        out.iter_mut().for_each(|v| *v *= s);
    }
    velocity_scale
}

/// The rates at the posture of `at` from the free motion solved in `ws.free` (`solved_free`)
/// and the frozen chains, by the method of the parameters, into `out` (before the constraints
/// and the velocity limits). At the step, records each chain's `ż_c` and completes the
/// monitor of the system that decides.
fn solve_rates(
    at: &At,
    chains: &mut [Chain],
    rates: &[f64; 6],
    mut solved_free: Solved,
    ws: &mut Workspace,
    out: &mut [f64],
) -> Result<Solved, ControlError> {
    let params = at.params;
    // The monitor is computed for the system that decides the step's rates, at the step only.
    if at.at_step() && (params.method != Method::Annihilator || chains.is_empty()) {
        ws.free.complete_monitor(&mut solved_free);
    }
    match params.method {
        Method::Annihilator if !chains.is_empty() => chains_solve(at, chains, rates, ws, out),
        method => {
            out.copy_from_slice(ws.free.x());
            if method == Method::GradientProjection {
                gradient_step(at, chains.first(), ws, out);
            }
            Ok(solved_free)
        }
    }
}

/// The gradient-projection baseline: the clearance gradient of the nearest pair's `chain`,
/// projected out of the task's row space and ramped by its distance, added to `out`.
fn gradient_step(at: &At, chain: Option<&Chain>, ws: &mut Workspace, out: &mut [f64]) {
    let Some(c) = chain else {
        return;
    };
    let a = &at.params.avoidance;
    let d = contact_row(at, &c.contact, &mut ws.gradient);
    let activation = ((a.influence_distance - d) / (a.influence_distance - a.safety_distance)).max(0.0);
    if ws.free.project_out_row_space(&mut ws.gradient) {
        let g = at.params.gradient_gain * activation;
        out.iter_mut()
            .zip(ws.gradient.iter())
            .for_each(|(o, gi)| *o += gi * g);
    }
}

/// Writes the row `nᵀJ_p` of the frozen `contact` at the posture of `at` into `row`; returns
/// the contact's distance there.
fn contact_row(at: &At, contact: &Contact, row: &mut [f64]) -> f64 {
    let (point, d) = contact.at(at.robot, at.k, at.dt);
    rows::normal_row(at.robot, at.k, contact.link, &point, &contact.normal, row);
    d
}

/// The extended system `[J; nᵀJ_p] q̇ = [v; ż_c]` of the chains (Eq. 18), each `ż_c` from the
/// free motion in `ws.free` by the chain's law, solved into `out`.
fn chains_solve(
    at: &At,
    chains: &mut [Chain],
    rates: &[f64; 6],
    ws: &mut Workspace,
    out: &mut [f64],
) -> Result<Solved, ControlError> {
    let (params, a) = (at.params, &at.params.avoidance);
    let (free, full) = (&ws.free, &mut ws.full);
    let task_rows = params.mask.count();
    full.reset(task_rows + chains.len());
    rows::task_rows(at.robot, at.k, &params.mask, TaskRows::Screw, rates, full);
    for (ci, c) in chains.iter_mut().enumerate() {
        let r = task_rows + ci;
        let d = contact_row(at, &c.contact, full.row_mut(r));
        ws.chain_distance[ci] = d;
        let d_dot_free = dot(full.row(r), free.x()) - c.contact.obstacle_rate;
        let z_rate = chain_rate(a, c, d, d_dot_free);
        full.rhs_mut()[r] = z_rate;
        if at.at_step() {
            c.z_rate = z_rate;
        }
    }
    let step = at.at_step();
    let solved = solve_biased(full, &ws.bias, |f| {
        if step {
            f.solve(&params.policy)
        } else {
            f.solve_rates(&params.policy)
        }
    })
    .map_err(|_| ControlError::NonFinite("chain rows"))?;
    out.copy_from_slice(full.x());
    Ok(solved)
}

/// The commanded normal rate of the attachment of chain `c` at distance `d` whose free motion
/// changes the distance at `d_dot_free`: `ż_c` plus the obstacle's own normal velocity. The
/// chain's strength ramps with its authority (DESIGN §4): a weak chain asks for a blend of
/// its law and the free rate (its pair keeps the last-resort guard).
fn chain_rate(a: &Avoidance, c: &Chain, d: f64, d_dot_free: f64) -> f64 {
    let w = avoidance::strength(c.authority);
    w * a.z_rate(d, d_dot_free) + (1.0 - w) * d_dot_free + c.contact.obstacle_rate
}

/// The rates of an evaluation whose one chain makes the extended system `A = [J; nᵀJ_p]`
/// square, the free motion deferred, from one factorisation of `A` instead of two (the
/// derivation: `docs/solve.md`). The step may reuse the factor [`FreeMotion::Factored`] for
/// the same pair. `None` when there is not exactly one chain or `A` is not regular: the
/// caller solves as usual. At the step, records `ż_c`.
fn deferred_chain(
    at: &At,
    rates: &[f64; 6],
    motion: FreeMotion,
    chains: &mut [Chain],
    ws: &mut Workspace,
    out: &mut [f64],
) -> Result<Option<Solved>, ControlError> {
    let [c] = chains else {
        return Ok(None);
    };
    ws.reused = false;
    let (solved, d) = match motion {
        FreeMotion::Factored {
            pair,
            solved,
            distance,
        } if at.at_step() && pair == c.contact.pair => {
            ws.reused = true;
            (solved, distance)
        }
        _ => match factor_chain(at, rates, &c.contact, ws)? {
            Some(factored) => factored,
            None => return Ok(None),
        },
    };
    ws.chain_distance[0] = d;
    let task_rows = at.params.mask.count();
    let along = free_along(ws);
    let (full, w) = (&mut ws.full, &ws.null);
    let (xp, row) = (full.x(), full.row(task_rows));
    let (row_xp, row_w) = (dot(row, xp), dot(row, w));
    let d_dot_free = row_xp + along * row_w - c.contact.obstacle_rate;
    let z_rate = chain_rate(&at.params.avoidance, c, d, d_dot_free);
    let scale = (z_rate - row_xp) / row_w;
    out.iter_mut()
        .zip(xp.iter().zip(w.iter()))
        .for_each(|(o, (x, wi))| *o = x + scale * wi);
    // The right-hand side the rates solve, as the constraints read it (an equality's bound).
    full.rhs_mut()[task_rows] = z_rate;
    if at.at_step() {
        c.z_rate = z_rate;
    }
    Ok(Some(solved))
}

/// Factors the square extended system `A = [J; nᵀJ_p]` of one chain on `contact` at the
/// posture of `at` into `ws.full`, its chain row at rest: `x_p` in `full.x()`, `w = A⁻¹ e_c`
/// in `ws.null`; with the monitor at the step. Returns the solve and the chain's distance;
/// `None` unless `A` is regular and the task rows alone provably are too, so that the free
/// solve's decision is the same (`docs/solve.md`).
pub(crate) fn factor_chain(
    at: &At,
    rates: &[f64; 6],
    contact: &Contact,
    ws: &mut Workspace,
) -> Result<Option<(Solved, f64)>, ControlError> {
    let params = at.params;
    let task_rows = params.mask.count();
    let full = &mut ws.full;
    full.reset(task_rows + 1);
    rows::task_rows(at.robot, at.k, &params.mask, TaskRows::Screw, rates, full);
    let d = contact_row(at, contact, full.row_mut(task_rows));
    full.rhs_mut()[task_rows] = 0.0;
    // `x_p` and `w` in one pass over the factor.
    let (solved, unit) = full
        .solve_and_unit(&params.policy, at.at_step(), task_rows, &mut ws.null)
        .map_err(|_| ControlError::NonFinite("chain rows"))?;
    if solved.status != Status::Regular || !unit {
        return Ok(None);
    }
    let threshold = params.policy.threshold();
    let tip = at.robot.tip_pose(at.k).translation.vector;
    let free_regular = full.proven_sigma_min() * rows::point_velocity_factor(&params.mask, &tip) >= threshold
        || {
            free_rows(at, rates, ws);
            ws.free.carried_regular(&params.policy)
        };
    if !free_regular {
        return Ok(None);
    }
    Ok(Some((solved, d)))
}

/// How far along `w` the free motion lies from `x_p` (the one-chain factor in `ws.full`):
/// `wᵀ(bias − x_p)/|w|²`.
#[inline]
pub(crate) fn free_along(ws: &Workspace) -> f64 {
    let (xp, w) = (ws.full.x(), &ws.null);
    (dot(w, &ws.bias) - dot(w, xp)) / dot(w, w)
}

/// The last-resort constraints of DESIGN §4 on the exact rates in `out` (the constraint list
/// built at `at`): when `out` meets them all it is left unchanged; else the prioritised solve
/// replaces it, from the solve's `status`, with the task's free direction taken from the
/// one-chain factor when the rates came from it (`one_factor`). Returns how that went and
/// how many sides of the limit boxes bind.
fn enforce(
    at: &At,
    report: &mut Report,
    rates: &[f64; 6],
    ws: &mut Workspace,
    out: &mut [f64],
    (status, one_factor): (Status, bool),
) -> (Outcome, usize) {
    let Workspace {
        constraints,
        full,
        chain_distance,
        ..
    } = ws;
    let src = Source { full, report };
    constraints.build(at, &src, chain_distance);
    let mark = |report: &mut Report, cs: &Constraints, prio, x: &[f64], outcome| {
        let step = at.at_step().then_some(report);
        cs.binding(prio, x, outcome, step)
    };
    // Rates beyond a velocity limit only through their self-motion (the free motion is within
    // the limits): the self-motion gives way within the limits in the prioritised solve,
    // before the task does, instead of the whole vector being scaled down with the task.
    let limits = &ws.velocity_limits;
    let within = |x: &[f64]| x.iter().zip(limits).all(|(v, l)| v.abs() <= *l);
    let boxed = status == Status::Regular && !within(out) && within(&ws.free_x);
    if !boxed && constraints.all_met(at, &src, out) {
        // Nothing binds: the rates stay as solved (the prioritised solve would return them).
        return (
            Outcome::Exact,
            mark(report, &ws.constraints, &ws.prio, out, Outcome::Exact),
        );
    }
    constraints.write(at, &src, &mut ws.prio);
    free_rows(at, rates, ws);
    let outcome = match status {
        Status::Regular => {
            let one_free = task_null(one_factor, &ws.null, &mut ws.free, &mut ws.unit_null);
            let (free, null) = (&ws.free, one_free.then_some(&ws.unit_null[..]));
            let (task, v, limits) = (free.matrix(), free.rhs(), &ws.velocity_limits);
            if boxed {
                ws.prio.solve_boxed(task, v, out, limits, null)
            } else {
                ws.prio.solve(task, v, out, limits, null)
            }
        }
        // Near a singular posture the task is only met in the least-squares sense, with the
        // solver's damping.
        Status::Damped { damping } => {
            let free = &ws.free;
            ws.prio.solve_relaxed(free.matrix(), free.rhs(), out, damping)
        }
        // Stopped: no motion.
        Status::Singular => Outcome::Exact,
    };
    if outcome != Outcome::Exact {
        out.copy_from_slice(ws.prio.x());
    }
    let limits = mark(report, &ws.constraints, &ws.prio, ws.prio.x(), outcome);
    (outcome, limits)
}

/// Writes into `unit` the unit vector spanning the null space of the task rows when they
/// leave one free direction, for the prioritised solve's first stage: `w` of the one-chain
/// factor normalised when the free motion was `deferred` to it, else from the LQ of the free
/// rows in `free`. `false` (nothing written) when there is no such direction.
fn task_null(deferred: bool, w: &[f64], free: &mut DenseSolver, unit: &mut [f64]) -> bool {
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
