"""One episode: plan, render every frame, measure what each expert shows, label, write.

Per frame the core renders one shaded RGB pass and one segmentation pass (geom ids and
depth) of the full scene, and a segmentation pass with only the experts shown, to count
the pixels each expert would cover without occluders: ``visible = visible pixels /
unoccluded pixels``, where the unoccluded pixels include those beyond the image border
(a robot 90 % out of frame is 10 % visible at most): an expert whose unoccluded
silhouette touches the border is rendered once more alone in a view widened to hold all
of it, which gives the share of it inside the frame. Experts whose projected bounds
overlap are rendered alone, so an expert hiding another one is counted as an occluder;
experts out of view are not rendered at all. The background is the scene with experts,
their attachments and moving distractors hidden.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import cv2
import mujoco
import numpy as np

from sanet.data.format import CameraInfo, EpisodeWriter, depth_to_mm, instance_box
from sanet.labeling import label_track
from sanet.sim.render import RGBDRenderer
from sanet.sim.scenarios import get_scenario
from sanet.sim.scene import MAX_EXPERTS, STATIC_GROUP, compile_model, expert_group
from sanet.sim.sensor import camera_rgb, episode_exposure, kinect_depth
from sanet.sim.world import EpisodePlan, World

if TYPE_CHECKING:
    from sanet.sim.config import GeneratorConfig


def episode_rngs(seed: int, index: int) -> tuple[np.random.Generator, np.random.Generator]:
    """Independent generators for the world (scene and motion) and the sensor noise."""
    world, sensor = np.random.SeedSequence([seed, index]).spawn(2)
    return np.random.default_rng(world), np.random.default_rng(sensor)


def camera_info(plan: EpisodePlan, cfg: GeneratorConfig) -> CameraInfo:
    s = cfg.sensor
    v = plan.view
    return CameraInfo(
        **s.intrinsics(),
        T_world_camera=np.asarray(v.T_world_camera).tolist(),
        observer_cell=[int(c) for c in v.observer_cell],
        observer_pose=[float(p) for p in v.observer_pose],
        vantage=v.vantage,
        depth_range=(s.depth_min, s.depth_max),
    )


def projected_bounds(
    cam: CameraInfo, centres: np.ndarray, radii: np.ndarray, near: float = 0.05
) -> tuple[int, int, int, int] | None:
    """A pixel rectangle ``(x1, y1, x2, y2)``, not clipped to the image, that surely contains
    the projection of the spheres ``centres`` (N, 3) / ``radii`` (N,); None if a sphere
    reaches behind the camera (no finite rectangle holds it)."""
    T = np.linalg.inv(np.asarray(cam.T_world_camera))
    p = centres @ T[:3, :3].T + T[:3, 3]
    r = radii
    if np.any(p[:, 2] - r <= near):
        return None
    lo_z, hi_z = p[:, 2] - r, p[:, 2] + r
    bounds = []
    for axis, f, c in ((0, cam.fx, cam.cx), (1, cam.fy, cam.cy)):
        lo_v, hi_v = p[:, axis] - r, p[:, axis] + r
        lo = np.minimum(lo_v / lo_z, lo_v / hi_z).min() * f + c
        hi = np.maximum(hi_v / lo_z, hi_v / hi_z).max() * f + c
        bounds.append((int(np.floor(lo + 0.5)), int(np.floor(hi + 0.5)) + 1))
    (x1, x2), (y1, y2) = bounds
    return x1, y1, x2, y2


def projected_rect(
    cam: CameraInfo, centres: np.ndarray, radii: np.ndarray, near: float = 0.05
) -> tuple[int, int, int, int] | None:
    """:func:`projected_bounds` clipped to the image; None if it misses the image."""
    b = projected_bounds(cam, centres, radii, near)
    if b is None:
        return (0, 0, cam.width, cam.height)  # reaches behind the camera: be conservative
    x1, y1, x2, y2 = max(b[0], 0), max(b[1], 0), min(b[2], cam.width), min(b[3], cam.height)
    return (x1, y1, x2, y2) if x1 < x2 and y1 < y2 else None


MAX_WIDE_SCALE = 12.0  # widest view for the in-frame share (fovy 43 deg -> 157 deg)


def wide_scale(cam: CameraInfo, bounds: tuple[int, int, int, int] | None) -> float:
    """How much wider than the image a view must be to hold ``bounds`` (with a margin)."""
    if bounds is None:
        return MAX_WIDE_SCALE
    x1, y1, x2, y2 = bounds
    cx, cy = (cam.width - 1) / 2, (cam.height - 1) / 2
    rx = max(cx - x1, x2 - 1 - cx) / (cam.width / 2)
    ry = max(cy - y1, y2 - 1 - cy) / (cam.height / 2)
    return float(np.clip(1.1 * max(rx, ry, 1.0), 1.5, MAX_WIDE_SCALE))


def in_frame_share(wide: np.ndarray, scale: float) -> float:
    """Share of a silhouette (bool mask of a view ``scale`` times wider) inside the image."""
    total = int(np.count_nonzero(wide))
    if total == 0:
        return 1.0  # too small to show at the wide view's coarse pixels
    h, w = wide.shape
    cx, cy = (w - 1) / 2, (h - 1) / 2
    u, v = np.arange(w), np.arange(h)
    cols = np.abs(u - cx) <= w / (2 * scale)
    rows = np.abs(v - cy) <= h / (2 * scale)
    return int(np.count_nonzero(wide[np.ix_(rows, cols)])) / total


def _overlap(a: tuple[int, ...], b: tuple[int, ...]) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


class ExpertMeter:
    """Instance masks, boxes and visible fractions of the experts of one compiled scene."""

    def __init__(self, model: mujoco.MjModel, num_experts: int, cam: CameraInfo):
        if num_experts > MAX_EXPERTS:
            raise ValueError(f"at most {MAX_EXPERTS} experts per scene, got {num_experts}")
        self.k, self.cam = num_experts, cam
        groups = np.asarray(model.geom_group)
        self.lut = np.zeros(model.ngeom + 1, np.uint8)  # geom id + 1 -> instance id
        self.geoms = []
        for k in range(num_experts):
            ids = np.flatnonzero(groups == expert_group(k))
            if len(ids) == 0:
                raise ValueError(f"the scene has no geoms in expert {k}'s group {expert_group(k)}")
            self.lut[ids + 1] = k + 1
            self.geoms.append(ids)
        self.radii = [np.asarray(model.geom_rbound)[g] for g in self.geoms]

    def mask(self, geom_ids: np.ndarray) -> np.ndarray:
        return self.lut[geom_ids + 1]

    def measure(
        self, r: RGBDRenderer, data: mujoco.MjData, mask: np.ndarray
    ) -> list[dict[str, Any]]:
        """Box (x1, y1 inclusive; x2, y2 exclusive; -1s if unseen) and visible fraction per expert."""
        bounds = [
            projected_bounds(self.cam, data.geom_xpos[g], rad)
            for g, rad in zip(self.geoms, self.radii, strict=True)
        ]
        rects = [
            projected_rect(self.cam, data.geom_xpos[g], rad)
            for g, rad in zip(self.geoms, self.radii, strict=True)
        ]
        seen = [k for k in range(self.k) if rects[k] is not None]
        alone = {
            k for a in seen for b in seen if a < b and _overlap(rects[a], rects[b]) for k in (a, b)
        }
        together = [k for k in seen if k not in alone]
        full = np.zeros(self.k, np.int64)
        share = np.ones(self.k)  # of each expert's unoccluded silhouette, inside the frame
        for batch in ([together] if together else []) + [[k] for k in sorted(alone)]:
            _, _, ids = r.render(data, groups=[expert_group(k) for k in batch], rgb=False)
            inst = self.mask(ids)
            for k in batch:
                own = inst == k + 1
                full[k] = cv2.countNonZero(own.view(np.uint8))
                if full[k] and (
                    own[0].any() or own[-1].any() or own[:, 0].any() or own[:, -1].any()
                ):
                    scale = wide_scale(self.cam, bounds[k])
                    wide = r.render_ids_wide(data, [expert_group(k)], scale)
                    share[k] = in_frame_share(self.mask(wide) == k + 1, scale)
        out = []
        for k in range(self.k):
            (x1, y1, x2, y2), n = instance_box(mask, k)
            visible = min(1.0, n / max(full[k], 1)) * float(share[k]) if n else 0.0
            out.append({"x1": x1, "y1": y1, "x2": x2, "y2": y2, "visible": visible})
        return out


def label_rows(
    plan: EpisodePlan, task: Any, observer_cell: list[int], measures: list[list[dict]]
) -> list[dict]:
    """Label rows (frame-major, then expert) with every column of LABEL_COLUMNS."""
    per_expert = []
    for k in range(plan.num_experts):
        orient = None if plan.expert_orientation is None else plan.expert_orientation[:, k]
        per_expert.append(
            label_track(task, plan.times, plan.expert_poses[:, k], tuple(observer_cell), orient)
        )
    rows = []
    for f, t in enumerate(plan.times):
        for k, lab in enumerate(per_expert):
            x, y, z, yaw = plan.expert_poses[f, k]
            row = {
                "frame": f,
                "time": t,
                "expert": k,
                "x": x,
                "y": y,
                "z": z,
                "yaw": yaw,
                "Z": -1,
                "dZ": -1,
            }
            row.update({h: int(v[f]) for h, v in lab.items()})
            row.update(measures[f][k])
            rows.append(row)
    return rows


def write_episode(
    world: World,
    cfg: GeneratorConfig,
    root: Path,
    index: int,
    on_frame: Callable[[], None] | None = None,
) -> Path:
    """Plan, render, label and write episode ``index`` of ``cfg`` into ``root``."""
    world_rng, noise_rng = episode_rngs(cfg.seed, index)
    s = cfg.sensor
    plan = world.plan_episode(
        world_rng, cfg.frames, cfg.fps, get_scenario(cfg.scenario), s, index=index
    )
    model = compile_model(plan.xml, plan.files)
    data = mujoco.MjData(model)
    anim = plan.animation.bind(model)
    cam = camera_info(plan, cfg)
    meter = ExpertMeter(model, plan.num_experts, cam)
    gain = episode_exposure(s, noise_rng)
    writer = EpisodeWriter(root, index)
    measures = []
    with RGBDRenderer(model, plan.camera_name, s.width, s.height) as r:
        anim.apply(model, data, 0)
        bg_rgb, bg_depth, _ = r.render(data, groups=(STATIC_GROUP,))
        writer.write_background(
            camera_rgb(s, bg_rgb, gain, noise_rng),
            depth_to_mm(kinect_depth(s, bg_depth, noise_rng)),
        )
        for f in range(cfg.frames):
            anim.apply(model, data, f)
            rgb, depth, ids = r.render(data)
            mask = meter.mask(ids)
            measures.append(meter.measure(r, data, mask))
            writer.write_frame(
                f,
                camera_rgb(s, rgb, gain, noise_rng),
                depth_to_mm(kinect_depth(s, depth, noise_rng)),
                mask,
            )
            if on_frame is not None:
                on_frame()
    rows = label_rows(plan, world.task, cam.observer_cell, measures)
    info = {
        "index": index,
        "world": world.name,
        "scenario": cfg.scenario,
        "seed": cfg.seed,
        "frames": cfg.frames,
        "fps": cfg.fps,
        "num_experts": plan.num_experts,
        **plan.info,
    }
    return writer.finish(cam, rows, info)
