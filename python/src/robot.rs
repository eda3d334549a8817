//! `assur.Robot`: a kinematic chain loaded from URDF with its collision shapes.

use std::collections::BTreeMap;
use std::path::PathBuf;

use assur::io::urdf::{self, LoadOptions};
use assur::kinematics::{JointKind, Kinematics};
use assur::world::{MeshMode, RobotGeometry};
use numpy::{PyArray1, PyArray2};
use pyo3::prelude::*;

use crate::convert::{error, guarded, invalid, pose_array, with_floats};

/// A robot arm: the chain from `base` to `tip` of a URDF, with its collision shapes.
///
/// Args:
///     urdf: path of the URDF file.
///     tip: the chain's tip link (default: the single leaf below the base).
///     base: the chain's base link (default: the root of the tree).
///     package_paths: folders searched for `package://NAME/...` mesh URIs.
///     held: values (rad or m) of joints off the chain, e.g. a gripper's fingers
///         (default: 0, or the limit nearest 0).
///     mesh_mode: "convex_hull" (default) or "tri_mesh": how collision meshes become shapes.
///
/// Raises:
///     assur.Error: a missing file, an unknown link, a joint value outside its limits...
#[pyclass(module = "assur")]
pub struct Robot {
    pub(crate) robot: assur::kinematics::Robot,
    pub(crate) geometry: RobotGeometry,
    pub(crate) k: Kinematics,
}

impl Robot {
    pub(crate) fn from_parts(robot: assur::kinematics::Robot, geometry: RobotGeometry) -> Self {
        let k = robot.workspace_with_link_poses();
        Robot { robot, geometry, k }
    }

    /// FK at `q`, checked (length, finite).
    fn update(&mut self, q: &Bound<'_, PyAny>) -> PyResult<()> {
        with_floats(q, "q", |q| {
            self.robot.update(q, &mut self.k).map_err(|e| error(&e))
        })
    }
}

fn mesh_mode(name: &str) -> PyResult<MeshMode> {
    match name {
        "convex_hull" => Ok(MeshMode::ConvexHull),
        "tri_mesh" => Ok(MeshMode::TriMesh),
        other => Err(invalid(format!(
            "mesh_mode `{other}` is not one of convex_hull, tri_mesh"
        ))),
    }
}

#[pymethods]
impl Robot {
    #[new]
    #[pyo3(signature = (urdf, tip=None, base=None, package_paths=Vec::new(), held=BTreeMap::new(), mesh_mode="convex_hull"))]
    fn new(
        urdf: PathBuf,
        tip: Option<String>,
        base: Option<String>,
        package_paths: Vec<PathBuf>,
        held: BTreeMap<String, f64>,
        mesh_mode: &str,
    ) -> PyResult<Self> {
        guarded(|| {
            let mode = self::mesh_mode(mesh_mode)?;
            let options = LoadOptions {
                base,
                tip,
                package_paths,
                held,
            };
            let robot = urdf::load(&urdf, &options).map_err(|e| error(&e))?;
            let geometry = RobotGeometry::new(&robot, mode).map_err(|e| error(&e))?;
            Ok(Robot::from_parts(robot, geometry))
        })
    }

    /// The robot's name (the URDF's).
    #[getter]
    fn name(&self) -> &str {
        &self.robot.name
    }

    /// Number of moving joints of the chain.
    #[getter]
    fn dof(&self) -> usize {
        self.robot.dof()
    }

    /// Moving joints, chain order (the order of `q`).
    #[getter]
    fn joint_names(&self) -> Vec<String> {
        self.robot.joints.iter().map(|j| j.name.clone()).collect()
    }

    /// Links, chain order (the base first; links off the chain that move with it included).
    #[getter]
    fn link_names(&self) -> Vec<String> {
        self.robot.links.iter().map(|l| l.name.clone()).collect()
    }

    /// "revolute" or "prismatic" per joint, chain order.
    #[getter]
    fn joint_kinds(&self) -> Vec<&'static str> {
        self.robot
            .joints
            .iter()
            .map(|j| match j.kind {
                JointKind::Revolute => "revolute",
                JointKind::Prismatic => "prismatic",
            })
            .collect()
    }

    /// `(lower, upper)` position limits (rad or m), each an array in chain order.
    #[getter]
    fn limits<'py>(&self, py: Python<'py>) -> (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>) {
        let lo: Vec<f64> = self.robot.joints.iter().map(|j| j.limits.lower).collect();
        let hi: Vec<f64> = self.robot.joints.iter().map(|j| j.limits.upper).collect();
        (PyArray1::from_vec(py, lo), PyArray1::from_vec(py, hi))
    }

    /// Velocity limits (rad/s or m/s), chain order.
    #[getter]
    fn velocity_limits<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.robot.joints.iter().map(|j| j.limits.velocity).collect())
    }

    /// The base link's name.
    #[getter]
    fn base_link(&self) -> &str {
        &self.robot.link(self.robot.base).name
    }

    /// The tip link's name.
    #[getter]
    fn tip_link(&self) -> &str {
        &self.robot.link(self.robot.tip).name
    }

    /// What the URDF loader noticed but accepted (one line each).
    #[getter]
    fn warnings(&self) -> Vec<String> {
        self.robot.warnings.clone()
    }

    /// The tip pose at `q` (chain order, rad or m) as a 4x4 homogeneous matrix in the base
    /// frame.
    fn forward<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        self.update(q)?;
        Ok(pose_array(py, &self.robot.tip_pose(&self.k)))
    }

    /// The pose of link `link` (a name of `link_names`) at `q`, 4x4, base frame.
    fn link_pose<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        link: &str,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let id = self.robot.link_id(link).map_err(|e| error(&e))?;
        self.update(q)?;
        Ok(pose_array(py, &self.robot.link_pose(&self.k, id)))
    }

    /// The 6 x dof geometric Jacobian of the tip at `q`: rows `[v; ω]` (the tip point's
    /// velocity, then the angular velocity, base frame), the layout of `target_twist`.
    fn jacobian<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        self.update(q)?;
        let n = self.robot.dof();
        let tip = self.robot.tip_pose(&self.k).translation.vector;
        let jp = self.robot.point_jacobian(&self.k, self.robot.tip, &tip);
        let rows: Vec<Vec<f64>> = (0..6)
            .map(|r| {
                (0..n)
                    .map(|c| {
                        if r < 3 {
                            jp[(r, c)]
                        } else {
                            self.k.screws[(r - 3, c)]
                        }
                    })
                    .collect()
            })
            .collect();
        PyArray2::from_vec2(py, &rows).map_err(|e| invalid(e.to_string()))
    }

    fn __repr__(&self) -> String {
        format!(
            "assur.Robot(name={:?}, dof={}, base={:?}, tip={:?})",
            self.robot.name,
            self.robot.dof(),
            self.base_link(),
            self.tip_link()
        )
    }
}
