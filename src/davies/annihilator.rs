//! The annihilating matrix K of reciprocal screws (seed Eq. 14–15, 28–29).
//!
//! For each circuit, the passive columns P (6 × k) of its block of N are annihilated by the
//! reciprocal screws W with `W P = 0`: the left null space of P, computed by SVD. A circuit
//! without passive joints keeps all six rows (`K = I`). A one-dimensional set is normalised
//! as a unit force (unit moment where the force part vanishes) and signed so that its
//! reciprocal product with the circuit's primary virtual screw is positive; for the 3P3R
//! collision chain this gives exactly `W = [p × n; n]` (DESIGN §1). A larger set is re-based
//! to orthonormal unit forces where its force parts are independent (for a position-only task:
//! three unit forces through the end-effector point), so that σ_min of K N_sa keeps units.

use std::ops::Range;

use nalgebra::{DMatrix, Matrix6};

use crate::davies::graph::{Circuit, Graph};
use crate::davies::partition::Partition;
use crate::spatial::screw::Screw;

/// Singular values below `RANK_TOL · max(1, σ_max)` count as zero.
pub const RANK_TOL: f64 = 1e-9;

/// The rows K contributes for one circuit.
#[derive(Clone, Debug, PartialEq)]
pub struct Block {
    /// Circuit index.
    pub circuit: usize,
    /// Rows of K (and of K N_sa) that belong to this circuit.
    pub rows: Range<usize>,
    /// `true` when the circuit has no passive joint and K is the identity there.
    pub identity: bool,
    /// The reciprocal screws as rows acting on `[ω; v]` columns (`w·$ = f·v + τ·ω` with
    /// `w = [τ; f]`); empty for an identity block (or when nothing of the circuit survives).
    pub reciprocal: Vec<Screw>,
}

/// The annihilating matrix and its per-circuit blocks.
#[derive(Clone, Debug)]
pub struct Annihilator {
    /// K: (constraint rows) × (6 · circuits), block diagonal.
    pub k: DMatrix<f64>,
    /// One block per circuit.
    pub blocks: Vec<Block>,
}

/// The left null space of the 6 × m matrix `p` (vectors `w` with `wᵀ p = 0`), as rows.
pub fn left_null_space(p: &DMatrix<f64>) -> Vec<Screw> {
    // Pad to at least six columns so the SVD returns the full 6 × 6 U.
    let mut padded = DMatrix::zeros(6, p.ncols().max(6));
    padded.columns_mut(0, p.ncols()).copy_from(p);
    let svd = padded.svd(true, false);
    let Some(u) = svd.u else {
        return Vec::new();
    };
    let smax = svd.singular_values.max();
    let tol = RANK_TOL * smax.max(1.0);
    (0..6)
        .filter(|&i| svd.singular_values[i] <= tol)
        .map(|i| Screw::from_iterator(u.column(i).iter().copied()))
        .collect()
}

/// Normalises one reciprocal screw `w` (row on `[ω; v]`) as a unit force, or a unit moment
/// when its force part `w[3..6]` vanishes.
fn normalise(w: &Screw) -> Screw {
    let force = w.fixed_rows::<3>(3).norm();
    if force > RANK_TOL {
        w / force
    } else {
        w / w.fixed_rows::<3>(0).norm()
    }
}

/// Re-bases a multi-dimensional set of reciprocal screws (rows on `[ω; v]`) so that their
/// force parts are orthonormal unit forces, the generalisation of the unit-force
/// normalisation of a single screw: with the force block `F = U Σ Vᵀ` of full row rank, the
/// rows become `Σ⁻¹ Uᵀ W`. A set whose forces are dependent keeps its orthonormal basis.
/// Each row is then signed so that its largest entry is positive.
fn unit_forces(ws: &mut [Screw]) {
    let k = ws.len();
    let f = DMatrix::from_fn(k, 3, |r, c| ws[r][3 + c]);
    let svd = f.svd(true, false);
    if let Some(u) = svd.u
        && k <= 3
        && svd.singular_values.iter().all(|&s| s > RANK_TOL)
    {
        let w = DMatrix::from_fn(k, 6, |r, c| ws[r][c]);
        let t = DMatrix::from_fn(k, k, |r, c| u[(c, r)] / svd.singular_values[r]);
        let rebased = t * w;
        for (r, row) in ws.iter_mut().enumerate() {
            *row = Screw::from_iterator(rebased.row(r).iter().copied());
        }
    }
    for w in ws.iter_mut() {
        let imax = w.iamax();
        if w[imax] < 0.0 {
            *w = -*w;
        }
    }
}

/// Builds K for the network matrix `n` of `graph`'s `circuits` under `partition`.
pub fn annihilator(
    graph: &Graph,
    circuits: &[Circuit],
    n: &DMatrix<f64>,
    partition: &Partition,
) -> Annihilator {
    let mut blocks = Vec::with_capacity(circuits.len());
    let mut row = 0;
    for (ci, c) in circuits.iter().enumerate() {
        let passive: Vec<usize> = partition
            .passive
            .iter()
            .filter(|e| c.sign(**e) != 0.0)
            .map(|e| e.0)
            .collect();
        let reciprocal = if passive.is_empty() {
            Vec::new()
        } else {
            let block = n.rows(6 * ci, 6);
            let p = DMatrix::from_fn(6, passive.len(), |r, j| block[(r, passive[j])]);
            let mut ws = left_null_space(&p);
            // Primary screws of this circuit, for the sign.
            let primaries: Vec<Screw> = partition
                .primary
                .iter()
                .filter(|e| c.sign(**e) != 0.0)
                .map(|e| graph.edge(*e).screw)
                .collect();
            if ws.len() == 1 {
                let mut w = normalise(&ws[0]);
                if let Some(s) = primaries
                    .iter()
                    .max_by(|a, b| w.dot(a).abs().total_cmp(&w.dot(b).abs()))
                    && w.dot(s) < 0.0
                {
                    w = -w;
                }
                ws = vec![w];
            } else {
                unit_forces(&mut ws);
            }
            ws
        };
        let identity = passive.is_empty();
        let len = if identity { 6 } else { reciprocal.len() };
        blocks.push(Block {
            circuit: ci,
            rows: row..row + len,
            identity,
            reciprocal,
        });
        row += len;
    }
    let mut k = DMatrix::zeros(row, 6 * circuits.len());
    for b in &blocks {
        let col = 6 * b.circuit;
        if b.identity {
            k.view_mut((b.rows.start, col), (6, 6))
                .copy_from(&Matrix6::<f64>::identity());
        } else {
            for (i, w) in b.reciprocal.iter().enumerate() {
                k.view_mut((b.rows.start + i, col), (1, 6))
                    .copy_from(&w.transpose());
            }
        }
    }
    Annihilator { k, blocks }
}
