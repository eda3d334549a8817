//! A closed mechanism ready to solve: a [`Graph`] with its circuits and a [`Partition`],
//! analysed into N, K, K N_sa and K N_p (seed Eq. 9–19).

use nalgebra::{DMatrix, DVector};
use thiserror::Error;

use crate::davies::annihilator::{self, Annihilator};
use crate::davies::graph::{Circuit, EdgeId, Graph, GraphError};
use crate::davies::partition::{Partition, PartitionError};
use crate::davies::solver::{self, Policy, Solution, SolverError};

/// Why a mechanism cannot be set up.
#[derive(Debug, Error, PartialEq)]
pub enum MechanismError {
    /// The graph is malformed.
    #[error(transparent)]
    Graph(#[from] GraphError),
    /// The roles are malformed.
    #[error(transparent)]
    Partition(#[from] PartitionError),
    /// The graph has no closed circuit.
    #[error("the graph has no circuit: nothing constrains the joints")]
    Open,
}

/// A graph with its fundamental circuits and joint roles.
#[derive(Clone, Debug)]
pub struct Mechanism {
    /// The kinematic graph (its screws are updated with the posture).
    pub graph: Graph,
    /// Fundamental circuits (topology only: computed once).
    pub circuits: Vec<Circuit>,
    /// Roles of the joints.
    pub partition: Partition,
}

/// The matrices of one posture.
#[derive(Clone, Debug)]
pub struct Analysis {
    /// The network matrix N (6·circuits × joints).
    pub n: DMatrix<f64>,
    /// The annihilating matrix.
    pub annihilator: Annihilator,
    /// K N_sa, the extended Jacobian (square when the system is well posed).
    pub kn_sa: DMatrix<f64>,
    /// K N_p.
    pub kn_p: DMatrix<f64>,
}

/// The columns `cols` of `m`, in that order.
pub fn columns(m: &DMatrix<f64>, cols: &[EdgeId]) -> DMatrix<f64> {
    DMatrix::from_fn(m.nrows(), cols.len(), |r, c| m[(r, cols[c].0)])
}

impl Mechanism {
    /// Checks the graph's connectivity and computes its circuits.
    pub fn new(graph: Graph, partition: Partition) -> Result<Self, MechanismError> {
        if partition.roles.len() != graph.edges().len() {
            return Err(
                PartitionError::NoRole(EdgeId(partition.roles.len().min(graph.edges().len()))).into(),
            );
        }
        let circuits = graph.circuits()?;
        if circuits.is_empty() {
            return Err(MechanismError::Open);
        }
        Ok(Mechanism {
            graph,
            circuits,
            partition,
        })
    }

    /// The network matrix at the current screws (Eq. 9).
    pub fn network_matrix(&self) -> DMatrix<f64> {
        self.graph.network_matrix(&self.circuits)
    }

    /// N, K, K N_sa and K N_p at the current screws (Eq. 14–17).
    pub fn analyze(&self) -> Analysis {
        let n = self.network_matrix();
        let annihilator = annihilator::annihilator(&self.graph, &self.circuits, &n, &self.partition);
        let kn_sa = &annihilator.k * columns(&n, &self.partition.active);
        let kn_p = &annihilator.k * columns(&n, &self.partition.primary);
        if cfg!(debug_assertions) {
            let kn_sp = &annihilator.k * columns(&n, &self.partition.passive);
            debug_assert!(
                kn_sp.iter().all(|x| x.abs() < 1e-9),
                "K N_sp must vanish (Eq. 15): {kn_sp}"
            );
        }
        Analysis {
            n,
            annihilator,
            kn_sa,
            kn_p,
        }
    }

    /// The Davies solve of Eq. 12 for the secondary rates (active then passive), where N_s
    /// has full column rank.
    pub fn davies(&self, n: &DMatrix<f64>, qdot_p: &DVector<f64>) -> Result<DVector<f64>, SolverError> {
        solver::davies_solve(
            &columns(n, &self.partition.secondary()),
            &columns(n, &self.partition.primary),
            qdot_p,
        )
    }

    /// Every joint's rate, in edge order, from the primary and active rates: the passive
    /// rates follow from `N_sp q̇_sp = −(N_p q̇_p + N_sa q̇_sa)` by least squares.
    pub fn all_rates(&self, n: &DMatrix<f64>, qdot_p: &DVector<f64>, qdot_sa: &DVector<f64>) -> DVector<f64> {
        let p = &self.partition;
        let rhs = -(columns(n, &p.primary) * qdot_p + columns(n, &p.active) * qdot_sa);
        let n_sp = columns(n, &p.passive);
        let qdot_sp = if p.passive.is_empty() {
            DVector::zeros(0)
        } else {
            let svd = n_sp.svd(true, true);
            let tol = annihilator::RANK_TOL * svd.singular_values.max().max(1.0);
            svd.solve(&rhs, tol)
                .unwrap_or_else(|_| DVector::zeros(p.passive.len()))
        };
        let mut all = DVector::zeros(p.roles.len());
        for (ids, vals) in [(&p.primary, qdot_p), (&p.active, qdot_sa), (&p.passive, &qdot_sp)] {
            for (e, v) in ids.iter().zip(vals.iter()) {
                all[e.0] = *v;
            }
        }
        all
    }
}

impl Analysis {
    /// Eq. 18: `q̇_sa = −(K N_sa)⁻¹ K N_p q̇_p`, with the monitor and the policy.
    pub fn solve(&self, qdot_p: &DVector<f64>, policy: &Policy) -> Result<Solution, SolverError> {
        self.check_primary(qdot_p)?;
        solver::solve(&self.kn_sa, &(-(&self.kn_p * qdot_p)), policy)
    }

    /// Eq. 17 for a wide K N_sa (redundancy left): the minimum-norm `q̇_sa`.
    pub fn solve_min_norm(&self, qdot_p: &DVector<f64>, policy: &Policy) -> Result<Solution, SolverError> {
        self.check_primary(qdot_p)?;
        solver::solve_min_norm(&self.kn_sa, &(-(&self.kn_p * qdot_p)), policy)
    }

    fn check_primary(&self, qdot_p: &DVector<f64>) -> Result<(), SolverError> {
        if qdot_p.len() != self.kn_p.ncols() {
            return Err(SolverError::LengthMismatch {
                what: "q̇_p",
                expected: self.kn_p.ncols(),
                got: qdot_p.len(),
            });
        }
        if qdot_p.iter().any(|x| !x.is_finite()) {
            return Err(SolverError::NonFinite("q̇_p"));
        }
        Ok(())
    }
}
