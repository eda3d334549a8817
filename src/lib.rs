//! # assur
//!
//! Redundancy resolution for robot arms with screw theory, after the seed paper
//! "Analytical equation for motion constraints in confined environments for a P6R redundant
//! robot": the robot and Assur virtual chains form a kinematic graph, Davies' method writes
//! its circulation laws as one network matrix, and an annihilating matrix of reciprocal
//! screws leaves a square extended Jacobian whose determinant shows the real singularities.
//!
//! The front door is the [`Controller`]: one allocation-free call per control tick from the
//! measured posture, the task target and the obstacles to joint rates, a typed status, the
//! singularity monitor and a report of the step.
//!
//! Layers, each depending only on those before it:
//! - [`spatial`] twists, wrenches, displacements, adjoint (Eq. 1–7);
//! - [`kinematics`] the robot model and the data at a posture (FK by Eq. 3–6, Jacobians);
//! - [`world`] parry colliders, obstacles and signed distances;
//! - [`davies`] the general path: kinematic graph, network matrix, partitions, virtual chains,
//!   annihilator, solver (Eq. 8–19, 22–29) and the P6R closed forms (Eq. 31–32);
//! - [`control`] the controller, its dense solver, the written-out extended rows, avoidance, tasks;
//! - [`sim`] the run loop, integrators, the run summary;
//! - [`sweep`] singularity maps over two joints, with the P6R's closed-form curves;
//! - [`io`] URDF, TOML scenes, the Rerun recording (feature `rerun`);
//! - [`suite`] scene suites for CI: shards, parallel runs, JUnit XML, the HTML report.
#![warn(missing_docs)]

pub mod control;
pub mod davies;
pub mod io;
pub mod kinematics;
pub mod reach;
pub mod sim;
pub mod spatial;
pub mod suite;
pub mod sweep;
pub mod world;

pub use control::{Chain, Command, ControlError, Controller, Event, Method, Params, Regime, Report, Target};
