//! `assur.Obstacle`: a named shape at a pose, with the twist it moves with.

use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};

use assur::kinematics::Geometry;
use assur::world;
use nalgebra::Vector3;
use numpy::{PyArray1, PyArray2};
use pyo3::prelude::*;

use crate::convert::{error, fixed, invalid, pose, pose_array, vector_array};

/// Every obstacle gets its own number, so that a controller can tell whether the obstacle at
/// a place of its list is the one it has (then only the pose and twist are copied).
static NEXT_ID: AtomicU64 = AtomicU64::new(1);

/// An obstacle: a named shape at a pose in the robot's base frame, moving with a twist
/// (zero by default). Build it with one of the static constructors (`sphere`, `box`,
/// `plane`, `capsule`, `cylinder`, `mesh`); update `pose` and `set_velocity` as perception
/// reports them. Lengths in metres, velocities in m/s and rad/s.
#[pyclass(module = "assur")]
pub struct Obstacle {
    pub(crate) inner: world::Obstacle,
    pub(crate) id: u64,
}

impl Obstacle {
    pub(crate) fn wrap(inner: world::Obstacle) -> Self {
        Obstacle {
            inner,
            id: NEXT_ID.fetch_add(1, Ordering::Relaxed),
        }
    }

    fn build(name: String, kind: Geometry, at: Option<&Bound<'_, PyAny>>) -> PyResult<Self> {
        let p = match at {
            Some(p) => pose(p, "pose")?,
            None => assur::spatial::screw::Pose::identity(),
        };
        world::Obstacle::new(name, kind, p)
            .map(Obstacle::wrap)
            .map_err(|e| error(&e))
    }
}

/// A length: finite (the library checks the sign and names the obstacle).
fn length(v: f64, what: &str) -> PyResult<f64> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(invalid(format!("{what} is {v}, not a finite number")))
    }
}

#[pymethods]
impl Obstacle {
    /// A ball of `radius` centred at the pose's origin.
    #[staticmethod]
    #[pyo3(signature = (name, radius, pose=None))]
    fn sphere(name: String, radius: f64, pose: Option<&Bound<'_, PyAny>>) -> PyResult<Self> {
        let radius = length(radius, "radius")?;
        Obstacle::build(name, Geometry::Sphere { radius }, pose)
    }

    /// A box of full side lengths `size` = (x, y, z), centred at the pose's origin.
    #[staticmethod]
    #[pyo3(name = "box", signature = (name, size, pose=None))]
    fn box_(name: String, size: &Bound<'_, PyAny>, pose: Option<&Bound<'_, PyAny>>) -> PyResult<Self> {
        let size = Vector3::from(fixed::<3>(size, "size")?);
        Obstacle::build(name, Geometry::Box { size }, pose)
    }

    /// The half-space z <= 0 of the pose's frame: a plane whose normal (+z) points to free
    /// space.
    #[staticmethod]
    #[pyo3(signature = (name, pose=None))]
    fn plane(name: String, pose: Option<&Bound<'_, PyAny>>) -> PyResult<Self> {
        Obstacle::build(name, Geometry::Plane, pose)
    }

    /// A capsule along the pose's z axis: a cylinder of `length` with two hemispheres of
    /// `radius`.
    #[staticmethod]
    #[pyo3(signature = (name, radius, length, pose=None))]
    fn capsule(name: String, radius: f64, length: f64, pose: Option<&Bound<'_, PyAny>>) -> PyResult<Self> {
        let (radius, length) = (self::length(radius, "radius")?, self::length(length, "length")?);
        Obstacle::build(name, Geometry::Capsule { radius, length }, pose)
    }

    /// A cylinder along the pose's z axis, centred at its origin.
    #[staticmethod]
    #[pyo3(signature = (name, radius, length, pose=None))]
    fn cylinder(name: String, radius: f64, length: f64, pose: Option<&Bound<'_, PyAny>>) -> PyResult<Self> {
        let (radius, length) = (self::length(radius, "radius")?, self::length(length, "length")?);
        Obstacle::build(name, Geometry::Cylinder { radius, length }, pose)
    }

    /// A mesh read from `path` (STL, OBJ or COLLADA), scaled per axis, as its convex hull.
    #[staticmethod]
    #[pyo3(signature = (name, path, pose=None, scale=None))]
    fn mesh(
        name: String,
        path: PathBuf,
        pose: Option<&Bound<'_, PyAny>>,
        scale: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let scale = match scale {
            Some(s) => Vector3::from(fixed::<3>(s, "scale")?),
            None => Vector3::repeat(1.0),
        };
        let kind = Geometry::Mesh {
            uri: path.display().to_string(),
            path: Some(path),
            scale,
            mode: None,
        };
        Obstacle::build(name, kind, pose)
    }

    /// The obstacle's name (how pairs and summaries refer to it).
    #[getter]
    fn name(&self) -> &str {
        &self.inner.name
    }

    /// The shape as a dict: {"type": "sphere", "radius": ...} with a scene file's keys.
    #[getter]
    fn shape<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        crate::convert::to_python(py, &self.inner.kind)
    }

    /// The pose (4x4 homogeneous matrix, base frame). Setting it moves the obstacle; the
    /// twist is kept.
    #[getter]
    fn get_pose<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        pose_array(py, &self.inner.pose)
    }

    #[setter]
    fn set_pose(&mut self, value: &Bound<'_, PyAny>) -> PyResult<()> {
        self.inner.pose = pose(value, "pose")?;
        Ok(())
    }

    /// Sets the velocity: `linear` of the pose's origin (m/s) and `angular` (rad/s), both in
    /// the base frame. The controller uses it to see the obstacle coming (the z_c rates and
    /// the look-ahead); it does not move the obstacle: set `pose` for that.
    #[pyo3(signature = (linear, angular=None))]
    fn set_velocity(
        &mut self,
        linear: &Bound<'_, PyAny>,
        angular: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<()> {
        let v = Vector3::from(fixed::<3>(linear, "linear")?);
        let w = match angular {
            Some(a) => Vector3::from(fixed::<3>(a, "angular")?),
            None => Vector3::zeros(),
        };
        self.inner.set_velocity(&v, &w);
        Ok(())
    }

    /// `(linear, angular)`: the velocity of the pose's origin and the angular velocity.
    #[getter]
    fn velocity<'py>(&self, py: Python<'py>) -> (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>) {
        let o = &self.inner;
        let w = Vector3::new(o.twist[0], o.twist[1], o.twist[2]);
        let v = o.point_velocity(&o.pose.translation.vector);
        (vector_array(py, &v), vector_array(py, &w))
    }

    fn __repr__(&self) -> String {
        let t = self.inner.pose.translation.vector;
        format!(
            "assur.Obstacle({:?}, {:?}, at [{:.4}, {:.4}, {:.4}])",
            self.inner.name, self.inner.kind, t.x, t.y, t.z
        )
    }
}
