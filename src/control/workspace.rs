//! The preallocated buffers of one evaluation (the solvers, the constraint list, the rows
//! and vectors they share), made once in [`crate::Controller::new`].

use crate::control::constraints::Constraints;
use crate::control::dense::DenseSolver;
use crate::control::priority::Prioritised;
use crate::control::self_collision::chain_length;
use crate::kinematics::Robot;

/// The buffers of one evaluation.
#[derive(Debug)]
pub(crate) struct Workspace {
    /// The task rows alone (the free motion), and the extended system with the chains.
    pub free: DenseSolver,
    pub full: DenseSolver,
    /// The prioritised solve and the constraint list it is given.
    pub prio: Prioritised,
    pub constraints: Constraints,
    /// The clearance gradient of the gradient-projection baseline.
    pub gradient: Vec<f64>,
    /// The joints' velocity limits.
    pub velocity_limits: Vec<f64>,
    /// The rest objective's rates `k (q_rest − q)` at the posture solved (zero when off).
    pub bias: Vec<f64>,
    /// Whether `free` holds the task rows at the posture evaluated (a deferred evaluation
    /// writes them only when it needs them).
    pub free_written: bool,
    /// A record for the tests (nothing reads it to decide): whether the last evaluation's
    /// one chain was solved from its own factor, and whether that factor was the step's
    /// speculative one.
    pub deferred: bool,
    pub reused: bool,
    /// Each chain's distance at the posture evaluated (for the constraints).
    pub chain_distance: Vec<f64>,
    /// The links' twists under some rates, by body (`n + 1`: see `extended::body_twists`).
    pub twists: Vec<[f64; 6]>,
    /// The free motion at the step, the one selection reads.
    pub free_x: Vec<f64>,
    /// `w = A⁻¹ e_c` of the one-chain system factored in `full`: it spans the task's null
    /// space.
    pub null: Vec<f64>,
    /// The task's unit null vector for the prioritised solve.
    pub unit_null: Vec<f64>,
}

impl Workspace {
    /// The buffers for `robot`, with room for `constraints` constraints.
    pub fn new(robot: &Robot, constraints: usize) -> Self {
        let n = robot.dof();
        let slowest = robot
            .joints
            .iter()
            .map(|j| j.limits.velocity)
            .filter(|v| v.is_finite())
            .fold(f64::INFINITY, f64::min)
            .min(10.0);
        let mut list = Constraints::new(n, slowest / chain_length(robot));
        list.reserve(constraints);
        Workspace {
            free: DenseSolver::new(n),
            full: DenseSolver::new(n),
            prio: Prioritised::new(n, constraints),
            constraints: list,
            gradient: vec![0.0; n],
            velocity_limits: robot.joints.iter().map(|j| j.limits.velocity).collect(),
            bias: vec![0.0; n],
            free_written: false,
            deferred: false,
            reused: false,
            chain_distance: vec![0.0; n],
            twists: vec![[0.0; 6]; n + 1],
            free_x: vec![0.0; n],
            null: vec![0.0; n],
            unit_null: vec![0.0; n],
        }
    }

    /// Room for `count` constraints.
    pub fn reserve(&mut self, count: usize) {
        self.prio.reserve(count);
        self.constraints.reserve(count);
    }
}
