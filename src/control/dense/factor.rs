//! The factorisations of the dense solver: LU with partial pivoting for a square system, LQ
//! (Householder) for a wide one, their triangular solves, and the same with the sizes known
//! at compile time for the common arms.

use super::*;

impl DenseSolver {
    /// `P A = L U` in `f`. Returns det (0 at a zero pivot).
    pub(super) fn lu(&mut self) -> f64 {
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
    pub(super) fn lu_apply(&mut self) {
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

    /// `t1 ← A⁻¹ t1` and `y ← A⁻¹ y` from the LU in one pass, each as [`DenseSolver::lu_apply`]
    /// alone would (the same operations in the same order).
    pub(super) fn lu_apply_pair(&mut self, y: &mut [f64]) {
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
    pub(super) fn lu_apply_transposed(&mut self) {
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
    pub(super) fn lq(&mut self) -> f64 {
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
}

/// `x ← Q̃ x` for the LQ's orthogonal factor `Q̃ = H_0 ⋯ H_{m−1}` (the reflections that end
/// [`lq_apply`]). Applied to `e_{n−1}` when `m = n − 1`: the unit vector spanning the
/// system's null space.
pub(super) fn reflect(f: &[f64], tau: &[f64], m: usize, n: usize, x: &mut [f64]) {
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
pub(super) fn reflect_fixed<const M: usize, const N: usize>(f: &[f64], tau: &[f64], x: &mut [f64]) -> bool {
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
pub(super) fn reflect_array<const M: usize, const N: usize>(
    l: &[[f64; N]; M],
    tau: &[f64; M],
    x: &mut [f64; N],
) {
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
pub(super) fn lq_apply(f: &[f64], tau: &[f64], dinv: &[f64], m: usize, n: usize, b: &[f64], x: &mut [f64]) {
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
pub(super) fn lq_apply_fixed<const M: usize, const N: usize>(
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

/// [`DenseSolver::lu`] for a size known at compile time (the same operations in the same order, so
/// the same factor), each elimination step with its column a constant ([`lu_step`]): every
/// loop has constant bounds and unrolls. `None` if the slices do not have the size `N` (at
/// most 7).
pub(super) fn lu_fixed<const N: usize>(f: &mut [f64], piv: &mut [usize], dinv: &mut [f64]) -> Option<f64> {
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
pub(super) fn lu_step<const N: usize, const K: usize>(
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

/// [`DenseSolver::lq`] for sizes known at compile time (the free task solve of 7 joints, position
/// tasks): the same operations in the same order, with the loops unrolled. `None` if the
/// slices do not have the sizes.
pub(super) fn lq_fixed<const M: usize, const N: usize>(
    f: &mut [f64],
    tau: &mut [f64],
    dinv: &mut [f64],
) -> Option<f64> {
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
pub(super) fn lq_step<const M: usize, const N: usize, const K: usize>(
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

/// [`DenseSolver`]'s LU solves for a size known at compile time (the common 6 and 7 joints), so
/// that the loops unroll: `x ← A⁻¹ x`, or `x ← A⁻ᵀ x` when `transposed`. Returns `false`
/// (and does nothing) if the slices do not have the size `N`.
pub(super) fn lu_apply_fixed<const N: usize>(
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
pub(super) fn lu_apply_pair_fixed<const N: usize>(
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
pub(super) fn power_pass_fixed<const M: usize, const N: usize>(
    a: &[f64],
    v: &mut [f64],
    u: &mut [f64],
) -> bool {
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
