"""assur and mink side by side: the same Panda, the same held hand pose, the same moving ball.

Both back-ends are called through one signature, `rates(t, q) -> qdot`, in the same kinematic
loop (q += dt * qdot, at the same dt), and judged by the same referee: MuJoCo's
`mj_geomDistance` between the ball and the Panda's collision meshes, and the hand's distance
to its target. The situation is `mujoco_loop.py`'s: a 5 cm ball comes at the elbow at
0.1 m/s while the hand holds still.

    python examples/python/side_by_side.py

Needs `pip install ./python mujoco mink example-robot-data`. mink is set up as its
documentation does it: a frame task on the hand, a light posture task, configuration and
velocity limits, and its collision-avoidance limit between the ball and every link at the
same safety and influence distances as assur's.
"""

from __future__ import annotations

import os
import sys
import time

import mujoco
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import mujoco_loop as cell  # noqa: E402  (the shared situation: robot, ball, model)

import assur  # noqa: E402

DT = 0.002
DURATION = 6.0


class Assur:
    """assur's controller behind `rates(t, q)`."""

    name = "assur"

    def __init__(self, robot, hold, ball):
        urdf, share = cell.panda_files()
        srdf = os.path.join(share, "example-robot-data/robots/panda_description/srdf/panda.srdf")
        params = {"avoidance": dict(cell.PARAMS["avoidance"], disabled_pairs=assur.srdf_disabled_pairs(srdf))}
        self.controller = assur.Controller(robot, params=params)
        self.controller.start(cell.Q_READY)
        self.hold, self.ball = hold, ball

    def rates(self, t, q):
        centre, velocity = cell.ball_at(t)
        pose = np.eye(4)
        pose[:3, 3] = centre
        self.ball.pose = pose
        self.ball.set_velocity(velocity)
        return self.controller.step(t, q, self.hold, None, [self.ball]).qdot


class Mink:
    """mink's differential IK behind `rates(t, q)` (arm joints only; the fingers held)."""

    name = "mink"

    def __init__(self, model, hold, arm):
        import mink

        self.mink, self.model, self.arm = mink, model, arm
        self.configuration = mink.Configuration(model)
        self.task = mink.FrameTask("hand", "site", position_cost=1.0, orientation_cost=1.0)
        self.task.set_target(mink.SE3.from_matrix(hold))
        self.posture = mink.PostureTask(model, cost=1e-3)
        link_geoms = [g for g in range(model.ngeom)
                      if model.geom_bodyid[g] != 0 and g != model.geom("ball").id]
        a = cell.PARAMS["avoidance"]
        self.limits = [
            mink.ConfigurationLimit(model),
            mink.VelocityLimit(model, {model.joint(i).name: 2.0 for i in range(model.njnt)}),
            mink.CollisionAvoidanceLimit(
                model, [(link_geoms, ["ball"])],
                minimum_distance_from_collisions=a["safety_distance"],
                collision_detection_distance=a["influence_distance"],
            ),
        ]
        self.full = self.configuration.q.copy()
        self.full[arm] = cell.Q_READY
        self.configuration.update(self.full)
        self.posture.set_target_from_configuration(self.configuration)

    def rates(self, t, q):
        centre, _ = cell.ball_at(t)
        self.configuration.data.mocap_pos[0] = centre
        self.full[self.arm] = q
        self.configuration.update(self.full)
        v = self.mink.solve_ik(self.configuration, [self.task, self.posture], DT, "daqp",
                               damping=1e-3, limits=self.limits)
        return v[self.arm]


def run(backend_name: str, duration: float = DURATION) -> dict:
    """One back-end through the loop; the referee's figures and the mean call time."""
    urdf, share = cell.panda_files()
    robot = assur.Robot(urdf, tip="panda_hand", package_paths=[share])
    model = cell.mujoco_model(urdf, share, hand_site=robot)
    data = mujoco.MjData(model)
    arm = [model.joint(name).qposadr[0] for name in robot.joint_names]
    hold = robot.forward(cell.Q_READY)
    if backend_name == "assur":
        backend = Assur(robot, hold, assur.Obstacle.sphere("ball", cell.BALL_RADIUS))
    else:
        backend = Mink(model, hold, arm)
    ball = model.geom("ball").id
    links = [g for g in range(model.ngeom) if model.geom_bodyid[g] != 0 and g != ball]
    fromto = np.zeros(6)
    lower, upper = robot.limits
    q = cell.Q_READY.copy()
    out = {"back-end": backend_name, "min_clearance": np.inf, "max_position_error": 0.0,
           "max_orientation_error": 0.0}
    spent = 0.0
    steps = round(duration / DT)
    for k in range(steps + 1):
        t = k * DT
        data.qpos[arm] = q
        data.mocap_pos[0] = cell.ball_at(t)[0]
        mujoco.mj_forward(model, data)
        out["min_clearance"] = min(out["min_clearance"],
                                   min(mujoco.mj_geomDistance(model, data, ball, g, 1.0, fromto) for g in links))
        tip = robot.forward(q)
        out["max_position_error"] = max(out["max_position_error"], float(np.linalg.norm(tip[:3, 3] - hold[:3, 3])))
        r = hold[:3, :3].T @ tip[:3, :3]
        out["max_orientation_error"] = max(out["max_orientation_error"],
                                           float(np.arccos(np.clip((np.trace(r) - 1) / 2, -1, 1))))
        started = time.perf_counter()
        qdot = backend.rates(t, q)
        spent += time.perf_counter() - started
        q = np.clip(q + DT * qdot, lower, upper)
    out["step_time"] = spent / (steps + 1)
    return out


def main() -> None:
    rows = [run("assur"), run("mink")]
    print(f"Panda holds its hand; a {cell.BALL_RADIUS * 100:.0f} cm ball comes at the elbow at 0.1 m/s "
          f"(safety distance {cell.SAFETY_DISTANCE} m), {DURATION} s at dt = {DT} s")
    print(f"{'back-end':10} {'min clearance':>14} {'hand error':>11} {'orientation':>12} {'step time':>10}")
    for r in rows:
        print(f"{r['back-end']:10} {r['min_clearance']:12.4f} m {r['max_position_error']:9.2e} m "
              f"{r['max_orientation_error']:8.2e} rad {r['step_time'] * 1e6:7.1f} us")


if __name__ == "__main__":
    main()
