//! The robot model: a serial chain of joints stored as zero-posture screws in the base frame
//! (the form of seed Table 1), links with their shapes, and forward kinematics by successive
//! screw displacements (seed Eq. 3–6).
//!
//! A [`Robot`] is built by [`crate::urdf::load`] (or [`crate::urdf::load_str`]). Joints and
//! links are addressed by [`JointId`] and [`LinkId`]; names are resolved once.

use std::path::PathBuf;

use nalgebra::{Matrix3xX, Matrix6xX, Point3, Unit, Vector3};
use thiserror::Error;

use crate::screw::{self, Pose, Screw};

/// Index of a moving joint in chain order (base to tip), the index into `q`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize, serde::Deserialize)]
#[serde(transparent)]
pub struct JointId(pub usize);

/// Index of a link of the model.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize, serde::Deserialize)]
#[serde(transparent)]
pub struct LinkId(pub usize);

/// What a moving joint does.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointKind {
    /// Rotation about the axis (URDF `revolute` or `continuous`); `q` in radians.
    Revolute,
    /// Translation along the axis; `q` in metres.
    Prismatic,
}

/// Position and velocity limits of a joint. Unbounded sides are infinite.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limits {
    /// Lowest position.
    pub lower: f64,
    /// Highest position.
    pub upper: f64,
    /// Largest speed, `|q̇|` (infinite when the URDF gives none or 0).
    pub velocity: f64,
    /// Largest effort (informational).
    pub effort: f64,
}

impl Limits {
    /// Limits that never bind.
    pub const UNBOUNDED: Limits = Limits {
        lower: f64::NEG_INFINITY,
        upper: f64::INFINITY,
        velocity: f64::INFINITY,
        effort: f64::INFINITY,
    };

    /// Whether `q` is within `[lower, upper]`.
    pub fn contains(&self, q: f64) -> bool {
        q >= self.lower && q <= self.upper
    }
}

/// A moving joint of the chain.
#[derive(Clone, Debug)]
pub struct Joint {
    /// URDF name.
    pub name: String,
    /// Revolute or prismatic.
    pub kind: JointKind,
    /// `true` for a URDF `continuous` joint (a revolute joint without position limits).
    pub continuous: bool,
    /// Unit axis direction in the base frame at the zero posture (`s_i` of Table 1).
    pub axis: Unit<Vector3<f64>>,
    /// A point on the axis in the base frame at the zero posture (`s_oi` of Table 1).
    pub point: Vector3<f64>,
    /// Normalised screw at the zero posture in the base frame (seed Eq. 2).
    pub screw: Screw,
    /// Position and velocity limits.
    pub limits: Limits,
    /// The link this joint moves relative to.
    pub parent: LinkId,
    /// The first link moved by this joint.
    pub child: LinkId,
}

/// Geometry of a collision or visual element, in the element's own frame.
#[derive(Clone, Debug, PartialEq)]
pub enum Geometry {
    /// Box with full side lengths.
    Box {
        /// Side lengths along x, y, z.
        size: Vector3<f64>,
    },
    /// Cylinder along the local z axis, centred at the origin.
    Cylinder {
        /// Radius.
        radius: f64,
        /// Length along z.
        length: f64,
    },
    /// Capsule along the local z axis (cylinder `length` plus two hemispheres).
    Capsule {
        /// Radius.
        radius: f64,
        /// Length of the cylindrical part along z.
        length: f64,
    },
    /// Sphere centred at the origin.
    Sphere {
        /// Radius.
        radius: f64,
    },
    /// Triangle mesh from a file.
    Mesh {
        /// The URI as written in the URDF.
        uri: String,
        /// The file it resolved to, if it was found.
        path: Option<PathBuf>,
        /// Scale along x, y, z.
        scale: Vector3<f64>,
    },
}

/// A collision or visual element of a link.
#[derive(Clone, Debug)]
pub struct Shape {
    /// Optional element name.
    pub name: Option<String>,
    /// Pose of the element in the link frame.
    pub origin: Pose,
    /// The geometry.
    pub geometry: Geometry,
}

/// A link of the model (URDF links joined by fixed joints stay separate links that share a
/// body: they move together).
#[derive(Clone, Debug)]
pub struct Link {
    /// URDF name.
    pub name: String,
    /// Number of moving joints between the base and this link: the link moves with joints
    /// `0..body`.
    pub body: usize,
    /// Pose of the link frame in the base frame at the zero posture.
    pub zero_pose: Pose,
    /// Collision elements.
    pub collisions: Vec<Shape>,
    /// Visual elements.
    pub visuals: Vec<Shape>,
}

/// Errors of kinematic queries.
#[derive(Debug, Error, PartialEq)]
pub enum KinematicsError {
    /// `q` (or `q̇`) has the wrong number of entries.
    #[error("{what} has {got} values but the chain has {expected} moving joints")]
    WrongLength {
        /// Which vector.
        what: &'static str,
        /// Moving joints in the chain.
        expected: usize,
        /// Entries given.
        got: usize,
    },
    /// An entry is NaN or infinite.
    #[error("{what}[{index}] (joint `{joint}`) is not finite: {value}")]
    NonFinite {
        /// Which vector.
        what: &'static str,
        /// Entry index.
        index: usize,
        /// Joint name.
        joint: String,
        /// The value.
        value: f64,
    },
    /// A name does not name a link of the model.
    #[error("no link named `{0}` in the model")]
    UnknownLink(String),
    /// A name does not name a moving joint of the chain.
    #[error("no moving joint named `{0}` in the chain")]
    UnknownJoint(String),
}

/// A serial robot: moving joints in chain order and the links they carry.
#[derive(Clone, Debug)]
pub struct Robot {
    /// Robot name from the URDF.
    pub name: String,
    /// Moving joints, base to tip.
    pub joints: Vec<Joint>,
    /// Links of the model (chain links and links fixed to them).
    pub links: Vec<Link>,
    /// The base link (its frame is the base frame).
    pub base: LinkId,
    /// The tip link (the end-effector).
    pub tip: LinkId,
    /// Non-fatal findings of the loader (missing visual meshes, ignored branches, …).
    pub warnings: Vec<String>,
}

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
}

impl Robot {
    /// Number of moving joints.
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// Id of the link named `name`.
    pub fn link_id(&self, name: &str) -> Result<LinkId, KinematicsError> {
        self.links
            .iter()
            .position(|l| l.name == name)
            .map(LinkId)
            .ok_or_else(|| KinematicsError::UnknownLink(name.to_string()))
    }

    /// Id of the moving joint named `name`.
    pub fn joint_id(&self, name: &str) -> Result<JointId, KinematicsError> {
        self.joints
            .iter()
            .position(|j| j.name == name)
            .map(JointId)
            .ok_or_else(|| KinematicsError::UnknownJoint(name.to_string()))
    }

    /// The link with id `id`.
    pub fn link(&self, id: LinkId) -> &Link {
        &self.links[id.0]
    }

    /// The joint with id `id`.
    pub fn joint(&self, id: JointId) -> &Joint {
        &self.joints[id.0]
    }

    /// Checks that `v` has one finite entry per moving joint.
    pub fn check_vector(&self, what: &'static str, v: &[f64]) -> Result<(), KinematicsError> {
        if v.len() != self.dof() {
            return Err(KinematicsError::WrongLength {
                what,
                expected: self.dof(),
                got: v.len(),
            });
        }
        match v.iter().position(|x| !x.is_finite()) {
            Some(index) => Err(KinematicsError::NonFinite {
                what,
                index,
                joint: self.joints[index].name.clone(),
                value: v[index],
            }),
            None => Ok(()),
        }
    }

    /// A workspace sized for this robot, at the zero posture.
    pub fn workspace(&self) -> Kinematics {
        let mut k = Kinematics {
            q: vec![0.0; self.dof()],
            prefix: vec![Pose::identity(); self.dof() + 1],
            screws: Matrix6xX::zeros(self.dof()),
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
        k.q.copy_from_slice(q);
        for (i, j) in self.joints.iter().enumerate() {
            let before = k.prefix[i];
            k.screws.set_column(i, &screw::transform_twist(&before, &j.screw));
            let d = match j.kind {
                JointKind::Revolute => screw::displacement(&j.axis, &j.point, q[i], 0.0),
                JointKind::Prismatic => screw::displacement(&j.axis, &j.point, 0.0, q[i]),
            };
            k.prefix[i + 1] = before * d;
        }
    }

    /// Forward kinematics into a new workspace.
    pub fn forward(&self, q: &[f64]) -> Result<Kinematics, KinematicsError> {
        let mut k = self.workspace();
        self.update(q, &mut k)?;
        Ok(k)
    }

    /// Pose of `link` in the base frame for the posture held in `k`.
    pub fn link_pose(&self, k: &Kinematics, link: LinkId) -> Pose {
        let l = &self.links[link.0];
        k.prefix[l.body] * l.zero_pose
    }

    /// Pose of the tip link in the base frame.
    pub fn tip_pose(&self, k: &Kinematics) -> Pose {
        self.link_pose(k, self.tip)
    }

    /// Base-frame position of the point `local` given in the frame of `link`.
    pub fn point_on_link(&self, k: &Kinematics, link: LinkId, local: &Vector3<f64>) -> Vector3<f64> {
        (self.link_pose(k, link) * Point3::from(*local)).coords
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

    /// Clamps `q` into the position limits, returning the ids of the joints that were clamped.
    pub fn clamp_to_limits(&self, q: &mut [f64]) -> Vec<JointId> {
        let mut hit = Vec::new();
        for (i, j) in self.joints.iter().enumerate() {
            let c = q[i].clamp(j.limits.lower, j.limits.upper);
            if c != q[i] {
                q[i] = c;
                hit.push(JointId(i));
            }
        }
        hit
    }
}
