"""assur: screw-theory redundancy resolution with Assur virtual chains.

The controller of the `assur` crate in a Python loop: one call per control tick from the
measured posture, the task target and the obstacles to joint rates, with the singularity
monitor (det and sigma_min of the extended Jacobian K N_sa) and what the tick measured.

    robot = assur.Robot("urdf/p6r.urdf")
    ctl = assur.Controller(robot, params={"avoidance": {"safety_distance": 0.05}})
    ctl.start(q)
    cmd = ctl.step(t, q, target_pose, target_twist, [assur.Obstacle.sphere("ball", 0.08, pose=T)])
    q = q + dt * cmd.qdot

Units: metres, radians, seconds; poses are 4x4 homogeneous matrices in the robot's base
frame; twists are [v; w] (linear, then angular). Every error is an `assur.Error`
(a ValueError) with the message the `assur` command line prints.
"""

from ._assur import (  # noqa: F401
    Command,
    Controller,
    Error,
    Obstacle,
    Robot,
    Scene,
    Trajectory,
    __version__,
    load_scene,
    run_scene,
    simulate,
    srdf_disabled_pairs,
    sweep,
    time_rust_ticks,
)

__all__ = [
    "Command",
    "Controller",
    "Error",
    "Obstacle",
    "Robot",
    "Scene",
    "Trajectory",
    "load_scene",
    "run_scene",
    "simulate",
    "srdf_disabled_pairs",
    "sweep",
    "time_rust_ticks",
]
