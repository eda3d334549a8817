//! Control: the [`Controller`] tick (kinematics → distances → selection → chains → solve →
//! constraints → command) and its parts: the [`Params`] and their validation, pair selection,
//! the constraint list, the solve, the [`dense`] solver that factors the extended system, the
//! written-out [`extended`] rows, the [`avoidance`] laws, the [`priority`] solve that puts
//! safety before tracking, the [`self_collision`] pairs, the step's [`report`] and events, and
//! the [`task`] trajectories that produce its targets.

pub mod avoidance;
mod constraints;
pub mod controller;
pub mod dense;
mod error;
mod events;
pub mod extended;
mod linalg;
pub mod params;
pub mod priority;
pub mod report;
mod selection;
pub mod self_collision;
mod solve;
pub mod task;
mod workspace;

pub use avoidance::MIN_AUTHORITY;
pub use controller::{Command, Controller};
pub use error::ControlError;
pub use params::{Method, Params};
pub use report::{Chain, Contact, Event, Guard, Regime, Report, SelfGuard};
pub use task::Target;
