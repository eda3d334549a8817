//! Pair selection (DESIGN §4): which measured pairs get a collision chain (urgency from the
//! free motion, authority over the self-motion, a cap per obstacle, up to the redundancy),
//! which are guarded by an inequality instead, and where each attaches.

use nalgebra::Vector3;

use crate::control::avoidance::{Avoidance, MIN_AUTHORITY, Selection};
use crate::control::evaluation::At;
use crate::control::extended as rows;
use crate::control::linalg::dot;
use crate::control::report::{Chain, Contact, Event, Guard, Report};
use crate::control::workspace::Workspace;
use crate::control::{Method, Params};
use crate::kinematics::{Kinematics, LinkId, Robot};
use crate::world::{Distances, Obstacle, Pair, RobotGeometry};

/// A guarded pair closer than `d_s + WITNESS_BAND (d_i − d_s)` has every witness point of its
/// contact manifold guarded, not only the nearest.
const WITNESS_BAND: f64 = 0.25;

/// The obstacle's own velocity along the normal of pair `p`, at its witness point.
fn obstacle_rate(p: &Pair, obstacles: &[Obstacle]) -> f64 {
    p.normal
        .dot(&obstacles[p.obstacle].point_velocity(&p.point_on_obstacle))
}

/// Where a chain on pair `p` attaches at the posture in `k`: the fixed point `attach` when
/// `p` is on its link, else the witness point.
fn attachment_point(
    attach: Option<(LinkId, Vector3<f64>)>,
    robot: &Robot,
    k: &Kinematics,
    p: &Pair,
) -> Vector3<f64> {
    match attach {
        Some((link, local)) if link == p.link => robot.point_on_link(k, link, &local),
        _ => p.point_on_link,
    }
}

/// Row `k` of `basis` (rows of `n`) with its parts along the unit rows before it removed;
/// returns its norm then and the row.
fn orthogonalise(basis: &mut [f64], k: usize, n: usize) -> (f64, &mut [f64]) {
    let (done, row) = basis.split_at_mut(k * n);
    let row = &mut row[..n];
    for b in done.chunks_exact(n) {
        let d = dot(b, row);
        row.iter_mut().zip(b).for_each(|(r, x)| *r -= d * x);
    }
    let left = row.iter().map(|v| v * v).sum::<f64>().sqrt();
    (left, row)
}

/// The pairs a step measured, and how urgently each needs a chain (finite: a candidate;
/// lower is more urgent).
struct Candidates<'a> {
    robot: &'a Robot,
    /// The link of a fixed attachment: only its pairs get chains.
    fixed: Option<LinkId>,
    pairs: &'a [Pair],
    urgency: &'a [f64],
    redundancy: usize,
}

/// The indices into `c.pairs` of those that get a collision chain, into `out`: the candidates
/// on a link some joint moves, most urgent first, at most `chains_per_obstacle` per obstacle
/// and `min(redundancy, max_chains)` in all, and only those that `accept` (called in that
/// order, on the candidates the caps leave: the authority test). `per_obstacle` is scratch.
fn select(
    a: &Avoidance,
    c: &Candidates,
    per_obstacle: &mut Vec<(usize, usize)>,
    out: &mut Vec<usize>,
    mut accept: impl FnMut(usize) -> bool,
) {
    let (pairs, urgency) = (c.pairs, c.urgency);
    out.clear();
    out.extend((0..pairs.len()).filter(|&i| {
        let p = &pairs[i];
        let on_link = c.fixed.is_none_or(|link| p.link == link);
        on_link && urgency[i].is_finite() && c.robot.link(p.link).body > 0
    }));
    // Unstable sort (no allocation) with the index as tie-break: the order of a stable one.
    out.sort_unstable_by(|&a, &b| urgency[a].total_cmp(&urgency[b]).then(a.cmp(&b)));
    per_obstacle.clear();
    let limit = c.redundancy.min(a.max_chains.unwrap_or(usize::MAX));
    let mut kept = 0;
    out.retain(|&i| {
        if kept >= limit {
            return false;
        }
        let o = pairs[i].obstacle;
        let count = match per_obstacle.iter().position(|(k, _)| *k == o) {
            Some(at) => at,
            None => {
                per_obstacle.push((o, 0));
                per_obstacle.len() - 1
            }
        };
        if per_obstacle[count].1 >= a.chains_per_obstacle || !accept(i) {
            return false;
        }
        per_obstacle[count].1 += 1;
        kept += 1;
        true
    });
}

/// Selection's state from step to step and its scratch space (allocated once).
#[derive(Debug)]
pub(crate) struct Selector {
    /// The fixed attachment, resolved (None: the witness point).
    attach: Option<(LinkId, Vector3<f64>)>,
    redundancy: usize,
    /// Null-space dimensions kept from the chains this step (the escape's, DESIGN §4).
    reserved: usize,
    /// The pairs (link, obstacle) holding a chain at the last step.
    previous: Vec<(LinkId, usize)>,
    per_obstacle: Vec<(usize, usize)>,
    /// How urgently each pair needs a chain (infinite: not a candidate).
    urgency: Vec<f64>,
    selected: Vec<usize>,
    /// Authority of each selected pair, and the unit null-space parts of their rows.
    authority: Vec<Option<f64>>,
    basis: Vec<f64>,
    /// The other witness points of a guarded pair.
    witnesses: Vec<Pair>,
}

impl Selector {
    /// Selection for `robot` under `params` (validated), the chains attached at `attach`.
    pub fn new(robot: &Robot, params: &Params, attach: Option<(LinkId, Vector3<f64>)>) -> Self {
        let n = robot.dof();
        Selector {
            attach,
            redundancy: n - params.mask.count(),
            reserved: 0,
            previous: Vec::with_capacity(n),
            per_obstacle: Vec::with_capacity(n),
            urgency: Vec::new(),
            selected: Vec::new(),
            authority: Vec::with_capacity(n + 1),
            basis: vec![0.0; (n + 1) * n],
            witnesses: Vec::with_capacity(16),
        }
    }

    /// Room for `pairs` measured pairs among `obstacles` obstacles.
    pub fn reserve(&mut self, pairs: usize, obstacles: usize) {
        self.selected.reserve(pairs.saturating_sub(self.selected.len()));
        self.urgency.reserve(pairs.saturating_sub(self.urgency.len()));
        self.per_obstacle
            .reserve(obstacles.saturating_sub(self.per_obstacle.len()));
    }

    /// The degrees of freedom the task leaves free.
    pub fn redundancy(&self) -> usize {
        self.redundancy
    }

    /// Keeps `k` null-space dimensions from the chains of the next selections (the escape's:
    /// a chain would take the self-motion the escape steers).
    pub fn reserve_for_escape(&mut self, k: usize) {
        self.reserved = k.min(self.redundancy);
    }

    /// The pair whose chain the step most likely gives: the last step's one chain, when one
    /// chain makes the extended system square (the annihilator, by authority) and the pair is
    /// still within reach.
    pub fn speculative_pair(&self, robot: &Robot, params: &Params, pairs: &[Pair]) -> Option<usize> {
        let a = &params.avoidance;
        if params.method != Method::Annihilator
            || a.selection != Selection::Authority
            || params.mask.count() + 1 != robot.dof()
        {
            return None;
        }
        let [(link, obstacle)] = self.previous[..] else {
            return None;
        };
        pairs
            .iter()
            .position(|p| (p.link, p.obstacle) == (link, obstacle) && p.distance < a.reach())
    }

    /// The contact of pair `i` (measured as `p`: the pair's own witness points, or another of
    /// its witnesses), frozen at the step.
    pub fn contact(
        &self,
        robot: &Robot,
        k: &Kinematics,
        i: usize,
        p: Pair,
        obstacles: &[Obstacle],
    ) -> Contact {
        let (local, attachment) = match self.attach {
            Some((link, local)) if link == p.link => (local, robot.point_on_link(k, link, &local)),
            // The witness point itself, carried by the link.
            _ => {
                let pose = robot.link_pose(k, p.link);
                let local = pose.inverse_transform_point(&p.point_on_link.into()).coords;
                (local, p.point_on_link)
            }
        };
        Contact {
            pair: i,
            link: p.link,
            local,
            attachment,
            normal: p.normal,
            distance: p.distance,
            obstacle_rate: obstacle_rate(&p, obstacles),
        }
    }

    /// Pair selection (DESIGN §4) at the step `at`: the candidates and their urgency from the
    /// free motion (`ws.free_x`), most urgent first, a capped number per obstacle, up to the
    /// redundancy; under [`Selection::Authority`] only pairs whose row self-motion can move
    /// (the task's null space from `ws.null` when the free motion was `factored` from the
    /// one-chain system, else from `ws.free`). Then the chains' frozen data and the
    /// activation events, into `report`.
    pub fn select_chains(
        &mut self,
        at: &At,
        report: &mut Report,
        obstacles: &[Obstacle],
        ws: &mut Workspace,
        factored: bool,
    ) {
        report.chains.clear();
        self.authority.clear();
        let (method, a) = (at.params.method, &at.params.avoidance);
        // The baseline and the seed's rule take the nearest pairs, whatever their row.
        let nearest = method == Method::GradientProjection || a.selection == Selection::Nearest;
        self.urgencies(at, &report.pairs, obstacles, ws, nearest);
        match method {
            Method::Pseudoinverse => self.selected.clear(),
            _ if nearest => {
                let candidates = Candidates {
                    robot: at.robot,
                    fixed: self.attach.map(|(l, _)| l),
                    pairs: &report.pairs,
                    urgency: &self.urgency,
                    redundancy: self.redundancy - self.reserved,
                };
                select(a, &candidates, &mut self.per_obstacle, &mut self.selected, |_| {
                    true
                })
            }
            // The annihilator by authority (the gradient baseline always takes the nearest).
            _ => self.by_authority(at, &report.pairs, obstacles, ws, factored),
        }
        for ci in 0..self.selected.len() {
            let i = self.selected[ci];
            let contact = self.contact(at.robot, at.k, i, report.pairs[i], obstacles);
            report.chains.push(Chain {
                contact,
                z_rate: 0.0,
                authority: self.authority.get(ci).copied().flatten(),
            });
        }
        self.chain_events(report);
    }

    /// Each pair's urgency (DESIGN §4), from the rate the free motion gives it.
    fn urgencies(
        &mut self,
        at: &At,
        pairs: &[Pair],
        obstacles: &[Obstacle],
        ws: &mut Workspace,
        nearest: bool,
    ) {
        self.urgency.clear();
        if at.params.method == Method::Pseudoinverse {
            return;
        }
        let (robot, a) = (at.robot, &at.params.avoidance);
        // The links' twists under the free motion: each pair's free rate without its row.
        let twists = &mut ws.twists;
        rows::body_twists(at.k, &ws.free_x, twists);
        for p in pairs {
            let moving = robot.link(p.link).body > 0;
            let attached = self.attach.is_none_or(|(link, _)| link == p.link);
            if !(moving && attached && p.distance < a.reach()) {
                self.urgency.push(f64::INFINITY);
                continue;
            }
            // The rate the free motion gives the pair, only where the rule asks for it.
            let d_dot_free = || {
                let point = attachment_point(self.attach, robot, at.k, p);
                rows::normal_rate(robot, twists, p.link, &point, &p.normal) - obstacle_rate(p, obstacles)
            };
            let urgency = a.urgency(p.distance, nearest, d_dot_free);
            self.urgency.push(urgency);
        }
    }

    /// Authority: the part of a pair's row nᵀJ_p that neither the task rows nor the rows
    /// already chosen span, relative to the row's norm (DESIGN §4). A pair without it gets no
    /// chain: its distance is fixed by the task, and its row would make K N_sa singular.
    fn by_authority(
        &mut self,
        at: &At,
        pairs: &[Pair],
        obstacles: &[Obstacle],
        ws: &mut Workspace,
        factored: bool,
    ) {
        let (robot, avoidance) = (at.robot, &at.params.avoidance);
        let n = robot.dof();
        let Workspace {
            velocity_limits: velocity,
            free,
            free_x,
            null,
            ..
        } = ws;
        // The task's null space: from the free solve's factor, or spanned by `w` of the
        // one-chain system the free motion came from.
        let null = factored.then_some(&*null);
        let mut project = |row: &mut [f64]| match null {
            Some(w) => {
                let along = dot(w, row) / dot(w, w);
                row.iter_mut().zip(w).for_each(|(r, wi)| *r = wi * along);
                true
            }
            None => free.project_out_row_space(row),
        };
        let free_x = &*free_x;
        let Selector {
            attach,
            redundancy,
            reserved,
            per_obstacle,
            urgency,
            selected,
            authority,
            basis,
            ..
        } = self;
        let attach = *attach;
        let candidates = Candidates {
            robot,
            fixed: attach.map(|(l, _)| l),
            pairs,
            urgency,
            redundancy: *redundancy - *reserved,
        };
        select(avoidance, &candidates, per_obstacle, selected, |i| {
            let p = &pairs[i];
            let point = attachment_point(attach, robot, at.k, p);
            let row = &mut basis[authority.len() * n..(authority.len() + 1) * n];
            rows::normal_row(robot, at.k, p.link, &point, &p.normal, row);
            let norm = row.iter().map(|v| v * v).sum::<f64>().sqrt();
            let d_dot_free = dot(row, free_x) - obstacle_rate(p, obstacles);
            if !project(row) {
                // Task rows singular: no null space to measure in; most urgent first.
                authority.push(None);
                return true;
            }
            let (left, row) = orthogonalise(basis, authority.len(), n);
            let share = if norm > 0.0 { left / norm } else { 0.0 };
            if share < MIN_AUTHORITY {
                return false;
            }
            row.iter_mut().for_each(|v| *v /= left);
            // Self-motion must reach the law's rate within the velocity limits: the
            // least change is (ż_c − ḋ_free)/|P r| along the unit row. A chain that would
            // need more is not given (its pair is guarded; the task yields instead of
            // the velocity limits slowing everything).
            let change = (avoidance.z_rate(p.distance, d_dot_free) - d_dot_free) / left;
            let within = (0..n).all(|j| (free_x[j] + change * row[j]).abs() <= velocity[j]);
            if !within {
                return false;
            }
            authority.push(Some(share));
            true
        });
    }

    /// The activation and release events of the step's chains, against the last step's.
    fn chain_events(&mut self, report: &mut Report) {
        let Report {
            chains,
            pairs,
            events,
            ..
        } = report;
        let key = |c: &Chain| {
            let p = &pairs[c.contact.pair];
            (p.link, p.obstacle)
        };
        for c in chains.iter() {
            let (link, obstacle) = key(c);
            if !self.previous.contains(&(link, obstacle)) {
                let distance = pairs[c.contact.pair].distance;
                events.push(Event::PairActivated {
                    link,
                    obstacle,
                    distance,
                });
            }
        }
        for &(link, obstacle) in &self.previous {
            if !chains.iter().any(|c| key(c) == (link, obstacle)) {
                events.push(Event::PairReleased { link, obstacle });
            }
        }
        self.previous.clear();
        self.previous.extend(chains.iter().map(key));
    }

    /// Every pair within reach on a moving link that holds no chain gets a guard (the
    /// annihilator method only: the baselines are left unguarded, to compare against); near
    /// the safety distance, every witness point of its contact manifold.
    pub fn collect_guards(
        &mut self,
        at: &At,
        report: &mut Report,
        obstacles: &[Obstacle],
        distances: &mut Distances,
        shapes: &RobotGeometry,
    ) {
        report.guards.clear();
        if at.params.method != Method::Annihilator {
            return;
        }
        let a = &at.params.avoidance;
        let reach = a.reach();
        let near = a.safety_distance + WITNESS_BAND * (a.influence_distance - a.safety_distance);
        let guard = |contact: Contact| Guard {
            contact,
            bound: a.guard_bound(contact.distance) + contact.obstacle_rate,
            binding: false,
        };
        for i in 0..report.pairs.len() {
            let p = report.pairs[i];
            if p.distance >= reach
                || at.robot.link(p.link).body == 0
                || report.chains.iter().any(|c| c.contact.pair == i)
            {
                continue;
            }
            report
                .guards
                .push(guard(self.contact(at.robot, at.k, i, p, obstacles)));
            // A link side-on to a face: the nearest point jumps between its ends.
            if self.attach.is_none() && p.distance < near {
                self.witnesses.clear();
                distances.witnesses(shapes, obstacles, &p, near, &mut self.witnesses);
                for w in 0..self.witnesses.len() {
                    let contact = self.contact(at.robot, at.k, i, self.witnesses[w], obstacles);
                    report.guards.push(guard(contact));
                }
            }
        }
    }
}
