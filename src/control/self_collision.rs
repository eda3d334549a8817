//! Self-collision (DESIGN §4, issue 9 item 5): which pairs of the robot's own colliders are
//! checked, and when each must be measured again. The guards themselves are the controller's
//! (`nᵀ(J_a − J_b) q̇ ≥ bound` in the prioritised solve).

use nalgebra::Vector3;

use crate::control::avoidance::Avoidance;
use crate::control::controller::ControlError;
use crate::kinematics::{JointKind, Robot};
use crate::world::{Distances, GeometryError, RobotGeometry, SelfPair};

/// Self pairs are measured (and guarded) within `self_safety_distance + SELF_BAND (d_i −
/// d_s)` (1 cm above it by default); beyond, their slack decides when they are measured again.
const SELF_BAND: f64 = 0.1;

/// The candidate collider pairs and their temporal coherence. Allocation-free after
/// [`SelfCollision::new`].
#[derive(Clone, Debug)]
pub struct SelfCollision {
    /// Collider pairs checked (links two joints apart or more, or what an SRDF leaves);
    /// those closer than the self safety distance at the first posture are dropped then.
    candidates: Vec<(usize, usize)>,
    pruned: bool,
    /// Per candidate, how far beyond the cutoff it was, less how much it can have closed
    /// since (it is measured again when none is left); the posture it was last updated at.
    slack: Vec<f64>,
    q: Vec<f64>,
    moved: Vec<f64>,
    measured: bool,
    /// A bound on the distance of any collider point from any joint axis behind it, at every
    /// posture: the chain's length plus the farthest collider from its body's joint.
    lever: f64,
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
        Ok(SelfCollision {
            slack: vec![0.0; candidates.len()],
            candidates,
            // With a list of disabled pairs, nothing is dropped at the start.
            pruned: avoidance.disabled_pairs.is_some(),
            q: vec![0.0; n],
            moved: vec![0.0; n + 1],
            measured: false,
            lever: lever_bound(robot, shapes),
        })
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
        distances: &mut Distances,
        out: &mut Vec<SelfPair>,
    ) -> Result<(), GeometryError> {
        out.clear();
        if self.candidates.is_empty() {
            return Ok(());
        }
        // A self pair is measured (and guarded) within a tenth of the damper's band above its
        // own safety distance: its guard binds only within a few control periods of that
        // distance, and the slack below makes sure a pair closing fast is measured before it
        // gets there.
        let reach = a.self_safety_distance + SELF_BAND * (a.influence_distance - a.safety_distance);
        // How much two colliders can have approached since the last call: only the joints
        // between their bodies move one relative to the other, each point by at most |Δθ|
        // times a lever arm no longer than `lever`, or by |Δd| for a prismatic joint (with a
        // margin of one half for the path between the steps). `moved[j]` sums that over
        // joints 0..j.
        let moved = &mut self.moved;
        if self.measured {
            let mut sum = 0.0;
            for (j, joint) in robot.joints.iter().enumerate() {
                let lever = if joint.kind == JointKind::Prismatic {
                    1.0
                } else {
                    self.lever
                };
                sum += 1.5 * (q[j] - self.q[j]).abs() * lever;
                moved[j + 1] = sum;
            }
        } else {
            moved.fill(f64::INFINITY);
            moved[0] = 0.0;
        }
        self.q.copy_from_slice(q);
        self.measured = true;
        let candidates = &self.candidates;
        let closing = |i: usize| {
            let (ca, cb) = candidates[i];
            let (ba, bb) = (
                robot.link(shapes.colliders[ca].link).body,
                robot.link(shapes.colliders[cb].link).body,
            );
            let (lo, hi) = (ba.min(bb), ba.max(bb));
            if moved[hi].is_infinite() {
                f64::INFINITY
            } else {
                moved[hi] - moved[lo]
            }
        };
        distances.measure_self(robot, shapes, candidates, reach, closing, &mut self.slack, out)?;
        if !self.pruned {
            self.pruned = true;
            let floor = a.self_safety_distance;
            // Highest candidate index first, so the lower indices stay valid.
            for i in (0..out.len()).rev() {
                let p = out[i];
                if p.distance < floor {
                    self.candidates.remove(p.candidate);
                    self.slack.remove(p.candidate);
                    out.remove(i);
                }
            }
            self.slack.fill(0.0);
            distances.measure_self(
                robot,
                shapes,
                &self.candidates,
                reach,
                |_| 0.0,
                &mut self.slack,
                out,
            )?;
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

/// A lever-arm bound valid at every posture (see `Controller::self_lever`): joint points
/// are rigidly apart along the chain, and a collider is rigid with its body's joint (or the
/// base origin).
fn lever_bound(robot: &Robot, shapes: &RobotGeometry) -> f64 {
    let farthest = shapes
        .colliders
        .iter()
        .map(|c| {
            let link = robot.link(c.link);
            let joint_point = match link.body {
                0 => Vector3::zeros(),
                b => robot.joints[b - 1].point,
            };
            (link.zero_pose.translation.vector - joint_point).norm() + c.reach()
        })
        .fold(0.0, f64::max);
    chain_length(robot) + farthest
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
