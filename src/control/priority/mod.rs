//! The prioritised solve (DESIGN §4, "Priority"): safety before tracking.
//!
//! Given the task rows `J q̇ = v`, the exact solution of the tick `x₀` (the annihilator solve,
//! Eq. 18) and constraint rows `aᵢ q̇ ≥ bᵢ` (collision and joint-limit guards, damper chains)
//! or `aᵢ q̇ = bᵢ` (chains of the `hold` and `track` laws):
//!
//! 1. **Exact task** — `min ½‖q̇ − x₀‖²` subject to `J q̇ = v` and the constraints: the
//!    constraints met by self-motion alone, the task untouched.
//! 2. **Relaxed task**, when 1 has no solution (a constraint in the row space of the task, or
//!    more binding constraints than redundancy) — `min ½‖J q̇ − v‖² + ½μ²‖q̇ − x₀‖²` subject to
//!    the constraints: the task in the least-squares sense in what they leave (μ² = 10⁻³ of the
//!    mean diagonal of `JᵀJ`, only to make the problem strictly convex).
//!
//! Both are strictly convex QPs, solved by a range-space active set: with the working set
//! `W` (rows `A`), `H q̇ = f + Aᵀλ` and `(A H⁻¹ Aᵀ) λ = b_W − A H⁻¹ f`. An inequality whose
//! multiplier turns negative leaves `W`, the most violated one enters, until none is
//! violated. In stage 1, a violated constraint that cannot enter (the working set is full, or
//! it depends on it) is exchanged for an inequality of the working set, the least needed by
//! its multiplier first, when that one is then met; only if none can make room does the task
//! yield. In stage 2 a constraint that would make `A H⁻¹ Aᵀ` singular (dependent on the
//! working set) is set aside; if it stays violated the solve says it did not meet every
//! constraint. When
//! the task leaves one free direction `w` (7 joints and a pose), stage 1 needs no active set:
//! the rates that keep the task are `x₀ + α w`, each constraint bounds α, and the α nearest
//! to 0 is the QP's solution in closed form. When
//! `x₀` already meets every constraint it is returned unchanged: the solve is then exactly
//! the annihilator solve. Nothing allocates after [`Prioritised::reserve`].

mod active_set;

use crate::control::linalg::{cholesky, dot, gram, lower_solve, upper_solve};

/// Relative pivot below which a working set counts as dependent, in the least-squares stage.
const DEPENDENT: f64 = 1e-10;
/// In the exact stage: a constraint whose row has less than this share outside the rows
/// before it (its authority, squared: 1 %) is not met by self-motion, which would need rates
/// 1/authority times larger than the task's; the task yields instead.
const NO_AUTHORITY: f64 = 0.01 * 0.01;
/// Violation tolerated (m/s or rad/s), relative to `1 + |b|`.
const FEASIBLE: f64 = 1e-9;

/// How the prioritised solve went.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Outcome {
    /// `x₀` met every constraint: returned unchanged.
    Exact,
    /// The constraints are met by self-motion; the task is exact.
    SelfMotion,
    /// The task yields: met in the least-squares sense; `residual` = ‖J q̇ − v‖.
    Relaxed {
        /// The task-rate residual.
        residual: f64,
        /// Whether every constraint is met (false: contradictory constraints).
        met: bool,
    },
}

/// Constraint rows and the buffers of the solve, for `n` joints.
#[derive(Clone, Debug)]
pub struct Prioritised {
    n: usize,
    rows: Vec<f64>,
    bound: Vec<f64>,
    equality: Vec<bool>,
    /// Joint-rate bounds `lo ≤ q̇_i ≤ hi` held as `(i, lo, hi)`: the two constraints
    /// `e_i q̇ ≥ lo` and `−e_i q̇ ≥ −hi`, numbered after the rows, never written as rows (a
    /// unit row's `a q̇` is `±q̇_i`, the value its dot product gives).
    boxes: Vec<(usize, f64, f64)>,
    /// Constraints in the working set or set aside in this solve (dependent on the working
    /// set), rows then boxes: those the most violated is not looked for among.
    held: Vec<bool>,
    /// Task rows (m × n) and rates, copied in for the solve.
    task: Vec<f64>,
    rates: Vec<f64>,
    /// Cholesky factor `L` of H (lower, row-major n × n), unless `identity` (H = I); the
    /// unconstrained minimum x_u = H⁻¹ f.
    h_factor: Vec<f64>,
    identity: bool,
    unconstrained: Vec<f64>,
    /// Working set: indices (task rows first as `usize::MAX - r`), their rows whitened by H
    /// (`L⁻¹aᵢ`), the Schur complement's factor (row-major, stride n) with how many of its
    /// leading rows are that of the working set, the multipliers.
    active: Vec<usize>,
    whitened: Vec<f64>,
    schur: Vec<f64>,
    schur_rows: usize,
    lambda: Vec<f64>,
    /// The working set's gaps `b_W − A x_u`, solved in place for the multipliers.
    gap: Vec<f64>,
    /// The solution.
    x: Vec<f64>,
    /// Scratch of `n`: a row whitened, or `Aᵀλ` and then `H⁻¹Aᵀλ`.
    step: Vec<f64>,
}

/// [`Prioritised::violation`] of the constraint `a q̇ ≥ bound` (or `= bound`) whose `a q̇` is
/// `value`: positive when violated beyond the tolerance.
pub(crate) fn miss(bound: f64, equality: bool, value: f64) -> f64 {
    let miss = bound - value;
    let miss = if equality { miss.abs() } else { miss };
    miss - FEASIBLE * (1.0 + bound.abs())
}

/// Whether a constraint `a q̇ ≥ bound` (or `= bound`) whose `a q̇` is `value` is met, as
/// [`Prioritised::solve`] tests it (for a caller that checks constraints without writing
/// their rows).
pub fn is_met(bound: f64, equality: bool, value: f64) -> bool {
    miss(bound, equality, value) <= 0.0
}

const TASK: usize = usize::MAX / 2;

impl Prioritised {
    /// Buffers for `n` joints and `capacity` constraint rows.
    pub fn new(n: usize, capacity: usize) -> Self {
        let mut p = Prioritised {
            n,
            rows: Vec::new(),
            bound: Vec::new(),
            equality: Vec::new(),
            boxes: Vec::with_capacity(2 * n),
            held: Vec::new(),
            task: vec![0.0; n * n],
            rates: vec![0.0; n],
            h_factor: vec![0.0; n * n],
            identity: true,
            unconstrained: vec![0.0; n],
            active: Vec::with_capacity(n),
            whitened: vec![0.0; n * n],
            schur: vec![0.0; n * n],
            schur_rows: 0,
            lambda: vec![0.0; n],
            gap: vec![0.0; n],
            x: vec![0.0; n],
            step: vec![0.0; n],
        };
        p.reserve(capacity);
        p
    }

    /// Room for `capacity` constraint rows in all (a box counting as two).
    pub fn reserve(&mut self, capacity: usize) {
        let more = capacity.saturating_sub(self.bound.len());
        // A box per joint for the position limits, and one per joint for the velocity limits
        // of the relaxed stage.
        self.boxes.reserve((2 * self.n).saturating_sub(self.boxes.len()));
        self.rows.reserve(more * self.n);
        self.bound.reserve(more);
        self.equality.reserve(more);
        self.held.reserve(more);
    }

    /// Removes every constraint.
    pub fn clear(&mut self) {
        self.rows.clear();
        self.bound.clear();
        self.equality.clear();
        self.boxes.clear();
        self.held.clear();
    }

    /// Constraints held (a box counts as its two).
    pub fn len(&self) -> usize {
        self.bound.len() + 2 * self.boxes.len()
    }

    /// Adds the bounds `lower ≤ q̇_joint ≤ upper`: the constraints `e_joint q̇ ≥ lower` and
    /// `−e_joint q̇ ≥ −upper`, numbered after every row pushed (push the boxes last). Their
    /// rows are never written: the solve reads them as unit rows.
    pub fn push_box(&mut self, joint: usize, lower: f64, upper: f64) {
        self.boxes.push((joint, lower, upper));
    }

    /// Constraint `i` as a unit row, when it is one side of a box: `(joint, ±1, bound)` of
    /// `±q̇_joint ≥ bound`.
    fn unit(&self, i: usize) -> Option<(usize, f64, f64)> {
        if i >= TASK {
            return None;
        }
        i.checked_sub(self.bound.len()).map(|k| self.box_side(k))
    }

    /// Side `k` of the boxes (in their numbering after the rows), as [`Prioritised::unit`].
    fn box_side(&self, k: usize) -> (usize, f64, f64) {
        let (j, lower, upper) = self.boxes[k / 2];
        if k.is_multiple_of(2) {
            (j, 1.0, lower)
        } else {
            (j, -1.0, -upper)
        }
    }

    /// Whether constraint `i` is an equality (never a box).
    fn is_equality(&self, i: usize) -> bool {
        self.equality.get(i).copied().unwrap_or(false)
    }

    /// Adds the constraint `a q̇ ≥ bound` (or `= bound`) and returns `a`, zeroed, to be written.
    pub fn push(&mut self, bound: f64, equality: bool) -> &mut [f64] {
        let start = self.rows.len();
        self.rows.resize(start + self.n, 0.0);
        self.bound.push(bound);
        self.equality.push(equality);
        self.held.push(false);
        &mut self.rows[start..]
    }

    /// Caps a positive bound of the last constraint at `rate × |a|²`: a short row (one the
    /// rates hardly move) asks for little, a row no rate can move keeps `a q̇ ≥ 0`.
    pub fn cap_last(&mut self, rate: f64) {
        let n = self.n;
        let Some(b) = self.bound.last_mut() else {
            return;
        };
        if *b > 0.0 {
            let a = &self.rows[self.rows.len() - n..];
            let norm2 = a.iter().map(|v| v * v).sum::<f64>();
            *b = b.min(rate * norm2);
        }
    }

    /// Row `i` (of the rows pushed; the boxes have none).
    pub fn row(&self, i: usize) -> &[f64] {
        &self.rows[i * self.n..(i + 1) * self.n]
    }

    /// By how much `x` misses constraint `i` (positive: violated; equalities both ways).
    pub fn violation(&self, i: usize, x: &[f64]) -> f64 {
        match i.checked_sub(self.bound.len()) {
            Some(k) => {
                let (j, sign, bound) = self.box_side(k);
                miss(bound, false, sign * x[j])
            }
            None => miss(self.bound[i], self.equality[i], dot(self.row(i), x)),
        }
    }

    /// The solution of the last [`Prioritised::solve`].
    pub fn x(&self) -> &[f64] {
        &self.x
    }

    /// Solves (see the module docs) for the task rows `task` (m × n, row-major), rates `v`
    /// and the exact solution `x0`; the result is in [`Prioritised::x`]. The self-motion of
    /// stage 1 is taken only if it keeps every joint within `limits` (the velocity limits) or
    /// within what `x0` already asked of it: beyond, it would be scaled down with the task.
    /// `null`, when the task leaves one free direction (`m = n − 1`), is its unit vector:
    /// stage 1 is then solved in closed form ([`Prioritised::along_null`]).
    pub fn solve(
        &mut self,
        task: &[f64],
        v: &[f64],
        x0: &[f64],
        limits: &[f64],
        null: Option<&[f64]>,
    ) -> Outcome {
        self.staged(task, v, x0, (limits, false), null)
    }

    /// [`Prioritised::solve`] with the velocity limits as constraints of stage 1 too, for
    /// rates `x0` that exceed them only through their self-motion: the self-motion then gives
    /// way within the limits while the task stays exact and every constraint holds (stage 1),
    /// and only if that is impossible does the task yield (stage 2, as in `solve`).
    pub fn solve_boxed(
        &mut self,
        task: &[f64],
        v: &[f64],
        x0: &[f64],
        limits: &[f64],
        null: Option<&[f64]>,
    ) -> Outcome {
        self.staged(task, v, x0, (limits, true), null)
    }

    /// The stages of [`Prioritised::solve`]; with `boxed`, the velocity limits' boxes are
    /// constraints from stage 1 on.
    fn staged(
        &mut self,
        task: &[f64],
        v: &[f64],
        x0: &[f64],
        (limits, boxed): (&[f64], bool),
        null: Option<&[f64]>,
    ) -> Outcome {
        let kept = self.len();
        if boxed {
            self.push_limits(limits);
        }
        if self.meets(x0) {
            self.truncate(kept);
            return Outcome::Exact;
        }
        self.load(task, v);
        // 1. The task as equalities, the nearest rates to x₀: H = I, f = x₀.
        let exact = match null {
            Some(w) if v.len() + 1 == self.n && w.len() == self.n => self.along_null(x0, w),
            _ => {
                self.identity = true;
                self.unconstrained.copy_from_slice(x0);
                self.active_set(v.len())
            }
        };
        let within = |x: &[f64]| {
            x.iter()
                .zip(x0)
                .zip(limits)
                .all(|((x, x0), l)| x.abs() <= l.max(x0.abs()))
        };
        if exact && within(&self.x) {
            self.truncate(kept);
            return Outcome::SelfMotion;
        }
        // 2. The task yields within the velocity limits (boxes −l ≤ q̇ ≤ l for this stage
        // only), so the relaxed rates are not scaled down afterwards — unless the limits and
        // the constraints contradict each other: then the constraints alone (safety first;
        // the rates are scaled down after).
        if !boxed {
            self.push_limits(limits);
        }
        let outcome = self.relaxed(v.len(), x0, 0.0, true);
        let within_limits = self.len() > kept;
        self.truncate(kept);
        match outcome {
            Outcome::Relaxed { met: false, .. } if within_limits => self.relaxed(v.len(), x0, 0.0, true),
            _ => outcome,
        }
    }

    /// The boxes `−l ≤ q̇ ≤ l` of the finite velocity limits `limits`.
    fn push_limits(&mut self, limits: &[f64]) {
        for (i, &l) in limits.iter().enumerate() {
            if l.is_finite() {
                self.push_box(i, -l, l);
            }
        }
    }

    /// Stage 1 when the task leaves the one free direction `w` (a unit vector): every `x` that
    /// keeps the task exact is `x₀ + α w`, each constraint `a x ≥ b` an interval
    /// `(a·w) α ≥ b − a·x₀` of α (a point for an equality), and the nearest rates to `x₀` are
    /// the α nearest to 0 in all of them — the exact QP solution, without an active set. A
    /// constraint with no authority (`(a·w)² ≤ NO_AUTHORITY |a|²`, as the active set refuses
    /// it) bounds nothing: it must be met as it is. `true` when the rates in
    /// [`Prioritised::x`] meet every constraint.
    fn along_null(&mut self, x0: &[f64], w: &[f64]) -> bool {
        let (mut lower, mut upper) = (f64::NEG_INFINITY, f64::INFINITY);
        let mut bound = |along: f64, needed: f64, norm2: f64, equality: bool| {
            if along * along <= NO_AUTHORITY * norm2 {
                return;
            }
            let at = needed / along;
            if equality || along > 0.0 {
                lower = lower.max(at);
            }
            if equality || along < 0.0 {
                upper = upper.min(at);
            }
        };
        let rows = self
            .rows
            .chunks_exact(self.n)
            .zip(&self.bound)
            .zip(&self.equality);
        for ((a, &b), &equality) in rows {
            bound(dot(a, w), b - dot(a, x0), dot(a, a), equality);
        }
        for &(j, lo, hi) in &self.boxes {
            bound(w[j], lo - x0[j], 1.0, false);
            bound(-w[j], x0[j] - hi, 1.0, false);
        }
        // The α nearest to 0 in [lower, upper] (if the interval is empty, the check fails).
        let alpha = 0.0_f64.max(lower).min(upper);
        for ((x, x0), w) in self.x.iter_mut().zip(x0).zip(w) {
            *x = x0 + alpha * w;
        }
        self.all_met(&self.x)
    }

    /// Keeps the first `len` constraints (whole boxes).
    fn truncate(&mut self, len: usize) {
        let rows = len.min(self.bound.len());
        self.rows.truncate(rows * self.n);
        self.bound.truncate(rows);
        self.equality.truncate(rows);
        self.boxes.truncate((len - rows) / 2);
        self.held.truncate(len);
    }

    /// As [`Prioritised::solve`] for rates `x0` that are already damped by `lambda` near a
    /// singular posture: the task only in the least-squares sense, with that damping.
    pub fn solve_relaxed(&mut self, task: &[f64], v: &[f64], x0: &[f64], lambda: f64) -> Outcome {
        if self.meets(x0) {
            return Outcome::Exact;
        }
        self.load(task, v);
        self.relaxed(v.len(), x0, lambda * lambda, false)
    }

    fn meets(&mut self, x0: &[f64]) -> bool {
        self.x.copy_from_slice(x0);
        self.all_met(x0)
    }

    /// Whether `x` meets every constraint ([`Prioritised::violation`] ≤ 0 for each), in one
    /// pass over the rows and the boxes.
    fn all_met(&self, x: &[f64]) -> bool {
        self.met_where(x, |_| true)
    }

    /// [`Prioritised::all_met`] for `x` after [`Prioritised::most_violated`] found nothing:
    /// every other constraint it passed by the same test, so only those set aside and those
    /// in the working set are checked.
    fn rest_met(&self) -> bool {
        self.met_where(&self.x, |i| self.held[i])
    }

    /// Whether `x` meets every constraint `i` for which `checked(i)`.
    fn met_where(&self, x: &[f64], checked: impl Fn(usize) -> bool) -> bool {
        let rows = self
            .rows
            .chunks_exact(self.n)
            .zip(&self.bound)
            .zip(&self.equality);
        rows.enumerate()
            .all(|(i, ((a, &b), &equality))| !checked(i) || is_met(b, equality, dot(a, x)))
            && self
                .box_sides(x)
                .all(|(i, lower, upper)| (!checked(i) || lower <= 0.0) && (!checked(i + 1) || upper <= 0.0))
    }

    /// Each box: the number of its lower side as a constraint (the upper's is the next) and
    /// the [`Prioritised::violation`] of its two sides by `x` (the values their unit rows give,
    /// `±x_joint`), in one pass over the boxes.
    pub fn box_sides<'a>(&'a self, x: &'a [f64]) -> impl Iterator<Item = (usize, f64, f64)> + 'a {
        let first = self.bound.len();
        self.boxes.iter().enumerate().map(move |(k, &(j, lower, upper))| {
            (
                first + 2 * k,
                miss(lower, false, x[j]),
                miss(-upper, false, -x[j]),
            )
        })
    }

    fn load(&mut self, task: &[f64], v: &[f64]) {
        let (m, n) = (v.len(), self.n);
        self.task[..m * n].copy_from_slice(&task[..m * n]);
        self.rates[..m].copy_from_slice(v);
    }

    /// Stage 2, the task in the least-squares sense: H = JᵀJ + μ²I, f = Jᵀv + μ² x₀, with μ²
    /// at least `floor`. When `x0` solves the task exactly (`J x₀ = v`), `H x₀ = f`: the
    /// unconstrained minimum x_u = H⁻¹ f is x₀ itself, without forming f.
    fn relaxed(&mut self, m: usize, x0: &[f64], floor: f64, exact: bool) -> Outcome {
        let n = self.n;
        let trace = gram(&self.task[..m * n], &mut self.h_factor, n);
        let mu2 = (1e-3 * (trace / n as f64).max(1e-12)).max(floor);
        for (i, x) in x0.iter().enumerate() {
            self.h_factor[i * n + i] += mu2;
            self.unconstrained[i] = if exact {
                *x
            } else {
                (0..m).map(|r| self.task[r * n + i] * self.rates[r]).sum::<f64>() + mu2 * x
            };
        }
        if !cholesky(&mut self.h_factor, n) {
            return Outcome::Relaxed {
                residual: f64::NAN,
                met: false,
            };
        }
        self.identity = false;
        if !exact {
            lower_solve(&self.h_factor, n, n, &mut self.unconstrained);
            upper_solve(&self.h_factor, n, n, &mut self.unconstrained);
        }
        let met = self.active_set(0);
        let residual = (0..m)
            .map(|r| (dot(&self.task[r * n..(r + 1) * n], &self.x) - self.rates[r]).powi(2))
            .sum::<f64>()
            .sqrt();
        Outcome::Relaxed { residual, met }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The Schur factor kept across entries and departures is, bit for bit, the one a fresh
    /// working set with the same rows in the same order factors from scratch, and a row it
    /// refuses is refused from scratch too: 7 joints, 12 random rows and a repeat of the first
    /// (dependent whenever the first is in the set) entering and leaving at random over 300
    /// changes, under H = I and under a Cholesky factor of H.
    #[test]
    fn the_kept_schur_factor_is_the_one_from_scratch() {
        let mut seed = 0x2545_f491_4f6c_dd1d_u64;
        let mut uniform = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        let n = 7;
        let rows: Vec<Vec<f64>> = (0..12).map(|_| (0..n).map(|_| uniform()).collect()).collect();
        let (mut compared, mut refused, mut left) = (0, 0, 0);
        for identity in [true, false] {
            let build = |active: &[usize]| {
                let mut p = Prioritised::new(n, 16);
                for r in rows.iter().chain(std::iter::once(&rows[0])) {
                    p.push(0.0, false).copy_from_slice(r);
                }
                p.identity = identity;
                for i in 0..n {
                    for j in 0..=i {
                        p.h_factor[i * n + j] = if i == j {
                            1.5
                        } else {
                            ((i * 7 + j * 3) % 5) as f64 / 5.0 - 0.4
                        };
                    }
                }
                for &i in active {
                    assert!(p.enter(i), "row {i} refused from scratch");
                }
                p
            };
            let mut kept = build(&[]);
            for step in 0..300 {
                let k = kept.active.len();
                let pick = ((uniform() + 1.0) * 6.5) as usize % 13;
                if k > 0 && (k >= 6 || uniform() < -0.6) {
                    let j = pick % k;
                    kept.active.remove(j);
                    kept.whitened.copy_within((j + 1) * n..k * n, j * n);
                    kept.schur_rows = kept.schur_rows.min(j);
                    assert!(kept.factor_schur(), "step {step}");
                    left += 1;
                } else if !kept.active.contains(&pick) && !kept.enter(pick) {
                    let mut fresh = build(&kept.active);
                    assert!(!fresh.enter(pick), "step {step}: row {pick} taken from scratch");
                    refused += 1;
                }
                let fresh = build(&kept.active);
                for a in 0..kept.active.len() {
                    let row = a * n..a * n + a + 1;
                    assert_eq!(kept.schur[row.clone()], fresh.schur[row], "step {step} row {a}");
                }
                compared += 1;
            }
        }
        assert_eq!(compared, 600);
        // Measured: 15 refused, 218 left.
        assert!(refused >= 10 && left >= 50, "{refused} refused, {left} left");
    }

    /// Stage 1 in closed form along the task's one free direction is the exact QP solution:
    /// over 400 random problems (7 joints, a 6-row task, three guard rows, one of them in the
    /// task's row space in a quarter of them, and a box), whenever the active set meets the
    /// constraints by self-motion the closed form does too, with the same rates to 1e-9; every
    /// self-motion it returns keeps the task, meets every constraint, and moves less along
    /// the free direction would not; and when it cannot, both end in the same relaxed stage,
    /// bit for bit.
    #[test]
    fn the_first_stage_along_one_free_direction_is_the_qp_solution() {
        use crate::control::dense::DenseSolver;
        let mut seed = 0x9e37_79b9_7f4a_7c15_u64;
        let mut uniform = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        let (m, n) = (6, 7);
        let limits = [1e3; 7];
        let (mut both, mut closed_only, mut relaxed) = (0, 0, 0);
        for trial in 0..400 {
            let mut kernel = DenseSolver::new(n);
            kernel.reset(m);
            kernel.matrix_mut().iter_mut().for_each(|a| *a = uniform());
            let task = kernel.matrix().to_vec();
            let w = kernel
                .null_direction()
                .expect("a random 6 × 7 task is regular")
                .to_vec();
            let v: Vec<f64> = (0..m).map(|_| uniform()).collect();
            // An exact solution (not the minimum-norm one: any x with J x = v).
            let mut x0 = vec![0.0; n];
            {
                let mut k = DenseSolver::new(n);
                k.reset(m);
                k.matrix_mut().copy_from_slice(&task);
                k.rhs_mut().copy_from_slice(&v);
                k.solve(&crate::davies::solver::Policy::default()).unwrap();
                x0.copy_from_slice(k.x());
            }
            let shift = uniform();
            x0.iter_mut().zip(&w).for_each(|(x, w)| *x += shift * w);
            let mut closed = Prioritised::new(n, 8);
            let mut active = Prioritised::new(n, 8);
            for g in 0..3 {
                let a: Vec<f64> = if g == 2 && trial % 4 == 0 {
                    // In the task's row space: no authority.
                    let c: Vec<f64> = (0..m).map(|_| uniform()).collect();
                    (0..n)
                        .map(|j| (0..m).map(|r| c[r] * task[r * n + j]).sum())
                        .collect()
                } else {
                    (0..n).map(|_| uniform()).collect()
                };
                let b = dot(&a, &x0) + 0.5 * uniform();
                for p in [&mut closed, &mut active] {
                    p.push(b, false).copy_from_slice(&a);
                }
            }
            let j = trial % n;
            let (lo, hi) = (x0[j] - 0.3 + 0.4 * uniform(), x0[j] + 0.3 + 0.4 * uniform());
            for p in [&mut closed, &mut active] {
                p.push_box(j, lo, hi);
            }
            let a = active.solve(&task, &v, &x0, &limits, None);
            let c = closed.solve(&task, &v, &x0, &limits, Some(&w));
            match (a, c) {
                (Outcome::SelfMotion, Outcome::SelfMotion) => {
                    both += 1;
                    for (xa, xc) in active.x().iter().zip(closed.x()) {
                        assert!((xa - xc).abs() < 1e-9, "trial {trial}: {xa} vs {xc}");
                    }
                }
                (_, Outcome::SelfMotion) => closed_only += 1,
                (Outcome::SelfMotion, _) => panic!("trial {trial}: the closed form says {c:?}"),
                _ => {
                    relaxed += 1;
                    assert_eq!(a, c, "trial {trial}");
                    assert_eq!(active.x(), closed.x(), "trial {trial}");
                }
            }
            if c == Outcome::SelfMotion {
                let x = closed.x();
                for r in 0..m {
                    let row = &task[r * n..(r + 1) * n];
                    assert!((dot(row, x) - v[r]).abs() < 1e-9, "trial {trial}: task row {r}");
                }
                assert!(
                    (0..closed.len()).all(|i| closed.violation(i, x) <= 0.0),
                    "trial {trial}"
                );
                // x = x0 + α w; 1 % less of α misses a constraint.
                let alpha = dot(&w, x) - dot(&w, &x0);
                if alpha.abs() > 1e-9 {
                    let less: Vec<f64> = x0.iter().zip(&w).map(|(x, w)| x + 0.99 * alpha * w).collect();
                    assert!(
                        (0..closed.len()).any(|i| closed.violation(i, &less) > 0.0),
                        "trial {trial}: α = {alpha} is not the least"
                    );
                }
            }
        }
        // Measured: 70 by both, none by the closed form alone, 330 relaxed. Before the active
        // set exchanged constraints: 63 / 7 / 330 (it entered the most violated guard first,
        // then could not make room for the one the solution needs).
        let counts = format!("{both} both, {closed_only} closed only, {relaxed} relaxed");
        assert!(both >= 40 && relaxed >= 100 && closed_only == 0, "{counts}");
    }

    /// Two joints, a one-row task `q̇₁ + q̇₂ = 1`, exact solution (0.5, 0.5).
    fn two_joints() -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        (vec![1.0, 1.0, 0.0, 0.0], vec![1.0], vec![0.5, 0.5])
    }

    #[test]
    fn exact_when_nothing_binds() {
        let (j, v, x0) = two_joints();
        let mut p = Prioritised::new(2, 4);
        p.push(-1.0, false).copy_from_slice(&[1.0, 0.0]);
        assert_eq!(p.solve(&j[..2], &v, &x0, &[10.0, 10.0], None), Outcome::Exact);
        assert_eq!(p.x(), &x0[..]);
    }

    #[test]
    fn self_motion_meets_a_guard_with_the_task_exact() {
        let (j, v, x0) = two_joints();
        let mut p = Prioritised::new(2, 4);
        // q̇₁ ≥ 0.8: reachable along the null space (1, −1).
        p.push(0.8, false).copy_from_slice(&[1.0, 0.0]);
        assert_eq!(
            p.solve(&j[..2], &v, &x0, &[10.0, 10.0], None),
            Outcome::SelfMotion
        );
        assert!((p.x()[0] - 0.8).abs() < 1e-12 && (p.x()[1] - 0.2).abs() < 1e-12);
    }

    #[test]
    fn a_guard_in_the_task_row_space_relaxes_the_task() {
        let (j, v, x0) = two_joints();
        let mut p = Prioritised::new(2, 4);
        // q̇₁ + q̇₂ ≤ 0.4 (written −q̇₁ − q̇₂ ≥ −0.4): only the task can give.
        p.push(-0.4, false).copy_from_slice(&[-1.0, -1.0]);
        match p.solve(&j[..2], &v, &x0, &[10.0, 10.0], None) {
            Outcome::Relaxed { residual, met } => {
                assert!(met);
                assert!((residual - 0.6).abs() < 1e-6, "{residual}");
            }
            o => panic!("{o:?}"),
        }
        assert!(p.x()[0] + p.x()[1] <= 0.4 + 1e-9);
    }

    /// A box is the two rows it stands for: the same outcome, rates and violations, whether
    /// it binds or not (three joints, a one-row task, a guard row before the box).
    #[test]
    fn a_box_solves_as_its_two_rows() {
        let task = [1.0, 1.0, 1.0];
        let v = [1.0];
        let x0 = [0.2, 0.5, 0.3];
        let limits = [10.0; 3];
        for upper in [1.0, 0.4, -0.2] {
            let mut rows = Prioritised::new(3, 8);
            let mut boxed = Prioritised::new(3, 8);
            for p in [&mut rows, &mut boxed] {
                p.push(-0.2, false).copy_from_slice(&[1.0, 0.0, -1.0]);
            }
            rows.push(-0.5, false)[1] = 1.0;
            rows.push(-upper, false)[1] = -1.0;
            boxed.push_box(1, -0.5, upper);
            assert_eq!(rows.len(), boxed.len());
            for i in 0..rows.len() {
                assert_eq!(rows.violation(i, &x0), boxed.violation(i, &x0), "{upper} {i}");
            }
            let outcome = rows.solve(&task, &v, &x0, &limits, None);
            assert_eq!(outcome, boxed.solve(&task, &v, &x0, &limits, None), "{upper}");
            assert_eq!(rows.x(), boxed.x(), "{upper}");
            assert_eq!(outcome == Outcome::Exact, upper >= 0.5, "{upper}: {outcome:?}");
            for i in 0..rows.len() {
                assert_eq!(rows.violation(i, rows.x()), boxed.violation(i, boxed.x()));
            }
        }
    }

    #[test]
    fn contradictory_guards_are_reported() {
        let (j, v, x0) = two_joints();
        let mut p = Prioritised::new(2, 4);
        p.push(1.0, false).copy_from_slice(&[1.0, 0.0]);
        p.push(1.0, false).copy_from_slice(&[-1.0, 0.0]);
        match p.solve(&j[..2], &v, &x0, &[10.0, 10.0], None) {
            Outcome::Relaxed { met, .. } => assert!(!met),
            o => panic!("{o:?}"),
        }
        assert!(p.x().iter().all(|v| v.is_finite()));
    }
}
