//! A robot closed by virtual chains: the seed's kinematic graph (Fig. 3, Eq. 24) for any
//! robot, a task chain on its tip and any number of collision chains.
//!
//! Vertices: the base (0), then one per moving body of the robot, then the virtual links.
//! Edges in this order: the robot's joints (active), the task chain (commanded joints
//! primary, the others passive), then each collision chain (`z_c` primary, the other five
//! passive). Circuits come out as Eq. 24: the task circuit first, then one per collision
//! chain, robot joints `+`, virtual joints `−`.

use nalgebra::{DVector, Vector3};
use thiserror::Error;

use crate::davies::graph::{EdgeId, Graph};
use crate::davies::mechanism::{Analysis, Mechanism, MechanismError};
use crate::davies::partition::{Partition, Role};
use crate::davies::solver::{Policy, Solution, SolverError};
use crate::davies::virtual_chain::{self, COLLISION_JOINTS, CollisionChain, TASK_JOINTS, TaskMask, Z_C};
use crate::kinematics::{Kinematics, Robot};
use crate::spatial::screw::Screw;

/// Why a system cannot be built or solved.
#[derive(Debug, Error, PartialEq)]
pub enum SystemError {
    /// The constraint count does not match the robot's joints.
    #[error(transparent)]
    Solver(#[from] SolverError),
    /// The graph or roles are malformed.
    #[error(transparent)]
    Mechanism(#[from] MechanismError),
    /// A collision chain names a link the robot does not have.
    #[error("collision chain {chain} is attached to link index {link}, but the robot has {links} links")]
    NoSuchLink {
        /// Chain index.
        chain: usize,
        /// Link index.
        link: usize,
        /// Link count.
        links: usize,
    },
    /// A collision chain on a link no joint moves constrains nothing.
    #[error("collision chain {chain} is attached to `{link}`, which no joint moves")]
    FixedLink {
        /// Chain index.
        chain: usize,
        /// Link name.
        link: String,
    },
    /// Non-finite numbers in a chain definition.
    #[error("collision chain {0} has a non-finite attachment point or frame")]
    NonFiniteChain(usize),
}

/// The robot, its task chain and its collision chains as one mechanism.
#[derive(Clone, Debug)]
pub struct RobotSystem {
    /// The mechanism (graph, circuits, roles).
    pub mechanism: Mechanism,
    /// Which task joints are commanded.
    pub task: TaskMask,
    /// Collision chains.
    pub collisions: Vec<CollisionChain>,
    task_edges: [EdgeId; 6],
    collision_edges: Vec<[EdgeId; 6]>,
    dof: usize,
    redundant: bool,
}

impl RobotSystem {
    /// Builds the graph for `robot` with a `task` chain on its tip and the given collision
    /// chains. The number of constraint rows (commanded task joints plus one per collision
    /// chain) must equal the robot's joints, else [`SolverError::NotSquare`].
    pub fn new(robot: &Robot, task: TaskMask, collisions: Vec<CollisionChain>) -> Result<Self, SystemError> {
        Self::build(robot, task, collisions, false)
    }

    /// Like [`RobotSystem::new`], but fewer constraint rows than joints are allowed: the
    /// redundancy left over is resolved by the minimum-norm solution
    /// ([`crate::davies::solver::solve_min_norm`]). More rows than joints are still an error.
    pub fn redundant(
        robot: &Robot,
        task: TaskMask,
        collisions: Vec<CollisionChain>,
    ) -> Result<Self, SystemError> {
        Self::build(robot, task, collisions, true)
    }

    fn build(
        robot: &Robot,
        task: TaskMask,
        collisions: Vec<CollisionChain>,
        redundant: bool,
    ) -> Result<Self, SystemError> {
        let dof = robot.dof();
        let rows = task.count() + collisions.len();
        if rows > dof || (rows < dof && !redundant) {
            return Err(SolverError::NotSquare {
                constraint_rows: rows,
                active_joints: dof,
            }
            .into());
        }
        for (i, c) in collisions.iter().enumerate() {
            let link = robot.links.get(c.link.0).ok_or(SystemError::NoSuchLink {
                chain: i,
                link: c.link.0,
                links: robot.links.len(),
            })?;
            if link.body == 0 {
                return Err(SystemError::FixedLink {
                    chain: i,
                    link: link.name.clone(),
                });
            }
            if !(c.local_point.iter().all(|x| x.is_finite())
                && c.frame.matrix().iter().all(|x| x.is_finite()))
            {
                return Err(SystemError::NonFiniteChain(i));
            }
        }
        let mut g = Graph::new(dof + 1);
        let mut roles = Vec::new();
        for (i, j) in robot.joints.iter().enumerate() {
            let e = g
                .add_edge(j.name.clone(), i, i + 1, j.screw)
                .map_err(MechanismError::from)?;
            roles.push((e, Role::Active));
        }
        let tip_body = robot.link(robot.tip).body;
        let mut chain = |g: &mut Graph,
                         names: [&str; 6],
                         prefix: &str,
                         end: usize,
                         role: &dyn Fn(usize) -> Role|
         -> Result<[EdgeId; 6], MechanismError> {
            let mut ids = [EdgeId(0); 6];
            let mut at = 0;
            for (k, name) in names.iter().enumerate() {
                let next = if k == 5 { end } else { g.add_vertex() };
                ids[k] = g.add_edge(format!("{prefix}{name}"), at, next, Screw::zeros())?;
                roles.push((ids[k], role(k)));
                at = next;
            }
            Ok(ids)
        };
        let task_role = |k: usize| if task.0[k] { Role::Primary } else { Role::Passive };
        let task_edges = chain(&mut g, TASK_JOINTS, "", tip_body, &task_role)?;
        let collision_role = |k: usize| if k == Z_C { Role::Primary } else { Role::Passive };
        let mut collision_edges = Vec::new();
        for (i, c) in collisions.iter().enumerate() {
            let end = robot.link(c.link).body;
            collision_edges.push(chain(
                &mut g,
                COLLISION_JOINTS,
                &format!("c{i}."),
                end,
                &collision_role,
            )?);
        }
        let edges = g.edges().len();
        let partition = Partition::new(edges, &roles).map_err(MechanismError::from)?;
        let mechanism = Mechanism::new(g, partition)?;
        Ok(RobotSystem {
            mechanism,
            task,
            collisions,
            task_edges,
            collision_edges,
            dof,
            redundant,
        })
    }

    /// Sets every screw for the posture held in `k`: the robot's joint screws (Eq. 5–6), the
    /// task chain through the tip point (Eq. 23) and each collision chain through its
    /// attachment point (Eq. 22).
    pub fn update(&mut self, robot: &Robot, k: &Kinematics) {
        let g = &mut self.mechanism.graph;
        for i in 0..self.dof {
            g.set_screw(EdgeId(i), k.screws.column(i).into_owned());
        }
        let tip = robot.tip_pose(k).translation.vector;
        for (e, s) in self.task_edges.iter().zip(virtual_chain::task_screws(&tip)) {
            g.set_screw(*e, s);
        }
        for (c, edges) in self.collisions.iter().zip(&self.collision_edges) {
            let p = robot.point_on_link(k, c.link, &c.local_point);
            for (e, s) in edges.iter().zip(virtual_chain::collision_screws(&c.frame, &p)) {
                g.set_screw(*e, s);
            }
        }
    }

    /// Attachment point of collision chain `i` in the base frame.
    pub fn attachment(&self, robot: &Robot, k: &Kinematics, i: usize) -> Vector3<f64> {
        let c = &self.collisions[i];
        robot.point_on_link(k, c.link, &c.local_point)
    }

    /// The analysis (N, K, K N_sa, K N_p) at the current screws.
    pub fn analyze(&self) -> Result<Analysis, SystemError> {
        let a = self.mechanism.analyze();
        let (rows, cols) = a.kn_sa.shape();
        if rows > cols || (rows < cols && !self.redundant) {
            return Err(SolverError::NotSquare {
                constraint_rows: a.kn_sa.nrows(),
                active_joints: a.kn_sa.ncols(),
            }
            .into());
        }
        Ok(a)
    }

    /// Primary rates `q̇_p` in edge order from the commanded task rates (`[v; ω]` entries of
    /// the commanded task joints, in order) and one `ż_c` per collision chain.
    pub fn primary_rates(&self, task_rates: &[f64], z_rates: &[f64]) -> Result<DVector<f64>, SolverError> {
        let commanded = self.task.count();
        if task_rates.len() != commanded {
            return Err(SolverError::LengthMismatch {
                what: "task rates",
                expected: commanded,
                got: task_rates.len(),
            });
        }
        if z_rates.len() != self.collisions.len() {
            return Err(SolverError::LengthMismatch {
                what: "z_c rates",
                expected: self.collisions.len(),
                got: z_rates.len(),
            });
        }
        if task_rates.iter().chain(z_rates).any(|x| !x.is_finite()) {
            return Err(SolverError::NonFinite("primary rates"));
        }
        Ok(DVector::from_iterator(
            commanded + z_rates.len(),
            task_rates.iter().chain(z_rates).copied(),
        ))
    }

    /// Primary rates from a full task twist `[v_p; ω]` (the commanded entries are taken).
    pub fn primary_from_twist(&self, task: &[f64; 6], z_rates: &[f64]) -> Result<DVector<f64>, SolverError> {
        let picked: Vec<f64> = (0..6).filter(|&i| self.task.0[i]).map(|i| task[i]).collect();
        self.primary_rates(&picked, z_rates)
    }

    /// At the posture held in `k`: updates the screws, forms `q̇_p` from the task rates
    /// `[v; ω]` (commanded entries taken) and one `ż_c` per collision chain, and solves
    /// (Eq. 18).
    pub fn solve_at(
        &mut self,
        robot: &Robot,
        k: &Kinematics,
        task: &[f64; 6],
        z_rates: &[f64],
        policy: &Policy,
    ) -> Result<(Analysis, Solution), SystemError> {
        self.update(robot, k);
        let qdot_p = self.primary_from_twist(task, z_rates)?;
        self.solve(&qdot_p, policy)
    }

    /// Solves for the robot's joint rates (Eq. 18).
    pub fn solve(&self, qdot_p: &DVector<f64>, policy: &Policy) -> Result<(Analysis, Solution), SystemError> {
        let a = self.analyze()?;
        let s = if a.kn_sa.is_square() {
            a.solve(qdot_p, policy)?
        } else {
            a.solve_min_norm(qdot_p, policy)?
        };
        Ok((a, s))
    }
}
