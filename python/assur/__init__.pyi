"""Type stubs of the assur package (the `assur._assur` extension). Units: metres, radians,
seconds; poses are 4x4 homogeneous matrices in the robot's base frame; twists [v; w]."""

from __future__ import annotations

from os import PathLike
from typing import Any, Mapping, Sequence, Union

import numpy as np
import numpy.typing as npt

__version__: str

Path = Union[str, PathLike[str]]
Array = npt.ArrayLike
Matrix = npt.NDArray[np.float64]
Vector = npt.NDArray[np.float64]

class Error(ValueError):
    """Bad input or a failed run, with the one-line message the `assur` command line prints."""

class Robot:
    """A robot arm: the chain from `base` to `tip` of a URDF, with its collision shapes."""

    def __init__(
        self,
        urdf: Path,
        tip: str | None = None,
        base: str | None = None,
        package_paths: Sequence[Path] = (),
        held: Mapping[str, float] = {},
        mesh_mode: str = "convex_hull",
    ) -> None: ...
    @property
    def name(self) -> str: ...
    @property
    def dof(self) -> int:
        """Number of moving joints of the chain."""
    @property
    def joint_names(self) -> list[str]:
        """Moving joints, chain order (the order of q)."""
    @property
    def link_names(self) -> list[str]: ...
    @property
    def joint_kinds(self) -> list[str]:
        """'revolute' or 'prismatic' per joint."""
    @property
    def limits(self) -> tuple[Vector, Vector]:
        """(lower, upper) position limits, chain order."""
    @property
    def velocity_limits(self) -> Vector: ...
    @property
    def base_link(self) -> str: ...
    @property
    def tip_link(self) -> str: ...
    @property
    def warnings(self) -> list[str]: ...
    def forward(self, q: Array) -> Matrix:
        """The tip pose at q (4x4, base frame)."""
    def link_pose(self, q: Array, link: str) -> Matrix:
        """The pose of `link` at q (4x4, base frame)."""
    def jacobian(self, q: Array) -> Matrix:
        """The 6 x dof tip Jacobian, rows [v; w] (the layout of target_twist)."""

class Obstacle:
    """A named shape at a pose, moving with a twist (zero by default)."""

    @staticmethod
    def sphere(name: str, radius: float, pose: Array | None = None) -> Obstacle: ...
    @staticmethod
    def box(name: str, size: Array, pose: Array | None = None) -> Obstacle:
        """Full side lengths (x, y, z), centred at the pose's origin."""
    @staticmethod
    def plane(name: str, pose: Array | None = None) -> Obstacle:
        """The half-space z <= 0 of the pose's frame (+z toward free space)."""
    @staticmethod
    def capsule(name: str, radius: float, length: float, pose: Array | None = None) -> Obstacle: ...
    @staticmethod
    def cylinder(name: str, radius: float, length: float, pose: Array | None = None) -> Obstacle: ...
    @staticmethod
    def mesh(name: str, path: Path, pose: Array | None = None, scale: Array | None = None) -> Obstacle:
        """An STL, OBJ or COLLADA mesh, as its convex hull."""
    @staticmethod
    def points(
        name: str, points: Array, radius: float, capacity: int | None = None, pose: Array | None = None
    ) -> Obstacle:
        """A point cloud: (N, 3) points in the pose's frame, each inflated by radius, room for capacity (default N)."""
    @staticmethod
    def points_file(name: str, path: Path, radius: float, pose: Array | None = None) -> Obstacle:
        """A point cloud from a PLY (ASCII or binary) or x y z text file."""
    def set_points(self, points: Array) -> None:
        """Replaces a cloud's points ((N, 3), the pose's frame): no allocation within its capacity."""
    @property
    def cloud_points(self) -> npt.NDArray[np.float64] | None:
        """A cloud's points, (N, 3), in its index's order; None for other shapes."""
    @property
    def name(self) -> str: ...
    @property
    def shape(self) -> dict[str, Any]:
        """The shape with a scene file's keys, e.g. {'type': 'sphere', 'radius': 0.1}."""
    pose: Matrix
    """The pose (4x4, base frame); set it to move the obstacle."""
    def set_velocity(self, linear: Array, angular: Array | None = None) -> None:
        """The velocity of the pose's origin (m/s) and the angular velocity (rad/s), base frame."""
    @property
    def velocity(self) -> tuple[Vector, Vector]: ...

class Command:
    """The rates and what a tick measured."""

    @property
    def qdot(self) -> Vector:
        """Joint rates, chain order (rad/s or m/s)."""
    @property
    def status(self) -> str:
        """'regular', 'damped' or 'singular'."""
    @property
    def damping(self) -> float | None: ...
    @property
    def regime(self) -> str:
        """'tracking', 'avoiding', 'task_relaxed', 'damped' or 'collision'."""
    @property
    def residual(self) -> float | None: ...
    @property
    def det(self) -> float:
        """det(K N_sa)."""
    @property
    def sigma_min(self) -> float: ...
    @property
    def clearance(self) -> float | None:
        """The smallest signed link distance measured (m)."""
    @property
    def position_error(self) -> float: ...
    @property
    def orientation_error(self) -> float: ...
    @property
    def chains(self) -> int: ...
    @property
    def escaping(self) -> bool: ...
    @property
    def pairs(self) -> list[dict[str, Any]]:
        """(link, obstacle) pairs within the report distance: link, obstacle, distance,
        link_point, obstacle_point, normal, exact (False beyond reach, twice the
        influence distance: distance is then a lower bound)."""

class Controller:
    """One call per control tick: posture, target and obstacles to joint rates."""

    def __init__(self, robot: Robot, params: Mapping[str, Any] | None = None) -> None:
        """params: a scene file's [task] (mask, gain), [avoidance] and [solver] keys."""
    def start(self, q: Array) -> None: ...
    def set_rest(self, q: Array) -> None: ...
    def step(
        self,
        t: float,
        q: Array,
        target_pose: Array,
        target_twist: Array | None = None,
        obstacles: Sequence[Obstacle] | None = None,
    ) -> Command: ...
    def step_into(
        self,
        t: float,
        q: Array,
        target_pose: Array,
        target_twist: Array | None,
        obstacles: Sequence[Obstacle] | None,
        out: npt.NDArray[np.float64],
    ) -> str:
        """step, writing q-dot into `out`; returns the regime."""
    def stage(self, t: float, q: Array, target_pose: Array, target_twist: Array | None = None) -> Vector: ...
    @property
    def last_status(self) -> str: ...
    @property
    def last_regime(self) -> str: ...
    @property
    def last_det(self) -> float: ...
    @property
    def last_sigma_min(self) -> float: ...
    @property
    def last_clearance(self) -> float | None: ...
    @property
    def redundancy(self) -> int: ...
    @property
    def params(self) -> dict[str, Any]: ...
    @property
    def self_collision_pairs(self) -> list[tuple[str, str]]: ...
    def reserve_obstacles(self, count: int) -> None: ...

class Trajectory:
    def sample(self, t: float) -> tuple[Matrix, Vector]:
        """(pose 4x4, twist [v; w]) at time t."""
    @property
    def duration(self) -> float: ...

class Scene:
    @property
    def name(self) -> str: ...
    @property
    def description(self) -> str: ...
    @property
    def dt(self) -> float: ...
    @property
    def duration(self) -> float: ...
    @property
    def steps(self) -> int: ...
    @property
    def integrator(self) -> str: ...
    @property
    def method(self) -> str: ...
    @property
    def robot(self) -> Robot: ...
    @property
    def q0(self) -> Vector: ...
    @property
    def obstacles(self) -> list[Obstacle]: ...
    def obstacles_at(self, t: float) -> list[Obstacle]: ...
    def update_obstacles(self, obstacles: list[Obstacle], t: float) -> None: ...
    @property
    def trajectory(self) -> Trajectory: ...
    @property
    def params(self) -> dict[str, Any]: ...
    def controller(self) -> Controller: ...
    def run(self) -> dict[str, Any]: ...

def run_scene(path: Path, method: str | None = None) -> dict[str, Any]:
    """The summary `assur run PATH --json -` prints."""

def simulate(path: Path, method: str | None = None, integrator: str | None = None) -> dict[str, Any]:
    """Every step: t, q, qdot, regime, the summary, and the witness (a dict of t and q: the
    motion that kept task and clearance where the run's violation was kept in time, a posture
    every 0.02 s from the start; empty otherwise)."""

def load_scene(path: Path, method: str | None = None) -> Scene: ...
def sweep(
    urdf: Path,
    q: Array,
    plane_angles: tuple[float, float],
    joints: tuple[str, str],
    grid: tuple[int, int] = (256, 256),
    ranges: tuple[tuple[float, float], tuple[float, float]] | None = None,
    attach: tuple[str, tuple[float, float, float]] | None = None,
    tip: str | None = None,
    base: str | None = None,
) -> dict[str, Any]:
    """det, sigma_min (grid arrays), a, b (joint values), joints."""

def time_rust_ticks(path: Path, rounds: int = 5) -> Vector:
    """The Rust tick's mean time per round on a scene's replayed run (s)."""

def srdf_disabled_pairs(path: Path) -> list[list[str]]: ...
