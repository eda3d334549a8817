//! Small dense helpers shared by the controller's solvers.

/// `f(n)`, with `n` a constant in the arms of the common sizes (7 and 6 joints): an inlined
/// loop over `n` then unrolls, with the same operations in the same order.
#[inline(always)]
pub(crate) fn sized<R>(n: usize, mut f: impl FnMut(usize) -> R) -> R {
    match n {
        7 => f(7),
        6 => f(6),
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
