//! The look-ahead escape over the self-motion (DESIGN §4, "Escape").
//!
//! First-order authority can be nil where a short self-motion helps a lot: a ball coming at
//! an elbow toward the shoulder–wrist axis sees a normal orthogonal to the self-motion, yet a
//! swing of the elbow about that axis clears it by decimetres. So, every `refresh` seconds:
//!
//! ```text
//! look-ahead  the horizon T, in `substeps` times t_i = i T / substeps
//! stay        the smallest clearance of q at the t_i, obstacles moved along their twists
//! trigger     stay < d_s for a pair with less than full authority (< 0.1), or (r ≥ 2)
//!             stay < 0; under way, the escape goes on while stay < d_i
//! search      for each unit null vector b_i of the task rows at q, both signs (and for
//!             r = 2, 3 the corners Σ ±b_i/√r): `substeps` steps of step/substeps along
//!             each, projected back (Newton) onto the tip pose at q moved along the
//!             target's feed-forward rates to the substep's time; a path that leaves the
//!             self-motion (a joint limit, a singular posture) or brings two of the robot's
//!             own links (the self-collision candidates) within the self safety distance
//!             stops at its last substep before and stays there; the path is walked at
//!             the escape's speed (substep i at i · step / (speed · substeps), at most T)
//!             and its end held to T; the path's score is its smallest clearance, each
//!             posture with the obstacles at its time; the direction already taken gets 3
//!             margins more
//! choose      the best path, if it beats staying by `margin` × (d_i − d_s): the direction
//!             d = unit(q_end − q)
//! ```
//!
//! Between refreshes the direction is kept. The escape enters the solve as preferred rates:
//! the rest objective's component along `d` is replaced by `s · speed · d`, with `s ∈ [0, 1]`
//! the largest scale whose free motion keeps every joint within its velocity limit (the task's
//! own rates are never scaled for it). Preferred rates are projected into what the task and
//! the chains leave free, so the escape ranks above the rest posture and below the task, the
//! chains and the guards: in the prioritised solve it is part of the rates the regularisation
//! stays near. A tick whose task yields while escaping stops the escape until the next search.
//! Fixed work, with P paths (2r, or 2r + 2^r for r = 2, 3): at most `P · substeps`
//! projections (4 Newton iterations each), `(P + 1) · substeps + P` distance evaluations and
//! `P · substeps` tests of the self-collision candidates a refresh (fewer: a path that can
//! no longer win is dropped), none allocating, spread over the ticks: the staying prediction
//! and the first path at the refresh, one path a tick after (the last direction kept until
//! the search ends).

use crate::control::ControlError;
use crate::control::avoidance::{Avoidance, ESCAPE_HEADROOM, FULL_AUTHORITY};
use crate::control::extended as rows;
use crate::control::linalg::dot;
use crate::control::report::EscapeReport;
use crate::control::selfmotion::SelfMotion;
use crate::kinematics::Robot;
use crate::spatial::screw::Pose;
use crate::world::{Ahead, Obstacle, RobotGeometry};
use nalgebra::{Rotation3, Translation3, Vector3};

/// Newton iterations per projected substep.
const NEWTON: usize = 4;
/// A substep's end counts as on the self-motion when its errors are within this (m, rad).
const ON_MANIFOLD: f64 = 1e-5;
/// The preference for the direction already taken, in margins.
const KEEP: f64 = 3.0;
/// How long staying follows the target's feed-forward rates (s): a straight extrapolation
/// holds only that long (a circle's tangent leaves it; over the whole horizon, the escape ran
/// on the seed's plane scene and a hundred turns of a circle drifted 0.13 rad).
const FOLLOW: f64 = 0.25;
/// Newton iterations of staying's projection: the tip moves centimetres in `FOLLOW`, and one
/// step is right to second order (four cost 0.7 M more instructions on the seed scene's run
/// and chose the same in both generated suites).
const FOLLOW_NEWTON: usize = 1;

/// The largest number of free directions whose corners are tried too (2^r paths more).
const CORNERS_UP_TO: usize = 3;

/// The paths of a search over `r` free directions: both signs of each, and for
/// 2 ≤ r ≤ [`CORNERS_UP_TO`] the 2^r corners `Σ ±b_i / √r` of their cube (the way out of a
/// 3-D self-motion is seldom along one basis vector; with the trigger on predicted contact,
/// over seven other draws of the generated suites, 218 avoidable violations → 207).
fn paths(r: usize) -> usize {
    if (2..=CORNERS_UP_TO).contains(&r) {
        2 * r + (1 << r)
    } else {
        2 * r
    }
}

/// The tip pose `tau` seconds on from `tip`, moved along the target's feed-forward rates
/// `[v; ω]` (base frame): where the task takes the tip while an escape path is walked.
fn ahead(tip: &Pose, rates: &[f64; 6], tau: f64) -> Pose {
    if rates.iter().all(|r| *r == 0.0) {
        return *tip;
    }
    let v = Vector3::new(rates[0], rates[1], rates[2]);
    let w = Vector3::new(rates[3], rates[4], rates[5]);
    Pose::from_parts(
        Translation3::from(tip.translation.vector + v * tau),
        Rotation3::from_scaled_axis(w * tau) * tip.rotation,
    )
}

/// The escape's state and buffers.
#[derive(Clone, Debug)]
pub(crate) struct Escape {
    sm: SelfMotion,
    trial: Vec<f64>,
    /// The last substep of a path that was on the self-motion.
    good: Vec<f64>,
    best: Vec<f64>,
    row: Vec<f64>,
    /// The unit joint-space direction of the path being walked.
    way: Vec<f64>,
    /// The unit joint-space direction of the escape, when `active`.
    direction: Vec<f64>,
    active: bool,
    /// Whether the last search took a direction (kept in `direction`).
    was_active: bool,
    /// The predicted clearances of the last search: staying, and the best end.
    stay: f64,
    gain: f64,
    /// The time of the next search.
    next: f64,
    /// The scale of the step's escape speed (velocity headroom), for its stages.
    scale: f64,
    /// The search under way, one path a tick, from the posture `origin`.
    search: Option<Search>,
    origin: Vec<f64>,
}

/// A search under way: the next path, how many, the tip pose the paths start from and the
/// target's rates that move it, the best score so far (staying plus the margin to begin
/// with) and whether a path beat it, whether the escape was on when the search began, and
/// whether an obstacle moves.
#[derive(Clone, Copy, Debug)]
struct Search {
    next: usize,
    paths: usize,
    tip: Pose,
    rates: [f64; 6],
    best: f64,
    found: bool,
    was: bool,
    moving: bool,
}

impl Escape {
    pub fn new(robot: &Robot, shapes: &RobotGeometry, mask: crate::davies::virtual_chain::TaskMask) -> Self {
        let n = robot.dof();
        Escape {
            sm: SelfMotion::new(robot, shapes, mask, 64),
            trial: vec![0.0; n],
            good: vec![0.0; n],
            best: vec![0.0; n],
            row: vec![0.0; n],
            way: vec![0.0; n],
            direction: vec![0.0; n],
            active: false,
            was_active: false,
            stay: f64::INFINITY,
            gain: 0.0,
            next: f64::NEG_INFINITY,
            scale: 0.0,
            search: None,
            origin: vec![0.0; n],
        }
    }

    /// Room for `obstacles` obstacles.
    pub fn reserve(&mut self, robot: &Robot, obstacles: usize) {
        self.sm.reserve(robot, obstacles);
    }

    /// Forgets the direction: the next step searches again.
    pub fn reset(&mut self) {
        self.active = false;
        self.was_active = false;
        self.search = None;
        self.next = f64::NEG_INFINITY;
    }

    /// Whether the step escapes.
    pub fn active(&self) -> bool {
        self.active
    }

    /// Stops the escape until the next search (the task yielded while escaping).
    pub fn yield_to_task(&mut self) {
        self.active = false;
    }

    /// What the step's escape is, for the report (`None`: not escaping).
    pub fn report(&self) -> Option<EscapeReport> {
        self.active.then_some(EscapeReport {
            stay: self.stay,
            gain: self.gain,
            scale: self.scale,
        })
    }

    /// At the step (time `t`, posture `q`, whose smallest moving-link distance the step
    /// measured is `now`, the target's feed-forward rates `rates`; the obstacles and the
    /// robot's self-collision candidates, collider pairs): searches again when due, else keeps
    /// the direction.
    pub fn update(
        &mut self,
        t: f64,
        robot: &Robot,
        shapes: &RobotGeometry,
        (q, now, rates): (&[f64], f64, &[f64; 6]),
        (obstacles, self_pairs): (&[Obstacle], &[(usize, usize)]),
        a: &Avoidance,
    ) -> Result<(), ControlError> {
        let e = &a.escape;
        if !e.enabled || obstacles.is_empty() || e.speed == 0.0 {
            self.active = false;
            self.was_active = false;
            self.search = None;
            return Ok(());
        }
        // A time before the last search (a loop restarted) searches again.
        let restarted = t < self.next - e.refresh;
        if restarted {
            self.search = None;
        }
        // A search under way takes its next path; between searches the direction is kept.
        if self.search.is_some() {
            return self.advance(robot, shapes, (obstacles, self_pairs), a);
        }
        if t < self.next && !restarted {
            return Ok(());
        }
        self.next = t + e.refresh;
        let cutoff = a.reach();
        // The time each substep's posture is judged at.
        let dt = e.horizon / e.substeps as f64;
        // Staying put, scored as the paths are: the smallest clearance over the substeps'
        // times, with the obstacles moved along their twists, and the posture following the
        // tip pose moved along the target's feed-forward rates for `FOLLOW` seconds (its
        // smallest motion: each substep projected from the last), as a path with no
        // self-motion; once, at the step's own clearance, when no obstacle moves and the task
        // holds the tip still. (Held where it was, a tracking task among still obstacles was
        // never predicted closer: a link held at d_s by its chain while the task pressed it in
        // never started an escape, and the task yielded.)
        let moving = obstacles.iter().any(|o| o.twist.iter().any(|v| *v != 0.0));
        let tracking = rates.iter().any(|r| *r != 0.0);
        // Among still obstacles, the substeps past `FOLLOW` would repeat the last one.
        let times = if moving {
            e.substeps
        } else if tracking {
            ((FOLLOW / dt).ceil() as usize).clamp(1, e.substeps)
        } else {
            1
        };
        let tip = if tracking {
            Some(self.sm.tip_at(robot, q))
        } else {
            None
        };
        let mut stay = f64::INFINITY;
        // The smallest authority among the pairs predicted below d_s (for a start), over the
        // basis at q, built when the first such pair is found.
        let mut authority: f64 = 1.0;
        let mut rank = None;
        self.trial.copy_from_slice(q);
        for i in 1..=times {
            let then = Ahead {
                obstacles,
                seconds: dt * i as f64,
            };
            let c = if let Some(tip) = &tip {
                let target = ahead(tip, rates, then.seconds.min(FOLLOW));
                // Short of the target (one step; a limit, a singular posture), the posture
                // reached is still what staying without self-motion comes to.
                self.sm
                    .project(robot, &target, &mut self.trial, FOLLOW_NEWTON, ON_MANIFOLD);
                self.sm.clearance(robot, shapes, &self.trial, then, cutoff)?
            } else if moving {
                self.sm.clearance(robot, shapes, q, then, cutoff)?
            } else {
                now.min(cutoff)
            };
            stay = stay.min(c);
            if c < a.safety_distance && !self.was_active {
                let built = rank.is_none();
                let r = *rank.get_or_insert_with(|| self.sm.basis(robot, q));
                // The substep's pairs for the nearest one's row: measured again when the
                // basis just moved the kinematics to q, or when the step's own clearance
                // stood in for them.
                if built || !(moving || tracking) {
                    let at = if tracking { &self.trial } else { q };
                    self.sm.clearance(robot, shapes, at, then, cutoff)?;
                }
                authority = authority.min(self.authority(robot, r));
            }
        }
        self.stay = stay;
        if stay >= a.influence_distance || (stay >= a.safety_distance && !self.was_active) {
            self.active = false;
            self.was_active = false;
            self.gain = 0.0;
            return Ok(());
        }
        // An escape starts when staying is predicted to come below the safety distance, for a
        // pair a chain cannot move: the smallest authority among the pairs predicted below it
        // is less than full (where a chain has authority, its first-order law is the seed's,
        // and it suffices). With two free directions or more it starts too when staying is
        // predicted into contact: the chains may hold the pair nearest now while the obstacle
        // goes on to a link none holds (6R #60: link4 held at authority 0.14, the ball went on
        // to the hand, the task yielded); the escape takes one direction and leaves the others
        // to the chains. With one it would take the chain's only one (iiwa tangent#246
        // collided). Under way, it goes on until nothing is predicted within the influence
        // distance (a pair's authority changes as the escape moves; switching on it, or on
        // d_s, would chatter).
        let contact = stay < 0.0 && self.sm.redundancy(robot) >= 2;
        if !self.was_active && authority >= FULL_AUTHORITY && !contact {
            self.active = false;
            self.gain = 0.0;
            return Ok(());
        }
        // The search, one path a tick from this one on (the paths start at this posture; the
        // last direction is kept until the search ends).
        let r = self.sm.basis(robot, q);
        let tip = robot.tip_pose(self.sm.kinematics());
        self.origin.copy_from_slice(q);
        self.search = Some(Search {
            next: 0,
            paths: paths(r),
            tip,
            rates: *rates,
            best: stay + e.margin * (a.influence_distance - a.safety_distance),
            found: false,
            was: self.was_active,
            moving,
        });
        self.advance(robot, shapes, (obstacles, self_pairs), a)
    }

    /// One path of the search under way, and its end after the last.
    fn advance(
        &mut self,
        robot: &Robot,
        shapes: &RobotGeometry,
        (obstacles, self_pairs): (&[Obstacle], &[(usize, usize)]),
        a: &Avoidance,
    ) -> Result<(), ControlError> {
        let Some(mut search) = self.search else {
            return Ok(());
        };
        let e = &a.escape;
        let margin = e.margin * (a.influence_distance - a.safety_distance);
        let h = e.step / e.substeps as f64;
        // The path is walked at the escape's speed (the time it takes), and its end is held
        // for the rest of the horizon.
        let pace = e.step / e.speed;
        let dt = pace / e.substeps as f64;
        let c = search.next;
        if c < search.paths {
            self.way_of(c);
            self.trial.copy_from_slice(&self.origin);
            let mut score = f64::INFINITY;
            // The substeps projected onto the tip pose; a path that leaves the self-motion
            // (a joint limit, a singular posture) stops at its last projected substep and
            // stays there for the rest of the horizon.
            let mut reached = 0;
            // A path whose score, with the keep bonus, can no longer beat the best so far
            // is dropped at once (the score only falls along a path): the choice is the
            // same, with fewer evaluations.
            let bonus = if search.was { KEEP * margin } else { 0.0 };
            let mut lost = false;
            for i in 1..=e.substeps {
                if score + bonus <= search.best {
                    lost = true;
                    break;
                }
                let then = Ahead {
                    obstacles,
                    seconds: (dt * i as f64).min(e.horizon),
                };
                if reached + 1 == i {
                    self.good.copy_from_slice(&self.trial);
                    self.trial
                        .iter_mut()
                        .zip(&self.way)
                        .for_each(|(x, b)| *x += h * b);
                    // The basis stays that of the search's posture: the projection does
                    // not touch it.
                    let tip = ahead(&search.tip, &search.rates, then.seconds);
                    let on = self
                        .sm
                        .project(robot, &tip, &mut self.trial, NEWTON, ON_MANIFOLD)
                        .within(ON_MANIFOLD);
                    // On the self-motion, and the robot's own links kept apart (the self
                    // guards would stop the escape there).
                    if on {
                        let clear = self.sm.clearance(robot, shapes, &self.trial, then, a.reach())?;
                        if self
                            .sm
                            .self_clear(robot, shapes, self_pairs, a.self_safety_distance)?
                        {
                            reached = i;
                            score = score.min(clear);
                            continue;
                        }
                    }
                    if reached == 0 {
                        score = f64::NEG_INFINITY;
                        break;
                    }
                    self.trial.copy_from_slice(&self.good);
                }
                // Held where it stopped: with every obstacle still, its clearance is the one
                // its last substep had, already in the score.
                if !search.moving {
                    break;
                }
                score = score.min(self.sm.clearance(robot, shapes, &self.trial, then, a.reach())?);
            }
            if pace < e.horizon && score.is_finite() && !lost && search.moving {
                let then = Ahead {
                    obstacles,
                    seconds: e.horizon,
                };
                score = score.min(self.sm.clearance(robot, shapes, &self.trial, then, a.reach())?);
            }
            // Keeping on the way already taken is preferred (no reversal on a near tie).
            let along: f64 = self
                .trial
                .iter()
                .zip(&self.origin)
                .zip(&self.direction)
                .map(|((x, q), d)| (x - q) * d)
                .sum();
            if search.was && along > 0.0 {
                score += KEEP * margin;
            }
            if score > search.best {
                search.best = score;
                self.best.copy_from_slice(&self.trial);
                search.found = true;
            }
            search.next += 1;
        }
        if search.next < search.paths {
            self.search = Some(search);
            return Ok(());
        }
        self.search = None;
        self.active = search.found;
        self.was_active = search.found;
        self.gain = 0.0;
        if self.active {
            self.gain = search.best - self.stay;
            self.direction
                .iter_mut()
                .zip(self.best.iter().zip(&self.origin))
                .for_each(|(d, (b, q))| *d = b - q);
            let norm = dot(&self.direction, &self.direction).sqrt();
            if norm > 0.0 && norm.is_finite() {
                self.direction.iter_mut().for_each(|d| *d /= norm);
            } else {
                self.active = false;
            }
        }
        Ok(())
    }

    /// Writes path `c`'s unit direction into `way`: both signs of each basis vector first,
    /// then (r ≥ 2) every corner `Σ ±b_i / √r`.
    fn way_of(&mut self, c: usize) {
        let r = self.sm.rank();
        if c < 2 * r {
            let sign = if c.is_multiple_of(2) { 1.0 } else { -1.0 };
            let b = self.sm.direction(c / 2);
            self.way.iter_mut().zip(b).for_each(|(w, b)| *w = sign * b);
            return;
        }
        let k = c - 2 * r;
        let scale = 1.0 / (r as f64).sqrt();
        self.way.iter_mut().for_each(|w| *w = 0.0);
        for i in 0..r {
            let sign = if k >> i & 1 == 0 { scale } else { -scale };
            let b = self.sm.direction(i);
            self.way.iter_mut().zip(b).for_each(|(w, b)| *w += sign * b);
        }
    }

    /// The authority (DESIGN §4) of the nearest pair of the last clearance measured at the
    /// posture of the `r` basis vectors: the share of its row `nᵀ J_p` in the null space.
    /// 1 when there is no pair (nothing to escape from).
    fn authority(&mut self, robot: &Robot, r: usize) -> f64 {
        let Some(p) = self.sm.nearest(robot).copied() else {
            return 1.0;
        };
        rows::normal_row(
            robot,
            self.sm.kinematics(),
            p.link,
            &p.point_on_link,
            &p.normal,
            &mut self.row,
        );
        let norm = dot(&self.row, &self.row).sqrt();
        if norm.is_nan() || norm <= 0.0 {
            return 0.0;
        }
        let inside: f64 = (0..r).map(|i| dot(self.sm.direction(i), &self.row).powi(2)).sum();
        inside.sqrt() / norm
    }

    /// The scale of the escape speed for the step: the largest `s ∈ [0, 1]` with
    /// `|x_i + s·Δ_i| ≤ 0.9 limit_i` (or no larger than `|x_i|` where the free motion `x`
    /// already exceeds it), `Δ` the change [`Escape::apply`] makes to the preferred rates
    /// `bias`. Kept for the step's stages.
    pub fn set_scale(&mut self, speed: f64, bias: &[f64], free: &[f64], limits: &[f64]) {
        let along = dot(bias, &self.direction);
        let mut s: f64 = 1.0;
        for ((&x, &d), &limit) in free.iter().zip(&self.direction).zip(limits) {
            let delta = (speed - along) * d;
            if delta == 0.0 || !limit.is_finite() {
                continue;
            }
            let room = (ESCAPE_HEADROOM * limit).max(x.abs());
            // |x + s δ| ≤ room for s in [0, 1]: the binding side is the one δ moves toward.
            let to = if delta > 0.0 {
                (room - x) / delta
            } else {
                (-room - x) / delta
            };
            s = s.min(to.max(0.0));
        }
        self.scale = s;
    }

    /// Replaces the component along the escape direction of the preferred rates `bias` by
    /// `scale · speed` (nothing when the escape is not active).
    pub fn apply(&self, speed: f64, bias: &mut [f64]) {
        if !self.active {
            return;
        }
        let along = dot(bias, &self.direction);
        let change = self.scale * (speed - along);
        bias.iter_mut()
            .zip(&self.direction)
            .for_each(|(b, d)| *b += change * d);
    }
}
