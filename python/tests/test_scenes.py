"""`assur.run_scene` against `assur run --json -`, and the Python loop against `sim::run`."""

from __future__ import annotations

import json
import math
import subprocess

import numpy as np
import pytest

import assur
from conftest import ROOT, SCENES, assur_binary

#: Wall-clock fields: the only values that differ between two runs of a scene.
WALL_CLOCK = {"wall_time"}


def same(a, b, path="summary"):
    """Every number equal to 1e-12 (relative to its size), every string and key equal."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and set(a) == set(b), f"{path}: keys {sorted(a)} vs {sorted(b)}"
        for k in a:
            if k not in WALL_CLOCK:
                same(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), f"{path}: lengths differ"
        for i, (x, y) in enumerate(zip(a, b)):
            same(x, y, f"{path}[{i}]")
    elif isinstance(a, bool) or a is None or isinstance(a, str):
        assert a == b, f"{path}: {a!r} vs {b!r}"
    else:
        assert isinstance(b, (int, float)) and not isinstance(b, bool), f"{path}: {a!r} vs {b!r}"
        assert math.isclose(a, b, rel_tol=1e-12, abs_tol=1e-12), f"{path}: {a!r} vs {b!r}"


def test_there_are_scenes_to_compare():
    assert len(SCENES) >= 20


@pytest.mark.parametrize("scene", SCENES, ids=[s.stem for s in SCENES])
def test_run_scene_equals_the_command_line_json(scene):
    cli = subprocess.run([assur_binary(), "run", str(scene), "--json", "-", "--quiet"],
                         capture_output=True, text=True, cwd=ROOT)
    assert cli.returncode in (0, 1), cli.stderr
    expected = json.loads(cli.stdout)
    got = assur.run_scene(str(scene))
    same(got, expected)
    assert got["scene"] == scene.stem or got["scene"] == expected["scene"]


def test_the_method_override_is_the_command_lines():
    scene = ROOT / "scenes" / "p6r_plane.toml"
    cli = subprocess.run([assur_binary(), "run", str(scene), "--json", "-", "--quiet",
                          "--method", "pseudoinverse"], capture_output=True, text=True, cwd=ROOT)
    got = assur.run_scene(str(scene), method="pseudoinverse")
    same(got, json.loads(cli.stdout))
    assert got["method"] == "pseudoinverse"
    # The baseline crosses the plane the default keeps clear of: the override took effect.
    assert got["min_clearance"] < assur.run_scene(str(scene))["min_clearance"] - 0.01


def python_loop(path, integrator_check=True):
    """The seed scene stepped from Python with explicit Euler at the scene's dt, as
    `sim::run` steps it: obstacles moved by their script, the target sampled, the posture
    clamped to the joint limits."""
    scene = assur.load_scene(str(path))
    controller = scene.controller()
    obstacles = scene.obstacles
    lower, upper = scene.robot.limits
    q = scene.q0
    ts, qs = [], []
    for k in range(scene.steps + 1):
        t = k * scene.dt
        scene.update_obstacles(obstacles, t)
        pose, twist = scene.trajectory.sample(t)
        command = controller.step(t, q, pose, twist, obstacles)
        ts.append(t)
        qs.append(q.copy())
        if k < scene.steps:
            q = np.clip(q + scene.dt * command.qdot, lower, upper)
    return np.array(ts), np.array(qs)


@pytest.mark.parametrize("name", ["p6r_plane", "p6r_falling_ball"])
def test_a_python_loop_of_step_is_the_rust_run_with_euler(name):
    path = ROOT / "scenes" / f"{name}.toml"
    rust = assur.simulate(str(path), integrator="euler")
    t, q = python_loop(path)
    assert rust["q"].shape == q.shape
    np.testing.assert_array_equal(rust["t"], t)
    assert np.max(np.abs(rust["q"] - q)) <= 1e-12
    # The run moved: the comparison is of a trajectory, not of a posture held.
    assert np.max(np.abs(q[-1] - q[0])) > 0.05


def test_the_scene_object_describes_the_file():
    scene = assur.load_scene(str(ROOT / "scenes" / "p6r_plane.toml"))
    assert scene.name == "p6r_plane"
    assert scene.robot.dof == 7 and scene.q0.shape == (7,)
    assert [o.name for o in scene.obstacles] == ["plane"]
    assert scene.integrator == "rk4" and scene.method == "annihilator"
    pose, twist = scene.trajectory.sample(0.0)
    np.testing.assert_allclose(pose, scene.robot.forward(scene.q0), atol=1e-12)
    assert twist.shape == (6,)
    assert scene.params["avoidance"]["safety_distance"] > 0


def test_simulate_gives_the_witness_of_a_violation_kept_in_time(tmp_path):
    """The witness is the one `assur run --witness` writes, number for number; it starts at
    the scene's posture and ends at the violation's instant; a run without one has none."""
    name = "p6r_two_obstacles_one_dof.toml"
    rec = assur.simulate(str(ROOT / "scenes" / name))
    a = rec["summary"]["avoidability"]
    assert a["kept_in_time"] is True
    w = rec["witness"]
    assert w["q"].shape == (len(w["t"]), 7) and len(w["t"]) > 100
    assert w["t"][0] == 0.0 and w["t"][-1] == a["t"]
    np.testing.assert_array_equal(w["q"][0], rec["q"][0])
    csv = tmp_path / "witness.csv"
    subprocess.run([assur_binary(), "run", str(ROOT / "scenes" / name), "--quiet", "--witness", str(csv)], check=True)
    rows = np.loadtxt(csv, delimiter=",", skiprows=1)
    np.testing.assert_array_equal(rows[:, 0], w["t"])
    np.testing.assert_array_equal(rows[:, 1:], w["q"])
    none = assur.simulate(str(ROOT / "scenes" / "p6r_plane.toml"))["witness"]
    assert none["t"].shape == (0,) and none["q"].shape == (0, 7)
