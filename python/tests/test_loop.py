"""The controller in a long Python loop: flat memory, no Python object per `step_into`,
and the MuJoCo closed loop of `examples/python/mujoco_loop.py`."""

from __future__ import annotations

import importlib.util
import resource
import sys
import tracemalloc

import numpy as np
import pytest

import assur
from conftest import ROOT


def rss_kib() -> int:
    """The resident set size now (KiB), from /proc (ru_maxrss is the peak)."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss


def seed_loop_inputs():
    scene = assur.load_scene(str(ROOT / "scenes" / "p6r_plane.toml"))
    rec = assur.simulate(str(ROOT / "scenes" / "p6r_plane.toml"))
    traj = scene.trajectory
    inputs = [(t, q.copy(), *traj.sample(t)) for t, q in zip(rec["t"], rec["q"])]
    return scene, inputs


def test_a_hundred_thousand_steps_keep_resident_memory_flat():
    scene, inputs = seed_loop_inputs()
    ctl = scene.controller()
    obstacles = scene.obstacles
    n = len(inputs)
    # The seed scene's chain is active on most of these steps (the arm near its plane).
    regimes = set()

    def run(steps):
        for k in range(steps):
            t, q, pose, twist = inputs[k % n]
            cmd = ctl.step(t, q, pose, twist, obstacles)
            regimes.add(cmd.regime)

    run(10_000)  # warm-up: the allocator's pools, NumPy's caches
    before = rss_kib()
    run(100_000)
    after = rss_kib()
    assert "avoiding" in regimes
    assert after - before <= 1024, f"resident memory grew {after - before} KiB over 10^5 steps"


def traced_peak(call, repeats=1000):
    """The largest rise of the traced Python memory over one `call()`, beyond what the
    measurement itself allocates (the `get_traced_memory` tuples)."""
    tracemalloc.start()
    try:
        rise = []
        for _ in range(repeats):
            tracemalloc.reset_peak()
            base, _ = tracemalloc.get_traced_memory()
            call()
            _, peak = tracemalloc.get_traced_memory()
            rise.append(peak - base)
    finally:
        tracemalloc.stop()
    return max(rise)


def test_step_into_makes_no_python_object():
    scene, inputs = seed_loop_inputs()
    ctl = scene.controller()
    obstacles = scene.obstacles
    out = np.zeros(scene.robot.dof)
    for t, q, pose, twist in inputs[:100]:
        ctl.step_into(t, q, pose, twist, obstacles, out)
    t, q, pose, twist = inputs[500]
    floor = traced_peak(lambda: len(out))
    into = traced_peak(lambda: ctl.step_into(t, q, pose, twist, obstacles, out))
    step = traced_peak(lambda: ctl.step(t, q, pose, twist, obstacles))
    # A Python object made during the call raises the peak by its size (a float is 24
    # bytes, an array about 100): `step` makes its Command and q̇, `step_into` nothing.
    assert into == floor, f"step_into allocated {into - floor} bytes of Python objects"
    assert step > floor


def load_example(name):
    path = ROOT / "examples" / "python" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def test_the_mujoco_loop_keeps_the_safety_distance_and_the_hand_on_target():
    example = load_example("mujoco_loop")
    r = example.run(duration=6.0)
    # MuJoCo's own distance between the ball and the Panda's collision meshes.
    assert r["min_clearance"] >= example.SAFETY_DISTANCE - 0.002, r
    assert r["max_position_error"] <= 1e-3, r
    # The ball came within the influence distance: the avoidance acted.
    assert r["min_clearance"] < example.PARAMS["avoidance"]["influence_distance"] / 2, r


def test_side_by_side_assur_keeps_task_and_clearance_where_mink_lets_the_ball_in():
    """What the README says `examples/python/side_by_side.py` shows: the same referee
    (MuJoCo's distances), assur at the safety distance with the hand on target, mink's limit
    (no obstacle velocity) letting the moving ball into the arm."""
    example = load_example("side_by_side")
    d_s = example.cell.SAFETY_DISTANCE
    ours = example.run("assur")
    theirs = example.run("mink")
    assert ours["min_clearance"] >= d_s - 0.002, ours
    assert ours["max_position_error"] <= 1e-3, ours
    assert theirs["min_clearance"] < 0.0, theirs
