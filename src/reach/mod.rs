//! The reachability oracle (DESIGN §4): the best clearance over the self-motion manifold at
//! one instant — among the postures within the joint limits that put the tip on the target
//! (pose or position, as the task's mask), the one farthest from the obstacles — by a bounded,
//! deterministic multi-start search. Outside the tick: it says whether a violation was
//! avoidable, it is not a controller.
//!
//! ```text
//! starts    the posture given, then postures drawn in the joint limits (fixed seed)
//! project   Newton steps onto the target (control::selfmotion)
//! ascend    from each posture on the target: steps ±α along each null-space direction and
//!           along the projected gradient of the nearest pair, each projected back; the best
//!           of those that raise the smallest distance is taken and α grows, else α halves
//! result    the best posture over the starts: its clearance, its distance in joint space
//! climb     from the posture given, the same ascent with steps of at most 0.05 rad: a
//!           self-motion that never comes closer on the way (what a controller could follow)
//! ```
//!
//! The smallest distance is a minimum over pairs, not smooth where the nearest pair changes;
//! the ascent compares the candidates' values, so it needs no gradient there.

mod in_time;

pub use in_time::{InTime, InTimeOptions, Timeline, in_time};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use thiserror::Error;

use crate::control::selfmotion::SelfMotion;
use crate::davies::virtual_chain::TaskMask;
use crate::kinematics::{JointKind, Robot};
use crate::spatial::screw::Pose;
use crate::world::{Ahead, GeometryError, Obstacle, RobotGeometry};

/// Why the oracle could not answer.
#[derive(Debug, Error)]
pub enum ReachError {
    /// The posture given has the wrong length or a non-finite entry.
    #[error("reach: {0}")]
    Posture(#[from] crate::kinematics::KinematicsError),
    /// A distance query failed.
    #[error("reach: {0}")]
    Geometry(#[from] GeometryError),
    /// An option cannot be used.
    #[error("reach: option `{key}` {reason}")]
    Option {
        /// The option.
        key: &'static str,
        /// What is wrong.
        reason: String,
    },
}

/// How hard the oracle searches.
#[derive(Clone, Debug, PartialEq)]
pub struct ReachOptions {
    /// Starts besides the posture given, drawn in the joint limits.
    pub starts: usize,
    /// Seed of the starts (deterministic).
    pub seed: u64,
    /// Ascent iterations per start.
    pub iterations: usize,
    /// First ascent step (rad along a unit joint-space direction).
    pub step: f64,
    /// The ascent stops when its step falls below this.
    pub min_step: f64,
    /// A posture is on the target when its errors are within this (m and rad).
    pub tolerance: f64,
    /// Distances are measured up to this (m): a posture with no pair within it scores it.
    pub cutoff: f64,
    /// The search ends as soon as a posture is this clear (m; infinite: every start runs).
    pub stop_at: f64,
    /// Collider pairs of the robot's own links (indices into the colliders) a posture must
    /// keep `self_safety` apart to count (empty: the robot's own links are not checked); see
    /// [`self_pairs`].
    pub self_pairs: Vec<(usize, usize)>,
    /// The distance those pairs must keep (m).
    pub self_safety: f64,
}

impl Default for ReachOptions {
    fn default() -> Self {
        ReachOptions {
            starts: 24,
            seed: 0x5eed,
            iterations: 200,
            step: 0.3,
            min_step: 1e-4,
            tolerance: 1e-7,
            cutoff: 1.0,
            stop_at: f64::INFINITY,
            self_pairs: Vec::new(),
            self_safety: 0.0,
        }
    }
}

/// The oracle's answer: the best posture found on the target.
#[derive(Clone, Debug, PartialEq)]
pub struct Reach {
    /// Its smallest signed distance to the obstacles (m; capped at the cutoff).
    pub clearance: f64,
    /// The posture (chain order).
    pub posture: Vec<f64>,
    /// Its distance in joint space from the posture given (Euclidean norm of the difference).
    pub joint_distance: f64,
    /// How many starts reached the target.
    pub on_target: usize,
    /// The clearance the ascent reached from the posture given (brought onto the target
    /// first): what the self-motion finds near where the robot is, on its own branch of the
    /// manifold (a local search: a lower bound of what is reachable from there). `None` when
    /// that posture did not reach the target or brought the robot's links together.
    pub from_given: Option<f64>,
    /// The clearance a climb from the posture given reaches: the ascent with steps of at most
    /// [`CLIMB_STEP`], so it follows the self-motion through postures each at least as clear
    /// as the one before (sampled every 0.05 rad at most) instead of jumping a dip (the
    /// ascent's steps grow to 1.2 rad, and one projected back from that far may land on
    /// another branch). At least the safety distance: a controller's self-motion could have
    /// reached a clear posture from where the robot was without coming closer first. `None`
    /// as for `from_given`.
    pub climb_from_given: Option<f64>,
}

/// The largest step of the climb from the posture given (rad along a unit direction).
pub const CLIMB_STEP: f64 = 0.05;

/// The best clearance over the self-motion manifold of `robot` for the tip on `target`
/// (the components of `mask`), among `obstacles` as they are, starting from `from` and from
/// `options.starts` postures drawn in the joint limits. `None` when no start reached the
/// target.
pub fn best_clearance(
    robot: &Robot,
    shapes: &RobotGeometry,
    obstacles: &[Obstacle],
    target: &Pose,
    mask: TaskMask,
    from: &[f64],
    options: &ReachOptions,
) -> Result<Option<Reach>, ReachError> {
    robot.check_vector("from", from)?;
    check(options)?;
    let n = robot.dof();
    let mut sm = SelfMotion::new(robot, shapes, mask, obstacles.len());
    let now = Ahead {
        obstacles,
        seconds: 0.0,
    };
    let mut rng = ChaCha8Rng::seed_from_u64(options.seed);
    let mut best: Option<Reach> = None;
    let mut on_target = 0;
    let mut from_given = None;
    let mut climb_from_given = None;
    let mut q = vec![0.0; n];
    let mut ascent = Ascent::new(n);
    for start in 0..=options.starts {
        if start == 0 {
            q.copy_from_slice(from);
        } else {
            draw(robot, &mut rng, &mut q);
        }
        if !sm
            .project(robot, target, &mut q, 100, options.tolerance)
            .within(options.tolerance)
        {
            continue;
        }
        on_target += 1;
        sm.clearance(robot, shapes, &q, now, options.cutoff)?;
        if !sm.self_clear(robot, shapes, &options.self_pairs, options.self_safety)? {
            continue;
        }
        let place = (target, now);
        // From the posture given, the climb first (from the same start); its end is a
        // candidate too (the ascent's longer steps may end lower).
        let mut climb = None;
        if start == 0 {
            let mut posture = q.clone();
            let steps = (CLIMB_STEP.min(options.step), CLIMB_STEP.min(options.step));
            let c = ascent.run((robot, shapes), &mut sm, place, &mut posture, options, steps)?;
            climb_from_given = Some(c);
            climb = Some((c, posture));
        }
        let steps = (options.step, 4.0 * options.step);
        let clearance = ascent.run((robot, shapes), &mut sm, place, &mut q, options, steps)?;
        if start == 0 {
            from_given = Some(clearance);
        }
        keep_better(&mut best, clearance, &q, from);
        if let Some((c, posture)) = climb {
            keep_better(&mut best, c, &posture, from);
        }
        if best.as_ref().is_some_and(|b| b.clearance >= options.stop_at) {
            break;
        }
    }
    Ok(best.map(|b| Reach {
        on_target,
        from_given,
        climb_from_given,
        ..b
    }))
}

/// `best` becomes the posture `posture` of clearance `clearance` if it is clearer (its joint
/// distance from `from`; the counts and the answers from the posture given are filled in
/// at the end).
fn keep_better(best: &mut Option<Reach>, clearance: f64, posture: &[f64], from: &[f64]) {
    if best.as_ref().is_some_and(|b| clearance <= b.clearance) {
        return;
    }
    let joint_distance = posture
        .iter()
        .zip(from)
        .map(|(a, b)| (a - b).powi(2))
        .sum::<f64>()
        .sqrt();
    *best = Some(Reach {
        clearance,
        posture: posture.to_vec(),
        joint_distance,
        on_target: 0,
        from_given: None,
        climb_from_given: None,
    });
}

fn check(o: &ReachOptions) -> Result<(), ReachError> {
    positive(&[
        ("step", o.step),
        ("min_step", o.min_step),
        ("tolerance", o.tolerance),
        ("cutoff", o.cutoff),
    ])?;
    not_negative(&[("self_safety", o.self_safety)])?;
    if o.stop_at.is_nan() || o.stop_at <= 0.0 {
        return Err(ReachError::Option {
            key: "stop_at",
            reason: format!("must be positive, got {}", o.stop_at),
        });
    }
    Ok(())
}

/// Refuses the first option of `options` that is not positive and finite, by name.
fn positive(options: &[(&'static str, f64)]) -> Result<(), ReachError> {
    match options.iter().find(|(_, v)| !(*v > 0.0 && v.is_finite())) {
        Some(&(key, v)) => Err(ReachError::Option {
            key,
            reason: format!("must be positive and finite, got {v}"),
        }),
        None => Ok(()),
    }
}

/// Refuses the first option of `options` that is negative or not finite, by name.
fn not_negative(options: &[(&'static str, f64)]) -> Result<(), ReachError> {
    match options.iter().find(|(_, v)| !(v.is_finite() && *v >= 0.0)) {
        Some(&(key, v)) => Err(ReachError::Option {
            key,
            reason: format!("must be finite and not negative, got {v}"),
        }),
        None => Ok(()),
    }
}

/// The self-collision pairs the oracle checks for a robot run from `q0`: the candidates of
/// [`crate::control::self_collision::SelfCollision`] under `avoidance` (none when its
/// `self_collision` is off), less those already closer than `self_safety_distance` at `q0`
/// (touching by design), as the controller drops them.
pub fn self_pairs(
    robot: &Robot,
    shapes: &RobotGeometry,
    avoidance: &crate::control::avoidance::Avoidance,
    q0: &[f64],
) -> Result<Vec<(usize, usize)>, ReachError> {
    let candidates = crate::control::self_collision::SelfCollision::new(robot, shapes, avoidance)
        .map_err(|e| ReachError::Option {
            key: "self_pairs",
            reason: e.to_string(),
        })?
        .candidates()
        .to_vec();
    let k = robot.forward(q0)?;
    let mut distances = crate::world::Distances::new(shapes, 0);
    distances.measure(robot, &k, shapes, &[], 0.0, &mut Vec::new())?;
    let floor = avoidance.self_safety_distance;
    let mut kept = Vec::with_capacity(candidates.len());
    for &pair in &candidates {
        if distances.self_apart(robot, shapes, pair, floor)? {
            kept.push(pair);
        }
    }
    Ok(kept)
}

/// A posture drawn uniformly in the joint limits (an unbounded revolute joint in ±π, an
/// unbounded prismatic one in ±1 m).
fn draw(robot: &Robot, rng: &mut ChaCha8Rng, q: &mut [f64]) {
    for (qi, j) in q.iter_mut().zip(&robot.joints) {
        let wide = if j.kind == JointKind::Revolute {
            std::f64::consts::PI
        } else {
            1.0
        };
        let lo = if j.limits.lower.is_finite() {
            j.limits.lower
        } else {
            -wide
        };
        let hi = if j.limits.upper.is_finite() {
            j.limits.upper
        } else {
            wide
        };
        *qi = if hi > lo { rng.random_range(lo..=hi) } else { lo };
    }
}

/// The ascent's buffers.
struct Ascent {
    trial: Vec<f64>,
    best: Vec<f64>,
    direction: Vec<f64>,
}

impl Ascent {
    fn new(n: usize) -> Self {
        Ascent {
            trial: vec![0.0; n],
            best: vec![0.0; n],
            direction: vec![0.0; n],
        }
    }

    /// Ascends the smallest distance from `q` (on the target) over the self-motion, from a
    /// step of `first` growing to at most `largest`; `q` is left at the best posture, whose
    /// clearance is returned.
    fn run(
        &mut self,
        (robot, shapes): (&Robot, &RobotGeometry),
        sm: &mut SelfMotion,
        (target, now): (&Pose, Ahead<'_>),
        q: &mut [f64],
        o: &ReachOptions,
        (first, largest): (f64, f64),
    ) -> Result<f64, ReachError> {
        let mut value = sm.clearance(robot, shapes, q, now, o.cutoff)?;
        let mut alpha = first;
        for _ in 0..o.iterations {
            if alpha < o.min_step || value >= o.cutoff.min(o.stop_at) {
                break;
            }
            // The null space at q, and the nearest pair's gradient nᵀ J_p projected into it
            // (the pairs are those of the clearance at q).
            let r = sm.basis(robot, q);
            let gradient = self.gradient(robot, sm, r, q.len());
            let mut found = value;
            let candidates = 2 * r + usize::from(gradient);
            for c in 0..candidates {
                if c < 2 * r {
                    let sign = if c % 2 == 0 { 1.0 } else { -1.0 };
                    let d = sm.direction(c / 2);
                    self.trial
                        .iter_mut()
                        .zip(q.iter().zip(d))
                        .for_each(|(t, (q, d))| *t = q + sign * alpha * d);
                } else {
                    self.trial
                        .iter_mut()
                        .zip(q.iter().zip(&self.direction))
                        .for_each(|(t, (q, d))| *t = q + alpha * d);
                }
                if !sm
                    .project(robot, target, &mut self.trial, 20, o.tolerance)
                    .within(o.tolerance)
                {
                    continue;
                }
                let v = sm.clearance(robot, shapes, &self.trial, now, o.cutoff)?;
                if v > found && sm.self_clear(robot, shapes, &o.self_pairs, o.self_safety)? {
                    found = v;
                    self.best.copy_from_slice(&self.trial);
                }
            }
            if found > value {
                value = found;
                q.copy_from_slice(&self.best);
                alpha = (alpha * 1.5).min(largest);
            } else {
                alpha *= 0.5;
            }
            // Leave the solver's posture at q for the next gradient.
            sm.clearance(robot, shapes, q, now, o.cutoff)?;
        }
        Ok(value)
    }

    /// `direction` ← the unit projection onto the `r` basis vectors of the nearest pair's
    /// gradient `J_pᵀ n` (at the posture the self-motion buffers last measured); `false`
    /// when there is no pair or it has no component there.
    fn gradient(&mut self, robot: &Robot, sm: &SelfMotion, r: usize, n: usize) -> bool {
        let Some(pair) = sm.nearest(robot).copied() else {
            return false;
        };
        let k = sm.kinematics();
        let jp = robot.point_jacobian(k, pair.link, &pair.point_on_link);
        for (j, d) in self.direction.iter_mut().enumerate() {
            *d = jp.column(j).dot(&pair.normal);
        }
        let mut projected = [0.0; crate::control::dense::MAX_DOF];
        for i in 0..r {
            let b = sm.direction(i);
            let along: f64 = b.iter().zip(&self.direction).map(|(b, g)| b * g).sum();
            projected[..n]
                .iter_mut()
                .zip(b)
                .for_each(|(p, b)| *p += along * b);
        }
        let norm = projected[..n].iter().map(|v| v * v).sum::<f64>().sqrt();
        if norm.is_nan() || norm <= 1e-12 {
            return false;
        }
        self.direction
            .iter_mut()
            .zip(&projected[..n])
            .for_each(|(d, p)| *d = p / norm);
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::urdf::p6r;
    use crate::world::{Geometry, MeshMode};
    use nalgebra::{Translation3, UnitQuaternion};

    /// A posture already clear stays clear, and the best is never worse than the start's.
    #[test]
    fn never_worse_than_the_start() {
        let robot = p6r(&crate::davies::p6r::Dims::REFERENCE).unwrap();
        let shapes = RobotGeometry::new(&robot, MeshMode::ConvexHull).unwrap();
        let q = [0.0, 0.3, 1.2, -0.9, 0.4, 0.8, 0.0];
        let target = robot.tip_pose(&robot.forward(&q).unwrap());
        let pose = Pose::from_parts(
            Translation3::new(0.6, 0.0, 0.6),
            UnitQuaternion::identity().into(),
        );
        let ball = Obstacle::new("ball", Geometry::Sphere { radius: 0.1 }, pose).unwrap();
        let mut sm = SelfMotion::new(&robot, &shapes, TaskMask::POSE, 1);
        let now = Ahead {
            obstacles: std::slice::from_ref(&ball),
            seconds: 0.0,
        };
        let start = sm.clearance(&robot, &shapes, &q, now, 1.0).unwrap();
        let options = ReachOptions {
            starts: 4,
            ..Default::default()
        };
        let reach = best_clearance(
            &robot,
            &shapes,
            std::slice::from_ref(&ball),
            &target,
            TaskMask::POSE,
            &q,
            &options,
        )
        .unwrap()
        .unwrap();
        assert!(reach.clearance >= start, "{} < {start}", reach.clearance);
        assert!(sm.task_error(&robot, &reach.posture, &target).within(1e-6));
    }

    /// With the robot's own pairs checked (the iiwa, a ball by its elbow), the posture found
    /// keeps them apart too.
    #[test]
    fn a_clear_posture_keeps_the_robots_own_links_apart() {
        let urdf = concat!(env!("CARGO_MANIFEST_DIR"), "/urdf/iiwa14.urdf");
        let robot = crate::io::urdf::load(urdf, &Default::default()).unwrap();
        let shapes = RobotGeometry::new(&robot, MeshMode::ConvexHull).unwrap();
        let q = [0.2, 0.6, 0.3, -1.3, 0.2, 0.9, 0.0];
        let k = robot.forward(&q).unwrap();
        let target = robot.tip_pose(&k);
        let elbow = robot
            .link_pose(&k, robot.link_id("iiwa_link_4").unwrap())
            .translation
            .vector;
        let pose = Pose::from_parts(
            (elbow + nalgebra::Vector3::new(0.0, 0.12, 0.0)).into(),
            UnitQuaternion::identity().into(),
        );
        let ball = [Obstacle::new("ball", Geometry::Sphere { radius: 0.05 }, pose).unwrap()];
        let avoidance = crate::control::avoidance::Avoidance::default();
        let pairs = self_pairs(&robot, &shapes, &avoidance, &q).unwrap();
        assert!(!pairs.is_empty());
        let options = ReachOptions {
            starts: 6,
            self_pairs: pairs.clone(),
            self_safety: avoidance.self_safety_distance,
            ..Default::default()
        };
        let reach = best_clearance(&robot, &shapes, &ball, &target, TaskMask::POSE, &q, &options)
            .unwrap()
            .unwrap();
        let mut sm = SelfMotion::new(&robot, &shapes, TaskMask::POSE, 1);
        let now = Ahead {
            obstacles: &ball,
            seconds: 0.0,
        };
        let c = sm.clearance(&robot, &shapes, &reach.posture, now, 1.0).unwrap();
        assert!((c - reach.clearance).abs() < 1e-12);
        assert!(
            sm.self_clear(&robot, &shapes, &pairs, avoidance.self_safety_distance)
                .unwrap()
        );
        assert!(sm.task_error(&robot, &reach.posture, &target).within(1e-6));
    }
}
