//! The world: parry3d-f64 shapes for the robot's colliders and the obstacles, and the signed
//! distances between them. This is the only layer that sees parry's glam types; the
//! conversions live in [`to_parry`], [`to_parry_vector`] and [`from_parry`].

mod cloud;
mod cloud_contact;
mod cloud_file;
mod distance;
mod facing;
mod hull;
mod shape;

pub use cloud::{Cloud, LEAF, MAX_POINTS, Xyz};
pub use cloud_file::read_points;

pub use distance::*;
pub use shape::*;
