"""The Python call's cost: `Controller.step` and `step_into` against the Rust tick and mink.

On the seed scene (`scenes/p6r_plane.toml`: the P6R, its plane, the chain active), the run's
inputs are recorded once (`assur.simulate`), then replayed through
- the Rust `Controller::step` (`assur.time_rust_ticks`, the same process),
- the Python `Controller.step` and `Controller.step_into`,
- mink 1.x's `solve_ik` on the same robot (MuJoCo's reading of the same URDF), the same
  targets and the same plane, with its collision-avoidance limit at the scene's distances,
each over several rounds; the table gives the median of the rounds' mean per-call times and
the targets of issue 25 (Python ≤ Rust + 4 us, Python ≤ 0.05 x mink).

    python python/bench/bench_step.py [--rounds 7]
"""

from __future__ import annotations

import argparse
import os
import pathlib
import re
import statistics
import time

import numpy as np

import assur

ROOT = pathlib.Path(__file__).resolve().parents[2]
SCENE = ROOT / "scenes" / "p6r_plane.toml"


def replay_inputs():
    scene = assur.load_scene(str(SCENE))
    record = assur.simulate(str(SCENE))
    trajectory = scene.trajectory
    inputs = [(float(t), q.copy(), *trajectory.sample(t)) for t, q in zip(record["t"], record["q"])]
    return scene, inputs, record


def time_python(scene, inputs, rounds, into):
    out = np.zeros(scene.robot.dof)
    obstacles = scene.obstacles
    means = []
    for _ in range(rounds):
        ctl = scene.controller()
        started = time.perf_counter()
        if into:
            for t, q, pose, twist in inputs:
                ctl.step_into(t, q, pose, twist, obstacles, out)
        else:
            for t, q, pose, twist in inputs:
                ctl.step(t, q, pose, twist, obstacles)
        means.append((time.perf_counter() - started) / len(inputs))
    return means


def mink_setup(scene):
    """mink on the scene's robot: MuJoCo reads the same URDF; a site at the tip frame (MuJoCo
    merges fixed links); the plane as a MuJoCo plane geom at the obstacle's pose."""
    import mujoco
    import mink

    robot = scene.robot
    urdf = (ROOT / "urdf" / "p6r.urdf").read_text()
    urdf = re.sub(r"<visual>.*?</visual>", "", urdf, flags=re.S)
    urdf = re.sub(r"(<robot[^>]*>)", r'\1<mujoco><compiler discardvisual="true" fusestatic="false"/></mujoco>',
                  urdf, count=1)
    first = mujoco.MjModel.from_xml_string(urdf)
    path = os.path.join(os.environ.get("TMPDIR", "/tmp"), f"assur_bench_{os.getpid()}.xml")
    mujoco.mj_saveLastXML(path, first)
    xml = open(path).read()
    os.remove(path)
    q0 = scene.q0
    last = "link7"
    rel = np.linalg.inv(robot.link_pose(q0, last)) @ robot.forward(q0)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, rel[:3, :3].flatten())
    site = (f'<site name="tip" pos="{" ".join(f"{v:.17g}" for v in rel[:3, 3])}" '
            f'quat="{" ".join(f"{v:.17g}" for v in quat)}"/>')
    xml = re.sub(rf'(<body name="{last}"[^>]*>)', lambda m: m.group(1) + site, xml, count=1)
    plane = scene.obstacles[0].pose
    pq = np.zeros(4)
    mujoco.mju_mat2Quat(pq, plane[:3, :3].flatten())
    xml = xml.replace("<worldbody>", '<worldbody><geom name="plane" type="plane" size="0 0 1" '
                      f'pos="{" ".join(f"{v:.17g}" for v in plane[:3, 3])}" '
                      f'quat="{" ".join(f"{v:.17g}" for v in pq)}"/>', 1)
    model = mujoco.MjModel.from_xml_string(xml)
    params = scene.params["avoidance"]
    links = [g for g in range(model.ngeom) if model.geom_bodyid[g] != 0]
    configuration = mink.Configuration(model)
    task = mink.FrameTask("tip", "site", position_cost=1.0, orientation_cost=1.0)
    limits = [
        mink.ConfigurationLimit(model),
        mink.CollisionAvoidanceLimit(model, [(links, ["plane"])],
                                     minimum_distance_from_collisions=params["safety_distance"],
                                     collision_detection_distance=params["influence_distance"]),
    ]
    return mink, configuration, task, limits


def time_mink(scene, inputs, rounds):
    mink, configuration, task, limits = mink_setup(scene)
    means = []
    dt = scene.dt
    for _ in range(max(1, rounds // 2)):
        started = time.perf_counter()
        for _, q, pose, _twist in inputs:
            configuration.update(q)
            task.set_target(mink.SE3.from_matrix(pose))
            mink.solve_ik(configuration, [task], dt, "daqp", damping=1e-3, limits=limits)
        means.append((time.perf_counter() - started) / len(inputs))
    return means


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=7)
    args = parser.parse_args()
    scene, inputs, record = replay_inputs()
    avoiding = sum(r == "avoiding" for r in record["regime"])
    rust = list(assur.time_rust_ticks(str(SCENE), args.rounds))
    step = time_python(scene, inputs, args.rounds, into=False)
    into = time_python(scene, inputs, args.rounds, into=True)
    try:
        mink_times = time_mink(scene, inputs, args.rounds)
    except ImportError as e:
        mink_times = None
        print(f"mink not measured: {e}")
    med = {k: statistics.median(v) for k, v in
           [("rust", rust), ("step", step), ("step_into", into)] + ([("mink", mink_times)] if mink_times else [])}
    print(f"seed scene {SCENE.name}: {len(inputs)} ticks, {avoiding} with the chain active; "
          f"median of {args.rounds} rounds, mean per call")
    print(f"{'call':34} {'time':>10} {'vs Rust':>9}")
    rows = [("Rust Controller::step", "rust"), ("Python Controller.step", "step"),
            ("Python Controller.step_into", "step_into"), ("mink solve_ik (daqp)", "mink")]
    for label, key in rows:
        if key in med:
            print(f"{label:34} {med[key] * 1e6:8.2f} us {med[key] / med['rust']:8.2f}x")
    extra = (med["step"] - med["rust"]) * 1e6
    print(f"target: Python step <= Rust + 4 us: +{extra:.2f} us -> {'met' if extra <= 4 else 'NOT met'}")
    if "mink" in med:
        ratio = med["step"] / med["mink"]
        print(f"target: Python step <= 0.05 x mink: {ratio:.4f} x -> {'met' if ratio <= 0.05 else 'NOT met'}")


if __name__ == "__main__":
    main()
