//! Small dense helpers shared by the controller's solvers.

/// `f(n)`, with `n` a constant in the arms of the common sizes (7, 6 and 8 joints): an
/// inlined loop over `n` then unrolls, with the same operations in the same order.
#[inline(always)]
pub(crate) fn sized<R>(n: usize, mut f: impl FnMut(usize) -> R) -> R {
    match n {
        7 => f(7),
        6 => f(6),
        8 => f(8),
        _ => f(n),
    }
}

/// `a · b` over the shorter of the two, summed in order from −0 (as `sum` does).
#[inline]
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    sized(a.len().min(b.len()), |n| {
        a[..n].iter().zip(&b[..n]).map(|(x, y)| x * y).sum()
    })
}

/// `JᵀJ` of the rows `task` (row-major, `n` columns) into the lower triangle of `l` (n × n,
/// row-major); returns its trace.
pub(crate) fn gram(task: &[f64], l: &mut [f64], n: usize) -> f64 {
    sized(n, |n| {
        // Row by row: each entry sums its terms in the rows' order, from −0 (as `sum` does).
        let l = &mut l[..n * n];
        l.fill(-0.0);
        for row in task.chunks_exact(n) {
            for (i, li) in l.chunks_exact_mut(n).enumerate() {
                let ri = row[i];
                li[..=i].iter_mut().zip(row).for_each(|(lij, rj)| *lij += ri * rj);
            }
        }
        (0..n).fold(0.0, |trace, i| trace + l[i * n + i])
    })
}

/// In-place Cholesky of the lower triangle of `a` (n × n, row-major); `false` if not positive.
pub(crate) fn cholesky(a: &mut [f64], n: usize) -> bool {
    sized(n, |n| {
        let a = &mut a[..n * n];
        for j in 0..n {
            let (row, below) = a[j * n..].split_at_mut(n);
            let d = row[j] - row[..j].iter().map(|v| v.powi(2)).sum::<f64>();
            if d.is_nan() || d <= 0.0 {
                return false;
            }
            let d = d.sqrt();
            row[j] = d;
            for other in below.chunks_exact_mut(n) {
                let s = other[..j].iter().zip(&row[..j]).map(|(x, y)| x * y).sum::<f64>();
                other[j] = (other[j] - s) / d;
            }
        }
        true
    })
}

/// `f(stride, k)` for a triangular solve over k × k with `stride`: through [`sized`] when the
/// factor is square (the n × n factor of H), so that its loops unroll.
#[inline(always)]
pub(crate) fn square_sized(stride: usize, k: usize, mut f: impl FnMut(usize, usize)) {
    if k == stride {
        sized(k, |k| f(k, k));
    } else {
        f(stride, k);
    }
}

/// `y ← L⁻¹ y` (L lower, k × k, row-major with `stride`).
pub(crate) fn lower_solve(l: &[f64], stride: usize, k: usize, y: &mut [f64]) {
    square_sized(stride, k, |stride, k| {
        for i in 0..k {
            let s = (0..i).map(|c| l[i * stride + c] * y[c]).sum::<f64>();
            y[i] = (y[i] - s) / l[i * stride + i];
        }
    });
}

/// `y ← L⁻ᵀ y` (L lower, k × k, row-major with `stride`).
pub(crate) fn upper_solve(l: &[f64], stride: usize, k: usize, y: &mut [f64]) {
    square_sized(stride, k, |stride, k| {
        for i in (0..k).rev() {
            let s = (i + 1..k).map(|c| l[c * stride + i] * y[c]).sum::<f64>();
            y[i] = (y[i] - s) / l[i * stride + i];
        }
    });
}
