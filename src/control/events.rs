//! What a step reports of itself: the tracking errors, the edge-triggered events
//! (singularity, safety, collision, self-collision, relaxation, velocity limit) and the step's
//! [`Regime`] (DESIGN §4), with the P6R's singular families named through the closed forms
//! (Eq. 31–32) when the robot is one.

use crate::control::Params;
use crate::control::priority::Outcome;
use crate::control::report::{Chain, Event, Regime, Report};
use crate::control::solve::Evaluated;
use crate::davies::p6r::{self, Families};
use crate::davies::solver::{Monitor, Status};
use crate::davies::virtual_chain::TaskMask;
use crate::kinematics::{JointId, Kinematics, LinkId, Robot};
use crate::spatial::screw;

/// The task-rate residual above which a step counts as relaxed: far above the round-off and
/// the regularisation of the prioritised solve, far below a visible error.
fn relaxed_threshold(rates_norm: f64) -> f64 {
    1e-6 + 1e-4 * rates_norm
}

/// The state the edge detectors keep from step to step (allocated once).
#[derive(Debug)]
pub(crate) struct Watch {
    /// The P6R's dimensions, when the robot is one: its singular families are named.
    p6r: Option<p6r::Dims>,
    was_regular: bool,
    was_relaxed: bool,
    /// Pairs below the safety distance at the last step and now, and whether inside.
    below: Vec<(LinkId, usize, bool)>,
    below_now: Vec<(LinkId, usize, bool)>,
    /// Self pairs (candidate indices) inside at the last step, and now.
    self_inside: Vec<usize>,
    self_inside_now: Vec<usize>,
}

/// What a step decided: its solve's status and monitor, and its regime.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Verdict {
    pub status: Status,
    pub monitor: Monitor,
    pub regime: Regime,
    /// The smallest signed distance of a moving link to an obstacle or another link.
    pub clearance: Option<f64>,
}

impl Watch {
    /// The detectors for `robot`, nothing seen yet.
    pub fn new(robot: &Robot) -> Self {
        Watch {
            p6r: p6r::detect(robot),
            was_regular: true,
            was_relaxed: false,
            below: Vec::new(),
            below_now: Vec::new(),
            self_inside: Vec::new(),
            self_inside_now: Vec::new(),
        }
    }

    /// Room for `pairs` measured pairs and `self_pairs` self pairs.
    pub fn reserve(&mut self, pairs: usize, self_pairs: usize) {
        self.below.reserve(pairs.saturating_sub(self.below.len()));
        self.below_now.reserve(pairs.saturating_sub(self.below_now.len()));
        self.self_inside
            .reserve(self_pairs.saturating_sub(self.self_inside.len()));
        self.self_inside_now
            .reserve(self_pairs.saturating_sub(self.self_inside_now.len()));
    }

    /// The step's tracking errors, events and regime into `report`, from its evaluation `ev`
    /// at the posture in `k`.
    pub fn finish(
        &mut self,
        robot: &Robot,
        params: &Params,
        k: &Kinematics,
        report: &mut Report,
        ev: &Evaluated,
    ) -> Verdict {
        let err = ev.error;
        report.position_error = screw::linear(&err).norm();
        report.orientation_error = if params.mask == TaskMask::POSITION {
            0.0
        } else {
            screw::angular(&err).norm()
        };
        report.limits_binding = ev.limits_binding;
        let (status, monitor) = (ev.solved.status, ev.solved.monitor);
        let regular = status == Status::Regular;
        self.singularity(k, report, status, monitor);
        let (inside, nearest) = self.safety(robot, params, report);
        let (inside_self, nearest_self) = self.self_collisions(report);
        let inside = inside | inside_self;
        let relaxed = self.relaxation(report, ev);
        let avoiding = !report.chains.is_empty()
            || report.escape.is_some()
            || ev.limits_binding > 0
            || report.guards.iter().any(|g| g.binding)
            || report.self_guards.iter().any(|g| g.binding);
        let regime = if inside {
            Regime::Collision
        } else if !regular {
            Regime::Damped
        } else if let Some(residual) = relaxed {
            Regime::TaskRelaxed { residual }
        } else if avoiding {
            Regime::Avoiding
        } else {
            Regime::Tracking
        };
        report.velocity_scale = ev.velocity_scale.map(|(i, s)| (JointId(i), s));
        if let Some((joint, scale)) = report.velocity_scale {
            report.events.push(Event::VelocityLimited { joint, scale });
        }
        Verdict {
            status,
            monitor,
            regime,
            clearance: match (nearest, nearest_self) {
                (Some(a), Some(b)) => Some(a.min(b)),
                (a, b) => a.or(b),
            },
        }
    }

    /// The solver leaving or regaining the regular regime.
    fn singularity(&mut self, k: &Kinematics, report: &mut Report, status: Status, monitor: Monitor) {
        let regular = status == Status::Regular;
        if !regular && self.was_regular {
            let families = self
                .p6r
                .map(|d| p6r_families(&d, k, report.chains.first()))
                .unwrap_or_default();
            report.events.push(Event::SingularityEntered {
                status,
                sigma_min: monitor.sigma_min,
                families,
            });
        } else if regular && !self.was_regular {
            report.events.push(Event::SingularityLeft);
        }
        self.was_regular = regular;
    }

    /// Safety and collision, edge-triggered per pair (a start below d_s is reported too).
    /// Returns whether a moving link is inside an obstacle, and the smallest distance.
    fn safety(&mut self, robot: &Robot, params: &Params, report: &mut Report) -> (bool, Option<f64>) {
        let d_s = params.avoidance.safety_distance;
        self.below_now.clear();
        let (mut inside, mut nearest) = (false, f64::INFINITY);
        for p in report.pairs.iter().filter(|p| robot.link(p.link).body > 0) {
            nearest = nearest.min(p.distance);
            if p.distance >= d_s {
                continue;
            }
            let now_inside = p.distance < 0.0;
            inside |= now_inside;
            let before = self
                .below
                .iter()
                .find(|b| (b.0, b.1) == (p.link, p.obstacle))
                .map(|b| b.2);
            if before.is_none() {
                report.events.push(Event::SafetyEntered {
                    link: p.link,
                    obstacle: p.obstacle,
                    distance: p.distance,
                });
            }
            if now_inside && before != Some(true) {
                report.events.push(Event::Collision {
                    link: p.link,
                    obstacle: p.obstacle,
                    depth: -p.distance,
                });
            }
            self.below_now.push((p.link, p.obstacle, now_inside));
        }
        std::mem::swap(&mut self.below, &mut self.below_now);
        (inside, (nearest < f64::INFINITY).then_some(nearest))
    }

    /// Self-collision, edge-triggered per candidate pair. Returns whether two links overlap,
    /// and the smallest distance of two links.
    fn self_collisions(&mut self, report: &mut Report) -> (bool, Option<f64>) {
        self.self_inside_now.clear();
        let mut inside = false;
        let nearest = report.self_pairs.iter().map(|p| p.distance).reduce(f64::min);
        for p in report.self_pairs.iter().filter(|p| p.distance < 0.0) {
            inside = true;
            if !self.self_inside.contains(&p.candidate) {
                report.events.push(Event::SelfCollision {
                    a: p.a,
                    b: p.b,
                    depth: -p.distance,
                });
            }
            self.self_inside_now.push(p.candidate);
        }
        std::mem::swap(&mut self.self_inside, &mut self.self_inside_now);
        (inside, nearest)
    }

    /// The task yielding to the constraints, or exact again. Returns the residual of a
    /// relaxed step.
    fn relaxation(&mut self, report: &mut Report, ev: &Evaluated) -> Option<f64> {
        let relaxed = match ev.outcome {
            Outcome::Relaxed { residual, .. } if residual > relaxed_threshold(ev.rates_norm) => {
                Some(residual)
            }
            _ => None,
        };
        match (relaxed, self.was_relaxed) {
            (Some(residual), false) => report.events.push(Event::TaskRelaxed { residual }),
            (None, true) => report.events.push(Event::TaskRestored),
            _ => {}
        }
        self.was_relaxed = relaxed.is_some();
        relaxed
    }
}

/// The P6R's singular families (DESIGN §1, Eq. 31) at the posture in `k` that are near zero,
/// the last factor through the normal of the step's first `chain` (none without one).
fn p6r_families(d: &p6r::Dims, k: &Kinematics, chain: Option<&Chain>) -> Families {
    let Some(c) = chain else {
        return Families::default();
    };
    let q7: [f64; 7] = std::array::from_fn(|i| k.q[i]);
    let f = p6r::factors(d, &q7, 0.0, 0.0);
    let u_dot_y4 = c.contact.normal.dot(&p6r::y4(&q7));
    p6r::families(&p6r::Factors { u_dot_y4, ..f }, 0.05)
}
