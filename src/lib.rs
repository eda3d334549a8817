//! # assur
//!
//! Redundancy resolution for robot arms with screw theory, after the seed paper
//! "Analytical equation for motion constraints in confined environments for a P6R redundant
//! robot": the robot and Assur virtual chains form a kinematic graph, Davies' method writes
//! its circulation laws as one network matrix, and an annihilating matrix of reciprocal
//! screws leaves a square extended Jacobian whose determinant shows the real singularities.
//!
//! Modules, one concept each:
//! - [`screw`] twists, wrenches, displacements, adjoint (Eq. 1–7);
//! - [`robot`] and [`urdf`] the model and its loading;
//! - [`graph`] kinematic graph, circuits, network matrix (Eq. 8–9, 24); [`partition`] joint
//!   roles (Eq. 10–13); [`virtual_chain`] 3P3R task and collision chains (Eq. 22–23);
//! - [`annihilator`] reciprocal screws and K (Eq. 14–15, 28–29); [`mechanism`] graph + roles
//!   → K N_sa, K N_p; [`solver`] Eq. 12 and 18 with the singularity monitor and policies;
//!   [`system`] a robot closed by virtual chains; [`extended`] the same extended Jacobian
//!   written out for the standard chains; [`p6r`] the closed forms of Eq. 31;
//! - [`geometry`] parry distances; [`avoidance`] the z_c laws and pair selection; [`task`]
//!   trajectories and pose feedback; [`integrate`] Euler and RK4;
//! - [`scene`] TOML scenes; [`sim`] the run loop; [`summary`] the run's figures and its
//!   expectations; `log` the Rerun recording (feature `rerun`).
#![warn(missing_docs)]

pub use controller::{Command, ControlError, Controller, Event, Method, Params, Report};

pub mod annihilator;
pub mod avoidance;
pub mod controller;
pub mod extended;
pub mod geometry;
pub mod graph;
pub mod integrate;
pub mod kernel;
#[cfg(feature = "rerun")]
pub mod log;
pub mod mechanism;
pub mod p6r;
pub mod partition;
pub mod robot;
pub mod scene;
pub mod screw;
pub mod sim;
pub mod solver;
pub mod summary;
pub mod system;
pub mod task;
pub mod urdf;
pub mod virtual_chain;
