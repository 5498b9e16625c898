"""The Kinect-like camera model: intrinsics, pose conventions, depth and RGB realism."""

import math

import mujoco
import numpy as np
import pytest

from sanet.data.format import CameraInfo
from sanet.sim.sensor import (
    SensorConfig,
    camera_pose,
    camera_rgb,
    depth_noise_std,
    kinect_depth,
)
from sanet.sim.world import camera_xml


def test_intrinsics_follow_the_kinect_field_of_view():
    native = SensorConfig(width=640, height=480)
    assert native.fx == pytest.approx(320 / math.tan(math.radians(28.5)))
    assert 43.0 < native.fovy_deg < 45.0
    small = SensorConfig(width=320, height=240)
    assert small.fx == pytest.approx(native.fx / 2)
    k = small.intrinsics()
    assert (k["cx"], k["cy"]) == (159.5, 119.5)
    # a point on the edge of the 57 degree field of view projects onto the image's outer edge
    T = camera_pose(np.zeros(3), yaw=0.0, tilt=0.0)
    cam = CameraInfo(**k, T_world_camera=T.tolist(), observer_cell=[0, 0])
    edge = np.array([[math.cos(math.radians(28.5)), -math.sin(math.radians(28.5)), 0.0]])
    uv, z = cam.project(edge)
    assert uv[0, 0] == pytest.approx(small.width - 0.5) and uv[0, 1] == pytest.approx(119.5)
    assert z[0] > 0


def test_camera_pose_axes():
    T = camera_pose(np.array([1.0, 2.0, 0.7]), yaw=math.pi / 2, tilt=math.radians(10))
    R = T[:3, :3]
    assert np.allclose(R.T @ R, np.eye(3)) and np.isclose(np.linalg.det(R), 1.0)
    forward, down, right = R[:, 2], R[:, 1], R[:, 0]
    assert forward[1] > 0.98 and forward[2] < -0.17  # looks along +y, tilted down
    assert down[2] < -0.98 and right[0] > 0.99  # facing +y, the image's right is +x


def test_mujoco_camera_matches_the_recorded_pose():
    sensor = SensorConfig(width=64, height=48)
    T = camera_pose(np.array([0.5, 1.0, 0.8]), yaw=0.3, tilt=0.2, roll=0.05)
    xml = f"<mujoco><worldbody>{camera_xml('c', T, sensor)}</worldbody></mujoco>"
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    R_mj = d.cam_xmat[0].reshape(3, 3)  # MuJoCo: x right, y up, looks along -z
    assert np.allclose(R_mj @ np.diag([1.0, -1.0, -1.0]), T[:3, :3], atol=1e-4)
    assert np.allclose(d.cam_xpos[0], T[:3, 3])
    assert m.cam_fovy[0] == pytest.approx(sensor.fovy_deg, abs=1e-4)


def test_depth_range_quantisation_and_noise():
    cfg = SensorConfig(edge_dropout=0.0, random_dropout=0.0)
    rng = np.random.default_rng(0)
    z = np.array([[0.3, 0.49, 8.5, 20.0]], np.float32)
    assert np.all(kinect_depth(cfg, z, rng) == 0), "out of range reads 0 = invalid"
    stds = []
    for dist in (1.0, 4.0):
        flat = np.full((100, 100), dist, np.float32)
        out = kinect_depth(cfg, flat, rng)
        assert np.all(out > 0)
        assert abs(out.mean() - dist) < 0.01 * dist
        stds.append(out.std())
        # disparity quantisation: only a few distinct depths, spaced more widely when farther
        levels = np.unique(out)
        assert len(levels) < 40
    assert stds[1] > 8 * stds[0], "noise grows with the square of the distance"
    assert stds[0] == pytest.approx(depth_noise_std(cfg, 1.0), rel=0.5)
    exact = kinect_depth(SensorConfig(realism=False), np.full((4, 4), 2.0, np.float32), rng)
    assert np.all(exact == 2.0)


def test_depth_edges_lose_pixels():
    cfg = SensorConfig(random_dropout=0.0, edge_dropout=1.0)
    z = np.full((20, 20), 3.0, np.float32)
    z[:, 10:] = 1.0
    out = kinect_depth(cfg, z, np.random.default_rng(0))
    assert np.all(out[:, 9:11] == 0) and np.all(out[:, :8] > 0) and np.all(out[:, 12:] > 0)


def test_rgb_realism():
    rgb = np.full((50, 50, 3), 100, np.uint8)
    cfg = SensorConfig()
    out = camera_rgb(cfg, rgb, 1.1, np.random.default_rng(0))
    assert out.dtype == np.uint8 and out.shape == rgb.shape
    assert 105 < out.mean() < 115 and 1.0 < out.std() < 3.0
    assert camera_rgb(SensorConfig(realism=False), rgb, 1.1, np.random.default_rng(0)) is rgb


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"width": 8}, "image size"),
        ({"hfov_deg": 200.0}, "hfov_deg"),
        ({"depth_min": 9.0}, "depth_min"),
        ({"edge_dropout": 1.5}, "edge_dropout"),
        ({"exposure_range": (1.2, 0.8)}, "exposure_range"),
    ],
)
def test_bad_sensor_config(kwargs, match):
    with pytest.raises(ValueError, match=match):
        SensorConfig(**kwargs)
