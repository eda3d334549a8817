//! # assur
//!
//! Redundancy resolution for robot arms with screw theory, after the seed paper
//! "Analytical equation for motion constraints in confined environments for a P6R redundant
//! robot": the robot and Assur virtual chains form a kinematic graph, Davies' method writes
//! its circulation laws as one network matrix, and an annihilating matrix of reciprocal
//! screws leaves a square extended Jacobian whose determinant shows the real singularities.
//!
//! Modules, one concept each: [`screw`] (twists, wrenches, displacements, adjoint),
//! [`robot`] and [`urdf`] (the model and its loading).
#![warn(missing_docs)]

pub mod robot;
pub mod screw;
pub mod urdf;
pub mod annihilator;
pub mod graph;
pub mod mechanism;
pub mod p6r;
pub mod partition;
pub mod solver;
pub mod system;
pub mod virtual_chain;
