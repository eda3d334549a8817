//! Control: the [`Controller`] tick (kinematics → distances → selection → chains → solve →
//! constraints → command).
//!
//! What a user's loop needs is re-exported here: [`Controller`], [`Params`], [`Target`],
//! [`Command`] and the [`Report`] with its parts. Public modules are the layers others build
//! on: the [`avoidance`] parameters and laws, the [`dense`] solver of the extended system
//! (the singularity maps use it directly), the written-out [`extended`] rows, the
//! [`self_collision`] pairs and the [`task`] trajectories. The rest is implementation: the
//! parameters' validation, pair selection, the constraint list, the solve, the prioritised
//! solve, the workspace and the events.

pub mod avoidance;
mod constraints;
mod controller;
pub mod dense;
mod error;
mod escape;
mod evaluation;
mod events;
pub mod extended;
mod linalg;
mod params;
pub(crate) mod priority;
mod report;
mod selection;
pub mod self_collision;
pub mod selfmotion;
mod solve;
pub mod task;
mod workspace;

pub use avoidance::MIN_AUTHORITY;
pub use controller::{Command, Controller};
pub use error::ControlError;
pub(crate) use params::non_negative;
pub use params::{Method, Params};
pub use report::{Chain, Contact, EscapeReport, Event, Guard, Regime, Report, SelfGuard};
pub use task::Target;
