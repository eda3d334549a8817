//! Task trajectories for the task virtual chain and pose feedback.
//!
//! A trajectory gives, at time `t`, the desired end-effector pose and the feed-forward task
//! rates `[v; ω]` (velocity of the end-effector point and angular velocity, base frame: the
//! primary rates of the task chain, seed Eq. 23). [`task_rates`] adds pose feedback through
//! the log map so that integration does not drift.

use nalgebra::{Rotation3, Translation3, Vector3};

use crate::spatial::screw::{self, Pose, Screw};

/// Smooth time scaling `s(τ)` on `[0, 1]` with its derivative.
#[derive(Clone, Copy, Debug, PartialEq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TimeScaling {
    /// Quintic `10τ³ − 15τ⁴ + 6τ⁵`: zero velocity and acceleration at both ends.
    #[default]
    Quintic,
    /// Trapezoidal velocity: constant acceleration for the first and last quarter of the time.
    Trapezoid,
    /// Constant velocity.
    Linear,
}

impl TimeScaling {
    /// `(s, ds/dτ)` at `τ` (clamped to `[0, 1]`).
    pub fn eval(&self, tau: f64) -> (f64, f64) {
        let t = tau.clamp(0.0, 1.0);
        match self {
            TimeScaling::Quintic => (
                t * t * t * (10.0 - 15.0 * t + 6.0 * t * t),
                30.0 * t * t * (1.0 - t) * (1.0 - t),
            ),
            TimeScaling::Trapezoid => {
                // Blend fraction b = 1/4: peak speed 1 / (1 − b).
                let b = 0.25;
                let v = 1.0 / (1.0 - b);
                let a = v / b;
                if t < b {
                    (0.5 * a * t * t, a * t)
                } else if t <= 1.0 - b {
                    (0.5 * a * b * b + v * (t - b), v)
                } else {
                    let r = 1.0 - t;
                    (1.0 - 0.5 * a * r * r, a * r)
                }
            }
            TimeScaling::Linear => (t, if (0.0..=1.0).contains(&tau) { 1.0 } else { 0.0 }),
        }
    }
}

impl TimeScaling {
    /// Progress `s` and its time derivative `ṡ` at time `t` of a motion lasting `duration`
    /// (at rest before 0 and after `duration`).
    pub fn progress(&self, t: f64, duration: f64) -> (f64, f64) {
        let (s, ds) = self.eval(t / duration);
        let sdot = if t > duration || t < 0.0 {
            0.0
        } else {
            ds / duration
        };
        (s, sdot)
    }
}

/// A desired pose at time `t` with its feed-forward rates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Target {
    /// Desired end-effector pose.
    pub pose: Pose,
    /// Feed-forward `[v; ω]`: end-effector point velocity and angular velocity.
    pub rates: [f64; 6],
}

/// A straight line from `start` to `end` over `duration` seconds, orientation by slerp (a
/// constant-axis rotation), with a time scaling; holds `end` afterwards.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Line {
    /// Start pose.
    pub start: Pose,
    /// End pose.
    pub end: Pose,
    /// Duration (s), positive.
    pub duration: f64,
    /// Time scaling.
    pub scaling: TimeScaling,
}

impl Line {
    /// The desired pose and feed-forward rates at `t`.
    pub fn sample(&self, t: f64) -> Target {
        let (s, sdot) = self.scaling.progress(t, self.duration);
        let dp = self.end.translation.vector - self.start.translation.vector;
        let w = screw::log_rotation(&(self.end.rotation * self.start.rotation.inverse()));
        let pose = Pose::from_parts(
            Translation3::from(self.start.translation.vector + dp * s),
            Rotation3::from_scaled_axis(w * s) * self.start.rotation,
        );
        let v = dp * sdot;
        let omega = w * sdot;
        Target {
            pose,
            rates: [v.x, v.y, v.z, omega.x, omega.y, omega.z],
        }
    }
}

/// A circle of the end-effector point about an axis, orientation held: the start point
/// lies on the circle, `centre` is its centre, the point turns `turns` times about `axis`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Circle {
    /// Start pose (on the circle).
    pub start: Pose,
    /// Centre of the circle (base frame).
    pub centre: Vector3<f64>,
    /// Unit axis of the rotation.
    pub axis: nalgebra::Unit<Vector3<f64>>,
    /// Number of turns (signed).
    pub turns: f64,
    /// Duration (s).
    pub duration: f64,
    /// Time scaling.
    pub scaling: TimeScaling,
}

impl Circle {
    /// The desired pose and feed-forward rates at `t`.
    pub fn sample(&self, t: f64) -> Target {
        let (s, sdot) = self.scaling.progress(t, self.duration);
        let sweep = 2.0 * std::f64::consts::PI * self.turns;
        let r0 = self.start.translation.vector - self.centre;
        let rot = Rotation3::from_axis_angle(&self.axis, sweep * s);
        let r = rot * r0;
        let v = self.axis.cross(&r) * (sweep * sdot);
        Target {
            pose: Pose::from_parts(Translation3::from(self.centre + r), self.start.rotation),
            rates: [v.x, v.y, v.z, 0.0, 0.0, 0.0],
        }
    }
}

/// A task trajectory.
#[derive(Clone, Debug, PartialEq)]
pub enum Trajectory {
    /// Hold a pose.
    Hold(Pose),
    /// A straight line.
    Line(Line),
    /// A circle.
    Circle(Circle),
    /// Straight lines through waypoints, one after the other.
    Waypoints(Vec<Line>),
}

impl Trajectory {
    /// The desired pose and feed-forward rates at `t`.
    pub fn sample(&self, t: f64) -> Target {
        match self {
            Trajectory::Hold(p) => Target {
                pose: *p,
                rates: [0.0; 6],
            },
            Trajectory::Line(l) => l.sample(t),
            Trajectory::Circle(c) => c.sample(t),
            Trajectory::Waypoints(lines) => {
                let mut t0 = 0.0;
                for (i, l) in lines.iter().enumerate() {
                    if t < t0 + l.duration || i + 1 == lines.len() {
                        return l.sample(t - t0);
                    }
                    t0 += l.duration;
                }
                Target {
                    pose: Pose::identity(),
                    rates: [0.0; 6],
                }
            }
        }
    }

    /// Time at which the trajectory reaches its final pose.
    pub fn duration(&self) -> f64 {
        match self {
            Trajectory::Hold(_) => 0.0,
            Trajectory::Line(l) => l.duration,
            Trajectory::Circle(c) => c.duration,
            Trajectory::Waypoints(ls) => ls.iter().map(|l| l.duration).sum(),
        }
    }
}

/// Commanded task rates `[v; ω]`: feed-forward plus `gain` times the pose error (log map,
/// [`screw::pose_error`]).
pub fn task_rates(sample: &Target, current: &Pose, gain: f64) -> [f64; 6] {
    task_rates_from_error(sample, &screw::pose_error(current, &sample.pose), gain)
}

/// [`task_rates`] for a pose error already computed (`[ω; v]`, as [`screw::pose_error`]).
pub fn task_rates_from_error(sample: &Target, e: &Screw, gain: f64) -> [f64; 6] {
    let ev: Vector3<f64> = screw::linear(e);
    let ew: Vector3<f64> = screw::angular(e);
    let r = &sample.rates;
    [
        r[0] + gain * ev.x,
        r[1] + gain * ev.y,
        r[2] + gain * ev.z,
        r[3] + gain * ew.x,
        r[4] + gain * ew.y,
        r[5] + gain * ew.z,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The feed-forward rates are the time derivative of the sampled pose.
    fn check_feed_forward(sample: impl Fn(f64) -> Target, duration: f64) {
        let h = 1e-6;
        for i in 1..20 {
            let t = duration * i as f64 / 20.0;
            let (a, b) = (sample(t - h), sample(t + h));
            let v = (b.pose.translation.vector - a.pose.translation.vector) / (2.0 * h);
            let w = screw::log_rotation(&(b.pose.rotation * a.pose.rotation.inverse())) / (2.0 * h);
            let r = sample(t).rates;
            let err =
                (v - Vector3::new(r[0], r[1], r[2])).norm() + (w - Vector3::new(r[3], r[4], r[5])).norm();
            assert!(err < 1e-6, "t = {t}: {err}");
        }
    }

    fn start() -> Pose {
        Pose::from_parts(
            Translation3::new(0.5, 0.1, 0.3),
            Rotation3::from_scaled_axis(Vector3::new(0.2, -0.1, 0.4)),
        )
    }

    #[test]
    fn line_rates_are_the_derivative_of_the_line_for_every_scaling() {
        for scaling in [TimeScaling::Quintic, TimeScaling::Trapezoid, TimeScaling::Linear] {
            let line = Line {
                start: start(),
                end: Pose::from_parts(
                    Translation3::new(0.2, 0.4, 0.1),
                    Rotation3::from_scaled_axis(Vector3::new(-0.3, 0.2, 0.1)),
                ),
                duration: 2.0,
                scaling,
            };
            check_feed_forward(|t| line.sample(t), 2.0);
            let end = line.sample(2.0).pose;
            assert!(screw::pose_error(&end, &line.end).norm() < 1e-12, "{scaling:?}");
        }
    }

    #[test]
    fn circle_returns_to_its_start_at_constant_radius() {
        let c = Circle {
            start: start(),
            centre: Vector3::new(0.5, 0.0, 0.3),
            axis: nalgebra::Unit::new_normalize(Vector3::new(0.0, 0.3, 1.0)),
            turns: 1.0,
            duration: 3.0,
            scaling: TimeScaling::Quintic,
        };
        check_feed_forward(|t| c.sample(t), 3.0);
        let r0 = (c.start.translation.vector - c.centre).norm();
        for i in 0..=30 {
            let p = c.sample(0.1 * i as f64).pose.translation.vector;
            assert!(((p - c.centre).norm() - r0).abs() < 1e-12);
        }
        assert!((c.sample(3.0).pose.translation.vector - c.start.translation.vector).norm() < 1e-12);
    }

    #[test]
    fn scalings_start_at_zero_end_at_one_and_rest_at_both_ends() {
        for s in [TimeScaling::Quintic, TimeScaling::Trapezoid] {
            assert_eq!(s.eval(0.0), (0.0, 0.0));
            let (one, rate) = s.eval(1.0);
            assert!((one - 1.0).abs() < 1e-15 && rate.abs() < 1e-15, "{s:?}");
        }
    }
}
