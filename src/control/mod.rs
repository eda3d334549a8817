//! Control: the [`Controller`] tick (kinematics → distances → selection → chains → solve →
//! guards → command), its dense [`kernel`], the written-out [`extended`] rows, the
//! [`avoidance`] laws and selection, the [`priority`] solve that puts safety before tracking,
//! the [`self_collision`] pairs, the step's [`report`], and the [`task`] trajectories that
//! produce its targets.

pub mod avoidance;
pub mod controller;
pub mod extended;
pub mod kernel;
pub mod priority;
pub mod report;
pub mod self_collision;
pub mod task;

pub use controller::{Command, ControlError, Controller, Method, Params};
pub use report::{Chain, Contact, Event, Guard, Regime, Report};
