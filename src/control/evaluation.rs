//! Where and when one evaluation of the controller happens: the step, or an integrator's
//! stage after it. Every part of the solve reads the same [`At`].

use crate::control::Params;
use crate::kinematics::{Kinematics, Robot};

/// Which evaluation of a tick: the step (it decides the chains and guards, records `ż_c`,
/// the binding guards and the monitor) or an integrator's stage (chains and guards frozen).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Evaluation {
    /// The step at the measured posture.
    Step,
    /// An intermediate stage, after the step.
    Stage,
}

/// Where an evaluation happens: the robot and parameters, the kinematics at the posture
/// evaluated, the time since the step (0 at the step), and which evaluation it is.
#[derive(Clone, Copy)]
pub(crate) struct At<'a> {
    pub robot: &'a Robot,
    pub params: &'a Params,
    pub k: &'a Kinematics,
    pub dt: f64,
    pub evaluation: Evaluation,
}

impl At<'_> {
    /// Whether this is the step (it decides and records), not a stage.
    pub fn at_step(&self) -> bool {
        self.evaluation == Evaluation::Step
    }
}
