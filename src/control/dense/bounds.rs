//! The σ bounds and estimates of the dense solver: the guaranteed lower bound of σ_min that
//! proves a solve regular (fresh from `S⁻¹`, carried by Weyl's inequality), the warm-started
//! iterations of the monitor, and the exact singular values where a decision needs them.

use super::*;

/// The reference of the carried lower bound for one row count.
#[derive(Clone, Debug)]
pub(super) struct Reference {
    pub(super) a: Vec<f64>,
    pub(super) lower: f64,
}

/// The start of a warm-started iteration for one row count: the last converged unit vector
/// and the one before it.
#[derive(Clone, Debug)]
pub(super) struct Warm {
    last: Vec<f64>,
    before: Vec<f64>,
}

/// Largest squared change between two successive converged vectors that is extrapolated.
const EXTRAPOLATED: f64 = 1e-2;

impl Warm {
    pub(super) fn new(m: usize) -> Self {
        let v = vec![1.0 / (m.max(1) as f64).sqrt(); m];
        Warm {
            last: v.clone(),
            before: v,
        }
    }

    /// The start vector, taken out (given back by [`Warm::keep`]): the last vector moved on by
    /// its last change, `2 v − v_before` normalised, when that change is small (successive
    /// solves of a slowly moving system: the start is then second-order close, and the
    /// iteration needs fewer passes than from the last vector alone); the last vector itself
    /// after a larger change (a jump).
    pub(super) fn take(&mut self) -> Vec<f64> {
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
    pub(super) fn keep(&mut self, v: Vec<f64>) {
        self.last = v;
    }
}

impl DenseSolver {
    /// Whether the bound of σ_min carried from the reference clears `threshold`.
    pub(super) fn carried_clears(&self, threshold: f64) -> bool {
        self.carried_lower(threshold) >= threshold
    }

    /// The lower bound of σ_min carried from the reference (Weyl: its bound less the
    /// Frobenius distance to it), or `-∞` when the reference's own bound does not clear
    /// `threshold` (the distance is then not computed).
    pub(super) fn carried_lower(&self, threshold: f64) -> f64 {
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
    pub(super) fn bound_clears(&mut self, threshold: f64) -> bool {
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

    pub(super) fn set_reference(&mut self, lower: f64) {
        let len = self.rows * self.n;
        let r = &mut self.refs[self.rows];
        r.a[..len].copy_from_slice(&self.a[..len]);
        r.lower = lower;
    }

    /// `t1 ← S⁻¹ t1` (or `S⁻ᵀ t1`) for the square factor `S`: A itself, or the LQ's L.
    pub(super) fn s_apply(&mut self, transposed: bool) {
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
    pub(super) fn invert_s(&mut self) {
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
    pub(super) fn s_at(&self, r: usize, c: usize) -> f64 {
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
    pub(super) fn inverse_norm(&mut self) -> Option<f64> {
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
    /// ([`DenseSolver::set_condition`]), σ_max by power iteration on `A Aᵀ`, both warm-started
    /// from the previous solve with the same row count; the SVD when either does not
    /// converge.
    pub(super) fn estimate(&mut self, monitor: &mut Monitor) {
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

    /// The monitor's σ values from [`DenseSolver::exact_sigma`], marked exact; returns σ_min.
    pub(super) fn exact_into(&self, monitor: &mut Monitor) -> f64 {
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
    pub(super) fn exact_sigma(&self) -> (f64, f64) {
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
