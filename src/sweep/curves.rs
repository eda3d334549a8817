//! The P6R's singular families over a map (seed Eq. 31, corrected; DESIGN §1): the zero set
//! of each factor — s3, s6, a2 + a3c3 + a4c34, u·y4 — in the two swept joints, traced by
//! marching squares on a grid and placed on the curve by bisection of the closed form along
//! each crossed grid edge, so every traced point is a root of its factor to round-off.

use crate::davies::p6r::{self, Dims, Family};
use crate::sweep::{Axis, Spec};

/// Grid points per axis on which the factors are traced (at least; the map's own grid when
/// finer, up to [`MAX_RESOLUTION`]).
pub const MIN_RESOLUTION: usize = 256;
/// The finest tracing grid per axis.
pub const MAX_RESOLUTION: usize = 1024;

/// The zero set of one factor over the map.
#[derive(Clone, Debug, PartialEq)]
pub struct Curve {
    /// The family the factor stands for.
    pub family: Family,
    /// Straight pieces between two roots of the factor, as `(a, b)` joint values.
    pub segments: Vec<[(f64, f64); 2]>,
    /// The factor vanishes on the whole map (it does not depend on the swept joints and is 0
    /// at the held posture): every cell is singular.
    pub everywhere: bool,
}

/// Eq. 31's factor of `family` at `q`.
pub fn factor(dims: &Dims, family: Family, q: &[f64; 7], theta_x: f64, theta_y: f64) -> f64 {
    let f = p6r::factors(dims, q, theta_x, theta_y);
    match family {
        Family::ElbowAligned => f.s3,
        Family::WristAligned => f.s6,
        Family::WristCentreOnAxis2 => f.f3,
        Family::CollisionDirectionUnreachable => f.u_dot_y4,
    }
}

/// The zero sets of the four factors over the map of `spec` (a P6R, the plane chain at the
/// elbow), in the order of [`Family::ALL`].
pub fn p6r_curves(dims: &Dims, spec: &Spec) -> Vec<Curve> {
    Family::ALL.into_iter().map(|f| trace(dims, f, spec)).collect()
}

fn trace(dims: &Dims, family: Family, spec: &Spec) -> Curve {
    let [ax, bx] = spec.axes;
    let (tx, ty) = spec.plane_angles;
    let mut q: [f64; 7] = std::array::from_fn(|i| spec.q[i]);
    let mut f = |a: f64, b: f64| {
        q[ax.joint] = a;
        q[bx.joint] = b;
        factor(dims, family, &q, tx, ty)
    };
    let res = |points: usize| points.clamp(MIN_RESOLUTION, MAX_RESOLUTION);
    let (na, nb) = (res(ax.points), res(bx.points));
    // The same ranges as the map's, on the (finer) tracing grid.
    let (ta, tb) = (Axis { points: na, ..ax }, Axis { points: nb, ..bx });
    let va: Vec<f64> = (0..na).map(|i| ta.value(i)).collect();
    let vb: Vec<f64> = (0..nb).map(|j| tb.value(j)).collect();
    let grid: Vec<f64> = va
        .iter()
        .flat_map(|&a| vb.iter().map(move |&b| (a, b)))
        .map(|(a, b)| f(a, b))
        .collect();
    let value = |i: usize, j: usize| grid[i * nb + j];
    let mut segments = Vec::new();
    let everywhere = grid.iter().all(|v| v.abs() <= 1e-14);
    if !everywhere {
        for i in 0..na - 1 {
            for j in 0..nb - 1 {
                // Corners counter-clockwise: (i, j), (i+1, j), (i+1, j+1), (i, j+1); a value of
                // exactly 0 counts as positive, so a root on a grid point is crossed once.
                let corners = [(i, j), (i + 1, j), (i + 1, j + 1), (i, j + 1)];
                let mut crossings = [(0.0, 0.0); 4];
                let mut count = 0;
                for e in 0..4 {
                    let (p, r) = (corners[e], corners[(e + 1) % 4]);
                    let (fp, fr) = (value(p.0, p.1), value(r.0, r.1));
                    if (fp >= 0.0) != (fr >= 0.0) {
                        crossings[count] = root(&mut f, (va[p.0], vb[p.1], fp), (va[r.0], vb[r.1]));
                        count += 1;
                    }
                }
                match count {
                    2 => segments.push([crossings[0], crossings[1]]),
                    4 => {
                        // A saddle: the centre's sign says which corners are joined.
                        let centre = f(0.5 * (va[i] + va[i + 1]), 0.5 * (vb[j] + vb[j + 1]));
                        if (centre >= 0.0) == (value(i, j) >= 0.0) {
                            segments.push([crossings[0], crossings[3]]);
                            segments.push([crossings[1], crossings[2]]);
                        } else {
                            segments.push([crossings[0], crossings[1]]);
                            segments.push([crossings[2], crossings[3]]);
                        }
                    }
                    _ => {}
                }
            }
        }
    }
    Curve {
        family,
        segments,
        everywhere,
    }
}

/// The root of `f` on the segment from `p` (where `f = fp`) to `r`, where `f` changes sign,
/// by bisection to round-off.
fn root(f: &mut impl FnMut(f64, f64) -> f64, p: (f64, f64, f64), r: (f64, f64)) -> (f64, f64) {
    let (mut lo, mut hi) = (0.0_f64, 1.0_f64);
    let positive_at_lo = p.2 >= 0.0;
    let point = |t: f64| (p.0 + (r.0 - p.0) * t, p.1 + (r.1 - p.1) * t);
    for _ in 0..80 {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi {
            break;
        }
        let (a, b) = point(mid);
        let v = f(a, b);
        if v == 0.0 {
            return (a, b);
        }
        if (v >= 0.0) == positive_at_lo {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    // Of the two ends of the last bracket, the one where |f| is smaller.
    let (a0, b0) = point(lo);
    let (a1, b1) = point(hi);
    if f(a0, b0).abs() <= f(a1, b1).abs() {
        (a0, b0)
    } else {
        (a1, b1)
    }
}
