//! The self-motion manifold near a posture (DESIGN §4, "Escape" and "Reachability oracle"):
//! the postures that keep the tip where the task puts it, reached by Newton steps onto the
//! task, spanned locally by an orthonormal basis of the task rows' null space, and scored by
//! their smallest signed distance to the obstacles (moved along their twists when looking
//! ahead).
//!
//! ```text
//! project   q ← clamp(q + J⁺ e(q))   until the pose error is below the tolerance
//! basis     P_N e_j (j = 1..n), Gram–Schmidt: r = n − m unit vectors
//! score     min over (moving link, obstacle) pairs of the signed distance, capped at the cutoff
//! ```
//!
//! One [`SelfMotion`] holds every buffer: nothing allocates after [`SelfMotion::new`] for up to
//! the obstacles reserved.

use crate::control::dense::DenseSolver;
use crate::control::extended::{self, TaskRows};
use crate::control::linalg::dot;
use crate::control::task::{Target, task_rates_from_error};
use crate::davies::solver::Policy;
use crate::davies::virtual_chain::TaskMask;
use crate::kinematics::{Kinematics, Robot};
use crate::spatial::screw::{self, Pose};
use crate::world::{Ahead, Distances, GeometryError, Pair, RobotGeometry};

/// The damping of the Newton steps near a singular posture (absolute: these are corrections,
/// not rates a robot follows).
const NEWTON_POLICY: Policy = Policy::Damp {
    threshold: 1e-3,
    max_damping: 0.05,
};
/// The longest Newton step (rad or m, the largest joint change): keeps a far start from
/// jumping across branches.
const MAX_NEWTON_STEP: f64 = 0.5;
/// A projected unit vector shorter than this is in the row space (Gram–Schmidt).
const INDEPENDENT: f64 = 1e-6;

/// How far a posture is from its task target: position (m) and orientation (rad) errors of
/// the components the mask commands.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TaskError {
    /// Position error of the tip (m).
    pub position: f64,
    /// Orientation error (rad; 0 for a position task).
    pub orientation: f64,
}

impl TaskError {
    /// Whether both are within `tolerance` (m and rad).
    pub fn within(&self, tolerance: f64) -> bool {
        self.position <= tolerance && self.orientation <= tolerance
    }
}

/// The buffers of the self-motion search (see the module docs).
#[derive(Clone, Debug)]
pub struct SelfMotion {
    mask: TaskMask,
    solver: DenseSolver,
    k: Kinematics,
    basis: Vec<f64>,
    rank: usize,
    pairs: Vec<Pair>,
    distances: Distances,
    held: Vec<bool>,
    step: Vec<f64>,
}

impl SelfMotion {
    /// Buffers for `robot` under the task `mask`, with room for `obstacles` obstacles.
    pub fn new(robot: &Robot, shapes: &RobotGeometry, mask: TaskMask, obstacles: usize) -> Self {
        let n = robot.dof();
        SelfMotion {
            mask,
            solver: DenseSolver::new(n),
            k: robot.workspace_with_link_poses(),
            basis: vec![0.0; n * n],
            rank: 0,
            pairs: Vec::with_capacity(obstacles * robot.links.len()),
            distances: {
                // The clearance and the nearest pair are all it reads.
                let mut d = Distances::new(shapes, obstacles);
                d.set_nearest_only(true);
                d
            },
            held: vec![false; n],
            step: vec![0.0; n],
        }
    }

    /// Room for `obstacles` obstacles on `robot`.
    pub fn reserve(&mut self, robot: &Robot, obstacles: usize) {
        let pairs = obstacles * robot.links.len();
        self.pairs.reserve(pairs.saturating_sub(self.pairs.len()));
        self.distances.reserve(obstacles);
    }

    /// The number of free directions of the task rows (`n − m`).
    pub fn redundancy(&self, robot: &Robot) -> usize {
        robot.dof().saturating_sub(self.mask.count())
    }

    /// The tip pose at `q`.
    pub fn tip_at(&mut self, robot: &Robot, q: &[f64]) -> Pose {
        robot.update_unchecked(q, &mut self.k);
        robot.tip_pose(&self.k)
    }

    /// The pose error of `q` from `target` (the components of the mask).
    pub fn task_error(&mut self, robot: &Robot, q: &[f64], target: &Pose) -> TaskError {
        robot.update_unchecked(q, &mut self.k);
        self.error_of(&screw::pose_error(&robot.tip_pose(&self.k), target))
    }

    /// The errors of the mask's components in the pose error `e` (`[ω; v]`).
    fn error_of(&self, e: &screw::Screw) -> TaskError {
        TaskError {
            position: screw::linear(e).norm(),
            orientation: if self.mask.count() == 6 {
                screw::angular(e).norm()
            } else {
                0.0
            },
        }
    }

    /// Newton steps `q ← q + J⁺ e(q)` onto `target` (at most `iterations`, each at most
    /// [`MAX_NEWTON_STEP`] and clamped to the joint limits), until the error is within
    /// `tolerance`. Returns the error at the last posture; `q` is left there.
    pub fn project(
        &mut self,
        robot: &Robot,
        target: &Pose,
        q: &mut [f64],
        iterations: usize,
        tolerance: f64,
    ) -> TaskError {
        let hold = Target {
            pose: *target,
            rates: [0.0; 6],
        };
        for _ in 0..iterations {
            robot.update_unchecked(q, &mut self.k);
            let e = screw::pose_error(&robot.tip_pose(&self.k), target);
            let error = self.error_of(&e);
            if error.within(tolerance) {
                return error;
            }
            let rates = task_rates_from_error(&hold, &e, 1.0);
            self.write_rows(robot, &rates);
            if self.solver.solve_rates(&NEWTON_POLICY).is_err() {
                break;
            }
            self.step.copy_from_slice(self.solver.x());
            let largest = self.step.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let scale = if largest > MAX_NEWTON_STEP {
                MAX_NEWTON_STEP / largest
            } else {
                1.0
            };
            q.iter_mut().zip(&self.step).for_each(|(q, d)| *q += scale * d);
            robot.clamp_to_limits(q, &mut self.held);
        }
        self.task_error(robot, q, target)
    }

    fn write_rows(&mut self, robot: &Robot, rates: &[f64; 6]) {
        self.solver.reset(self.mask.count());
        extended::task_rows(
            robot,
            &self.k,
            &self.mask,
            TaskRows::PointVelocity,
            rates,
            &mut self.solver,
        );
    }

    /// An orthonormal basis of the null space of the task rows at `q` (the tangent of the
    /// self-motion manifold): the projections `P_N e_j` made orthonormal in joint order.
    /// Returns how many vectors it found (at most `n − m`; fewer when the rows are
    /// degenerate), read with [`SelfMotion::direction`].
    pub fn basis(&mut self, robot: &Robot, q: &[f64]) -> usize {
        let n = robot.dof();
        robot.update_unchecked(q, &mut self.k);
        self.write_rows(robot, &[0.0; 6]);
        self.rank = 0;
        let wanted = self.redundancy(robot);
        if wanted == 0 || !self.solver.factor() {
            return 0;
        }
        for j in 0..n {
            if self.rank == wanted {
                break;
            }
            let (done, rest) = self.basis.split_at_mut(self.rank * n);
            let v = &mut rest[..n];
            v.fill(0.0);
            v[j] = 1.0;
            if !self.solver.project_out_row_space(v) {
                return 0;
            }
            for b in done.chunks_exact(n) {
                let along = dot(b, v);
                v.iter_mut().zip(b).for_each(|(x, b)| *x -= along * b);
            }
            let norm = dot(v, v).sqrt();
            if norm > INDEPENDENT {
                v.iter_mut().for_each(|x| *x /= norm);
                self.rank += 1;
            }
        }
        self.rank
    }

    /// How many vectors the last [`SelfMotion::basis`] has.
    pub fn rank(&self) -> usize {
        self.rank
    }

    /// Basis vector `i` of the last [`SelfMotion::basis`].
    pub fn direction(&self, i: usize) -> &[f64] {
        let n = self.step.len();
        &self.basis[i * n..(i + 1) * n]
    }

    /// The smallest signed distance at `q` between a moving link and an obstacle, with the
    /// obstacles `ahead`, capped at `cutoff` (no pair within it: `cutoff`).
    pub fn clearance(
        &mut self,
        robot: &Robot,
        shapes: &RobotGeometry,
        q: &[f64],
        ahead: Ahead<'_>,
        cutoff: f64,
    ) -> Result<f64, GeometryError> {
        robot.update_unchecked(q, &mut self.k);
        self.distances
            .measure_ahead(robot, &self.k, shapes, ahead, cutoff, &mut self.pairs)?;
        Ok(self
            .pairs
            .iter()
            .filter(|p| robot.link(p.link).body > 0)
            .map(|p| p.distance)
            .fold(cutoff, f64::min))
    }

    /// Whether the posture of the last [`SelfMotion::clearance`] keeps every collider pair of
    /// `pairs` (indices into the colliders) at least `floor` apart: the robot's own links.
    pub fn self_clear(
        &self,
        robot: &Robot,
        shapes: &RobotGeometry,
        pairs: &[(usize, usize)],
        floor: f64,
    ) -> Result<bool, GeometryError> {
        for &pair in pairs {
            if !self.distances.self_apart(robot, shapes, pair, floor)? {
                return Ok(false);
            }
        }
        Ok(true)
    }

    /// The pair of the last [`SelfMotion::clearance`] with the smallest distance (a moving
    /// link), if any was within the cutoff.
    pub fn nearest(&self, robot: &Robot) -> Option<&Pair> {
        self.pairs
            .iter()
            .filter(|p| robot.link(p.link).body > 0)
            .min_by(|a, b| a.distance.total_cmp(&b.distance))
    }

    /// The kinematics at the posture last evaluated.
    pub fn kinematics(&self) -> &Kinematics {
        &self.k
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::urdf::p6r;
    use crate::world::MeshMode;

    fn p6r_robot() -> (Robot, RobotGeometry) {
        let robot = p6r(&crate::davies::p6r::Dims::REFERENCE).unwrap();
        let shapes = RobotGeometry::new(&robot, MeshMode::ConvexHull).unwrap();
        (robot, shapes)
    }

    /// Newton brings a displaced posture back onto the pose, and the basis is orthonormal and
    /// annihilated by the task rows (the tip does not move along it, to first order).
    #[test]
    fn projection_and_basis() {
        let (robot, shapes) = p6r_robot();
        let mut sm = SelfMotion::new(&robot, &shapes, TaskMask::POSE, 1);
        let q0 = [0.1, 0.3, 1.2, -0.9, 0.4, 0.8, 0.2];
        let target = robot.tip_pose(&robot.forward(&q0).unwrap());
        let mut q = q0;
        q.iter_mut()
            .enumerate()
            .for_each(|(i, v)| *v += 0.05 * (i as f64 - 3.0));
        assert!(!sm.task_error(&robot, &q, &target).within(1e-3));
        let e = sm.project(&robot, &target, &mut q, 30, 1e-10);
        assert!(e.within(1e-10), "{e:?}");
        assert_eq!(sm.basis(&robot, &q), 1);
        let b = sm.direction(0).to_vec();
        assert!((dot(&b, &b) - 1.0).abs() < 1e-12);
        // A small step along the basis moves the tip by second order only.
        let h = 1e-4;
        let moved: Vec<f64> = q.iter().zip(&b).map(|(q, b)| q + h * b).collect();
        let e = sm.task_error(&robot, &moved, &target);
        assert!(e.position < 1e-6 && e.orientation < 1e-6, "{e:?}");
        // A position task leaves four directions, orthonormal.
        let mut sm = SelfMotion::new(&robot, &shapes, TaskMask::POSITION, 1);
        assert_eq!(sm.basis(&robot, &q), 4);
        for i in 0..4 {
            for j in 0..4 {
                let d = dot(sm.direction(i), sm.direction(j));
                assert!((d - f64::from(u8::from(i == j))).abs() < 1e-12, "{i} {j} {d}");
            }
        }
    }
}
