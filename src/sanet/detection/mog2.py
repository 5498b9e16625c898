"""Background subtraction: experts are what moves in front of a static observer.

The observer's camera does not move during a recording, so anything that differs
from the empty scene is an expert. OpenCV's MOG2 models each pixel's colour as a
mixture of Gaussians; foreground pixels are cleaned with a morphological open/close
and grouped by connected components, and components smaller than ``min_area`` are
dropped. Nothing is trained, so this detector works on the first recording.

Two things make it better than plain MOG2:

* **Seeding.** Given the scene's stored background (:meth:`reset`), the model is
  initialised from it and then frozen (learning rate 0), so an expert that stops
  (the ``stop`` action) is not slowly absorbed into the background. Without one, the
  first ``warmup_frames`` frames return no detections and their per-pixel median
  (:func:`~sanet.detection.crop.median_background`) seeds the model.
* **Depth.** With a background depth, pixels whose depth differs from it by more
  than ``max(depth_diff_mm, depth_diff_rel * depth)`` (the sensor's noise grows with
  distance) are foreground too (colour-camouflaged experts), and pixels
  that MOG2 flags but whose depth matches the background (shadows, reflections)
  are dropped. Two experts whose blobs touch in the image while one passes behind
  the other are split when their depths differ by at least ``split_depth_mm``.

* **The floor.** Given the camera's calibration (:meth:`set_camera`: intrinsics and
  ``T_world_camera``, the world's z axis up from the floor), a foreground pixel whose
  back-projected point lies less than ``floor_height`` above the floor is dropped (a
  robot's shadow, and the floor beside a far robot whose depth noise at 6-7 m leaves the
  depth band), and so is one with a valid depth that is not in front of the background's
  (a robot occludes what is behind it; a colour change at the background's depth is a
  shadow or a reflection).
* **Colour only where depth agrees nearby.** A pixel the colour model flags but the frame
  has no depth for (dropouts grow with distance) counts only within ``colour_reach``
  pixels of one that is in front of the background by depth: a far robot keeps its
  dropout pixels, a shadow or a lighting change beside it, flagged by colour alone,
  goes.

Foreground parts stacked above one another are joined into one expert (a TurtleBot
is a stack of plates, and the background shows between them). With the calibration, a
part that does not come down to the floor cannot be a robot of its own (robots stand on
the floor): it joins the part beneath it in the image whose floor position is within
``group_reach`` of its own, however far apart they are in the image (a camera head on a
thin mast, which the morphology removes).

Score: the fraction of the box covered by foreground (a solid blob scores high,
a sparse cloud of noise low).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import cv2
import numpy as np

from sanet.detection.base import Detection, Frame
from sanet.detection.crop import median_background


@dataclass(frozen=True)
class MOG2Config:
    """Settings of :class:`BackgroundSubtractionDetector` (areas in pixels at the input size)."""

    history: int = 200
    var_threshold: float = 16.0
    warmup_frames: int = 20
    seed_repeats: int = 5
    learning_rate: float | None = None  # None: 0, the background is frozen once seeded
    open_kernel: int = 3
    close_kernel: int = 7
    min_area: int = 60
    min_part_area: int = 8  # smaller fragments are noise, not parts of an expert
    group_x_overlap: float = 0.5
    group_y_gap: float = 0.5
    absorb: float = 0.7  # a box this much inside a larger one is a fragment of it
    use_depth: bool = True
    depth_diff_mm: float = 80.0
    depth_diff_rel: float = 0.05  # and at least this fraction of the background depth
    split_depth_mm: float = 300.0
    min_score: float = 0.2
    floor_height: float = 0.03  # m: with a calibration, nearer the floor than this is floor
    colour_reach: int = 4  # px: colour-only pixels count this near depth-backed ones (0: any)
    float_height: float = 0.2  # m: with a calibration, a part whose lowest point is higher
    group_reach: float = 0.5  # m: joins the part beneath it whose floor position is this near

    def __post_init__(self) -> None:
        if self.history < 1 or self.warmup_frames < 0 or self.seed_repeats < 1:
            raise ValueError("history and seed_repeats must be >= 1, warmup_frames >= 0")
        if self.var_threshold <= 0:
            raise ValueError(f"var_threshold must be positive, got {self.var_threshold}")
        if self.learning_rate is not None and not 0.0 <= self.learning_rate <= 1.0:
            raise ValueError(f"learning_rate must be in [0, 1] or None, got {self.learning_rate}")
        for k in ("open_kernel", "close_kernel", "min_area", "min_part_area"):
            if getattr(self, k) < 0:
                raise ValueError(f"{k} must be >= 0, got {getattr(self, k)}")
        if self.depth_diff_mm <= 0 or self.split_depth_mm <= 0 or self.depth_diff_rel < 0:
            raise ValueError("depth_diff_mm and split_depth_mm must be > 0, depth_diff_rel >= 0")
        if not 0.0 <= self.group_x_overlap <= 1.0 or self.group_y_gap < 0:
            raise ValueError("group_x_overlap must be in [0, 1] and group_y_gap >= 0")
        if not 0.0 < self.absorb <= 1.0:
            raise ValueError(f"absorb must be in (0, 1], got {self.absorb}")
        if not 0.0 <= self.min_score <= 1.0:
            raise ValueError(f"min_score must be in [0, 1], got {self.min_score}")
        if self.floor_height < 0 or self.colour_reach < 0:
            raise ValueError("floor_height and colour_reach must be >= 0")
        if self.float_height <= 0 or self.group_reach < 0:
            raise ValueError("float_height must be > 0 and group_reach >= 0")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _kernel(k: int) -> np.ndarray | None:
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k)) if k > 1 else None


class BackgroundSubtractionDetector:
    """MOG2 + morphology + connected components (+ depth), for a static observer."""

    def __init__(self, config: MOG2Config | None = None):
        self.config = config or MOG2Config()
        self._open = _kernel(self.config.open_kernel)
        self._close = _kernel(self.config.close_kernel)
        self._height: tuple[np.ndarray, float] | None = None  # see set_camera
        self._rays: tuple[np.ndarray, np.ndarray] | None = None  # see set_camera
        self.reset()

    def set_camera(self, camera) -> None:
        """The stream's calibration (a ``CameraInfo``, or None): with it, pixels on the
        floor are not foreground (module docstring). A pixel's height above the floor is
        ``ray_z * depth_m + camera_z``, with ``ray_z`` the world z of its ray per metre of
        depth, computed here once per camera (and its floor position from the rays' x, y)."""
        if camera is None:
            self._height = self._rays = None
            return
        T = np.asarray(camera.T_world_camera, np.float64)
        v, u = np.mgrid[0 : int(camera.height), 0 : int(camera.width)].astype(np.float64)
        rays = np.stack([(u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy, np.ones_like(u)])
        world = np.tensordot(T[:3, :3], rays, axes=1) * 1e-3  # (3, H, W) per mm of depth
        self._height = (world[2].astype(np.float32), float(T[2, 3]))
        self._rays = (world[:2].astype(np.float32), T[:2, 3].astype(np.float32))

    def reset(self, background: Frame | None = None) -> None:
        """Start a new recording, seeded from ``background`` (rgb, depth mm) if given."""
        self.frames_seen = 0
        self.mog: cv2.BackgroundSubtractorMOG2 | None = None
        self.bg_depth: np.ndarray | None = None
        self._warmup: list[Frame] = []
        if background is not None:
            self._seed(background)

    def _seed(self, background: Frame) -> None:
        c = self.config
        self.mog = cv2.createBackgroundSubtractorMOG2(
            history=c.history, varThreshold=c.var_threshold, detectShadows=True
        )
        rgb, depth = background
        bgr = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
        self.mog.apply(bgr, learningRate=1.0)
        for _ in range(c.seed_repeats - 1):
            self.mog.apply(bgr, learningRate=-1)
        if c.use_depth and depth is not None:
            self.bg_depth = depth.astype(np.float32)
            # per-pixel depth band of "the background", fixed once seeded
            tol = np.maximum(c.depth_diff_mm, c.depth_diff_rel * self.bg_depth)
            self._bg_valid = self.bg_depth > 0
            self._near = self.bg_depth - tol  # nearer than this: in front of the background
            self._far = self.bg_depth + tol
        self.rate = 0.0 if c.learning_rate is None else c.learning_rate

    def foreground(self, rgb: np.ndarray, depth: np.ndarray | None) -> np.ndarray:
        """The cleaned foreground mask (H, W) bool of one frame.

        Without a seeded background, the first ``warmup_frames`` frames are only
        collected (empty masks); their per-pixel median then seeds the model, which is
        robust to experts moving during the warm-up.
        """
        return self._foreground(rgb, depth)[0]

    def _foreground(
        self, rgb: np.ndarray, depth: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """The foreground mask and the pixels in front of the background (None without
        a background depth): both from one comparison of the frame's depth with the band."""
        c = self.config
        self.frames_seen += 1
        if self.mog is None:
            self._warmup.append((rgb, depth if depth is not None else np.zeros(rgb.shape[:2])))
            if len(self._warmup) < max(c.warmup_frames, 1):
                return np.zeros(rgb.shape[:2], bool), None
            self._seed(median_background(self._warmup))
            self._warmup = []
            if c.warmup_frames > 0:
                return np.zeros(rgb.shape[:2], bool), None
        fg = self.mog.apply(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), learningRate=self.rate)
        mask = fg > 200  # 255 = foreground, 127 = shadow
        front = None
        if self.bg_depth is not None and depth is not None:
            d = depth.astype(np.float32)
            valid, nearer = d > 0, d < self._near
            both = valid & self._bg_valid
            differs = both & (nearer | (d > self._far))
            same = both & ~differs
            mask = (mask & ~same) | differs
            front = valid & (~self._bg_valid | nearer)
            if self._height is not None:
                ray_z, cam_z = self._height
                if ray_z.shape == d.shape:
                    floor = valid & (ray_z * d + cam_z < self.config.floor_height)
                    mask &= ~(floor | (both & ~nearer))  # floor, or not in front: no robot
                    front &= ~floor
            reach = self.config.colour_reach
            if reach:  # colour-only pixels (no depth) near depth-backed foreground only
                near = cv2.dilate((mask & front).astype(np.uint8), _kernel(2 * reach + 1))
                mask &= valid | near.astype(bool)
        m = mask.astype(np.uint8)
        if self._open is not None:
            m = cv2.morphologyEx(m, cv2.MORPH_OPEN, self._open)
        if self._close is not None:
            m = cv2.morphologyEx(m, cv2.MORPH_CLOSE, self._close)
        return m.astype(bool), front

    def detect(self, rgb: np.ndarray, depth: np.ndarray) -> list[Detection]:
        mask, front = self._foreground(rgb, depth)
        if not mask.any():
            return []
        dets: list[Detection] = []
        for group in self._groups(mask, depth):
            layers = [group] if front is None else self._split_by_depth(group, front, depth)
            for layer in layers:
                for g in self._groups(layer, depth) if len(layers) > 1 else [layer]:
                    det = self._box(g)
                    if det is not None:
                        dets.append(det)
        return sorted(_absorb(dets, self.config.absorb), key=lambda d: (d.x1, d.y1))

    def _groups(self, mask: np.ndarray, depth: np.ndarray | None = None) -> list[np.ndarray]:
        """Connected components, with parts stacked above one another joined into one
        group (a robot seen through the gaps between its plates falls apart otherwise):
        two boxes join when they overlap horizontally by ``group_x_overlap`` of the
        narrower one and the vertical gap is at most ``group_y_gap`` of the larger side of
        either box. Then, with the calibration and ``depth``, each floating group (its
        lowest point above ``float_height``) joins the group beneath it (the same
        horizontal overlap, its bottom lower in the image) whose floor position is nearest
        its own, if within ``group_reach``."""
        c = self.config
        n, labels, stats, _ = cv2.connectedComponentsWithStats(
            mask.astype(np.uint8), connectivity=8
        )
        groups = [
            ([i], np.array([x, y, x + w, y + h], float))
            for i, (x, y, w, h, area) in enumerate(stats[1:].tolist(), start=1)
            if area >= c.min_part_area
        ]
        _join(groups, lambda a, b: _stacked(a[1], b[1], c.group_x_overlap, c.group_y_gap))
        if len(groups) > 1 and self._rays is not None and depth is not None:
            self._join_floating(groups, labels, n, depth)
        return [labels == ids[0] if len(ids) == 1 else np.isin(labels, ids) for ids, _ in groups]

    def _join_floating(
        self, groups: list[tuple[list[int], np.ndarray]], labels: np.ndarray, n: int, depth
    ) -> None:
        """Join each floating group into the group beneath it (see :meth:`_groups`)."""
        c = self.config
        (ray_xy, cam_xy), (ray_z, cam_z) = self._rays, self._height
        d = depth.astype(np.float32)
        if ray_z.shape != d.shape:
            return
        sel = (labels > 0) & (d > 0)
        lab, dd = labels[sel], d[sel]
        count = np.bincount(lab, minlength=n).astype(np.float64)
        xy = [np.bincount(lab, ray_xy[k][sel] * dd, minlength=n) for k in (0, 1)]
        low = np.full(n, np.inf)
        np.minimum.at(low, lab, ray_z[sel] * dd + cam_z)
        stats = []  # per group: floor position (x, y) and lowest point, or None without depth
        for ids, _ in groups:
            k = count[ids].sum()
            pos = np.array([x[ids].sum() for x in xy]) / k + cam_xy if k else None
            stats.append((pos, low[ids].min()))
        order = sorted(range(len(groups)), key=lambda g: -groups[g][1][1])  # lowest top first
        parent = list(range(len(groups)))
        for g in order:
            pos, lowest = stats[g]
            if pos is None or lowest <= c.float_height:
                continue
            box, best, best_dist = groups[g][1], None, c.group_reach
            for h in range(len(groups)):
                other, (opos, _) = groups[h][1], stats[h]
                if h == g or opos is None or other[3] <= box[3]:
                    continue
                overlap = min(box[2], other[2]) - max(box[0], other[0])
                if overlap < c.group_x_overlap * min(box[2] - box[0], other[2] - other[0]):
                    continue
                dist = float(np.hypot(*(pos - opos)))
                if dist <= best_dist:
                    best, best_dist = h, dist
            if best is not None:
                parent[g] = best
        roots = {}
        for g in range(len(groups)):
            r, seen = g, set()
            while parent[r] != r and r not in seen:
                seen.add(r)
                r = parent[r]
            roots.setdefault(r, []).append(g)
        joined = []
        for members in roots.values():
            ids = [i for m in members for i in groups[m][0]]
            boxes = np.array([groups[m][1] for m in members])
            joined.append((ids, np.r_[boxes[:, :2].min(0), boxes[:, 2:].max(0)]))
        groups[:] = joined

    def _box(self, pixels: np.ndarray) -> Detection | None:
        """The detection around a group's pixels, or None if too small or too sparse."""
        area = int(np.count_nonzero(pixels))
        if area < self.config.min_area:
            return None
        x1, y1, x2, y2 = _extent(pixels)
        score = area / float((x2 - x1) * (y2 - y1))
        return Detection(x1, y1, x2, y2, score) if score >= self.config.min_score else None

    def _split_by_depth(
        self, group: np.ndarray, front: np.ndarray, depth: np.ndarray
    ) -> list[np.ndarray]:
        """Split a group's pixels into a near and a far layer when their depths form two
        clusters at least ``split_depth_mm`` apart (one expert passing behind another);
        otherwise keep it whole. Only pixels in front of the background take part."""
        c = self.config
        sel = group & front
        d = depth[sel].astype(np.float32)
        cut = _depth_cut(d, c.split_depth_mm, c.min_area) if len(d) >= 2 * c.min_area else None
        if cut is None:
            return [group]
        # pixels without a usable depth (edges, dropouts) join the nearer layer in the image
        x1, y1, x2, y2 = _extent(group)
        roi = (slice(y1, y2), slice(x1, x2))
        near = sel[roi] & (depth[roi] <= cut)
        far = sel[roi] & (depth[roi] > cut)
        dist_near = cv2.distanceTransform((~near).astype(np.uint8), cv2.DIST_L2, 3)
        dist_far = cv2.distanceTransform((~far).astype(np.uint8), cv2.DIST_L2, 3)
        layers = []
        for part in (dist_near <= dist_far, dist_far < dist_near):
            layer = np.zeros_like(group)
            layer[roi] = group[roi] & part
            layers.append(layer)
        return layers


def _extent(pixels: np.ndarray) -> tuple[int, int, int, int]:
    """``(x1, y1, x2, y2)`` (exclusive ends) of the True pixels of a non-empty mask."""
    rows = np.flatnonzero(pixels.any(axis=1))
    cols = np.flatnonzero(pixels.any(axis=0))
    return int(cols[0]), int(rows[0]), int(cols[-1]) + 1, int(rows[-1]) + 1


def _absorb(dets: list[Detection], fraction: float) -> list[Detection]:
    """Fold each detection that lies mostly (``fraction`` of its area) inside a larger one
    into it: a fragment of an expert that depth layering cut off, not another expert."""
    dets = sorted(dets, key=lambda d: -d.area)
    out: list[Detection] = []
    for d in dets:
        for k, big in enumerate(out):
            ix = min(d.x2, big.x2) - max(d.x1, big.x1)
            iy = min(d.y2, big.y2) - max(d.y1, big.y1)
            if ix > 0 and iy > 0 and ix * iy >= fraction * d.area:
                out[k] = Detection(
                    min(d.x1, big.x1),
                    min(d.y1, big.y1),
                    max(d.x2, big.x2),
                    max(d.y2, big.y2),
                    big.score,
                )
                break
        else:
            out.append(d)
    return out


def _join(groups: list[tuple[list[int], np.ndarray]], joins) -> None:
    """Merge pairs of ``(ids, box)`` groups in place while ``joins(a, b)`` holds for one."""
    merged = True
    while merged:
        merged = False
        for a in range(len(groups)):
            for b in range(a + 1, len(groups)):
                if joins(groups[a], groups[b]):
                    ia, ba = groups[a]
                    ib, bb = groups.pop(b)
                    box = np.r_[np.minimum(ba[:2], bb[:2]), np.maximum(ba[2:], bb[2:])]
                    groups[a] = (ia + ib, box)
                    merged = True
                    break
            if merged:
                break


def _stacked(a: np.ndarray, b: np.ndarray, min_overlap: float, max_gap: float) -> bool:
    overlap = min(a[2], b[2]) - max(a[0], b[0])
    gap = max(a[1], b[1]) - min(a[3], b[3])  # negative when they overlap vertically
    narrow = min(a[2] - a[0], b[2] - b[0])
    size = max(a[2] - a[0], b[2] - b[0], a[3] - a[1], b[3] - b[1])
    return overlap >= min_overlap * narrow and gap <= max_gap * size


def _depth_cut(d: np.ndarray, min_gap: float, min_count: int) -> float | None:
    """A depth threshold separating two clusters of ``d`` (Otsu on depth), or None
    when the cluster means are closer than ``min_gap`` or a cluster is tiny."""
    lo, hi = float(d.min()), float(d.max())
    if hi - lo < min_gap:
        return None
    hist, edges = np.histogram(d, bins=64, range=(lo, hi))
    p = hist.astype(np.float64)
    centres = (edges[:-1] + edges[1:]) / 2
    w0 = np.cumsum(p)
    w1 = w0[-1] - w0
    m0 = np.cumsum(p * centres) / np.maximum(w0, 1)
    m1 = ((p * centres).sum() - np.cumsum(p * centres)) / np.maximum(w1, 1)
    between = w0 * w1 * (m0 - m1) ** 2
    k = int(np.argmax(between[:-1]))
    if w0[k] < min_count or w1[k] < min_count or m1[k] - m0[k] < min_gap:
        return None
    return float(edges[k + 1])
