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
//! [`DenseSolver::new`].

use nalgebra::SMatrix;

mod bounds;
mod factor;

use bounds::{Reference, Warm};
use factor::*;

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

/// How the last solve went: the rates are in [`DenseSolver::x`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Solved {
    /// The singularity monitor of the system (σ_min `NaN` and σ_max `None` when the solve was
    /// asked for the rates only and the regime was regular).
    pub monitor: Monitor,
    /// Regular, damped or singular.
    pub status: Status,
}

/// Buffers for systems of up to `n` rows and exactly `n` columns.
#[derive(Clone, Debug)]
pub struct DenseSolver {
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

impl DenseSolver {
    /// Buffers for `n` columns (the robot's joints), `n ≤ MAX_DOF`.
    pub fn new(n: usize) -> Self {
        assert!(n <= MAX_DOF, "the kernel handles up to {MAX_DOF} joints");
        DenseSolver {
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

    /// Factors the system (LU or LQ) without solving, for [`DenseSolver::project_out_row_space`];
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

    /// Completes the monitor of a solve made by [`DenseSolver::solve_rates`] (σ values left `NaN`
    /// in the regular regime), as [`DenseSolver::solve`] would have reported it.
    pub fn complete_monitor(&mut self, solved: &mut Solved) {
        if solved.monitor.sigma_min.is_nan() && self.factored && self.rows > 0 {
            self.estimate(&mut solved.monitor);
        }
    }

    /// The singularity monitor of the system alone, without a solve (the right-hand side is
    /// not read): det from the LU (or `∏ |L_ii|` of the LQ), σ_min (and σ_max when
    /// [`DenseSolver::set_condition`] asks for it) by the warm-started iterations, from the SVD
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

    /// [`DenseSolver::solve`] (`report`) or [`DenseSolver::solve_rates`] that also writes
    /// `out ← A⁻¹ e_r` ([`DenseSolver::unit_solution`]) for a square system solved exactly, in the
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
        let (status, unit_written) = self.apply(decision, unit);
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

    /// Carries out the policy's `decision` on the factored system: the exact solution (with
    /// `A⁻¹ e_r` into `unit` for a square one, in the same pass), the damped one, or none.
    /// Returns the status and whether `unit` was written.
    fn apply(&mut self, decision: Decision, unit: Option<(usize, &mut [f64])>) -> (Status, bool) {
        let (m, n) = (self.rows, self.n);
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
        (status, unit_written)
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
}
