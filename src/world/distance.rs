//! Signed link–obstacle distances with witness points and normals, the quantity that drives
//! `z_c`: a reusable [`Distances`] with its broadphase, and one-off helpers.

use nalgebra::{Point3, Vector3};
use parry3d_f64::bounding_volume::{Aabb, BoundingVolume};
use parry3d_f64::math::{Pose as PPose, Vector as PVec};
use parry3d_f64::query;
use parry3d_f64::shape::{PolygonalFeature, Shape, SupportMap};

use super::cloud_contact::{cloud_contact, cloud_projection};
use super::facing::Sides;
use super::hull::{Climb, HullIndex};
use super::shape::{
    Collider, GeometryError, Obstacle, RobotGeometry, from_parry, segment_point, to_parry, to_parry_vector,
};
use crate::kinematics::{Kinematics, LinkId, Robot};
use crate::spatial::screw::Pose;

/// A measured (link, obstacle) pair: the nearest points of the link's nearest collider and
/// the obstacle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pair {
    /// The link.
    pub link: LinkId,
    /// Index of the link's collider (in [`RobotGeometry::colliders`]) the points are on.
    pub collider: usize,
    /// Index of the obstacle.
    pub obstacle: usize,
    /// Signed distance (negative in penetration).
    pub distance: f64,
    /// Witness point on the link (base frame).
    pub point_on_link: Vector3<f64>,
    /// Witness point on the obstacle (base frame).
    pub point_on_obstacle: Vector3<f64>,
    /// Unit normal from the obstacle to the link.
    pub normal: Vector3<f64>,
    /// Whether `distance` is the exact signed distance (true for every pair within
    /// [`Distances::set_exact_within`]); otherwise a lower bound from a ball around the
    /// link's collider (a point cloud's: from its tree), with its witness points on that ball
    /// and the obstacle.
    pub exact: bool,
}

/// Obstacles seen `seconds` ahead, each moved along its current twist
/// ([`Distances::measure_ahead`]).
#[derive(Clone, Copy, Debug)]
pub struct Ahead<'a> {
    /// The obstacles at their current poses and twists.
    pub obstacles: &'a [Obstacle],
    /// How far ahead (s); 0 is now.
    pub seconds: f64,
}

/// How far beyond its cutoff a self pair is measured, so that it can be skipped for the
/// steps its budget lasts (m; see `SelfCollision`).
pub const SELF_LOOKAHEAD: f64 = 0.25;

/// A measured pair of two links of the robot (self-collision): the nearest points of two
/// colliders.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SelfPair {
    /// The first link (the lower collider index).
    pub a: LinkId,
    /// The second link.
    pub b: LinkId,
    /// Index of the candidate in the caller's list (see [`Distances::self_contact`]).
    pub candidate: usize,
    /// Signed distance (negative in penetration).
    pub distance: f64,
    /// Witness point on `a` (base frame).
    pub point_a: Vector3<f64>,
    /// Witness point on `b` (base frame).
    pub point_b: Vector3<f64>,
    /// Unit normal from `b` to `a`.
    pub normal: Vector3<f64>,
}

/// Per-obstacle data computed once per pose: parry's pose and the bounding box, or for a
/// half-space its outward normal in the base frame. Keyed by the pose and by the shape
/// ([`Obstacle::shape_id`]): a caller may put another obstacle at the same place of the slice.
#[derive(Clone, Copy, Debug)]
struct ObstacleCache {
    shape: u64,
    pose: Pose,
    parry: PPose,
    aabb: Option<Aabb>,
    plane_normal: Option<PVec>,
}

/// The contact of the half-space through `origin` with outward unit normal `normal` (base
/// frame) and a support-mapped collider at `pose`: the collider's deepest point toward the
/// plane, its signed distance, and that point projected on the plane — parry's half-space
/// query (`contact_halfspace_support_map`) written in the base frame, so that it needs
/// neither the relative pose nor the dispatch. `None` beyond `cutoff`.
fn plane_contact(
    origin: &Vector3<f64>,
    normal: &Vector3<f64>,
    frame: &Pose,
    shape: &dyn SupportMap,
    cutoff: f64,
) -> Option<query::Contact> {
    // The support point toward −n in the collider's frame, carried to the base frame by the
    // collider's pose as a matrix (no quaternion).
    let local_dir = frame.rotation.inverse_transform_vector(&-normal);
    let local = shape.local_support_point_toward(to_parry_vector(&local_dir));
    let deepest = frame * Point3::new(local.x, local.y, local.z);
    let distance = normal.dot(&(deepest.coords - origin));
    (distance <= cutoff).then(|| {
        let n = to_parry_vector(normal);
        let deepest = to_parry_vector(&deepest.coords);
        query::Contact::new(deepest - n * distance, deepest, n, -n, distance)
    })
}

/// The pair of collider `ci` (of `link`) and obstacle `oi` from parry's contact (obstacle
/// first).
fn pair(link: LinkId, ci: usize, oi: usize, h: &query::Contact, exact: bool) -> Pair {
    Pair {
        link,
        collider: ci,
        obstacle: oi,
        distance: h.dist,
        point_on_link: from_parry(h.point2),
        point_on_obstacle: from_parry(h.point1),
        normal: from_parry(h.normal1),
        exact,
    }
}

/// Adds `p` to `out`, one pair per (link, obstacle): colliders come in link order, so the
/// link's pair, if any, is the last one; the nearer of the two stays.
fn keep(out: &mut Vec<Pair>, p: Pair) {
    match out.last_mut() {
        Some(q) if q.link == p.link && q.obstacle == p.obstacle => {
            if q.distance > p.distance {
                *q = p;
            }
        }
        _ => out.push(p),
    }
}

/// A lower bound of the distance between colliders `a` and `b` at their poses: between the
/// capsules (or balls) holding them.
fn capsules_apart(a: &Collider, pa: &PPose, b: &Collider, pb: &PPose) -> f64 {
    let segment = |c: &Collider, p: &PPose| {
        let (s, e, r) = c.holding();
        (p.transform_point(s), p.transform_point(e), r)
    };
    let ((a0, a1, ra), (b0, b1, rb)) = (segment(a, pa), segment(b, pb));
    let (la, lb) = query::details::closest_points_segment_segment_with_locations_nD((&a0, &a1), (&b0, &b1));
    let (sa, sb) = (
        parry3d_f64::shape::Segment::new(a0, a1).point_at(&la),
        parry3d_f64::shape::Segment::new(b0, b1).point_at(&lb),
    );
    (sa - sb).length() - ra - rb
}

/// A shape at a pose for [`contact`]: parry's shape, and a hull's climbing index if it has one.
type Placed<'a> = (&'a PPose, &'a dyn Shape, Option<&'a HullIndex>);

/// Where a pair's last query ended, to start the next one there (temporal coherence): the
/// separating direction (in the first shape's frame), GJK's last simplex, each hull's last
/// support vertex, or a cloud's last nearest point.
/// Only a start: the query's result does not depend on it beyond GJK's tolerance.
#[derive(Clone, Copy, Debug, Default)]
pub struct Warm {
    dir: Option<PVec>,
    simplex: Simplex,
    vertex: [Option<u32>; 2],
    /// A cloud pair's nearest point (the cloud's version, the point's index in it).
    point: Option<(u64, u32)>,
}

/// GJK's last simplex as its shapes' support points, each in its own shape's frame, so that
/// the next query starts from the same points at the shapes' new poses: the closest feature
/// moves little from one tick to the next, and GJK started from it ends in a step or two.
#[derive(Clone, Copy, Debug, Default)]
struct Simplex {
    points: [(PVec, PVec); 4],
    len: usize,
}

impl Simplex {
    /// `simplex` started from these points at `pos12` (shape 2's pose in shape 1's frame);
    /// `false` when there are none.
    fn start(&self, pos12: &PPose, simplex: &mut query::gjk::VoronoiSimplex) -> bool {
        self.start_placed(|b| pos12.transform_point(b), simplex)
    }

    /// [`Simplex::start`] for a point's projection onto a shape (shape 2 parry's
    /// `ConstantOrigin` at `point`, as [`Simplex::keep_point`] kept it): each support point
    /// placed at `point` with no transform (a translation moves the origin there exactly).
    fn start_point(&self, point: PVec, simplex: &mut query::gjk::VoronoiSimplex) -> bool {
        self.start_placed(|_| point, simplex)
    }

    /// `simplex` started from these points, shape 2's placed by `place`.
    fn start_placed(&self, place: impl Fn(PVec) -> PVec, simplex: &mut query::gjk::VoronoiSimplex) -> bool {
        for (i, &(a, b)) in self.points[..self.len].iter().enumerate() {
            let p = query::gjk::CsoPoint::new(a, place(b));
            if i == 0 {
                simplex.reset(p);
            } else {
                simplex.add_point(p);
            }
        }
        self.len > 0
    }

    /// The points of `simplex`, ended at `pos12`.
    fn keep(simplex: &query::gjk::VoronoiSimplex, pos12: &PPose) -> Self {
        Self::keep_placed(simplex, |b| pos12.inverse_transform_point(b))
    }

    /// [`Simplex::keep`] for a point's projection (shape 2 the origin: nothing to keep of
    /// it).
    fn keep_point(simplex: &query::gjk::VoronoiSimplex) -> Self {
        Self::keep_placed(simplex, |_| PVec::ZERO)
    }

    /// The points of `simplex`, shape 2's brought to its own frame by `unplace`.
    fn keep_placed(simplex: &query::gjk::VoronoiSimplex, unplace: impl Fn(PVec) -> PVec) -> Self {
        let mut s = Simplex {
            len: (simplex.dimension() + 1).min(4),
            ..Simplex::default()
        };
        for i in 0..s.len {
            let p = simplex.point(i);
            s.points[i] = (p.orig1, unplace(p.orig2));
        }
        s
    }
}

/// parry's `query::contact` (the same dispatch: a ball against a convex shape by projecting
/// its centre, other convex pairs by GJK, EPA when they overlap), with a hull's support
/// points found by climbing its edges (`hull`) instead of scanning its vertices.
fn contact(
    (pos1, g1, h1): Placed<'_>,
    (pos2, g2, h2): Placed<'_>,
    prediction: f64,
    warm: &mut Warm,
) -> Result<Option<query::Contact>, query::Unsupported> {
    let fallback = || query::contact(pos1, g1, pos2, g2, prediction);
    if h1.is_none() && h2.is_none() {
        return fallback();
    }
    let pos12 = pos1.inv_mul(pos2);
    let (c1, c2) = (
        h1.map(|h| h.climber_from(warm.vertex[0])),
        h2.map(|h| h.climber_from(warm.vertex[1])),
    );
    let local = match (&c1, &c2, g1.as_ball(), g2.as_ball()) {
        (None, Some(hull), Some(ball), _) => ball_hull(
            &pos12.inverse(),
            hull,
            ball,
            prediction,
            (&mut warm.dir, &mut warm.simplex),
        )
        .map(|c| c.map(query::Contact::flipped)),
        (Some(hull), None, _, Some(ball)) => {
            ball_hull(&pos12, hull, ball, prediction, (&mut warm.dir, &mut warm.simplex))
        }
        _ => {
            let s1: Option<&dyn SupportMap> = match &c1 {
                Some(c) => Some(c),
                None => g1.as_support_map(),
            };
            let s2: Option<&dyn SupportMap> = match &c2 {
                Some(c) => Some(c),
                None => g2.as_support_map(),
            };
            match (s1, s2) {
                (Some(s1), Some(s2)) if g1.as_halfspace().is_none() && g2.as_halfspace().is_none() => {
                    support_maps(&pos12, s1, s2, prediction, (&mut warm.dir, &mut warm.simplex))
                }
                _ => None,
            }
        }
    };
    warm.vertex = [c1.and_then(|c| c.at()), c2.and_then(|c| c.at())];
    match local {
        Some(mut c) => {
            if let Some(c) = c.as_mut() {
                c.transform_by_mut(pos1, pos2);
            }
            Ok(c)
        }
        None => fallback(),
    }
}

/// The GJK of parry's `contact_support_map_support_map`, started from `dir`, the last
/// query's separating direction, which it then holds. `None` when the shapes overlap: the
/// caller asks parry, whose EPA then starts from its own cold simplex, so that a penetration
/// depth does not depend on the pair's earlier queries (EPA's answer depends on its start).
fn support_maps(
    pos12: &PPose,
    g1: &dyn SupportMap,
    g2: &dyn SupportMap,
    prediction: f64,
    (dir, last): (&mut Option<PVec>, &mut Simplex),
) -> Option<Option<query::Contact>> {
    let simplex = &mut query::gjk::VoronoiSimplex::new();
    if !last.start(pos12, simplex) {
        let start = dir
            .or_else(|| pos12.translation.try_normalize())
            .unwrap_or(PVec::X);
        simplex.reset(query::gjk::CsoPoint::from_shapes(pos12, g1, g2, start));
    }
    let result = query::gjk::closest_points(pos12, g1, g2, prediction, true, simplex);
    *last = match result {
        query::gjk::GJKResult::ClosestPoints(..) => Simplex::keep(simplex, pos12),
        _ => Simplex::default(),
    };
    match result {
        query::gjk::GJKResult::ClosestPoints(point1, point2_1, normal1) => {
            *dir = Some(normal1);
            let dist = (point2_1 - point1).dot(normal1);
            let point2 = pos12.inverse_transform_point(point2_1);
            let normal2 = pos12.rotation.inverse() * -normal1;
            Some(Some(query::Contact::new(point1, point2, normal1, normal2, dist)))
        }
        query::gjk::GJKResult::NoIntersection(d) => {
            *dir = Some(d);
            Some(None)
        }
        _ => {
            *dir = None;
            None
        }
    }
}

/// parry's contact of a convex shape (here a climbing hull, at the origin) and a ball at
/// `pos12`: the ball's centre projected on the hull by GJK (EPA inside), GJK started along
/// `dir` (the last projection's, from the centre toward the hull), which it then holds.
/// `None` when the centre lies on the surface, where parry needs the hull's feature normal
/// (the caller asks parry).
fn ball_hull(
    pos12: &PPose,
    hull: &Climb<'_>,
    ball: &parry3d_f64::shape::Ball,
    prediction: f64,
    (warm, last): (&mut Option<PVec>, &mut Simplex),
) -> Option<Option<query::Contact>> {
    let centre = pos12.translation;
    // GJK on the hull seen from the centre (parry's point projection), started from the last
    // simplex or along the last direction; cold, or with the centre inside, parry's own
    // projection (EPA inside).
    let warm_projection = warm.and_then(|start| {
        let to_centre = PPose::from_translation(-centre);
        let at = to_centre.inverse();
        let simplex = &mut query::gjk::VoronoiSimplex::new();
        if !last.start_point(centre, simplex) {
            simplex.reset(query::gjk::CsoPoint::from_shapes(
                &at,
                hull,
                &query::gjk::ConstantOrigin,
                start,
            ));
        }
        let p = query::gjk::project_origin(&to_centre, hull, simplex);
        *last = match p {
            Some(_) => Simplex::keep_point(simplex),
            None => Simplex::default(),
        };
        p.map(|p| query::PointProjection::new(false, p))
    });
    if warm_projection.is_none() {
        *last = Simplex::default();
    }
    let proj = warm_projection.unwrap_or_else(|| {
        query::point::local_point_projection_on_support_map(
            hull,
            &mut query::gjk::VoronoiSimplex::new(),
            centre,
            false,
        )
    });
    let (dir, len) = (proj.point - centre).normalize_and_length();
    if len < parry3d_f64::math::DEFAULT_EPSILON {
        *warm = None;
        return None;
    }
    // The support direction of the closest point of (hull − centre): toward the centre.
    *warm = Some(-dir);
    let (dist, normal1) = if proj.is_inside {
        (-len - ball.radius, dir)
    } else {
        (len - ball.radius, -dir)
    };
    Some((dist <= prediction).then(|| {
        let normal2 = pos12.rotation.inverse() * -normal1;
        query::Contact::new(proj.point, normal2 * ball.radius, normal1, normal2, dist)
    }))
}

/// The distance queries of a tick, in reusable buffers: collider poses and bounding boxes
/// once per tick, obstacle poses and boxes once per obstacle pose, a broadphase against the
/// robot's bounding box and then each collider's, a lower bound standing for the distance of
/// a pair surely beyond [`Distances::set_exact_within`], and parry's narrow phase (hulls
/// climbing their edges, each pair started where its last query ended) for the rest whose
/// boxes come within the cutoff. Allocation-free after [`Distances::reserve`] (parry's own
/// penetration query may allocate when a convex pair overlaps).
#[derive(Clone, Debug, Default)]
pub struct Distances {
    /// The colliders' poses in the base frame; parry's (`poses`) only when a bounded
    /// obstacle needs them (the half-space contact reads `frames`).
    frames: Vec<Pose>,
    poses: Vec<PPose>,
    boxes: Vec<Aabb>,
    obstacles: Vec<Option<ObstacleCache>>,
    /// Per (obstacle, collider) pair, where its last query ended (`obstacle × colliders +
    /// collider`).
    warm: Vec<Warm>,
    /// Pairs whose lower bound is beyond this are reported with the bound (`None`: every
    /// pair exact).
    exact_within: Option<f64>,
    /// Only the nearest moving-link pair is wanted ([`Distances::set_nearest_only`]).
    nearest_only: bool,
    /// Then the first collider of the link nearest last time.
    first_collider: usize,
    /// The hulls' facing sides of the last witness calls.
    sides: Sides,
}

/// A lower bound of the distance from collider `c` at `pose` to a bounded obstacle: from
/// the capsule holding a hull (else the ball holding the collider) to a ball obstacle's
/// surface, else from the ball to the obstacle's bounding box; with the witness points on
/// the two and the normal. `None` when the centre is inside (no direction).
fn lower_bound(
    c: &Collider,
    pose: &PPose,
    obstacle: &Obstacle,
    cache: &ObstacleCache,
) -> Option<query::Contact> {
    // A cloud's shape is one of its balls: its bound is its box's.
    let ball = obstacle
        .cloud()
        .is_none()
        .then(|| obstacle.shape.as_ball())
        .flatten();
    let ((centre, radius), (near, inflate)) = match (ball, &cache.aabb) {
        (Some(b), _) => {
            let (a, e, r) = c.holding();
            let ball = cache.parry.translation;
            let on_axis = segment_point(ball, pose.transform_point(a), pose.transform_point(e));
            ((on_axis, r), (ball, b.radius))
        }
        (None, Some(aabb)) => {
            let centre = pose.transform_point(c.sphere.0);
            ((centre, c.sphere.1), (centre.clamp(aabb.mins, aabb.maxs), 0.0))
        }
        (None, None) => return None,
    };
    let (n, length) = (centre - near).normalize_and_length();
    (length > 1e-9).then(|| {
        query::Contact::new(
            near + n * inflate,
            centre - n * radius,
            n,
            -n,
            length - inflate - radius,
        )
    })
}

/// A pair's stand-in contact when only a lower bound `distance` of it is known (a cloud's,
/// from its tree): along the line from the obstacle's box to the centre of the ball holding
/// collider `c` at `pose`, the link's point on that ball and the obstacle's `distance` from it.
fn bound_contact(c: &Collider, pose: &PPose, aabb: Option<&Aabb>, distance: f64) -> query::Contact {
    let centre = pose.transform_point(c.sphere.0);
    let toward = aabb.map_or(PVec::Z, |b| {
        (centre - centre.clamp(b.mins, b.maxs))
            .try_normalize()
            .or_else(|| (centre - b.center()).try_normalize())
            .unwrap_or(PVec::Z)
    });
    let on_link = centre - toward * c.sphere.1;
    query::Contact::new(on_link - toward * distance, on_link, toward, -toward, distance)
}

/// The gap between two boxes (0 when they overlap).
pub(super) fn gap(a: &Aabb, b: &Aabb) -> f64 {
    (b.mins - a.maxs).max(a.mins - b.maxs).max(PVec::ZERO).length()
}

impl Distances {
    /// Buffers for `geometry` and `obstacles` obstacles.
    pub fn new(geometry: &RobotGeometry, obstacles: usize) -> Self {
        let mut d = Distances {
            frames: Vec::with_capacity(geometry.colliders.len()),
            poses: Vec::with_capacity(geometry.colliders.len()),
            boxes: Vec::with_capacity(geometry.colliders.len()),
            obstacles: Vec::new(),
            warm: Vec::new(),
            exact_within: None,
            nearest_only: false,
            first_collider: 0,
            sides: Sides::default(),
        };
        d.reserve(obstacles);
        d
    }

    /// Measures exactly only the link–obstacle pairs that may be nearer than `within` (m):
    /// a pair whose cheap lower bound (a ball around the collider against the obstacle's
    /// ball or box) is beyond it is reported with that bound and `exact = false`. Planes are
    /// always exact (their query is as cheap). `None` (the default): every pair exact.
    pub fn set_exact_within(&mut self, within: Option<f64>) {
        self.exact_within = within;
    }

    /// Only the nearest pair of a moving link (its body not the base's) is wanted, as by a
    /// clearance score: a point cloud's query is then cut at the nearest exact moving-link
    /// distance found so far, so pairs that cannot be the nearest may be missing; the nearest
    /// pair, and so the smallest moving-link distance, are those of a full measure (a tie
    /// stays with the pair found first). Off by default.
    pub fn set_nearest_only(&mut self, on: bool) {
        self.nearest_only = on;
    }

    /// Room for `obstacles` obstacles without allocating.
    pub fn reserve(&mut self, obstacles: usize) {
        self.obstacles
            .reserve(obstacles.saturating_sub(self.obstacles.len()));
        let pairs = obstacles * self.frames.capacity();
        self.warm.reserve(pairs.saturating_sub(self.warm.len()));
    }

    /// Every (link, obstacle) pair within `cutoff`, one per pair (the closest of the link's
    /// colliders), into `out` (cleared first), obstacle by obstacle in link order.
    pub fn measure(
        &mut self,
        robot: &Robot,
        k: &Kinematics,
        geometry: &RobotGeometry,
        obstacles: &[Obstacle],
        cutoff: f64,
        out: &mut Vec<Pair>,
    ) -> Result<(), GeometryError> {
        let now = Ahead {
            obstacles,
            seconds: 0.0,
        };
        self.measure_ahead(robot, k, geometry, now, cutoff, out)
    }

    /// [`Distances::measure`] with every obstacle moved `ahead.seconds` along its current
    /// twist ([`Obstacle::pose_after`]): the distances a posture would have then, for the
    /// look-ahead of the escape and the oracle.
    pub fn measure_ahead(
        &mut self,
        robot: &Robot,
        k: &Kinematics,
        geometry: &RobotGeometry,
        ahead: Ahead<'_>,
        cutoff: f64,
        out: &mut Vec<Pair>,
    ) -> Result<(), GeometryError> {
        let Ahead { obstacles, seconds } = ahead;
        out.clear();
        self.frames.clear();
        self.poses.clear();
        self.boxes.clear();
        for c in &geometry.colliders {
            self.frames.push(robot.link_pose(k, c.link) * c.local);
        }
        if self.frames.is_empty() {
            return Ok(());
        }
        // parry's poses and bounding boxes only when some obstacle is bounded (planes are
        // always queried).
        let mut all: Option<Aabb> = None;
        if obstacles.iter().any(|o| !o.is_plane()) {
            for (c, f) in geometry.colliders.iter().zip(&self.frames) {
                let p = to_parry(f);
                // The box of the box (a hull's own would scan every vertex): looser, which
                // only lets more pairs through to the exact query.
                let b = c.placed_aabb(f);
                all = Some(all.map_or(b, |a| a.merged(&b)));
                self.boxes.push(b);
                self.poses.push(p);
            }
        }
        if self.obstacles.len() < obstacles.len() {
            self.obstacles.resize(obstacles.len(), None);
        }
        let colliders = geometry.colliders.len();
        // The nearest exact moving-link distance so far (for `nearest_only`).
        let mut nearest = f64::INFINITY;
        let nearest_only = self.nearest_only;
        let seen = |p: &Pair, nearest: &mut f64| {
            if nearest_only && p.exact && robot.link(p.link).body > 0 {
                *nearest = nearest.min(p.distance);
            }
        };
        if self.warm.len() < obstacles.len() * colliders {
            self.warm.resize(obstacles.len() * colliders, Warm::default());
        }
        for (oi, obstacle) in obstacles.iter().enumerate() {
            let pose = obstacle.pose_after(seconds);
            let shape = obstacle.shape_id;
            let cache = match self.obstacles[oi] {
                Some(c) if c.pose == pose && c.shape == shape => c,
                _ => {
                    let parry = to_parry(&obstacle.shape_pose_at(&pose));
                    let aabb = match obstacle.cloud() {
                        Some(cloud) => Some(cloud.aabb().transform_by(&parry)),
                        None => (!obstacle.is_plane()).then(|| obstacle.shape.compute_aabb(&parry)),
                    };
                    let plane_normal = obstacle.shape.as_halfspace().map(|h| parry.rotation * h.normal);
                    let c = ObstacleCache {
                        shape,
                        pose,
                        parry,
                        aabb,
                        plane_normal,
                    };
                    self.obstacles[oi] = Some(c);
                    c
                }
            };
            if let (Some(b), Some(all)) = (&cache.aabb, &all)
                && gap(all, b) > cutoff
            {
                continue;
            }
            // With only the nearest pair wanted, the link nearest last time first: its distance
            // cuts the other links' cloud queries from the start (a link's colliders stay
            // together, so `keep` still sees them in a row).
            let first = if self.nearest_only {
                self.first_collider % colliders
            } else {
                0
            };
            for ci in (first..colliders).chain(0..first) {
                let c = &geometry.colliders[ci];
                if let Some(b) = &cache.aabb
                    && gap(&self.boxes[ci], b) > cutoff
                {
                    continue;
                }
                // Far for sure: the bound stands for the distance.
                if let Some(within) = self.exact_within
                    && cache.aabb.is_some()
                    && let Some(b) = lower_bound(c, &self.poses[ci], obstacle, &cache)
                    && b.dist > within
                {
                    if b.dist <= cutoff {
                        keep(out, pair(c.link, ci, oi, &b, false));
                    }
                    continue;
                }
                if let Some(cloud) = obstacle.cloud() {
                    // Only a point nearer than the link's pair so far could change it (and,
                    // when only the nearest pair is wanted, nearer than the nearest so far).
                    let link_best = out
                        .last()
                        .filter(|q| q.link == c.link && q.obstacle == oi && q.exact)
                        .map(|q| q.distance);
                    let moving = self.nearest_only && robot.link(c.link).body > 0;
                    let cut_at = link_best
                        .into_iter()
                        .chain(moving.then_some(nearest))
                        .fold(f64::INFINITY, f64::min);
                    let link_best = cut_at.is_finite().then_some(cut_at);
                    let limit = self
                        .exact_within
                        .map_or(cutoff, |w| w.min(cutoff))
                        .min(link_best.unwrap_or(f64::INFINITY));
                    let warm = &mut self.warm[oi * colliders + ci];
                    let start = warm.point.filter(|&(id, _)| id == shape).map(|(_, i)| i as usize);
                    match cloud_contact(c, &self.poses[ci], cloud, &cache.parry, limit, start) {
                        Ok((h, index)) => {
                            warm.point = Some((shape, index as u32));
                            let p = pair(c.link, ci, oi, &h, true);
                            seen(&p, &mut nearest);
                            keep(out, p);
                        }
                        Err(_) if link_best.is_some() => {}
                        Err(bound) if bound <= cutoff => {
                            let h = bound_contact(c, &self.poses[ci], cache.aabb.as_ref(), bound);
                            keep(out, pair(c.link, ci, oi, &h, false));
                        }
                        Err(_) => {}
                    }
                    continue;
                }
                let climber = c.hull.as_deref().map(HullIndex::climber);
                let map: Option<&dyn SupportMap> = match &climber {
                    Some(climb) => Some(climb),
                    None => c.shape.as_support_map(),
                };
                let contact = match (cache.plane_normal, map) {
                    (Some(normal), Some(map)) => plane_contact(
                        &from_parry(cache.parry.translation),
                        &from_parry(normal),
                        &self.frames[ci],
                        map,
                        cutoff,
                    ),
                    _ => contact(
                        (&cache.parry, obstacle.shape.as_ref(), None),
                        (&self.poses[ci], c.shape.as_ref(), c.hull.as_deref()),
                        cutoff,
                        &mut self.warm[oi * colliders + ci],
                    )
                    .map_err(|_| GeometryError::Unsupported {
                        link: robot.link(c.link).name.clone(),
                        obstacle: obstacle.name.clone(),
                    })?,
                };
                if let Some(h) = contact {
                    let p = pair(c.link, ci, oi, &h, true);
                    seen(&p, &mut nearest);
                    keep(out, p);
                }
            }
        }
        if self.nearest_only
            && let Some(p) = out
                .iter()
                .filter(|p| p.exact && robot.link(p.link).body > 0)
                .min_by(|a, b| a.distance.total_cmp(&b.distance))
        {
            self.first_collider = geometry
                .colliders
                .iter()
                .position(|c| c.link == p.link)
                .unwrap_or(0);
        }
        Ok(())
    }

    /// The contact of the pair of colliders `(ca, cb)` (indices into
    /// [`RobotGeometry::colliders`], candidate `candidate` of the caller's list) when they are
    /// within `cutoff + SELF_LOOKAHEAD` of each other, at the posture of the last
    /// [`Distances::measure`] (which places the colliders). The caller keeps the temporal
    /// coherence (`SelfCollision`), and the pair's `warm` start (from its last query).
    pub fn self_contact(
        &self,
        robot: &Robot,
        geometry: &RobotGeometry,
        candidate: usize,
        pair: (usize, usize),
        cutoff: f64,
        warm: &mut Warm,
    ) -> Result<Option<SelfPair>, GeometryError> {
        self.self_query(robot, geometry, candidate, pair, cutoff + SELF_LOOKAHEAD, warm)
    }

    /// Whether the pair of colliders `(ca, cb)` is at least `floor` apart at the posture of
    /// the last [`Distances::measure`]: [`Distances::self_contact`]'s query without its
    /// look-ahead, so the capsules holding the colliders settle most pairs (a test of a
    /// posture, not a contact to keep).
    pub fn self_apart(
        &self,
        robot: &Robot,
        geometry: &RobotGeometry,
        pair: (usize, usize),
        floor: f64,
    ) -> Result<bool, GeometryError> {
        let contact = self.self_query(robot, geometry, 0, pair, floor, &mut Warm::default())?;
        Ok(contact.is_none_or(|p| p.distance >= floor))
    }

    /// The contact of a pair of colliders within `prediction`.
    fn self_query(
        &self,
        robot: &Robot,
        geometry: &RobotGeometry,
        candidate: usize,
        (ca, cb): (usize, usize),
        prediction: f64,
        warm: &mut Warm,
    ) -> Result<Option<SelfPair>, GeometryError> {
        let (a, b) = (&geometry.colliders[ca], &geometry.colliders[cb]);
        let (pa, pb) = (to_parry(&self.frames[ca]), to_parry(&self.frames[cb]));
        // Farther apart than the query looks for the capsules holding them: the query would
        // find nothing.
        if capsules_apart(a, &pa, b, &pb) > prediction {
            return Ok(None);
        }
        let contact = contact(
            (&pb, b.shape.as_ref(), b.hull.as_deref()),
            (&pa, a.shape.as_ref(), a.hull.as_deref()),
            prediction,
            warm,
        )
        .map_err(|_| GeometryError::Unsupported {
            link: robot.link(a.link).name.clone(),
            obstacle: robot.link(b.link).name.clone(),
        })?;
        Ok(contact.map(|h| SelfPair {
            a: a.link,
            b: b.link,
            candidate,
            distance: h.dist,
            point_a: from_parry(h.point2),
            point_b: from_parry(h.point1),
            normal: from_parry(h.normal1),
        }))
    }

    /// The other witness points of a measured pair (DESIGN §4: a link side-on to a face has
    /// its nearest point jump between its ends): up to four vertices of the collider facing
    /// the obstacle, each with its own distance and normal from a point projection onto the
    /// obstacle. For a primitive, the vertices of its support feature toward the obstacle
    /// (parry's polygonal feature: a cylinder's side segment, a box's face); for a convex
    /// hull (a mesh link), whose support feature is one small facet, the hull's vertices
    /// within `prediction − distance` of its support plane toward the obstacle, spread out
    /// (each the farthest from the pair's point and those already taken), so a link lying
    /// along a face is guarded at both ends. Those closer than `prediction` and not the
    /// pair's own point go into `out` (not cleared), as pairs of the same link and obstacle.
    /// Balls give none. Call after [`Distances::measure`] at the same posture.
    /// Allocation-free.
    pub fn witnesses(
        &mut self,
        geometry: &RobotGeometry,
        obstacles: &[Obstacle],
        pair: &Pair,
        prediction: f64,
        out: &mut Vec<Pair>,
    ) {
        let (Some(frame), Some(collider), Some(Some(cache)), Some(obstacle)) = (
            self.frames.get(pair.collider),
            geometry.colliders.get(pair.collider),
            self.obstacles.get(pair.obstacle),
            obstacles.get(pair.obstacle),
        ) else {
            return;
        };
        let n = to_parry_vector(&pair.normal);
        let pose = to_parry(frame);
        // The vertices to project: a hull's spread over the side facing the obstacle, else
        // the support feature's.
        let mut vertices = [PVec::ZERO; MAX_WITNESSES];
        let (count, border) = if let Some(hull) = collider.shape.as_convex_polyhedron() {
            let toward = pose.rotation.inverse() * -n;
            let own = pose.inverse_transform_point(to_parry_vector(&pair.point_on_link));
            let slack = (prediction - pair.distance).clamp(0.0, SIDE_ON);
            (
                facing_vertices(
                    hull.points(),
                    collider.hull.as_deref().map(|h| {
                        // From where the pair's query left the hull: near the facing side.
                        let key = pair.obstacle * geometry.colliders.len() + pair.collider;
                        let from = self.warm.get(key).and_then(|w| w.vertex[1]);
                        (h, key, from, &mut self.sides)
                    }),
                    toward,
                    own,
                    slack,
                    &mut vertices,
                ),
                0.0,
            )
        } else if let Some((map, border)) = collider.shape.as_polygonal_feature_map() {
            let mut feature = PolygonalFeature::default();
            map.local_support_feature(pose.rotation.inverse() * -n, &mut feature);
            let count = feature.num_vertices.min(MAX_WITNESSES);
            vertices[..count].copy_from_slice(&feature.vertices[..count]);
            (count, border)
        } else {
            return;
        };
        for v in &vertices[..count] {
            let core = pose.transform_point(*v);
            let proj = match obstacle.cloud() {
                Some(cloud) => match cloud_projection(cloud, &cache.parry, core, prediction + border) {
                    Some(p) => p,
                    None => continue,
                },
                None => obstacle.shape.project_point(&cache.parry, core, true),
            };
            let gap = core - proj.point;
            let length = gap.length();
            if length < 1e-12 {
                continue;
            }
            let (normal, distance) = if proj.is_inside {
                (-gap / length, -length - border)
            } else {
                (gap / length, length - border)
            };
            let on_link = from_parry(core - normal * border);
            if distance >= prediction || (on_link - pair.point_on_link).norm() < 1e-6 {
                continue;
            }
            out.push(Pair {
                distance,
                point_on_link: on_link,
                point_on_obstacle: from_parry(proj.point),
                normal: from_parry(normal),
                ..*pair
            });
        }
    }
}

/// The most witness points [`Distances::witnesses`] adds for one pair.
const MAX_WITNESSES: usize = 4;
/// The most a hull adds (its spread vertices: the far ends of the side facing the obstacle).
const HULL_WITNESSES: usize = 2;
/// How far behind a hull's support plane toward the obstacle a vertex may be and still count
/// as lying on the facing side (m): a link side-on to a face.
const SIDE_ON: f64 = 2e-3;

/// Up to [`MAX_WITNESSES`] of a hull's `points` (local frame) within `slack` of its support
/// plane in the direction `toward`, spread out: each the candidate farthest from `own` (the
/// pair's witness, local) and the points already taken. Returns how many were written.
/// The facing side comes from the hull's edges (`index`, with the pair's key, a vertex to
/// start the climb from and the kept sides) when it has them and the side holds at most
/// [`SIDE_KEPT`](super::facing::SIDE_KEPT) vertices, else from a scan of every vertex; the
/// same points either way (ties go to the higher vertex index, whatever order the side comes
/// in).
fn facing_vertices(
    points: &[PVec],
    index: Option<(&HullIndex, usize, Option<u32>, &mut Sides)>,
    toward: PVec,
    own: PVec,
    slack: f64,
    out: &mut [PVec; MAX_WITNESSES],
) -> usize {
    match index.and_then(|(h, key, from, sides)| sides.facing(h, key, toward, slack, from)) {
        Some(side) => spread(side.iter().map(|&i| (i, points[i as usize])), own, out),
        None => {
            let top = points
                .iter()
                .map(|p| p.dot(toward))
                .fold(f64::NEG_INFINITY, f64::max);
            spread(
                (0u32..)
                    .zip(points.iter().copied())
                    .filter(|(_, p)| p.dot(toward) >= top - slack),
                own,
                out,
            )
        }
    }
}

/// Up to [`HULL_WITNESSES`] of `candidates` (vertex index, point), each the farthest from
/// `own` and those already taken (ties: the higher index), into `out`.
fn spread(
    candidates: impl Iterator<Item = (u32, PVec)> + Clone,
    own: PVec,
    out: &mut [PVec; MAX_WITNESSES],
) -> usize {
    let mut count = 0;
    while count < HULL_WITNESSES {
        let taken = &out[..count];
        // Squared: the same order, no roots.
        let mut best: Option<(u32, PVec, f64)> = None;
        for (i, p) in candidates.clone() {
            let mut far = (p - own).length_squared();
            for q in taken {
                far = far.min((p - *q).length_squared());
            }
            if best.is_none_or(|(j, _, b)| far > b || (far == b && i > j)) {
                best = Some((i, p, far));
            }
        }
        // Nothing left apart from the points taken (1 mm, squared).
        let Some((_, p, _)) = best.filter(|b| b.2 >= 1e-6) else {
            break;
        };
        out[count] = p;
        count += 1;
    }
    count
}

/// Signed distance between two obstacle-style shapes at poses (for tests and tools); `None`
/// for a point cloud (its distances are to link colliders, [`Distances::measure`]).
pub fn shape_distance(a: &Obstacle, b: &Obstacle) -> Option<f64> {
    if a.cloud().is_some() || b.cloud().is_some() {
        return None;
    }
    query::contact(
        &to_parry(&a.shape_pose()),
        a.shape.as_ref(),
        &to_parry(&b.shape_pose()),
        b.shape.as_ref(),
        f64::MAX / 4.0,
    )
    .ok()
    .flatten()
    .map(|c| c.dist)
}

#[cfg(test)]
mod tests {
    use parry3d_f64::math::Rotation;
    use parry3d_f64::shape::SharedShape;

    use super::*;

    /// A hull lying along a plane (a 0.5 m prism, 12 sides, radius 4 cm, 2 cm above the plane,
    /// its axis parallel to it): the pair's one witness is at some point of the bottom line;
    /// the extra witnesses add the line's far end, each at the pair's distance, so both ends
    /// are guarded. A primitive's feature path is untouched.
    #[test]
    fn a_hull_along_a_plane_is_witnessed_at_both_ends() {
        use crate::kinematics::LinkId;
        let robot = crate::io::urdf::p6r(&crate::davies::p6r::Dims::REFERENCE).unwrap();
        let q = [0.0, 0.3, 1.2, -0.9, 0.4, 0.8, 0.0];
        let k = robot.forward(&q).unwrap();
        let link = robot.link_id("link3").unwrap();
        let mut points = Vec::new();
        for i in 0..12 {
            let a = i as f64 * std::f64::consts::TAU / 12.0;
            for x in [0.0, 0.5] {
                points.push(PVec::new(x, 0.04 * a.cos(), 0.04 * a.sin()));
            }
        }
        let geometry = RobotGeometry {
            colliders: vec![super::super::shape::Collider::new(
                link,
                Pose::identity(),
                SharedShape::convex_hull(&points).unwrap(),
            )],
        };
        let frame = robot.link_pose(&k, link);
        let z = frame.rotation * Vector3::z();
        let plane_pose = Pose::from_parts((frame.translation.vector - z * 0.06).into(), frame.rotation);
        let plane = Obstacle::new("plane", super::super::shape::Geometry::Plane, plane_pose).unwrap();
        let obstacles = [plane];
        let mut d = Distances::new(&geometry, 1);
        let mut pairs = Vec::new();
        d.measure(&robot, &k, &geometry, &obstacles, 1.0, &mut pairs)
            .unwrap();
        assert_eq!(pairs.len(), 1);
        let pair = pairs[0];
        assert!((pair.distance - 0.02).abs() < 1e-9, "{}", pair.distance);
        let mut extra = Vec::new();
        d.witnesses(&geometry, &obstacles, &pair, 0.05, &mut extra);
        let along = |p: &Vector3<f64>| (frame.rotation.inverse() * (p - frame.translation.vector)).x;
        // Both ends of the bottom line, at the pair's distance, among the pair and its extras.
        let all: Vec<&Pair> = std::iter::once(&pair).chain(&extra).collect();
        for end in [0.0, 0.5] {
            assert!(
                all.iter()
                    .any(|p| (along(&p.point_on_link) - end).abs() < 1e-6 && (p.distance - 0.02).abs() < 1e-9),
                "no witness at x = {end}: {all:?}"
            );
        }
        for w in &extra {
            assert!(w.distance < 0.05 && w.link == LinkId(link.0), "{w:?}");
        }
        assert!(!extra.is_empty() && extra.len() <= MAX_WITNESSES);
    }

    /// The base-frame half-space contact equals parry's own query (relative pose, dispatch,
    /// back to the base frame) for boxes, cylinders, capsules, balls and a hull in tilted
    /// planes, near and beyond the cutoff.
    #[test]
    fn the_plane_contact_is_parrys() {
        let hull = SharedShape::convex_hull(&[
            PVec::new(0.0, 0.0, 0.0),
            PVec::new(0.3, 0.0, 0.05),
            PVec::new(0.0, 0.2, 0.0),
            PVec::new(0.05, 0.1, 0.4),
            PVec::new(0.2, 0.2, 0.2),
        ])
        .unwrap();
        let shapes = [
            SharedShape::cuboid(0.1, 0.2, 0.05),
            SharedShape::cylinder(0.2, 0.05),
            SharedShape::capsule_z(0.15, 0.04),
            SharedShape::ball(0.1),
            hull,
        ];
        let plane = SharedShape::halfspace(PVec::Z);
        let mut compared = 0;
        for i in 0..200 {
            let f = i as f64;
            let plane_pose = PPose::from_parts(
                PVec::new(0.1 * f.sin(), -0.2, 0.05 * f.cos()),
                Rotation::from_scaled_axis(PVec::new(0.3 * (1.3 * f).sin(), -0.4 * (0.7 * f).cos(), 0.2)),
            );
            let frame = Pose::new(
                Vector3::new(0.2 * (0.9 * f).cos(), 0.1 * f.sin(), 0.4 * (0.37 * f).sin()),
                Vector3::new((0.5 * f).sin(), 1.1 * (0.3 * f).cos(), 0.7 * f.sin()),
            );
            let pose = to_parry(&frame);
            let shape = &shapes[i % shapes.len()];
            let normal = plane_pose.rotation * plane.as_halfspace().unwrap().normal;
            let ours = plane_contact(
                &from_parry(plane_pose.translation),
                &from_parry(normal),
                &frame,
                shape.as_support_map().unwrap(),
                0.3,
            );
            let parrys = query::contact(&plane_pose, plane.as_ref(), &pose, shape.as_ref(), 0.3).unwrap();
            match (ours, parrys) {
                (Some(a), Some(b)) => {
                    assert!((a.dist - b.dist).abs() < 1e-12, "{i}: {} vs {}", a.dist, b.dist);
                    for (x, y) in [(a.point1, b.point1), (a.point2, b.point2), (a.normal1, b.normal1)] {
                        assert!((x - y).length() < 1e-12, "{i}: {x:?} vs {y:?}");
                    }
                    compared += 1;
                }
                (None, None) => {}
                (a, b) => panic!("{i}: {a:?} vs {b:?}"),
            }
        }
        assert!(compared > 50, "{compared} contacts compared");
    }
}
