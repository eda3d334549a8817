//! `assur.Obstacle`: a named shape at a pose, with the twist it moves with.

use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};

use assur::kinematics::Geometry;
use assur::world;
use nalgebra::Vector3;
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;

use crate::convert::{error, fixed, invalid, pose, pose_array, vector_array};

/// Every obstacle gets its own number, so that a controller can tell whether the obstacle at
/// a place of its list is the one it has (then only the pose and twist are copied).
static NEXT_ID: AtomicU64 = AtomicU64::new(1);

/// An obstacle: a named shape at a pose in the robot's base frame, moving with a twist
/// (zero by default). Build it with one of the static constructors (`sphere`, `box`,
/// `plane`, `capsule`, `cylinder`, `mesh`, `points`, `points_file`); update `pose`,
/// `set_velocity` and a cloud's `set_points` as perception reports them. Lengths in metres,
/// velocities in m/s and rad/s.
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

/// An (N, 3) float64 C-contiguous array viewed from `obj` (a copy only when it is not one).
fn rows<'py>(obj: &Bound<'py, PyAny>) -> PyResult<PyReadonlyArray2<'py, f64>> {
    if let Ok(a) = obj.cast::<PyArray2<f64>>()
        && let Ok(r) = a.try_readonly()
        && r.is_c_contiguous()
    {
        return Ok(r);
    }
    let np = obj.py().import("numpy")?;
    let arr = np
        .call_method1("ascontiguousarray", (obj, "float64"))
        .map_err(|e| invalid(format!("points: not an array of numbers ({e})")))?;
    let arr = arr
        .cast_into::<PyArray2<f64>>()
        .map_err(|_| invalid("points: expected an (N, 3) array of numbers"))?;
    arr.try_readonly().map_err(|e| invalid(format!("points: {e}")))
}

/// The rows of an (N, 3) array as `[x, y, z]`, in place.
fn xyz<'a>(array: &'a PyReadonlyArray2<'_, f64>) -> PyResult<&'a [[f64; 3]]> {
    let shape = array.shape();
    if shape[1] != 3 {
        return Err(invalid(format!(
            "points: expected an (N, 3) array, got shape {shape:?}"
        )));
    }
    let flat = array.as_slice().map_err(|e| invalid(format!("points: {e}")))?;
    Ok(flat.as_chunks::<3>().0)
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

    /// A point cloud: `points` an (N, 3) float64 array in the pose's frame (read in place
    /// when C-contiguous, no copy through Python lists), each point inflated by `radius`,
    /// with room for `capacity` points (default N) that `set_points` can replace without
    /// allocating.
    #[staticmethod]
    #[pyo3(signature = (name, points, radius, capacity=None, pose=None))]
    fn points(
        name: String,
        points: &Bound<'_, PyAny>,
        radius: f64,
        capacity: Option<usize>,
        pose: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let radius = length(radius, "radius")?;
        let p = match pose {
            Some(p) => self::pose(p, "pose")?,
            None => assur::spatial::screw::Pose::identity(),
        };
        let array = rows(points)?;
        let xyz = xyz(&array)?;
        world::Obstacle::points_with_capacity(name, xyz, radius, capacity.unwrap_or(xyz.len()), p)
            .map(Obstacle::wrap)
            .map_err(|e| error(&e))
    }

    /// A point cloud read from `path`: PLY (ASCII or binary; the vertices' x, y, z) or
    /// `x y z` text (.xyz, .txt, .pts, .asc), each point inflated by `radius`.
    #[staticmethod]
    #[pyo3(signature = (name, path, radius, pose=None))]
    fn points_file(
        name: String,
        path: PathBuf,
        radius: f64,
        pose: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let radius = length(radius, "radius")?;
        let kind = Geometry::Points {
            path: Some(path),
            radius,
        };
        Obstacle::build(name, kind, pose)
    }

    /// Replaces a point cloud's points ((N, 3) float64, the pose's frame) and rebuilds its
    /// index, allocating nothing within the capacity; refused by name beyond it, for an empty
    /// or non-finite cloud, and for an obstacle that is not a cloud.
    fn set_points(&mut self, points: &Bound<'_, PyAny>) -> PyResult<()> {
        let array = rows(points)?;
        self.inner.set_points(xyz(&array)?).map_err(|e| error(&e))
    }

    /// A point cloud's points as an (N, 3) array (a copy, in the index's order); `None` for
    /// other shapes.
    #[getter]
    fn cloud_points<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyArray2<f64>>>> {
        self.inner
            .cloud()
            .map(|c| {
                let flat: Vec<f64> = c.points().iter().flat_map(|p| [p.x, p.y, p.z]).collect();
                numpy::PyArray1::from_vec(py, flat).reshape([c.len(), 3])
            })
            .transpose()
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
