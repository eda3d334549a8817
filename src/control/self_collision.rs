//! Self-collision (DESIGN §4, issue 9 item 5): which pairs of the robot's own colliders are
//! checked, and when each must be measured again. The guards themselves are the controller's
//! (`nᵀ(J_a − J_b) q̇ ≥ bound` in the prioritised solve).

use nalgebra::Vector3;

use crate::control::ControlError;
use crate::control::avoidance::Avoidance;
use crate::kinematics::{JointKind, Robot};
use crate::world::{Distances, GeometryError, RobotGeometry, SELF_LOOKAHEAD, SelfPair, Warm};

/// Self pairs are measured (and guarded) within `self_safety_distance + SELF_BAND (d_i −
/// d_s)` (1 cm above it by default); beyond, their budget decides when they are measured again.
const SELF_BAND: f64 = 0.1;

/// The candidate collider pairs and their temporal coherence. Allocation-free after
/// [`SelfCollision::new`].
///
/// Temporal coherence, exact: a candidate measured beyond the cutoff gets a budget, how far
/// beyond it was (up to [`SELF_LOOKAHEAD`]), and is measured again once the bound on how much
/// its colliders can have approached since (`SelfCollision::approach`, summed step by step)
/// uses the budget up. The bounds are kept as running sums, so a candidate's use since its
/// last measurement is one difference; and one bound for all candidates per step gives each a
/// deadline on its running sum, so that a step before the earliest deadline checks none.
#[derive(Clone, Debug)]
pub struct SelfCollision {
    /// Collider pairs checked (links two joints apart or more, or what an SRDF leaves);
    /// those closer than the self safety distance at the first posture are dropped then.
    candidates: Vec<(usize, usize)>,
    pruned: bool,
    /// Per candidate, the bodies of its colliders (`lo < hi`) and how far the points of the
    /// collider on `hi` can be from the point of the joint that moves that body.
    spans: Vec<Span>,
    /// Per candidate: its budget, its running bound when last measured, and the deadline on
    /// `all` after which it is checked again.
    budget: Vec<f64>,
    since: Vec<f64>,
    deadline: Vec<f64>,
    /// Per candidate, where its last query ended (the next one starts there).
    warm: Vec<Warm>,
    /// The earliest deadline.
    next: f64,
    /// The posture of the last call, and whether there was one.
    q: Vec<f64>,
    measured: bool,
    /// `along[j]`: a bound on the chain's length from joint 0's point to joint `j`'s, at
    /// every posture (joint points are rigidly apart across a revolute joint; a prismatic one
    /// adds its stroke).
    along: Vec<f64>,
    /// `along` of the last joint plus the largest reach of a distal collider: the lever of
    /// the bound for all candidates.
    lever: f64,
    /// Running sums over the steps of the prefix sums over the joints of `|Δq_j|` for the
    /// revolute ones, of `|Δq_j| along[j]`, and of `|Δq_j|` for the prismatic ones (see
    /// `SelfCollision::approach`); and of the bound for all candidates.
    turned: Vec<f64>,
    turned_along: Vec<f64>,
    slid: Vec<f64>,
    all: f64,
}

/// The bodies a candidate pair spans and the reach of its distal collider.
#[derive(Clone, Copy, Debug)]
struct Span {
    lo: usize,
    hi: usize,
    reach: f64,
}

impl SelfCollision {
    /// The candidates of `robot` under `avoidance` (none when `self_collision` is off).
    pub fn new(robot: &Robot, shapes: &RobotGeometry, avoidance: &Avoidance) -> Result<Self, ControlError> {
        let candidates = if avoidance.self_collision {
            self_candidates(robot, shapes, avoidance.disabled_pairs.as_deref())?
        } else {
            Vec::new()
        };
        let n = robot.dof();
        let spans: Vec<Span> = candidates
            .iter()
            .map(|&(a, b)| span(robot, shapes, a, b))
            .collect();
        let along = along_bounds(robot);
        let reach = spans.iter().map(|s| s.reach).fold(0.0, f64::max);
        Ok(SelfCollision {
            budget: vec![0.0; candidates.len()],
            since: vec![0.0; candidates.len()],
            deadline: vec![0.0; candidates.len()],
            warm: vec![Warm::default(); candidates.len()],
            next: 0.0,
            spans,
            candidates,
            // With a list of disabled pairs, nothing is dropped at the start.
            pruned: avoidance.disabled_pairs.is_some(),
            q: vec![0.0; n],
            measured: false,
            lever: along.last().copied().unwrap_or(0.0) + reach,
            along,
            turned: vec![0.0; n + 1],
            turned_along: vec![0.0; n + 1],
            slid: vec![0.0; n + 1],
            all: 0.0,
        })
    }

    /// Adds the motion from the posture of the last call to `q` to the running sums.
    fn moved_to(&mut self, robot: &Robot, q: &[f64]) {
        let (mut turned, mut turned_along, mut slid) = (0.0, 0.0, 0.0);
        for (j, joint) in robot.joints.iter().enumerate() {
            let d = (q[j] - self.q[j]).abs();
            match joint.kind {
                JointKind::Revolute => {
                    turned += d;
                    turned_along += d * self.along[j];
                }
                JointKind::Prismatic => slid += d,
            }
            self.turned[j + 1] += turned;
            self.turned_along[j + 1] += turned_along;
            self.slid[j + 1] += slid;
        }
        let all = 1.5 * (self.lever * turned + slid);
        self.all += if all.is_nan() { f64::INFINITY } else { all };
    }

    /// The running bound of candidate `i`: summed over the steps, how much its colliders can
    /// have approached. Only the joints `lo..hi` between their bodies move one relative to
    /// the other. A revolute joint `j` moves each point of the distal collider by at most
    /// `|Δθ_j|` times its distance from the joint's point, at most
    /// `along[hi − 1] − along[j] + reach`; a prismatic joint by `|Δd_j|`. With a margin of
    /// one half for the path between the steps; never more per step than the bound for all
    /// candidates, `1.5 (lever Σ|Δθ| + Σ|Δd|)`. Infinite with an unbounded stroke inside the
    /// span.
    fn approach(&self, i: usize) -> f64 {
        let Span { lo, hi, reach } = self.spans[i];
        let between = |v: &[f64]| v[hi] - v[lo];
        let c = 1.5
            * ((self.along[hi - 1] + reach) * between(&self.turned) - between(&self.turned_along)
                + between(&self.slid));
        if c.is_nan() { f64::INFINITY } else { c }
    }

    /// The candidate collider pairs still checked.
    pub fn candidates(&self) -> &[(usize, usize)] {
        &self.candidates
    }

    /// The candidate pairs within reach at the posture `q` (the one `distances` last
    /// measured), into `out`; at the first call, pairs already closer than the self safety
    /// distance are dropped for good (touching by design).
    pub fn measure(
        &mut self,
        robot: &Robot,
        shapes: &RobotGeometry,
        q: &[f64],
        a: &Avoidance,
        distances: &Distances,
        out: &mut Vec<SelfPair>,
    ) -> Result<(), GeometryError> {
        out.clear();
        if self.candidates.is_empty() {
            return Ok(());
        }
        // A self pair is measured (and guarded) within a tenth of the damper's band above its
        // own safety distance: its guard binds only within a few control periods of that
        // distance, and the budgets make sure a pair closing fast is measured before it
        // gets there.
        let cutoff = a.self_safety_distance + SELF_BAND * (a.influence_distance - a.safety_distance);
        let first = !self.measured;
        if !first {
            self.moved_to(robot, q);
        }
        self.q.copy_from_slice(q);
        self.measured = true;
        if first || self.all >= self.next {
            self.scan(robot, shapes, distances, cutoff, first, out)?;
        }
        if !self.pruned {
            self.pruned = true;
            let floor = a.self_safety_distance;
            // Highest candidate index first, so the lower indices stay valid.
            for i in (0..out.len()).rev() {
                let p = out[i];
                if p.distance < floor {
                    for v in [&mut self.budget, &mut self.since, &mut self.deadline] {
                        v.remove(p.candidate);
                    }
                    self.candidates.remove(p.candidate);
                    self.spans.remove(p.candidate);
                    self.warm.remove(p.candidate);
                    out.remove(i);
                }
            }
            out.clear();
            self.scan(robot, shapes, distances, cutoff, true, out)?;
        }
        Ok(())
    }

    /// Measures the candidates whose budget is used up (`every`: all of them) into `out`,
    /// renews their budgets and the deadlines.
    fn scan(
        &mut self,
        robot: &Robot,
        shapes: &RobotGeometry,
        distances: &Distances,
        cutoff: f64,
        every: bool,
        out: &mut Vec<SelfPair>,
    ) -> Result<(), GeometryError> {
        self.next = f64::INFINITY;
        for (i, &pair) in self.candidates.iter().enumerate() {
            if !every && self.all < self.deadline[i] {
                self.next = self.next.min(self.deadline[i]);
                continue;
            }
            let now = self.approach(i);
            let used = now - self.since[i];
            // A pair within the cutoff (no budget) is measured at every step, whatever the
            // rounding of `used`.
            if !every && self.budget[i] > 0.0 && used < self.budget[i] {
                // Not yet: the rest of the budget is a later deadline.
                self.deadline[i] = self.all + (self.budget[i] - used);
                self.next = self.next.min(self.deadline[i]);
                continue;
            }
            let contact = distances.self_contact(robot, shapes, i, pair, cutoff, &mut self.warm[i])?;
            self.budget[i] = match contact {
                Some(p) => {
                    if p.distance < cutoff {
                        out.push(p);
                    }
                    (p.distance - cutoff).max(0.0)
                }
                None => SELF_LOOKAHEAD,
            };
            self.since[i] = now;
            self.deadline[i] = self.all + self.budget[i];
            self.next = self.next.min(self.deadline[i]);
        }
        Ok(())
    }
}

/// The length of the chain at the zero posture: joint point to joint point, then to the tip
/// (at least 0.1 m): the robot's size, for scale-free thresholds.
pub fn chain_length(robot: &Robot) -> f64 {
    let mut length = 0.0;
    let mut last: Option<Vector3<f64>> = None;
    for j in &robot.joints {
        if let Some(p) = last {
            length += (j.point - p).norm();
        }
        last = Some(j.point);
    }
    if let (Some(p), Ok(k)) = (last, robot.forward(&vec![0.0; robot.dof()])) {
        length += (robot.tip_pose(&k).translation.vector - p).norm();
    }
    length.max(0.1)
}

/// `along[j]` of [`SelfCollision`]: the chain's length from joint 0's point to joint `j`'s,
/// bounded at every posture (a prismatic joint adds its largest stroke; infinite without
/// limits).
fn along_bounds(robot: &Robot) -> Vec<f64> {
    let mut along = vec![0.0; robot.dof()];
    for j in 1..robot.dof() {
        let prev = &robot.joints[j - 1];
        along[j] = along[j - 1] + (robot.joints[j].point - prev.point).norm() + stroke(prev);
    }
    along
}

/// The largest displacement a prismatic joint's limits allow (0 for a revolute joint).
fn stroke(j: &crate::kinematics::Joint) -> f64 {
    match j.kind {
        JointKind::Revolute => 0.0,
        JointKind::Prismatic => j.limits.lower.abs().max(j.limits.upper.abs()),
    }
}

/// The span of the candidate pair of colliders `a`, `b`: their bodies, and a bound on the
/// distance of the distal collider's points from the point of its body's joint (rigid with
/// the body across a revolute joint; a prismatic one adds its stroke).
fn span(robot: &Robot, shapes: &RobotGeometry, a: usize, b: usize) -> Span {
    let body = |c: usize| robot.link(shapes.colliders[c].link).body;
    let (lo, hi) = (body(a).min(body(b)), body(a).max(body(b)));
    let distal = if body(a) == hi { a } else { b };
    let c = &shapes.colliders[distal];
    let joint = &robot.joints[hi - 1];
    let origin = robot.link(c.link).zero_pose.translation.vector;
    Span {
        lo,
        hi,
        reach: (origin - joint.point).norm() + c.reach() + stroke(joint),
    }
}

/// Collider pairs for self-collision. Links on the same body never move relative to each
/// other and are skipped. With `disabled` (an SRDF's pairs, by link name) exactly those are
/// skipped too; without, links less than two joints apart along the chain (a link and its
/// neighbour through one joint touch at the joint).
fn self_candidates(
    robot: &Robot,
    shapes: &RobotGeometry,
    disabled: Option<&[[String; 2]]>,
) -> Result<Vec<(usize, usize)>, ControlError> {
    let mut off = Vec::new();
    for [l1, l2] in disabled.unwrap_or_default() {
        let id = |name: &str| {
            robot.link_id(name).map_err(|_| ControlError::BadParameter {
                key: "avoidance.disabled_pairs",
                reason: format!("no link `{name}` in the robot"),
            })
        };
        off.push((id(l1)?, id(l2)?));
    }
    let mut v = Vec::new();
    for (i, a) in shapes.colliders.iter().enumerate() {
        for (j, b) in shapes.colliders.iter().enumerate().skip(i + 1) {
            let (ba, bb) = (robot.link(a.link).body, robot.link(b.link).body);
            let keep = match disabled {
                Some(_) => ba != bb && !off.contains(&(a.link, b.link)) && !off.contains(&(b.link, a.link)),
                None => ba.abs_diff(bb) >= 2,
            };
            if keep {
                v.push((i, j));
            }
        }
    }
    Ok(v)
}

#[cfg(test)]
mod tests {
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;
    use crate::io::scene;
    use crate::world::from_parry;

    /// The bound of `approach` (without its margin of one half) holds for the motion of the
    /// distal collider of every candidate pair relative to the other collider's link (which
    /// bounds how much their distance can shrink): the corners of its bounding box, between
    /// random postures of the P6R (a rail, then six revolute joints) and the iiwa, over moves
    /// from a hundredth of a radian to half a radian.
    #[test]
    fn the_closing_bound_holds_between_postures() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut uniform = |lo: f64, hi: f64| rng.random_range(lo..hi);
        let (mut checked, mut tight) = (0, 0.0_f64);
        for name in ["p6r_plane.toml", "iiwa_boxes_spheres.toml"] {
            let s = scene::load(format!("{}/scenes/{name}", env!("CARGO_MANIFEST_DIR"))).unwrap();
            let (robot, shapes) = (&s.robot, &s.geometry);
            let mut a = s.params.avoidance.clone();
            a.self_collision = true;
            a.disabled_pairs = None;
            let mut sc = SelfCollision::new(robot, shapes, &a).unwrap();
            // The corners of the distal collider's box in the frame of the other's link.
            let corners = |q: &[f64], (ca, cb): (usize, usize)| {
                let k = robot.forward(q).unwrap();
                let body = |c: usize| robot.link(shapes.colliders[c].link).body;
                let (near, far) = if body(ca) < body(cb) { (ca, cb) } else { (cb, ca) };
                let col = &shapes.colliders[far];
                let relative = robot.link_pose(&k, shapes.colliders[near].link).inverse()
                    * robot.link_pose(&k, col.link)
                    * col.local;
                let aabb = col.shape.compute_local_aabb();
                let (lo, hi) = (from_parry(aabb.mins), from_parry(aabb.maxs));
                (0..8)
                    .map(|c| {
                        let pick = |bit: usize, l: f64, h: f64| if c & bit == 0 { l } else { h };
                        let x = Vector3::new(pick(1, lo.x, hi.x), pick(2, lo.y, hi.y), pick(4, lo.z, hi.z));
                        relative * nalgebra::Point3::from(x)
                    })
                    .collect::<Vec<_>>()
            };
            for _ in 0..40 {
                let q1: Vec<f64> = robot
                    .joints
                    .iter()
                    .map(|j| uniform(j.limits.lower.max(-2.5), j.limits.upper.min(2.5)))
                    .collect();
                let size = uniform(0.01, 0.5);
                let q2: Vec<f64> = q1.iter().map(|v| v + size * uniform(-1.0, 1.0)).collect();
                let before: Vec<f64> = (0..sc.candidates.len()).map(|i| sc.approach(i)).collect();
                let all_before = sc.all;
                sc.q.copy_from_slice(&q1);
                sc.moved_to(robot, &q2);
                let all = sc.all - all_before;
                for (i, &pair) in sc.candidates.iter().enumerate() {
                    let bound = (sc.approach(i) - before[i]) / 1.5;
                    // The bound for all candidates bounds each (the deadlines rely on it).
                    assert!(
                        sc.approach(i) - before[i] <= all * (1.0 + 1e-12),
                        "{name} pair {pair:?}"
                    );
                    for (x1, x2) in corners(&q1, pair).iter().zip(corners(&q2, pair)) {
                        let moved = (x2 - x1).norm();
                        assert!(
                            moved <= bound * (1.0 + 1e-9) + 1e-12,
                            "{name} pair {pair:?}: a corner moved {moved} > bound {bound}"
                        );
                        tight = tight.max(moved / bound);
                        checked += 1;
                    }
                }
            }
        }
        assert!(checked > 10_000, "{checked} corners checked");
        // Not vacuous: some corner moves by more than half its bound.
        assert!(tight > 0.5, "the largest motion is {tight} of its bound");
    }

    /// The postures of a run, step by step.
    struct Postures(Vec<Vec<f64>>);

    impl crate::sim::Observer for Postures {
        fn step(&mut self, _: &crate::io::scene::Scene, v: &crate::sim::StepView<'_>) {
            self.0.push(v.q.to_vec());
        }
    }

    /// The temporal coherence is exact: at every step of two runs with self pairs near the
    /// cutoff (the iiwa driving a link into its base, and the iiwa scene under the
    /// pseudoinverse, whose pair sits just inside the cutoff while the arm comes to rest),
    /// the pairs reported are those of measuring every candidate, while most checks are
    /// skipped.
    #[test]
    fn the_scheduled_pairs_are_those_of_measuring_every_candidate() {
        use crate::control::Method;
        let (mut reported, mut measured, mut skipped) = (0, 0, 0);
        for (name, method) in [
            ("iiwa_self_collision.toml", None),
            ("iiwa_boxes_spheres.toml", Some(Method::Pseudoinverse)),
        ] {
            let mut s = scene::load(format!("{}/scenes/{name}", env!("CARGO_MANIFEST_DIR"))).unwrap();
            if let Some(m) = method {
                s.params.method = m;
            }
            let mut postures = Postures(Vec::new());
            crate::sim::run(&s, Some(&mut postures)).unwrap();
            let (robot, shapes, a) = (&s.robot, &s.geometry, &s.params.avoidance);
            let mut sc = SelfCollision::new(robot, shapes, a).unwrap();
            let mut distances = Distances::new(shapes, 0);
            let mut k = robot.workspace_with_link_poses();
            let cutoff = a.self_safety_distance + SELF_BAND * (a.influence_distance - a.safety_distance);
            let (mut out, mut placed) = (Vec::new(), Vec::new());
            for q in &postures.0 {
                robot.update(q, &mut k).unwrap();
                distances
                    .measure(robot, &k, shapes, &[], 1.0, &mut placed)
                    .unwrap();
                sc.measure(robot, shapes, q, a, &distances, &mut out).unwrap();
                let every: Vec<SelfPair> = sc
                    .candidates()
                    .iter()
                    .enumerate()
                    .filter_map(|(i, &pair)| {
                        distances
                            .self_contact(robot, shapes, i, pair, cutoff, &mut Warm::default())
                            .unwrap()
                    })
                    .filter(|p| p.distance < cutoff)
                    .collect();
                assert_eq!(out, every, "{name}");
                reported += out.len();
                measured += sc.candidates().len();
                skipped += sc.deadline.iter().filter(|&&d| sc.all < d).count();
            }
        }
        assert!(reported > 500, "{reported} pairs reported");
        assert!(skipped * 2 > measured, "{skipped} of {measured} checks skipped");
    }
}
