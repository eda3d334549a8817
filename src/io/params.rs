//! The controller's parameters under a scene file's keys: `[task]`'s `mask` and `gain`, and
//! the `[avoidance]` and `[solver]` sections. One reading serves a scene file
//! ([`crate::io::scene`]) and a table a program builds ([`from_table`], the Python package's
//! `params`): the same keys, defaults, validation and error messages.

use serde::Deserialize;
use thiserror::Error;

use crate::control::avoidance::Avoidance;
use crate::control::{ControlError, Method, Params};
use crate::davies::solver::{Policy, SigmaScale};
use crate::davies::virtual_chain::TaskMask;
use crate::kinematics::Robot;
use crate::sim::integrate::Integrator;

/// A parameter that cannot be used: its dotted scene key (`avoidance.safety_distance`) and
/// why.
#[derive(Clone, Debug, Error, PartialEq, Eq)]
#[error("{key}: {reason}")]
pub struct ParamsError {
    /// Dotted key, as in a scene file.
    pub key: String,
    /// Why.
    pub reason: String,
}

impl ParamsError {
    fn new(key: impl Into<String>, reason: impl Into<String>) -> Self {
        ParamsError {
            key: key.into(),
            reason: reason.into(),
        }
    }
}

/// `solver.policy`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum PolicyName {
    #[default]
    Damp,
    Stop,
}

/// `task.mask`.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub(crate) enum MaskName {
    #[default]
    Pose,
    Position,
}

impl MaskName {
    pub(crate) fn mask(self) -> TaskMask {
        match self {
            MaskName::Pose => TaskMask::POSE,
            MaskName::Position => TaskMask::POSITION,
        }
    }
}

/// `task.gain`'s default.
pub(crate) fn default_gain() -> f64 {
    Params::default().gain
}

/// `[solver]`; absent keys take the values of its `Default`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub(crate) struct RawSolver {
    pub(crate) method: Method,
    pub(crate) policy: PolicyName,
    pub(crate) sigma_threshold: f64,
    pub(crate) sigma_scale: SigmaScale,
    pub(crate) max_damping: f64,
    pub(crate) integrator: Integrator,
    pub(crate) gradient_gain: f64,
    pub(crate) rest_gain: f64,
}

/// Every default is [`Params::default`]'s.
impl Default for RawSolver {
    fn default() -> Self {
        let p = Params::default();
        let (policy, max_damping) = match p.policy {
            Policy::Damp { max_damping, .. } => (PolicyName::Damp, max_damping),
            Policy::Stop { .. } => (PolicyName::Stop, 0.0),
        };
        RawSolver {
            method: p.method,
            policy,
            sigma_threshold: p.policy.threshold(),
            sigma_scale: p.sigma_scale,
            max_damping,
            integrator: Integrator::default(),
            gradient_gain: p.gradient_gain,
            rest_gain: p.rest_gain,
        }
    }
}

/// The scene key of a parameter that [`Params::validate`] names by its path in `Params`
/// (`srdf`: whether the disabled pairs came from the robot's SRDF).
fn scene_key(params_key: &'static str, srdf: bool) -> &'static str {
    match params_key {
        "robot" => "robot.urdf",
        "mask" => "task.mask",
        "gain" => "task.gain",
        "gradient_gain" => "solver.gradient_gain",
        "rest_gain" => "solver.rest_gain",
        "policy.threshold" => "solver.sigma_threshold",
        "policy.max_damping" => "solver.max_damping",
        "avoidance.disabled_pairs" if srdf => "robot.srdf",
        key => key,
    }
}

/// The parameters of the three sections, checked against `robot` ([`Params::validate`]);
/// `srdf`: whether `avoidance.disabled_pairs` came from the robot's SRDF (errors then name
/// `robot.srdf`).
pub(crate) fn build(
    mask: MaskName,
    gain: f64,
    avoidance: Avoidance,
    solver: &RawSolver,
    robot: &Robot,
    srdf: bool,
) -> Result<Params, ParamsError> {
    let refused = |e: ControlError| match e {
        ControlError::BadParameter { key, reason } => ParamsError::new(scene_key(key, srdf), reason),
        other => ParamsError::new("robot", other.to_string()),
    };
    let s = solver;
    // Only `damp` reads `max_damping`; a bad value is refused under `stop` too.
    crate::control::non_negative("policy.max_damping", s.max_damping).map_err(refused)?;
    let policy = match s.policy {
        PolicyName::Damp => Policy::Damp {
            threshold: s.sigma_threshold,
            max_damping: s.max_damping,
        },
        PolicyName::Stop => Policy::Stop {
            threshold: s.sigma_threshold,
        },
    };
    let params = Params {
        mask: mask.mask(),
        gain,
        method: s.method,
        policy,
        sigma_scale: s.sigma_scale,
        gradient_gain: s.gradient_gain,
        avoidance,
        rest_gain: s.rest_gain,
        // Nothing a run logs or summarises reads the condition number.
        condition: false,
    };
    params.validate(robot).map_err(refused)?;
    Ok(params)
}

/// `[task]` as far as the controller reads it.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTask {
    #[serde(default)]
    mask: MaskName,
    #[serde(default = "default_gain")]
    gain: f64,
}

/// The sections a table may hold.
const SECTIONS: [&str; 3] = ["task", "avoidance", "solver"];

/// Controller parameters from a table with a scene file's keys — `task` (`mask`, `gain`),
/// `avoidance` and `solver` (all but `integrator`, which belongs to a run, not to the
/// controller) — with the scene's defaults for every absent key and its validation
/// against `robot`. Errors name the dotted key.
///
/// ```
/// let robot = assur::io::urdf::load(concat!(env!("CARGO_MANIFEST_DIR"), "/urdf/p6r.urdf"), &Default::default())?;
/// let table: toml::Table = toml::from_str("avoidance = { safety_distance = 0.05 }")?;
/// let params = assur::io::params::from_table(&table, &robot)?;
/// assert_eq!(params.avoidance.safety_distance, 0.05);
/// let bad: toml::Table = toml::from_str("avoidance = { safety_distanse = 0.05 }")?;
/// let e = assur::io::params::from_table(&bad, &robot).unwrap_err();
/// assert!(e.to_string().starts_with("avoidance: unknown field `safety_distanse`"));
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn from_table(table: &toml::Table, robot: &Robot) -> Result<Params, ParamsError> {
    if let Some(k) = table.keys().find(|k| !SECTIONS.contains(&k.as_str())) {
        return Err(ParamsError::new(
            k.as_str(),
            "not a section of the controller's parameters (task, avoidance, solver)",
        ));
    }
    crate::io::scene::check_numbers(&toml::Value::Table(table.clone()), "")
        .map_err(|(k, r)| ParamsError::new(k, r))?;
    fn section<T: for<'de> Deserialize<'de> + Default>(
        table: &toml::Table,
        key: &str,
    ) -> Result<T, ParamsError> {
        match table.get(key) {
            None => Ok(T::default()),
            Some(v @ toml::Value::Table(_)) => v
                .clone()
                .try_into()
                .map_err(|e: toml::de::Error| ParamsError::new(key, e.message().trim().to_string())),
            Some(_) => Err(ParamsError::new(key, "must be a table (a dict) of keys")),
        }
    }
    if table.get("solver").and_then(|s| s.get("integrator")).is_some() {
        return Err(ParamsError::new(
            "solver.integrator",
            "a scene's integrator, not a controller parameter: the loop that calls the controller integrates",
        ));
    }
    let task: RawTask = section(table, "task")?;
    let avoidance: Avoidance = section(table, "avoidance")?;
    let solver: RawSolver = section(table, "solver")?;
    build(task.mask, task.gain, avoidance, &solver, robot, false)
}

impl Default for RawTask {
    fn default() -> Self {
        RawTask {
            mask: MaskName::default(),
            gain: default_gain(),
        }
    }
}
