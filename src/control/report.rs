//! What a tick measured and decided, for observers: the pairs, the chains and guards with
//! their frozen geometry, the regime of the step and its events (DESIGN §3–§4).

use nalgebra::Vector3;
use serde::Serialize;

use crate::davies::p6r::Families;
use crate::davies::solver::Status;
use crate::kinematics::{JointId, Kinematics, LinkId, Robot};
use crate::world::{Obstacle, Pair, SelfPair};

/// A measured pair frozen at the step for the integrator's stages: where its row attaches,
/// its normal (the direction of `z_c`), its distance and the obstacle's normal velocity.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Contact {
    /// Index of the measured pair in [`Report::pairs`].
    pub pair: usize,
    /// The link carrying the attachment.
    pub link: LinkId,
    /// The attachment in the link frame.
    pub local: Vector3<f64>,
    /// The attachment in the base frame at the step's posture.
    pub attachment: Vector3<f64>,
    /// Unit normal from the obstacle to the link.
    pub normal: Vector3<f64>,
    /// Signed distance at the step (m).
    pub distance: f64,
    /// The obstacle's own velocity along the normal at its witness point (m/s).
    pub obstacle_rate: f64,
}

impl Contact {
    /// The attachment and the distance at the posture in `k`, `dt` after the step: the step's
    /// distance moved by the attachment's displacement along the normal and by the obstacle.
    pub fn at(&self, robot: &Robot, k: &Kinematics, dt: f64) -> (Vector3<f64>, f64) {
        let p = robot.point_on_link(k, self.link, &self.local);
        let d = self.distance + self.normal.dot(&(p - self.attachment)) - self.obstacle_rate * dt;
        (p, d)
    }
}

/// A pair that holds a collision chain this step (an equality row of K N_sa).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Chain {
    /// The pair, frozen.
    pub contact: Contact,
    /// Commanded rate of the attachment along the normal at the step (m/s): `ż_c` plus the
    /// obstacle's normal velocity.
    pub z_rate: f64,
    /// The chain's authority in `[0, 1]`: the share of its row that self-motion can move
    /// (not spanned by the task rows and the chains chosen before it); `None` when not
    /// measured (nearest-first selection, or singular task rows).
    pub authority: Option<f64>,
}

/// A pair within reach without a chain: guarded by the last-resort inequality
/// `nᵀJ_p q̇ ≥ min(−(d − d_s)/τ, cap(d)) + n·v_obs` (DESIGN §4).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Guard {
    /// The pair, frozen.
    pub contact: Contact,
    /// The bound on the attachment's normal rate at the step (m/s).
    pub bound: f64,
    /// Whether the bound limits the step's rates.
    pub binding: bool,
}

/// A guarded pair of two links of the robot (self-collision, DESIGN §4): the row is
/// `nᵀ(J_a(p_a) − J_b(p_b))`, the bound the guard's about `self_safety_distance`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SelfGuard {
    /// The first link and its witness point in its frame.
    pub a: LinkId,
    /// The witness point on `a` in `a`'s frame.
    pub local_a: Vector3<f64>,
    /// The second link.
    pub b: LinkId,
    /// The witness point on `b` in `b`'s frame.
    pub local_b: Vector3<f64>,
    /// The witness points in the base frame at the step's posture.
    pub attachment_a: Vector3<f64>,
    /// The witness point on `b` in the base frame at the step's posture.
    pub attachment_b: Vector3<f64>,
    /// Unit normal from `b` to `a`.
    pub normal: Vector3<f64>,
    /// Signed distance at the step (m).
    pub distance: f64,
    /// Whether the bound limits the step's rates.
    pub binding: bool,
}

impl SelfGuard {
    /// The two witness points and the distance at the posture in `k`: the step's distance
    /// moved by the points' relative displacement along the frozen normal.
    pub fn at(&self, robot: &Robot, k: &Kinematics) -> (Vector3<f64>, Vector3<f64>, f64) {
        let pa = robot.point_on_link(k, self.a, &self.local_a);
        let pb = robot.point_on_link(k, self.b, &self.local_b);
        let d = self.distance
            + self
                .normal
                .dot(&((pa - self.attachment_a) - (pb - self.attachment_b)));
        (pa, pb, d)
    }
}

/// Which regime a step is in (DESIGN §4), the most severe that applies.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(tag = "regime", rename_all = "snake_case")]
pub enum Regime {
    /// No constraint acts; the task is exact.
    Tracking,
    /// Chains or guards act through self-motion; the task is exact.
    Avoiding,
    /// The constraints need more than self-motion: the task is met in the least-squares sense.
    TaskRelaxed {
        /// ‖J q̇ − v‖ (task-rate residual).
        residual: f64,
    },
    /// The solver damps near a singular posture.
    Damped,
    /// A link is inside an obstacle.
    Collision,
}

impl Regime {
    /// The snake-case name.
    pub fn as_str(&self) -> &'static str {
        match self {
            Regime::Tracking => "tracking",
            Regime::Avoiding => "avoiding",
            Regime::TaskRelaxed { .. } => "task_relaxed",
            Regime::Damped => "damped",
            Regime::Collision => "collision",
        }
    }
}

/// Something worth a line in the log; links, joints and obstacles by id (the obstacle as
/// its index in the slice given to the step).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum Event {
    /// A pair got a collision chain.
    PairActivated {
        /// The link.
        link: LinkId,
        /// The obstacle.
        obstacle: usize,
        /// Its distance (m).
        distance: f64,
    },
    /// A pair lost its collision chain.
    PairReleased {
        /// The link.
        link: LinkId,
        /// The obstacle.
        obstacle: usize,
    },
    /// Joint rates were scaled down to respect a velocity limit.
    VelocityLimited {
        /// The binding joint.
        joint: JointId,
        /// The scale applied (< 1).
        scale: f64,
    },
    /// The solver left the regular regime (damped or singular).
    SingularityEntered {
        /// Damped or singular.
        status: Status,
        /// σ_min at that step.
        sigma_min: f64,
        /// For the P6R: the singular families whose factor is small.
        families: Families,
    },
    /// The solver is regular again.
    SingularityLeft,
    /// A joint reached a position limit and was held there (reported by the integrator).
    LimitReached {
        /// The joint.
        joint: JointId,
        /// The limit value.
        value: f64,
    },
    /// A pair came below the safety distance (or started there): a warning.
    SafetyEntered {
        /// The link.
        link: LinkId,
        /// The obstacle.
        obstacle: usize,
        /// Its distance (m).
        distance: f64,
    },
    /// A link went inside an obstacle (or started there).
    Collision {
        /// The link.
        link: LinkId,
        /// The obstacle.
        obstacle: usize,
        /// How deep (m, positive).
        depth: f64,
    },
    /// Two links of the robot touch or overlap (self-collision).
    SelfCollision {
        /// The first link.
        a: LinkId,
        /// The second link.
        b: LinkId,
        /// How deep (m, positive).
        depth: f64,
    },
    /// The task yields to the constraints (DESIGN §4, "Priority").
    TaskRelaxed {
        /// ‖J q̇ − v‖ of the step.
        residual: f64,
    },
    /// The task is exact again.
    TaskRestored,
    /// The `stop` policy ended the run (reported by the loop).
    Stopped,
}

impl Event {
    /// One line naming the links, joints and obstacles (`obstacles`: those given to the step).
    pub fn describe(&self, robot: &Robot, obstacles: &[Obstacle]) -> String {
        let link = |l: &LinkId| robot.links.get(l.0).map_or("?", |l| l.name.as_str());
        let joint = |j: &JointId| robot.joints.get(j.0).map_or("?", |j| j.name.as_str());
        let obstacle = |o: &usize| obstacles.get(*o).map_or("?", |o| o.name.as_str());
        match self {
            Event::PairActivated {
                link: l,
                obstacle: o,
                distance,
            } => format!("pair activated: {} ↔ {} at {distance:.4} m", link(l), obstacle(o)),
            Event::PairReleased { link: l, obstacle: o } => {
                format!("pair released: {} ↔ {}", link(l), obstacle(o))
            }
            Event::LimitReached { joint: j, value } => {
                format!("limit reached: {} held at {value:.4}", joint(j))
            }
            Event::VelocityLimited { joint: j, scale } => {
                format!("velocity limit: {} binds, rates scaled by {scale:.3}", joint(j))
            }
            Event::SingularityEntered {
                status,
                sigma_min,
                families,
            } => {
                let name = status.as_str();
                let list: Vec<_> = families.iter().collect();
                format!("singular family entered ({name}): σ_min = {sigma_min:.3e}, families {list:?}")
            }
            Event::SingularityLeft => "singularity left: solver regular again".to_string(),
            Event::SafetyEntered {
                link: l,
                obstacle: o,
                distance,
            } => format!(
                "{} ↔ {} below the safety distance at {distance:.4} m",
                link(l),
                obstacle(o)
            ),
            Event::Collision {
                link: l,
                obstacle: o,
                depth,
            } => format!(
                "collision: {} inside {} by {}",
                link(l),
                obstacle(o),
                metres(*depth)
            ),
            Event::SelfCollision { a, b, depth } => {
                format!(
                    "self-collision: {} inside {} by {}",
                    link(a),
                    link(b),
                    metres(*depth)
                )
            }
            Event::TaskRelaxed { residual } => {
                format!("task relaxed for safety: task-rate residual {residual:.3e}")
            }
            Event::TaskRestored => "task exact again".to_string(),
            Event::Stopped => "stop: singular posture, run halted".to_string(),
        }
    }
}

/// A length for a message: four decimals in metres, or in scientific notation below 0.1 mm
/// (a first contact is often micrometres deep: `0.0000 m` would read as none).
fn metres(v: f64) -> String {
    if v.abs() >= 1e-4 || v == 0.0 {
        format!("{v:.4} m")
    } else {
        format!("{v:.2e} m")
    }
}

/// What one tick measured and decided, for observers (borrowed from the controller).
#[derive(Clone, Debug, Default)]
pub struct Report {
    /// Every (link, obstacle) pair within the report distance, nearest collider of the link.
    pub pairs: Vec<Pair>,
    /// The pairs holding a collision chain.
    pub chains: Vec<Chain>,
    /// The pairs within reach guarded by an inequality.
    pub guards: Vec<Guard>,
    /// Pairs of the robot's own links within reach (self-collision), nearest colliders.
    pub self_pairs: Vec<SelfPair>,
    /// The self pairs guarded this step.
    pub self_guards: Vec<SelfGuard>,
    /// Events of this tick.
    pub events: Vec<Event>,
    /// End-effector position error (m).
    pub position_error: f64,
    /// End-effector orientation error (rad; 0 for position-only tasks).
    pub orientation_error: f64,
    /// The joint whose velocity limit scaled the rates, and the scale.
    pub velocity_scale: Option<(JointId, f64)>,
    /// Joints whose position-limit guard binds this step.
    pub limits_binding: usize,
    /// The look-ahead escape over the self-motion, when the step takes one (DESIGN §4).
    pub escape: Option<EscapeReport>,
}

impl Report {
    /// The smallest distance between a moving link (its body not the base's) and an
    /// obstacle among the measured pairs; infinite when none was measured.
    pub fn nearest_moving(&self, robot: &Robot) -> f64 {
        self.pairs
            .iter()
            .filter(|p| robot.link(p.link).body > 0)
            .map(|p| p.distance)
            .fold(f64::INFINITY, f64::min)
    }
}

/// The escape a step takes (DESIGN §4, "Escape"): what its last search predicted.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct EscapeReport {
    /// The smallest clearance predicted over the horizon staying put (m).
    pub stay: f64,
    /// How much clearer the direction taken is predicted to be (m).
    pub gain: f64,
    /// The share of the escape speed the velocity headroom left (0–1).
    pub scale: f64,
}
