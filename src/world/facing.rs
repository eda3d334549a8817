//! A hull's facing side, kept from one tick to the next.
//!
//! The witnesses of a hull link near an obstacle (DESIGN §4: a link side-on to a face) are
//! the far ends of its facing side: the vertices within a slack of its support plane toward
//! the obstacle. A finely tessellated link (the Kinova's COLLADA meshes) has some fifty of
//! them within 2 mm, and walking them over the hull's edges every tick cost about 15 % of the
//! tick. The direction toward the obstacle turns little between ticks, so [`Sides`] walks a
//! side [`SIDE_MARGIN`] deeper than asked and keeps it: while every vertex that can face the
//! obstacle now was within the kept depth (a bound from how far the direction turned), the
//! side is picked out of the kept vertices, the same set as a new walk would find.

use parry3d_f64::math::Vector as PVec;

use super::hull::HullIndex;

/// How much deeper than asked a kept side is walked (m): the room the direction has to turn
/// before the side is walked again (a turn of `SIDE_MARGIN / (2 r)` rad for a hull of radius
/// `r`, about 0.6° for a 5 cm link).
const SIDE_MARGIN: f64 = 1e-3;
/// The most vertices a kept side holds (beyond, the caller scans every vertex).
pub(crate) const SIDE_KEPT: usize = 1024;
/// How many pairs' sides are kept at once (the witness calls of a tick are few).
const SIDES: usize = 4;

/// The facing sides of the last few (hull, pair) keys, each with the direction and depth it
/// was walked at. Fixed storage: no allocation after construction.
#[derive(Clone, Debug)]
pub(crate) struct Sides {
    kept: [Side; SIDES],
    /// The slot the next new key takes.
    next: usize,
    /// The last answer: the side picked out of a kept one.
    picked: [u32; SIDE_KEPT],
}

#[derive(Clone, Debug)]
struct Side {
    /// The hull's id and the caller's pair; `None`: empty.
    key: Option<(u64, usize)>,
    /// The direction the side was walked along (the hull's frame).
    toward: PVec,
    /// How deep below the support plane it was walked (m).
    depth: f64,
    len: usize,
    vertices: [u32; SIDE_KEPT],
}

impl Default for Side {
    fn default() -> Self {
        Side {
            key: None,
            toward: PVec::ZERO,
            depth: 0.0,
            len: 0,
            vertices: [0; SIDE_KEPT],
        }
    }
}

impl Default for Sides {
    fn default() -> Self {
        Sides {
            kept: std::array::from_fn(|_| Side::default()),
            next: 0,
            picked: [0; SIDE_KEPT],
        }
    }
}

impl Sides {
    /// The facing side of `hull` along `toward` within `slack`: [`HullIndex::facing`]'s
    /// vertices, in some order. Picked out of the side kept for `pair` when every vertex
    /// facing now was kept, else walked again (from vertex `from`), [`SIDE_MARGIN`] deeper,
    /// kept and picked out. `None` when the side has more than [`SIDE_KEPT`] vertices.
    ///
    /// Why a kept side holds the whole side: with `u` the support vertex along the kept
    /// direction `t₀`, a vertex `v` facing `t` within `slack` has `(v − u)·t ≥ −slack`, and
    /// `(v − u)·t₀` differs from `(v − u)·t` by at most `|v − u| |t − t₀| ≤ 2 r |t − t₀|`
    /// (`r`: the hull's radius about its box centre), so `v` was within `slack + 2 r |t − t₀|`
    /// of the kept support plane. The support vertex along `t` is then among the kept ones
    /// too, so their highest is the hull's.
    pub(crate) fn facing(
        &mut self,
        hull: &HullIndex,
        pair: usize,
        toward: PVec,
        slack: f64,
        from: Option<u32>,
    ) -> Option<&[u32]> {
        let key = Some((hull.id(), pair));
        let points = hull.points();
        let slot = self.kept.iter().position(|s| s.key == key);
        let holds = slot.filter(|&k| {
            // 1e-12 m: room for rounding in the heights.
            let s = &self.kept[k];
            slack + 2.0 * hull.radius() * (toward - s.toward).length() + 1e-12 <= s.depth
        });
        let (side, top) = match holds {
            Some(k) => {
                let s = &self.kept[k];
                let side = &s.vertices[..s.len];
                let top = side
                    .iter()
                    .map(|&v| points[v as usize].dot(toward))
                    .fold(f64::NEG_INFINITY, f64::max);
                (side, top)
            }
            None => {
                let k = slot.unwrap_or_else(|| {
                    let k = self.next;
                    self.next = (k + 1) % SIDES;
                    k
                });
                let s = &mut self.kept[k];
                s.key = None;
                // Deeper when it fits; else as deep as asked (kept for this direction only).
                let (depth, (len, top)) = [slack + SIDE_MARGIN, slack].into_iter().find_map(|depth| {
                    hull.facing(toward, depth, from, &mut s.vertices)
                        .map(|r| (depth, r))
                })?;
                (s.key, s.toward, s.depth, s.len) = (key, toward, depth, len);
                (&s.vertices[..len], top)
            }
        };
        let mut n = 0;
        for &v in side {
            if points[v as usize].dot(toward) >= top - slack {
                self.picked[n] = v;
                n += 1;
            }
        }
        Some(&self.picked[..n])
    }
}

#[cfg(test)]
mod tests {
    use parry3d_f64::shape::ConvexPolyhedron;
    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};

    use super::*;

    /// A direction turning by `step` rad a call about a slowly changing axis: a link's
    /// direction toward an obstacle tick after tick. Every call, the kept side picks out the
    /// vertices a scan of the whole hull finds; most calls are answered from the kept side.
    #[test]
    fn a_kept_side_picks_out_the_scans_vertices_as_the_direction_turns() {
        let mut rng = StdRng::seed_from_u64(3);
        // A Kinova link's tessellation: 1500 points on an ellipsoid, every one a vertex.
        let cloud: Vec<PVec> = (0..1500)
            .map(|_| {
                let d = PVec::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                );
                d.normalize() * PVec::new(0.04, 0.03, 0.12)
            })
            .collect();
        let hull = HullIndex::new(&ConvexPolyhedron::from_convex_hull(&cloud).unwrap()).unwrap();
        let mut sides = Sides::default();
        let mut toward = PVec::new(1.0, 0.2, 0.1).normalize();
        let (mut kept, mut calls) = (0, 0);
        for i in 0..3000 {
            let axis = PVec::new(0.3, (i as f64 * 0.01).sin(), 1.0).normalize();
            // Mostly small turns, now and then a jump.
            let step = if i % 500 == 0 {
                0.5
            } else {
                rng.random_range(0.0..2e-3)
            };
            toward = parry3d_f64::math::Rotation::from_scaled_axis(axis * step) * toward;
            let slack = if i % 7 == 0 {
                rng.random_range(0.0..2e-3)
            } else {
                2e-3
            };
            // Two pairs taking turns, as two links near one obstacle.
            let pair = i % 2;
            let before = sides
                .kept
                .iter()
                .find(|s| s.key == Some((hull.id(), pair)))
                .map(|s| (s.toward, s.depth));
            let Some(side) = sides.facing(&hull, pair, toward, slack, None) else {
                panic!("call {i}: a side of this hull fits");
            };
            let mut picked = side.to_vec();
            picked.sort_unstable();
            let top = hull
                .points()
                .iter()
                .map(|p| p.dot(toward))
                .fold(f64::NEG_INFINITY, f64::max);
            let scanned: Vec<u32> = (0..hull.points().len() as u32)
                .filter(|&v| hull.points()[v as usize].dot(toward) >= top - slack)
                .collect();
            assert_eq!(picked, scanned, "call {i}, toward {toward:?}, slack {slack}");
            calls += 1;
            let after = sides
                .kept
                .iter()
                .find(|s| s.key == Some((hull.id(), pair)))
                .map(|s| (s.toward, s.depth));
            if before.is_some() && before == after {
                kept += 1;
            }
        }
        // Answered from the kept side: most calls, not all.
        assert!(
            kept > calls / 2 && kept < calls,
            "{kept} of {calls} from the kept side"
        );
    }
}
