//! Kinematics: the robot model (joints as zero-posture screws, links, limits, shapes as
//! written in the URDF) and the data at a posture (link poses, joint screws, Jacobians).

mod data;
mod model;

pub use data::Kinematics;
pub use model::*;
