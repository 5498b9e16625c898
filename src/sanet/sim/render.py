"""Offscreen rendering of RGB, metric depth and per-pixel geom ids from one fixed camera.

A thin layer over MuJoCo's classic renderer that does fewer passes than
``mujoco.Renderer``: one shaded pass for RGB and one segmentation pass that yields both
the geom ids and the depth buffer (depth is read from the segmentation pass, which
MuJoCo's own renderer also does for accuracy). Geom groups can be hidden per call, which
is how the generator renders the background and each expert unoccluded.

Each worker process owns its renderers; a renderer is bound to one model and must be
closed (it is a context manager). The OpenGL backend is the one ``MUJOCO_GL`` names
(``egl`` by default) even when MuJoCo was imported before it was set, when
``mujoco.GLContext`` is bound to a window-system backend that fails headless.
"""

from __future__ import annotations

import importlib
import importlib.util
import math
import os
from collections.abc import Iterable

import mujoco
import numpy as np

ALL_GROUPS = tuple(range(6))
_GEOM = int(mujoco.mjtObj.mjOBJ_GEOM)  # compare ints: comparing the enum is slow


def preload_llvm_clients() -> None:
    """Load Triton (if installed) before Mesa creates a GL context in this process.

    Mesa's software rasteriser (llvmpipe) and Triton, which PyTorch imports lazily
    (e.g. through torchvision's models), each bring their own LLVM. If Mesa's is
    loaded first, importing Triton later segfaults the process (measured here:
    render, then ``import triton`` crashes; the other order works). Rendering and
    training share processes (tests, ``sanet reproduce``), so Triton goes first.
    """
    if importlib.util.find_spec("triton") is not None:
        importlib.import_module("triton")


def gl_context_class() -> type:
    """The offscreen GL context class of the backend ``MUJOCO_GL`` names.

    Rendering starts here, so this is where an unset ``MUJOCO_GL`` becomes ``egl`` (for this
    process and the workers it starts); importing :mod:`sanet.sim` sets nothing.
    """
    preload_llvm_clients()
    backend = os.environ.setdefault("MUJOCO_GL", "egl").lower()
    if backend not in ("egl", "osmesa", "glfw"):
        raise ValueError(f"MUJOCO_GL={backend!r} is not a backend MuJoCo offers: egl, osmesa, glfw")
    return importlib.import_module(f"mujoco.{backend}").GLContext


class RGBDRenderer:
    """Renders one camera of one model at a fixed size."""

    def __init__(self, model: mujoco.MjModel, camera: str, width: int, height: int):
        self._gl: mujoco.GLContext | None = None
        self._ctx: mujoco.MjrContext | None = None
        if width > model.vis.global_.offwidth or height > model.vis.global_.offheight:
            raise ValueError(
                f"render size {width}x{height} exceeds the model's offscreen buffer "
                f"{model.vis.global_.offwidth}x{model.vis.global_.offheight}"
            )
        cam_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        if cam_id < 0:
            raise ValueError(f"model has no camera {camera!r}")
        self.model, self.width, self.height = model, width, height
        self._gl = gl_context_class()(width, height)
        self._gl.make_current()
        self._ctx = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._ctx)
        self._ctx.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR
        self._scene = mujoco.MjvScene(model, maxgeom=max(1000, 2 * model.ngeom))
        self._cam = mujoco.MjvCamera()
        self._cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._cam.fixedcamid = cam_id
        self._opt = mujoco.MjvOption()
        self._rect = mujoco.MjrRect(0, 0, width, height)
        self._rgb = np.empty((height, width, 3), np.uint8)
        self._seg = np.empty((height, width, 3), np.uint8)
        self._zbuf = np.empty((height, width), np.float32)
        extent = model.stat.extent
        near, far = (
            np.float32(model.vis.map.znear * extent),
            np.float32(model.vis.map.zfar * extent),
        )
        # OpenGL projection in reversed-Z mode, undone in float64 (as mujoco.Renderer does)
        c = -(far + near) / (far - near)
        d = -(np.float32(2) * far * near) / (far - near)
        self._c, self._d = (
            float(np.float32(-0.5) * c - np.float32(0.5)),
            float(np.float32(-0.5) * d),
        )

    def _update(self, data: mujoco.MjData, groups: Iterable[int]) -> None:
        shown = set(groups)
        for g in ALL_GROUPS:
            self._opt.geomgroup[g] = 1 if g in shown else 0
        mujoco.mjv_updateScene(
            self.model, data, self._opt, None, self._cam, mujoco.mjtCatBit.mjCAT_ALL, self._scene
        )

    def render(
        self,
        data: mujoco.MjData,
        groups: Iterable[int] = ALL_GROUPS,
        rgb: bool = True,
        segment: bool = True,
    ) -> tuple[np.ndarray | None, np.ndarray | None, np.ndarray | None]:
        """``(rgb, depth, geom_ids)`` of the current state with only ``groups`` shown.

        ``rgb`` is (H, W, 3) uint8; ``depth`` (H, W) float32 metric z-depth (the far plane
        where nothing is hit); ``geom_ids`` (H, W) int32, -1 where no geom is seen. The
        segmentation pass (depth and ids) is skipped when ``segment`` is False.
        """
        if self._ctx is None or self._gl is None:
            raise RuntimeError("renderer is closed")
        self._gl.make_current()
        self._update(data, groups)
        out_rgb = depth = ids = None
        if rgb:
            mujoco.mjr_render(self._rect, self._scene, self._ctx)
            mujoco.mjr_readPixels(self._rgb, None, self._rect, self._ctx)
            out_rgb = np.flipud(self._rgb).copy()
        if segment:
            flags = self._scene.flags
            old = flags[mujoco.mjtRndFlag.mjRND_SEGMENT], flags[mujoco.mjtRndFlag.mjRND_IDCOLOR]
            flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = 1
            try:
                mujoco.mjr_render(self._rect, self._scene, self._ctx)
                mujoco.mjr_readPixels(self._seg, self._zbuf, self._rect, self._ctx)
            finally:
                flags[mujoco.mjtRndFlag.mjRND_SEGMENT], flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = old
            depth = (self._d / (np.flipud(self._zbuf).astype(np.float64) + self._c)).astype(
                np.float32
            )
            ids = self._decode(np.flipud(self._seg))
        return out_rgb, depth, ids

    def render_ids_wide(
        self, data: mujoco.MjData, groups: Iterable[int], scale: float
    ) -> np.ndarray:
        """Geom ids (H, W) of a view ``scale`` times as wide and high, same centre and size.

        The camera's field of view is widened so that the image spans ``scale`` times the
        extent (a pixel covers ``scale x scale`` pixels of the normal view); the normal view
        is the centred ``1 / scale`` of it. Used to measure what lies outside the frame.
        """
        cid = self._cam.fixedcamid
        fovy = float(self.model.cam_fovy[cid])
        half = math.radians(fovy) / 2
        self.model.cam_fovy[cid] = math.degrees(2 * math.atan(scale * math.tan(half)))
        try:
            return self.render(data, groups, rgb=False)[2]
        finally:
            self.model.cam_fovy[cid] = fovy

    def _decode(self, seg: np.ndarray) -> np.ndarray:
        """Geom id per pixel from the id colours of a segmentation pass."""
        n = self._scene.ngeom
        lut = np.full(n + 1, -1, np.int32)
        for i in range(n):
            g = self._scene.geoms[i]
            if g.segid >= 0 and g.objtype == _GEOM:
                lut[g.segid + 1] = g.objid
        code = seg[..., 0].astype(np.int32) | (seg[..., 1].astype(np.int32) << 8)
        code |= seg[..., 2].astype(np.int32) << 16
        return lut[np.minimum(code, n)]

    def close(self) -> None:
        """Free the GL resources (safe to call twice)."""
        if self._ctx is not None and self._gl is not None:
            self._gl.make_current()
            self._ctx.free()
        self._ctx = None
        if self._gl is not None:
            self._gl.free()
        self._gl = None

    def __enter__(self) -> RGBDRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        self.close()
