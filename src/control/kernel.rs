//! The extended system of one control tick solved in preallocated buffers (seed Eq. 16–19):
//! LU for the square K N_sa, an LQ factorisation for a wide system (redundancy left), the
//! determinant from the factor the solve already has, and a policy decision that is the one
//! an SVD would take, without an SVD in the regular regime.
//!
//! * Square `A` (n × n): `P A = L U` with partial pivoting; `det A = ±∏ U_ii`.
//! * Wide `A` (m × n, m < n): `A = L Qᵀ` (Householder QR of `Aᵀ`), so the singular values of
//!   the m × m triangle `L` are those of `A` and `∏ |L_ii| = √det(A Aᵀ)`, the product of the
//!   singular values; the minimum-norm solution is `x = Q [L⁻¹ b; 0]`.
//!
//! **The decision.** The policy acts when σ_min falls below its threshold. A guaranteed lower
//! bound decides the regular case: `σ_min(S) ≥ 1/‖S⁻¹‖_F` for the square factor `S` (never
//! more than √m below σ_min), computed at a reference matrix `A_r`, and carried to the next
//! ticks by Weyl's inequality, `σ_min(A) ≥ σ_min(A_r) − ‖A − A_r‖_F`, which costs one pass
//! over the matrix. When the carried bound no longer clears the threshold a fresh one is
//! computed; when that does not either, the singular values come from an SVD of `S`
//! (nalgebra, fixed size 8 or 16, no heap), exact, and the policy decides on them.
//!
//! **The monitor.** Where a tick reports it, σ_min is the converged, warm-started inverse
//! iteration on `S⁻¹ S⁻ᵀ` (solves with the factor) and σ_max the power iteration on `A Aᵀ`;
//! [`Monitor::exact`] says when they come from the SVD instead. Nothing here allocates after
//! [`Kernel::new`].

use nalgebra::SMatrix;

use crate::control::linalg::dot;
use crate::davies::solver::{Decision, Monitor, Policy, Status, decide};

/// The largest number of joints the kernel handles.
pub const MAX_DOF: usize = 16;

/// Relative change of the σ estimates at which the iterations stop.
const CONVERGED: f64 = 1e-12;
/// Iterations after which an unconverged estimate falls back to the SVD.
const MAX_ITERATIONS: usize = 40;
/// Relative margin taken off a computed lower bound for round-off.
const BOUND_MARGIN: f64 = 1e-10;

/// How the last solve went: the rates are in [`Kernel::x`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Solved {
    /// The singularity monitor of the system (σ_min `NaN` and σ_max `None` when the solve was
    /// asked for the rates only and the regime was regular).
    pub monitor: Monitor,
    /// Regular, damped or singular.
    pub status: Status,
}

/// The reference of the carried lower bound for one row count.
#[derive(Clone, Debug)]
struct Reference {
    a: Vec<f64>,
    lower: f64,
}

/// The start of a warm-started iteration for one row count: the last converged unit vector
/// and the one before it.
#[derive(Clone, Debug)]
struct Warm {
    last: Vec<f64>,
    before: Vec<f64>,
}

/// Largest squared change between two successive converged vectors that is extrapolated.
const EXTRAPOLATED: f64 = 1e-2;

impl Warm {
    fn new(m: usize) -> Self {
        let v = vec![1.0 / (m.max(1) as f64).sqrt(); m];
        Warm {
            last: v.clone(),
            before: v,
        }
    }

    /// The start vector, taken out (given back by [`Warm::keep`]): the last vector moved on by
    /// its last change, `2 v − v_before` normalised, when that change is small (successive
    /// solves of a slowly moving system: the start is then second-order close; over the seed
    /// scene σ_min's iteration takes 1.2 passes per step from it, 4.3 from the last vector
    /// alone); the last vector itself after a larger change (a jump).
    fn take(&mut self) -> Vec<f64> {
        let (v, before) = (&mut self.last, &mut self.before);
        let change = v
            .iter()
            .zip(before.iter())
            .map(|(a, b)| (a - b) * (a - b))
            .sum::<f64>();
        if change > 0.0 && change <= EXTRAPOLATED {
            let mut moved_norm = 0.0;
            for (a, b) in v.iter_mut().zip(before.iter_mut()) {
                let last = *a;
                *a += last - *b;
                *b = last;
                moved_norm += *a * *a;
            }
            let scale = 1.0 / moved_norm.sqrt();
            v.iter_mut().for_each(|a| *a *= scale);
        } else if change != 0.0 {
            // A jump (or not finite): the last vector itself. (Unchanged, the same system
            // again, as at a standstill: `before` is the last vector already.)
            before.copy_from_slice(v);
        }
        std::mem::take(v)
    }

    /// Stores the converged vector of this call.
    fn keep(&mut self, v: Vec<f64>) {
        self.last = v;
    }
}

/// Buffers for systems of up to `n` rows and exactly `n` columns.
#[derive(Clone, Debug)]
pub struct Kernel {
    n: usize,
    rows: usize,
    /// The system, row-major m × n, and its right-hand side.
    a: Vec<f64>,
    b: Vec<f64>,
    /// LU (square) or LQ with Householder vectors right of the diagonal (wide), row-major
    /// with stride n.
    f: Vec<f64>,
    piv: Vec<usize>,
    /// Reciprocals of the factor's diagonal (U of the LU, L of the LQ): the triangular solves
    /// multiply by them instead of dividing.
    dinv: Vec<f64>,
    tau: Vec<f64>,
    factored: bool,
    /// S⁻¹ (m × m) when a fresh bound needed it; the damped system's Cholesky factor.
    inv: Vec<f64>,
    g: Vec<f64>,
    refs: Vec<Reference>,
    /// The warm starts of σ_min's and σ_max's iterations, by row count.
    warm_min: Vec<Warm>,
    warm_max: Vec<Warm>,
    t1: Vec<f64>,
    t2: Vec<f64>,
    x: Vec<f64>,
    /// The lower bound of σ_min that proved the last solve regular (`-∞` when none did).
    proven: f64,
    /// The unit vector spanning the null space of a factored `(n − 1) × n` system (the LQ's
    /// last orthogonal direction), made when first asked for after a factorisation.
    null: Vec<f64>,
    null_ready: bool,
    /// The passes of σ_min's and σ_max's iterations in the last estimate.
    passes: [usize; 2],
    /// Whether the monitor estimates σ_max and the condition number too.
    condition: bool,
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|a| a * a).sum::<f64>().sqrt()
}

/// Whether every entry is finite: `x · 0` is 0 for a finite `x` and NaN otherwise, summed
/// in four lanes without an early exit (the loop vectorises).
fn all_finite(v: &[f64]) -> bool {
    let (v4, rest) = v.as_chunks::<4>();
    let mut sums = [0.0; 4];
    for x in v4 {
        for i in 0..4 {
            sums[i] += x[i] * 0.0;
        }
    }
    sums.iter().sum::<f64>() + rest.iter().map(|x| x * 0.0).sum::<f64>() == 0.0
}

impl Kernel {
    /// Buffers for `n` columns (the robot's joints), `n ≤ MAX_DOF`.
    pub fn new(n: usize) -> Self {
        assert!(n <= MAX_DOF, "the kernel handles up to {MAX_DOF} joints");
        Kernel {
            n,
            rows: 0,
            a: vec![0.0; n * n],
            b: vec![0.0; n],
            f: vec![0.0; n * n],
            piv: vec![0; n],
            dinv: vec![0.0; n],
            tau: vec![0.0; n],
            factored: false,
            inv: vec![0.0; n * n],
            g: vec![0.0; n * n],
            refs: (0..=n)
                .map(|_| Reference {
                    a: vec![0.0; n * n],
                    lower: f64::NEG_INFINITY,
                })
                .collect(),
            warm_min: (0..=n).map(Warm::new).collect(),
            warm_max: (0..=n).map(Warm::new).collect(),
            t1: vec![0.0; n],
            t2: vec![0.0; n],
            x: vec![0.0; n],
            proven: f64::NEG_INFINITY,
            null: vec![0.0; n],
            null_ready: false,
            passes: [0; 2],
            condition: false,
        }
    }

    /// Whether the monitor of a solve also estimates σ_max and the condition number (off by
    /// default: det and σ_min are what the policy reads, and σ_max's power iteration is about
    /// an eighth of a one-chain P6R kernel). Where the monitor falls back to the SVD, σ_max
    /// comes with it either way.
    pub fn set_condition(&mut self, on: bool) {
        self.condition = on;
    }

    /// Columns.
    pub fn columns(&self) -> usize {
        self.n
    }

    /// Sets the row count (at most the column count) and zeroes the system.
    pub fn reset(&mut self, rows: usize) {
        assert!(rows <= self.n, "more rows than joints");
        self.rows = rows;
        self.proven = f64::NEG_INFINITY;
        // A factor is of the rows it was made from.
        self.factored = false;
        self.null_ready = false;
        self.a[..rows * self.n].fill(0.0);
        self.b[..rows].fill(0.0);
    }

    /// Rows.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Row `r` of the system, to be written.
    pub fn row_mut(&mut self, r: usize) -> &mut [f64] {
        &mut self.a[r * self.n..(r + 1) * self.n]
    }

    /// The whole system matrix, row-major (`rows × columns`), to be written.
    pub fn matrix_mut(&mut self) -> &mut [f64] {
        &mut self.a[..self.rows * self.n]
    }

    /// The whole system matrix, row-major (`rows × columns`).
    pub fn matrix(&self) -> &[f64] {
        &self.a[..self.rows * self.n]
    }

    /// The right-hand side.
    pub fn rhs(&self) -> &[f64] {
        &self.b[..self.rows]
    }

    /// Row `r` of the system.
    pub fn row(&self, r: usize) -> &[f64] {
        &self.a[r * self.n..(r + 1) * self.n]
    }

    /// The right-hand side, to be written.
    pub fn rhs_mut(&mut self) -> &mut [f64] {
        &mut self.b[..self.rows]
    }

    /// The solution of the last solve.
    pub fn x(&self) -> &[f64] {
        &self.x
    }

    /// Adds `v` to the solution of the last solve (a shift of the unknowns made by the caller).
    pub fn add_to_solution(&mut self, v: &[f64]) {
        self.x.iter_mut().zip(v).for_each(|(x, v)| *x += v);
    }

    /// Factors the system (LU or LQ) without solving, for [`Kernel::project_out_row_space`];
    /// `false` when a pivot vanishes.
    pub fn factor(&mut self) -> bool {
        let det = if self.rows == self.n { self.lu() } else { self.lq() };
        self.factored = det != 0.0 && det.is_finite();
        self.factored
    }

    /// Solves the system under `policy` with the singularity monitor. A non-finite entry is
    /// reported as `Err` with the row (or `rows` for the right-hand side).
    pub fn solve(&mut self, policy: &Policy) -> Result<Solved, usize> {
        self.solve_with(policy, true, None).map(|(solved, _)| solved)
    }

    /// Solves the system under `policy`; the monitor's σ values are computed only where the
    /// policy needs them (near the threshold).
    pub fn solve_rates(&mut self, policy: &Policy) -> Result<Solved, usize> {
        self.solve_with(policy, false, None).map(|(solved, _)| solved)
    }

    /// Completes the monitor of a solve made by [`Kernel::solve_rates`] (σ values left `NaN`
    /// in the regular regime), as [`Kernel::solve`] would have reported it.
    pub fn complete_monitor(&mut self, solved: &mut Solved) {
        if solved.monitor.sigma_min.is_nan() && self.factored && self.rows > 0 {
            self.estimate(&mut solved.monitor);
        }
    }

    /// The singularity monitor of the system alone, without a solve (the right-hand side is
    /// not read): det from the LU (or `∏ |L_ii|` of the LQ), σ_min (and σ_max when
    /// [`Kernel::set_condition`] asks for it) by the warm-started iterations, from the SVD
    /// where they do not converge or a pivot vanishes. A non-finite entry is reported as
    /// `Err` with its row.
    pub fn monitor(&mut self) -> Result<Monitor, usize> {
        let m = self.rows;
        if let Some(r) = self.non_finite_row() {
            return Err(r);
        }
        let mut monitor = Monitor {
            det: 1.0,
            sigma_min: f64::MAX,
            sigma_max: Some(0.0),
            condition: Some(1.0),
            exact: true,
        };
        if m == 0 {
            return Ok(monitor);
        }
        monitor.det = if m == self.n { self.lu() } else { self.lq() };
        self.factored = monitor.det != 0.0 && monitor.det.is_finite();
        monitor.exact = false;
        if self.factored {
            self.estimate(&mut monitor);
        } else {
            self.exact_into(&mut monitor);
        }
        Ok(monitor)
    }

    /// The first row of the system with a non-finite entry: one pass over the matrix, the
    /// row looked for only when something is not finite.
    fn non_finite_row(&self) -> Option<usize> {
        if all_finite(self.matrix()) {
            return None;
        }
        (0..self.rows).find(|&r| self.row(r).iter().any(|v| !v.is_finite()))
    }

    /// [`Kernel::solve`] (`report`) or [`Kernel::solve_rates`] that also writes
    /// `out ← A⁻¹ e_r` ([`Kernel::unit_solution`]) for a square system solved exactly, in the
    /// same pass over the factor; the flag says whether it did (`false` where the solve is
    /// not regular by the factor: `out` is then not a solution). The same values as the
    /// solve followed by `unit_solution`.
    pub fn solve_and_unit(
        &mut self,
        policy: &Policy,
        report: bool,
        r: usize,
        out: &mut [f64],
    ) -> Result<(Solved, bool), usize> {
        self.solve_with(policy, report, Some((r, out)))
    }

    fn solve_with(
        &mut self,
        policy: &Policy,
        report: bool,
        unit: Option<(usize, &mut [f64])>,
    ) -> Result<(Solved, bool), usize> {
        let (m, n) = (self.rows, self.n);
        if let Some(r) = self.non_finite_row() {
            return Err(r);
        }
        if self.b[..m].iter().any(|v| !v.is_finite()) {
            return Err(m);
        }
        self.x.fill(0.0);
        self.factored = false;
        self.proven = f64::NEG_INFINITY;
        if m == 0 {
            let monitor = Monitor {
                det: 1.0,
                sigma_min: f64::MAX,
                sigma_max: Some(0.0),
                condition: Some(1.0),
                exact: true,
            };
            let solved = Solved {
                monitor,
                status: Status::Regular,
            };
            return Ok((solved, false));
        }
        let det = if m == n { self.lu() } else { self.lq() };
        self.factored = det != 0.0 && det.is_finite();
        let threshold = policy.threshold();
        let mut monitor = Monitor {
            det,
            sigma_min: f64::NAN,
            sigma_max: None,
            condition: None,
            exact: false,
        };
        let regular = self.factored && self.bound_clears(threshold);
        if !regular {
            let lo = self.exact_into(&mut monitor);
            self.set_reference(lo * (1.0 - BOUND_MARGIN));
        } else if report {
            self.estimate(&mut monitor);
        }
        let decision = if regular {
            Decision::Exact
        } else {
            decide(policy, monitor.sigma_min)
        };
        let mut unit_written = false;
        let status = match decision {
            Decision::Exact if self.factored => {
                if m == n {
                    self.t1.copy_from_slice(&self.b[..n]);
                    match unit {
                        Some((r, out)) if r < n && out.len() == n => {
                            out.fill(0.0);
                            out[r] = 1.0;
                            self.lu_apply_pair(out);
                            unit_written = true;
                        }
                        _ => self.lu_apply(),
                    }
                    self.x.copy_from_slice(&self.t1);
                } else {
                    lq_apply(&self.f, &self.tau, &self.dinv, m, n, &self.b, &mut self.x);
                }
                Status::Regular
            }
            Decision::Exact => {
                // Regular by the SVD yet a pivot vanished: the minimum-norm solution.
                self.damped(0.0);
                Status::Regular
            }
            Decision::Damp(lambda) => {
                self.damped(lambda);
                Status::Damped { damping: lambda }
            }
            Decision::Stop => Status::Singular,
        };
        if self.x.iter().any(|v| !v.is_finite()) {
            self.x.fill(0.0);
            let solved = Solved {
                monitor,
                status: Status::Singular,
            };
            return Ok((solved, false));
        }
        Ok((Solved { monitor, status }, unit_written))
    }

    /// Whether the system written (not yet solved) is regular under `policy` by the lower
    /// bound of σ_min carried from the last fresh bound alone (Weyl; one pass over the matrix,
    /// no factor): a solve would then be regular without computing a new bound. `false`
    /// says nothing (a solve may still find the system regular).
    pub fn carried_regular(&self, policy: &Policy) -> bool {
        let threshold = policy.threshold();
        self.rows > 0 && self.carried_clears(threshold)
    }

    /// `out ← A⁻¹ e_r` for a square system the last solve factored: the solution for the unit
    /// right-hand side of row `r`. `false` (nothing written) when there is no such factor.
    pub fn unit_solution(&mut self, r: usize, out: &mut [f64]) -> bool {
        let n = self.n;
        if !(self.factored && self.rows == n && r < n && out.len() == n) {
            return false;
        }
        self.t1.fill(0.0);
        self.t1[r] = 1.0;
        self.lu_apply();
        out.copy_from_slice(&self.t1);
        true
    }

    /// Whether the bound of σ_min carried from the reference clears `threshold`.
    fn carried_clears(&self, threshold: f64) -> bool {
        self.carried_lower(threshold) >= threshold
    }

    /// The lower bound of σ_min carried from the reference (Weyl: its bound less the
    /// Frobenius distance to it), or `-∞` when the reference's own bound does not clear
    /// `threshold` (the distance is then not computed).
    fn carried_lower(&self, threshold: f64) -> f64 {
        let (m, n) = (self.rows, self.n);
        let r = &self.refs[m];
        if r.lower <= threshold {
            return f64::NEG_INFINITY;
        }
        // Four running sums (the loop vectorises), then the rest.
        let (a, b) = (&self.a[..m * n], &r.a[..m * n]);
        let (a4, a_rest) = a.as_chunks::<4>();
        let (b4, b_rest) = b.as_chunks::<4>();
        let mut sums = [0.0; 4];
        for (x, y) in a4.iter().zip(b4) {
            for i in 0..4 {
                let d = x[i] - y[i];
                sums[i] += d * d;
            }
        }
        let rest: f64 = a_rest.iter().zip(b_rest).map(|(x, y)| (x - y) * (x - y)).sum();
        let drift = (sums.iter().sum::<f64>() + rest).sqrt();
        r.lower - drift
    }

    /// Whether a guaranteed lower bound of σ_min clears `threshold`: the carried bound of the
    /// reference, else a fresh `1/‖S⁻¹‖_F` (which becomes the reference). The bound is kept
    /// in `proven`.
    fn bound_clears(&mut self, threshold: f64) -> bool {
        let m = self.rows;
        let carried = self.carried_lower(threshold);
        if carried >= threshold {
            self.proven = carried;
            return true;
        }
        self.invert_s();
        let fresh = 1.0 / norm(&self.inv[..m * m]) * (1.0 - BOUND_MARGIN);
        if fresh.is_nan() || fresh < threshold {
            return false;
        }
        self.set_reference(fresh);
        self.proven = fresh;
        true
    }

    /// A guaranteed lower bound of σ_min of the system the last solve found regular by a
    /// bound (`-∞` when it did not: singular, damped, or regular by the SVD only).
    pub fn proven_sigma_min(&self) -> f64 {
        self.proven
    }

    fn set_reference(&mut self, lower: f64) {
        let len = self.rows * self.n;
        let r = &mut self.refs[self.rows];
        r.a[..len].copy_from_slice(&self.a[..len]);
        r.lower = lower;
    }

    /// `P A = L U` in `f`. Returns det (0 at a zero pivot).
    fn lu(&mut self) -> f64 {
        self.null_ready = false;
        let n = self.n;
        let f = &mut self.f[..n * n];
        f.copy_from_slice(&self.a[..n * n]);
        let fixed = match n {
            6 => lu_fixed::<6>(f, &mut self.piv, &mut self.dinv),
            7 => lu_fixed::<7>(f, &mut self.piv, &mut self.dinv),
            _ => None,
        };
        if let Some(det) = fixed {
            return det;
        }
        let mut det = 1.0;
        for k in 0..n {
            let mut p = k;
            for i in k + 1..n {
                if f[i * n + k].abs() > f[p * n + k].abs() {
                    p = i;
                }
            }
            self.piv[k] = p;
            if p != k {
                let (top, bottom) = f.split_at_mut(p * n);
                top[k * n..(k + 1) * n].swap_with_slice(&mut bottom[..n]);
                det = -det;
            }
            let d = f[k * n + k];
            det *= d;
            if d == 0.0 {
                return 0.0;
            }
            let dk = 1.0 / d;
            self.dinv[k] = dk;
            let (top, bottom) = f.split_at_mut((k + 1) * n);
            let pivot_row = &top[k * n..(k + 1) * n];
            for row in bottom.chunks_exact_mut(n) {
                let l = row[k] * dk;
                row[k] = l;
                for (x, y) in row[k + 1..].iter_mut().zip(&pivot_row[k + 1..]) {
                    *x -= l * y;
                }
            }
        }
        det
    }

    /// `t1 ← A⁻¹ t1` from the LU.
    fn lu_apply(&mut self) {
        let n = self.n;
        let (f, piv, x) = (&self.f[..n * n], &self.piv[..n], &mut self.t1[..n]);
        let done = match n {
            6 => lu_apply_fixed::<6>(f, piv, &self.dinv, x, false),
            7 => lu_apply_fixed::<7>(f, piv, &self.dinv, x, false),
            _ => false,
        };
        if done {
            return;
        }
        for (k, &p) in piv.iter().enumerate() {
            x.swap(k, p);
        }
        for i in 1..n {
            let s = dot(&f[i * n..i * n + i], &x[..i]);
            x[i] -= s;
        }
        for i in (0..n).rev() {
            let s = dot(&f[i * n + i + 1..(i + 1) * n], &x[i + 1..]);
            x[i] = (x[i] - s) / f[i * n + i];
        }
    }

    /// `t1 ← A⁻¹ t1` and `y ← A⁻¹ y` from the LU in one pass, each as [`Kernel::lu_apply`]
    /// alone would (the same operations in the same order).
    fn lu_apply_pair(&mut self, y: &mut [f64]) {
        let n = self.n;
        let (f, piv, x) = (&self.f[..n * n], &self.piv[..n], &mut self.t1[..n]);
        let done = match n {
            6 => lu_apply_pair_fixed::<6>(f, piv, &self.dinv, x, y),
            7 => lu_apply_pair_fixed::<7>(f, piv, &self.dinv, x, y),
            _ => false,
        };
        if !done {
            // x solved in `t1`; swapped, `t1` holds y to solve and `y` the solved x; swapped
            // back after y's solve.
            self.lu_apply();
            self.t1[..n].swap_with_slice(y);
            self.lu_apply();
            self.t1[..n].swap_with_slice(y);
        }
    }

    /// `t1 ← A⁻ᵀ t1` from the LU (`Aᵀ = Uᵀ Lᵀ P`), column-oriented so that each pass reads
    /// rows of the factor.
    fn lu_apply_transposed(&mut self) {
        let n = self.n;
        let (f, x) = (&self.f[..n * n], &mut self.t1[..n]);
        let done = match n {
            6 => lu_apply_fixed::<6>(f, &self.piv[..n], &self.dinv, x, true),
            7 => lu_apply_fixed::<7>(f, &self.piv[..n], &self.dinv, x, true),
            _ => false,
        };
        if done {
            return;
        }
        // Uᵀ w = x: w_j = x_j / U_jj, then x_i −= U_ji w_j for i > j.
        for j in 0..n {
            let row = &f[j * n..(j + 1) * n];
            let wj = x[j] / row[j];
            x[j] = wj;
            for (xi, u) in x[j + 1..].iter_mut().zip(&row[j + 1..]) {
                *xi -= u * wj;
            }
        }
        // Lᵀ u = w (unit diagonal): x_i −= L_ji u_j for i < j, from the last row up.
        for j in (0..n).rev() {
            let row = &f[j * n..j * n + j];
            let uj = x[j];
            for (xi, l) in x[..j].iter_mut().zip(row) {
                *xi -= l * uj;
            }
        }
        for k in (0..n).rev() {
            x.swap(k, self.piv[k]);
        }
    }

    /// `A = L Qᵀ` (Householder QR of Aᵀ, row by row of A) in `f`. Returns `∏ |L_ii|`.
    fn lq(&mut self) -> f64 {
        self.null_ready = false;
        let (m, n) = (self.rows, self.n);
        let f = &mut self.f[..m * n];
        f.copy_from_slice(&self.a[..m * n]);
        let (tau, dinv) = (&mut self.tau, &mut self.dinv);
        let fixed = match (m, n) {
            (6, 7) => lq_fixed::<6, 7>(f, tau, dinv),
            (3, 7) => lq_fixed::<3, 7>(f, tau, dinv),
            (3, 6) => lq_fixed::<3, 6>(f, tau, dinv),
            _ => None,
        };
        if let Some(det) = fixed {
            return det;
        }
        let mut det = 1.0;
        for k in 0..m {
            let (top, bottom) = f.split_at_mut((k + 1) * n);
            let v = &mut top[k * n..];
            let alpha = v[k];
            let tail2 = dot(&v[k + 1..], &v[k + 1..]);
            if tail2 == 0.0 {
                self.tau[k] = 0.0;
                self.dinv[k] = 1.0 / alpha;
                det *= alpha.abs();
                continue;
            }
            let beta = -alpha.signum() * (alpha * alpha + tail2).sqrt();
            let beta = if beta == 0.0 { tail2.sqrt() } else { beta };
            let tau = (beta - alpha) / beta;
            self.tau[k] = tau;
            let scale = 1.0 / (alpha - beta);
            v[k + 1..].iter_mut().for_each(|x| *x *= scale);
            v[k] = beta;
            self.dinv[k] = 1.0 / beta;
            det *= beta.abs();
            for row in bottom.chunks_exact_mut(n) {
                let s = tau * (row[k] + dot(&v[k + 1..], &row[k + 1..]));
                row[k] -= s;
                for (x, y) in row[k + 1..].iter_mut().zip(&v[k + 1..]) {
                    *x -= s * y;
                }
            }
        }
        det
    }

    /// `t1 ← S⁻¹ t1` (or `S⁻ᵀ t1`) for the square factor `S`: A itself, or the LQ's L.
    fn s_apply(&mut self, transposed: bool) {
        let (m, n) = (self.rows, self.n);
        match (m == n, transposed) {
            (true, false) => self.lu_apply(),
            (true, true) => self.lu_apply_transposed(),
            (false, false) => {
                let (f, x) = (&self.f, &mut self.t1[..m]);
                for r in 0..m {
                    let s = dot(&f[r * n..r * n + r], &x[..r]);
                    x[r] = (x[r] - s) * self.dinv[r];
                }
            }
            (false, true) => {
                // Lᵀ y = x, column-oriented: rows of L.
                let (f, x) = (&self.f, &mut self.t1[..m]);
                for r in (0..m).rev() {
                    let row = &f[r * n..r * n + r + 1];
                    let yr = x[r] * self.dinv[r];
                    x[r] = yr;
                    for (xi, l) in x[..r].iter_mut().zip(&row[..r]) {
                        *xi -= l * yr;
                    }
                }
            }
        }
    }

    /// S⁻¹ into `inv` (m × m), column by column.
    fn invert_s(&mut self) {
        let m = self.rows;
        for c in 0..m {
            self.t1[..m].fill(0.0);
            self.t1[c] = 1.0;
            self.s_apply(false);
            for r in 0..m {
                self.inv[r * m + c] = self.t1[r];
            }
        }
    }

    /// Entry `(r, c)` of the square factor `S`.
    fn s_at(&self, r: usize, c: usize) -> f64 {
        let n = self.n;
        if self.rows == n {
            self.a[r * n + c]
        } else if c <= r {
            self.f[r * n + c]
        } else {
            0.0
        }
    }

    /// The passes σ_min's and σ_max's iterations took in the last estimate of the monitor
    /// (diagnostics: the warm start's effect).
    pub fn estimate_passes(&self) -> [usize; 2] {
        self.passes
    }

    /// ‖S⁻¹‖ = 1/σ_min by inverse iteration on `S⁻¹ S⁻ᵀ`, warm-started from the previous
    /// call with the same row count; `None` when it does not converge.
    fn inverse_norm(&mut self) -> Option<f64> {
        let m = self.rows;
        // Each pass gives two successive estimates of ‖S⁻¹‖ from the unit v: ‖S⁻ᵀ v‖ and
        // ‖S⁻¹ S⁻ᵀ v‖ / ‖S⁻ᵀ v‖ (never smaller, never above ‖S⁻¹‖); they agree when v is the
        // singular vector, which is the convergence test.
        let mut v = self.warm_min[m].take();
        let mut inv_norm = None;
        for pass in 1..=MAX_ITERATIONS {
            self.passes[0] = pass;
            self.t1[..m].copy_from_slice(&v);
            self.s_apply(true);
            let first = norm(&self.t1[..m]);
            self.s_apply(false);
            let z = norm(&self.t1[..m]);
            if z.is_nan() || z <= 0.0 || z.is_infinite() {
                break;
            }
            let scale = 1.0 / z;
            v.iter_mut().zip(&self.t1[..m]).for_each(|(a, b)| *a = b * scale);
            let second = z / first;
            if (second - first).abs() <= CONVERGED * second {
                inv_norm = Some(second);
                break;
            }
        }
        self.warm_min[m].keep(v);
        inv_norm
    }

    /// σ_min by inverse iteration on `S⁻¹ S⁻ᵀ` and, when asked for
    /// ([`Kernel::set_condition`]), σ_max by power iteration on `A Aᵀ`, both warm-started
    /// from the previous solve with the same row count; the SVD when either does not
    /// converge.
    fn estimate(&mut self, monitor: &mut Monitor) {
        let (m, n) = (self.rows, self.n);
        let Some(inv_norm) = self.inverse_norm() else {
            self.exact_into(monitor);
            return;
        };
        monitor.sigma_min = 1.0 / inv_norm;
        monitor.sigma_max = None;
        monitor.condition = None;
        if !self.condition {
            return;
        }
        // The same two estimates of σ_max from `A Aᵀ`: ‖Aᵀ v‖ and ‖A Aᵀ v‖ / ‖Aᵀ v‖.
        let mut v = self.warm_max[m].take();
        let mut sigma_max = f64::NAN;
        for pass in 1..=MAX_ITERATIONS {
            self.passes[1] = pass;
            let a = &self.a[..m * n];
            let unrolled = match (m, n) {
                (7, 7) => power_pass_fixed::<7, 7>(a, &mut v, &mut self.t2),
                (6, 7) => power_pass_fixed::<6, 7>(a, &mut v, &mut self.t2),
                (6, 6) => power_pass_fixed::<6, 6>(a, &mut v, &mut self.t2),
                _ => false,
            };
            if !unrolled {
                self.t2.fill(0.0);
                for (r, vr) in v.iter().enumerate() {
                    for (u, x) in self.t2.iter_mut().zip(&a[r * n..(r + 1) * n]) {
                        *u += x * vr;
                    }
                }
                for (r, vr) in v.iter_mut().enumerate() {
                    *vr = dot(&a[r * n..(r + 1) * n], &self.t2);
                }
            }
            let first = norm(&self.t2);
            let w = norm(&v);
            if w.is_nan() || w <= 0.0 || w.is_infinite() {
                break;
            }
            let scale = 1.0 / w;
            v.iter_mut().for_each(|a| *a *= scale);
            let second = w / first;
            if (second - first).abs() <= CONVERGED * second {
                sigma_max = second;
                break;
            }
        }
        self.warm_max[m].keep(v);
        if sigma_max.is_finite() {
            monitor.sigma_max = Some(sigma_max);
            monitor.condition = Some(sigma_max * inv_norm);
        } else {
            self.exact_into(monitor);
        }
    }

    /// Removes from `g` its component in the row space of the last factored system:
    /// `g ← (I − A⁺ A) g`, the null-space projection. Returns `false` (and leaves `g`) when
    /// the factorisation broke down (a singular system).
    pub fn project_out_row_space(&mut self, g: &mut [f64]) -> bool {
        let (m, n) = (self.rows, self.n);
        if m == 0 {
            return true;
        }
        if !self.factored {
            return false;
        }
        if m + 1 == n {
            // One free direction: `g ← w (w·g)` for the unit null vector `w`.
            self.make_null();
            let along = dot(&self.null, g);
            g.iter_mut().zip(&self.null).for_each(|(a, w)| *a = w * along);
            return true;
        }
        for r in 0..m {
            self.t2[r] = dot(self.row(r), g);
        }
        if m == n {
            self.t1.copy_from_slice(&self.t2);
            self.lu_apply();
        } else {
            lq_apply(&self.f, &self.tau, &self.dinv, m, n, &self.t2, &mut self.t1);
        }
        g.iter_mut().zip(&self.t1).for_each(|(a, b)| *a -= b);
        true
    }

    /// The unit vector spanning the null space of the system held when it is `(n − 1) × n`
    /// (the last orthogonal direction of its LQ), factoring the system first unless its last
    /// factorisation was of these rows; `None` for another shape or when a pivot vanishes.
    pub fn null_direction(&mut self) -> Option<&[f64]> {
        if self.rows + 1 != self.n || !(self.factored || self.factor()) {
            return None;
        }
        self.make_null();
        Some(&self.null)
    }

    /// `null` ← the unit null vector of the factored `(n − 1) × n` system, unless made since
    /// the factorisation.
    fn make_null(&mut self) {
        let (m, n) = (self.rows, self.n);
        if self.null_ready {
            return;
        }
        self.null.fill(0.0);
        self.null[n - 1] = 1.0;
        let fixed = match (m, n) {
            (6, 7) => reflect_fixed::<6, 7>(&self.f, &self.tau, &mut self.null),
            _ => false,
        };
        if !fixed {
            reflect(&self.f, &self.tau, m, n, &mut self.null);
        }
        self.null_ready = true;
    }

    /// `x = Aᵀ (A Aᵀ + λ² I)⁻¹ b` by Cholesky (the damped minimum-norm solution).
    fn damped(&mut self, lambda: f64) {
        let (m, n) = (self.rows, self.n);
        let g = &mut self.g;
        for i in 0..m {
            for j in 0..=i {
                let mut v = dot(&self.a[i * n..(i + 1) * n], &self.a[j * n..(j + 1) * n]);
                if i == j {
                    v += lambda * lambda;
                }
                g[i * m + j] = v;
            }
        }
        for j in 0..m {
            let d = g[j * m + j] - dot(&g[j * m..j * m + j], &g[j * m..j * m + j]);
            if d.is_nan() || d <= 0.0 {
                self.x.fill(f64::NAN);
                return;
            }
            let d = d.sqrt();
            g[j * m + j] = d;
            for i in j + 1..m {
                let s = (0..j).map(|k| g[i * m + k] * g[j * m + k]).sum::<f64>();
                g[i * m + j] = (g[i * m + j] - s) / d;
            }
        }
        let y = &mut self.t1;
        for i in 0..m {
            let s = dot(&g[i * m..i * m + i], &y[..i]);
            y[i] = (self.b[i] - s) / g[i * m + i];
        }
        for i in (0..m).rev() {
            let s = (i + 1..m).map(|k| g[k * m + i] * y[k]).sum::<f64>();
            y[i] = (y[i] - s) / g[i * m + i];
        }
        for c in 0..n {
            self.x[c] = (0..m).map(|r| self.a[r * n + c] * y[r]).sum();
        }
    }

    /// The monitor's σ values from [`Kernel::exact_sigma`], marked exact; returns σ_min.
    fn exact_into(&self, monitor: &mut Monitor) -> f64 {
        let (lo, hi) = self.exact_sigma();
        monitor.sigma_min = lo;
        monitor.sigma_max = Some(hi);
        monitor.condition = Some(if lo > 0.0 { hi / lo } else { f64::MAX });
        monitor.exact = true;
        lo
    }

    /// The extreme singular values of `S` by a fixed-size SVD (no heap): S is placed in the
    /// top-left block of an 8 × 8 or 16 × 16 matrix padded with `c I`, `c` the RMS of the
    /// singular values (between σ_min and σ_max, so it changes neither).
    fn exact_sigma(&self) -> (f64, f64) {
        let m = self.rows;
        let mut f2 = 0.0;
        for r in 0..m {
            for c in 0..m {
                f2 += self.s_at(r, c).powi(2);
            }
        }
        let c = (f2 / m as f64).sqrt();
        macro_rules! padded {
            ($n:literal) => {{
                let big = SMatrix::<f64, $n, $n>::from_fn(|r, col| {
                    if r < m && col < m {
                        self.s_at(r, col)
                    } else if r == col {
                        c
                    } else {
                        0.0
                    }
                });
                let sv = big.singular_values();
                (sv.min(), sv.max())
            }};
        }
        if m <= 8 { padded!(8) } else { padded!(16) }
    }
}

/// `x ← Q̃ x` for the LQ's orthogonal factor `Q̃ = H_0 ⋯ H_{m−1}` (the reflections that end
/// [`lq_apply`]). Applied to `e_{n−1}` when `m = n − 1`: the unit vector spanning the
/// system's null space.
fn reflect(f: &[f64], tau: &[f64], m: usize, n: usize, x: &mut [f64]) {
    for k in (0..m).rev() {
        if tau[k] == 0.0 {
            continue;
        }
        let v = &f[k * n + k + 1..(k + 1) * n];
        let s = tau[k] * (x[k] + dot(v, &x[k + 1..]));
        x[k] -= s;
        for (xi, vi) in x[k + 1..].iter_mut().zip(v) {
            *xi -= s * vi;
        }
    }
}

/// [`reflect`] for sizes known at compile time (the loops unrolled); `false` (nothing done)
/// if the slices do not have the sizes.
fn reflect_fixed<const M: usize, const N: usize>(f: &[f64], tau: &[f64], x: &mut [f64]) -> bool {
    let (rows, _) = f.as_chunks::<N>();
    let (Some(l), Some(tau), Ok(x)) = (
        rows.first_chunk::<M>(),
        tau.first_chunk::<M>(),
        <&mut [f64; N]>::try_from(x),
    ) else {
        return false;
    };
    reflect_array(l, tau, x);
    true
}

/// [`reflect`] on arrays of the sizes (the loops unrolled).
fn reflect_array<const M: usize, const N: usize>(l: &[[f64; N]; M], tau: &[f64; M], x: &mut [f64; N]) {
    for k in (0..M).rev() {
        if tau[k] == 0.0 {
            continue;
        }
        let v = &l[k][k + 1..];
        let s = tau[k] * (x[k] + v.iter().zip(&x[k + 1..]).map(|(a, b)| a * b).sum::<f64>());
        x[k] -= s;
        for (xi, vi) in x[k + 1..].iter_mut().zip(v) {
            *xi -= s * vi;
        }
    }
}

/// `x = Q [L⁻¹ b; 0]` for the LQ factor in `f` (row-major m × n, Householder vectors right of
/// the diagonal) and its `tau`.
fn lq_apply(f: &[f64], tau: &[f64], dinv: &[f64], m: usize, n: usize, b: &[f64], x: &mut [f64]) {
    let done = match (m, n) {
        (6, 7) => lq_apply_fixed::<6, 7>(f, tau, dinv, b, x),
        (3, 7) => lq_apply_fixed::<3, 7>(f, tau, dinv, b, x),
        (3, 6) => lq_apply_fixed::<3, 6>(f, tau, dinv, b, x),
        _ => false,
    };
    if done {
        return;
    }
    x.fill(0.0);
    for r in 0..m {
        let s = dot(&f[r * n..r * n + r], &x[..r]);
        x[r] = (b[r] - s) * dinv[r];
    }
    reflect(f, tau, m, n, x);
}

/// [`lq_apply`] for sizes known at compile time: the same operations in the same order, the
/// loops unrolled. `false` (nothing done) if the slices do not have the sizes.
fn lq_apply_fixed<const M: usize, const N: usize>(
    f: &[f64],
    tau: &[f64],
    dinv: &[f64],
    b: &[f64],
    x: &mut [f64],
) -> bool {
    let (rows, _) = f.as_chunks::<N>();
    let (Some(l), Some(tau), Some(dinv), Some(b), Ok(x)) = (
        rows.first_chunk::<M>(),
        tau.first_chunk::<M>(),
        dinv.first_chunk::<M>(),
        b.first_chunk::<M>(),
        <&mut [f64; N]>::try_from(x),
    ) else {
        return false;
    };
    *x = [0.0; N];
    for r in 0..M {
        let s: f64 = l[r][..r].iter().zip(&x[..r]).map(|(a, b)| a * b).sum();
        x[r] = (b[r] - s) * dinv[r];
    }
    reflect_array(l, tau, x);
    true
}

/// [`Kernel::lu`] for a size known at compile time (the same operations in the same order, so
/// the same factor), each elimination step with its column a constant ([`lu_step`]): every
/// loop has constant bounds and unrolls (7 × 7: 0.66 k instructions instead of 1.41 k with
/// the step a variable). `None` if the slices do not have the size `N` (at most 7).
fn lu_fixed<const N: usize>(f: &mut [f64], piv: &mut [usize], dinv: &mut [f64]) -> Option<f64> {
    let (rows, rest) = f.as_chunks_mut::<N>();
    if !rest.is_empty() || piv.len() < N || dinv.len() < N || N > 7 {
        return None;
    }
    let u = <&mut [[f64; N]; N]>::try_from(rows).ok()?;
    let mut det = 1.0;
    let regular = lu_step::<N, 0>(u, piv, dinv, &mut det)
        && lu_step::<N, 1>(u, piv, dinv, &mut det)
        && lu_step::<N, 2>(u, piv, dinv, &mut det)
        && lu_step::<N, 3>(u, piv, dinv, &mut det)
        && lu_step::<N, 4>(u, piv, dinv, &mut det)
        && lu_step::<N, 5>(u, piv, dinv, &mut det)
        && lu_step::<N, 6>(u, piv, dinv, &mut det);
    Some(if regular { det } else { 0.0 })
}

/// Step `K` of [`lu_fixed`] (nothing for `K ≥ N`): the pivot of column `K` by partial pivoting,
/// the row swap, and the elimination below it. `false` at a zero pivot.
#[inline(always)]
fn lu_step<const N: usize, const K: usize>(
    u: &mut [[f64; N]; N],
    piv: &mut [usize],
    dinv: &mut [f64],
    det: &mut f64,
) -> bool {
    if K >= N {
        return true;
    }
    let mut p = K;
    for i in K + 1..N {
        if u[i][K].abs() > u[p][K].abs() {
            p = i;
        }
    }
    piv[K] = p;
    if p != K {
        u.swap(p, K);
        *det = -*det;
    }
    let d = u[K][K];
    *det *= d;
    if d == 0.0 {
        return false;
    }
    let dk = 1.0 / d;
    dinv[K] = dk;
    let pivot = u[K];
    for row in u[K + 1..].iter_mut() {
        let l = row[K] * dk;
        row[K] = l;
        for j in K + 1..N {
            row[j] -= l * pivot[j];
        }
    }
    true
}

/// [`Kernel::lq`] for sizes known at compile time (the free task solve of 7 joints, position
/// tasks): the same operations in the same order, with the loops unrolled. `None` if the
/// slices do not have the sizes.
fn lq_fixed<const M: usize, const N: usize>(f: &mut [f64], tau: &mut [f64], dinv: &mut [f64]) -> Option<f64> {
    let (rows, rest) = f.as_chunks_mut::<N>();
    if !rest.is_empty() || tau.len() < M || dinv.len() < M || M > 7 {
        return None;
    }
    let a = <&mut [[f64; N]; M]>::try_from(rows).ok()?;
    let mut det = 1.0;
    lq_step::<M, N, 0>(a, tau, dinv, &mut det);
    lq_step::<M, N, 1>(a, tau, dinv, &mut det);
    lq_step::<M, N, 2>(a, tau, dinv, &mut det);
    lq_step::<M, N, 3>(a, tau, dinv, &mut det);
    lq_step::<M, N, 4>(a, tau, dinv, &mut det);
    lq_step::<M, N, 5>(a, tau, dinv, &mut det);
    lq_step::<M, N, 6>(a, tau, dinv, &mut det);
    Some(det)
}

/// Step `K` of [`lq_fixed`] (nothing for `K ≥ M`), its row a constant so that every loop has
/// constant bounds (as [`lu_step`]): the Householder reflection of row `K` right of the
/// diagonal, applied to the rows below.
#[inline(always)]
fn lq_step<const M: usize, const N: usize, const K: usize>(
    a: &mut [[f64; N]; M],
    tau: &mut [f64],
    dinv: &mut [f64],
    det: &mut f64,
) {
    if K >= M {
        return;
    }
    let (top, bottom) = a.split_at_mut(K + 1);
    let v = &mut top[K];
    let alpha = v[K];
    let tail2 = v[K + 1..].iter().map(|x| x * x).sum::<f64>();
    if tail2 == 0.0 {
        tau[K] = 0.0;
        dinv[K] = 1.0 / alpha;
        *det *= alpha.abs();
        return;
    }
    let beta = -alpha.signum() * (alpha * alpha + tail2).sqrt();
    let beta = if beta == 0.0 { tail2.sqrt() } else { beta };
    let t = (beta - alpha) / beta;
    tau[K] = t;
    let scale = 1.0 / (alpha - beta);
    v[K + 1..].iter_mut().for_each(|x| *x *= scale);
    v[K] = beta;
    dinv[K] = 1.0 / beta;
    *det *= beta.abs();
    for row in bottom.iter_mut() {
        let d: f64 = v[K + 1..].iter().zip(&row[K + 1..]).map(|(x, y)| x * y).sum();
        let s = t * (row[K] + d);
        row[K] -= s;
        for (x, y) in row[K + 1..].iter_mut().zip(&v[K + 1..]) {
            *x -= s * y;
        }
    }
}

/// [`Kernel`]'s LU solves for a size known at compile time (the common 6 and 7 joints), so
/// that the loops unroll: `x ← A⁻¹ x`, or `x ← A⁻ᵀ x` when `transposed`. Returns `false`
/// (and does nothing) if the slices do not have the size `N`.
fn lu_apply_fixed<const N: usize>(
    f: &[f64],
    piv: &[usize],
    dinv: &[f64],
    x: &mut [f64],
    transposed: bool,
) -> bool {
    let (rows, rest) = f.as_chunks::<N>();
    let (Ok(u), true, Ok(x), Ok(piv), Ok(dinv)) = (
        <&[[f64; N]; N]>::try_from(rows),
        rest.is_empty(),
        <&mut [f64; N]>::try_from(x),
        <&[usize; N]>::try_from(piv),
        <&[f64; N]>::try_from(dinv),
    ) else {
        return false;
    };
    if !transposed {
        for (k, &p) in piv.iter().enumerate() {
            x.swap(k, p.min(N - 1));
        }
        for i in 1..N {
            let mut s = x[i];
            for j in 0..i {
                s -= u[i][j] * x[j];
            }
            x[i] = s;
        }
        for i in (0..N).rev() {
            let mut s = x[i];
            for j in i + 1..N {
                s -= u[i][j] * x[j];
            }
            x[i] = s * dinv[i];
        }
    } else {
        for j in 0..N {
            let wj = x[j] * dinv[j];
            x[j] = wj;
            for i in j + 1..N {
                x[i] -= u[j][i] * wj;
            }
        }
        for j in (0..N).rev() {
            let uj = x[j];
            for i in 0..j {
                x[i] -= u[j][i] * uj;
            }
        }
        for k in (0..N).rev() {
            x.swap(k, piv[k].min(N - 1));
        }
    }
    true
}

/// [`lu_apply_fixed`] (not transposed) on two right-hand sides at once, each with the same
/// operations in the same order; `false` (nothing done) if the slices do not have the sizes.
fn lu_apply_pair_fixed<const N: usize>(
    f: &[f64],
    piv: &[usize],
    dinv: &[f64],
    x: &mut [f64],
    y: &mut [f64],
) -> bool {
    let (rows, rest) = f.as_chunks::<N>();
    let (Ok(u), true, Ok(x), Ok(y), Ok(piv), Ok(dinv)) = (
        <&[[f64; N]; N]>::try_from(rows),
        rest.is_empty(),
        <&mut [f64; N]>::try_from(x),
        <&mut [f64; N]>::try_from(y),
        <&[usize; N]>::try_from(piv),
        <&[f64; N]>::try_from(dinv),
    ) else {
        return false;
    };
    let mut v: [[f64; 2]; N] = std::array::from_fn(|i| [x[i], y[i]]);
    for (k, &p) in piv.iter().enumerate() {
        v.swap(k, p.min(N - 1));
    }
    for i in 1..N {
        let mut s = v[i];
        for j in 0..i {
            s[0] -= u[i][j] * v[j][0];
            s[1] -= u[i][j] * v[j][1];
        }
        v[i] = s;
    }
    for i in (0..N).rev() {
        let mut s = v[i];
        for j in i + 1..N {
            s[0] -= u[i][j] * v[j][0];
            s[1] -= u[i][j] * v[j][1];
        }
        v[i] = [s[0] * dinv[i], s[1] * dinv[i]];
    }
    for (i, [a, b]) in v.into_iter().enumerate() {
        x[i] = a;
        y[i] = b;
    }
    true
}

/// One power-iteration pass for a size known at compile time: `u = Aᵀ v` into `u`, then
/// `v ← A u` (not normalised). `false` (nothing done) if the slices do not have the sizes.
fn power_pass_fixed<const M: usize, const N: usize>(a: &[f64], v: &mut [f64], u: &mut [f64]) -> bool {
    let (rows, rest) = a.as_chunks::<N>();
    let (Ok(a), true, Ok(v), Ok(u)) = (
        <&[[f64; N]; M]>::try_from(rows),
        rest.is_empty(),
        <&mut [f64; M]>::try_from(v),
        <&mut [f64; N]>::try_from(u),
    ) else {
        return false;
    };
    *u = [0.0; N];
    for (row, vr) in a.iter().zip(v.iter()) {
        for (uj, x) in u.iter_mut().zip(row) {
            *uj += x * vr;
        }
    }
    for (vr, row) in v.iter_mut().zip(a) {
        *vr = row.iter().zip(u.iter()).map(|(x, y)| x * y).sum();
    }
    true
}
