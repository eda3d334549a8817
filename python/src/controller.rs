//! `assur.Controller` and the `assur.Command` of a tick.

use std::sync::Arc;

use assur::control::task::Target;
use assur::davies::solver::Status;
use assur::world::{self, Pair};
use assur::{Controller as Inner, Regime};
use numpy::{PyArray1, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyString};

use crate::convert::{
    error, fixed, guarded, invalid, pose, to_python, toml_table, vector_array, with_floats,
};
use crate::obstacle::Obstacle;
use crate::robot::Robot;

/// The controller: one call per control tick from the measured posture, the task target and
/// the obstacles to joint rates (DESIGN §3), with the singularity monitor and what the tick
/// measured.
///
/// Args:
///     robot: the `assur.Robot` to steer (copied: later changes to it do not reach the
///         controller).
///     params: a dict with a scene file's keys: `{"task": {"mask": "pose" | "position",
///         "gain": 10.0}, "avoidance": {...}, "solver": {...}}`; absent keys take the
///         scene's defaults, every value is checked as a scene's is.
///
/// Raises:
///     assur.Error: an unknown key or a bad value, named by its dotted key.
#[pyclass(module = "assur")]
pub struct Controller {
    inner: Inner,
    /// The obstacles of the last tick, kept so that a tick copies only poses and twists of
    /// the ones it already has.
    obstacles: Vec<world::Obstacle>,
    ids: Vec<u64>,
    obstacle_names: Arc<Vec<String>>,
    link_names: Arc<Vec<String>>,
}

/// The rates and what a tick measured (`Controller.step`).
#[pyclass(module = "assur", frozen)]
pub struct Command {
    /// Joint rates (rad/s or m/s), chain order, velocity limits applied.
    #[pyo3(get)]
    qdot: Py<PyArray1<f64>>,
    /// How the singularity policy went: "regular", "damped" or "singular".
    #[pyo3(get)]
    status: &'static str,
    /// The damping λ of a "damped" step (None otherwise).
    #[pyo3(get)]
    damping: Option<f64>,
    /// "tracking", "avoiding", "task_relaxed", "damped" or "collision".
    #[pyo3(get)]
    regime: &'static str,
    /// ‖J q̇ − v‖ of a "task_relaxed" step (None otherwise).
    #[pyo3(get)]
    residual: Option<f64>,
    /// det(K N_sa) of the solved system.
    #[pyo3(get)]
    det: f64,
    /// The smallest singular value of K N_sa.
    #[pyo3(get)]
    sigma_min: f64,
    /// The smallest signed distance of a link to an obstacle or to another link (m) among the
    /// pairs measured; None when none is within the report distance.
    #[pyo3(get)]
    clearance: Option<f64>,
    /// Tip position error to the target (m).
    #[pyo3(get)]
    position_error: f64,
    /// Tip orientation error (rad; 0 for a position task).
    #[pyo3(get)]
    orientation_error: f64,
    /// Number of collision chains the tick held.
    #[pyo3(get)]
    chains: usize,
    /// Whether the tick took a look-ahead escape along the self-motion.
    #[pyo3(get)]
    escaping: bool,
    pairs: Vec<Pair>,
    obstacle_names: Arc<Vec<String>>,
    link_names: Arc<Vec<String>>,
}

#[pymethods]
impl Command {
    /// Every (link, obstacle) pair within the report distance: a list of dicts with
    /// `link`, `obstacle` (names), `distance` (m, negative inside), `link_point`,
    /// `obstacle_point` (the witness points, base frame), `normal` (unit, from the obstacle
    /// to the link) and `exact` (false beyond reach: `distance` is then a lower bound).
    #[getter]
    fn pairs<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let list = PyList::empty(py);
        for p in &self.pairs {
            let d = PyDict::new(py);
            d.set_item("link", &self.link_names[p.link.0])?;
            d.set_item("obstacle", &self.obstacle_names[p.obstacle])?;
            d.set_item("distance", p.distance)?;
            d.set_item("link_point", vector_array(py, &p.point_on_link))?;
            d.set_item("obstacle_point", vector_array(py, &p.point_on_obstacle))?;
            d.set_item("normal", vector_array(py, &p.normal))?;
            d.set_item("exact", p.exact)?;
            list.append(d)?;
        }
        Ok(list)
    }

    fn __repr__(&self) -> String {
        format!(
            "assur.Command(status={:?}, regime={:?}, clearance={:?}, det={:.4e}, sigma_min={:.4e})",
            self.status, self.regime, self.clearance, self.det, self.sigma_min
        )
    }
}

fn damping(s: Status) -> Option<f64> {
    match s {
        Status::Damped { damping } => Some(damping),
        _ => None,
    }
}

fn residual(r: Regime) -> Option<f64> {
    match r {
        Regime::TaskRelaxed { residual } => Some(residual),
        _ => None,
    }
}

/// The regime's name as an interned string (no allocation).
fn regime_name<'py>(py: Python<'py>, r: Regime) -> &'py Bound<'py, PyString> {
    match r {
        Regime::Tracking => pyo3::intern!(py, "tracking"),
        Regime::Avoiding => pyo3::intern!(py, "avoiding"),
        Regime::TaskRelaxed { .. } => pyo3::intern!(py, "task_relaxed"),
        Regime::Damped => pyo3::intern!(py, "damped"),
        Regime::Collision => pyo3::intern!(py, "collision"),
    }
}

impl Controller {
    pub(crate) fn from_inner(inner: Inner) -> Self {
        let link_names = Arc::new(inner.robot().links.iter().map(|l| l.name.clone()).collect());
        Controller {
            inner,
            obstacles: Vec::new(),
            ids: Vec::new(),
            obstacle_names: Arc::new(Vec::new()),
            link_names,
        }
    }

    /// Brings the kept obstacles up to `list` (a sequence of `assur.Obstacle`): the same
    /// obstacle at the same place gets its pose and twist copied (a cloud's points when they
    /// changed), anything else is cloned.
    fn sync_obstacles(&mut self, list: Option<&Bound<'_, PyAny>>) -> PyResult<()> {
        let mut count = 0;
        let mut renamed = false;
        if let Some(list) = list.filter(|l| !l.is_none()) {
            let mut take = |item: Bound<'_, PyAny>| -> PyResult<()> {
                let o = item.cast::<Obstacle>().map_err(|_| {
                    invalid(format!(
                        "obstacles[{count}]: expected an assur.Obstacle, got a {}",
                        item.get_type().name().map(|n| n.to_string()).unwrap_or_default()
                    ))
                })?;
                let o = o.borrow();
                if self.ids.get(count) == Some(&o.id) {
                    // Pose, twist, and a cloud's new points (in the kept copy's storage).
                    self.obstacles[count].sync_from(&o.inner).map_err(|e| error(&e))?;
                } else if count < self.obstacles.len() {
                    self.obstacles[count] = o.inner.clone();
                    self.ids[count] = o.id;
                    renamed = true;
                } else {
                    self.obstacles.push(o.inner.clone());
                    self.ids.push(o.id);
                    renamed = true;
                }
                count += 1;
                Ok(())
            };
            if let Ok(l) = list.cast::<PyList>() {
                for item in l.iter() {
                    take(item)?;
                }
            } else {
                let items = list
                    .try_iter()
                    .map_err(|_| invalid("obstacles: expected a sequence of assur.Obstacle"))?;
                for item in items {
                    take(item?)?;
                }
            }
        }
        if count != self.obstacles.len() {
            self.obstacles.truncate(count);
            self.ids.truncate(count);
            renamed = true;
        }
        if renamed {
            if self.obstacles.len() > 64 {
                self.inner.reserve_obstacles(self.obstacles.len());
            }
            self.obstacle_names = Arc::new(self.obstacles.iter().map(|o| o.name.clone()).collect());
        }
        Ok(())
    }

    /// One tick into the controller's own buffers.
    fn tick(
        &mut self,
        t: f64,
        q: &Bound<'_, PyAny>,
        target_pose: &Bound<'_, PyAny>,
        target_twist: Option<&Bound<'_, PyAny>>,
        obstacles: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<()> {
        if !t.is_finite() {
            return Err(invalid(format!("t is {t}, not a finite time")));
        }
        let target = target(target_pose, target_twist)?;
        self.sync_obstacles(obstacles)?;
        with_floats(q, "q", |q| {
            self.inner
                .step(t, q, &target, &self.obstacles)
                .map_err(|e| error(&e))
        })?;
        Ok(())
    }
}

/// The task target from a 4x4 pose and an optional `[v; ω]` feed-forward.
fn target(pose_obj: &Bound<'_, PyAny>, twist: Option<&Bound<'_, PyAny>>) -> PyResult<Target> {
    let pose = pose(pose_obj, "target_pose")?;
    let rates = match twist.filter(|t| !t.is_none()) {
        Some(t) => fixed::<6>(t, "target_twist")?,
        None => [0.0; 6],
    };
    Ok(Target { pose, rates })
}

#[pymethods]
impl Controller {
    #[new]
    #[pyo3(signature = (robot, params=None))]
    fn new(robot: PyRef<'_, Robot>, params: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let table = match params {
            Some(d) => toml_table(d, "")?,
            None => toml::Table::new(),
        };
        guarded(|| {
            let params = assur::io::params::from_table(&table, &robot.robot).map_err(|e| error(&e))?;
            let inner =
                Inner::new(robot.robot.clone(), robot.geometry.clone(), params).map_err(|e| error(&e))?;
            Ok(Controller::from_inner(inner))
        })
    }

    /// Prepares a run starting at `q`: the rest posture of the secondary objective, and the
    /// self-collision pairs already touching at `q` dropped. Optional (the first step does
    /// it), but call it before a loop that must not allocate.
    fn start(&mut self, q: &Bound<'_, PyAny>) -> PyResult<()> {
        with_floats(q, "q", |q| guarded(|| self.inner.start(q).map_err(|e| error(&e))))
    }

    /// Sets the rest posture the self-motion is drawn toward (default: the first posture).
    fn set_rest(&mut self, q: &Bound<'_, PyAny>) -> PyResult<()> {
        with_floats(q, "q", |q| self.inner.set_rest(q).map_err(|e| error(&e)))
    }

    /// One control tick.
    ///
    /// Args:
    ///     t: time (s); obstacles' and targets' motion is the caller's, t only stamps the tick.
    ///     q: measured posture, chain order (rad or m), length `robot.dof`.
    ///     target_pose: the desired tip pose, a 4x4 homogeneous matrix in the base frame.
    ///     target_twist: feed-forward `[v; ω]` (m/s, rad/s; length 6): the target point's
    ///         velocity and the angular velocity, base frame. None: zero.
    ///     obstacles: a sequence of `assur.Obstacle` at their current poses and velocities.
    ///
    /// Returns:
    ///     assur.Command: `qdot` (rad/s or m/s), `status`, `regime`, `det`, `sigma_min`,
    ///     `clearance`, `pairs`, ...
    ///
    /// Raises:
    ///     assur.Error: a wrong length, a non-finite value, a pose that is not rigid.
    #[pyo3(signature = (t, q, target_pose, target_twist=None, obstacles=None))]
    fn step(
        &mut self,
        py: Python<'_>,
        t: f64,
        q: &Bound<'_, PyAny>,
        target_pose: &Bound<'_, PyAny>,
        target_twist: Option<&Bound<'_, PyAny>>,
        obstacles: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Command> {
        guarded(|| {
            self.tick(t, q, target_pose, target_twist, obstacles)?;
            let v = self.inner.last();
            let r = v.report;
            Ok(Command {
                qdot: PyArray1::from_slice(py, v.qdot).unbind(),
                status: v.status.as_str(),
                damping: damping(v.status),
                regime: v.regime.as_str(),
                residual: residual(v.regime),
                det: v.monitor.det,
                sigma_min: v.monitor.sigma_min,
                clearance: v.clearance,
                position_error: r.position_error,
                orientation_error: r.orientation_error,
                chains: r.chains.len(),
                escaping: r.escape.is_some(),
                pairs: r.pairs.clone(),
                obstacle_names: self.obstacle_names.clone(),
                link_names: self.link_names.clone(),
            })
        })
    }

    /// `step` writing q̇ into `out` (a float64 NumPy array of length `robot.dof`) instead of
    /// returning a Command: no Python object is made. Returns the regime's name (an interned
    /// string); `last_status`, `last_det`... give the rest of the tick.
    #[pyo3(signature = (t, q, target_pose, target_twist, obstacles, out))]
    #[allow(clippy::too_many_arguments)] // the positional arguments of the Python method
    fn step_into<'py>(
        &mut self,
        py: Python<'py>,
        t: f64,
        q: &Bound<'py, PyAny>,
        target_pose: &Bound<'py, PyAny>,
        target_twist: Option<&Bound<'py, PyAny>>,
        obstacles: Option<&Bound<'py, PyAny>>,
        out: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyString>> {
        guarded(|| {
            let out = out
                .cast::<PyArray1<f64>>()
                .map_err(|_| invalid("out: expected a float64 NumPy array"))?;
            let mut w = out.try_readwrite().map_err(|e| invalid(format!("out: {e}")))?;
            let s = w.as_slice_mut().map_err(|e| invalid(format!("out: {e}")))?;
            let n = self.inner.robot().dof();
            if s.len() != n {
                return Err(invalid(format!("out has {} values, expected {n}", s.len())));
            }
            self.tick(t, q, target_pose, target_twist, obstacles)?;
            s.copy_from_slice(self.inner.last().qdot);
            Ok(regime_name(py, self.inner.last().regime).clone())
        })
    }

    /// The rates at time `t` and posture `q` with the chains and guards of the last `step`
    /// frozen: an integrator's intermediate stages (RK4). Returns q̇.
    #[pyo3(signature = (t, q, target_pose, target_twist=None))]
    fn stage<'py>(
        &mut self,
        py: Python<'py>,
        t: f64,
        q: &Bound<'py, PyAny>,
        target_pose: &Bound<'py, PyAny>,
        target_twist: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let target = target(target_pose, target_twist)?;
        let mut out = vec![0.0; self.inner.robot().dof()];
        with_floats(q, "q", |q| {
            guarded(|| self.inner.stage(t, q, &target, &mut out).map_err(|e| error(&e)))
        })?;
        Ok(PyArray1::from_vec(py, out))
    }

    /// The status of the last tick ("regular", "damped", "singular").
    #[getter]
    fn last_status(&self) -> &'static str {
        self.inner.last().status.as_str()
    }

    /// The regime of the last tick.
    #[getter]
    fn last_regime(&self) -> &'static str {
        self.inner.last().regime.as_str()
    }

    /// det(K N_sa) of the last tick.
    #[getter]
    fn last_det(&self) -> f64 {
        self.inner.last().monitor.det
    }

    /// σ_min of the last tick.
    #[getter]
    fn last_sigma_min(&self) -> f64 {
        self.inner.last().monitor.sigma_min
    }

    /// The clearance of the last tick (m; None: nothing within the report distance).
    #[getter]
    fn last_clearance(&self) -> Option<f64> {
        self.inner.last().clearance
    }

    /// The degrees of freedom the task leaves free.
    #[getter]
    fn redundancy(&self) -> usize {
        self.inner.redundancy()
    }

    /// The parameters in use (a dict with the controller's own field names; the policy's
    /// threshold resolved for the robot's size).
    #[getter]
    fn params<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_python(py, self.inner.params())
    }

    /// The pairs of the robot's own links checked for self-collision, by link name.
    #[getter]
    fn self_collision_pairs(&self) -> Vec<(String, String)> {
        let g = self.inner.shapes();
        let r = self.inner.robot();
        self.inner
            .self_collision_candidates()
            .iter()
            .map(|&(a, b)| {
                let name = |c: usize| r.link(g.colliders[c].link).name.clone();
                (name(a), name(b))
            })
            .collect()
    }

    /// Reserves room for `count` obstacles so that ticks with that many allocate nothing
    /// (64 are reserved from the start).
    fn reserve_obstacles(&mut self, count: usize) {
        self.inner.reserve_obstacles(count);
    }

    fn __repr__(&self) -> String {
        format!(
            "assur.Controller(robot={:?}, dof={}, method={:?})",
            self.inner.robot().name,
            self.inner.robot().dof(),
            self.inner.params().method.as_str()
        )
    }
}
