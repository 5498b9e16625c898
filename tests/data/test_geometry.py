"""Calibrated geometry: back-projection, floor contact, foreground, box geometry, intrinsics."""

from __future__ import annotations

import numpy as np
import pytest

from sanet.data.format import CameraInfo
from sanet.data.geometry import (
    GeometryConfig,
    back_project,
    box_geometry,
    depth_gate,
    floor_contact,
    foreground,
    point_estimate,
    resized_intrinsics,
)
from sanet.model.geometry import GEOMETRY_FEATURES

F = {n: i for i, n in enumerate(GEOMETRY_FEATURES)}


def looking_along_x(height: float = 1.0, w: int = 64, h: int = 48) -> CameraInfo:
    """A level camera at (0, 0, height) looking along world +x (OpenCV axes: x right, y down)."""
    R = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])  # camera -> world
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, (0.0, 0.0, height)
    return CameraInfo(
        width=w,
        height=h,
        fx=40.0,
        fy=40.0,
        cx=(w - 1) / 2,
        cy=(h - 1) / 2,
        T_world_camera=T.tolist(),
        observer_cell=[0, 0],
    )


def test_back_projection_and_floor_contact_are_exact():
    cam = looking_along_x()
    p = back_project(cam, np.array([cam.cx]), np.array([cam.cy]), np.array([3.0]))
    assert np.allclose(p, [[3.0, 0.0, 1.0]])
    # a pixel 10 rows below the centre sees the floor at x = f * height / 10
    hit = floor_contact(cam, cam.cx, cam.cy + 10, 0.0)
    assert np.allclose(hit, [4.0, 0.0, 0.0])
    assert floor_contact(cam, cam.cx, cam.cy - 5, 0.0) is None  # above the horizon


def test_foreground_by_depth_and_by_colour_where_depth_is_missing():
    bg_rgb = np.full((4, 4, 3), 50, np.uint8)
    bg_depth = np.full((4, 4), 3000, np.uint16)
    rgb, depth = bg_rgb.copy(), bg_depth.copy()
    depth[0, 0] = 2000  # 1 m nearer: foreground
    depth[1, 1] = 3020  # 2 cm: sensor noise, background
    depth[2, 2], rgb[2, 2] = 0, 200  # no reading, other colour: foreground
    depth[3, 3] = 0  # no reading, same colour: background
    depth[0, 3] = 3500  # behind the background: noise (nothing is seen through a wall)
    bg_depth[1, 3] = 0  # a hole in the background, same colour: background ...
    bg_depth[2, 3], rgb[2, 3] = 0, 180  # ... other colour: foreground
    fg = foreground(rgb, depth, (bg_rgb, bg_depth), GeometryConfig())
    assert fg.dtype == np.uint8
    assert {tuple(v) for v in np.argwhere(fg)} == {(0, 0), (2, 2), (2, 3)}
    # nearer_only=False: any difference, any reading over a background hole
    old = foreground(rgb, depth, (bg_rgb, bg_depth), GeometryConfig(nearer_only=False))
    assert {tuple(v) for v in np.argwhere(old)} == {(0, 0), (2, 2), (0, 3), (1, 3), (2, 3)}
    assert foreground(rgb, depth, None, GeometryConfig()).all()


def test_foreground_threshold_grows_with_the_cameras_depth_step_at_the_backgrounds_depth():
    # a wall at 6.3 m read one disparity step (0.119 m at 0.003 z^2) nearer than the stored
    # background is noise; a robot 0.3 m in front of it and anything 0.1 m in front of a
    # near wall (1.5 m: the step is 7 mm, the 8 cm floor of the threshold decides) is not
    bg_rgb = np.full((2, 3, 3), 50, np.uint8)
    bg_depth = np.array([[6300, 6300, 1500], [6300, 0, 1500]], np.uint16)
    depth = np.array([[6190, 6000, 1400], [6300, 6190, 1450]], np.uint16)
    rgb = bg_rgb.copy()
    cfg = GeometryConfig()
    got = foreground(rgb, depth, (bg_rgb, bg_depth), cfg, depth_resolution=0.003)
    assert {tuple(v) for v in np.argwhere(got)} == {(0, 1), (0, 2)}
    # the fixed threshold alone takes the wall's noise for foreground
    fixed = foreground(rgb, depth, (bg_rgb, bg_depth), cfg)
    assert {tuple(v) for v in np.argwhere(fixed)} == {(0, 0), (0, 1), (0, 2)}


@pytest.mark.parametrize("resolution", [0.0, 0.003])
@pytest.mark.parametrize("nearer_only", [True, False])
@pytest.mark.parametrize("depth_dtype", [np.uint16, np.float32, np.int32])
def test_foreground_matches_its_definition_on_random_frames(depth_dtype, nearer_only, resolution):
    # the fast path (cv2.absdiff, channel adds) against the definition written out in numpy
    rng = np.random.default_rng(0)
    rgb, bg_rgb = (rng.integers(0, 256, (48, 64, 3), dtype=np.uint8) for _ in range(2))
    depth, bg_depth = (rng.integers(0, 6000, (48, 64)).astype(depth_dtype) for _ in range(2))
    depth[rng.random(depth.shape) < 0.3] = 0
    bg_depth[rng.random(depth.shape) < 0.2] = 0
    bg_depth[::3] = depth[::3] + 30  # within the depth threshold: background by depth
    bg_depth[1::3] = depth[1::3] + 100  # within the depth step only beyond 5.8 m
    cfg = GeometryConfig(nearer_only=nearer_only)
    d, b = depth.astype(np.float64), bg_depth.astype(np.float64)
    diff = np.abs(rgb.astype(np.int64) - bg_rgb.astype(np.int64)).sum(-1)
    thr = np.maximum(1000 * cfg.depth_threshold, resolution * 1e-3 * b**2)
    if nearer_only:
        want = ((d > 0) & (b - d > thr)) | (((d == 0) | (b == 0)) & (diff > cfg.colour_threshold))
    else:
        want = ((d > 0) & ((b == 0) | (np.abs(d - b) > thr))) | (
            (d == 0) & (diff > cfg.colour_threshold)
        )
    got = foreground(rgb, depth, (bg_rgb, bg_depth), cfg, resolution)
    assert 0.2 < want.mean() < 0.8
    np.testing.assert_array_equal(got, want.astype(np.uint8))
    if resolution:  # the step decides some pixels
        assert (got != foreground(rgb, depth, (bg_rgb, bg_depth), cfg)).any()


def test_depth_gate_drops_what_lies_far_behind_the_expert_inside_the_box_only():
    depth = np.full((20, 20), 3000, np.uint16)
    mask = np.zeros((20, 20), np.uint8)
    mask[5:15, 5:15] = 1  # the expert, 3 m away ...
    depth[5:15, 5:15] = 3000 + np.arange(10, dtype=np.uint16)[:, None] * 30  # 27 cm deep
    depth[5:7, 5:15] = 6000  # ... and 20 of its box's pixels 3 m behind it (noise)
    depth[14, 14] = 0  # a pixel without depth (foreground by colour) is kept
    mask[0, 0], depth[0, 0] = 1, 9000  # outside the box: untouched
    got = depth_gate(mask, depth, (4, 4, 16, 16), 0.3)
    want = mask.copy()
    want[5:7, 5:15] = 0
    np.testing.assert_array_equal(got, want)
    assert mask[5, 5] == 1  # a copy: the input is not changed
    np.testing.assert_array_equal(depth_gate(mask, depth, (4, 4, 16, 16), 0.0), mask)
    empty = np.zeros_like(mask)
    np.testing.assert_array_equal(depth_gate(empty, depth, (4, 4, 16, 16), 0.3), empty)


def test_geometry_config_read_back_keeps_the_foreground_it_was_made_with():
    legacy = {"depth_threshold": 0.08, "colour_threshold": 60.0, "surface_offset": 0.12,
              "floor_z": 0.0, "min_pixels": 4}  # fmt: skip
    old = GeometryConfig.from_dict(legacy)
    assert old.nearer_only is False and old.depth_gate == 0.0 and old.point_estimate == "median"
    no_estimate = {**legacy, "nearer_only": True, "depth_gate": 0.3, "surface_offset": 0.09}
    assert GeometryConfig.from_dict(no_estimate).point_estimate == "median"
    new = GeometryConfig()
    assert new.point_estimate == "trimmed_mean"
    assert GeometryConfig.from_dict(new.to_dict()) == new
    with pytest.raises(ValueError, match="depth_gate"):
        GeometryConfig(depth_gate=-1.0)
    with pytest.raises(ValueError, match="point_estimate"):
        GeometryConfig(point_estimate="mode")


def test_trimmed_mean_falls_between_quantisation_steps_where_the_median_snaps():
    # a patch at 7.05 m seen through 16 cm depth steps: noisy readings rounded to 6.96 / 7.12
    rng = np.random.default_rng(0)
    z = 7.05 + rng.normal(0.0, 0.08, 400)
    steps = np.where(np.abs(z - 6.96) < np.abs(z - 7.12), 6.96, 7.12)
    pts = np.stack([steps, np.zeros(400), np.zeros(400)], 1)
    pts[:20, 0] = 9.0  # a few strays the gate let through
    assert point_estimate(pts, "median")[0] in (6.96, 7.12)
    assert abs(point_estimate(pts, "trimmed_mean")[0] - 7.05) < 0.03


def test_box_geometry_finds_an_object_and_its_motion():
    cam = looking_along_x()
    cfg = GeometryConfig(surface_offset=0.1)
    frames, masks = [], []
    for step in range(3):  # a flat patch 4 m ahead, drifting one column right per frame
        depth = np.zeros((48, 64), np.uint16)
        mask = np.zeros((48, 64), np.uint8)
        x0 = 30 + step
        depth[20:30, x0 : x0 + 4] = 4000
        mask[20:30, x0 : x0 + 4] = 1
        frames.append((np.zeros((48, 64, 3), np.uint8), depth))
        masks.append(mask)
    g = box_geometry(frames, masks, (26, 16, 40, 34), cam, cfg)
    assert g.shape == (3, len(GEOMETRY_FEATURES))
    assert np.all(g[:, F["p_valid"]] == 1) and np.all(g[:, F["f_valid"]] == 1)
    assert np.allclose(g[:, F["px"]], 4.1, atol=1e-3)  # 4 m plus the surface offset
    assert np.allclose(g[:, F["rx"]], 4.0, atol=1e-3)
    assert np.all(np.diff(g[:, F["py"]]) < 0)  # moving right in the image = toward -y
    with pytest.raises(ValueError, match="calibration is for"):
        box_geometry([(f[0][:10], f[1][:10]) for f in frames], masks, (0, 0, 5, 5), cam, cfg)


def test_resized_intrinsics_keep_rays():
    cam = looking_along_x()
    box = (10, 8, 42, 40)
    fx, fy, cx, cy = resized_intrinsics(cam, box, (16, 16))
    # the ray through the crop's pixel j (centre) is the ray through the source pixel it covers
    j = 3
    u_src = box[0] - 0.5 + (j + 0.5) * (box[2] - box[0]) / 16
    assert np.isclose((j - cx) / fx, (u_src - cam.cx) / cam.fx)
    assert np.isclose(fy / cam.fy, 16 / 32)
