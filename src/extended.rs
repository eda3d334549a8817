//! The extended Jacobian written out for the standard chains (seed Eq. 28–30; DESIGN §1):
//! the same K N_sa and right-hand side −K N_p q̇_p that [`crate::mechanism`] builds from the
//! graph, without forming N or computing null spaces.
//!
//! * Full pose task (3P3R, all six joints primary): K = I on the task circuit, so its rows are
//!   the joint screws at the posture, `J`, and the right-hand side is the task chain's twist
//!   `[ω; v_p + p × ω]` (Eq. 23 summed at the end-effector point `p`).
//! * Position task (3P, rotations passive): the reciprocal screws of the three passive
//!   rotations through `p` are the forces through `p`; taken along the base axes, the rows are
//!   the point Jacobian of `p` and the right-hand side is `v_p`. (The general solver returns
//!   an orthonormal basis of the same space: same solution and singular values, the
//!   determinant may differ in sign.)
//! * Each 3P3R collision chain with `z_c` primary: the single reciprocal screw
//!   `W = [p × n; n]` gives the row `nᵀ J_p` and the right-hand side `ż_c`.
//!
//! Rows are task first, then one per collision chain, as in Eq. 24.

use nalgebra::{DMatrix, DVector, Vector3};

use crate::robot::{Kinematics, LinkId, Robot};
use crate::screw::{self, Screw};
use crate::virtual_chain::TaskMask;

/// One collision row: the chain's attachment on a link and its normal.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CollisionRow {
    /// The link carrying the attachment point.
    pub link: LinkId,
    /// The attachment point in the base frame.
    pub point: Vector3<f64>,
    /// The unit normal (direction of `z_c`).
    pub normal: Vector3<f64>,
    /// The commanded rate `ż_c` of the point along the normal.
    pub z_rate: f64,
}

/// Whether [`rows_into`] handles this task mask.
pub fn supports(mask: &TaskMask) -> bool {
    *mask == TaskMask::POSE || *mask == TaskMask::POSITION
}

/// Number of rows for `mask` and `chains` collision chains.
pub fn row_count(mask: &TaskMask, chains: usize) -> usize {
    mask.count() + chains
}

/// Writes K N_sa into `a` and −K N_p q̇_p into `b` (both resized if needed) for the task
/// rates `task = [v_p; ω]` (velocity of the tip point, angular velocity) and the collision
/// rows with their `ż_c`. Returns `false` (and writes nothing) for a task mask other than the
/// full pose or the position.
pub fn rows_into(
    robot: &Robot,
    k: &Kinematics,
    mask: &TaskMask,
    task: &[f64; 6],
    chains: &[CollisionRow],
    a: &mut DMatrix<f64>,
    b: &mut DVector<f64>,
) -> bool {
    if !supports(mask) {
        return false;
    }
    let n = robot.dof();
    let m = row_count(mask, chains.len());
    if a.shape() != (m, n) {
        *a = DMatrix::zeros(m, n);
    }
    if b.len() != m {
        *b = DVector::zeros(m);
    }
    let p = robot.tip_pose(k).translation.vector;
    let tip_body = robot.link(robot.tip).body;
    let v = Vector3::new(task[0], task[1], task[2]);
    let w = Vector3::new(task[3], task[4], task[5]);
    let task_rows = mask.count();
    for j in 0..n {
        let s: Screw = k.screws.column(j).into_owned();
        let moves_tip = j < tip_body;
        if task_rows == 6 {
            for r in 0..6 {
                a[(r, j)] = if moves_tip { s[r] } else { 0.0 };
            }
        } else {
            // Velocity of the tip point per unit rate: v + ω × p.
            let vp = if moves_tip {
                screw::point_velocity(&s, &p)
            } else {
                Vector3::zeros()
            };
            for r in 0..3 {
                a[(r, j)] = vp[r];
            }
        }
        for (ci, c) in chains.iter().enumerate() {
            let body = robot.link(c.link).body;
            a[(task_rows + ci, j)] = if j < body {
                c.normal.dot(&screw::point_velocity(&s, &c.point))
            } else {
                0.0
            };
        }
    }
    if task_rows == 6 {
        let vo = v + p.cross(&w);
        for r in 0..3 {
            b[r] = w[r];
            b[3 + r] = vo[r];
        }
    } else {
        for r in 0..3 {
            b[r] = v[r];
        }
    }
    for (ci, c) in chains.iter().enumerate() {
        b[task_rows + ci] = c.z_rate;
    }
    true
}
