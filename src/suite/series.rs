//! A run's clearance and tracking errors over time, at most [`POINTS`] points whatever the
//! run's length: each point covers a run of steps and keeps their worst values (the smallest
//! clearance, the largest errors), so a plot of it shows every dip a step had.

use crate::sim::{self, Observer, Scene, StepView};

/// The most points a series keeps.
pub const POINTS: usize = 250;

/// Worst values over runs of steps (an [`Observer`] of a run).
#[derive(Clone, Debug, Default)]
pub struct Series {
    /// Time at the first step of each point (s).
    pub t: Vec<f64>,
    /// Smallest distance of a moving link to an obstacle (m); `+∞` where no pair was measured.
    pub clearance: Vec<f64>,
    /// Smallest distance between two links (m); `+∞` where no self pair was measured.
    pub self_clearance: Vec<f64>,
    /// Largest end-effector position error (m).
    pub position_error: Vec<f64>,
    /// Largest orientation error (rad).
    pub orientation_error: Vec<f64>,
    /// Steps per point.
    per_point: usize,
    /// Steps folded into the last point so far.
    filled: usize,
}

impl Series {
    /// Whether any step measured a distance to an obstacle.
    pub fn has_obstacles(&self) -> bool {
        self.clearance.iter().any(|c| c.is_finite())
    }

    /// Whether any step measured a distance between two links.
    pub fn has_self_pairs(&self) -> bool {
        self.self_clearance.iter().any(|c| c.is_finite())
    }
}

impl Observer for Series {
    fn start(&mut self, scene: &Scene) {
        // `step_count` steps and the last one: POINTS points at most.
        let steps = sim::step_count(scene).saturating_add(1);
        self.per_point = steps.div_ceil(POINTS).max(1);
        self.filled = 0;
        let points = steps.div_ceil(self.per_point);
        for v in [
            &mut self.t,
            &mut self.clearance,
            &mut self.self_clearance,
            &mut self.position_error,
            &mut self.orientation_error,
        ] {
            v.clear();
            v.reserve(points);
        }
    }

    fn step(&mut self, scene: &Scene, v: &StepView<'_>) {
        let r = v.report;
        let clearance = r
            .pairs
            .iter()
            .filter(|p| scene.robot.link(p.link).body > 0)
            .map(|p| p.distance)
            .fold(f64::INFINITY, f64::min);
        let self_clearance = r
            .self_pairs
            .iter()
            .map(|p| p.distance)
            .fold(f64::INFINITY, f64::min);
        if self.filled == 0 || self.filled == self.per_point.max(1) {
            self.t.push(v.t);
            self.clearance.push(clearance);
            self.self_clearance.push(self_clearance);
            self.position_error.push(r.position_error);
            self.orientation_error.push(r.orientation_error);
            self.filled = 1;
        } else {
            let last = self.t.len() - 1;
            self.clearance[last] = self.clearance[last].min(clearance);
            self.self_clearance[last] = self.self_clearance[last].min(self_clearance);
            self.position_error[last] = self.position_error[last].max(r.position_error);
            self.orientation_error[last] = self.orientation_error[last].max(r.orientation_error);
            self.filled += 1;
        }
    }
}
