//! The Python package `assur`: the controller in a Python loop (pyo3, the stable ABI), the
//! scenes, the runs and the singularity maps of the `assur` crate, built without Rerun.
//! Every error is an `assur.Error` with the message the command line prints; a Rust panic
//! surfaces as an `assur.Error` too, never as an abort.

use std::path::PathBuf;
use std::time::Instant;

use assur::sim::{Observer, Scene as SimScene, StepView};
use assur::sweep::{Axis, Spec};
use assur::world::Obstacle as RustObstacle;
use nalgebra::Vector3;
use numpy::{PyArray1, PyArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

mod controller;
mod convert;
mod obstacle;
mod robot;
mod scene;

use convert::{error, guarded, invalid};

pyo3::create_exception!(
    assur,
    Error,
    PyValueError,
    "Bad input or a failed run, with the one-line message the `assur` command line prints."
);

/// Runs the scene file at `path` and returns its summary: the dict `assur run PATH --json -`
/// prints (same keys, same values). `method` overrides the scene's ("annihilator",
/// "pseudoinverse", "gradient_projection").
#[pyfunction]
#[pyo3(signature = (path, method=None))]
fn run_scene<'py>(py: Python<'py>, path: PathBuf, method: Option<&str>) -> PyResult<Bound<'py, PyAny>> {
    let scene = scene::load(&path, method)?;
    Ok(scene::run(py, &scene, None)?.0)
}

/// Runs the scene file at `path` and returns every step: a dict with `t` (steps), `q` and
/// `qdot` (steps x dof, the posture at the start of each step and its rates), `regime` (a
/// name per step), `summary` (as `run_scene`) and `witness` (where the run's violation was
/// kept in time, the motion that kept task and clearance from the start: `t` and `q`, a
/// posture every 0.02 s; empty otherwise). `integrator` overrides the scene's ("euler",
/// "rk4").
#[pyfunction]
#[pyo3(signature = (path, method=None, integrator=None))]
fn simulate<'py>(
    py: Python<'py>,
    path: PathBuf,
    method: Option<&str>,
    integrator: Option<&str>,
) -> PyResult<Bound<'py, PyDict>> {
    let mut scene = scene::load(&path, method)?;
    if let Some(i) = integrator {
        scene.integrator = serde_json::from_value(serde_json::Value::String(i.to_string()))
            .map_err(|_| invalid(format!("integrator `{i}` is not one of euler, rk4")))?;
    }
    let mut record = scene::Record::default();
    let (summary, full) = scene::run(py, &scene, Some(&mut record))?;
    let d = record.into_dict(py, scene.robot.dof())?;
    d.set_item("summary", summary)?;
    d.set_item("witness", scene::witness(py, &full, scene.robot.dof())?)?;
    Ok(d)
}

/// Loads and checks the scene file at `path`.
#[pyfunction]
#[pyo3(signature = (path, method=None))]
fn load_scene(path: PathBuf, method: Option<&str>) -> PyResult<scene::Scene> {
    Ok(scene::Scene {
        scene: std::sync::Arc::new(scene::load(&path, method)?),
    })
}

/// A singularity map over two joints: det(K N_sa) and σ_min of the seed's system (the task
/// chain and a plane chain at `attach`) on a grid.
///
/// Args:
///     urdf: the robot's URDF (7 joints or more).
///     q: the posture of the joints not swept (chain order; the swept ones are ignored).
///     plane_angles: (θx, θy), the plane's normal Rx(θx) Ry(θy) z (Eq. 32).
///     joints: the two joint names swept, rows then columns.
///     grid: grid points per joint.
///     ranges: ((lo, hi), (lo, hi)) per joint; default: the limits (one turn at most).
///     attach: (link, (x, y, z)) where the plane chain attaches; default for the P6R: its
///         elbow.
///
/// Returns:
///     dict: `det` and `sigma_min` (grid[0] x grid[1] arrays), `a` and `b` (the joint
///     values along rows and columns), `joints`.
#[pyfunction]
#[pyo3(signature = (urdf, q, plane_angles, joints, grid=(256, 256), ranges=None, attach=None, tip=None, base=None))]
#[allow(clippy::too_many_arguments)] // the keyword arguments of a Python function
fn sweep<'py>(
    py: Python<'py>,
    urdf: PathBuf,
    q: &Bound<'py, PyAny>,
    plane_angles: (f64, f64),
    joints: (String, String),
    grid: (usize, usize),
    ranges: Option<((f64, f64), (f64, f64))>,
    attach: Option<(String, (f64, f64, f64))>,
    tip: Option<String>,
    base: Option<String>,
) -> PyResult<Bound<'py, PyDict>> {
    let q = convert::with_floats(q, "q", |q| Ok(q.to_vec()))?;
    let options = assur::io::urdf::LoadOptions {
        tip,
        base,
        ..Default::default()
    };
    let robot = guarded(|| assur::io::urdf::load(&urdf, &options).map_err(|e| error(&e)))?;
    robot.check_vector("q", &q).map_err(|e| error(&e))?;
    let attach = match attach {
        Some((link, (x, y, z))) => (
            robot.link_id(&link).map_err(|e| error(&e))?,
            Vector3::new(x, y, z),
        ),
        None if assur::davies::p6r::detect(&robot).is_some() => {
            assur::davies::p6r::elbow(&robot).map_err(|e| error(&e))?
        }
        None => {
            return Err(invalid(format!(
                "attach=(link, (x, y, z)) is required: `{}` is not the P6R",
                robot.name
            )));
        }
    };
    let id = |n: &str| robot.joint_id(n).map(|j| j.0).map_err(|e| error(&e));
    let ids = [id(&joints.0)?, id(&joints.1)?];
    let ranges = match ranges {
        Some((a, b)) => [a, b],
        None => ids.map(|j| Axis::default_range(&robot, j)),
    };
    let spec = Spec {
        q,
        axes: [0, 1].map(|k| Axis {
            joint: ids[k],
            range: ranges[k],
            points: [grid.0, grid.1][k],
        }),
        plane_angles,
        attach,
    };
    let map = py.detach(|| guarded(|| assur::sweep::sweep(&robot, &spec).map_err(|e| error(&e))))?;
    let (rows, cols) = map.shape();
    let d = PyDict::new(py);
    d.set_item("det", PyArray1::from_vec(py, map.det).reshape([rows, cols])?)?;
    d.set_item(
        "sigma_min",
        PyArray1::from_vec(py, map.sigma_min).reshape([rows, cols])?,
    )?;
    let values = |ax: &Axis| PyArray1::from_vec(py, (0..ax.points).map(|i| ax.value(i)).collect());
    d.set_item("a", values(&spec.axes[0]))?;
    d.set_item("b", values(&spec.axes[1]))?;
    d.set_item("joints", joints)?;
    Ok(d)
}

/// The inputs of every step of a run, for replaying its ticks.
struct Inputs {
    steps: Vec<(f64, Vec<f64>, assur::Target, Vec<RustObstacle>)>,
}

impl Observer for Inputs {
    fn step(&mut self, _scene: &SimScene, v: &StepView<'_>) {
        self.steps
            .push((v.t, v.q.to_vec(), *v.target, v.obstacles.to_vec()));
    }
}

/// The Rust tick's time on the scene at `path`: its run is recorded, then its ticks are
/// replayed through a fresh controller `rounds` times; returns the mean time of one
/// `Controller::step` per round (s). What `python/bench/bench_step.py` compares the Python
/// call with, in the same process.
#[pyfunction]
#[pyo3(signature = (path, rounds=5))]
fn time_rust_ticks<'py>(
    py: Python<'py>,
    path: PathBuf,
    rounds: usize,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let scene = scene::load(&path, None)?;
    let times = py.detach(|| {
        guarded(|| {
            let mut inputs = Inputs { steps: Vec::new() };
            assur::sim::run(&scene, Some(&mut inputs)).map_err(|e| error(&e))?;
            let mut out = Vec::with_capacity(rounds);
            for _ in 0..rounds {
                let mut c =
                    assur::Controller::new(scene.robot.clone(), scene.geometry.clone(), scene.params.clone())
                        .map_err(|e| error(&e))?;
                c.reserve_obstacles(scene.obstacles.len());
                c.start(&scene.q0).map_err(|e| error(&e))?;
                let started = Instant::now();
                for (t, q, target, obstacles) in &inputs.steps {
                    let cmd = c.step(*t, q, target, obstacles).map_err(|e| error(&e))?;
                    std::hint::black_box(cmd.qdot);
                }
                out.push(started.elapsed().as_secs_f64() / inputs.steps.len().max(1) as f64);
            }
            Ok(out)
        })
    })?;
    Ok(PyArray1::from_vec(py, times))
}

/// The self-collision pairs an SRDF disables, as `params["avoidance"]["disabled_pairs"]`
/// takes them.
#[pyfunction]
fn srdf_disabled_pairs(path: PathBuf) -> PyResult<Vec<[String; 2]>> {
    assur::io::srdf::disabled_pairs(&path).map_err(|e| error(&e))
}

/// A test hook: panics inside Rust with `message`, behind the guard every entry point has.
#[pyfunction]
fn _panic_for_tests(message: &str) -> PyResult<()> {
    guarded(|| panic!("{message}"))
}

/// Screw-theory redundancy resolution with Assur virtual chains: task tracking and collision
/// avoidance for redundant arms (the `assur` crate in Python).
#[pymodule]
fn _assur(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("Error", m.py().get_type::<Error>())?;
    m.add_class::<robot::Robot>()?;
    m.add_class::<obstacle::Obstacle>()?;
    m.add_class::<controller::Controller>()?;
    m.add_class::<controller::Command>()?;
    m.add_class::<scene::Scene>()?;
    m.add_class::<scene::Trajectory>()?;
    m.add_function(wrap_pyfunction!(run_scene, m)?)?;
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add_function(wrap_pyfunction!(load_scene, m)?)?;
    m.add_function(wrap_pyfunction!(sweep, m)?)?;
    m.add_function(wrap_pyfunction!(time_rust_ticks, m)?)?;
    m.add_function(wrap_pyfunction!(srdf_disabled_pairs, m)?)?;
    m.add_function(wrap_pyfunction!(_panic_for_tests, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
