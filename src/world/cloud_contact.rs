//! The contact of a link collider and a point-cloud obstacle: the nearest inflated point by
//! the cloud's branch and bound ([`Cloud::nearest`]), the collider's own point projection
//! (parry's, a hull's by climbing its edges) giving the exact distance, witnesses and normal.

use std::cell::Cell;

use parry3d_f64::bounding_volume::Aabb;
use parry3d_f64::math::{Mat3 as DMat3, Pose as PPose, Vector as PVec};
use parry3d_f64::query::{self, PointProjection};
use parry3d_f64::shape::{Shape, SupportMap};

use super::cloud::{Bounds, Cloud, PointProbe, Probe};
use super::distance::gap;
use super::hull::Climb;
use super::shape::{Collider, segment_point};

/// A collider seen from a cloud's frame, as a probe of the cloud's points.
struct ColliderProbe<'a> {
    shape: &'a dyn Shape,
    /// A primitive's formula (else the projection).
    primitive: Option<Primitive>,
    climb: Option<Climb<'a>>,
    /// A hull's separating axis from its first measured point (unit, its frame) and the
    /// hull's support height along it: every point's height above that plane bounds its
    /// distance, tightly near the nearest point.
    axis: Cell<Option<(PVec, f64)>>,
    /// The collider's pose in the cloud's frame.
    pose: PPose,
    /// Its bounding box in the cloud's frame.
    aabb: Aabb,
    /// The capsule holding it (segment ends in the cloud's frame, radius).
    capsule: (PVec, PVec, f64),
    /// Its own frame's box (the shape's bounding box in the shape's frame) and the map from
    /// the cloud's frame to that frame, as a matrix.
    local_box: Aabb,
    to_local: (DMat3, DMat3, PVec),
}

impl<'a> ColliderProbe<'a> {
    /// Collider `c` at `relative`, its pose in the cloud's frame.
    fn new(c: &'a Collider, relative: PPose) -> Self {
        let (a, e, radius) = c.holding();
        let m = DMat3::from_quat(relative.rotation.inverse());
        ColliderProbe {
            shape: c.shape.as_ref(),
            primitive: Primitive::of(c.shape.as_ref()),
            climb: c.hull.as_deref().map(|h| h.climber()),
            axis: Cell::new(None),
            pose: relative,
            aabb: c.local_aabb.transform_by(&relative),
            capsule: (relative.transform_point(a), relative.transform_point(e), radius),
            local_box: c.local_aabb,
            to_local: (m, m.transpose(), relative.translation),
        }
    }
}

impl ColliderProbe<'_> {
    /// The shape's support map: a hull's climbing one.
    fn support(&self) -> Option<&dyn SupportMap> {
        match &self.climb {
            Some(c) => Some(c),
            None => self.shape.as_support_map(),
        }
    }

    /// The projection of the cloud-frame point `p` on the collider's surface (collider frame).
    /// A hull's: GJK outside; inside, its nearest face plane (a point inside a convex polytope
    /// is nearest the boundary on the face whose plane is nearest), so no EPA, which would
    /// allocate.
    fn project(&self, p: PVec) -> PointProjection {
        let local = self.pose.inverse_transform_point(p);
        let Some(hull) = self.shape.as_convex_polyhedron() else {
            return self.shape.project_local_point(local, false);
        };
        let outside = match &self.climb {
            Some(c) => outside_projection(c, local),
            None => outside_projection(hull, local),
        };
        match outside {
            Some(point) => PointProjection::new(false, point),
            None => PointProjection::new(true, inside_projection(hull, local)),
        }
    }
}

impl Probe for ColliderProbe<'_> {
    /// A lower bound of the distance over the points within `b`. For a primitive, its
    /// tangent plane's bound at the box's centre ([`Primitive::box_bound`], tight for a small
    /// node). For a hull, `cut` itself beyond the ball holding the box, else the larger of
    /// separating-axis bounds, each only while those before it are below `cut`: along the
    /// line from the capsule's axis to the box's centre and from the collider's own box to it
    /// (each the gap between the points' extent along that line, [`Bounds::spread`], and the
    /// shape's; a convex set lies behind the plane through its point nearest an outside
    /// point, normal to the line between them), the gap between the boxes when they are
    /// apart, and the hull's support planes ([`ColliderProbe::hull_node`]).
    #[inline(always)]
    fn node(&self, b: &Bounds, cut: f64) -> f64 {
        let (a, e, r) = self.capsule;
        let (centre, half) = (b.center(), b.half());
        if let Some(f) = self.primitive {
            return f.box_bound(self.to_local.0 * (centre - self.to_local.2), &self.to_local.1, b);
        }
        let v = centre - segment_point(centre, a, e);
        let length2 = v.length_squared();
        // Beyond the ball holding the box (its half diagonal bounded by the sum of the half
        // sides): no root needed.
        let far = cut + r + half.x + half.y + half.z;
        if far > 0.0 && length2 >= far * far {
            return cut;
        }
        let length = length2.sqrt();
        let capsule = if length > 0.0 {
            length - b.spread(-v) / length - r
        } else {
            -half.length() - r
        };
        if capsule >= cut {
            return capsule;
        }
        // Apart boxes bound the distance from below; overlapping ones say nothing of a
        // point inside the collider (negative distance).
        let apart = gap(&self.aabb, &b.aabb());
        let bound = if apart > 0.0 { capsule.max(apart) } else { capsule };
        if bound >= cut {
            return bound;
        }
        let (m, back, o) = &self.to_local;
        let local = *m * (centre - *o);
        let w = local - local.clamp(self.local_box.mins, self.local_box.maxs);
        let length = w.length();
        let own = length - b.spread(*back * -w) / length;
        let bound = if length > 0.0 && own > 0.0 {
            bound.max(own)
        } else {
            bound
        };
        if bound >= cut {
            return bound;
        }
        self.hull_node(local, b, bound, cut)
    }

    /// A primitive's exact distance from its formula; a hull's after the holding capsule's
    /// and the own box's tests (squared distances: no root) and its support plane's along the
    /// line from its centre, by its projection.
    #[inline]
    fn nearer(&self, p: PVec, cut: f64) -> Option<f64> {
        let (m, _, o) = &self.to_local;
        let local = *m * (p - *o);
        match self.primitive {
            Some(f) => {
                let d = f.distance(local);
                (d < cut).then_some(d)
            }
            None => self.hull_nearer(p, local, cut),
        }
    }
}

impl ColliderProbe<'_> {
    /// [`Probe::nearer`] of a shape without a formula (`local`: `p` in its frame).
    #[inline(never)]
    fn hull_nearer(&self, p: PVec, local: PVec, cut: f64) -> Option<f64> {
        let (a, e, r) = self.capsule;
        let reach = cut + r;
        if reach > 0.0 && (p - segment_point(p, a, e)).length_squared() >= reach * reach {
            return None;
        }
        let outside = (local - local.clamp(self.local_box.mins, self.local_box.maxs)).length_squared();
        if cut > 0.0 && outside >= cut * cut {
            return None;
        }
        // Separating-axis bounds (valid inside too): the point's height above the support
        // plane of the first measured point's axis (a dot product), then above the one along
        // the line from the shape's centre (one climb).
        if let Some((n, height)) = self.axis.get()
            && n.dot(local) - height >= cut
        {
            return None;
        }
        if let Some(map) = self.support()
            && let Some(u) = (local - self.local_box.center()).try_normalize()
            && u.dot(local - map.local_support_point_toward(u)) >= cut
        {
            return None;
        }
        let proj = self.project(p);
        let length = (self.pose.transform_point(proj.point) - p).length();
        let d = if proj.is_inside { -length } else { length };
        if self.axis.get().is_none()
            && let (Some(map), Some(n)) = (
                self.support(),
                ((local - proj.point) * d.signum()).try_normalize(),
            )
        {
            self.axis.set(Some((n, n.dot(map.local_support_point_toward(n)))));
        }
        (d < cut).then_some(d)
    }

    /// The rest of [`Probe::node`]'s bound for a shape without a formula: the box's gap to
    /// its support planes along the first measured point's axis and along the line from its
    /// centre (`local`: the box's centre in its frame).
    #[inline(never)]
    fn hull_node(&self, local: PVec, b: &Bounds, bound: f64, cut: f64) -> f64 {
        let back = &self.to_local.1;
        if let Some((n, height)) = self.axis.get() {
            let apart = n.dot(local) - b.spread(*back * -n) - height;
            if apart >= cut {
                return apart;
            }
        }
        match (self.support(), (local - self.local_box.center()).try_normalize()) {
            (Some(map), Some(u)) => {
                let apart = u.dot(local - map.local_support_point_toward(u)) - b.spread(*back * -u);
                bound.max(apart)
            }
            _ => bound,
        }
    }
}

/// parry's projection of the point `p` on `shape` (its frame) by GJK, as
/// `local_point_projection_on_support_map` starts it; `None` when `p` is inside.
fn outside_projection<G: SupportMap + ?Sized>(shape: &G, p: PVec) -> Option<PVec> {
    let (to, from) = (PPose::from_translation(-p), PPose::from_translation(p));
    let dir = p.try_normalize().unwrap_or(PVec::X);
    let simplex = &mut query::gjk::VoronoiSimplex::new();
    simplex.reset(query::gjk::CsoPoint::from_shapes(
        &from,
        shape,
        &query::gjk::ConstantOrigin,
        dir,
    ));
    query::gjk::project_origin(&to, shape, simplex)
}

/// The point of `hull`'s boundary nearest `p`, a point inside it (both in its frame): the
/// projection on the face plane nearest `p`.
fn inside_projection(hull: &parry3d_f64::shape::ConvexPolyhedron, p: PVec) -> PVec {
    let (points, around) = (hull.points(), hull.vertices_adj_to_face());
    let mut best = (f64::INFINITY, p);
    for f in hull.faces() {
        let on = points[around[f.first_vertex_or_edge as usize] as usize];
        let depth = f.normal.dot(on - p);
        if depth < best.0 {
            best = (depth, p + f.normal * depth);
        }
    }
    best.1
}

/// A primitive collider's signed distance to a point of its frame, from its formula (the
/// distance of parry's projection, to rounding).
#[derive(Clone, Copy, Debug)]
enum Primitive {
    Ball(f64),
    /// Segment ends and radius.
    Capsule(PVec, PVec, f64),
    /// Along y: half height, radius.
    Cylinder(f64, f64),
    /// Half extents.
    Cuboid(PVec),
}

impl Primitive {
    fn of(shape: &dyn Shape) -> Option<Self> {
        if let Some(b) = shape.as_ball() {
            Some(Primitive::Ball(b.radius))
        } else if let Some(c) = shape.as_capsule() {
            Some(Primitive::Capsule(c.segment.a, c.segment.b, c.radius))
        } else if let Some(c) = shape.as_cylinder() {
            Some(Primitive::Cylinder(c.half_height, c.radius))
        } else {
            shape.as_cuboid().map(|c| Primitive::Cuboid(c.half_extents))
        }
    }

    /// A lower bound of the signed distance over the points within `b`, its box's centre at
    /// `local` in the collider's frame (`back` maps that frame to `b`'s): the signed distance
    /// of a convex set is a convex function, so it lies above its tangent plane at the
    /// centre, `d(c) + n·(p − c) ≥ d(c) − spread(−back n)` (n its unit gradient,
    /// [`Bounds::spread`]); where the gradient is not unique (a point on a capsule's axis, a
    /// box's centre), `d(c) − |half|` (it is 1-Lipschitz).
    #[inline(always)]
    fn box_bound(self, local: PVec, back: &DMat3, b: &Bounds) -> f64 {
        let (d, n) = self.gradient(local);
        match n {
            Some(n) => d - b.spread(*back * -n),
            None => d - b.half().length(),
        }
    }

    /// The signed distance to the point `p` of its frame and its unit gradient there, if
    /// unique.
    #[inline(always)]
    fn gradient(self, p: PVec) -> (f64, Option<PVec>) {
        match self {
            Primitive::Ball(r) => {
                let (n, length) = p.normalize_and_length();
                (length - r, (length > 0.0).then_some(n))
            }
            Primitive::Capsule(a, e, r) => {
                let (n, length) = (p - segment_point(p, a, e)).normalize_and_length();
                (length - r, (length > 0.0).then_some(n))
            }
            Primitive::Cylinder(h, r) => {
                let rho = (p.x * p.x + p.z * p.z).sqrt();
                let (radial, axial) = (rho - r, p.y.abs() - h);
                let out = PVec::new(p.x / rho, 0.0, p.z / rho);
                let up = PVec::new(0.0, p.y.signum(), 0.0);
                if radial > 0.0 && axial > 0.0 {
                    let d = (radial * radial + axial * axial).sqrt();
                    (d, Some((out * radial + up * axial) / d))
                } else if radial > axial {
                    (radial, (rho > 0.0).then_some(out))
                } else if axial > radial {
                    (axial, (p.y != 0.0).then_some(up))
                } else {
                    (radial, None)
                }
            }
            Primitive::Cuboid(half) => {
                let q = p.abs() - half;
                let outside = q.max(PVec::ZERO);
                let length = outside.length();
                if length > 0.0 {
                    (length, Some(outside * p.signum() / length))
                } else {
                    let m = q.max_element();
                    let axis = q.cmpeq(PVec::splat(m));
                    // One face nearest: its normal; else (an edge, a corner, the centre) none.
                    if axis.bitmask().count_ones() == 1 && p.abs().max_element() > 0.0 {
                        let unit = PVec::select(axis, p.signum(), PVec::ZERO);
                        (m, Some(unit))
                    } else {
                        (m, None)
                    }
                }
            }
        }
    }

    #[inline]
    fn distance(self, p: PVec) -> f64 {
        match self {
            Primitive::Ball(r) => p.length() - r,
            Primitive::Capsule(a, e, r) => (p - segment_point(p, a, e)).length() - r,
            Primitive::Cylinder(h, r) => {
                let (radial, axial) = ((p.x * p.x + p.z * p.z).sqrt() - r, p.y.abs() - h);
                if radial > 0.0 && axial > 0.0 {
                    (radial * radial + axial * axial).sqrt()
                } else {
                    radial.max(axial)
                }
            }
            Primitive::Cuboid(half) => {
                let q = p.abs() - half;
                q.max(PVec::ZERO).length() + q.max_element().min(0.0)
            }
        }
    }
}

/// The contact of collider `c` at `pose` (base frame) and the inflated points of `cloud` at
/// `cloud_pose`, if nearer than `limit` (signed, m): obstacle first, as parry's contacts
/// (points, normal from the cloud toward the link, distance), with the point's index in the
/// cloud. Else `Err` with a lower bound (≥ `limit`) of the distance. `start`: a point of the
/// cloud likely near (the pair's last), to prune from.
pub(crate) fn cloud_contact(
    c: &Collider,
    pose: &PPose,
    cloud: &Cloud,
    cloud_pose: &PPose,
    limit: f64,
    start: Option<usize>,
) -> Result<(query::Contact, usize), f64> {
    let r = cloud.radius();
    let relative = cloud_pose.inv_mul(pose);
    let probe = ColliderProbe::new(c, relative);
    let (index, _) = cloud
        .nearest(&probe, limit + r, start)
        .map_err(|bound| bound - r)?;
    let p = cloud.points()[index];
    let proj = probe.project(p);
    let q = relative.transform_point(proj.point);
    let centre = relative.transform_point(c.sphere.0);
    let (normal, depth) = direction(q - p, proj.is_inside, centre - p);
    let on_cloud = p + normal * r;
    let contact = query::Contact::new(
        cloud_pose.transform_point(on_cloud),
        pose.transform_point(proj.point),
        cloud_pose.rotation * normal,
        cloud_pose.rotation * -normal,
        depth - r,
    );
    Ok((contact, index))
}

/// The unit normal from a cloud point toward the link and the signed distance between them,
/// from `gap` (the link's surface point minus the cloud point), whether the cloud point is
/// inside the link, and `fallback` (toward the link's centre) where the point is on the
/// surface.
fn direction(gap: PVec, inside: bool, fallback: PVec) -> (PVec, f64) {
    let (n, length) = gap.normalize_and_length();
    if length > 1e-12 {
        if inside { (-n, -length) } else { (n, length) }
    } else {
        (fallback.try_normalize().unwrap_or(PVec::Z), 0.0)
    }
}

/// The projection of the base-frame point `x` on the inflated points of `cloud` at
/// `cloud_pose` (base frame), parry's `project_point` with `solid`: a point inside a ball is
/// its own projection. `None` when no point is within `limit` of `x` (m).
pub(crate) fn cloud_projection(
    cloud: &Cloud,
    cloud_pose: &PPose,
    x: PVec,
    limit: f64,
) -> Option<PointProjection> {
    let local = cloud_pose.inverse_transform_point(x);
    let (index, d) = cloud
        .nearest(&PointProbe(local), limit + cloud.radius(), None)
        .ok()?;
    if d <= cloud.radius() {
        return Some(PointProjection::new(true, x));
    }
    let p = cloud.points()[index];
    let on = p + (local - p) * (cloud.radius() / d);
    Some(PointProjection::new(false, cloud_pose.transform_point(on)))
}

#[cfg(test)]
mod tests {
    use parry3d_f64::math::Rotation;
    use parry3d_f64::shape::SharedShape;

    use super::*;
    use crate::kinematics::LinkId;

    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
        fn vec(&mut self, scale: f64) -> PVec {
            PVec::new(self.next() - 0.5, self.next() - 0.5, self.next() - 0.5) * 2.0 * scale
        }
    }

    /// Every primitive and a convex hull of random points.
    fn colliders(rng: &mut Rng) -> Vec<Collider> {
        let hull_points: Vec<PVec> = (0..60)
            .map(|_| {
                let v = rng.vec(1.0);
                PVec::new(v.x * 0.05, v.y * 0.05, v.z * 0.15)
            })
            .collect();
        [
            SharedShape::cuboid(0.05, 0.08, 0.12),
            SharedShape::cylinder(0.1, 0.04),
            SharedShape::capsule_z(0.12, 0.05),
            SharedShape::ball(0.07),
            SharedShape::convex_hull(&hull_points).unwrap(),
        ]
        .into_iter()
        .map(|s| Collider::new(LinkId(0), crate::spatial::screw::Pose::identity(), s))
        .collect()
    }

    /// A hull's projection of a point (its own GJK outside, its nearest face plane inside)
    /// is parry's (GJK, EPA inside) to 1e-12, for points inside and around random hulls with
    /// and without an edge index.
    #[test]
    fn a_hulls_projection_is_parrys_inside_and_out() {
        let mut rng = Rng(41);
        let mut inside = 0;
        for vertices in [12, 60, 400] {
            let hull_points: Vec<PVec> = (0..vertices)
                .map(|_| rng.vec(1.0) * PVec::new(0.05, 0.08, 0.15))
                .collect();
            let shape = SharedShape::convex_hull(&hull_points).unwrap();
            let c = Collider::new(LinkId(0), crate::spatial::screw::Pose::identity(), shape);
            let probe = ColliderProbe::new(&c, PPose::IDENTITY);
            for _ in 0..400 {
                let p = rng.vec(0.12);
                let ours = probe.project(p);
                let theirs = c.shape.project_local_point(p, false);
                assert_eq!(ours.is_inside, theirs.is_inside, "{p:?}");
                assert!(
                    (ours.point - theirs.point).length() < 1e-12,
                    "{p:?}: {ours:?} vs {theirs:?}"
                );
                inside += usize::from(ours.is_inside);
            }
        }
        assert!(inside > 100, "{inside} points inside");
    }

    /// The probe's bound of every node of the tree is at most the exact distance of each of
    /// the node's points: clouds filling a box and clouds on surfaces (a tilted plane patch,
    /// a ball's surface: thin slabs), every collider at random poses near, in and off them.
    #[test]
    fn a_nodes_bound_is_below_each_of_its_points() {
        let mut rng = Rng(23);
        let colliders = colliders(&mut rng);
        let tilt = Rotation::from_scaled_axis(PVec::new(0.4, -0.7, 0.2));
        let clouds: Vec<Vec<[f64; 3]>> = vec![
            (0..4000).map(|_| rng.vec(0.2).to_array()).collect(),
            (0..4000)
                .map(|_| {
                    let v = rng.vec(0.25);
                    (tilt * PVec::new(v.x, v.y, v.z * 0.01)).to_array()
                })
                .collect(),
            (0..4000)
                .map(|_| (rng.vec(1.0).normalize_or(PVec::X) * 0.15).to_array())
                .collect(),
        ];
        let mut checked = 0usize;
        for (ki, points) in clouds.iter().enumerate() {
            let cloud = Cloud::new("cloud", points, 0.005, points.len()).unwrap();
            let subtrees = cloud.subtrees();
            for (ci, c) in colliders.iter().enumerate() {
                for k in 0..6 {
                    // Its pose in the cloud's frame: within 0.1 m of the middle, then farther.
                    let relative = PPose::from_parts(
                        rng.vec(0.1 + 0.1 * k as f64),
                        Rotation::from_scaled_axis(rng.vec(2.0)),
                    );
                    let probe = ColliderProbe::new(c, relative);
                    for (b, pts) in &subtrees {
                        let bound = probe.node(b, f64::INFINITY);
                        let nearest = pts
                            .iter()
                            .filter_map(|p| probe.nearer(*p, f64::INFINITY))
                            .fold(f64::INFINITY, f64::min);
                        assert!(
                            bound <= nearest + 1e-12,
                            "cloud {ki}, collider {ci}, pose {k}: bound {bound} above {nearest}"
                        );
                        checked += 1;
                    }
                }
            }
        }
        assert!(checked > 10_000, "{checked} nodes checked");
    }

    /// Random clouds of 10³–10⁵ points in a box around each collider (some inside it, so
    /// penetrations too), the collider and the cloud at random poses: the cloud's contact
    /// equals the brute-force nearest inflated point — parry's own contact of the collider
    /// and a ball at every point, cold — in distance, both witness points and the normal, to
    /// 1e-12; started from another point (a warm start), the same contact.
    #[test]
    fn the_cloud_contact_is_the_brute_force_nearest_ball() {
        let mut rng = Rng(7);
        let colliders = colliders(&mut rng);
        let mut compared = [0usize; 2];
        for (trial, n) in [1000, 3000, 10_000, 30_000, 100_000].into_iter().enumerate() {
            let radius = 0.002 + 0.01 * rng.next();
            let spread = 0.15 + 0.2 * rng.next();
            let points: Vec<[f64; 3]> = (0..n)
                .map(|_| {
                    let v = rng.vec(spread);
                    [v.x, v.y, v.z]
                })
                .collect();
            let cloud = Cloud::new("cloud", &points, radius, n).unwrap();
            let ball = SharedShape::ball(radius);
            for (ci, c) in colliders.iter().enumerate() {
                for k in 0..4 {
                    let cloud_pose =
                        PPose::from_parts(rng.vec(0.5), Rotation::from_scaled_axis(rng.vec(2.0)));
                    // The collider near the cloud's middle, or 0.1–0.3 m off it.
                    let off = if k % 2 == 0 {
                        0.0
                    } else {
                        spread + 0.1 + 0.2 * rng.next()
                    };
                    let local = PPose::from_parts(
                        rng.vec(0.05) + PVec::X * off,
                        Rotation::from_scaled_axis(rng.vec(2.0)),
                    );
                    let pose = cloud_pose * local;
                    let ours = cloud_contact(c, &pose, &cloud, &cloud_pose, f64::MAX / 4.0, None)
                        .unwrap()
                        .0;
                    // Started from any point (a stale warm start), the same contact.
                    let started =
                        cloud_contact(c, &pose, &cloud, &cloud_pose, f64::MAX / 4.0, Some(k * 7919 % n))
                            .unwrap()
                            .0;
                    assert_eq!(ours, started, "started from point {}", k * 7919 % n);
                    let brute = points
                        .iter()
                        .map(|p| {
                            let at = PPose::from_translation(cloud_pose.transform_point(PVec::from(*p)));
                            query::contact(&at, ball.as_ref(), &pose, c.shape.as_ref(), f64::MAX / 4.0)
                                .unwrap()
                                .unwrap()
                        })
                        .min_by(|a, b| a.dist.total_cmp(&b.dist))
                        .unwrap();
                    let what = format!("trial {trial} ({n} points), collider {ci}, pose {k}");
                    assert!(
                        (ours.dist - brute.dist).abs() < 1e-12,
                        "{what}: {} vs {}",
                        ours.dist,
                        brute.dist
                    );
                    for (a, b) in [
                        (ours.point1, brute.point1),
                        (ours.point2, brute.point2),
                        (ours.normal1, brute.normal1),
                    ] {
                        assert!((a - b).length() < 1e-12, "{what}: {a:?} vs {b:?}");
                    }
                    compared[usize::from(ours.dist < 0.0)] += 1;
                }
            }
        }
        assert!(
            compared[0] > 20 && compared[1] > 5,
            "apart, penetrating: {compared:?}"
        );
    }

    /// With a limit below the nearest point, the bound returned is at least the limit and
    /// at most the true distance.
    #[test]
    fn beyond_the_limit_the_bound_is_a_lower_bound() {
        let mut rng = Rng(19);
        let colliders = colliders(&mut rng);
        let points: Vec<[f64; 3]> = (0..20_000)
            .map(|_| {
                let v = rng.vec(0.3);
                [v.x + 1.0, v.y, v.z]
            })
            .collect();
        let cloud = Cloud::new("cloud", &points, 0.01, points.len()).unwrap();
        for c in &colliders {
            for _ in 0..20 {
                let pose = PPose::from_parts(rng.vec(0.3), Rotation::from_scaled_axis(rng.vec(2.0)));
                let exact = cloud_contact(c, &pose, &cloud, &PPose::IDENTITY, f64::MAX / 4.0, None)
                    .unwrap()
                    .0
                    .dist;
                let limit = exact * 0.6;
                let bound = cloud_contact(c, &pose, &cloud, &PPose::IDENTITY, limit, None).unwrap_err();
                assert!(
                    bound >= limit && bound <= exact + 1e-12,
                    "{limit} ≤ {bound} ≤ {exact}"
                );
            }
        }
    }
}
