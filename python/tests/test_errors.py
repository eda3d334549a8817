"""Bad input: each an `assur.Error` (a ValueError) naming what is wrong; a panic inside
Rust surfaces as an exception, and the interpreter goes on."""

from __future__ import annotations

import numpy as np
import pytest

import assur
from conftest import ROOT

P6R = str(ROOT / "urdf" / "p6r.urdf")
Q = np.array([0.0, 0.3, 1.2, -0.9, 0.4, 0.8, 0.0])


@pytest.fixture()
def robot():
    return assur.Robot(P6R)


@pytest.fixture()
def ctl(robot):
    return assur.Controller(robot)


def test_the_error_is_a_value_error():
    assert issubclass(assur.Error, ValueError)


def test_a_wrong_posture_length_is_named(ctl, robot):
    with pytest.raises(assur.Error, match=r"q has 5 values but the chain has 7 moving joints"):
        ctl.step(0.0, Q[:5], robot.forward(Q))
    with pytest.raises(assur.Error, match=r"q has 8 values"):
        robot.forward(np.zeros(8))


def test_nan_in_the_posture_is_named_with_its_joint(ctl, robot):
    q = Q.copy()
    q[3] = np.nan
    with pytest.raises(assur.Error, match=r"j4") as e:
        ctl.step(0.0, q, robot.forward(Q))
    assert "NaN" in str(e.value) or "finite" in str(e.value)


def test_bad_targets_and_times_are_named(ctl, robot):
    T = robot.forward(Q)
    with pytest.raises(assur.Error, match=r"target_pose has shape \(3, 3\)"):
        ctl.step(0.0, Q, T[:3, :3])
    bent = T.copy()
    bent[0, 0] += 0.1
    with pytest.raises(assur.Error, match=r"target_pose: the upper-left 3x3 block is not a rotation"):
        ctl.step(0.0, Q, bent)
    with pytest.raises(assur.Error, match=r"target_twist has 3 values, expected 6"):
        ctl.step(0.0, Q, T, [0.0, 0.0, 0.0])
    with pytest.raises(assur.Error, match=r"target_twist\[2\] is inf"):
        ctl.step(0.0, Q, T, [0, 0, np.inf, 0, 0, 0])
    with pytest.raises(assur.Error, match=r"t is NaN"):
        ctl.step(float("nan"), Q, T)
    with pytest.raises(assur.Error, match=r"obstacles\[1\]: expected an assur.Obstacle, got a str"):
        ctl.step(0.0, Q, T, None, [assur.Obstacle.plane("floor"), "ball"])
    with pytest.raises(assur.Error, match=r"out has 6 values, expected 7"):
        ctl.step_into(0.0, Q, T, None, [], np.zeros(6))


def test_an_unknown_link_or_joint_is_named(robot):
    with pytest.raises(assur.Error, match=r"link4x"):
        robot.link_pose(Q, "link4x")
    with pytest.raises(assur.Error, match=r"jx"):
        assur.sweep(P6R, Q, plane_angles=(1.57, 0.1), joints=("j3", "jx"), grid=(4, 4))
    with pytest.raises(assur.Error, match=r"nope"):
        assur.Robot(P6R, tip="nope")


def test_bad_params_are_named_by_their_scene_key(robot):
    with pytest.raises(assur.Error, match=r"avoidance: unknown field `safety_distanse`"):
        assur.Controller(robot, params={"avoidance": {"safety_distanse": 0.05}})
    with pytest.raises(assur.Error, match=r"^avoidance.safety_distance: "):
        assur.Controller(robot, params={"avoidance": {"safety_distance": -0.05}})
    with pytest.raises(assur.Error, match=r"^task.gain: "):
        assur.Controller(robot, params={"task": {"gain": -1.0}})
    with pytest.raises(assur.Error, match=r"^sim: not a section"):
        assur.Controller(robot, params={"sim": {"dt": 0.01}})
    with pytest.raises(assur.Error, match=r"^solver.integrator: "):
        assur.Controller(robot, params={"solver": {"integrator": "euler"}})
    with pytest.raises(assur.Error, match=r"avoidance.influence_distance: None is not a value"):
        assur.Controller(robot, params={"avoidance": {"influence_distance": None}})
    with pytest.raises(assur.Error, match=r"avoidance.safety_distance: NaN is not a finite number"):
        assur.Controller(robot, params={"avoidance": {"safety_distance": float("nan")}})


def test_the_params_messages_are_the_scene_files(robot, tmp_path):
    """The same bad value in a scene file and in a params dict: the same key and reason."""
    text = (ROOT / "scenes" / "p6r_plane.toml").read_text()
    assert "[avoidance]" in text
    bad = text.replace("[avoidance]", "[avoidance]\ntrack_gain = -2.0", 1)
    scene = tmp_path / "bad.toml"
    scene.write_text(bad.replace('"../urdf/', f'"{ROOT}/urdf/'))
    with pytest.raises(assur.Error) as from_file:
        assur.load_scene(str(scene))
    with pytest.raises(assur.Error) as from_dict:
        assur.Controller(robot, params={"avoidance": {"track_gain": -2.0}})
    assert str(from_file.value) == f"{scene}: {from_dict.value}"


def test_a_missing_urdf_or_scene_is_named(tmp_path):
    with pytest.raises(assur.Error, match=r"nowhere\.urdf"):
        assur.Robot(str(tmp_path / "nowhere.urdf"))
    with pytest.raises(assur.Error, match=r"nowhere\.toml: cannot read the scene file"):
        assur.run_scene(str(tmp_path / "nowhere.toml"))
    with pytest.raises(assur.Error, match=r"method `fastest` is not one of"):
        assur.run_scene(str(ROOT / "scenes" / "p6r_plane.toml"), method="fastest")


def test_bad_obstacles_are_named():
    with pytest.raises(assur.Error, match=r"obstacle `ball`: radius must be positive"):
        assur.Obstacle.sphere("ball", -0.1)
    with pytest.raises(assur.Error, match=r"size has 2 values, expected 3"):
        assur.Obstacle.box("crate", (0.1, 0.2))
    with pytest.raises(assur.Error, match=r"radius is NaN"):
        assur.Obstacle.capsule("c", float("nan"), 0.1)
    with pytest.raises(assur.Error, match=r"missing\.stl"):
        assur.Obstacle.mesh("m", "/nonexistent/missing.stl")
    ball = assur.Obstacle.sphere("ball", 0.1)
    with pytest.raises(assur.Error, match=r"pose: the bottom row"):
        ball.pose = np.ones((4, 4))
    with pytest.raises(assur.Error, match=r"linear\[1\] is NaN"):
        ball.set_velocity([0.0, float("nan"), 0.0])


def test_a_rust_panic_is_an_exception_and_the_interpreter_goes_on(ctl, robot):
    with pytest.raises(assur.Error, match=r"internal error \(a bug in assur.*panicked: forced"):
        assur._assur._panic_for_tests("forced")
    # The process is alive and the package works.
    assert ctl.step(0.0, Q, robot.forward(Q)).qdot.shape == (7,)


@pytest.mark.parametrize("case", ["missing", "bad_value"])
def test_the_message_is_the_one_the_command_line_prints(case, tmp_path):
    import subprocess

    from conftest import assur_binary

    if case == "missing":
        path = tmp_path / "nowhere.toml"
    else:
        path = tmp_path / "bad.toml"
        text = (ROOT / "scenes" / "p6r_plane.toml").read_text().replace('"../urdf/', f'"{ROOT}/urdf/')
        path.write_text(text.replace("[sim]\n", "[sim]\nposition_tolerance = -1.0\n", 1))
    cli = subprocess.run([assur_binary(), "run", str(path), "--quiet"], capture_output=True, text=True)
    assert cli.returncode == 2
    with pytest.raises(assur.Error) as e:
        assur.run_scene(str(path))
    assert cli.stderr.strip() == f"error: {e.value}"
