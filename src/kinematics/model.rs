//! The robot model: a serial chain of joints stored as zero-posture screws in the base frame
//! (the form of seed Table 1), links with their shapes, and forward kinematics by successive
//! screw displacements (seed Eq. 3–6).
//!
//! A [`Robot`] is built by [`crate::io::urdf::load`] (or [`crate::io::urdf::load_str`]). Joints and
//! links are addressed by [`JointId`] and [`LinkId`]; names are resolved once. The model is
//! immutable; what depends on a posture lives in [`super::Kinematics`] (the data).

use std::path::PathBuf;

use nalgebra::{Unit, Vector3};
use thiserror::Error;

use crate::spatial::screw::{Pose, Screw};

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

/// How triangle meshes become collision shapes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MeshMode {
    /// The convex hull (robust signed distances; the default).
    #[default]
    ConvexHull,
    /// The triangle mesh itself (exact surface, distances to the surface).
    TriMesh,
}

fn unit_scale() -> Vector3<f64> {
    Vector3::repeat(1.0)
}

/// A solid in its own frame: the one shape type of URDF `<collision>`/`<visual>` elements and
/// of obstacles (in scenes: `{ type = "box", size = [x, y, z] }` and so on). Cylinders and
/// capsules lie along the local z axis.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum Geometry {
    /// The half-space `z ≤ 0`: a plane with normal +z toward free space (obstacles; URDF has
    /// no planes).
    Plane,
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
    /// Triangle mesh from a file (STL, OBJ or COLLADA).
    Mesh {
        /// The URI as written in the URDF (empty for a scene's mesh).
        #[serde(default, skip_deserializing)]
        uri: String,
        /// The file it resolved to, if it was found (in scenes: relative to the scene file).
        path: Option<PathBuf>,
        /// Scale along x, y, z.
        #[serde(default = "unit_scale")]
        scale: Vector3<f64>,
        /// Convex hull or triangle mesh; `None`: the robot's (or the default) mode.
        #[serde(default)]
        mode: Option<MeshMode>,
    },
    /// A point cloud, each point inflated by `radius` (obstacles; URDF has none): read from
    /// a PLY or `x y z` text file (in scenes: relative to the scene file), or given as points
    /// ([`crate::world::Obstacle::points`]), in the obstacle's frame.
    Points {
        /// The file it was read from; `None` for points given in code.
        #[serde(default)]
        path: Option<PathBuf>,
        /// The radius each point is inflated by (the sensor's noise and voxel size).
        radius: f64,
    },
}

impl Geometry {
    /// A mesh file at `path`, unit scale, the default mode.
    pub fn mesh(path: impl Into<PathBuf>) -> Self {
        let path = path.into();
        Geometry::Mesh {
            uri: path.display().to_string(),
            path: Some(path),
            scale: unit_scale(),
            mode: None,
        }
    }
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

    /// Clamps `q` into the position limits; `held[i]` says whether joint `i` was clamped.
    pub fn clamp_to_limits(&self, q: &mut [f64], held: &mut [bool]) {
        for ((j, qi), h) in self.joints.iter().zip(q.iter_mut()).zip(held.iter_mut()) {
            let c = qi.clamp(j.limits.lower, j.limits.upper);
            *h = c != *qi;
            *qi = c;
        }
    }
}
