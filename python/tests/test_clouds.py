"""Point-cloud obstacles from Python: built from NumPy arrays and files, replaced per tick,
measured like the primitive they sample, refused by name when bad."""

from __future__ import annotations

import numpy as np
import pytest

import assur
from conftest import ROOT

P6R = str(ROOT / "urdf" / "p6r.urdf")
Q = np.array([0.0, 0.3, 1.2, -0.9, 0.4, 0.8, 0.0])


def sphere_points(centre, radius, n):
    """n points spread on a sphere (a Fibonacci lattice)."""
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    ring = np.sqrt(1.0 - z * z)
    a = np.pi * (3.0 - np.sqrt(5.0)) * i
    return np.asarray(centre) + radius * np.stack([ring * np.cos(a), ring * np.sin(a), z], axis=1)


def nearest(cmd, obstacle):
    return min(p["distance"] for p in cmd.pairs if p["obstacle"] == obstacle)


def elbow_ball_centre(robot):
    return robot.link_pose(Q, "link3")[:3, 3] + np.array([0.0, 0.0, 0.2])


def test_a_cloud_on_a_ball_measures_like_the_ball():
    robot = assur.Robot(P6R)
    centre = elbow_ball_centre(robot)
    points = sphere_points(centre, 0.08, 20_000)
    cloud = assur.Obstacle.points("cloud", points, radius=0.002)
    assert cloud.shape["type"] == "points" and cloud.shape["radius"] == 0.002
    assert cloud.cloud_points.shape == (20_000, 3)
    ball = assur.Obstacle.sphere("ball", 0.08, pose=np.block([[np.eye(3), centre[:, None]], [0, 0, 0, 1]]))
    ctl = assur.Controller(robot)
    ctl.start(Q)
    with_cloud = nearest(ctl.step(0.0, Q, robot.forward(Q), None, [cloud]), "cloud")
    with_ball = nearest(ctl.step(0.0, Q, robot.forward(Q), None, [ball]), "ball")
    # The inflated points stand 2 mm proud of the sphere, less the lattice's sag between them.
    assert with_ball - 0.0025 < with_cloud < with_ball - 0.0015, (with_cloud, with_ball)


def test_set_points_moves_what_the_controller_measures():
    robot = assur.Robot(P6R)
    centre = elbow_ball_centre(robot)
    points = sphere_points(centre, 0.08, 2000)
    cloud = assur.Obstacle.points("camera", points, radius=0.005, capacity=4000)
    ctl = assur.Controller(robot)
    ctl.start(Q)
    hold = robot.forward(Q)
    before = nearest(ctl.step(0.0, Q, hold, None, [cloud]), "camera")
    # The next frame: twice the points, 3 cm farther up (a Fortran-ordered array is copied).
    cloud.set_points(np.asfortranarray(sphere_points(centre + [0.0, 0.0, 0.03], 0.08, 4000)))
    after = nearest(ctl.step(0.002, Q, hold, None, [cloud]), "camera")
    assert cloud.cloud_points.shape == (4000, 3)
    assert 0.02 < after - before < 0.031, (before, after)
    # A plain list of rows works too.
    cloud.set_points([list(p) for p in points[:10]])
    assert cloud.cloud_points.shape == (10, 3)


def test_a_cloud_file_loads():
    cloud = assur.Obstacle.points_file("box", ROOT / "scenes/clouds/p6r_box.ply", radius=0.01)
    assert cloud.cloud_points.shape[1] == 3 and cloud.cloud_points.shape[0] > 1000
    assert str(cloud.shape["path"]).endswith("p6r_box.ply")


def test_bad_clouds_are_refused_by_name():
    good = np.zeros((3, 3))
    with pytest.raises(assur.Error, match="`cam`: the point cloud is empty"):
        assur.Obstacle.points("cam", np.zeros((0, 3)), 0.01)
    bad = good.copy()
    bad[1, 2] = np.nan
    with pytest.raises(assur.Error, match="`cam`: point 1 is not finite"):
        assur.Obstacle.points("cam", bad, 0.01)
    with pytest.raises(assur.Error, match=r"expected an \(N, 3\) array"):
        assur.Obstacle.points("cam", np.zeros((4, 2)), 0.01)
    with pytest.raises(assur.Error, match="point radius"):
        assur.Obstacle.points("cam", good, -0.01)
    cam = assur.Obstacle.points("cam", good, 0.01, capacity=3)
    with pytest.raises(assur.Error, match="4 points exceed the cloud's capacity of 3"):
        cam.set_points(np.zeros((4, 3)))
    assert cam.cloud_points.shape == (3, 3)
    ball = assur.Obstacle.sphere("ball", 0.1)
    with pytest.raises(assur.Error, match="`ball` is not a point cloud"):
        ball.set_points(good)
    assert ball.cloud_points is None
    with pytest.raises(assur.Error, match="cut.ply"):
        path = ROOT / "target" / "cut.ply"
        path.parent.mkdir(exist_ok=True)
        path.write_bytes((ROOT / "scenes/clouds/p6r_box.ply").read_bytes()[:-5])
        assur.Obstacle.points_file("cut", path, 0.01)
