//! Screws, twists and wrenches (seed §2.1, Eq. 1–7).
//!
//! A twist or normalised screw is a [`Screw`] in `[ω; v]` order, with `v` the velocity of
//! the point of the body that coincides with the frame origin. A wrench `[f; τ]` acts on a
//! twist by `f·v + τ·ω` ([`reciprocal_product`]). Poses are [`Pose`]s (rotation matrix plus
//! translation), composed left to right from the base.

use nalgebra::{Isometry3, Matrix3, Matrix6, Rotation3, Translation3, Unit, Vector3, Vector6};

/// A twist, normalised screw or wrench coordinate vector, `[ω; v]` (twist) or `[f; τ]` (wrench).
pub type Screw = Vector6<f64>;

/// A rigid pose: rotation matrix and translation.
pub type Pose = nalgebra::IsometryMatrix3<f64>;

/// Angular part `ω` of a twist `[ω; v]`.
pub fn angular(s: &Screw) -> Vector3<f64> {
    s.fixed_rows::<3>(0).into_owned()
}

/// Linear part `v` of a twist `[ω; v]`.
pub fn linear(s: &Screw) -> Vector3<f64> {
    s.fixed_rows::<3>(3).into_owned()
}

/// Stacks `[a; b]` into a screw.
pub fn stack(a: &Vector3<f64>, b: &Vector3<f64>) -> Screw {
    Screw::new(a.x, a.y, a.z, b.x, b.y, b.z)
}

/// Normalised screw of a revolute pair about the unit axis `s` through the point `s0`:
/// `[s; s0 × s]` (seed Eq. 2, left).
pub fn revolute(s: &Unit<Vector3<f64>>, s0: &Vector3<f64>) -> Screw {
    stack(s, &s0.cross(s))
}

/// Normalised screw of a prismatic pair along the unit axis `s`: `[0; s]` (seed Eq. 2, right).
pub fn prismatic(s: &Unit<Vector3<f64>>) -> Screw {
    stack(&Vector3::zeros(), s)
}

/// The successive screw displacement (seed Eq. 3–4): rotation `theta` about the unit axis
/// `s` through `s0`, then translation `t` along `s`.
///
/// The rotation block is Rodrigues' formula written out as in Eq. 4; the translation is
/// `t s + (I − R) s0` (Eq. 3). The seed prints `a21 = s_y s_x (1 − c_θ) − s_z s_θ`; the sign
/// of the `s_z s_θ` term must be `+` for a rotation (a21 is the transpose partner of a12),
/// which is what is implemented here.
pub fn displacement(s: &Unit<Vector3<f64>>, s0: &Vector3<f64>, theta: f64, t: f64) -> Pose {
    // libm's sincos (FreeBSD's kernels): one call for both, to 1 ulp, cheaper than glibc's.
    let (st, ct) = libm::sincos(theta);
    let vt = 1.0 - ct;
    let (sx, sy, sz) = (s.x, s.y, s.z);
    #[rustfmt::skip]
    let r = Matrix3::new(
        (sx * sx - 1.0) * vt + 1.0, sx * sy * vt - sz * st,     sx * sz * vt + sy * st,
        sy * sx * vt + sz * st,     (sy * sy - 1.0) * vt + 1.0, sy * sz * vt - sx * st,
        sz * sx * vt - sy * st,     sz * sy * vt + sx * st,     (sz * sz - 1.0) * vt + 1.0,
    );
    let p = s.into_inner() * t + (Matrix3::identity() - r) * s0;
    Pose::from_parts(Translation3::from(p), Rotation3::from_matrix_unchecked(r))
}

/// The displacement of a joint with normalised screw `screw` moved by `q` (radians for a
/// revolute pair `[s; s0 × s]`, metres for a prismatic pair `[0; s]`): [`displacement`]
/// (Eq. 3) with the axis point `s0 = s × v` closest to the origin. Screws of other pitches
/// go through the general [`exp`].
pub fn joint_displacement(screw: &Screw, q: f64) -> Pose {
    let w = angular(screw);
    let v = linear(screw);
    if (w.norm() - 1.0).abs() < 1e-9 && w.dot(&v).abs() < 1e-9 {
        let s = Unit::new_unchecked(w);
        displacement(&s, &w.cross(&v), q, 0.0)
    } else if w.norm() < 1e-12 && (v.norm() - 1.0).abs() < 1e-9 {
        displacement(&Unit::new_unchecked(v), &Vector3::zeros(), 0.0, q)
    } else {
        exp(&(screw * q))
    }
}

/// Skew-symmetric matrix `[a]×` with `[a]× b = a × b`.
pub fn skew(a: &Vector3<f64>) -> Matrix3<f64> {
    a.cross_matrix()
}

/// The screw transformation of seed Eq. 7, `[[R, 0], [W R, R]]` with `W = [p]×`: moves a
/// twist `[ω; v]` given in the frame of `pose` to the frame `pose` is expressed in (the
/// adjoint of the pose).
pub fn adjoint(pose: &Pose) -> Matrix6<f64> {
    let r = pose.rotation.matrix();
    let wr = skew(&pose.translation.vector) * r;
    let mut m = Matrix6::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(r);
    m.fixed_view_mut::<3, 3>(3, 3).copy_from(r);
    m.fixed_view_mut::<3, 3>(3, 0).copy_from(&wr);
    m
}

/// Applies [`adjoint`] without forming the 6×6 matrix: `ω' = R ω`, `v' = R v + p × R ω`.
pub fn transform_twist(pose: &Pose, s: &Screw) -> Screw {
    let w = pose.rotation * angular(s);
    let v = pose.rotation * linear(s) + pose.translation.vector.cross(&w);
    stack(&w, &v)
}

/// Moves a wrench `[f; τ]` (moment `τ` about the frame origin) given in the frame of `pose`
/// to the frame `pose` is expressed in: `f' = R f`, `τ' = R τ + p × R f`.
pub fn transform_wrench(pose: &Pose, w: &Screw) -> Screw {
    let f = pose.rotation * angular(w);
    let tau = pose.rotation * linear(w) + pose.translation.vector.cross(&f);
    stack(&f, &tau)
}

/// Reciprocal product of the wrench `[f; τ]` and the twist `[ω; v]`: `f·v + τ·ω`, the power
/// of the wrench on the twist. Zero means the two screws are reciprocal.
pub fn reciprocal_product(wrench: &Screw, twist: &Screw) -> f64 {
    angular(wrench).dot(&linear(twist)) + linear(wrench).dot(&angular(twist))
}

/// Velocity of the point `p` (base coordinates) of a body moving with twist `[ω; v]`.
pub fn point_velocity(twist: &Screw, p: &Vector3<f64>) -> Vector3<f64> {
    linear(twist) + angular(twist).cross(p)
}

/// Exponential map of se(3): the pose reached after moving for unit time with the twist
/// `[ω; v]` (spatial form: `v` is the velocity of the point at the origin).
pub fn exp(xi: &Screw) -> Pose {
    let w = angular(xi);
    let v = linear(xi);
    let theta = w.norm();
    if theta < 1e-12 {
        // Pure translation (plus a second-order correction for tiny rotations).
        let r = Rotation3::from_scaled_axis(w);
        let p = v + 0.5 * w.cross(&v);
        return Pose::from_parts(Translation3::from(p), r);
    }
    let axis = Unit::new_unchecked(w / theta);
    let r = Rotation3::from_axis_angle(&axis, theta);
    let wn = axis.into_inner();
    let vn = v / theta;
    // Pitch h and a point on the axis: v = s0 × s + h s.
    let h = wn.dot(&vn);
    let s0 = wn.cross(&vn);
    let p = (Matrix3::identity() - r.matrix()) * s0 + wn * (h * theta);
    Pose::from_parts(Translation3::from(p), r)
}

/// Logarithm of SE(3), the inverse of [`exp`]: the twist `[ω; v]` with `|ω| ≤ π` that moves
/// the identity to `pose` in unit time.
pub fn log(pose: &Pose) -> Screw {
    let w = log_rotation(&pose.rotation);
    let p = pose.translation.vector;
    let theta = w.norm();
    if theta < 1e-12 {
        return stack(&w, &(p - 0.5 * w.cross(&p)));
    }
    // Inverse of the left Jacobian V of SO(3): p = V v.
    let wx = skew(&w);
    let half = 0.5 * theta;
    let coef = (1.0 - half * half.cos() / half.sin()) / (theta * theta);
    let vinv = Matrix3::identity() - 0.5 * wx + coef * wx * wx;
    stack(&w, &(vinv * p))
}

/// Rotation vector (axis × angle, angle in `[0, π]`) of a rotation matrix, robust near π.
pub fn log_rotation(r: &Rotation3<f64>) -> Vector3<f64> {
    let m = r.matrix();
    let cos = ((m.trace() - 1.0) * 0.5).clamp(-1.0, 1.0);
    let vee = Vector3::new(
        m[(2, 1)] - m[(1, 2)],
        m[(0, 2)] - m[(2, 0)],
        m[(1, 0)] - m[(0, 1)],
    );
    // θ < √(2 · 4.9e-13) < 1e-6 above this cosine: the small-angle branch below, without
    // the arccosine (a tracked task's error is there at every step).
    if cos > 1.0 - 4.9e-13 {
        return 0.5 * vee;
    }
    let theta = cos.acos();
    if theta < 1e-6 {
        return 0.5 * vee;
    }
    if std::f64::consts::PI - theta > 1e-6 {
        return vee * (theta / (2.0 * theta.sin()));
    }
    // Near π: the axis from the symmetric part, R + I = 2 a aᵀ (for θ = π).
    let b = (m + Matrix3::identity()) * 0.5;
    let (i, _) = (0..3)
        .map(|i| (i, b[(i, i)]))
        .fold((0, f64::MIN), |acc, x| if x.1 > acc.1 { x } else { acc });
    let mut a = b.column(i).into_owned();
    a /= a.norm();
    if a.dot(&vee) < 0.0 {
        a = -a;
    }
    a * theta
}

/// Pose error of `current` with respect to `desired`, as the twist that feedback should
/// command: `[log(R_d Rᵀ); p_d − p]`, i.e. angular error in the base frame and the position
/// error of the frame origin. This is the error in the same coordinates as the task virtual
/// chain's primary rates (seed Eq. 23): the rotation part is the angular velocity about the
/// base axes, the translation part the velocity of the end-effector point.
pub fn pose_error(current: &Pose, desired: &Pose) -> Screw {
    let dr = desired.rotation * current.rotation.inverse();
    let w = log_rotation(&dr);
    let dp = desired.translation.vector - current.translation.vector;
    stack(&w, &dp)
}

/// Converts a pose to a quaternion isometry (for interpolation).
pub fn to_isometry(pose: &Pose) -> Isometry3<f64> {
    Isometry3::from_parts(
        pose.translation,
        nalgebra::UnitQuaternion::from_rotation_matrix(&pose.rotation),
    )
}

/// Converts a quaternion isometry back to a [`Pose`].
pub fn from_isometry(iso: &Isometry3<f64>) -> Pose {
    Pose::from_parts(iso.translation, iso.rotation.to_rotation_matrix())
}

/// Pose from URDF's `xyz` and `rpy` (fixed-axis roll about x, then pitch about y, then yaw
/// about z: `R = Rz(yaw) Ry(pitch) Rx(roll)`).
pub fn pose_from_xyz_rpy(xyz: [f64; 3], rpy: [f64; 3]) -> Pose {
    Pose::from_parts(
        Translation3::new(xyz[0], xyz[1], xyz[2]),
        Rotation3::from_euler_angles(rpy[0], rpy[1], rpy[2]),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The logarithm of small rotations, across the cosine test that skips the arccosine
    /// (θ ≈ 1e-6) and the small-angle branch: the rotation vector back, to its round-off.
    #[test]
    fn small_rotations_log_to_their_rotation_vector() {
        let axis = Vector3::new(0.3, -0.5, 0.8).normalize();
        for e in 0..60 {
            let theta = 1e-9 * 10f64.powf(e as f64 / 10.0);
            let w = axis * theta;
            let back = log_rotation(&Rotation3::from_scaled_axis(w));
            // The small-angle branch's error is O(θ³); the cosine's round-off O(ε/θ).
            let tolerance = theta * theta * theta + 1e-16;
            assert!((back - w).norm() <= tolerance, "θ = {theta}: {back:?} vs {w:?}");
        }
    }

    #[test]
    fn eq4_matches_rodrigues() {
        let s = Unit::new_normalize(Vector3::new(0.3, -0.5, 0.8));
        let s0 = Vector3::new(0.2, 0.1, -0.4);
        let a = displacement(&s, &s0, 0.7, 0.0);
        let r = Rotation3::from_axis_angle(&s, 0.7);
        assert!((a.rotation.matrix() - r.matrix()).norm() < 1e-14);
        // The point s0 on the axis is fixed by a pure rotation.
        assert!((a * nalgebra::Point3::from(s0) - nalgebra::Point3::from(s0)).norm() < 1e-14);
    }

    #[test]
    fn reciprocal_of_force_along_prismatic_axis_is_one() {
        let n = Vector3::z_axis();
        let p = Vector3::new(1.0, 2.0, 3.0);
        let w = stack(&n, &p.cross(&n));
        assert!((reciprocal_product(&w, &prismatic(&n)) - 1.0).abs() < 1e-15);
        assert!(reciprocal_product(&w, &revolute(&n, &p)).abs() < 1e-15);
    }

    #[test]
    fn log_near_pi_is_finite_and_inverts() {
        let axis = Unit::new_normalize(Vector3::new(1.0, 1.0, 0.0));
        let pose = Pose::from_parts(
            Translation3::new(0.1, 0.2, 0.3),
            Rotation3::from_axis_angle(&axis, std::f64::consts::PI - 1e-9),
        );
        let back = exp(&log(&pose));
        assert!((back.to_homogeneous() - pose.to_homogeneous()).norm() < 1e-8);
    }
}
