//! Spatial algebra: twists `[ω; v]`, wrenches `[f; τ]`, screw displacements, the adjoint and
//! the exponential and logarithm of SE(3) (seed Eq. 1–7).

pub mod screw;

pub use screw::{Pose, Screw};
