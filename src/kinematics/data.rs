//! The data of the kinematics at one posture (as Pinocchio's `Data` beside its `Model`): link
//! poses by successive screw displacements (seed Eq. 3–6), the joint screws at the posture
//! (Eq. 5–6, the space Jacobian), point Jacobians and velocities. [`Robot::update`] overwrites
//! a [`Kinematics`] without allocating.

use nalgebra::{Matrix3xX, Matrix6xX, Point3, Rotation3, Translation3, Unit, Vector3};

use super::model::{JointKind, KinematicsError, LinkId, Robot};
use crate::spatial::screw::{self, Pose, Screw};

/// Link poses and joint screws at one posture (a reusable workspace: [`Robot::update`]
/// overwrites it without allocating).
#[derive(Clone, Debug)]
pub struct Kinematics {
    /// The posture these kinematics are at.
    pub q: Vec<f64>,
    /// `prefix[k]` = product of the displacements of joints `0..k` (`prefix[0]` = identity).
    pub prefix: Vec<Pose>,
    /// Joint screws at the posture in the base frame (seed Eq. 5–6), one column per joint:
    /// the space Jacobian.
    pub screws: Matrix6xX<f64>,
    /// The pose of every link in the base frame, `prefix[body] · zero_pose`, by [`LinkId`],
    /// kept with the FK in a workspace made by [`Robot::workspace_with_link_poses`] (empty
    /// otherwise: [`Robot::link_pose`] then multiplies on each call).
    pub links: Vec<Pose>,
    /// The tip link and its pose, kept with every FK (the task reads it several times per
    /// posture).
    tip: (LinkId, Pose),
}

/// `before · A(θ)` for a revolute joint with unit axis `s` through `s0` (Eq. 3–4). An axis
/// along a base axis `±e_k` (as Pinocchio's RX/RY/RZ joints) turns two columns of the
/// rotation and adds the displacement's translation `(I − R) s0` in their plane: 18 products
/// instead of the 63 of composing Rodrigues' matrix; other axes go through
/// [`screw::displacement`].
fn turned(before: &Pose, s: &Unit<Vector3<f64>>, s0: &Vector3<f64>, theta: f64) -> Pose {
    // One instance per base axis, so that the columns turned are known at compile time.
    match aligned(s) {
        Some((0, sign)) => turned_about::<1, 2>(before, sign, s0, theta),
        Some((1, sign)) => turned_about::<2, 0>(before, sign, s0, theta),
        Some((2, sign)) => turned_about::<0, 1>(before, sign, s0, theta),
        _ => before * screw::displacement(s, s0, theta, 0.0),
    }
}

/// [`turned`] about `sign · e_k`, with `A`, `B` the axes after `k` in cyclic order.
fn turned_about<const A: usize, const B: usize>(
    before: &Pose,
    sign: f64,
    s0: &Vector3<f64>,
    theta: f64,
) -> Pose {
    // libm's sincos (FreeBSD's kernels): one call for both, to 1 ulp, cheaper than glibc's.
    let (st, ct) = libm::sincos(theta);
    let st = sign * st;
    // R_k e_a = c e_a + s e_b, R_k e_b = −s e_a + c e_b.
    let r = before.rotation.matrix();
    let (ra, rb) = (r.column(A), r.column(B));
    let mut m = *r;
    m.set_column(A, &(ra * ct + rb * st));
    m.set_column(B, &(rb * ct - ra * st));
    // (I − R_k) s0 has no component along k.
    let vt = 1.0 - ct;
    let (pa, pb) = (s0[A], s0[B]);
    let (ua, ub) = (vt * pa + st * pb, vt * pb - st * pa);
    let t = before.translation.vector + ra * ua + rb * ub;
    Pose::from_parts(Translation3::from(t), Rotation3::from_matrix_unchecked(m))
}

/// `Some((k, ±1))` when the unit axis is exactly `±e_k`.
fn aligned(s: &Unit<Vector3<f64>>) -> Option<(usize, f64)> {
    let (x, y, z) = (s.x, s.y, s.z);
    match (x == 0.0, y == 0.0, z == 0.0) {
        (false, true, true) if x.abs() == 1.0 => Some((0, x)),
        (true, false, true) if y.abs() == 1.0 => Some((1, y)),
        (true, true, false) if z.abs() == 1.0 => Some((2, z)),
        _ => None,
    }
}

impl Robot {
    /// A workspace sized for this robot, at the zero posture.
    pub fn workspace(&self) -> Kinematics {
        self.new_workspace(0)
    }

    /// A workspace that also keeps every link's pose with the FK: for callers that ask for
    /// many link poses per posture (the controller: distances, chains, guards).
    pub fn workspace_with_link_poses(&self) -> Kinematics {
        self.new_workspace(self.links.len())
    }

    fn new_workspace(&self, link_poses: usize) -> Kinematics {
        let mut k = Kinematics {
            q: vec![0.0; self.dof()],
            prefix: vec![Pose::identity(); self.dof() + 1],
            screws: Matrix6xX::zeros(self.dof()),
            links: vec![Pose::identity(); link_poses],
            tip: (self.tip, Pose::identity()),
        };
        self.update_unchecked(&vec![0.0; self.dof()], &mut k);
        k
    }

    /// Forward kinematics at `q` into `k` (seed Eq. 3–6): the product of successive screw
    /// displacements `A_1(q_1) ⋯ A_k(q_k)` and the joint screws moved to the posture,
    /// `$_i(q) = Ad(A_1 ⋯ A_{i−1}) $_i(0)`.
    pub fn update(&self, q: &[f64], k: &mut Kinematics) -> Result<(), KinematicsError> {
        self.check_vector("q", q)?;
        self.update_unchecked(q, k);
        Ok(())
    }

    /// [`Robot::update`] without the length and finiteness check (the caller guarantees it).
    pub fn update_unchecked(&self, q: &[f64], k: &mut Kinematics) {
        self.update_from(q, k, 0);
    }

    /// [`Robot::update_unchecked`] for a posture that differs from the one in `k` only in
    /// joints `first..`: the link poses before joint `first` and its screws are kept.
    pub fn update_from(&self, q: &[f64], k: &mut Kinematics, first: usize) {
        k.q.copy_from_slice(q);
        for (i, j) in self.joints.iter().enumerate().skip(first) {
            let (done, next) = k.prefix.split_at_mut(i + 1);
            let before = &done[i];
            k.screws.set_column(i, &screw::transform_twist(before, &j.screw));
            next[0] = match j.kind {
                JointKind::Revolute => turned(before, &j.axis, &j.point, q[i]),
                // A pure translation along the axis (Eq. 3 with θ = 0): no rotation to compose.
                JointKind::Prismatic => Pose::from_parts(
                    (before.translation.vector + before.rotation * (j.axis.into_inner() * q[i])).into(),
                    before.rotation,
                ),
            };
        }
        // Links moved by a joint from `first` on; the others (first == 0 only after
        // `workspace`, which passes 0) keep their pose.
        // (Nothing to do in a workspace without link poses: `links` is empty.)
        for (pose, l) in k.links.iter_mut().zip(&self.links) {
            if l.body > first || first == 0 {
                *pose = k.prefix[l.body] * l.zero_pose;
            }
        }
        k.tip = (self.tip, self.link_pose_of(k, self.tip));
    }

    /// Forward kinematics into a new workspace.
    pub fn forward(&self, q: &[f64]) -> Result<Kinematics, KinematicsError> {
        let mut k = self.workspace();
        self.update(q, &mut k)?;
        Ok(k)
    }

    /// Pose of `link` in the base frame for the posture held in `k`.
    pub fn link_pose(&self, k: &Kinematics, link: LinkId) -> Pose {
        if k.tip.0 == link {
            return k.tip.1;
        }
        self.link_pose_of(k, link)
    }

    /// [`Robot::link_pose`] from the stored link poses or the joint prefix.
    fn link_pose_of(&self, k: &Kinematics, link: LinkId) -> Pose {
        match k.links.get(link.0) {
            Some(pose) => *pose,
            None => {
                let l = &self.links[link.0];
                k.prefix[l.body] * l.zero_pose
            }
        }
    }

    /// Pose of the tip link in the base frame.
    pub fn tip_pose(&self, k: &Kinematics) -> Pose {
        self.link_pose(k, self.tip)
    }

    /// Base-frame position of the point `local` given in the frame of `link`.
    pub fn point_on_link(&self, k: &Kinematics, link: LinkId, local: &Vector3<f64>) -> Vector3<f64> {
        let p = Point3::from(*local);
        match k.links.get(link.0) {
            Some(pose) => (pose * p).coords,
            // Two point transforms instead of composing the link's pose first.
            None => {
                let l = &self.links[link.0];
                (k.prefix[l.body] * (l.zero_pose * p)).coords
            }
        }
    }

    /// The point Jacobian of the point `p` (base frame) carried by `link`: column `i` is the
    /// velocity of `p` per unit rate of joint `i` (`v_i + ω_i × p`; zero for joints after
    /// the link). Writes into `out` (3 × dof).
    pub fn point_jacobian_into(
        &self,
        k: &Kinematics,
        link: LinkId,
        p: &Vector3<f64>,
        out: &mut Matrix3xX<f64>,
    ) {
        let body = self.links[link.0].body;
        out.fill(0.0);
        for i in 0..body {
            let s = k.screws.column(i).into_owned();
            out.set_column(i, &screw::point_velocity(&s, p));
        }
    }

    /// The point Jacobian of [`Robot::point_jacobian_into`] in a new matrix.
    pub fn point_jacobian(&self, k: &Kinematics, link: LinkId, p: &Vector3<f64>) -> Matrix3xX<f64> {
        let mut out = Matrix3xX::zeros(self.dof());
        self.point_jacobian_into(k, link, p, &mut out);
        out
    }

    /// Velocity of the point `local` (link frame) of `link` for joint rates `qdot`.
    pub fn point_velocity(
        &self,
        k: &Kinematics,
        link: LinkId,
        local: &Vector3<f64>,
        qdot: &[f64],
    ) -> Result<Vector3<f64>, KinematicsError> {
        self.check_vector("qdot", qdot)?;
        let p = self.point_on_link(k, link, local);
        let body = self.links[link.0].body;
        Ok((0..body).fold(Vector3::zeros(), |acc, i| {
            let s = k.screws.column(i).into_owned();
            acc + screw::point_velocity(&s, &p) * qdot[i]
        }))
    }

    /// Twist of the tip link, `Σ $_i(q) q̇_i` in `[ω; v]` base-frame form.
    pub fn tip_twist(&self, k: &Kinematics, qdot: &[f64]) -> Result<Screw, KinematicsError> {
        self.check_vector("qdot", qdot)?;
        let body = self.links[self.tip.0].body;
        Ok((0..body).fold(Screw::zeros(), |acc, i| acc + k.screws.column(i) * qdot[i]))
    }
}

#[cfg(test)]
mod tests {
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;
    use nalgebra::UnitQuaternion;

    /// The turn about an axis along `±e_k` is the general displacement composed with the pose
    /// before it, for every base axis and sign, over random poses, angles and axis points; a
    /// tilted axis takes the general path.
    #[test]
    fn an_aligned_axis_turns_as_the_general_displacement() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut uniform = |lo: f64, hi: f64| rng.random_range(lo..hi);
        let mut compared = 0;
        for _ in 0..200 {
            let rotation =
                UnitQuaternion::from_euler_angles(uniform(-3.0, 3.0), uniform(-1.5, 1.5), uniform(-3.0, 3.0));
            let before = Pose::from_parts(
                Translation3::new(uniform(-1.0, 1.0), uniform(-1.0, 1.0), uniform(-1.0, 1.0)),
                rotation.to_rotation_matrix(),
            );
            let s0 = Vector3::new(uniform(-1.0, 1.0), uniform(-1.0, 1.0), uniform(-1.0, 1.0));
            let theta = uniform(-7.0, 7.0);
            for k in 0..3 {
                for sign in [1.0, -1.0] {
                    let mut axis = Vector3::zeros();
                    axis[k] = sign;
                    let s = Unit::new_unchecked(axis);
                    assert_eq!(aligned(&s), Some((k, sign)));
                    let fast = turned(&before, &s, &s0, theta);
                    let general = before * screw::displacement(&s, &s0, theta, 0.0);
                    let rot = (fast.rotation.matrix() - general.rotation.matrix()).abs().max();
                    let tr = (fast.translation.vector - general.translation.vector).norm();
                    assert!(rot < 1e-14 && tr < 1e-14, "k {k} sign {sign}: {rot} {tr}");
                    compared += 1;
                }
            }
        }
        assert_eq!(compared, 1200);
        assert_eq!(aligned(&Unit::new_normalize(Vector3::new(1e-16, 1.0, 0.0))), None);
    }
}
