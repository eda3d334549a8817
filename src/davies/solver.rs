//! Solving the extended system (seed Eq. 12, 16–19) with a singularity monitor and a policy
//! near singular postures.
//!
//! The annihilator solve is `q̇_sa = −(K N_sa)⁻¹ K N_p q̇_p` (Eq. 18) by LU. Every solve
//! reports `det(K N_sa)`, the smallest singular value and the condition number. Below the
//! caller's threshold on `σ_min` the policy either damps (damped least squares with a damping
//! that grows as `σ_min` falls) or stops (no motion, [`Status::Singular`]). No NaN or infinity
//! leaves the solver.

use nalgebra::{DMatrix, DVector};
use serde::Serialize;
use thiserror::Error;

/// What to do when `σ_min(K N_sa)` falls below `threshold`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, serde::Deserialize)]
#[serde(tag = "policy", rename_all = "snake_case", deny_unknown_fields)]
pub enum Policy {
    /// Damped least squares: damping `λ² = λ_max² (1 − (σ_min/threshold)²)` below the
    /// threshold, zero above it.
    Damp {
        /// σ_min below which damping starts.
        threshold: f64,
        /// Damping λ_max reached at σ_min = 0.
        max_damping: f64,
    },
    /// No motion below the threshold; the status says [`Status::Singular`].
    Stop {
        /// σ_min below which the solver stops.
        threshold: f64,
    },
}

impl Policy {
    /// σ_min below which the policy acts.
    pub fn threshold(&self) -> f64 {
        match *self {
            Policy::Damp { threshold, .. } | Policy::Stop { threshold } => threshold,
        }
    }

    /// The same policy with its threshold multiplied by `factor`.
    pub fn scaled(self, factor: f64) -> Policy {
        match self {
            Policy::Damp {
                threshold,
                max_damping,
            } => Policy::Damp {
                threshold: threshold * factor,
                max_damping,
            },
            Policy::Stop { threshold } => Policy::Stop {
                threshold: threshold * factor,
            },
        }
    }
}

/// How a policy's threshold is read.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SigmaScale {
    /// Relative to the robot's size: the threshold is the one for an arm of the seed's P6R's
    /// size and is multiplied by `L / L_seed`, `L` the robot's chain length (joint to joint,
    /// then to the tip, at the zero posture) and `L_seed` that of `urdf/p6r.urdf`
    /// ([`SEED_CHAIN_LENGTH`]). σ values of the translational rows of K N_sa scale with the
    /// arm's size, so a small arm is not damped where a large one of the same shape is not.
    #[default]
    Robot,
    /// An absolute σ value (the paper's units: rad/s and m/s per joint rate).
    Absolute,
}

/// The chain length of the seed's P6R, `urdf/p6r.urdf` (m): the reference size of
/// [`SigmaScale::Robot`] (a test checks it against the URDF).
pub const SEED_CHAIN_LENGTH: f64 = 1.536227766016838;

/// The general solver's default: damp below an absolute σ_min of 10⁻³, up to 0.05. The
/// controller's default is [`crate::Params::default`]'s (10⁻² for an arm of the seed's size).
impl Default for Policy {
    fn default() -> Self {
        Policy::Damp {
            threshold: 1e-3,
            max_damping: 0.05,
        }
    }
}

/// How a solve went.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(tag = "status", rename_all = "snake_case")]
pub enum Status {
    /// Well conditioned: the exact solution.
    Regular,
    /// Near a singularity: damped least squares with this damping λ.
    Damped {
        /// λ used.
        damping: f64,
    },
    /// Singular (policy `stop`, or no finite solution exists): zero rates.
    Singular,
}

impl Status {
    /// The snake-case name (`regular`, `damped`, `singular`).
    pub fn as_str(&self) -> &'static str {
        match self {
            Status::Regular => "regular",
            Status::Damped { .. } => "damped",
            Status::Singular => "singular",
        }
    }
}

/// The singularity monitor of one solve.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Monitor {
    /// det(K N_sa).
    pub det: f64,
    /// Smallest singular value of K N_sa.
    pub sigma_min: f64,
    /// Largest singular value of K N_sa, when computed: always by the SVD; by the kernel's
    /// warm-started estimate only when asked for (`DenseSolver::set_condition`, the controller's
    /// `Params::condition`), since nothing in a step's decisions reads it.
    pub sigma_max: Option<f64>,
    /// σ_max / σ_min (`f64::MAX` when σ_min = 0), when σ_max is computed.
    pub condition: Option<f64>,
    /// Whether σ_min and σ_max come from an SVD (`false`: converged iterative estimates,
    /// used when a guaranteed bound shows σ_min clear of the policy's threshold).
    pub exact: bool,
}

/// Rates of the secondary active joints with the monitor and the status.
#[derive(Clone, Debug, PartialEq)]
pub struct Solution {
    /// q̇_sa, in the order of the active columns.
    pub rates: DVector<f64>,
    /// Singularity monitor.
    pub monitor: Monitor,
    /// How the solve went.
    pub status: Status,
}

/// Bad input to a solve.
#[derive(Debug, Error, PartialEq)]
pub enum SolverError {
    /// The extended Jacobian is not square.
    #[error(
        "K N_sa is not square: {constraint_rows} constraint rows for {active_joints} active joints (the task and collision chains must use exactly the robot's degrees of freedom)"
    )]
    NotSquare {
        /// Rows of K N_sa (task rows plus one per collision chain, in the usual set-up).
        constraint_rows: usize,
        /// Active joints (the robot's joints).
        active_joints: usize,
    },
    /// A vector of the wrong length.
    #[error("{what} has {got} entries, expected {expected}")]
    LengthMismatch {
        /// Which vector.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Given length.
        got: usize,
    },
    /// NaN or infinity in the input.
    #[error("{0} contains NaN or infinity")]
    NonFinite(&'static str),
    /// The Davies system N_s q̇_s = −N_p q̇_p has no exact solution.
    #[error("N_s is rank deficient (rank {rank} < {columns} secondary joints)")]
    RankDeficient {
        /// Numerical rank.
        rank: usize,
        /// Columns.
        columns: usize,
    },
}

fn check_finite_matrix(what: &'static str, m: &DMatrix<f64>) -> Result<(), SolverError> {
    if m.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(SolverError::NonFinite(what))
    }
}

/// The monitor of a square matrix (determinant by LU, singular values by SVD). For a wide
/// matrix (fewer rows than columns, redundancy left) `det` is the product of the singular
/// values, `√det(A Aᵀ)`.
pub fn monitor(a: &DMatrix<f64>) -> Monitor {
    let sv = a.singular_values();
    let det = if a.is_square() {
        a.clone().lu().determinant()
    } else {
        sv.iter().product()
    };
    let sigma_min = sv.min();
    let sigma_max = sv.max();
    let condition = if sigma_min > 0.0 {
        sigma_max / sigma_min
    } else {
        f64::MAX
    };
    Monitor {
        det,
        sigma_min,
        sigma_max: Some(sigma_max),
        condition: Some(condition.min(f64::MAX)),
        exact: true,
    }
}

/// What the policy makes of a σ_min.
pub(crate) enum Decision {
    /// Solve exactly.
    Exact,
    /// Damped least squares with this λ.
    Damp(f64),
    /// No motion.
    Stop,
}

pub(crate) fn decide(policy: &Policy, sigma_min: f64) -> Decision {
    match *policy {
        Policy::Stop { threshold } if sigma_min < threshold => Decision::Stop,
        Policy::Damp {
            threshold,
            max_damping,
        } if sigma_min < threshold => {
            let ratio = sigma_min / threshold;
            Decision::Damp(max_damping * (1.0 - ratio * ratio).max(0.0).sqrt())
        }
        _ => Decision::Exact,
    }
}

/// `x = Aᵀ (A Aᵀ + λ² I)⁻¹ b`: the (damped) minimum-norm solution.
fn damped_min_norm(a: &DMatrix<f64>, b: &DVector<f64>, lambda: f64) -> Option<DVector<f64>> {
    let aat = a * a.transpose() + DMatrix::identity(a.nrows(), a.nrows()) * (lambda * lambda);
    aat.cholesky().map(|ch| a.transpose() * ch.solve(b))
}

/// Checks the right-hand side's length and that nothing is NaN or infinite.
fn check_inputs(what: &'static str, a: &DMatrix<f64>, b: &DVector<f64>) -> Result<(), SolverError> {
    if b.len() != a.nrows() {
        return Err(SolverError::LengthMismatch {
            what: "right-hand side",
            expected: a.nrows(),
            got: b.len(),
        });
    }
    check_finite_matrix(what, a)?;
    if b.iter().any(|x| !x.is_finite()) {
        return Err(SolverError::NonFinite("right-hand side"));
    }
    Ok(())
}

/// The solution with its monitor; rates that are not finite (or absent) become zero rates
/// with [`Status::Singular`], so no NaN leaves the solver.
fn finish(rates: Option<DVector<f64>>, columns: usize, monitor: Monitor, status: Status) -> Solution {
    match rates.filter(|x| x.iter().all(|v| v.is_finite())) {
        Some(rates) => Solution {
            rates,
            monitor,
            status,
        },
        None => Solution {
            rates: DVector::zeros(columns),
            monitor,
            status: Status::Singular,
        },
    }
}

/// Solves `A x = b` for the square extended Jacobian `A = K N_sa` and `b = −K N_p q̇_p`
/// (seed Eq. 17–18) under `policy`.
pub fn solve(a: &DMatrix<f64>, b: &DVector<f64>, policy: &Policy) -> Result<Solution, SolverError> {
    if a.nrows() != a.ncols() {
        return Err(SolverError::NotSquare {
            constraint_rows: a.nrows(),
            active_joints: a.ncols(),
        });
    }
    check_inputs("K N_sa", a, b)?;
    let m = monitor(a);
    let n = a.ncols();
    Ok(match decide(policy, m.sigma_min) {
        Decision::Exact => finish(a.clone().lu().solve(b), n, m, Status::Regular),
        Decision::Damp(lambda) => finish(
            damped_min_norm(a, b, lambda),
            n,
            m,
            Status::Damped { damping: lambda },
        ),
        Decision::Stop => finish(None, n, m, Status::Singular),
    })
}

/// The minimum-norm solution of a wide system `A x = b` (fewer constraint rows than
/// joints: the redundancy left over is resolved by the smallest joint rates), with the same
/// monitor and policy as [`solve`]: `x = Aᵀ (A Aᵀ + λ² I)⁻¹ b`.
pub fn solve_min_norm(a: &DMatrix<f64>, b: &DVector<f64>, policy: &Policy) -> Result<Solution, SolverError> {
    if a.nrows() > a.ncols() {
        return Err(SolverError::NotSquare {
            constraint_rows: a.nrows(),
            active_joints: a.ncols(),
        });
    }
    if a.is_square() {
        return solve(a, b, policy);
    }
    check_inputs("constraint matrix", a, b)?;
    let n = a.ncols();
    if a.nrows() == 0 {
        let m = Monitor {
            det: 1.0,
            sigma_min: f64::MAX,
            sigma_max: Some(0.0),
            condition: Some(1.0),
            exact: true,
        };
        return Ok(finish(Some(DVector::zeros(n)), n, m, Status::Regular));
    }
    let m = monitor(a);
    Ok(match decide(policy, m.sigma_min) {
        Decision::Exact => finish(damped_min_norm(a, b, 0.0), n, m, Status::Regular),
        Decision::Damp(lambda) => finish(
            damped_min_norm(a, b, lambda),
            n,
            m,
            Status::Damped { damping: lambda },
        ),
        Decision::Stop => finish(None, n, m, Status::Singular),
    })
}

/// The plain Davies solve `q̇_s = −N_s⁻¹ N_p q̇_p` (seed Eq. 12). `N_s` may have more rows
/// than columns when the mechanism's motion lies in a subspace (a planar linkage written
/// with 6-row screws): it must then have full column rank, and the least-squares solution
/// is exact.
pub fn davies_solve(
    n_s: &DMatrix<f64>,
    n_p: &DMatrix<f64>,
    qdot_p: &DVector<f64>,
) -> Result<DVector<f64>, SolverError> {
    if n_p.ncols() != qdot_p.len() {
        return Err(SolverError::LengthMismatch {
            what: "q̇_p",
            expected: n_p.ncols(),
            got: qdot_p.len(),
        });
    }
    if n_s.nrows() != n_p.nrows() {
        return Err(SolverError::LengthMismatch {
            what: "N_p rows",
            expected: n_s.nrows(),
            got: n_p.nrows(),
        });
    }
    if n_s.nrows() < n_s.ncols() {
        return Err(SolverError::NotSquare {
            constraint_rows: n_s.nrows(),
            active_joints: n_s.ncols(),
        });
    }
    check_finite_matrix("N_s", n_s)?;
    check_finite_matrix("N_p", n_p)?;
    if qdot_p.iter().any(|x| !x.is_finite()) {
        return Err(SolverError::NonFinite("q̇_p"));
    }
    let rhs = -(n_p * qdot_p);
    if n_s.is_square()
        && let Some(x) = n_s.clone().lu().solve(&rhs)
        && x.iter().all(|v| v.is_finite())
    {
        return Ok(x);
    }
    let svd = n_s.clone().svd(true, true);
    let tol = crate::davies::annihilator::RANK_TOL * svd.singular_values.max().max(1.0);
    let rank = svd.rank(tol);
    if rank < n_s.ncols() {
        return Err(SolverError::RankDeficient {
            rank,
            columns: n_s.ncols(),
        });
    }
    svd.solve(&rhs, tol).map_err(|_| SolverError::RankDeficient {
        rank,
        columns: n_s.ncols(),
    })
}
