//! The extended Jacobian written out for the standard chains (seed Eq. 28–30; DESIGN §1):
//! the same K N_sa and right-hand side −K N_p q̇_p that [`crate::davies::mechanism`] builds from the
//! graph, without forming N or computing null spaces, written into a [`DenseSolver`].
//!
//! * Full pose task (3P3R, all six joints primary): K = I on the task circuit, so its rows are
//!   the joint screws at the posture, `J`, and the right-hand side is the task chain's twist
//!   `[ω; v_p + p × ω]` (Eq. 23 summed at the end-effector point `p`) — layout
//!   [`TaskRows::Screw`].
//! * Position task (3P, rotations passive): the reciprocal screws of the three passive
//!   rotations through `p` are the forces through `p`; taken along the base axes, the rows are
//!   the point Jacobian of `p` and the right-hand side is `v_p`. (The general solver returns
//!   an orthonormal basis of the same space: same solution and singular values, the
//!   determinant may differ in sign.)
//! * Each 3P3R collision chain with `z_c` primary: the single reciprocal screw
//!   `W = [p × n; n]` gives the row `nᵀ J_p` and the right-hand side `ż_c`
//!   ([`normal_row`]).
//!
//! Rows are task first, then one per collision chain, as in Eq. 24. The task alone (no chain:
//! the minimum-norm solution) is written as [`TaskRows::PointVelocity`], `[v_p; ω]`, the
//! rows of the task chain's primary joints in the order of the task rates: the same row
//! space, hence the same solution; its singular values are those this layout gives.

use nalgebra::Vector3;

use crate::control::dense::DenseSolver;
use crate::davies::virtual_chain::TaskMask;
use crate::kinematics::{Kinematics, LinkId, Robot};

/// How the task rows are written.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TaskRows {
    /// `[v_p; ω]` (point velocity of the tip, then angular velocity): the task alone.
    PointVelocity,
    /// K N_sa of the task circuit: the joint screws `[ω; v]` for a pose task (the point
    /// Jacobian for a position task).
    Screw,
}

/// Whether the written-out rows cover this task mask (full pose or position).
pub fn supports(mask: &TaskMask) -> bool {
    *mask == TaskMask::POSE || *mask == TaskMask::POSITION
}

/// Writes the task rows `0..mask.count()` of `kernel` and their right-hand side for the task
/// rates `task = [v_p; ω]` (velocity of the tip point, angular velocity). The kernel must
/// have been [`DenseSolver::reset`] to at least that many rows; `mask` must be supported.
pub fn task_rows(
    robot: &Robot,
    k: &Kinematics,
    mask: &TaskMask,
    layout: TaskRows,
    task: &[f64; 6],
    kernel: &mut DenseSolver,
) {
    debug_assert!(supports(mask));
    let n = robot.dof();
    let p = robot.tip_pose(k).translation.vector;
    let tip_body = robot.link(robot.tip).body.min(n);
    let rows = mask.count();
    let pose = rows == 6;
    let a = kernel.matrix_mut();
    let (screws, _) = k.screws.as_slice().as_chunks::<6>();
    let fixed = pose
        && match n {
            7 => pose_rows::<7>(a, screws, tip_body, &p, layout),
            6 => pose_rows::<6>(a, screws, tip_body, &p, layout),
            8 => pose_rows::<8>(a, screws, tip_body, &p, layout),
            _ => false,
        };
    if !fixed {
        for (j, s) in screws.iter().take(tip_body).enumerate() {
            let column = task_column(s, &p, pose, layout);
            for (r, value) in column.iter().take(rows).enumerate() {
                a[r * n + j] = *value;
            }
        }
    }
    let v = Vector3::new(task[0], task[1], task[2]);
    let w = Vector3::new(task[3], task[4], task[5]);
    let rhs = kernel.rhs_mut();
    match (pose, layout) {
        (true, TaskRows::Screw) => {
            let vo = v + p.cross(&w);
            rhs[..6].copy_from_slice(&[w.x, w.y, w.z, vo.x, vo.y, vo.z]);
        }
        (true, TaskRows::PointVelocity) => rhs[..6].copy_from_slice(task),
        (false, _) => rhs[..3].copy_from_slice(&task[..3]),
    }
}

/// The six pose rows of [`task_rows`] for `N` joints, written into rows of `N` (the stores'
/// bounds known at compile time): `false` (nothing written) if `a` is too short.
fn pose_rows<const N: usize>(
    a: &mut [f64],
    screws: &[[f64; 6]],
    tip_body: usize,
    p: &Vector3<f64>,
    layout: TaskRows,
) -> bool {
    let (rows, _) = a.as_chunks_mut::<N>();
    let Some(rows) = rows.first_chunk_mut::<6>() else {
        return false;
    };
    for (j, s) in screws.iter().take(tip_body.min(N)).enumerate() {
        for (row, value) in rows.iter_mut().zip(task_column(s, p, true, layout)) {
            row[j] = value;
        }
    }
    true
}

/// Column `j` of the task rows for the joint screw `s` (tip point `p`): the screw itself, or
/// `[v + ω × p; ω]` in the point-velocity layout; a position task's (not `pose`) the first
/// three of the latter.
fn task_column(s: &[f64; 6], p: &Vector3<f64>, pose: bool, layout: TaskRows) -> [f64; 6] {
    let (w, v) = (Vector3::new(s[0], s[1], s[2]), Vector3::new(s[3], s[4], s[5]));
    match (pose, layout) {
        (true, TaskRows::Screw) => *s,
        (true, TaskRows::PointVelocity) => {
            let vp = v + w.cross(p);
            [vp.x, vp.y, vp.z, w.x, w.y, w.z]
        }
        (false, _) => {
            let vp = v + w.cross(p);
            [vp.x, vp.y, vp.z, 0.0, 0.0, 0.0]
        }
    }
}

/// A lower bound of `σ_min(J_pv) / σ_min(J_s)`, the task rows in [`TaskRows::PointVelocity`]
/// over the same rows in [`TaskRows::Screw`], for the tip point `p` (base frame): the point
/// velocity layout is `J_pv = T J_s` with `T [ω; v] = [v − p × ω; ω]`, whose smallest singular
/// value is `2 / (√(|p|² + 4) + |p|)` (1 along `p`; `(√(r² + 4) ∓ r)/2` across it). A position
/// task's two layouts are the same rows: 1.
pub fn point_velocity_factor(mask: &TaskMask, p: &Vector3<f64>) -> f64 {
    if mask.count() < 6 {
        return 1.0;
    }
    let r = p.norm();
    2.0 / ((r * r + 4.0).sqrt() + r)
}

/// The collision row `nᵀ J_p` of a chain attached at `p` (base frame) on `link` with unit
/// normal `normal` (Eq. 22, the reciprocal screw `[p × n; n]` applied to the joint screws),
/// into `out` (one entry per joint; zero for the joints after the link).
pub fn normal_row(
    robot: &Robot,
    k: &Kinematics,
    link: LinkId,
    p: &Vector3<f64>,
    normal: &Vector3<f64>,
    out: &mut [f64],
) {
    // The reciprocal screw W = [p × n; n] acting on each joint screw [ω; v]: (p × n)·ω + n·v.
    let tau = p.cross(normal);
    let body = robot.link(link).body.min(out.len());
    let (screws, _) = k.screws.as_slice().as_chunks::<6>();
    for (o, s) in out[..body].iter_mut().zip(screws) {
        *o = tau.x * s[0] + tau.y * s[1] + tau.z * s[2] + normal.x * s[3] + normal.y * s[4] + normal.z * s[5];
    }
    out[body..].fill(0.0);
}

/// The links' twists `[Ω; V]` under the joint rates `x` at the posture in `k`: `twists[b] =
/// Σ_{j<b} x_j S_j`, the twist of a link on body `b` (moved by the joints before it), for
/// `b` in `0..=x.len()` (`twists` at least that long). One pass over the joint screws.
pub fn body_twists(k: &Kinematics, x: &[f64], twists: &mut [[f64; 6]]) {
    let (screws, _) = k.screws.as_slice().as_chunks::<6>();
    let mut t = [0.0; 6];
    twists[0] = t;
    for ((s, xj), out) in screws.iter().zip(x).zip(&mut twists[1..]) {
        t.iter_mut().zip(s).for_each(|(t, s)| *t += xj * s);
        *out = t;
    }
}

/// [`normal_row`] times the rates the `twists` of [`body_twists`] were made of, without the
/// row: the normal velocity `n·(V + Ω × p)` of the point `p` (base frame) carried by `link`.
pub fn normal_rate(
    robot: &Robot,
    twists: &[[f64; 6]],
    link: LinkId,
    p: &Vector3<f64>,
    normal: &Vector3<f64>,
) -> f64 {
    let t = &twists[robot.link(link).body.min(twists.len() - 1)];
    let (w, v) = (Vector3::new(t[0], t[1], t[2]), Vector3::new(t[3], t[4], t[5]));
    normal.dot(&(v + w.cross(p)))
}
