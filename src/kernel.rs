//! The extended system of one control tick solved in preallocated buffers (seed Eq. 16–19):
//! LU for the square K N_sa, an LQ factorisation for a wide system (redundancy left), the
//! determinant from the factor the solve already has, and σ_min by warm-started inverse
//! iteration with a guaranteed lower bound, so that an exact SVD is needed only where the
//! policy's decision depends on it.
//!
//! * Square `A` (n × n): `P A = L U` with partial pivoting; `det A = ±∏ U_ii`.
//! * Wide `A` (m × n, m < n): `A = L Qᵀ` (Householder QR of `Aᵀ`), so the singular values of
//!   the m × m triangle `L` are those of `A` and `∏ |L_ii| = √det(A Aᵀ)`, the product of the
//!   singular values; the minimum-norm solution is `x = Q [L⁻¹ b; 0]`.
//!
//! For the square factor `S` (A itself, or L) the explicit inverse gives
//! `σ_min ≥ 1/‖S⁻¹‖_F` (a bound never more than √m below σ_min). When that bound clears the
//! policy threshold the step is certainly regular and σ_min is the converged inverse
//! iteration estimate; otherwise the singular values come from an SVD of `S` (nalgebra,
//! fixed size, no heap), so every decision is the one an SVD would take. Nothing here
//! allocates after [`Kernel::new`].

use nalgebra::SMatrix;

use crate::solver::{Monitor, Policy, Status};

/// The largest number of joints the kernel handles.
pub const MAX_DOF: usize = 16;

/// Relative change of the σ estimates at which the iterations stop.
const CONVERGED: f64 = 1e-14;
/// Iterations after which an unconverged estimate falls back to the SVD.
const MAX_ITERATIONS: usize = 40;

/// How the last solve went: the rates are in [`Kernel::x`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Solved {
    /// The singularity monitor of the system.
    pub monitor: Monitor,
    /// Regular, damped or singular.
    pub status: Status,
}

/// Buffers for systems of up to `n` rows and exactly `n` columns.
#[derive(Clone, Debug)]
pub struct Kernel {
    n: usize,
    rows: usize,
    /// The system, row-major m × n.
    a: Vec<f64>,
    /// Its right-hand side.
    b: Vec<f64>,
    /// LU (square) or LQ with Householder vectors (wide), row-major.
    f: Vec<f64>,
    piv: Vec<usize>,
    tau: Vec<f64>,
    /// The square factor S (m × m) whose singular values are A's, and its inverse.
    s: Vec<f64>,
    s_inv: Vec<f64>,
    /// Warm starts of the σ_min and σ_max iterations, one pair per row count.
    warm_min: Vec<Vec<f64>>,
    warm_max: Vec<Vec<f64>>,
    t1: Vec<f64>,
    t2: Vec<f64>,
    /// Whether the last factorisation has no zero pivot.
    factored: bool,
    /// The solution.
    x: Vec<f64>,
}

impl Kernel {
    /// Buffers for `n` columns (the robot's joints), `n ≤ MAX_DOF`.
    pub fn new(n: usize) -> Self {
        assert!(n <= MAX_DOF, "the kernel handles up to {MAX_DOF} joints");
        let start = |m: usize| vec![1.0 / (m.max(1) as f64).sqrt(); m];
        Kernel {
            n,
            rows: 0,
            a: vec![0.0; n * n],
            b: vec![0.0; n],
            f: vec![0.0; n * n],
            piv: vec![0; n],
            tau: vec![0.0; n],
            s: vec![0.0; n * n],
            s_inv: vec![0.0; n * n],
            warm_min: (0..=n).map(start).collect(),
            warm_max: (0..=n).map(start).collect(),
            t1: vec![0.0; n],
            t2: vec![0.0; n],
            factored: false,
            x: vec![0.0; n],
        }
    }

    /// Columns.
    pub fn columns(&self) -> usize {
        self.n
    }

    /// Sets the row count (at most the column count) and zeroes the system.
    pub fn reset(&mut self, rows: usize) {
        assert!(rows <= self.n, "more rows than joints");
        self.rows = rows;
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

    /// Row `r` of the system.
    pub fn row(&self, r: usize) -> &[f64] {
        &self.a[r * self.n..(r + 1) * self.n]
    }

    /// The right-hand side, to be written.
    pub fn rhs_mut(&mut self) -> &mut [f64] {
        &mut self.b[..self.rows]
    }

    /// The solution of the last [`Kernel::solve`].
    pub fn x(&self) -> &[f64] {
        &self.x
    }

    /// Solves the system under `policy`: exact, damped or stopped, with the monitor. A
    /// non-finite entry is reported as `Err` with the row (or `rows` for the right-hand side).
    pub fn solve(&mut self, policy: &Policy) -> Result<Solved, usize> {
        let (m, n) = (self.rows, self.n);
        if let Some(r) = (0..m).find(|&r| self.row(r).iter().any(|v| !v.is_finite())) {
            return Err(r);
        }
        if self.b[..m].iter().any(|v| !v.is_finite()) {
            return Err(m);
        }
        self.x.fill(0.0);
        self.factored = false;
        if m == 0 {
            let monitor = Monitor {
                det: 1.0,
                sigma_min: f64::MAX,
                sigma_max: 0.0,
                condition: 1.0,
                exact: true,
            };
            return Ok(Solved {
                monitor,
                status: Status::Regular,
            });
        }
        let (det, factored) = if m == n { self.lu() } else { self.lq() };
        self.factored = factored;
        let mut monitor = self.estimate(det, factored);
        let threshold = match *policy {
            Policy::Damp { threshold, .. } | Policy::Stop { threshold } => threshold,
        };
        let lower = if factored { self.lower_bound() } else { 0.0 };
        if lower.is_nan() || lower < threshold || !monitor.sigma_min.is_finite() {
            let (lo, hi) = self.exact_sigma();
            monitor.sigma_min = lo;
            monitor.sigma_max = hi;
            monitor.condition = if lo > 0.0 { hi / lo } else { f64::MAX };
            monitor.exact = true;
        }
        let status = match crate::solver::decide(policy, monitor.sigma_min) {
            crate::solver::Decision::Exact if factored => {
                if m == n {
                    self.lu_solve();
                } else {
                    self.lq_solve();
                }
                Status::Regular
            }
            crate::solver::Decision::Exact => {
                // Regular by the SVD yet the factorisation broke down: damp minimally.
                self.damped(0.0);
                Status::Regular
            }
            crate::solver::Decision::Damp(lambda) => {
                self.damped(lambda);
                Status::Damped { damping: lambda }
            }
            crate::solver::Decision::Stop => Status::Singular,
        };
        if self.x.iter().any(|v| !v.is_finite()) {
            self.x.fill(0.0);
            return Ok(Solved {
                monitor,
                status: Status::Singular,
            });
        }
        Ok(Solved { monitor, status })
    }

    /// `P A = L U` in `f`; `s` gets A. Returns det and whether U has no zero pivot.
    fn lu(&mut self) -> (f64, bool) {
        let n = self.n;
        self.f[..n * n].copy_from_slice(&self.a[..n * n]);
        self.s[..n * n].copy_from_slice(&self.a[..n * n]);
        let f = &mut self.f;
        let mut det = 1.0;
        for k in 0..n {
            let p = (k..n)
                .max_by(|&i, &j| f[i * n + k].abs().total_cmp(&f[j * n + k].abs()))
                .unwrap_or(k);
            self.piv[k] = p;
            if p != k {
                for j in 0..n {
                    f.swap(k * n + j, p * n + j);
                }
                det = -det;
            }
            let d = f[k * n + k];
            det *= d;
            if d == 0.0 {
                continue;
            }
            for i in k + 1..n {
                let l = f[i * n + k] / d;
                f[i * n + k] = l;
                for j in k + 1..n {
                    f[i * n + j] -= l * f[k * n + j];
                }
            }
        }
        let ok = det != 0.0 && det.is_finite();
        if ok {
            // S⁻¹ = A⁻¹ column by column.
            for c in 0..n {
                self.t1.fill(0.0);
                self.t1[c] = 1.0;
                self.lu_apply();
                for r in 0..n {
                    self.s_inv[r * n + c] = self.t1[r];
                }
            }
        }
        (det, ok)
    }

    /// `t1 ← A⁻¹ t1` from the LU.
    fn lu_apply(&mut self) {
        let n = self.n;
        let (f, x) = (&self.f, &mut self.t1);
        for k in 0..n {
            x.swap(k, self.piv[k]);
        }
        for i in 0..n {
            let mut s = x[i];
            for j in 0..i {
                s -= f[i * n + j] * x[j];
            }
            x[i] = s;
        }
        for i in (0..n).rev() {
            let mut s = x[i];
            for j in i + 1..n {
                s -= f[i * n + j] * x[j];
            }
            x[i] = s / f[i * n + i];
        }
    }

    fn lu_solve(&mut self) {
        let n = self.n;
        self.t1[..n].copy_from_slice(&self.b[..n]);
        self.lu_apply();
        self.x[..n].copy_from_slice(&self.t1[..n]);
    }

    /// `A = L Qᵀ` (Householder QR of Aᵀ, row by row of A) in `f`; `s` gets L. Returns
    /// `∏ |L_ii|` and whether L has no zero diagonal.
    fn lq(&mut self) -> (f64, bool) {
        let (m, n) = (self.rows, self.n);
        self.f[..m * n].copy_from_slice(&self.a[..m * n]);
        let f = &mut self.f;
        for k in 0..m {
            let alpha = f[k * n + k];
            let tail: f64 = (k + 1..n)
                .map(|i| f[k * n + i] * f[k * n + i])
                .sum::<f64>()
                .sqrt();
            if tail == 0.0 {
                self.tau[k] = 0.0;
                continue;
            }
            let beta = -alpha.signum() * alpha.hypot(tail);
            let beta = if beta == 0.0 { tail } else { beta };
            self.tau[k] = (beta - alpha) / beta;
            let scale = 1.0 / (alpha - beta);
            for i in k + 1..n {
                f[k * n + i] *= scale;
            }
            f[k * n + k] = beta;
            for j in k + 1..m {
                let mut s = f[j * n + k];
                for i in k + 1..n {
                    s += f[k * n + i] * f[j * n + i];
                }
                s *= self.tau[k];
                f[j * n + k] -= s;
                for i in k + 1..n {
                    f[j * n + i] -= s * f[k * n + i];
                }
            }
        }
        let mut det = 1.0;
        for r in 0..m {
            for c in 0..m {
                self.s[r * m + c] = if c <= r { f[r * n + c] } else { 0.0 };
            }
            det *= f[r * n + r].abs();
        }
        let ok = det != 0.0 && det.is_finite();
        if ok {
            // L⁻¹, lower triangular, by forward substitution on the unit vectors.
            let s = &self.s;
            for c in 0..m {
                for r in 0..m {
                    let mut v = if r == c { 1.0 } else { 0.0 };
                    for j in c..r {
                        v -= s[r * m + j] * self.s_inv[j * m + c];
                    }
                    self.s_inv[r * m + c] = if r < c { 0.0 } else { v / s[r * m + r] };
                }
            }
        }
        (det, ok)
    }

    /// `x = Q [L⁻¹ b; 0]`: the minimum-norm solution.
    fn lq_solve(&mut self) {
        lq_apply(&self.f, &self.tau, self.rows, self.n, &self.b, &mut self.x);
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
        for r in 0..m {
            self.t2[r] = self.row(r).iter().zip(g.iter()).map(|(a, b)| a * b).sum();
        }
        if m == n {
            self.t1[..n].copy_from_slice(&self.t2[..n]);
            self.lu_apply();
        } else {
            lq_apply(&self.f, &self.tau, m, n, &self.t2, &mut self.t1);
        }
        g.iter_mut().zip(&self.t1).for_each(|(a, b)| *a -= b);
        true
    }

    /// `x = Aᵀ (A Aᵀ + λ² I)⁻¹ b` by Cholesky (the damped minimum-norm solution).
    fn damped(&mut self, lambda: f64) {
        let (m, n) = (self.rows, self.n);
        // G = A Aᵀ + λ² I in `f` (m × m, row-major with stride m), then its Cholesky factor.
        for i in 0..m {
            for j in 0..=i {
                let mut g: f64 = (0..n).map(|c| self.a[i * n + c] * self.a[j * n + c]).sum();
                if i == j {
                    g += lambda * lambda;
                }
                self.f[i * m + j] = g;
            }
        }
        let g = &mut self.f;
        for j in 0..m {
            let mut d = g[j * m + j];
            for k in 0..j {
                d -= g[j * m + k] * g[j * m + k];
            }
            if d.is_nan() || d <= 0.0 {
                self.x.fill(f64::NAN);
                return;
            }
            let d = d.sqrt();
            g[j * m + j] = d;
            for i in j + 1..m {
                let mut v = g[i * m + j];
                for k in 0..j {
                    v -= g[i * m + k] * g[j * m + k];
                }
                g[i * m + j] = v / d;
            }
        }
        let y = &mut self.t1;
        for i in 0..m {
            let mut v = self.b[i];
            for k in 0..i {
                v -= g[i * m + k] * y[k];
            }
            y[i] = v / g[i * m + i];
        }
        for i in (0..m).rev() {
            let mut v = y[i];
            for k in i + 1..m {
                v -= g[k * m + i] * y[k];
            }
            y[i] = v / g[i * m + i];
        }
        for c in 0..n {
            self.x[c] = (0..m).map(|r| self.a[r * n + c] * y[r]).sum();
        }
    }

    /// `1/‖S⁻¹‖_F ≤ σ_min`.
    fn lower_bound(&self) -> f64 {
        let m = self.rows;
        let f2: f64 = self.s_inv[..m * m].iter().map(|v| v * v).sum();
        1.0 / f2.sqrt()
    }

    /// σ_min by inverse iteration on `S⁻¹ S⁻ᵀ`, σ_max by power iteration on `Sᵀ S`, both
    /// warm-started from the previous solve with the same row count.
    fn estimate(&mut self, det: f64, factored: bool) -> Monitor {
        let m = self.rows;
        let mut monitor = Monitor {
            det,
            sigma_min: f64::NAN,
            sigma_max: f64::NAN,
            condition: f64::NAN,
            exact: false,
        };
        if !factored {
            return monitor;
        }
        let (s, s_inv) = (&self.s[..m * m], &self.s_inv[..m * m]);
        // ‖S⁻ᵀ v‖ → 1/σ_min and ‖S v‖ → σ_max.
        let inv = iterate(s_inv, m, true, &mut self.warm_min[m], &mut self.t1, &mut self.t2);
        let sigma_min = 1.0 / inv;
        let sigma_max = iterate(s, m, false, &mut self.warm_max[m], &mut self.t1, &mut self.t2);
        monitor.sigma_min = sigma_min;
        monitor.sigma_max = sigma_max;
        monitor.condition = sigma_max / sigma_min;
        monitor
    }

    /// The extreme singular values of `S` by a fixed-size SVD (no heap): S is placed in the
    /// top-left block of an 8 × 8 or 16 × 16 matrix padded with `c I`, `c` the RMS of the
    /// singular values (between σ_min and σ_max, so it changes neither).
    fn exact_sigma(&self) -> (f64, f64) {
        let m = self.rows;
        let s = &self.s[..m * m];
        let c = (s.iter().map(|v| v * v).sum::<f64>() / m as f64).sqrt();
        macro_rules! padded {
            ($n:literal) => {{
                let big = SMatrix::<f64, $n, $n>::from_fn(|r, col| {
                    if r < m && col < m {
                        s[r * m + col]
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

/// `x = Q [L⁻¹ b; 0]` for the LQ factor in `f` (row-major m × n, Householder vectors right of
/// the diagonal) and its `tau`.
fn lq_apply(f: &[f64], tau: &[f64], m: usize, n: usize, b: &[f64], x: &mut [f64]) {
    x.fill(0.0);
    for r in 0..m {
        let mut v = b[r];
        for c in 0..r {
            v -= f[r * n + c] * x[c];
        }
        x[r] = v / f[r * n + r];
    }
    for k in (0..m).rev() {
        if tau[k] == 0.0 {
            continue;
        }
        let mut s = x[k];
        for i in k + 1..n {
            s += f[k * n + i] * x[i];
        }
        s *= tau[k];
        x[k] -= s;
        for i in k + 1..n {
            x[i] -= s * f[k * n + i];
        }
    }
}

/// `y = M v` (or `Mᵀ v` when `transposed`) for the row-major m × m matrix `M`.
fn apply(mat: &[f64], m: usize, transposed: bool, v: &[f64], y: &mut [f64]) {
    for (i, yi) in y.iter_mut().take(m).enumerate() {
        *yi = (0..m)
            .map(|j| if transposed { mat[j * m + i] } else { mat[i * m + j] } * v[j])
            .sum();
    }
}

/// The largest singular value of `M` by power iteration on `MᵀM` from the warm start `v`
/// (updated): `NaN` when it does not converge to [`CONVERGED`] in [`MAX_ITERATIONS`].
/// `first_transposed` applies `Mᵀ` first (the same value, for `M = S⁻¹`: the iteration on
/// `S⁻¹S⁻ᵀ`).
fn iterate(
    mat: &[f64],
    m: usize,
    first_transposed: bool,
    v: &mut [f64],
    t1: &mut [f64],
    t2: &mut [f64],
) -> f64 {
    let norm = |x: &[f64]| x.iter().take(m).map(|a| a * a).sum::<f64>().sqrt();
    let mut prev = f64::NAN;
    for _ in 0..MAX_ITERATIONS {
        apply(mat, m, first_transposed, v, t1);
        let est = norm(t1);
        apply(mat, m, !first_transposed, t1, t2);
        let n2 = norm(t2);
        if n2.is_nan() || n2 <= 0.0 || n2.is_infinite() {
            return f64::NAN;
        }
        v.iter_mut().zip(t2.iter()).for_each(|(a, b)| *a = b / n2);
        if (est - prev).abs() <= CONVERGED * est {
            return est;
        }
        prev = est;
    }
    f64::NAN
}
