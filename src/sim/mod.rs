//! The run loop (DESIGN §3): a scene's scripted obstacles and trajectory, the integrator and
//! the [`Controller`]; the summary and any [`Observer`] (the Rerun logger, a progress bar)
//! receive a borrowed view of every step. A step allocates nothing.

use std::time::Instant;

use thiserror::Error;

pub mod integrate;
mod scene;
pub mod summary;

pub use scene::{Expect, Scene, ScriptedObstacle};

use crate::control::task::Target;
use crate::control::{ControlError, Controller};
use crate::control::{Event, Regime, Report};
use crate::davies::solver::{Monitor, Policy, Status};
use crate::kinematics::{JointId, Kinematics};
use crate::world::Obstacle;
use integrate::Stages;
pub use summary::{
    Accumulator, Avoidability, ClearanceAt, CollisionAt, ExpectResult, RegimeTime, RunStatus, StatusTime,
    Summary, judge,
};

/// Why a run could not proceed (bad numbers are caught when the scene loads; this is the
/// controller refusing a posture or a geometry query failing).
#[derive(Debug, Error)]
pub enum SimError {
    /// The controller failed.
    #[error(transparent)]
    Control(#[from] ControlError),
}

/// One step of a run, borrowed for observers.
#[derive(Debug)]
pub struct StepView<'a> {
    /// Step index.
    pub step: usize,
    /// Time at the start of the step (s).
    pub t: f64,
    /// Posture at the start of the step.
    pub q: &'a [f64],
    /// Joint rates of the step (its first stage).
    pub qdot: &'a [f64],
    /// How the solve went.
    pub status: Status,
    /// The step's regime (tracking, avoiding, task relaxed, damped, collision).
    pub regime: Regime,
    /// Singularity monitor of the solved system.
    pub monitor: Monitor,
    /// What the controller measured: pairs, chains, tracking errors.
    pub report: &'a Report,
    /// The kinematics at `q`.
    pub kinematics: &'a Kinematics,
    /// The obstacles at `t`.
    pub obstacles: &'a [Obstacle],
    /// The task target at `t`.
    pub target: &'a Target,
    /// The controller's events and the loop's (limits reached, stop).
    pub events: &'a [Event],
    /// Whether the loop integrated from this step (false for the last step and a stop).
    pub advanced: bool,
}

/// Receives every step of a run (logging, plotting, progress).
pub trait Observer {
    /// Called once before the first step.
    fn start(&mut self, _scene: &Scene) {}
    /// Called after each step.
    fn step(&mut self, scene: &Scene, view: &StepView<'_>);
}

/// The number of steps `assur run` accepts by default (`--max-steps` raises it): 10⁷, about
/// two minutes of a P6R scene here.
pub const DEFAULT_MAX_STEPS: u64 = 10_000_000;

/// The number of steps of a scene: `duration / dt`, rounded (saturating: a scene whose count
/// would not fit says `usize::MAX`).
pub fn step_count(scene: &Scene) -> usize {
    let n = (scene.duration / scene.dt).round();
    if n.is_finite() && n < usize::MAX as f64 {
        n as usize
    } else {
        usize::MAX
    }
}

/// Runs `scene`, feeding every step to `observer`.
pub fn run(scene: &Scene, mut observer: Option<&mut dyn Observer>) -> Result<Summary, SimError> {
    let started = Instant::now();
    let robot = &scene.robot;
    let n = robot.dof();
    let mut controller = Controller::new(robot.clone(), scene.geometry.clone(), scene.params.clone())?;
    controller.reserve_obstacles(scene.obstacles.len());
    controller.start(&scene.q0)?;
    let mut obstacles: Vec<Obstacle> = scene.obstacles.iter().map(|o| o.obstacle.clone()).collect();
    let mut summary = Accumulator::new(scene);
    let (mut q, mut q_next, mut qdot) = (scene.q0.clone(), scene.q0.clone(), vec![0.0; n]);
    let mut stages = Stages::new(n);
    let mut events = Vec::with_capacity(4 * n + 16);
    let (mut held, mut held_before) = (vec![false; n], vec![false; n]);
    let stop_policy = matches!(scene.params.policy, Policy::Stop { .. });
    let steps = step_count(scene);
    if let Some(o) = observer.as_deref_mut() {
        o.start(scene);
    }
    // The last RK4 stage's target, reused by the next step when its time is the same.
    let mut last_stage: Option<(f64, Target)> = None;
    for step in 0..=steps {
        let t = step as f64 * scene.dt;
        for (o, s) in obstacles.iter_mut().zip(&scene.obstacles) {
            s.update(t, o);
        }
        let target = match last_stage {
            Some((ts, target)) if ts == t => target,
            _ => scene.trajectory.sample(t),
        };
        let command = controller.step(t, &q, &target, &obstacles)?;
        let (status, regime, monitor) = (command.status, command.regime, command.monitor);
        qdot.copy_from_slice(command.qdot);
        events.clear();
        events.extend_from_slice(&command.report.events);
        let stopped = status == Status::Singular && stop_policy;
        if stopped {
            events.push(Event::Stopped);
        }
        let advanced = step < steps && !stopped;
        if advanced {
            q_next.copy_from_slice(&q);
            // RK4's two middle stages share their time: the target is sampled once for both.
            let mut sampled = (f64::NAN, target);
            integrate::step(
                scene.integrator,
                t,
                scene.dt,
                &mut q_next,
                &mut stages,
                &qdot,
                |ts, qs, out| {
                    if sampled.0 != ts {
                        sampled = (ts, scene.trajectory.sample(ts));
                    }
                    controller.stage(ts, qs, &sampled.1, out)
                },
            )?;
            last_stage = Some(sampled);
            // Position limits: held, and reported when a joint first reaches one.
            held_before.copy_from_slice(&held);
            robot.clamp_to_limits(&mut q_next, &mut held);
            for (i, (&now, &before)) in held.iter().zip(&held_before).enumerate() {
                if now && !before {
                    events.push(Event::LimitReached {
                        joint: JointId(i),
                        value: q_next[i],
                    });
                }
            }
        }
        let view = StepView {
            step,
            t,
            q: &q,
            qdot: &qdot,
            status,
            regime,
            monitor,
            report: controller.report(),
            kinematics: controller.kinematics(),
            obstacles: &obstacles,
            target: &target,
            events: &events,
            advanced,
        };
        summary.step(scene, &view);
        if let Some(o) = observer.as_deref_mut() {
            o.step(scene, &view);
        }
        if stopped {
            break;
        }
        std::mem::swap(&mut q, &mut q_next);
    }
    Ok(summary.finish(scene, &obstacles, started.elapsed().as_secs_f64()))
}
