//! Assur virtual chains (seed §2.3, §3): the 3P3R task chain from the base to the
//! end-effector (Eq. 23) and the 3P3R collision chain from an obstacle to a point on a link
//! (Eq. 22).
//!
//! Both are placed at the virtual posture where their rotation axes are parallel to their
//! prismatic axes (the chains' angles are free: any posture that closes the circuit is valid,
//! and this one keeps the six screws independent). Their primary rates then read naturally:
//! the task chain's `[ẋ_d, ẏ_d, ż_d, ṙx_d, ṙy_d, ṙz_d]` are the velocity of the end-effector
//! point and the angular velocity, both in the base frame; the collision chain's `ż_c` is the
//! rate of the distance along the obstacle normal.

use nalgebra::{Matrix3, Rotation3, Unit, Vector3};

use crate::kinematics::LinkId;
use crate::spatial::screw::{self, Screw};

/// Names of the task chain's joints, in order.
pub const TASK_JOINTS: [&str; 6] = ["x_d", "y_d", "z_d", "rx_d", "ry_d", "rz_d"];

/// Names of the collision chain's joints, in order.
pub const COLLISION_JOINTS: [&str; 6] = ["x_c", "y_c", "z_c", "rx_c", "ry_c", "rz_c"];

/// Index of `z_c` in [`COLLISION_JOINTS`].
pub const Z_C: usize = 2;

/// The six normalised screws of the 3P3R task chain (Eq. 23 at zero virtual rotations):
/// prismatic `x_d, y_d, z_d` along the base axes, then rotations about the base axes through
/// the end-effector point `p`.
pub fn task_screws(p: &Vector3<f64>) -> [Screw; 6] {
    let axes = [Vector3::x_axis(), Vector3::y_axis(), Vector3::z_axis()];
    [
        screw::prismatic(&axes[0]),
        screw::prismatic(&axes[1]),
        screw::prismatic(&axes[2]),
        screw::revolute(&axes[0], p),
        screw::revolute(&axes[1], p),
        screw::revolute(&axes[2], p),
    ]
}

/// Which of the task chain's six joints are commanded (primary); the others are passive.
/// In serde, the six flags `[x, y, z, rx, ry, rz]`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct TaskMask(pub [bool; 6]);

impl TaskMask {
    /// The full 6-DOF pose task (the seed's).
    pub const POSE: TaskMask = TaskMask([true; 6]);
    /// Position only (3P): the three rotations are passive.
    pub const POSITION: TaskMask = TaskMask([true, true, true, false, false, false]);

    /// Number of commanded joints.
    pub fn count(&self) -> usize {
        self.0.iter().filter(|&&b| b).count()
    }
}

/// Orientation of an obstacle-surface frame from the seed's plane angles: `Rx(θx) Ry(θy)`;
/// its columns are the directions of `x_c`, `y_c` (tangent) and `z_c` (the normal
/// `u = Rx(θx) Ry(θy) ẑ`, Eq. 22 and 32).
pub fn plane_frame(theta_x: f64, theta_y: f64) -> Rotation3<f64> {
    Rotation3::from_axis_angle(&Vector3::x_axis(), theta_x)
        * Rotation3::from_axis_angle(&Vector3::y_axis(), theta_y)
}

/// A frame whose third column is `n`, with tangents chosen continuously for a general normal.
pub fn frame_from_normal(n: &Unit<Vector3<f64>>) -> Rotation3<f64> {
    // Pick the base axis least aligned with n to build the first tangent.
    let helper = if n.x.abs() <= n.y.abs() && n.x.abs() <= n.z.abs() {
        Vector3::x()
    } else if n.y.abs() <= n.z.abs() {
        Vector3::y()
    } else {
        Vector3::z()
    };
    let t2 = n.cross(&helper).normalize();
    let t1 = t2.cross(n);
    Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[t1, t2, n.into_inner()]))
}

/// The six normalised screws of the 3P3R collision chain (Eq. 22): prismatic `x_c`, `y_c`
/// along the tangents and `z_c` along the normal (the columns of `frame`), then rotations
/// about the same three directions through the attachment point `p`.
pub fn collision_screws(frame: &Rotation3<f64>, p: &Vector3<f64>) -> [Screw; 6] {
    let m = frame.matrix();
    let axis = |i: usize| Unit::new_unchecked(m.column(i).into_owned());
    [
        screw::prismatic(&axis(0)),
        screw::prismatic(&axis(1)),
        screw::prismatic(&axis(2)),
        screw::revolute(&axis(0), p),
        screw::revolute(&axis(1), p),
        screw::revolute(&axis(2), p),
    ]
}

/// A collision chain: from the obstacle (fixed in the base frame) to a point on a link.
#[derive(Clone, Debug, PartialEq)]
pub struct CollisionChain {
    /// The link the chain's end is attached to.
    pub link: LinkId,
    /// The attachment point in the link's frame.
    pub local_point: Vector3<f64>,
    /// Obstacle surface frame in the base frame: columns `x_c`, `y_c`, `z_c` (the normal,
    /// pointing from the obstacle to the link).
    pub frame: Rotation3<f64>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plane_frame_normal_is_the_seeds_u() {
        let (tx, ty) = (0.3f64, -0.7f64);
        let u = plane_frame(tx, ty) * Vector3::z();
        let seed = Vector3::new(ty.sin(), -tx.sin() * ty.cos(), tx.cos() * ty.cos());
        assert!((u - seed).norm() < 1e-15);
    }

    #[test]
    fn frame_from_normal_is_orthonormal_and_keeps_the_normal() {
        for n in [
            Vector3::new(0.0, 0.0, 1.0),
            Vector3::new(1.0, 2.0, -0.5),
            Vector3::new(-1.0, 0.0, 0.0),
        ] {
            let n = Unit::new_normalize(n);
            let f = frame_from_normal(&n);
            let m = f.matrix();
            assert!((m.transpose() * m - Matrix3::identity()).norm() < 1e-14);
            assert!((m.determinant() - 1.0).abs() < 1e-14);
            assert!((m.column(2) - n.into_inner()).norm() < 1e-15);
        }
    }
}
