//! Support points of a convex hull by climbing its edges instead of scanning its vertices.
//!
//! parry's `ConvexPolyhedron` finds a support point (the vertex farthest along a direction)
//! by a scan of every vertex: a mesh link's hull has 100–1500, and GJK asks for a support
//! point of each shape at every iteration, so the scans were most of a mesh robot's tick.
//! On a convex polytope a vertex no edge neighbour of which is farther along the direction is
//! the farthest of all (a linear function has no local maximum on a polytope's edge graph that
//! is not global), so a walk along improving edges from a good start reaches the same vertex
//! in a few steps. [`HullIndex`] holds the hull's edge graph and a table of support vertices
//! of fixed directions (the start); [`Climb`] is the hull as a parry `SupportMap` that walks,
//! remembering its last vertex across the support calls of one query. Same points as the
//! scan (up to ties between vertices equally far), so the same distances.

use std::cell::Cell;
use std::sync::atomic::{AtomicU64, Ordering};

use parry3d_f64::math::Vector as PVec;
use parry3d_f64::shape::{ConvexPolyhedron, SupportMap};

/// A hull's edge graph and start table, built once at load.
#[derive(Clone, Debug)]
pub(crate) struct HullIndex {
    /// Which hull this is (unique per [`HullIndex::new`]; a clone has the same vertices).
    id: u64,
    /// The hull's vertices (its local frame), as parry's hull holds them.
    points: Vec<PVec>,
    /// The largest distance of a vertex from the centre of the vertices' bounding box.
    radius: f64,
    /// `neighbours[start[v]..start[v + 1]]`: the vertices one edge from `v`.
    start: Vec<u32>,
    neighbours: Vec<u32>,
    /// The coordinates of `neighbours`, side by side (the walk reads them in a row).
    around: Vec<PVec>,
    /// Support vertices of the 26 directions to a cube's faces, edges and corners.
    table: Vec<(PVec, u32)>,
}

impl HullIndex {
    /// The index of `hull`, or `None` for a hull too small to gain from one.
    pub(crate) fn new(hull: &ConvexPolyhedron) -> Option<Self> {
        let points = hull.points().to_vec();
        if points.len() < 16 || points.len() >= u32::MAX as usize {
            return None;
        }
        let mut adjacent: Vec<Vec<u32>> = vec![Vec::new(); points.len()];
        for e in hull.edges() {
            let [a, b] = e.vertices;
            if a != b && (a as usize) < points.len() && (b as usize) < points.len() {
                adjacent[a as usize].push(b);
                adjacent[b as usize].push(a);
            }
        }
        let mut start = Vec::with_capacity(points.len() + 1);
        let mut neighbours = Vec::new();
        for mut list in adjacent {
            start.push(neighbours.len() as u32);
            list.sort_unstable();
            list.dedup();
            neighbours.extend(list);
        }
        start.push(neighbours.len() as u32);
        let around = neighbours.iter().map(|&n| points[n as usize]).collect();
        let mut table = Vec::with_capacity(26);
        for x in -1i32..=1 {
            for y in -1i32..=1 {
                for z in -1i32..=1 {
                    if (x, y, z) == (0, 0, 0) {
                        continue;
                    }
                    let d = PVec::new(x as f64, y as f64, z as f64).normalize();
                    table.push((d, scan(&points, d)));
                }
            }
        }
        let (lo, hi) = points.iter().fold(
            (PVec::splat(f64::INFINITY), PVec::splat(f64::NEG_INFINITY)),
            |(lo, hi), p| (lo.min(*p), hi.max(*p)),
        );
        let centre = (lo + hi) / 2.0;
        let radius = points.iter().map(|p| (*p - centre).length()).fold(0.0, f64::max);
        static NEXT: AtomicU64 = AtomicU64::new(0);
        Some(HullIndex {
            id: NEXT.fetch_add(1, Ordering::Relaxed),
            points,
            radius,
            start,
            neighbours,
            around,
            table,
        })
    }

    /// The vertex farthest along `dir`, walking from `from` (or from the table's vertex of the
    /// nearest fixed direction when `from` is `None`).
    fn climb(&self, dir: PVec, from: Option<u32>) -> u32 {
        let mut at = from.unwrap_or_else(|| {
            self.table
                .iter()
                .max_by(|a, b| a.0.dot(dir).total_cmp(&b.0.dot(dir)))
                .map_or(0, |t| t.1)
        });
        let mut best = self.points[at as usize].dot(dir);
        loop {
            let (lo, hi) = (
                self.start[at as usize] as usize,
                self.start[at as usize + 1] as usize,
            );
            let mut next = at;
            for (k, p) in self.around[lo..hi].iter().enumerate() {
                let v = p.dot(dir);
                if v > best {
                    best = v;
                    next = self.neighbours[lo + k];
                }
            }
            if next == at {
                return at;
            }
            at = next;
        }
    }

    /// The vertices within `slack` of the hull's support plane along `toward` (its side
    /// facing that way), into `out` in the walk's order: the support vertex by climbing, then
    /// a walk over the edges among vertices that high (a polytope's vertices above a plane
    /// are connected by its edges), the climb started at `from` if given; with how many and
    /// the support vertex's height along `toward`. `None` when there are more than `out`
    /// holds, or the hull has more than [`FACING_VERTICES`] vertices.
    pub(crate) fn facing(
        &self,
        toward: PVec,
        slack: f64,
        from: Option<u32>,
        out: &mut [u32],
    ) -> Option<(usize, f64)> {
        if self.points.len() > FACING_VERTICES {
            return None;
        }
        let top = self.climb(toward, from.filter(|&v| (v as usize) < self.points.len()));
        let height = self.points[top as usize].dot(toward);
        let floor = height - slack;
        // The vertices reached, one bit each; `out` is the walk's queue.
        let mut seen = [0u64; FACING_VERTICES / 64];
        seen[(top / 64) as usize] |= 1u64 << (top % 64);
        *out.first_mut()? = top;
        let mut len = 1;
        let mut i = 0;
        while i < len {
            let v = out[i] as usize;
            let (lo, hi) = (self.start[v] as usize, self.start[v + 1] as usize);
            for (&n, p) in self.neighbours[lo..hi].iter().zip(&self.around[lo..hi]) {
                let (word, bit) = ((n / 64) as usize, 1u64 << (n % 64));
                // One branch, rarely taken: high enough and not reached yet.
                if (p.dot(toward) >= floor) & (seen[word] & bit == 0) {
                    seen[word] |= bit;
                    *out.get_mut(len)? = n;
                    len += 1;
                }
            }
            i += 1;
        }
        Some((len, height))
    }

    /// The hull's vertices (its local frame).
    pub(crate) fn points(&self) -> &[PVec] {
        &self.points
    }

    /// Which hull this is: equal ids, equal vertices.
    pub(crate) fn id(&self) -> u64 {
        self.id
    }

    /// The largest distance of a vertex from the centre of the vertices' bounding box.
    pub(crate) fn radius(&self) -> f64 {
        self.radius
    }

    /// The hull as a support map for one query (it walks from where its last call ended).
    pub(crate) fn climber(&self) -> Climb<'_> {
        self.climber_from(None)
    }

    /// [`HullIndex::climber`] starting at vertex `from` (the last query's end, for a pair
    /// measured tick after tick).
    pub(crate) fn climber_from(&self, from: Option<u32>) -> Climb<'_> {
        Climb {
            index: self,
            at: Cell::new(from.filter(|&v| (v as usize) < self.points.len())),
        }
    }
}

/// The most vertices of a hull whose facing side [`HullIndex::facing`] walks (beyond, the
/// caller scans): its marks are one bit a vertex on the stack.
pub(crate) const FACING_VERTICES: usize = 8192;

/// The vertex of `points` farthest along `dir`, by a scan (the first of equals).
fn scan(points: &[PVec], dir: PVec) -> u32 {
    let mut best = (0, f64::NEG_INFINITY);
    for (i, p) in points.iter().enumerate() {
        let v = p.dot(dir);
        if v > best.1 {
            best = (i as u32, v);
        }
    }
    best.0
}

/// A hull as parry's `SupportMap`, climbing its edges ([`HullIndex::climber`]).
pub(crate) struct Climb<'a> {
    index: &'a HullIndex,
    at: Cell<Option<u32>>,
}

impl Climb<'_> {
    /// The vertex the last support call ended at.
    pub(crate) fn at(&self) -> Option<u32> {
        self.at.get()
    }
}

impl SupportMap for Climb<'_> {
    fn local_support_point(&self, dir: PVec) -> PVec {
        let v = self.index.climb(dir, self.at.get());
        self.at.set(Some(v));
        self.index.points[v as usize]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};

    /// A random unit direction.
    fn direction(rng: &mut StdRng) -> PVec {
        PVec::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        )
        .normalize()
    }

    /// The index of the hull of `count` random points on the ellipsoid of half-axes `axes`:
    /// every one a vertex, neighbours nearly coplanar.
    fn ellipsoid(rng: &mut StdRng, count: usize, axes: PVec) -> HullIndex {
        let cloud: Vec<PVec> = (0..count).map(|_| direction(rng) * axes).collect();
        HullIndex::new(&ConvexPolyhedron::from_convex_hull(&cloud).unwrap()).unwrap()
    }

    #[test]
    fn the_facing_side_by_edges_is_the_scans() {
        let mut rng = StdRng::seed_from_u64(8);
        let index = ellipsoid(&mut rng, 800, PVec::new(0.04, 0.04, 0.15));
        let mut out = [0u32; 256];
        let mut compared = 0;
        for _ in 0..500 {
            let toward = direction(&mut rng);
            let slack = rng.random_range(0.0..4e-3);
            let top = index
                .points
                .iter()
                .map(|p| p.dot(toward))
                .fold(f64::NEG_INFINITY, f64::max);
            let scanned: Vec<u32> = (0..index.points.len() as u32)
                .filter(|&i| index.points[i as usize].dot(toward) >= top - slack)
                .collect();
            if let Some((n, _)) = index.facing(toward, slack, None, &mut out) {
                let mut walked = out[..n].to_vec();
                walked.sort_unstable();
                assert_eq!(walked, scanned, "toward {toward:?}, slack {slack}");
                compared += 1;
            } else {
                assert!(scanned.len() > out.len());
            }
        }
        assert!(compared > 400, "{compared}");
    }

    #[test]
    fn the_climb_reaches_the_scans_support_value_from_every_start() {
        let mut rng = StdRng::seed_from_u64(5);
        // As many vertices as a Kinova link's hull has.
        let index = ellipsoid(&mut rng, 1500, PVec::new(0.05, 0.04, 0.2));
        assert!(index.points.len() > 1000, "{} vertices", index.points.len());
        for i in 0..2000 {
            let dir = direction(&mut rng);
            let from = (i % 2 == 0).then(|| rng.random_range(0..index.points.len() as u32));
            let climbed = index.points[index.climb(dir, from) as usize].dot(dir);
            let scanned = index.points[scan(&index.points, dir) as usize].dot(dir);
            assert!(
                (climbed - scanned).abs() <= 1e-15,
                "direction {dir:?}: climbed {climbed}, scanned {scanned}"
            );
        }
    }
}
