//! The verdict in time, for one free direction (DESIGN §4, "The verdict in time"): could the
//! robot, from its posture at `t0`, with the tip on the moving target at every instant and
//! every joint within its velocity limit, have kept every moving link at least the safety
//! distance from the obstacles up to `t1`? The instant's oracle ([`super::best_clearance`])
//! ignores the way there; this follows it.
//!
//! With redundancy 1 the self-motion at an instant is a curve, and what is reachable on it is
//! a set of arcs. They are followed as samples, in slices of `slice` seconds:
//!
//! ```text
//! follow    every sample projected (Newton) onto the target at the slice's time; one
//!           that cannot be (a joint limit, a singular posture) or is nearer an obstacle
//!           than d_s − slack, or brings two of the robot's own links together, is lost
//! extend    from every sample, both ways along the curve, steps of `spacing` (each
//!           projected back), as far as the velocity limits allow with the move onto the
//!           target: `s` along the unit null vector b with |f + s b| ≤ v · slice for every
//!           joint (v its velocity limit times `speed_share`, f the sample's move onto the
//!           target; first order, the limits 5% wider),
//!           plus what the last slice left under a spacing; a walk stops at a step that is
//!           not clear or lands within half a spacing of a sample; a sample whose range
//!           leaves out where it is (the task's own motion pushes it along the curve) is
//!           dropped, and the samples its walk reached in the range kept
//! verdict   no sample left: the clearance could not be kept (lost at that slice's time);
//!           else the best clearance of the samples at t1
//! ```
//!
//! Each choice errs toward "kept": the range is first order and taken 5% wide, a sample
//! counts as clear down to `slack` under d_s, the clearance is judged at the slices only,
//! and a walk may pass a part of a spacing beyond its range. So a verdict of "lost" is a
//! proof, up to the sampling of the curve (`spacing`; a sample Newton cannot bring onto the
//! target, near a singular posture, is lost too), that no motion within the velocity limits
//! kept both the task and the clearance from that start; "kept" is what the sampling could
//! not rule out.

use crate::control::selfmotion::SelfMotion;
use crate::davies::virtual_chain::TaskMask;
use crate::kinematics::Robot;
use crate::spatial::screw::Pose;
use crate::world::{Ahead, Obstacle, RobotGeometry};

use super::ReachError;

/// How finely the verdict in time samples.
#[derive(Clone, Debug, PartialEq)]
pub struct InTimeOptions {
    /// The time between slices (s).
    pub slice: f64,
    /// The joint-space spacing of samples along the curve (rad, or m for a prismatic joint).
    pub spacing: f64,
    /// How far under the safety distance a sample still counts as clear (m).
    pub slack: f64,
    /// Samples at most (more: no verdict).
    pub max_samples: usize,
    /// The robot's own collider pairs a sample must keep `self_safety` apart (see
    /// [`super::self_pairs`]).
    pub self_pairs: Vec<(usize, usize)>,
    /// The distance those pairs must keep (m).
    pub self_safety: f64,
    /// The share of each joint's velocity limit a motion may use (1: all of it; the escape
    /// fills 0.9 of it, so a verdict of "kept" at 1 and "lost" at 0.9 names a violation only
    /// a motion at more than the controller's headroom avoided).
    pub speed_share: f64,
}

impl Default for InTimeOptions {
    fn default() -> Self {
        InTimeOptions {
            slice: 0.02,
            spacing: 0.02,
            slack: 0.002,
            max_samples: 3000,
            self_pairs: Vec::new(),
            self_safety: 0.0,
            speed_share: 1.0,
        }
    }
}

/// The verdict in time.
#[derive(Clone, Debug, PartialEq)]
pub struct InTime {
    /// The time no reachable posture was clear any more (`None`: some still was at `t1`).
    pub lost_at: Option<f64>,
    /// The best clearance of the reachable postures at `t1` (m; `None` when lost).
    pub clearance: Option<f64>,
    /// The most samples held at once.
    pub samples: usize,
    /// When kept, a motion that kept both: the clearest sample at `t1` and the samples it
    /// came from, one posture a slice from `t0` to `t1` (empty when lost). Each posture is
    /// on the target at its time and clear by d_s − slack; between any two, each joint moved
    /// at most its velocity limit times the time between them, 5% wide, plus two spacings
    /// (a walk's steps follow the curve, and a slice may take up to a spacing the last one
    /// left).
    pub witness: Vec<(f64, Vec<f64>)>,
}

/// The world the verdict follows: the obstacles at a time (written into the slice given, one
/// per obstacle) and the target pose at a time.
pub trait Timeline {
    /// The obstacles at `t`.
    fn obstacles_at(&self, t: f64, obstacles: &mut [Obstacle]);
    /// The target pose at `t`.
    fn target_at(&self, t: f64) -> Pose;
}

/// Newton iterations of a projection.
const NEWTON: usize = 8;
/// A projected posture is on the target within this (m, rad).
const ON_TARGET: f64 = 1e-6;
/// Steps at most per walk and slice (with no velocity limit, the walk is not unbounded).
const MAX_WALK: usize = 64;
/// How much wider than the velocity limits the range of a slice is taken (the first-order
/// range along the tangent misses the curve's bend).
const BEND: f64 = 1.05;

/// The verdict in time for `robot` (redundancy 1 under `mask`) from `q0` at `t0` to `t1`
/// among `obstacles` (moved by `world`, which also gives the target), at `safety`. `None`
/// when `q0` is not brought onto the target at `t0` or the samples outgrow
/// `options.max_samples`; lost at `t0` when the start is on the target but not clear.
pub fn in_time(
    (robot, shapes): (&Robot, &RobotGeometry),
    mask: TaskMask,
    (world, obstacles): (&dyn Timeline, &[Obstacle]),
    (t0, t1): (f64, f64),
    q0: &[f64],
    safety: f64,
    options: &InTimeOptions,
) -> Result<Option<InTime>, ReachError> {
    robot.check_vector("from", q0)?;
    check(options, t0, t1)?;
    let n = robot.dof();
    let sm = SelfMotion::new(robot, shapes, mask, obstacles.len());
    let r = sm.redundancy(robot);
    if r != 1 {
        return Err(ReachError::Option {
            key: "mask",
            reason: format!("the verdict in time follows one free direction; this task leaves {r}"),
        });
    }
    let mut world_now = obstacles.to_vec();
    let mut walk = Walk {
        sm,
        samples: Vec::new(),
        clear: Vec::new(),
        credit: Vec::new(),
        shift: Vec::new(),
        tangent: vec![0.0; n],
        node: Vec::new(),
        history: Lineage::default(),
        q: vec![0.0; n],
        b: vec![0.0; n],
        last: vec![0.0; n],
        floor: safety - options.slack,
    };
    // The start, on the target at t0 (not clear there: lost at once).
    world.obstacles_at(t0, &mut world_now);
    walk.q.copy_from_slice(q0);
    let target = world.target_at(t0);
    if !walk
        .sm
        .project(robot, &target, &mut walk.q, NEWTON, ON_TARGET)
        .within(ON_TARGET)
    {
        return Ok(None);
    }
    let Some(c) = walk.settle(&Slice {
        robot,
        shapes,
        target: &target,
        obstacles: &world_now,
        options,
    })?
    else {
        return Ok(Some(InTime {
            lost_at: Some(t0),
            clearance: None,
            samples: 0,
            witness: Vec::new(),
        }));
    };
    walk.samples.extend_from_slice(&walk.q);
    walk.clear.push(c);
    walk.credit.push([0.0; 2]);
    let root = walk.history.push(t0, &walk.q, None);
    walk.node.push(root);
    let mut most = 1;
    let slices = ((t1 - t0) / options.slice).ceil().max(1.0) as usize;
    for k in 1..=slices {
        let t = (t0 + k as f64 * options.slice).min(t1);
        world.obstacles_at(t, &mut world_now);
        let target = world.target_at(t);
        let at = Slice {
            robot,
            shapes,
            target: &target,
            obstacles: &world_now,
            options,
        };
        walk.follow(&at, t)?;
        if walk.clear.is_empty() {
            return Ok(Some(InTime {
                lost_at: Some(t),
                clearance: None,
                samples: most,
                witness: Vec::new(),
            }));
        }
        if !walk.extend(&at, t)? {
            return Ok(None);
        }
        most = most.max(walk.clear.len());
    }
    let best = (0..walk.clear.len()).max_by(|a, b| walk.clear[*a].total_cmp(&walk.clear[*b]));
    Ok(Some(InTime {
        lost_at: None,
        clearance: best.map(|i| walk.clear[i]),
        samples: most,
        witness: best.map_or_else(Vec::new, |i| walk.history.path(walk.node[i], n)),
    }))
}

/// Every posture a sample held at a slice, with the one it came from (one slice earlier):
/// the witness of a verdict of "kept" is read back from it.
#[derive(Default)]
struct Lineage {
    postures: Vec<f64>,
    times: Vec<f64>,
    parent: Vec<Option<usize>>,
}

impl Lineage {
    /// Records posture `q` at `t`, reached from entry `parent`; its entry.
    fn push(&mut self, t: f64, q: &[f64], parent: Option<usize>) -> usize {
        self.postures.extend_from_slice(q);
        self.times.push(t);
        self.parent.push(parent);
        self.times.len() - 1
    }

    /// The postures from the start to entry `last`, with their times.
    fn path(&self, last: usize, n: usize) -> Vec<(f64, Vec<f64>)> {
        let mut path = Vec::new();
        let mut at = Some(last);
        while let Some(i) = at {
            path.push((self.times[i], self.postures[i * n..(i + 1) * n].to_vec()));
            at = self.parent[i];
        }
        path.reverse();
        path
    }
}

/// What a slice judges against: the robot, the target and the obstacles at its time.
#[derive(Clone, Copy)]
struct Slice<'a> {
    robot: &'a Robot,
    shapes: &'a RobotGeometry,
    target: &'a Pose,
    obstacles: &'a [Obstacle],
    options: &'a InTimeOptions,
}

/// The samples (postures, `n` each), their clearances and how far along the curve each may
/// still go (the velocity budget not yet walked, less than a spacing after a walk), with the
/// buffers of a walk.
struct Walk {
    sm: SelfMotion,
    samples: Vec<f64>,
    clear: Vec<f64>,
    /// How far each sample may still go ahead of and behind itself along its walk's way
    /// (the part of a spacing the last slice left, or the range of this one).
    credit: Vec<[f64; 2]>,
    /// Each sample's move onto the slice's target.
    shift: Vec<f64>,
    /// The way along the curve each sample's credits point (the unit null vector of its
    /// last walk, `n` each; zero for the start): the basis may flip its sign from one slice
    /// to the next.
    tangent: Vec<f64>,
    /// Each sample's entry in `history` (its posture at the last slice).
    node: Vec<usize>,
    history: Lineage,
    q: Vec<f64>,
    b: Vec<f64>,
    last: Vec<f64>,
    floor: f64,
}

impl Walk {
    /// Projects `self.q` onto `target` and measures it among `obstacles`: its clearance, or
    /// `None` when it is off the target, not clear, or its own links come together.
    fn settle(&mut self, at: &Slice<'_>) -> Result<Option<f64>, ReachError> {
        let Slice {
            robot,
            shapes,
            target,
            obstacles,
            options: o,
        } = *at;
        if !self
            .sm
            .project(robot, target, &mut self.q, NEWTON, ON_TARGET)
            .within(ON_TARGET)
        {
            return Ok(None);
        }
        let now = Ahead {
            obstacles,
            seconds: 0.0,
        };
        let c = self.sm.clearance(robot, shapes, &self.q, now, f64::INFINITY)?;
        if c < self.floor || !self.sm.self_clear(robot, shapes, &o.self_pairs, o.self_safety)? {
            return Ok(None);
        }
        Ok(Some(c))
    }

    /// Every sample onto the slice's target (at `t`; its move there kept in `shift`); the
    /// lost ones dropped.
    fn follow(&mut self, at: &Slice<'_>, t: f64) -> Result<(), ReachError> {
        let n = at.robot.dof();
        let mut dead = vec![false; self.clear.len()];
        self.shift.clear();
        for (i, gone) in dead.iter_mut().enumerate() {
            let sample = i * n..(i + 1) * n;
            self.q.copy_from_slice(&self.samples[sample.clone()]);
            match self.settle(at)? {
                Some(c) => {
                    let before = &self.samples[sample.clone()];
                    self.shift.extend(self.q.iter().zip(before).map(|(a, b)| a - b));
                    self.samples[sample].copy_from_slice(&self.q);
                    self.clear[i] = c;
                    self.node[i] = self.history.push(t, &self.q, Some(self.node[i]));
                }
                None => {
                    // Kept in step with the samples until they are dropped together.
                    self.shift.extend(std::iter::repeat_n(0.0, n));
                    *gone = true;
                }
            }
        }
        compact(&mut self.shift, n, &dead);
        self.drop_marked(n, &dead);
        Ok(())
    }

    /// Drops the samples marked in `dead` (the first `dead.len()`; later ones all stay).
    fn drop_marked(&mut self, n: usize, dead: &[bool]) {
        compact(&mut self.samples, n, dead);
        compact(&mut self.tangent, n, dead);
        compact(&mut self.clear, 1, dead);
        compact(&mut self.credit, 1, dead);
        compact(&mut self.node, 1, dead);
    }

    /// Walks from every sample both ways along the curve as far as a slice's velocity
    /// budget allows with its move onto the target; a sample that cannot stay where that
    /// move took it is dropped (after walking to where it can be). False when the samples
    /// outgrow the options' bound. A sample walked to at `t` came, in the slice, from where
    /// its origin was at the slice before.
    fn extend(&mut self, at: &Slice<'_>, t: f64) -> Result<bool, ReachError> {
        let (robot, o) = (at.robot, at.options);
        let n = robot.dof();
        let h = o.spacing;
        let cap = (MAX_WALK + 1) as f64 * h;
        let origins = self.clear.len();
        let mut dead = vec![false; origins];
        for (i, gone) in dead.iter_mut().enumerate() {
            self.q.copy_from_slice(&self.samples[i * n..(i + 1) * n]);
            if self.sm.basis(robot, &self.q) != 1 {
                continue;
            }
            self.b.copy_from_slice(self.sm.direction(0));
            let before = &self.tangent[i * n..(i + 1) * n];
            if self.b.iter().zip(before).map(|(a, b)| a * b).sum::<f64>() < 0.0 {
                self.b.iter_mut().for_each(|b| *b = -*b);
            }
            self.tangent[i * n..(i + 1) * n].copy_from_slice(&self.b);
            let budget = o.slice * o.speed_share;
            let Some((lo, hi)) = range(robot, &self.shift[i * n..(i + 1) * n], &self.b, budget) else {
                *gone = true;
                continue;
            };
            // What is left from the last slice (under a spacing) and this slice's range.
            let [up, down] = &mut self.credit[i];
            *up = (*up + hi).min(cap);
            *down = (*down - lo).min(cap);
            let (up, down) = (*up, *down);
            if up < -down - h / 2.0 {
                *gone = true;
                continue;
            }
            let mut walked = [0usize; 2];
            for (way, (sign, reach, other)) in [(1.0, up, down), (-1.0, down, up)].into_iter().enumerate() {
                let steps = ((reach.max(0.0) / h).floor() as usize).min(MAX_WALK);
                walked[way] = steps;
                self.q.copy_from_slice(&self.samples[i * n..(i + 1) * n]);
                self.last.iter_mut().zip(&self.b).for_each(|(l, b)| *l = sign * b);
                for step in 1..=steps {
                    self.q.iter_mut().zip(&self.last).for_each(|(q, d)| *q += h * d);
                    let Some(c) = self.settle(at)? else {
                        break;
                    };
                    let s = step as f64 * h;
                    // Short of the range's far side (the move onto the target pushed the
                    // other way): passed through, not kept.
                    let within = s >= -other - h / 2.0;
                    if within {
                        if self.covered(n, h / 2.0) {
                            break;
                        }
                        self.samples.extend_from_slice(&self.q);
                        self.clear.push(c);
                        self.credit.push(if sign > 0.0 {
                            [up - s, down + s]
                        } else {
                            [up + s, down - s]
                        });
                        // The walk's way, turned back to the origin's orientation.
                        self.tangent.extend(self.last.iter().map(|l| sign * l));
                        let from = self.history.parent[self.node[i]];
                        let entry = self.history.push(t, &self.q, from);
                        self.node.push(entry);
                        if self.clear.len() > o.max_samples {
                            return Ok(false);
                        }
                    }
                    // The next step along the curve's tangent here, the same way on.
                    if self.sm.basis(robot, &self.q) != 1 {
                        break;
                    }
                    let along: f64 = self
                        .sm
                        .direction(0)
                        .iter()
                        .zip(&self.last)
                        .map(|(a, b)| a * b)
                        .sum();
                    let along = along.signum();
                    self.last
                        .iter_mut()
                        .zip(self.sm.direction(0))
                        .for_each(|(l, b)| *l = along * b);
                }
            }
            // The budget is the slice's: what a walk did not take is gone, but for a part
            // of a spacing.
            self.credit[i] = [up - walked[0] as f64 * h, down - walked[1] as f64 * h];
            // Where the move onto the target left it is out of the range: it cannot stay.
            if up < -h / 2.0 || down < -h / 2.0 {
                *gone = true;
            }
        }
        // The dropped samples out (the new ones, past `origins`, all stay).
        self.drop_marked(n, &dead);
        Ok(true)
    }

    /// Whether `self.q` lies within `radius` of a sample (joint-space norm).
    fn covered(&self, n: usize, radius: f64) -> bool {
        let r2 = radius * radius;
        self.samples
            .chunks_exact(n)
            .any(|s| s.iter().zip(&self.q).map(|(a, b)| (a - b) * (a - b)).sum::<f64>() < r2)
    }
}

/// The range `[lo, hi]` of `s` with the move `shift + s b` within every joint's velocity
/// limit over `slice` seconds (first order along the unit null vector `b`; the limits 5% wider for
/// the curve's bend, so the range errs wide); `None` when it is empty.
fn range(robot: &Robot, shift: &[f64], b: &[f64], slice: f64) -> Option<(f64, f64)> {
    let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
    for ((j, f), b) in robot.joints.iter().zip(shift).zip(b) {
        let v = j.limits.velocity * slice * BEND + 1e-12;
        if !v.is_finite() {
            continue;
        }
        if b.abs() <= 1e-12 {
            if f.abs() > v {
                return None;
            }
            continue;
        }
        let (a, c) = ((-v - f) / b, (v - f) / b);
        lo = lo.max(a.min(c));
        hi = hi.min(a.max(c));
    }
    (lo <= hi).then_some((lo, hi))
}

/// Keeps the records (`stride` values each) of `v` not marked in `dead` (the first
/// `dead.len()`; later ones all stay), in order.
fn compact<T: Copy>(v: &mut Vec<T>, stride: usize, dead: &[bool]) {
    let mut k = 0;
    for i in 0..v.len() / stride {
        if dead.get(i) == Some(&true) {
            continue;
        }
        v.copy_within(i * stride..(i + 1) * stride, k * stride);
        k += 1;
    }
    v.truncate(k * stride);
}

fn check(o: &InTimeOptions, t0: f64, t1: f64) -> Result<(), ReachError> {
    super::positive(&[
        ("slice", o.slice),
        ("spacing", o.spacing),
        ("speed_share", o.speed_share),
    ])?;
    super::not_negative(&[("slack", o.slack), ("self_safety", o.self_safety)])?;
    if !(t0.is_finite() && t1.is_finite() && t1 >= t0) {
        return Err(ReachError::Option {
            key: "t1",
            reason: format!("the span must be finite and forward, got {t0} to {t1}"),
        });
    }
    Ok(())
}
