//! parry3d-f64 shapes: link colliders from URDF `<collision>` elements and obstacles, both
//! from the one [`Geometry`] type through [`parry_shape`], with the pose conversions to
//! parry ([`to_parry`], [`from_parry`]) and mesh loading (STL, OBJ, COLLADA).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use nalgebra::{UnitQuaternion, Vector3};
use parry3d_f64::bounding_volume::Aabb;
use parry3d_f64::math::{Pose as PPose, Vector as PVec};
use parry3d_f64::shape::SharedShape;
use thiserror::Error;

use super::cloud::{Cloud, Xyz};
use super::cloud_file::read_points;
use super::hull::HullIndex;
pub use crate::kinematics::{Geometry, MeshMode};
use crate::kinematics::{LinkId, Robot};
use crate::spatial::screw::{Pose, Screw};

/// Geometry failures, each naming the element.
#[derive(Debug, Error)]
pub enum GeometryError {
    /// A collision mesh could not be found.
    #[error("link `{link}`: collision mesh `{uri}` was not found")]
    MissingMesh {
        /// Link (or obstacle) name.
        link: String,
        /// The URI.
        uri: String,
    },
    /// A mesh file could not be read or parsed.
    #[error("mesh `{path}`: {reason}")]
    BadMesh {
        /// File.
        path: PathBuf,
        /// What went wrong.
        reason: String,
    },
    /// A size that is not positive and finite.
    #[error("obstacle `{obstacle}`: {what} must be positive and finite, got {value}")]
    BadSize {
        /// Obstacle name.
        obstacle: String,
        /// Which size.
        what: &'static str,
        /// The value.
        value: f64,
    },
    /// A point cloud with no points.
    #[error("obstacle `{obstacle}`: the point cloud is empty")]
    EmptyCloud {
        /// Obstacle name.
        obstacle: String,
    },
    /// A cloud point with a coordinate that is not finite.
    #[error("obstacle `{obstacle}`: point {index} is not finite: {point:?}")]
    BadPoint {
        /// Obstacle name.
        obstacle: String,
        /// The point's index in what was given.
        index: usize,
        /// Its coordinates.
        point: [f64; 3],
    },
    /// More points than the cloud was built to hold.
    #[error("obstacle `{obstacle}`: {count} points exceed the cloud's capacity of {capacity}")]
    OverCapacity {
        /// Obstacle name.
        obstacle: String,
        /// Points given.
        count: usize,
        /// The capacity fixed at construction.
        capacity: usize,
    },
    /// A cloud capacity of 0 or beyond `cloud::MAX_POINTS`.
    #[error("obstacle `{obstacle}`: a cloud capacity must be 1 to 2^31 points, got {capacity}")]
    BadCapacity {
        /// Obstacle name.
        obstacle: String,
        /// The capacity asked for.
        capacity: usize,
    },
    /// Points given to an obstacle that is not a point cloud.
    #[error("obstacle `{obstacle}` is not a point cloud: it takes no points")]
    NotACloud {
        /// Obstacle name.
        obstacle: String,
    },
    /// An obstacle brought up to one of another shape ([`Obstacle::sync_from`]).
    #[error("obstacle `{obstacle}` cannot take the place of `{other}`: another shape")]
    OtherShape {
        /// Obstacle name.
        obstacle: String,
        /// The other obstacle's name.
        other: String,
    },
    /// A point-cloud file could not be read or parsed.
    #[error("point cloud `{path}`: {reason}")]
    BadCloudFile {
        /// File.
        path: PathBuf,
        /// What went wrong, with the line or element.
        reason: String,
    },
    /// parry has no distance query for this pair of shapes.
    #[error("no distance query between link `{link}` and obstacle `{obstacle}` (unsupported shape pair)")]
    Unsupported {
        /// Link name.
        link: String,
        /// Obstacle name.
        obstacle: String,
    },
}

/// Converts a pose to parry's.
pub fn to_parry(p: &Pose) -> PPose {
    let q = UnitQuaternion::from_rotation_matrix(&p.rotation);
    let t = p.translation.vector;
    PPose::from_parts(
        to_parry_vector(&t),
        parry3d_f64::math::Rotation::from_xyzw(q.i, q.j, q.k, q.w),
    )
}

/// Converts a vector to parry's.
pub fn to_parry_vector(v: &Vector3<f64>) -> PVec {
    PVec::new(v.x, v.y, v.z)
}

/// Converts a parry vector to nalgebra.
pub fn from_parry(v: PVec) -> Vector3<f64> {
    Vector3::new(v.x, v.y, v.z)
}

/// A file's extension, lower case (empty when it has none): what its format is read by.
pub(crate) fn extension(path: &Path) -> String {
    path.extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase()
}

/// A triangle mesh: vertices (scaled, in the file's frame) and triangles.
pub type TriangleMesh = (Vec<[f64; 3]>, Vec<[u32; 3]>);

/// Loads an STL, OBJ or COLLADA (`.dae`) file as vertices and triangles, scaled, with
/// mesh-loader (every mesh of the file merged into one).
pub fn load_mesh(path: &Path, scale: &Vector3<f64>) -> Result<TriangleMesh, GeometryError> {
    let bad = |reason: String| GeometryError::BadMesh {
        path: path.to_path_buf(),
        reason,
    };
    let ext = extension(path);
    if !["stl", "obj", "dae"].contains(&ext.as_str()) {
        return Err(bad(format!(
            "unsupported mesh format `{ext}` (STL, OBJ and COLLADA .dae are supported)"
        )));
    }
    let scene = mesh_loader::Loader::default()
        .merge_meshes(true)
        .load(path)
        .map_err(|e| bad(e.to_string()))?;
    let (mut raw, mut idx): (Vec<[f64; 3]>, Vec<[u32; 3]>) = (Vec::new(), Vec::new());
    for m in &scene.meshes {
        let base = raw.len() as u32;
        raw.extend(m.vertices.iter().map(|v| [v[0] as f64, v[1] as f64, v[2] as f64]));
        idx.extend(m.faces.iter().map(|f| [base + f[0], base + f[1], base + f[2]]));
    }
    if raw.is_empty() || idx.is_empty() {
        return Err(bad("the mesh has no triangles".into()));
    }
    if let Some(bad_index) = idx.iter().flatten().find(|&&i| i as usize >= raw.len()) {
        return Err(bad(format!("triangle index {bad_index} is out of range")));
    }
    let verts = raw
        .iter()
        .map(|v| [v[0] * scale.x, v[1] * scale.y, v[2] * scale.z])
        .collect();
    Ok((verts, idx))
}

fn mesh_shape(path: &Path, scale: &Vector3<f64>, mode: MeshMode) -> Result<SharedShape, GeometryError> {
    let (raw, idx) = load_mesh(path, scale)?;
    let verts: Vec<PVec> = raw.iter().map(|v| PVec::new(v[0], v[1], v[2])).collect();
    let bad = |reason: &str| GeometryError::BadMesh {
        path: path.to_path_buf(),
        reason: reason.to_string(),
    };
    match mode {
        MeshMode::ConvexHull => SharedShape::convex_hull(&verts).ok_or_else(|| bad("degenerate convex hull")),
        MeshMode::TriMesh => SharedShape::trimesh(verts, idx).map_err(|e| bad(&e.to_string())),
    }
}

/// The parry shape of a geometry and the extra local pose it needs (parry's cylinders lie
/// along y, ours along z). `owner` names the link or obstacle in errors; `mode` applies to
/// meshes that do not set their own. Sizes must be positive and finite.
pub fn parry_shape(owner: &str, g: &Geometry, mode: MeshMode) -> Result<(SharedShape, Pose), GeometryError> {
    let positive = |what: &'static str, value: f64| {
        if value.is_finite() && value > 0.0 {
            Ok(value)
        } else {
            Err(GeometryError::BadSize {
                obstacle: owner.to_string(),
                what,
                value,
            })
        }
    };
    let z_to_y = Pose::from_parts(
        nalgebra::Translation3::identity(),
        nalgebra::Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2),
    );
    Ok(match g {
        Geometry::Plane => (SharedShape::halfspace(PVec::Z), Pose::identity()),
        Geometry::Box { size } => (
            SharedShape::cuboid(
                positive("box size x", size.x)? / 2.0,
                positive("box size y", size.y)? / 2.0,
                positive("box size z", size.z)? / 2.0,
            ),
            Pose::identity(),
        ),
        Geometry::Cylinder { radius, length } => (
            SharedShape::cylinder(positive("length", *length)? / 2.0, positive("radius", *radius)?),
            z_to_y,
        ),
        Geometry::Capsule { radius, length } => (
            SharedShape::capsule_z(positive("length", *length)? / 2.0, positive("radius", *radius)?),
            Pose::identity(),
        ),
        Geometry::Sphere { radius } => (SharedShape::ball(positive("radius", *radius)?), Pose::identity()),
        Geometry::Mesh {
            uri,
            path,
            scale,
            mode: own,
        } => {
            let path = path.as_ref().ok_or_else(|| GeometryError::MissingMesh {
                link: owner.to_string(),
                uri: uri.clone(),
            })?;
            for (i, s) in scale.iter().enumerate() {
                positive(["scale x", "scale y", "scale z"][i], *s)?;
            }
            (mesh_shape(path, scale, own.unwrap_or(mode))?, Pose::identity())
        }
        // One inflated point at the origin: a cloud's queries go through its `Cloud`.
        Geometry::Points { radius, .. } => (
            SharedShape::ball(positive("point radius", *radius)?),
            Pose::identity(),
        ),
    })
}

/// One collision shape of a link.
#[derive(Clone)]
pub struct Collider {
    /// The link carrying it.
    pub link: LinkId,
    /// Pose of the shape in the link frame.
    pub local: Pose,
    pub(crate) shape: SharedShape,
    /// The shape's bounding box in its own frame, computed once (a hull's from every vertex).
    pub(crate) local_aabb: Aabb,
    /// A convex hull's edge graph, for support points by climbing (`hull`).
    pub(crate) hull: Option<Arc<HullIndex>>,
    /// A ball holding the shape (centre in the shape's frame, radius), for the cheap lower
    /// bound of a far pair's distance.
    pub(crate) sphere: (PVec, f64),
    /// A capsule holding it (segment ends in the shape's frame, radius): a hull's along its
    /// vertices' principal axis, a primitive's along its own axis; much tighter than the ball
    /// for a long link, a ball's itself.
    pub(crate) capsule: Option<(PVec, PVec, f64)>,
}

impl Collider {
    /// The capsule holding the shape (segment ends in the shape's frame, radius): its fitted
    /// capsule, else the holding ball as a capsule of no length.
    pub(crate) fn holding(&self) -> (PVec, PVec, f64) {
        self.capsule
            .unwrap_or((self.sphere.0, self.sphere.0, self.sphere.1))
    }

    /// The collider of `link` with `shape` at `local` in the link frame.
    pub(crate) fn new(link: LinkId, local: Pose, shape: SharedShape) -> Self {
        let local_aabb = shape.compute_local_aabb();
        let centre = local_aabb.center();
        let polyhedron = shape.as_convex_polyhedron();
        let hull = polyhedron.and_then(HullIndex::new).map(Arc::new);
        let radius = match polyhedron {
            // The farthest vertex: tighter than the box's corner.
            Some(h) => h
                .points()
                .iter()
                .map(|p| (*p - centre).length())
                .fold(0.0, f64::max),
            None => local_aabb.half_extents().length(),
        };
        let capsule = match polyhedron {
            Some(h) => holding_capsule(h.points()),
            None => primitive_capsule(&shape),
        };
        Collider {
            link,
            local,
            shape,
            local_aabb,
            hull,
            sphere: (centre, radius),
            capsule,
        }
    }

    /// The shape's bounding box in the frame `frame` is given in (the shape's pose there):
    /// parry's `Aabb::transform_by`, from the pose's rotation matrix instead of a quaternion
    /// (a mesh robot's tick placed a box per collider; the conversion was most of it).
    pub(crate) fn placed_aabb(&self, frame: &Pose) -> Aabb {
        let (r, t) = (&frame.rotation, &frame.translation.vector);
        let centre = r * from_parry(self.local_aabb.center()) + t;
        let half = r.matrix().abs() * from_parry(self.local_aabb.half_extents());
        Aabb::new(
            to_parry_vector(&(centre - half)),
            to_parry_vector(&(centre + half)),
        )
    }

    /// The radius of a ball about the link frame's origin that holds the shape.
    pub fn reach(&self) -> f64 {
        let aabb = self.local_aabb;
        let corner = aabb.mins.abs().max(aabb.maxs.abs());
        from_parry(corner).norm() + self.local.translation.vector.norm()
    }
}

/// A capsule holding `points`: its segment along their principal axis (the covariance's
/// largest eigenvector) through their mean, from the smallest to the largest projection, its
/// radius the largest distance of a point from that segment.
fn holding_capsule(points: &[PVec]) -> Option<(PVec, PVec, f64)> {
    let n = points.len() as f64;
    let mean = points.iter().fold(PVec::ZERO, |a, p| a + *p) / n.max(1.0);
    let mut cov = nalgebra::Matrix3::<f64>::zeros();
    for p in points {
        let d = from_parry(*p - mean);
        cov += d * d.transpose();
    }
    let eigen = cov.symmetric_eigen();
    let axis = eigen.eigenvectors.column(eigen.eigenvalues.imax()).into_owned();
    let axis = to_parry_vector(&axis.try_normalize(1e-12)?);
    let (lo, hi) = points
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
            let t = (*p - mean).dot(axis);
            (lo.min(t), hi.max(t))
        });
    let (a, b) = (mean + axis * lo, mean + axis * hi);
    let radius = points
        .iter()
        .map(|p| segment_distance(*p, a, b))
        .fold(0.0, f64::max);
    radius.is_finite().then_some((a, b, radius))
}

/// The capsule holding a ball or a capsule (itself), a cylinder (its axis, its radius) or a box (its
/// longest axis, the half diagonal of its cross-section); `None` for other shapes.
fn primitive_capsule(shape: &SharedShape) -> Option<(PVec, PVec, f64)> {
    if let Some(b) = shape.as_ball() {
        return Some((PVec::ZERO, PVec::ZERO, b.radius));
    }
    if let Some(c) = shape.as_capsule() {
        return Some((c.segment.a, c.segment.b, c.radius));
    }
    if let Some(c) = shape.as_cylinder() {
        return Some((PVec::Y * -c.half_height, PVec::Y * c.half_height, c.radius));
    }
    let e = shape.as_cuboid()?.half_extents;
    let axis = e.max_position();
    let mut end = PVec::ZERO;
    end[axis] = e[axis];
    let across = (e.length_squared() - e[axis] * e[axis]).sqrt();
    Some((-end, end, across))
}

/// The distance from `p` to the segment `[a, b]`.
pub(crate) fn segment_distance(p: PVec, a: PVec, b: PVec) -> f64 {
    (p - segment_point(p, a, b)).length()
}

/// The point of the segment `[a, b]` nearest `p`.
pub(crate) fn segment_point(p: PVec, a: PVec, b: PVec) -> PVec {
    let ab = b - a;
    let len2 = ab.length_squared();
    let t = if len2 > 0.0 {
        ((p - a).dot(ab) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    a + ab * t
}

impl std::fmt::Debug for Collider {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Collider")
            .field("link", &self.link)
            .field("local", &self.local)
            .field("shape", &self.shape.shape_type())
            .finish()
    }
}

/// The colliders of a robot, grouped by link.
#[derive(Clone, Debug)]
pub struct RobotGeometry {
    /// All colliders.
    pub colliders: Vec<Collider>,
}

impl RobotGeometry {
    /// Builds parry shapes for every `<collision>` element of every link. A collision mesh
    /// that was not found is an error here, where the geometry is needed.
    pub fn new(robot: &Robot, mode: MeshMode) -> Result<Self, GeometryError> {
        let mut colliders = Vec::new();
        for (i, l) in robot.links.iter().enumerate() {
            for c in &l.collisions {
                let (shape, fix) = parry_shape(&l.name, &c.geometry, mode)?;
                colliders.push(Collider::new(LinkId(i), c.origin * fix, shape));
            }
        }
        Ok(RobotGeometry { colliders })
    }

    /// Links that have at least one collider, in link order.
    pub fn links(&self) -> Vec<LinkId> {
        let mut v: Vec<LinkId> = self.colliders.iter().map(|c| c.link).collect();
        v.dedup();
        v
    }
}

/// An obstacle: a named parry shape at a pose (updated as it moves).
#[derive(Clone)]
pub struct Obstacle {
    /// Name.
    pub name: String,
    /// Its shape.
    pub kind: Geometry,
    /// Current pose in the base frame.
    pub pose: Pose,
    /// Current twist `[ω; v]` in the base frame (`v` the velocity of the point at the base
    /// origin, as for joint screws); zero for a fixed obstacle. See [`Obstacle::set_velocity`].
    pub twist: Screw,
    pub(crate) shape: SharedShape,
    /// parry's frame of the shape in the obstacle frame (cylinders turned from z to y).
    fix: Pose,
    /// A number of its own per shape built and per cloud update (clones share it), so that
    /// caches keyed by an obstacle's place in a slice can tell another obstacle put there.
    pub(crate) shape_id: u64,
    /// A point cloud's points and index (`Geometry::Points`).
    cloud: Option<Box<Cloud>>,
}

/// The next [`Obstacle::shape_id`].
static NEXT_SHAPE_ID: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);

fn next_shape_id() -> u64 {
    NEXT_SHAPE_ID.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
}

impl std::fmt::Debug for Obstacle {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Obstacle")
            .field("name", &self.name)
            .field("kind", &self.kind)
            .field("pose", &self.pose)
            .field("twist", &self.twist)
            .finish()
    }
}

impl Obstacle {
    /// Builds the obstacle; mesh and point-cloud paths are taken as given (resolve them
    /// before). A `Geometry::Points` reads its file (PLY or `x y z` text), its capacity the
    /// file's points; without a path it is refused as empty (see [`Obstacle::points`]).
    pub fn new(name: impl Into<String>, kind: Geometry, pose: Pose) -> Result<Self, GeometryError> {
        let name = name.into();
        let cloud = match &kind {
            Geometry::Points { path, radius } => {
                let Some(path) = path else {
                    return Err(GeometryError::EmptyCloud { obstacle: name });
                };
                let points = read_points(path)?;
                Some(Cloud::new(&name, &points, *radius, points.len())?)
            }
            _ => None,
        };
        Self::assemble(name, kind, pose, cloud)
    }

    /// The obstacle of `kind` (with its cloud, for points) at `pose`, not moving.
    fn assemble(
        name: String,
        kind: Geometry,
        pose: Pose,
        cloud: Option<Cloud>,
    ) -> Result<Self, GeometryError> {
        let (shape, fix) = parry_shape(&name, &kind, MeshMode::default())?;
        Ok(Obstacle {
            name,
            kind,
            pose,
            twist: Screw::zeros(),
            shape,
            fix,
            shape_id: next_shape_id(),
            cloud: cloud.map(Box::new),
        })
    }

    /// A point-cloud obstacle: `points` in its frame (at `pose`), each inflated by `radius`,
    /// with room for as many points as given (see [`Obstacle::points_with_capacity`]).
    pub fn points(
        name: impl Into<String>,
        points: &[impl Xyz],
        radius: f64,
        pose: Pose,
    ) -> Result<Self, GeometryError> {
        Self::points_with_capacity(name, points, radius, points.len(), pose)
    }

    /// A point-cloud obstacle whose points [`Obstacle::set_points`] can replace, up to
    /// `capacity` of them, without allocating. Refuses by name an empty cloud, a coordinate
    /// that is not finite, more points than `capacity`, and a radius that is not positive.
    pub fn points_with_capacity(
        name: impl Into<String>,
        points: &[impl Xyz],
        radius: f64,
        capacity: usize,
        pose: Pose,
    ) -> Result<Self, GeometryError> {
        let name = name.into();
        let cloud = Cloud::new(&name, points, radius, capacity)?;
        Self::assemble(name, Geometry::Points { path: None, radius }, pose, Some(cloud))
    }

    /// Replaces a point cloud's points (its frame; `Point3<f64>` or `[x, y, z]` rows, as a
    /// sensor or numpy gives them) and rebuilds its index, allocating nothing within the
    /// capacity. Refuses by name, leaving the cloud as it was: an obstacle that is not a
    /// cloud, an empty slice, more points than the capacity, a coordinate that is not finite.
    pub fn set_points(&mut self, points: &[impl Xyz]) -> Result<(), GeometryError> {
        let Some(cloud) = self.cloud.as_mut() else {
            return Err(GeometryError::NotACloud {
                obstacle: self.name.clone(),
            });
        };
        cloud.set(&self.name, points)?;
        self.shape_id = next_shape_id();
        Ok(())
    }

    /// Brings this obstacle up to `source` (a copy of it that moved or got new points): its
    /// pose and twist, and a cloud's points and index when they changed. Allocation-free
    /// within this cloud's capacity. Refuses, by name, a source of another kind of shape.
    pub fn sync_from(&mut self, source: &Obstacle) -> Result<(), GeometryError> {
        match (self.cloud.as_mut(), source.cloud.as_ref()) {
            (Some(mine), Some(theirs)) => {
                if self.shape_id != source.shape_id {
                    if theirs.len() > mine.capacity() {
                        return Err(GeometryError::OverCapacity {
                            obstacle: self.name.clone(),
                            count: theirs.len(),
                            capacity: mine.capacity(),
                        });
                    }
                    mine.clone_from(theirs);
                    self.shape_id = source.shape_id;
                }
            }
            (None, None) if self.kind == source.kind => {}
            _ => {
                return Err(GeometryError::OtherShape {
                    obstacle: self.name.clone(),
                    other: source.name.clone(),
                });
            }
        }
        self.pose = source.pose;
        self.twist = source.twist;
        Ok(())
    }

    /// A point cloud's points and index; `None` for other shapes.
    pub fn cloud(&self) -> Option<&Cloud> {
        self.cloud.as_deref()
    }

    /// Sets the twist from the velocity of the obstacle frame's origin and the angular
    /// velocity (both in the base frame).
    pub fn set_velocity(&mut self, origin_velocity: &Vector3<f64>, angular_velocity: &Vector3<f64>) {
        let v0 = origin_velocity - angular_velocity.cross(&self.pose.translation.vector);
        self.twist = crate::spatial::screw::stack(angular_velocity, &v0);
    }

    /// Velocity of the obstacle's point `p` (base frame).
    pub fn point_velocity(&self, p: &Vector3<f64>) -> Vector3<f64> {
        crate::spatial::screw::point_velocity(&self.twist, p)
    }

    /// The pose parry sees (cylinders turned from z to parry's y).
    pub(crate) fn shape_pose(&self) -> Pose {
        self.pose * self.fix
    }

    /// The pose the obstacle reaches after moving `dt` seconds with its current twist
    /// (the exponential of the twist; `dt = 0`: the pose itself, exactly).
    pub fn pose_after(&self, dt: f64) -> Pose {
        if dt == 0.0 || self.twist.iter().all(|v| *v == 0.0) {
            return self.pose;
        }
        crate::spatial::screw::exp(&(self.twist * dt)) * self.pose
    }

    /// [`Obstacle::shape_pose`] of the obstacle moved to `pose`.
    pub(crate) fn shape_pose_at(&self, pose: &Pose) -> Pose {
        pose * self.fix
    }

    /// Whether this obstacle is an infinite half-space.
    pub fn is_plane(&self) -> bool {
        matches!(self.kind, Geometry::Plane)
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::{Translation3, UnitQuaternion, Vector3};
    use parry3d_f64::shape::SharedShape;
    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};

    use super::*;

    /// The placed box is parry's (`Aabb::transform_by` at the same pose) to rounding, for a
    /// box, a capsule and a hull at random poses.
    #[test]
    fn a_placed_box_is_parrys() {
        let mut rng = StdRng::seed_from_u64(11);
        let unit = |rng: &mut StdRng| {
            Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            )
        };
        let points: Vec<PVec> = (0..200)
            .map(|_| to_parry_vector(&unit(&mut rng).normalize()))
            .collect();
        let shapes = [
            SharedShape::cuboid(0.1, 0.02, 0.3),
            SharedShape::capsule_z(0.2, 0.05),
            SharedShape::convex_hull(&points).unwrap(),
        ];
        for shape in shapes {
            let local = Pose::from_parts(
                Translation3::from(unit(&mut rng) * 0.1),
                UnitQuaternion::from_scaled_axis(unit(&mut rng)).to_rotation_matrix(),
            );
            let c = Collider::new(LinkId(0), local, shape);
            for _ in 0..100 {
                let frame = Pose::from_parts(
                    Translation3::from(unit(&mut rng)),
                    UnitQuaternion::from_scaled_axis(unit(&mut rng) * 3.0).to_rotation_matrix(),
                );
                let ours = c.placed_aabb(&frame);
                let parrys = c.local_aabb.transform_by(&to_parry(&frame));
                assert!(
                    (ours.mins - parrys.mins).abs().max_element() < 1e-12,
                    "{ours:?} {parrys:?}"
                );
                assert!(
                    (ours.maxs - parrys.maxs).abs().max_element() < 1e-12,
                    "{ours:?} {parrys:?}"
                );
            }
        }
    }
}
