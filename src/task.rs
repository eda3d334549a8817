//! Task trajectories for the task virtual chain and pose feedback.
//!
//! A trajectory gives, at time `t`, the desired end-effector pose and the feed-forward task
//! rates `[v; ω]` (velocity of the end-effector point and angular velocity, base frame: the
//! primary rates of the task chain, seed Eq. 23). [`task_rates`] adds pose feedback through
//! the log map so that integration does not drift.

use nalgebra::{Rotation3, Translation3, Vector3};

use crate::screw::{self, Pose};

/// Smooth time scaling `s(τ)` on `[0, 1]` with its derivative.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum TimeScaling {
    /// Quintic `10τ³ − 15τ⁴ + 6τ⁵`: zero velocity and acceleration at both ends.
    #[default]
    Quintic,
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
            TimeScaling::Linear => (t, if (0.0..=1.0).contains(&tau) { 1.0 } else { 0.0 }),
        }
    }
}

/// A desired pose at time `t` with its feed-forward rates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample {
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
    pub fn sample(&self, t: f64) -> Sample {
        let (s, ds) = self.scaling.eval(t / self.duration);
        let sdot = if t > self.duration || t < 0.0 {
            0.0
        } else {
            ds / self.duration
        };
        let dp = self.end.translation.vector - self.start.translation.vector;
        let w = screw::log_rotation(&(self.end.rotation * self.start.rotation.inverse()));
        let pose = Pose::from_parts(
            Translation3::from(self.start.translation.vector + dp * s),
            Rotation3::from_scaled_axis(w * s) * self.start.rotation,
        );
        let v = dp * sdot;
        let omega = w * sdot;
        Sample {
            pose,
            rates: [v.x, v.y, v.z, omega.x, omega.y, omega.z],
        }
    }
}

/// Commanded task rates `[v; ω]`: feed-forward plus `gain` times the pose error (log map,
/// [`screw::pose_error`]).
pub fn task_rates(sample: &Sample, current: &Pose, gain: f64) -> [f64; 6] {
    let e = screw::pose_error(current, &sample.pose);
    let ev: Vector3<f64> = screw::linear(&e);
    let ew: Vector3<f64> = screw::angular(&e);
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
