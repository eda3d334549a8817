//! What the controller is tuned by: [`Params`], its one set of defaults and its one
//! validation ([`Params::validate`]), which the scene loader calls too.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::control::ControlError;
use crate::control::avoidance::Avoidance;
use crate::control::dense::MAX_DOF;
use crate::control::extended;
use crate::control::self_collision::chain_length;
use crate::davies::solver::{Policy, SEED_CHAIN_LENGTH, SigmaScale};
use crate::davies::virtual_chain::TaskMask;
use crate::kinematics::{LinkId, Robot};

/// Which redundancy resolution the controller runs (one spelling everywhere: the snake-case
/// name, in scenes, on the command line and in summaries).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
#[value(rename_all = "snake_case")]
pub enum Method {
    /// The seed's method: collision chains through the annihilator (Eq. 18).
    #[default]
    Annihilator,
    /// Minimum-norm task solution, no avoidance (baseline).
    Pseudoinverse,
    /// Minimum norm plus the null-space projection of the clearance gradient (baseline).
    GradientProjection,
}

impl Method {
    /// The snake-case name, as scenes and the command line spell it.
    pub fn as_str(&self) -> &'static str {
        match self {
            Method::Annihilator => "annihilator",
            Method::Pseudoinverse => "pseudoinverse",
            Method::GradientProjection => "gradient_projection",
        }
    }
}

/// Everything the controller is tuned by (serde; absent keys take [`Params::default`], which
/// is also what a scene file without `[solver]` and `[avoidance]` gets).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Params {
    /// Commanded task components: the full pose or the position of the tip.
    pub mask: TaskMask,
    /// Pose feedback gain (1/s).
    pub gain: f64,
    /// Redundancy resolution.
    pub method: Method,
    /// Policy near singular postures.
    pub policy: Policy,
    /// How the policy's threshold is read: relative to the robot's size (the default) or
    /// absolute. [`crate::Controller::params`] returns the policy with the threshold resolved.
    pub sigma_scale: SigmaScale,
    /// Gain of the clearance gradient (`gradient_projection` only).
    pub gradient_gain: f64,
    /// Pair selection, the `ż_c` law and the report distance.
    pub avoidance: Avoidance,
    /// Gain (1/s) of the secondary objective toward the rest posture (the first posture
    /// stepped, or [`crate::Controller::set_rest`]): `k (q_rest − q)` in what the task and the
    /// chains leave free, never disturbing them. The annihilator method only; 0 switches it
    /// off.
    pub rest_gain: f64,
    /// Whether the step's monitor also estimates σ_max and the condition number (det and
    /// σ_min, which the policy reads, always): off by default, since nothing the step decides
    /// reads them and σ_max's iteration costs time.
    pub condition: bool,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            mask: TaskMask::POSE,
            gain: 10.0,
            method: Method::Annihilator,
            // For an arm of the seed's size; `sigma_scale` scales it to the robot's.
            policy: Policy::Damp {
                threshold: 1e-2,
                max_damping: 0.05,
            },
            sigma_scale: SigmaScale::default(),
            gradient_gain: 1.0,
            avoidance: Avoidance::default(),
            rest_gain: 1.0,
            condition: false,
        }
    }
}

impl Params {
    /// Checks every parameter against `robot`: the first that cannot be used is named by its
    /// path in `Params` (`gain`, `policy.threshold`, `avoidance.safety_distance`, …).
    pub fn validate(&self, robot: &Robot) -> Result<(), ControlError> {
        self.validated(robot).map(|_| ())
    }

    /// [`Params::validate`], returning the chains' fixed attachment resolved (`None`: the
    /// witness point).
    pub(crate) fn validated(&self, robot: &Robot) -> Result<Option<(LinkId, Vector3<f64>)>, ControlError> {
        let n = robot.dof();
        if n > MAX_DOF {
            return Err(ControlError::bad(
                "robot",
                format!("{n} moving joints; the controller handles up to {MAX_DOF}"),
            ));
        }
        if !extended::supports(&self.mask) {
            return Err(ControlError::bad(
                "mask",
                "the controller tracks the full pose or the position of the tip (other masks: davies::RobotSystem)",
            ));
        }
        if self.mask.count() > n {
            return Err(ControlError::bad(
                "mask",
                format!(
                    "the task needs {} joints but the robot has {n}",
                    self.mask.count()
                ),
            ));
        }
        let (max_damping, threshold) = match self.policy {
            Policy::Damp {
                threshold,
                max_damping,
            } => (max_damping, threshold),
            Policy::Stop { threshold } => (0.0, threshold),
        };
        if !(threshold > 0.0 && threshold.is_finite()) {
            return Err(ControlError::bad(
                "policy.threshold",
                format!("must be positive, got {threshold}"),
            ));
        }
        for (key, v) in [
            ("gain", self.gain),
            ("gradient_gain", self.gradient_gain),
            ("rest_gain", self.rest_gain),
            ("policy.max_damping", max_damping),
        ] {
            non_negative(key, v)?;
        }
        self.avoidance
            .validate()
            .map_err(|(key, reason)| ControlError::bad(key, reason))?;
        for name in self.avoidance.disabled_pairs.iter().flatten().flatten() {
            if robot.link_id(name).is_err() {
                return Err(ControlError::bad(
                    "avoidance.disabled_pairs",
                    format!("disables a pair with link `{name}`, which the robot does not have"),
                ));
            }
        }
        self.avoidance
            .attach
            .resolve(robot)
            .map_err(|reason| ControlError::bad("avoidance.attach.link", reason))
    }

    /// The parameters with the policy's threshold resolved for `robot` (DESIGN §4: thresholds
    /// are scale-free): [`SigmaScale::Robot`] multiplies it by the arm's size relative to the
    /// seed's P6R.
    pub(crate) fn resolved(mut self, robot: &Robot) -> Params {
        if self.sigma_scale == SigmaScale::Robot {
            let factor = chain_length(robot) / SEED_CHAIN_LENGTH;
            self.policy = self.policy.scaled(factor);
            self.sigma_scale = SigmaScale::Absolute;
        }
        self
    }
}

/// The rule of a gain or a damping: finite and not negative (`key` names it in the error).
pub(crate) fn non_negative(key: &'static str, v: f64) -> Result<(), ControlError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(ControlError::bad(
            key,
            format!("must not be negative or infinite, got {v}"),
        ))
    }
}
