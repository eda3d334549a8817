//! `assur.Scene` (a loaded scene file) and its `assur.Trajectory`; running scenes.

use std::path::PathBuf;
use std::sync::Arc;

use assur::control::task::Trajectory as Inner;
use assur::sim::{self, Observer, Scene as SimScene, StepView};
use assur::{Controller as RustController, Method};
use numpy::{PyArray1, PyArray2, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::controller::Controller;
use crate::convert::{error, from_json, guarded, invalid, pose_array, to_python};
use crate::obstacle::Obstacle;
use crate::robot::Robot;

/// A scene file, loaded and checked: the robot, its start, the obstacles and their scripted
/// motion, the task's trajectory, the parameters and the run's settings.
#[pyclass(module = "assur", frozen)]
pub struct Scene {
    pub(crate) scene: Arc<SimScene>,
}

/// A target pose (4x4) and its twist, as NumPy arrays.
type Sample<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray1<f64>>);

/// A scene's task: the tip's desired pose over time.
#[pyclass(module = "assur", frozen)]
pub struct Trajectory {
    trajectory: Inner,
}

#[pymethods]
impl Trajectory {
    /// `(pose, twist)` at time `t` (s): the desired tip pose (4x4) and its feed-forward
    /// `[v; ω]` (length 6), as `Controller.step` takes them.
    fn sample<'py>(&self, py: Python<'py>, t: f64) -> PyResult<Sample<'py>> {
        if !t.is_finite() {
            return Err(invalid(format!("t is {t}, not a finite time")));
        }
        let s = self.trajectory.sample(t);
        Ok((pose_array(py, &s.pose), PyArray1::from_slice(py, &s.rates)))
    }

    /// How long the motion lasts (s); it holds its end afterwards.
    #[getter]
    fn duration(&self) -> f64 {
        self.trajectory.duration()
    }
}

/// `method` by its scene name.
pub fn method(name: Option<&str>) -> PyResult<Option<Method>> {
    name.map(|n| {
        serde_json::from_value::<Method>(serde_json::Value::String(n.to_string())).map_err(|_| {
            invalid(format!(
                "method `{n}` is not one of annihilator, pseudoinverse, gradient_projection"
            ))
        })
    })
    .transpose()
}

/// Loads the scene at `path` with an optional method override.
pub fn load(path: &PathBuf, method: Option<&str>) -> PyResult<SimScene> {
    let m = self::method(method)?;
    let mut scene = guarded(|| assur::io::scene::load(path).map_err(|e| error(&e)))?;
    if let Some(m) = m {
        scene.params.method = m;
    }
    Ok(scene)
}

/// Runs `scene` with the GIL released; the summary as Python objects (the `--json` form),
/// and as it came.
pub fn run<'py>(
    py: Python<'py>,
    scene: &SimScene,
    observer: Option<&mut (dyn Observer + Send)>,
) -> PyResult<(Bound<'py, PyAny>, sim::Summary)> {
    let summary = py.detach(|| {
        guarded(|| sim::run(scene, observer.map(|o| o as &mut dyn Observer)).map_err(|e| error(&e)))
    })?;
    let text = serde_json::to_string(&summary).map_err(|e| invalid(e.to_string()))?;
    Ok((from_json(py, &text)?, summary))
}

/// The verdict in time's witness of `summary` (a violation kept in time: the motion that
/// kept task and clearance from the start) as a dict: `t` (postures) and `q` (postures x
/// dof); both empty when there is none.
pub fn witness<'py>(py: Python<'py>, summary: &sim::Summary, dof: usize) -> PyResult<Bound<'py, PyDict>> {
    let w = summary.avoidability.as_ref().map_or(&[][..], |a| &a.witness[..]);
    let d = PyDict::new(py);
    d.set_item("t", PyArray1::from_vec(py, w.iter().map(|(t, _)| *t).collect()))?;
    let q: Vec<f64> = w.iter().flat_map(|(_, q)| q.iter().copied()).collect();
    d.set_item("q", PyArray1::from_vec(py, q).reshape([w.len(), dof])?)?;
    Ok(d)
}

#[pymethods]
impl Scene {
    /// The scene's name.
    #[getter]
    fn name(&self) -> &str {
        &self.scene.name
    }

    /// Its description.
    #[getter]
    fn description(&self) -> &str {
        &self.scene.description
    }

    /// The step of the run (s).
    #[getter]
    fn dt(&self) -> f64 {
        self.scene.dt
    }

    /// The run's duration (s).
    #[getter]
    fn duration(&self) -> f64 {
        self.scene.duration
    }

    /// Steps of a run (`duration / dt`); a run evaluates one more, at `duration`.
    #[getter]
    fn steps(&self) -> usize {
        sim::step_count(&self.scene)
    }

    /// "euler" or "rk4".
    #[getter]
    fn integrator(&self) -> PyResult<String> {
        serde_json::to_value(self.scene.integrator)
            .ok()
            .and_then(|v| v.as_str().map(str::to_string))
            .ok_or_else(|| invalid("integrator without a name"))
    }

    /// The redundancy resolution method ("annihilator", "pseudoinverse", ...).
    #[getter]
    fn method(&self) -> &'static str {
        self.scene.params.method.as_str()
    }

    /// The robot (a copy).
    #[getter]
    fn robot(&self) -> Robot {
        Robot::from_parts(self.scene.robot.clone(), self.scene.geometry.clone())
    }

    /// The start posture, chain order.
    #[getter]
    fn q0<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.scene.q0)
    }

    /// The obstacles at time 0 (new objects; see `obstacles_at`, `update_obstacles`).
    #[getter]
    fn obstacles(&self) -> Vec<Obstacle> {
        self.obstacles_at(0.0)
    }

    /// The obstacles where the scene's script puts them at time `t`, with their velocities.
    fn obstacles_at(&self, t: f64) -> Vec<Obstacle> {
        self.scene
            .obstacles
            .iter()
            .map(|s| {
                let mut o = s.obstacle.clone();
                s.update(t, &mut o);
                Obstacle::wrap(o)
            })
            .collect()
    }

    /// Moves `obstacles` (the list `obstacles` returned, same order) to where the script puts
    /// them at time `t`, in place.
    fn update_obstacles(&self, obstacles: &Bound<'_, PyList>, t: f64) -> PyResult<()> {
        let n = self.scene.obstacles.len();
        if obstacles.len() != n {
            return Err(invalid(format!(
                "obstacles has {} items, the scene {n}",
                obstacles.len()
            )));
        }
        for (i, (item, s)) in obstacles.iter().zip(&self.scene.obstacles).enumerate() {
            let o = item
                .cast::<Obstacle>()
                .map_err(|_| invalid(format!("obstacles[{i}]: expected an assur.Obstacle")))?;
            let mut o = o.borrow_mut();
            if o.inner.name != s.obstacle.name {
                return Err(invalid(format!(
                    "obstacles[{i}] is `{}`, the scene's is `{}`",
                    o.inner.name, s.obstacle.name
                )));
            }
            s.update(t, &mut o.inner);
        }
        Ok(())
    }

    /// The task's trajectory.
    #[getter]
    fn trajectory(&self) -> Trajectory {
        Trajectory {
            trajectory: self.scene.trajectory.clone(),
        }
    }

    /// The controller's parameters (its own field names).
    #[getter]
    fn params<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_python(py, &self.scene.params)
    }

    /// A controller with the scene's robot and parameters, started at `q0`, room for the
    /// scene's obstacles reserved: what `run` steps.
    fn controller(&self) -> PyResult<Controller> {
        guarded(|| {
            let s = &self.scene;
            let mut c = RustController::new(s.robot.clone(), s.geometry.clone(), s.params.clone())
                .map_err(|e| error(&e))?;
            c.reserve_obstacles(s.obstacles.len());
            c.start(&s.q0).map_err(|e| error(&e))?;
            Ok(Controller::from_inner(c))
        })
    }

    /// Runs the scene; the summary dict of `run_scene`.
    fn run<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        Ok(run(py, &self.scene, None)?.0)
    }

    fn __repr__(&self) -> String {
        format!(
            "assur.Scene({:?}, robot={:?}, dof={}, obstacles={}, dt={}, duration={})",
            self.scene.name,
            self.scene.robot.name,
            self.scene.robot.dof(),
            self.scene.obstacles.len(),
            self.scene.dt,
            self.scene.duration
        )
    }
}

/// Every step's time, posture and rates.
#[derive(Default)]
pub struct Record {
    pub t: Vec<f64>,
    pub q: Vec<f64>,
    pub qdot: Vec<f64>,
    pub regime: Vec<&'static str>,
}

impl Observer for Record {
    fn step(&mut self, _scene: &SimScene, v: &StepView<'_>) {
        self.t.push(v.t);
        self.q.extend_from_slice(v.q);
        self.qdot.extend_from_slice(v.qdot);
        self.regime.push(v.regime.as_str());
    }
}

impl Record {
    /// The record as a dict of arrays (`t`: steps, `q` and `qdot`: steps x dof, `regime`).
    pub fn into_dict<'py>(self, py: Python<'py>, dof: usize) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        let rows = self.t.len();
        let matrix = |v: Vec<f64>| -> PyResult<Bound<'py, PyAny>> {
            let a = PyArray1::from_vec(py, v);
            a.reshape([rows, dof]).map(|a| a.into_any())
        };
        d.set_item("t", PyArray1::from_vec(py, self.t))?;
        d.set_item("q", matrix(self.q)?)?;
        d.set_item("qdot", matrix(self.qdot)?)?;
        d.set_item("regime", self.regime)?;
        Ok(d)
    }
}
