//! Point-cloud obstacles: a sensor's points, each inflated by a radius (its noise and voxel
//! size), indexed so that the nearest inflated point to a link collider comes from a bounded
//! branch-and-bound query, not a scan of every point.
//!
//! The index: the points sorted along a Morton (Z-order) curve of their bounding box — a
//! radix sort in preallocated buffers — and a binary tree of bounding boxes over that order
//! split where the codes' highest differing bit changes (a linear BVH: every node an octree
//! cell of the points, down to leaves of at most [`LEAF`] points), nodes in depth-first order
//! (a node's first child next to it). Building it is linear in the points and allocates
//! nothing within the capacity fixed at construction, so a sensor's cloud can be replaced
//! every tick.
//!
//! Each node also keeps a slab across the surface its points sample (the normal of their
//! covariance's least spread, fitted at the leaves from the points' moments and at inner
//! nodes from their children's), so that a patch of a surface oblique to the axes, whose box
//! is thick, is still bounded as thin.
//!
//! The query walks the tree nearer child first and prunes every node whose lower bound is no
//! nearer than the best point found (the probe's: for a primitive collider its tangent plane
//! at the box's centre, the distance being convex; for a hull separating axes; each with the
//! node's extent along the axis from its box and slab). A leaf's points are measured by the
//! collider's formula or its own point projection (parry's), which gives the exact distance.
//! The nearest point is the one a scan would find (up to ties), at the same distance.

use parry3d_f64::bounding_volume::Aabb;
use parry3d_f64::math::Vector as PVec;

use super::shape::GeometryError;

/// Points per leaf of the tree.
pub const LEAF: usize = 32;

/// The most points a cloud may hold (its indices are 32-bit).
pub const MAX_POINTS: usize = 1 << 31;

/// A point cloud in its obstacle's frame, each point inflated by `radius`, with its index.
#[derive(Debug)]
pub struct Cloud {
    radius: f64,
    capacity: usize,
    /// The points in Morton order.
    points: Vec<PVec>,
    /// Sort keys `morton << 32 | input index`, and the radix sort's second buffer.
    keys: Vec<u64>,
    spare: Vec<u64>,
    /// The tree, depth first (`nodes[0]` the root).
    nodes: Vec<Node>,
}

/// A node of the tree: where its points lie, the first point of its subtree (`lo`), and for a
/// leaf its points (`first`, `count` > 0), for an inner node its second child (`first`; the
/// first child is the next node) and `count` 0.
#[derive(Clone, Copy, Debug)]
struct Node {
    bounds: Bounds,
    lo: u32,
    first: u32,
    count: u32,
}

/// Where a node's points lie: in a box and in a slab `low ≤ normal·(p − centre) ≤ high`
/// across the surface they sample (the normal fitted to them), thin where the box is not: a
/// patch of a surface oblique to the axes. Both are padded by a few ulps of their scale, so
/// rounding never puts a point outside.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Bounds {
    centre: PVec,
    half: PVec,
    normal: PVec,
    low: f64,
    high: f64,
}

impl Bounds {
    /// The box's centre.
    pub fn center(&self) -> PVec {
        self.centre
    }

    /// The box's half extents.
    pub fn half(&self) -> PVec {
        self.half
    }

    /// The box.
    pub fn aabb(&self) -> Aabb {
        Aabb::new(self.centre - self.half, self.centre + self.half)
    }

    /// An upper bound of `u·(p − c)` over the points `p` (`c` the box's centre): the box's,
    /// or the slab's along `u`'s part along the normal plus the box's along the rest,
    /// whichever is smaller.
    #[inline(always)]
    pub fn spread(&self, u: PVec) -> f64 {
        let boxed = u.abs().dot(self.half);
        let a = u.dot(self.normal);
        let along = a * if a >= 0.0 { self.high } else { self.low };
        boxed.min(along + (u - self.normal * a).abs().dot(self.half))
    }

    /// The distance from `x` to the box and slab (a lower bound of a point's distance).
    fn distance(&self, x: PVec) -> f64 {
        let d = x - self.centre;
        let boxed = (d.abs() - self.half).max(PVec::ZERO).length();
        let h = self.normal.dot(d);
        boxed.max(self.low - h).max(h - self.high)
    }

    /// The box from `mins` to `maxs` and the slab of `normal` from `low` to `high` (about the
    /// origin), padded.
    fn padded(mins: PVec, maxs: PVec, normal: PVec, (low, high): (f64, f64)) -> Self {
        let (centre, half) = ((mins + maxs) * 0.5, (maxs - mins) * 0.5);
        let eps = (centre.abs().max_element() + half.max_element()) * f64::EPSILON * 4.0;
        let s = normal.dot(centre);
        Bounds {
            centre,
            half: half + PVec::splat(eps),
            normal,
            low: low - s - eps,
            high: high - s + eps,
        }
    }

    /// The bounds of `points` (not empty), the slab's normal the covariance's least direction.
    fn of_points(points: &[PVec]) -> (Self, Moments) {
        let mut moments = Moments::default();
        let (mut mins, mut maxs) = (points[0], points[0]);
        for p in points {
            (mins, maxs) = (lesser(mins, *p), greater(maxs, *p));
            moments.add(*p);
        }
        let normal = moments.normal(maxs - mins);
        let (mut low, mut high) = (f64::INFINITY, f64::NEG_INFINITY);
        for p in points {
            let h = normal.dot(*p);
            (low, high) = (if h < low { h } else { low }, if h > high { h } else { high });
        }
        (Bounds::padded(mins, maxs, normal, (low, high)), moments)
    }

    /// The bounds of two children's points together, the slab's normal fitted to the union
    /// (`moments`), its extent from the children's bounds.
    fn union(a: &Bounds, b: &Bounds, moments: &Moments) -> Self {
        let (mins, maxs) = (
            (a.centre - a.half).min(b.centre - b.half),
            (a.centre + a.half).max(b.centre + b.half),
        );
        let normal = moments.normal(maxs - mins);
        let range = |c: &Bounds| {
            let h = normal.dot(c.centre);
            (h - c.spread(-normal), h + c.spread(normal))
        };
        let ((la, ha), (lb, hb)) = (range(a), range(b));
        Bounds::padded(mins, maxs, normal, (la.min(lb), ha.max(hb)))
    }
}

/// The count, sum and sum of outer products of a node's points (about the origin: the
/// cloud's coordinates are of the scene's scale).
#[derive(Clone, Copy, Debug, Default)]
struct Moments {
    n: f64,
    sum: PVec,
    /// xx, yy, zz, xy, xz, yz.
    outer: [f64; 6],
}

impl Moments {
    fn add(&mut self, p: PVec) {
        self.n += 1.0;
        self.sum += p;
        let o = &mut self.outer;
        o[0] += p.x * p.x;
        o[1] += p.y * p.y;
        o[2] += p.z * p.z;
        o[3] += p.x * p.y;
        o[4] += p.x * p.z;
        o[5] += p.y * p.z;
    }

    fn merged(&self, other: &Moments) -> Self {
        let mut outer = self.outer;
        outer.iter_mut().zip(other.outer).for_each(|(a, b)| *a += b);
        Moments {
            n: self.n + other.n,
            sum: self.sum + other.sum,
            outer,
        }
    }

    /// The covariance's direction of least spread, as the largest cross product of two of
    /// its rows (exact for points on a plane, near it for a thin patch); the thinnest axis of
    /// the points' `extent` when they span no plane. Any unit vector gives true bounds: this
    /// one makes the slab thin.
    fn normal(&self, extent: PVec) -> PVec {
        let m = self.sum / self.n;
        let o = self.outer;
        let inv = 1.0 / self.n;
        let (xx, yy, zz) = (
            o[0] * inv - m.x * m.x,
            o[1] * inv - m.y * m.y,
            o[2] * inv - m.z * m.z,
        );
        let (xy, xz, yz) = (
            o[3] * inv - m.x * m.y,
            o[4] * inv - m.x * m.z,
            o[5] * inv - m.y * m.z,
        );
        let (r0, r1, r2) = (
            PVec::new(xx, xy, xz),
            PVec::new(xy, yy, yz),
            PVec::new(xz, yz, zz),
        );
        let (a, b, c) = (r0.cross(r1), r0.cross(r2), r1.cross(r2));
        let (la, lb, lc) = (a.length_squared(), b.length_squared(), c.length_squared());
        let (best, l2) = if la >= lb && la >= lc {
            (a, la)
        } else if lb >= lc {
            (b, lb)
        } else {
            (c, lc)
        };
        let scale = xx + yy + zz;
        if l2 > 1e-18 * (scale * scale) * (scale * scale) {
            return best / l2.sqrt();
        }
        let e = extent;
        if e.x <= e.y && e.x <= e.z {
            PVec::X
        } else if e.y <= e.z {
            PVec::Y
        } else {
            PVec::Z
        }
    }
}

/// A point given as `[x, y, z]` or `Point3<f64>`.
pub trait Xyz {
    /// Its coordinates.
    fn xyz(&self) -> [f64; 3];
}

impl Xyz for [f64; 3] {
    fn xyz(&self) -> [f64; 3] {
        *self
    }
}

impl Xyz for nalgebra::Point3<f64> {
    fn xyz(&self) -> [f64; 3] {
        [self.x, self.y, self.z]
    }
}

impl Clone for Cloud {
    fn clone(&self) -> Self {
        let mut c = Cloud {
            radius: self.radius,
            capacity: self.capacity,
            points: Vec::with_capacity(self.capacity),
            keys: Vec::with_capacity(self.capacity),
            spare: Vec::with_capacity(self.capacity),
            nodes: Vec::with_capacity(self.nodes.capacity()),
        };
        c.clone_from(self);
        c
    }

    /// Copies `source`'s points and index into this cloud's storage: no allocation when
    /// this cloud's capacity holds them (a clone's does).
    fn clone_from(&mut self, source: &Self) {
        self.radius = source.radius;
        self.capacity = self.capacity.max(source.capacity);
        self.points.clone_from(&source.points);
        self.nodes.clone_from(&source.nodes);
        self.keys.clear();
        self.spare.clear();
    }
}

/// Something whose distance to the cloud's points is asked ([`Cloud::nearest`]): lower bounds
/// for a box and for a point, and the exact distance to a point (signed: negative inside).
pub(crate) trait Probe {
    /// A lower bound of [`Probe::nearer`]'s distance over every point within `b` (never
    /// called on an empty node); it may stop refining once the bound reaches `cut`.
    fn node(&self, b: &Bounds, cut: f64) -> f64;
    /// The exact signed distance to `p` if it is below `cut` (cheap tests first).
    fn nearer(&self, p: PVec, cut: f64) -> Option<f64>;
}

/// A bare point as a probe: the distance from `0` to the cloud's points.
pub(crate) struct PointProbe(pub PVec);

impl Probe for PointProbe {
    fn node(&self, b: &Bounds, _: f64) -> f64 {
        b.distance(self.0)
    }
    fn nearer(&self, p: PVec, cut: f64) -> Option<f64> {
        let d = (p - self.0).length();
        (d < cut).then_some(d)
    }
}

impl Cloud {
    /// A cloud of `points` (obstacle frame, `[x, y, z]`) with room for `capacity`. `owner`
    /// names the obstacle in errors: a radius that is not positive and finite, a capacity of
    /// 0 or beyond [`MAX_POINTS`], and what [`Cloud::set`] refuses.
    pub fn new(
        owner: &str,
        points: &[impl Xyz],
        radius: f64,
        capacity: usize,
    ) -> Result<Self, GeometryError> {
        if !(radius.is_finite() && radius > 0.0) {
            return Err(GeometryError::BadSize {
                obstacle: owner.to_string(),
                what: "point radius",
                value: radius,
            });
        }
        if points.is_empty() {
            return Err(GeometryError::EmptyCloud {
                obstacle: owner.to_string(),
            });
        }
        if capacity == 0 || capacity > MAX_POINTS {
            return Err(GeometryError::BadCapacity {
                obstacle: owner.to_string(),
                capacity,
            });
        }
        let mut cloud = Cloud {
            radius,
            capacity,
            points: Vec::with_capacity(capacity),
            keys: Vec::with_capacity(capacity),
            spare: Vec::with_capacity(capacity),
            // A leaf per point at worst.
            nodes: Vec::with_capacity(2 * capacity),
        };
        cloud.set(owner, points)?;
        Ok(cloud)
    }

    /// Replaces the points and rebuilds the index in the preallocated storage (no allocation).
    /// Refuses, by `owner`'s name and leaving the cloud as it was, an empty slice, more points
    /// than the capacity, and a coordinate that is not finite (naming the point).
    pub fn set(&mut self, owner: &str, points: &[impl Xyz]) -> Result<(), GeometryError> {
        if points.is_empty() {
            return Err(GeometryError::EmptyCloud {
                obstacle: owner.to_string(),
            });
        }
        if points.len() > self.capacity {
            return Err(GeometryError::OverCapacity {
                obstacle: owner.to_string(),
                count: points.len(),
                capacity: self.capacity,
            });
        }
        // One pass: the first point that is not finite, and the box.
        let first = vector(&points[0]);
        let (mut lo, mut hi) = (first, first);
        for (index, p) in points.iter().enumerate() {
            let v = vector(p);
            if !v.is_finite() {
                return Err(GeometryError::BadPoint {
                    obstacle: owner.to_string(),
                    index,
                    point: p.xyz(),
                });
            }
            (lo, hi) = (lesser(lo, v), greater(hi, v));
        }
        // 10 bits of each coordinate within the box, interleaved.
        let scale = (hi - lo).max(PVec::splat(1e-300)).recip() * 1023.0;
        self.keys.clear();
        self.keys.extend(points.iter().enumerate().map(|(i, p)| {
            let cell = lesser(greater((vector(p) - lo) * scale, PVec::ZERO), PVec::splat(1023.0));
            morton(cell) << 32 | i as u64
        }));
        radix_sort(&mut self.keys, &mut self.spare);
        self.points.clear();
        self.points.extend(
            self.keys
                .iter()
                .map(|k| vector(&points[(k & 0xffff_ffff) as usize])),
        );
        self.nodes.clear();
        build(&mut self.nodes, &self.keys, &self.points, 0, self.points.len());
        Ok(())
    }

    /// The points (obstacle frame), in the index's order (not the order given).
    pub fn points(&self) -> &[PVec] {
        &self.points
    }

    /// How many points it holds.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether it holds no points (never, once built).
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The most points it takes without allocating.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// The radius each point is inflated by.
    pub fn radius(&self) -> f64 {
        self.radius
    }

    /// The box of the inflated points (obstacle frame).
    pub fn aabb(&self) -> Aabb {
        let b = self.nodes[0].bounds.aabb();
        Aabb::new(
            b.mins - PVec::splat(self.radius),
            b.maxs + PVec::splat(self.radius),
        )
    }

    /// The point nearest `probe` (its index in [`Cloud::points`] and the exact distance) if
    /// one is nearer than `limit`; else `Err` with a lower bound (≥ `limit`) of every point's
    /// distance. Branch and bound over the tree, nearer child first, from `start`'s distance
    /// when a point index is given (the one found last time: only nearer points are looked
    /// for, and a tie stays with it); no allocation.
    pub(crate) fn nearest(
        &self,
        probe: &impl Probe,
        limit: f64,
        start: Option<usize>,
    ) -> Result<(usize, f64), f64> {
        let mut best: Option<(usize, f64)> = None;
        let mut cut = limit;
        // The smallest bound of what was pruned or measured without beating `limit`.
        let mut floor = f64::INFINITY;
        // Depth first; the tree is at most 30 Morton bits plus 31 halvings deep, and a path
        // from the root adds at most one node a level.
        let mut stack = [(0usize, 0.0f64); 128];
        let mut top = 0;
        match start.filter(|&i| i < self.points.len()) {
            // A likely near point first, then the way down to its leaf with each sibling
            // left for later (deepest on top): only what beats it is searched for, and the
            // bounds of the path's own nodes are not needed.
            Some(i) => {
                if let Some(d) = probe.nearer(self.points[i], cut) {
                    best = Some((i, d));
                    cut = d;
                }
                let mut node = 0;
                while self.nodes[node].count == 0 {
                    let (a, b) = (node + 1, self.nodes[node].first as usize);
                    let (on, off) = if i < self.nodes[b].lo as usize {
                        (a, b)
                    } else {
                        (b, a)
                    };
                    let bound = probe.node(&self.nodes[off].bounds, cut);

                    if bound < cut {
                        stack[top] = (off, bound);
                        top += 1;
                    } else {
                        floor = floor.min(bound);
                    }
                    node = on;
                }
                stack[top] = (node, f64::NEG_INFINITY);
            }
            None => stack[top] = (0, probe.node(&self.nodes[0].bounds, cut)),
        }
        top += 1;
        while top > 0 {
            top -= 1;
            let (node, bound) = stack[top];
            if bound >= cut {
                floor = floor.min(bound);
                continue;
            }
            let Node { first, count, .. } = self.nodes[node];
            if count > 0 {
                let (first, last) = (first as usize, (first + count) as usize);
                for (i, p) in self.points[first..last].iter().enumerate() {
                    match probe.nearer(*p, cut) {
                        Some(d) => {
                            best = Some((first + i, d));
                            cut = d;
                        }
                        None => floor = floor.min(cut),
                    }
                }
                continue;
            }
            let (a, b) = (node + 1, first as usize);
            let (ba, bb) = (
                probe.node(&self.nodes[a].bounds, cut),
                probe.node(&self.nodes[b].bounds, cut),
            );
            // Farther pushed first, nearer popped next.
            let ((near, bn), (far, bf)) = if ba <= bb {
                ((a, ba), (b, bb))
            } else {
                ((b, bb), (a, ba))
            };
            for (n, bound) in [(far, bf), (near, bn)] {
                if bound < cut {
                    stack[top] = (n, bound);
                    top += 1;
                } else {
                    floor = floor.min(bound);
                }
            }
        }
        best.ok_or(floor)
    }

    /// Every node's bounds and its subtree's points (for tests of [`Probe::node`]).
    #[cfg(test)]
    pub(crate) fn subtrees(&self) -> Vec<(Bounds, &[PVec])> {
        (0..self.nodes.len())
            .map(|i| (self.nodes[i].bounds, &self.points[self.subtree(i)]))
            .collect()
    }

    /// The points of node `i`'s subtree.
    #[cfg(test)]
    fn subtree(&self, i: usize) -> std::ops::Range<usize> {
        let n = self.nodes[i];
        if n.count > 0 {
            n.first as usize..(n.first + n.count) as usize
        } else {
            n.lo as usize..self.subtree(n.first as usize).end
        }
    }
}

/// The componentwise smaller of `a` and `b` (either where they are not ordered: the build's
/// points are finite, and this is one instruction where `f64::min`'s NaN rule is three).
#[inline(always)]
fn lesser(a: PVec, b: PVec) -> PVec {
    PVec::select(a.cmplt(b), a, b)
}

/// The componentwise larger of `a` and `b` (as [`lesser`]).
#[inline(always)]
fn greater(a: PVec, b: PVec) -> PVec {
    PVec::select(a.cmpgt(b), a, b)
}

/// A point as parry's vector.
fn vector(p: &impl Xyz) -> PVec {
    let [x, y, z] = p.xyz();
    PVec::new(x, y, z)
}

/// Appends the subtree of the Morton-sorted `points[lo..hi]` (`keys` their sort keys) to
/// `nodes`, depth first, split where the codes' highest differing bit changes (at the middle
/// when they are all one code); returns its bounds and its points' moments.
fn build(nodes: &mut Vec<Node>, keys: &[u64], points: &[PVec], lo: usize, hi: usize) -> (Bounds, Moments) {
    let at = nodes.len();
    nodes.push(Node {
        // Set once the subtree is built.
        bounds: Bounds {
            centre: PVec::ZERO,
            half: PVec::ZERO,
            normal: PVec::X,
            low: 0.0,
            high: 0.0,
        },
        lo: lo as u32,
        first: lo as u32,
        count: (hi - lo) as u32,
    });
    if hi - lo <= LEAF {
        let (bounds, moments) = Bounds::of_points(&points[lo..hi]);
        nodes[at].bounds = bounds;
        return (bounds, moments);
    }
    let (a, b) = (keys[lo] >> 32, keys[hi - 1] >> 32);
    let split = if a == b {
        (lo + hi) / 2
    } else {
        let bit = 63 - (a ^ b).leading_zeros();
        lo + keys[lo..hi].partition_point(|k| (k >> 32) >> bit & 1 == 0)
    };
    let (left, ml) = build(nodes, keys, points, lo, split);
    let second = nodes.len();
    let (right, mr) = build(nodes, keys, points, split, hi);
    let moments = ml.merged(&mr);
    let bounds = Bounds::union(&left, &right, &moments);
    nodes[at] = Node {
        bounds,
        lo: lo as u32,
        first: second as u32,
        count: 0,
    };
    (bounds, moments)
}

/// The low 10 bits of `v` spread to every third bit (a Morton code's one axis).
const fn spread(v: u64) -> u64 {
    let mut x = v & 0x3ff;
    x = (x | x << 16) & 0x0300_00ff;
    x = (x | x << 8) & 0x0300_f00f;
    x = (x | x << 4) & 0x030c_30c3;
    x = (x | x << 2) & 0x0924_9249;
    x
}

/// [`spread`] of every 10-bit value.
static SPREAD: [u32; 1024] = {
    let mut table = [0u32; 1024];
    let mut i = 0;
    while i < 1024 {
        table[i] = spread(i as u64) as u32;
        i += 1;
    }
    table
};

/// The Morton code of a cell (each coordinate in `0..1024`, as a float).
#[inline(always)]
fn morton(cell: PVec) -> u64 {
    let axis = |x: f64| SPREAD[(x as i32 as usize) & 1023] as u64;
    axis(cell.x) | axis(cell.y) << 1 | axis(cell.z) << 2
}

/// Sorts `keys` by their bits 32–61 (the Morton code), stable, in three passes of 10 bits
/// through `spare` (resized within its capacity).
fn radix_sort(keys: &mut Vec<u64>, spare: &mut Vec<u64>) {
    spare.clear();
    spare.resize(keys.len(), 0);
    for shift in [32, 42, 52] {
        let mut count = [0usize; 1024];
        for k in keys.iter() {
            count[((k >> shift) & 1023) as usize] += 1;
        }
        let mut sum = 0;
        for c in count.iter_mut() {
            let n = *c;
            *c = sum;
            sum += n;
        }
        for &k in keys.iter() {
            let bucket = ((k >> shift) & 1023) as usize;
            spare[count[bucket]] = k;
            count[bucket] += 1;
        }
        std::mem::swap(keys, spare);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn random_points(n: usize, seed: u64) -> Vec<[f64; 3]> {
        let mut s = seed;
        let mut next = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        (0..n)
            .map(|_| [next() - 0.5, 2.0 * next() - 1.0, next()])
            .collect()
    }

    /// The sort is a permutation ordered by Morton code, every leaf box holds its points and
    /// every node box its children's, and every node's slab holds its subtree's points.
    #[test]
    fn the_index_holds_every_point_once_in_its_boxes() {
        let input = random_points(1000, 3);
        let c = Cloud::new("c", &input, 0.01, 1500).unwrap();
        let mut ours: Vec<[u64; 3]> = c
            .points()
            .iter()
            .map(|p| [p.x, p.y, p.z].map(f64::to_bits))
            .collect();
        let mut theirs: Vec<[u64; 3]> = input.iter().map(|p| p.map(f64::to_bits)).collect();
        ours.sort();
        theirs.sort();
        assert_eq!(ours, theirs);
        assert!(c.keys.windows(2).all(|w| w[0] >> 32 <= w[1] >> 32));
        // Every point in one leaf, within its box; every node's box holds its children's.
        let mut seen = vec![0; c.len()];
        for (i, n) in c.nodes.iter().enumerate() {
            if n.count > 0 {
                assert!(n.count as usize <= LEAF);
                for j in n.first..n.first + n.count {
                    seen[j as usize] += 1;
                    assert!(n.bounds.aabb().contains_local_point(c.points()[j as usize]));
                }
            } else {
                for child in [i + 1, n.first as usize] {
                    let (outer, b) = (n.bounds.aabb(), c.nodes[child].bounds.aabb());
                    let inside = outer.mins.cmple(b.mins).all() && b.maxs.cmple(outer.maxs).all();
                    assert!(inside, "node {i} does not hold {child}");
                }
            }
        }
        assert!(seen.iter().all(|&k| k == 1));
        assert!(c.nodes.len() < 2 * c.len());
        for (i, n) in c.nodes.iter().enumerate() {
            let b = &n.bounds;
            assert!((b.normal.length() - 1.0).abs() < 1e-12);
            for p in &c.points()[c.subtree(i)] {
                let h = b.normal.dot(*p - b.centre);
                assert!(
                    b.low <= h && h <= b.high,
                    "node {i}: {h} outside {}..{}",
                    b.low,
                    b.high
                );
            }
        }
    }

    /// The nearest point to random probes is the scan's, and with a limit below it the bound
    /// returned is a true lower bound at least the limit.
    #[test]
    fn the_nearest_point_is_the_scans() {
        let input = random_points(5000, 11);
        let c = Cloud::new("c", &input, 0.01, 5000).unwrap();
        for (k, q) in random_points(200, 5).iter().enumerate() {
            let x = PVec::new(q[0] * 3.0, q[1] * 2.0, q[2] * 3.0 - 1.0);
            let scan = c
                .points()
                .iter()
                .map(|p| (*p - x).length())
                .fold(f64::INFINITY, f64::min);
            let (i, d) = c.nearest(&PointProbe(x), f64::INFINITY, None).unwrap();
            assert_eq!(d, scan, "probe {k}");
            assert_eq!((c.points()[i] - x).length(), d);
            let bound = c.nearest(&PointProbe(x), scan * 0.5, None).unwrap_err();
            assert!(
                bound >= scan * 0.5 && bound <= scan,
                "probe {k}: {bound} vs {scan}"
            );
        }
    }

    #[test]
    fn bad_clouds_are_refused_by_name_and_leave_the_cloud_as_it_was() {
        let err = |r: Result<Cloud, GeometryError>| r.unwrap_err().to_string();
        assert!(
            err(Cloud::new("cam", &[] as &[[f64; 3]], 0.01, 10)).contains("`cam`: the point cloud is empty")
        );
        assert!(err(Cloud::new("cam", &[[0.0; 3]], 0.0, 10)).contains("point radius"));
        assert!(err(Cloud::new("cam", &[[0.0; 3]], 0.01, 0)).contains("capacity"));
        let e = err(Cloud::new("cam", &[[0.0; 3], [1.0, f64::NAN, 0.0]], 0.01, 10));
        assert!(e.contains("point 1") && e.contains("NaN"), "{e}");
        let mut c = Cloud::new("cam", &[[0.0; 3], [1.0, 0.0, 0.0]], 0.01, 2).unwrap();
        let e = c.set("cam", &[[0.0; 3]; 3]).unwrap_err().to_string();
        assert!(e.contains("3 points") && e.contains("capacity of 2"), "{e}");
        assert!(c.set("cam", &[[0.0, f64::INFINITY, 0.0]]).is_err());
        assert!(c.set("cam", &[] as &[[f64; 3]]).is_err());
        assert_eq!(c.len(), 2);
        let (i, d) = c
            .nearest(&PointProbe(PVec::new(2.0, 0.0, 0.0)), 9.0, None)
            .unwrap();
        assert_eq!((d, c.points()[i].x), (1.0, 1.0));
    }
}
