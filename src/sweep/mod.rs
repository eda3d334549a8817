//! Singularity maps: det(K N_sa) and σ_min of the seed's system — the task chain at the tip,
//! a plane collision chain at an attachment (seed Eq. 24–29, written out by
//! [`crate::control::extended`]) — over a grid of two joints, the others held. The P6R's
//! closed-form singular families (Eq. 31, corrected) drawn over the map come from [`curves`].
//!
//! Each cell is the controller's dense solve ([`crate::control::dense`]): FK, the written-out
//! rows, the LU and the warm-started σ_min iteration ([`DenseSolver::monitor`]); cells are
//! computed in parallel (rayon), one workspace per worker, with no allocation per cell.

pub mod curves;

use nalgebra::Vector3;
use rayon::prelude::*;
use thiserror::Error;

use crate::control::dense::{DenseSolver, MAX_DOF};
use crate::control::extended::{self, TaskRows};
use crate::davies::solver::Monitor;
use crate::davies::virtual_chain::{TaskMask, plane_frame};
use crate::kinematics::{JointKind, Kinematics, LinkId, Robot};

/// The largest number of grid points along one joint.
pub const MAX_GRID: usize = 4096;

/// The joint values swept over, along one axis of the map.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Axis {
    /// Index of the joint in the chain.
    pub joint: usize,
    /// First and last grid value (rad or m), both within the joint's limits.
    pub range: (f64, f64),
    /// Number of grid values (≥ 2), evenly spaced from `range.0` to `range.1`.
    pub points: usize,
}

impl Axis {
    /// The `i`-th grid value.
    pub fn value(&self, i: usize) -> f64 {
        let (lo, hi) = self.range;
        if i + 1 == self.points {
            return hi;
        }
        lo + (hi - lo) * i as f64 / (self.points - 1) as f64
    }

    /// The default range of a joint: its limits, clamped to one turn about their middle for a
    /// revolute joint.
    pub fn default_range(robot: &Robot, joint: usize) -> (f64, f64) {
        let j = &robot.joints[joint];
        let (lo, hi) = (j.limits.lower, j.limits.upper);
        if j.kind == JointKind::Revolute && hi - lo > std::f64::consts::TAU {
            let c = if j.continuous { 0.0 } else { 0.5 * (lo + hi) };
            let half = std::f64::consts::PI;
            return ((c - half).max(lo), (c + half).min(hi));
        }
        (lo, hi)
    }
}

/// What a map is computed of.
#[derive(Clone, Debug, PartialEq)]
pub struct Spec {
    /// The posture of the joints not swept (one value per joint; the swept ones are
    /// overwritten).
    pub q: Vec<f64>,
    /// The two swept joints: `axes[0]` along the rows of the map, `axes[1]` along its columns.
    pub axes: [Axis; 2],
    /// Plane angles `(θx, θy)`: normal `Rx(θx) Ry(θy) ẑ` in the base frame (Eq. 32).
    pub plane_angles: (f64, f64),
    /// Where the plane chain attaches: a link and a point in its frame.
    pub attach: (LinkId, Vector3<f64>),
}

/// Why a map cannot be computed.
#[derive(Debug, Error, PartialEq)]
pub enum SweepError {
    /// A joint name not in the chain.
    #[error("joint `{name}` is not a moving joint of the chain (joints: {joints})")]
    UnknownJoint {
        /// The name given.
        name: String,
        /// The chain's joints, comma separated.
        joints: String,
    },
    /// The same joint on both axes.
    #[error("the two swept joints must differ (both are `{0}`)")]
    SameJoint(String),
    /// A range not inside the joint's limits, or empty.
    #[error(
        "range {lo}:{hi} of joint `{joint}` is not an increasing range inside its limits [{lower}, {upper}]"
    )]
    Range {
        /// The joint.
        joint: String,
        /// The range given.
        lo: f64,
        /// The range given.
        hi: f64,
        /// The joint's limits.
        lower: f64,
        /// The joint's limits.
        upper: f64,
    },
    /// A grid of fewer than 2 or more than [`MAX_GRID`] points along an axis.
    #[error("a grid of {0} points along a joint is out of range (2 ≤ N ≤ {MAX_GRID})")]
    Grid(usize),
    /// A posture of the wrong length or with non-finite values, or a non-finite plane angle
    /// or attachment point.
    #[error("{0}")]
    Input(String),
    /// K N_sa would have more rows than columns: the task's 6 rows and the plane's 1 need at
    /// least 7 joints.
    #[error(
        "the chain has {0} moving joints; the seed's system (6 task rows and 1 plane row) needs at least 7"
    )]
    TooFewJoints(usize),
    /// More joints than the kernel handles.
    #[error("the chain has {0} moving joints; the sweep handles up to {MAX_DOF}")]
    TooManyJoints(usize),
    /// A cell whose system is not finite (a robot with non-finite screws).
    #[error("the system at {a}, {b} is not finite")]
    NonFinite {
        /// The cell's first joint value.
        a: f64,
        /// The cell's second joint value.
        b: f64,
    },
}

impl Spec {
    /// Checks the spec against the robot: axes, ranges within limits, grid sizes, posture.
    pub fn validate(&self, robot: &Robot) -> Result<(), SweepError> {
        let n = robot.dof();
        if n < 7 {
            return Err(SweepError::TooFewJoints(n));
        }
        if n > MAX_DOF {
            return Err(SweepError::TooManyJoints(n));
        }
        if self.q.len() != n {
            return Err(SweepError::Input(format!(
                "the posture has {} values, the chain has {n} moving joints",
                self.q.len()
            )));
        }
        if let Some(i) = self.q.iter().position(|v| !v.is_finite()) {
            return Err(SweepError::Input(format!(
                "posture value {} is not finite",
                i + 1
            )));
        }
        let (tx, ty) = self.plane_angles;
        if !(tx.is_finite() && ty.is_finite()) {
            return Err(SweepError::Input("the plane angles are not finite".into()));
        }
        if self.attach.1.iter().any(|v| !v.is_finite()) || self.attach.0.0 >= robot.links.len() {
            return Err(SweepError::Input(
                "the attachment is not a finite point on a link".into(),
            ));
        }
        if let Some(axis) = self.axes.iter().find(|a| a.joint >= n) {
            return Err(SweepError::Input(format!(
                "joint index {} is not one of the chain's {n} moving joints",
                axis.joint
            )));
        }
        let [a, b] = &self.axes;
        if a.joint == b.joint {
            return Err(SweepError::SameJoint(robot.joints[a.joint].name.clone()));
        }
        for axis in &self.axes {
            let j = &robot.joints[axis.joint];
            let (lo, hi) = axis.range;
            let inside = |v: f64| v >= j.limits.lower && v <= j.limits.upper;
            if !(lo < hi && inside(lo) && inside(hi)) {
                return Err(SweepError::Range {
                    joint: j.name.clone(),
                    lo,
                    hi,
                    lower: j.limits.lower,
                    upper: j.limits.upper,
                });
            }
            if !(2..=MAX_GRID).contains(&axis.points) {
                return Err(SweepError::Grid(axis.points));
            }
        }
        Ok(())
    }

    /// Number of cells.
    pub fn cells(&self) -> usize {
        self.axes[0].points * self.axes[1].points
    }
}

/// One worker's buffers: the posture, the kinematics and the kernel.
pub struct Evaluator<'r> {
    robot: &'r Robot,
    spec: &'r Spec,
    normal: Vector3<f64>,
    q: Vec<f64>,
    k: Kinematics,
    kernel: DenseSolver,
}

impl<'r> Evaluator<'r> {
    /// Buffers for `spec`, checked against the robot ([`Spec::validate`]).
    pub fn new(robot: &'r Robot, spec: &'r Spec) -> Result<Self, SweepError> {
        spec.validate(robot)?;
        Ok(Self::unchecked(robot, spec))
    }

    /// [`Evaluator::new`] for a spec already validated.
    fn unchecked(robot: &'r Robot, spec: &'r Spec) -> Self {
        let (tx, ty) = spec.plane_angles;
        Evaluator {
            robot,
            spec,
            normal: plane_frame(tx, ty) * Vector3::z(),
            q: spec.q.clone(),
            k: robot.workspace(),
            kernel: DenseSolver::new(robot.dof()),
        }
    }

    /// The monitor of K N_sa with the swept joints at `a` and `b` (no allocation): the task
    /// rows of the full pose task (K = I on the task circuit: the joint screws) and the plane
    /// chain's row `nᵀ J_p` (Eq. 22), as in `assur analyze`.
    pub fn at(&mut self, a: f64, b: f64) -> Result<Monitor, SweepError> {
        let [ax, bx] = &self.spec.axes;
        self.q[ax.joint] = a;
        self.q[bx.joint] = b;
        self.monitor().map_err(|_| SweepError::NonFinite { a, b })
    }

    /// The monitor of the same system at a whole posture `q` (a run's, say).
    pub fn at_posture(&mut self, q: &[f64]) -> Result<Monitor, SweepError> {
        if q.len() != self.q.len() || q.iter().any(|v| !v.is_finite()) {
            return Err(SweepError::Input(format!(
                "a posture of {} finite values is needed",
                self.q.len()
            )));
        }
        self.q.copy_from_slice(q);
        let [ax, bx] = &self.spec.axes;
        let (a, b) = (q[ax.joint], q[bx.joint]);
        self.monitor().map_err(|_| SweepError::NonFinite { a, b })
    }

    fn monitor(&mut self) -> Result<Monitor, usize> {
        // Only the joints from the first changed one on are moved again (along a row of the
        // map, those from the inner joint on).
        let first = self
            .k
            .q
            .iter()
            .zip(&self.q)
            .position(|(a, b)| a != b)
            .unwrap_or(self.q.len());
        self.robot.update_from(&self.q, &mut self.k, first);
        self.kernel.reset(7);
        extended::task_rows(
            self.robot,
            &self.k,
            &TaskMask::POSE,
            TaskRows::Screw,
            &[0.0; 6],
            &mut self.kernel,
        );
        let (link, local) = &self.spec.attach;
        let p = self.robot.point_on_link(&self.k, *link, local);
        extended::normal_row(
            self.robot,
            &self.k,
            *link,
            &p,
            &self.normal,
            self.kernel.row_mut(6),
        );
        self.kernel.monitor()
    }
}

/// A computed map: `det[i * columns + j]` and `sigma_min[…]` at `axes[0].value(i)`,
/// `axes[1].value(j)`.
#[derive(Clone, Debug, PartialEq)]
pub struct Map {
    /// What was computed.
    pub spec: Spec,
    /// det(K N_sa) per cell (for more than 7 joints, the product of the singular values).
    pub det: Vec<f64>,
    /// σ_min(K N_sa) per cell.
    pub sigma_min: Vec<f64>,
}

impl Map {
    /// The largest |det| on the map (its scale).
    pub fn scale(&self) -> f64 {
        self.det.iter().fold(0.0, |m, d| m.max(d.abs()))
    }

    /// Grid points along the first and the second axis.
    pub fn shape(&self) -> (usize, usize) {
        (self.spec.axes[0].points, self.spec.axes[1].points)
    }
}

/// Computes the map of `spec` (validated here) in parallel.
pub fn sweep(robot: &Robot, spec: &Spec) -> Result<Map, SweepError> {
    spec.validate(robot)?;
    let [ax, bx] = spec.axes;
    let mut det = vec![0.0; spec.cells()];
    let mut sigma_min = vec![0.0; spec.cells()];
    det.par_chunks_mut(bx.points)
        .zip(sigma_min.par_chunks_mut(bx.points))
        .enumerate()
        .try_for_each_init(
            || Evaluator::unchecked(robot, spec),
            |ev, (i, (det_row, sigma_row))| {
                let a = ax.value(i);
                for (j, (d, s)) in det_row.iter_mut().zip(sigma_row.iter_mut()).enumerate() {
                    let m = ev.at(a, bx.value(j))?;
                    *d = m.det;
                    *s = m.sigma_min;
                }
                Ok(())
            },
        )?;
    Ok(Map {
        spec: spec.clone(),
        det,
        sigma_min,
    })
}
