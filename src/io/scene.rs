//! Scene files: TOML through serde, unknown keys rejected, every number checked, every
//! name resolved, into a [`Scene`] (the run's description, [`crate::sim::Scene`]).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use nalgebra::{Rotation3, Translation3, Unit, Vector3};
use serde::Deserialize;
use thiserror::Error;

pub use crate::sim::{Expect, Scene, ScriptedObstacle};

use crate::control::avoidance::Avoidance;
use crate::control::task::{Circle, Line, TimeScaling, Trajectory};
use crate::davies::virtual_chain::plane_frame;
use crate::io::params::{self, MaskName, RawSolver, default_gain};
use crate::io::urdf::{self, LoadOptions};
use crate::spatial::screw::Pose;
use crate::world::{Geometry, MeshMode, Obstacle, RobotGeometry};

/// A scene that cannot be used, naming the file, the key and the reason.
#[derive(Debug, Error)]
pub enum SceneError {
    /// The file could not be read.
    #[error("{}: cannot read the scene file", file.display())]
    Io {
        /// Scene file.
        file: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// TOML syntax, an unknown key, a missing key or a wrong type.
    #[error("{}:{line}: {message}", file.display())]
    Parse {
        /// Scene file.
        file: PathBuf,
        /// Line of the offending text (1-based, 0 if unknown).
        line: usize,
        /// What serde/toml said (it names unknown and missing keys).
        message: String,
    },
    /// A value that parses but cannot be used.
    #[error("{}: {key}: {reason}", file.display())]
    Invalid {
        /// Scene file.
        file: PathBuf,
        /// Dotted key, e.g. `sim.dt`.
        key: String,
        /// Why.
        reason: String,
    },
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScene {
    #[serde(default)]
    name: Option<String>,
    #[serde(default)]
    description: Option<String>,
    robot: RawRobot,
    #[serde(default)]
    obstacles: Vec<RawObstacle>,
    task: RawTask,
    #[serde(default)]
    avoidance: Avoidance,
    #[serde(default)]
    solver: RawSolver,
    sim: RawSim,
    #[serde(default)]
    expect: Expect,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRobot {
    urdf: PathBuf,
    base: Option<String>,
    tip: Option<String>,
    #[serde(default)]
    initial: BTreeMap<String, f64>,
    #[serde(default)]
    package_paths: Vec<PathBuf>,
    #[serde(default)]
    mesh_mode: MeshMode,
    #[serde(default)]
    held: BTreeMap<String, f64>,
    srdf: Option<PathBuf>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawObstacle {
    name: String,
    shape: Geometry,
    position: Option<[f64; 3]>,
    rpy: Option<[f64; 3]>,
    plane_angles: Option<[f64; 2]>,
    #[serde(default)]
    motion: Vec<RawKey>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawKey {
    t: f64,
    position: Option<[f64; 3]>,
    rpy: Option<[f64; 3]>,
    plane_angles: Option<[f64; 2]>,
}

#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
enum TaskKind {
    Hold,
    Line,
    Circle,
    Waypoints,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTarget {
    by: Option<[f64; 3]>,
    to: Option<[f64; 3]>,
    rotate: Option<[f64; 3]>,
    duration: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTask {
    #[serde(rename = "type")]
    kind: TaskKind,
    by: Option<[f64; 3]>,
    to: Option<[f64; 3]>,
    rotate: Option<[f64; 3]>,
    duration: Option<f64>,
    #[serde(default)]
    scaling: TimeScaling,
    centre: Option<[f64; 3]>,
    axis: Option<[f64; 3]>,
    turns: Option<f64>,
    #[serde(default)]
    waypoints: Vec<RawTarget>,
    #[serde(default)]
    mask: MaskName,
    #[serde(default = "default_gain")]
    gain: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSim {
    dt: f64,
    duration: f64,
    #[serde(default = "d_pos_tol")]
    position_tolerance: f64,
    #[serde(default = "d_rot_tol")]
    orientation_tolerance: f64,
    #[serde(default = "d_clear_tol")]
    clearance_tolerance: f64,
}

fn d_pos_tol() -> f64 {
    1e-3
}
fn d_rot_tol() -> f64 {
    1e-2
}
fn d_clear_tol() -> f64 {
    1e-3
}

/// Every float in the document must be finite; names the first one that is not.
/// Arrays of a fixed length, by key: a longer or shorter one is refused, never truncated.
const ARRAY_LENGTHS: [(&str, usize); 12] = [
    ("position", 3),
    ("rpy", 3),
    ("plane_angles", 2),
    ("by", 3),
    ("to", 3),
    ("rotate", 3),
    ("centre", 3),
    ("axis", 3),
    ("size", 3),
    ("scale", 3),
    ("point", 3),
    ("disabled_pairs[]", 2),
];

/// Keys that are lengths (m): at most [`MAX_LENGTH`] in magnitude.
const LENGTH_KEYS: [&str; 13] = [
    "position",
    "size",
    "radius",
    "length",
    "by",
    "to",
    "centre",
    "point",
    "safety_distance",
    "influence_distance",
    "report_distance",
    "track_distance",
    "self_safety_distance",
];

/// The largest length a scene may give (m): a kilometre. Larger sizes break the geometry
/// queries (parry panics on a box of 10³⁰⁸ m) and no arm works at that scale.
pub const MAX_LENGTH: f64 = 1e3;
/// The largest magnitude of any other number in a scene.
pub const MAX_NUMBER: f64 = 1e6;

/// Every number finite and within the documented ranges, every fixed-length array of its
/// length (the first offending key and the reason).
pub(crate) fn check_numbers(v: &toml::Value, key: &str) -> Result<(), (String, String)> {
    let leaf = key.rsplit('.').next().unwrap_or(key);
    let leaf = leaf.split('[').next().unwrap_or(leaf);
    match v {
        toml::Value::Float(f) if !f.is_finite() => {
            Err((key.to_string(), format!("{f} is not a finite number")))
        }
        toml::Value::Float(_) | toml::Value::Integer(_) => {
            let x = v
                .as_float()
                .or_else(|| v.as_integer().map(|i| i as f64))
                .unwrap_or(0.0);
            let (limit, what) = if LENGTH_KEYS.contains(&leaf) {
                (MAX_LENGTH, "a length")
            } else {
                (MAX_NUMBER, "a number")
            };
            if x.abs() > limit {
                return Err((
                    key.to_string(),
                    format!("{x:e} is out of range for {what} (|x| ≤ {limit:e})"),
                ));
            }
            Ok(())
        }
        toml::Value::Table(t) => t.iter().try_for_each(|(k, v)| {
            let path = if key.is_empty() {
                k.clone()
            } else {
                format!("{key}.{k}")
            };
            check_numbers(v, &path)
        }),
        toml::Value::Array(a) => {
            let nested = key.ends_with(']');
            let name = if nested {
                format!("{leaf}[]")
            } else {
                leaf.to_string()
            };
            if let Some(&(_, n)) = ARRAY_LENGTHS.iter().find(|(k, _)| *k == name)
                && a.len() != n
            {
                return Err((
                    key.to_string(),
                    format!("has {} elements, expected exactly {n}", a.len()),
                ));
            }
            a.iter()
                .enumerate()
                .try_for_each(|(i, v)| check_numbers(v, &format!("{key}[{i}]")))
        }
        _ => Ok(()),
    }
}

struct Ctx<'a> {
    file: &'a Path,
}

impl Ctx<'_> {
    fn err(&self, key: impl Into<String>, reason: impl Into<String>) -> SceneError {
        SceneError::Invalid {
            file: self.file.to_path_buf(),
            key: key.into(),
            reason: reason.into(),
        }
    }

    fn positive(&self, key: &str, v: f64) -> Result<f64, SceneError> {
        if v > 0.0 {
            Ok(v)
        } else {
            Err(self.err(key, format!("must be positive, got {v}")))
        }
    }
}

fn pose_of(position: Option<[f64; 3]>, rpy: Option<[f64; 3]>, plane_angles: Option<[f64; 2]>) -> Pose {
    let t = Translation3::from(Vector3::from(position.unwrap_or([0.0; 3])));
    let r = match (plane_angles, rpy) {
        (Some([tx, ty]), _) => plane_frame(tx, ty),
        (None, Some(rpy)) => Rotation3::from_euler_angles(rpy[0], rpy[1], rpy[2]),
        (None, None) => Rotation3::identity(),
    };
    Pose::from_parts(t, r)
}

/// Loads and validates the scene at `path`.
pub fn load(path: impl AsRef<Path>) -> Result<Scene, SceneError> {
    let path = path.as_ref();
    let text = std::fs::read_to_string(path).map_err(|source| SceneError::Io {
        file: path.to_path_buf(),
        source,
    })?;
    parse(&text, path)
}

/// Parses scene text as if read from `path` (relative paths resolve against its folder).
pub fn parse(text: &str, path: &Path) -> Result<Scene, SceneError> {
    let ctx = Ctx { file: path };
    let parse_err = |e: toml::de::Error| {
        let line = e
            .span()
            .map(|s| text[..s.start.min(text.len())].lines().count().max(1))
            .unwrap_or(0);
        SceneError::Parse {
            file: path.to_path_buf(),
            line,
            message: e.message().to_string(),
        }
    };
    let value: toml::Value = toml::from_str(text).map_err(parse_err)?;
    check_numbers(&value, "").map_err(|(k, r)| ctx.err(k, r))?;
    let raw: RawScene = toml::from_str(text).map_err(parse_err)?;
    let dir = path.parent().unwrap_or(Path::new("."));

    // [robot]
    let urdf_path = dir.join(&raw.robot.urdf);
    let options = LoadOptions {
        base: raw.robot.base.clone(),
        tip: raw.robot.tip.clone(),
        package_paths: raw.robot.package_paths.iter().map(|p| dir.join(p)).collect(),
        held: raw.robot.held.clone(),
    };
    let robot = urdf::load(&urdf_path, &options).map_err(|e| {
        let key = match &e {
            urdf::UrdfError::UnknownBase { .. } => "robot.base",
            urdf::UrdfError::UnknownTip { .. } | urdf::UrdfError::AmbiguousTip { .. } => "robot.tip",
            urdf::UrdfError::HeldOutsideLimits { .. } | urdf::UrdfError::NotHeld(..) => "robot.held",
            _ => "robot.urdf",
        };
        ctx.err(key, e.to_string())
    })?;
    let geometry =
        RobotGeometry::new(&robot, raw.robot.mesh_mode).map_err(|e| ctx.err("robot.urdf", e.to_string()))?;
    let mut q0 = vec![0.0; robot.dof()];
    for (name, v) in &raw.robot.initial {
        let key = format!("robot.initial.{name}");
        let id = robot.joint_id(name).map_err(|_| {
            let names: Vec<&str> = robot.joints.iter().map(|j| j.name.as_str()).collect();
            ctx.err(
                &key,
                format!(
                    "no moving joint `{name}` in the chain (joints: {})",
                    names.join(", ")
                ),
            )
        })?;
        let lim = robot.joint(id).limits;
        if !lim.contains(*v) {
            return Err(ctx.err(
                key,
                format!("{v} is outside the joint limits [{}, {}]", lim.lower, lim.upper),
            ));
        }
        q0[id.0] = *v;
    }
    // A joint left out starts at 0, which must be within its limits too.
    if let Some((j, _)) = robot
        .joints
        .iter()
        .zip(&q0)
        .find(|(j, q)| !raw.robot.initial.contains_key(&j.name) && !j.limits.contains(**q))
    {
        return Err(ctx.err(
            format!("robot.initial.{}", j.name),
            format!(
                "not given, and its default 0 is outside the joint limits [{}, {}]: give a value",
                j.limits.lower, j.limits.upper
            ),
        ));
    }

    // [[obstacles]]
    let mut obstacles = Vec::new();
    for (i, o) in raw.obstacles.iter().enumerate() {
        let key = |k: &str| format!("obstacles[{i}].{k}");
        if obstacles
            .iter()
            .any(|s: &ScriptedObstacle| s.obstacle.name == o.name)
        {
            return Err(ctx.err(key("name"), format!("obstacle `{}` is defined twice", o.name)));
        }
        if o.plane_angles.is_some() && o.rpy.is_some() {
            return Err(ctx.err(key("plane_angles"), "give either plane_angles or rpy, not both"));
        }
        if o.plane_angles.is_some() && o.shape != Geometry::Plane {
            return Err(ctx.err(key("plane_angles"), "plane_angles only apply to planes"));
        }
        let mut shape = o.shape.clone();
        if let Geometry::Mesh { path, uri, .. } = &mut shape {
            let Some(p) = path else {
                return Err(ctx.err(key("shape.path"), "a mesh needs its `path`"));
            };
            *uri = p.display().to_string();
            *p = dir.join(&*p);
        }
        if let Geometry::Points { path, .. } = &mut shape {
            let Some(p) = path else {
                return Err(ctx.err(
                    key("shape.path"),
                    "a point cloud needs its `path` (PLY or x y z text)",
                ));
            };
            *p = dir.join(&*p);
        }
        let pose = pose_of(o.position, o.rpy, o.plane_angles);
        let obstacle =
            Obstacle::new(o.name.clone(), shape, pose).map_err(|e| ctx.err(key("shape"), e.to_string()))?;
        let mut keys = Vec::new();
        for (j, k) in o.motion.iter().enumerate() {
            let kk = format!("obstacles[{i}].motion[{j}].t");
            if let Some(&(prev, _)) = keys.last()
                && k.t <= prev
            {
                return Err(ctx.err(kk, format!("keyframe times must increase ({} after {prev})", k.t)));
            }
            if k.t < 0.0 {
                return Err(ctx.err(kk, format!("keyframe time {} is negative", k.t)));
            }
            let kp = pose_of(
                k.position.or(o.position),
                k.rpy.or(if k.plane_angles.is_none() { o.rpy } else { None }),
                k.plane_angles
                    .or(if k.rpy.is_none() { o.plane_angles } else { None }),
            );
            keys.push((k.t, kp));
        }
        obstacles.push(ScriptedObstacle { obstacle, keys });
    }

    // [task]
    let k0 = robot
        .forward(&q0)
        .map_err(|e| ctx.err("robot.initial", e.to_string()))?;
    let start = robot.tip_pose(&k0);
    let t = &raw.task;
    let target =
        |key: &str, by: Option<[f64; 3]>, to: Option<[f64; 3]>, rotate: Option<[f64; 3]>, from: &Pose| {
            let p = match (by, to) {
                (Some(b), None) => from.translation.vector + Vector3::from(b),
                (None, Some(a)) => Vector3::from(a),
                (None, None) if rotate.is_some() => from.translation.vector,
                _ => {
                    return Err(ctx.err(
                        format!("{key}.by"),
                        "give exactly one of `by` (relative) or `to` (absolute)",
                    ));
                }
            };
            let r = Rotation3::from_scaled_axis(Vector3::from(rotate.unwrap_or([0.0; 3]))) * from.rotation;
            Ok(Pose::from_parts(Translation3::from(p), r))
        };
    let trajectory = match t.kind {
        TaskKind::Hold => Trajectory::Hold(start),
        TaskKind::Line => {
            let duration = ctx.positive("task.duration", t.duration.unwrap_or(0.0))?;
            Trajectory::Line(Line {
                start,
                end: target("task", t.by, t.to, t.rotate, &start)?,
                duration,
                scaling: t.scaling,
            })
        }
        TaskKind::Circle => {
            let duration = ctx.positive("task.duration", t.duration.unwrap_or(0.0))?;
            let centre = t
                .centre
                .ok_or_else(|| ctx.err("task.centre", "a circle needs its centre"))?;
            let axis = Vector3::from(t.axis.unwrap_or([0.0, 0.0, 1.0]));
            let axis =
                Unit::try_new(axis, 1e-9).ok_or_else(|| ctx.err("task.axis", "the axis has zero length"))?;
            if (Vector3::from(centre) - start.translation.vector)
                .cross(&axis)
                .norm()
                < 1e-9
            {
                return Err(ctx.err(
                    "task.centre",
                    "the start point lies on the axis: the circle has zero radius",
                ));
            }
            Trajectory::Circle(Circle {
                start,
                centre: Vector3::from(centre),
                axis,
                turns: t.turns.unwrap_or(1.0),
                duration,
                scaling: t.scaling,
            })
        }
        TaskKind::Waypoints => {
            if t.waypoints.is_empty() {
                return Err(ctx.err("task.waypoints", "at least one waypoint is needed"));
            }
            let mut lines = Vec::new();
            let mut from = start;
            for (i, w) in t.waypoints.iter().enumerate() {
                let key = format!("task.waypoints[{i}]");
                let duration = ctx.positive(&format!("{key}.duration"), w.duration.unwrap_or(0.0))?;
                let end = target(&key, w.by, w.to, w.rotate, &from)?;
                lines.push(Line {
                    start: from,
                    end,
                    duration,
                    scaling: t.scaling,
                });
                from = end;
            }
            Trajectory::Waypoints(lines)
        }
    };
    // [avoidance]
    let mut avoidance = raw.avoidance.clone();
    if let Some(srdf) = &raw.robot.srdf {
        if avoidance.disabled_pairs.is_some() {
            return Err(ctx.err(
                "robot.srdf",
                "give either an SRDF or avoidance.disabled_pairs, not both",
            ));
        }
        let pairs = crate::io::srdf::disabled_pairs(dir.join(srdf))
            .map_err(|e| ctx.err("robot.srdf", e.to_string()))?;
        avoidance.disabled_pairs = Some(pairs);
    }

    // [solver]
    let s = &raw.solver;
    let params = params::build(t.mask, t.gain, avoidance, s, &robot, raw.robot.srdf.is_some())
        .map_err(|e| ctx.err(e.key, e.reason))?;

    // [sim]
    let dt = ctx.positive("sim.dt", raw.sim.dt)?;
    let duration = ctx.positive("sim.duration", raw.sim.duration)?;
    if dt > duration {
        return Err(ctx.err(
            "sim.dt",
            format!("the step {dt} s is longer than the duration {duration} s"),
        ));
    }
    ctx.positive("sim.position_tolerance", raw.sim.position_tolerance)?;
    ctx.positive("sim.orientation_tolerance", raw.sim.orientation_tolerance)?;
    ctx.positive("sim.clearance_tolerance", raw.sim.clearance_tolerance)?;

    // [expect]
    Ok(Scene {
        name: raw.name.clone().unwrap_or_else(|| {
            path.file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default()
        }),
        description: raw.description.clone().unwrap_or_default(),
        path: path.to_path_buf(),
        robot,
        geometry,
        q0,
        obstacles,
        trajectory,
        params,
        integrator: s.integrator,
        dt,
        duration,
        position_tolerance: raw.sim.position_tolerance,
        orientation_tolerance: raw.sim.orientation_tolerance,
        clearance_tolerance: raw.sim.clearance_tolerance,
        expect: raw.expect,
    })
}
