"""The Panda of example-robot-data simulated by MuJoCo, steered by assur past a moving ball.

MuJoCo integrates the arm's dynamics with a velocity servo on every joint; each control tick
reads the joint positions from MuJoCo, asks `assur.Controller.step` for joint rates (the hand
holds its pose, the ball is given with its velocity), and sends them to the servos. MuJoCo's
own `mj_geomDistance` between the ball and every link's collision mesh reports the clearance,
independently of assur's distances.

    python examples/python/mujoco_loop.py            # prints the run, one line per 0.25 s

Needs `pip install ./python mujoco example-robot-data`.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import os
import re
import time

import mujoco
import numpy as np

import assur

#: The Panda's ready posture (example-robot-data's "default" configuration).
Q_READY = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
#: The ball: radius (m), start, velocity (m/s) and how long it moves (s); it comes at the
#: elbow (panda_link4) from behind and above, and stops where the elbow was.
BALL_RADIUS = 0.05
BALL_START = np.array([-0.3793, 0.0, 0.7436])
BALL_VELOCITY = np.array([0.0857, 0.0, -0.0515])
BALL_MOVES_FOR = 4.0
SAFETY_DISTANCE = 0.04
PARAMS = {
    "avoidance": {
        "safety_distance": SAFETY_DISTANCE,
        "influence_distance": 0.12,
        "approach_speed": 0.1,
    }
}


def panda_files() -> tuple[str, str]:
    """The Panda's URDF and the folder its `package://` URIs resolve in (the pip package)."""
    share = str(importlib.metadata.distribution("example-robot-data").locate_file("cmeel.prefix/share"))
    urdf = os.path.join(share, "example-robot-data/robots/panda_description/urdf/panda.urdf")
    return urdf, share


def mujoco_model(urdf: str, share: str, hand_site: assur.Robot | None = None) -> mujoco.MjModel:
    """The Panda as MuJoCo reads its URDF (collision meshes only), no gravity, velocity servos
    on the seven arm joints and the fingers, and a mocap ball that collides with nothing: the
    scene's contacts are off, MuJoCo only measures distances. With `hand_site`, a site `hand`
    on panda_link7 at the frame of `panda_hand` (MuJoCo merges the fixed links into link 7),
    placed from that robot's kinematics."""
    text = open(urdf).read()
    text = re.sub(r"<visual>.*?</visual>", "", text, flags=re.S)
    text = text.replace("package://", share + "/")
    text = text.replace(
        "<robot name=\"panda\">",
        '<robot name="panda"><mujoco><compiler strippath="false" discardvisual="true"'
        ' fusestatic="false" balanceinertia="true"/></mujoco>',
    )
    first = mujoco.MjModel.from_xml_string(text)
    path = os.path.join(os.environ.get("TMPDIR", "/tmp"), f"assur_panda_{os.getpid()}.xml")
    mujoco.mj_saveLastXML(path, first)
    xml = open(path).read()
    os.remove(path)
    joints = [first.joint(i).name for i in range(first.njnt)]
    servos = "".join(f'<velocity name="{j}" joint="{j}" kv="200"/>' for j in joints)
    xml = xml.replace(
        "<worldbody>",
        '<option timestep="0.001" gravity="0 0 0" integrator="implicitfast">'
        '<flag contact="disable"/></option><worldbody>'
        f'<body name="ball" mocap="true" pos="{" ".join(map(str, BALL_START))}">'
        f'<geom name="ball" type="sphere" size="{BALL_RADIUS}"/></body>',
    )
    xml = xml.replace("</worldbody>", f"</worldbody><actuator>{servos}</actuator>")
    if hand_site is not None:
        link7 = hand_site.link_pose(Q_READY, "panda_link7")
        rel = np.linalg.inv(link7) @ hand_site.link_pose(Q_READY, "panda_hand")
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, rel[:3, :3].flatten())
        site = f'<site name="hand" pos="{" ".join(f"{v:.17g}" for v in rel[:3, 3])}" quat="{" ".join(f"{v:.17g}" for v in quat)}"/>'
        xml = re.sub(r'(<body name="panda_link7"[^>]*>)', lambda m: m.group(1) + site, xml, count=1)
    return mujoco.MjModel.from_xml_string(xml)


def ball_at(t: float) -> tuple[np.ndarray, np.ndarray]:
    """The ball's centre and velocity at time `t`."""
    moving = min(t, BALL_MOVES_FOR)
    v = BALL_VELOCITY if t < BALL_MOVES_FOR else np.zeros(3)
    return BALL_START + moving * BALL_VELOCITY, v


def run(duration: float = 6.0, control_dt: float = 0.002, report_every: float | None = None) -> dict:
    """Runs the closed loop; returns the smallest MuJoCo clearance (m), the largest hand
    position and orientation errors (m, rad), assur's own smallest clearance and the mean
    step time of `Controller.step` (s)."""
    urdf, share = panda_files()
    robot = assur.Robot(urdf, tip="panda_hand", package_paths=[share])
    model = mujoco_model(urdf, share)
    data = mujoco.MjData(model)
    arm = [model.joint(name).qposadr[0] for name in robot.joint_names]
    data.qpos[arm] = Q_READY
    mujoco.mj_forward(model, data)

    params = dict(PARAMS)
    srdf = os.path.join(share, "example-robot-data/robots/panda_description/srdf/panda.srdf")
    params["avoidance"] = dict(PARAMS["avoidance"], disabled_pairs=assur.srdf_disabled_pairs(srdf))
    controller = assur.Controller(robot, params=params)
    controller.start(Q_READY)
    hold = robot.forward(Q_READY)
    ball = assur.Obstacle.sphere("ball", BALL_RADIUS)

    ball_geom = model.geom("ball").id
    link_geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] != 0 and g != ball_geom]
    fromto = np.zeros(6)
    substeps = max(1, round(control_dt / model.opt.timestep))
    steps = round(duration / control_dt)
    out = {"min_clearance": np.inf, "max_position_error": 0.0, "max_orientation_error": 0.0,
           "assur_min_clearance": np.inf, "step_time": 0.0, "steps": steps}
    spent = 0.0
    next_report = 0.0
    for k in range(steps + 1):
        t = k * control_dt
        centre, velocity = ball_at(t)
        pose = np.eye(4)
        pose[:3, 3] = centre
        ball.pose = pose
        ball.set_velocity(velocity)
        data.mocap_pos[0] = centre
        mujoco.mj_forward(model, data)
        q = data.qpos[arm].copy()

        clearance = min(mujoco.mj_geomDistance(model, data, ball_geom, g, 1.0, fromto) for g in link_geoms)
        tip = robot.forward(q)
        position_error = float(np.linalg.norm(tip[:3, 3] - hold[:3, 3]))
        r = hold[:3, :3].T @ tip[:3, :3]
        orientation_error = float(np.arccos(np.clip((np.trace(r) - 1.0) / 2.0, -1.0, 1.0)))
        out["min_clearance"] = min(out["min_clearance"], clearance)
        out["max_position_error"] = max(out["max_position_error"], position_error)
        out["max_orientation_error"] = max(out["max_orientation_error"], orientation_error)

        started = time.perf_counter()
        command = controller.step(t, q, hold, None, [ball])
        spent += time.perf_counter() - started
        if command.clearance is not None:
            out["assur_min_clearance"] = min(out["assur_min_clearance"], command.clearance)
        if report_every is not None and t >= next_report - 1e-9:
            print(f"t = {t:4.2f} s  clearance (MuJoCo) {clearance:.4f} m  hand error {position_error:.2e} m"
                  f"  regime {command.regime}")
            next_report += report_every

        data.ctrl[: len(arm)] = command.qdot
        data.ctrl[len(arm):] = 0.0
        for _ in range(substeps):
            mujoco.mj_step(model, data)
    out["step_time"] = spent / (steps + 1)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=6.0, help="seconds simulated")
    args = parser.parse_args()
    r = run(args.duration, report_every=0.25)
    print(f"smallest clearance (MuJoCo mj_geomDistance): {r['min_clearance']:.4f} m "
          f"(safety distance {SAFETY_DISTANCE} m)")
    print(f"largest hand error: {r['max_position_error']:.2e} m, {r['max_orientation_error']:.2e} rad")
    print(f"Controller.step: {r['step_time'] * 1e6:.1f} us per call")


if __name__ == "__main__":
    main()
