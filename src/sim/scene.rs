//! A run's description, however it was made (a TOML scene file through
//! [`crate::io::scene`], or code): the robot with its colliders, the initial posture,
//! scripted obstacles, the task trajectory, the controller's parameters, the integrator,
//! the time step and the expectations.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::control::Params;
use crate::control::task::Trajectory;
use crate::kinematics::Robot;
use crate::sim::integrate::Integrator;
use crate::sim::summary::RunStatus;
use nalgebra::Vector3;

use crate::spatial::screw::{self, Pose};
use crate::world::{Obstacle, RobotGeometry};

/// What a scene expects of its run; absent keys are not checked.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Expect {
    /// Smallest clearance over the run (m) must be at least this.
    pub min_clearance: Option<f64>,
    /// Smallest distance between two links of the robot (m) must be at least this.
    pub min_self_clearance: Option<f64>,
    /// Largest end-effector position error (m) must be at most this.
    pub max_position_error: Option<f64>,
    /// Largest orientation error (rad) must be at most this.
    pub max_orientation_error: Option<f64>,
    /// `true`: no step damped or stopped near a singularity.
    pub no_singularity: Option<bool>,
    /// `true`: the run must end with status `completed`; `false`: it must not.
    pub completes: Option<bool>,
    /// The exact final status (`collision`, `safety_violated`, `task_relaxed`,
    /// `singular_stop`, `tracking_lost`, `target_unreachable`, `completed`).
    pub status: Option<RunStatus>,
    /// Whether the run's violation (collision, safety distance, relaxed task) was avoidable
    /// by the reachability oracle ([`crate::sim::Avoidability`]): `false` says the scene
    /// expects a violation no posture with the tip on target could have avoided.
    pub avoidable: Option<bool>,
    /// Whether it was avoidable in time ([`crate::reach::in_time`], one free direction):
    /// `false` says the scene expects no motion from its start, within the velocity limits
    /// with the tip on target, to have kept the clearance (a violation unavoidable at its
    /// instant is unavoidable in time too); `true`, that a clear posture was within reach.
    pub avoidable_in_time: Option<bool>,
}

/// An obstacle with its scripted motion.
#[derive(Clone, Debug)]
pub struct ScriptedObstacle {
    /// The obstacle at its first pose.
    pub obstacle: Obstacle,
    /// Keyframes `(t, pose)`, strictly increasing in time; empty for a fixed obstacle.
    pub keys: Vec<(f64, Pose)>,
}

impl ScriptedObstacle {
    /// Pose at time `t`: linear in position, slerp in rotation between keyframes, held
    /// before the first and after the last.
    pub fn pose_at(&self, t: f64) -> Pose {
        let Some(first) = self.keys.first() else {
            return self.obstacle.pose;
        };
        if t <= first.0 {
            return first.1;
        }
        for w in self.keys.windows(2) {
            let ((t0, p0), (t1, p1)) = (w[0], w[1]);
            if t <= t1 {
                let s = (t - t0) / (t1 - t0);
                let a = screw::to_isometry(&p0);
                let b = screw::to_isometry(&p1);
                return screw::from_isometry(&a.lerp_slerp(&b, s));
            }
        }
        self.keys.last().map(|k| k.1).unwrap_or(self.obstacle.pose)
    }

    /// The velocity of the obstacle frame's origin and the angular velocity at time `t`: the
    /// keyframe segment's constant rates (zero when fixed, before the first and after the last
    /// keyframe).
    pub fn velocity_at(&self, t: f64) -> (Vector3<f64>, Vector3<f64>) {
        for w in self.keys.windows(2) {
            let ((t0, p0), (t1, p1)) = (w[0], w[1]);
            if t >= t0 && t < t1 {
                let dt = t1 - t0;
                let omega = screw::log_rotation(&(p1.rotation * p0.rotation.inverse())) / dt;
                return ((p1.translation.vector - p0.translation.vector) / dt, omega);
            }
        }
        (Vector3::zeros(), Vector3::zeros())
    }

    /// Moves `obstacle` (a copy of [`ScriptedObstacle::obstacle`]) to its pose and twist at
    /// time `t`.
    pub fn update(&self, t: f64, obstacle: &mut Obstacle) {
        obstacle.pose = self.pose_at(t);
        let (v, omega) = self.velocity_at(t);
        obstacle.set_velocity(&v, &omega);
    }
}

/// A validated scene.
#[derive(Clone, Debug)]
pub struct Scene {
    /// Name (default: the file stem).
    pub name: String,
    /// Free text.
    pub description: String,
    /// The scene file.
    pub path: PathBuf,
    /// The robot.
    pub robot: Robot,
    /// Its colliders.
    pub geometry: RobotGeometry,
    /// Initial posture, chain order.
    pub q0: Vec<f64>,
    /// Obstacles.
    pub obstacles: Vec<ScriptedObstacle>,
    /// The end-effector trajectory.
    pub trajectory: Trajectory,
    /// The controller's parameters (task mask and gain, avoidance, method, policy).
    pub params: Params,
    /// Integration scheme.
    pub integrator: Integrator,
    /// Time step (s).
    pub dt: f64,
    /// Duration (s).
    pub duration: f64,
    /// Final position error (m) below which the run counts as completed.
    pub position_tolerance: f64,
    /// Final orientation error (rad) below which the run counts as completed.
    pub orientation_tolerance: f64,
    /// How far below the safety distance (m) a run may come and still count as completed.
    pub clearance_tolerance: f64,
    /// Expectations.
    pub expect: Expect,
}

impl Scene {
    /// A scene built in code: `robot` with its colliders at `q0`, following `trajectory`,
    /// with default parameters, RK4 at 2 ms for the trajectory's duration plus 0.5 s, the
    /// default tolerances, no obstacles and no expectations. Set the fields to change them.
    pub fn new(
        name: impl Into<String>,
        robot: Robot,
        geometry: RobotGeometry,
        q0: Vec<f64>,
        trajectory: Trajectory,
    ) -> Self {
        let duration = trajectory.duration() + 0.5;
        Scene {
            name: name.into(),
            description: String::new(),
            path: PathBuf::new(),
            robot,
            geometry,
            q0,
            obstacles: Vec::new(),
            trajectory,
            params: Params::default(),
            integrator: Integrator::default(),
            dt: 0.002,
            duration,
            position_tolerance: 1e-3,
            orientation_tolerance: 1e-2,
            clearance_tolerance: 1e-3,
            expect: Expect::default(),
        }
    }
}

/// The scene's scripted obstacles and trajectory, as the verdict in time follows them.
impl crate::reach::Timeline for Scene {
    fn obstacles_at(&self, t: f64, obstacles: &mut [Obstacle]) {
        for (o, s) in obstacles.iter_mut().zip(&self.obstacles) {
            s.update(t, o);
        }
    }

    fn target_at(&self, t: f64) -> Pose {
        self.trajectory.sample(t).pose
    }
}
