"""The Python API: the robot, obstacles, the controller and its command, the sweep."""

from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest

import assur
from conftest import ROOT, assur_binary

P6R = str(ROOT / "urdf" / "p6r.urdf")
HAND_STL = ROOT / "urdf/example-robot-data/robots/panda_description/meshes/collision/hand.stl"
Q = np.array([0.0, 0.3, 1.2, -0.9, 0.4, 0.8, 0.0])


def test_forward_kinematics_is_the_command_lines():
    robot = assur.Robot(P6R)
    assert robot.dof == 7
    assert robot.joint_names == ["j1", "j2", "j3", "j4", "j5", "j6", "j7"]
    assert robot.link_names[0] == "base_link" and "link3" in robot.link_names
    cli = subprocess.run([assur_binary(), "fk", P6R, "--q", ",".join(map(str, Q)), "--json"],
                         capture_output=True, text=True, check=True)
    out = json.loads(cli.stdout)
    tip = robot.forward(Q)
    assert tip.shape == (4, 4)
    np.testing.assert_allclose(tip[:3, 3], out["pose"]["translation"], atol=1e-12)
    np.testing.assert_allclose(tip[:3, :3], out["pose"]["rotation"], atol=1e-12)
    link3 = robot.link_pose(Q, "link3")
    assert np.allclose(link3[3], [0, 0, 0, 1])
    assert not np.allclose(link3, tip)


def test_the_jacobian_predicts_the_tip_motion():
    robot = assur.Robot(P6R)
    j = robot.jacobian(Q)
    assert j.shape == (6, 7)
    qdot = np.linspace(-0.3, 0.4, 7)
    h = 1e-7
    dp = (robot.forward(Q + h * qdot)[:3, 3] - robot.forward(Q - h * qdot)[:3, 3]) / (2 * h)
    np.testing.assert_allclose(j[:3] @ qdot, dp, atol=1e-7)


def ball_on_the_elbow(robot, radius=0.08):
    elbow = robot.link_pose(Q, "link3")
    pose = np.eye(4)
    pose[:3, 3] = elbow[:3, 3] + np.array([0.0, 0.0, 0.2])
    return assur.Obstacle.sphere("ball", radius, pose=pose)


def test_a_step_reports_rates_status_and_pairs():
    robot = assur.Robot(P6R)
    ctl = assur.Controller(robot, params={"avoidance": {"safety_distance": 0.05, "influence_distance": 0.15}})
    ctl.start(Q)
    ball = ball_on_the_elbow(robot)
    ball.set_velocity([0.0, 0.0, -0.2], [0.0, 0.0, 0.0])
    cmd = ctl.step(0.0, Q, robot.forward(Q), None, [ball])
    assert cmd.qdot.shape == (7,) and cmd.qdot.dtype == np.float64
    assert np.all(np.isfinite(cmd.qdot))
    assert cmd.status in ("regular", "damped", "singular")
    assert cmd.regime in ("tracking", "avoiding", "task_relaxed", "damped", "collision")
    assert abs(cmd.det) > 0 and cmd.sigma_min > 0
    pairs = cmd.pairs
    assert pairs and {p["obstacle"] for p in pairs} == {"ball"}
    nearest = min(pairs, key=lambda p: p["distance"])
    assert nearest["distance"] == pytest.approx(cmd.clearance, abs=1e-12)
    # The witness points and the normal agree with the distance.
    gap = nearest["link_point"] - nearest["obstacle_point"]
    assert np.linalg.norm(gap) == pytest.approx(abs(nearest["distance"]), abs=1e-9)
    assert np.linalg.norm(nearest["normal"]) == pytest.approx(1.0, abs=1e-12)
    # Within reach (twice the influence distance) exact; beyond, a lower bound.
    assert all(p["exact"] for p in pairs if p["distance"] < 0.3), pairs
    assert all(p["distance"] > 0.3 for p in pairs if not p["exact"]), pairs
    assert nearest["exact"]
    # The hand holds still: the rates leave the tip where it is.
    assert np.linalg.norm(robot.jacobian(Q) @ cmd.qdot) < 1e-9


def test_step_into_writes_the_same_rates_as_step():
    robot = assur.Robot(P6R)
    a, b = assur.Controller(robot), assur.Controller(robot)
    ball = ball_on_the_elbow(robot)
    target = robot.forward(Q)
    target[:3, 3] += [0.01, 0.0, -0.01]
    out = np.zeros(7)
    regime = b.step_into(0.0, Q, target, np.zeros(6), [ball], out)
    cmd = a.step(0.0, Q, target, np.zeros(6), [ball])
    np.testing.assert_array_equal(out, cmd.qdot)
    assert regime == cmd.regime == b.last_regime
    assert b.last_status == cmd.status and b.last_det == cmd.det


def test_obstacles_take_live_poses_and_velocities():
    robot = assur.Robot(P6R)
    ctl = assur.Controller(robot)
    ball = ball_on_the_elbow(robot)
    hold = robot.forward(Q)
    far = ctl.step(0.0, Q, hold, None, [ball]).clearance
    pose = ball.pose
    pose[2, 3] -= 0.05
    ball.pose = pose
    near = ctl.step(0.0, Q, hold, None, [ball]).clearance
    assert near == pytest.approx(far - 0.05, abs=0.02) and near < far
    ball.set_velocity([0.1, -0.2, 0.3], [0.0, 0.0, 1.0])
    v, w = ball.velocity
    np.testing.assert_allclose(v, [0.1, -0.2, 0.3], atol=1e-15)
    np.testing.assert_allclose(w, [0.0, 0.0, 1.0])
    for make in [lambda: assur.Obstacle.box("b", (0.1, 0.2, 0.3)),
                 lambda: assur.Obstacle.plane("p"),
                 lambda: assur.Obstacle.capsule("c", 0.05, 0.2),
                 lambda: assur.Obstacle.cylinder("y", 0.05, 0.2),
                 lambda: assur.Obstacle.mesh("m", str(HAND_STL), scale=(2, 2, 2))]:
        o = make()
        assert ctl.step(0.0, Q, hold, None, [o]).qdot.shape == (7,)
        assert o.shape["type"] in ("box", "plane", "capsule", "cylinder", "mesh")


def test_params_are_read_like_a_scene_file():
    robot = assur.Robot(P6R)
    ctl = assur.Controller(robot, params={"task": {"mask": "position", "gain": 5},
                                          "solver": {"method": "pseudoinverse"},
                                          "avoidance": {"safety_distance": 0.05}})
    p = ctl.params
    assert p["gain"] == 5 and p["method"] == "pseudoinverse"
    assert p["avoidance"]["safety_distance"] == 0.05
    assert ctl.redundancy == 4
    assert assur.Controller(robot).redundancy == 1


def test_the_sweep_is_the_command_lines(tmp_path):
    m = assur.sweep(P6R, Q, plane_angles=(1.5708, 0.15), joints=("j3", "j4"), grid=(16, 12))
    assert m["det"].shape == (16, 12) and m["sigma_min"].shape == (16, 12)
    assert m["a"].shape == (16,) and m["b"].shape == (12,)
    csv = tmp_path / "map.csv"
    subprocess.run([assur_binary(), "sweep", P6R, "--q", ",".join(map(str, Q)),
                    "--plane-angles", "1.5708,0.15", "--joints", "j3,j4", "--grid", "16x12",
                    "--csv", str(csv)], check=True, capture_output=True)
    rows = [line.split(",") for line in csv.read_text().splitlines() if line]
    column = rows[0].index("det")
    det = np.array([float(r[column]) for r in rows[1:]]).reshape(16, 12)
    np.testing.assert_allclose(m["det"], det, rtol=1e-12, atol=1e-15)


def test_every_public_name_is_documented():
    for name in assur.__all__:
        obj = getattr(assur, name)
        assert obj.__doc__ and len(obj.__doc__.strip()) > 20, name
    doc = assur.Controller.step.__doc__
    for word in ["target_pose", "target_twist", "obstacles", "m/s", "rad", "4x4", "Raises"]:
        assert word in doc, word
    for cls in [assur.Robot, assur.Obstacle, assur.Controller, assur.Command, assur.Scene]:
        for attr in dir(cls):
            if not attr.startswith("_"):
                assert getattr(cls, attr).__doc__, f"{cls.__name__}.{attr}"
