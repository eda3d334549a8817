//! Control: the [`Controller`] tick (kinematics → distances → selection → chains → solve →
//! command), its dense [`kernel`], the written-out [`extended`] rows, the [`avoidance`] laws
//! and selection, and the [`task`] trajectories that produce its targets.

pub mod avoidance;
pub mod controller;
pub mod extended;
pub mod kernel;
pub mod task;

pub use controller::{Chain, Command, ControlError, Controller, Event, Method, Params, Report};
