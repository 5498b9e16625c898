"""Calibrated geometry inside the network: world coordinates of every pixel, box geometry.

:class:`WorldCoordinates` back-projects each pixel of an input image (the resized frame or
a resized crop) through its effective intrinsics ``(fx, fy, cx, cy)`` and the camera pose
``(3, 4)``, using the image's own depth channel: three channels of world coordinates in
grid units (``(p - origin) / cell_size``; a 2D task's z stays in metres), 0 where there
is no depth. It is plain tensor arithmetic, so it exports to ONNX.

:class:`GeometryEncoder` turns the per-frame box geometry of :mod:`sanet.data.geometry`
(central foreground point, floor contact, validity, box size, camera position; metres)
into grid units, adds the displacements between consecutive frames (where both ends are
valid), and embeds them with an MLP.

:func:`soft_one_hot` is the per-axis encoding of a continuous position the coordinate
heads read: ``exp(-(p - c_i)^2 / (2 sigma^2))`` over the cell centres ``c_i``.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from sanet.layout import GEOMETRY_FEATURES, NUM_GEOMETRY  # noqa: F401 (re-exported)
from sanet.tasks.spec import TaskSpec

# indices into the box-geometry features (sanet.layout.GEOMETRY_FEATURES)
POINT, RAW, FLOOR = slice(0, 3), slice(3, 6), slice(6, 8)
P_VALID, F_VALID, CAMERA, FLOW = 8, 9, slice(17, 20), slice(20, 23)


class GridFrame(nn.Module):
    """World metres <-> grid units of a task (buffers, so they travel with the model)."""

    def __init__(self, task: TaskSpec) -> None:
        super().__init__()
        origin, scale = torch.zeros(3), torch.ones(3)
        origin[: task.ndim] = torch.tensor(task.origin)
        scale[: task.ndim] = torch.tensor(task.cell_size)
        self.register_buffer("origin", origin, persistent=False)
        self.register_buffer("scale", scale, persistent=False)

    def forward(self, p: Tensor) -> Tensor:
        """``(..., 3)`` metres -> grid units."""
        return (p - self.origin) / self.scale


class WorldCoordinates(nn.Module):
    """``(B, ..., H, W)`` depth (fraction of ``max_depth``) -> ``(B, ..., 3, H, W)`` grid coords."""

    def __init__(self, task: TaskSpec, max_depth: float) -> None:
        super().__init__()
        self.grid = GridFrame(task)
        self.max_depth = max_depth

    def forward(self, depth: Tensor, K: Tensor, pose: Tensor) -> Tensor:
        """depth ``(B, T, H, W)`` or ``(B, H, W)``; K ``(B, 4)``; pose ``(B, 3, 4)``.

        A pixel ``(u, v)`` at depth ``d`` is at ``R (d ((u - cx) / fx, (v - cy) / fy, 1)) + t``
        in the world, i.e. ``d * ray(u, v) + t``, and in grid units
        ``d * ray / scale + (t - origin) / scale``. The ray of a pixel is the sum of a
        column term and a row term, so only one multiply-add per pixel and axis runs at
        full resolution (the literal stack-einsum-permute form took 1.9 ms of the live
        model's 5.5 ms in ONNX Runtime).
        """
        squeeze = depth.ndim == 3
        if squeeze:
            depth = depth.unsqueeze(1)
        b, _, h, w = depth.shape
        d = depth.float() * self.max_depth  # (B, T, H, W) metres
        K = K.float()
        v = torch.arange(h, device=d.device, dtype=d.dtype).view(1, h, 1)
        u = torch.arange(w, device=d.device, dtype=d.dtype).view(1, 1, w)
        fx, fy, cx, cy = (K[:, i].view(b, 1, 1) for i in range(4))
        col, row = (u - cx) / fx, (v - cy) / fy  # (B, 1, W), (B, H, 1)
        R, t = pose[:, :, :3].float(), pose[:, :, 3].float()  # (B, 3, 3), (B, 3)
        scale, origin = self.grid.scale.view(1, 3, 1, 1), self.grid.origin.view(1, 3, 1, 1)
        R = R.view(b, 3, 3, 1, 1) / scale.unsqueeze(2)  # rows in grid units per metre
        ray = R[:, :, 0] * col.unsqueeze(1) + (R[:, :, 1] * row.unsqueeze(1) + R[:, :, 2])
        offset = (t.view(b, 3, 1, 1) - origin) / scale  # (B, 3, 1, 1)
        d = d.unsqueeze(2)  # (B, T, 1, H, W)
        grid = d * ray.unsqueeze(1) + offset.unsqueeze(1)  # (B, T, 3, H, W)
        out = grid * (d > 0)  # 0 where there is no reading
        return out[:, 0] if squeeze else out


class GeometryEncoder(nn.Module):
    """``(B, T, G)`` box geometry (metres) -> ``(B, geo_dim)`` features, motion evidence and
    the geometric position estimate.

    Features are scaled to order one: positions as fractions of the grid, displacements
    between frames in decimetres, their speeds, and *motion evidence* per direction class:
    for planar tasks ``g * cos(heading of the motion - class heading)`` per orientation,
    for cartesian tasks the signed component along each action's axis, both gated by the
    motion's size (``g = |d| / sqrt(|d|^2 + motion_scale^2)``) so that a still expert gives
    no evidence. At 3 Hz a patroller moves about 7 cm between frames, the central point's
    noise is about 3 cm, and a robot turning on the spot shifts it by 2-4 cm; the evidence
    over ``t-2 -> t`` (about 15 cm when driving) is strong.
    """

    MOTION_SCALE = 0.05  # metres: motions much smaller than this give little evidence

    def __init__(
        self, task: TaskSpec, num_features: int, seq_len: int, dim: int, change: int = 0
    ) -> None:
        super().__init__()
        self.grid = GridFrame(task)
        size = torch.ones(3)
        size[: task.ndim] = torch.tensor(task.grid_shape, dtype=torch.float32)
        self.register_buffer("size", size, persistent=False)
        self.planar = task.motion_model.heading
        if self.planar:  # one unit vector per heading class
            yaw = torch.tensor(task.orientation_yaws, dtype=torch.float32)
            dirs = torch.stack([torch.cos(yaw), torch.sin(yaw), torch.zeros_like(yaw)], 1)
        else:  # one unit vector per action "+x", "-y", ...
            dirs = signed_axes(task.actions)
        self.register_buffer("dirs", dirs, persistent=False)
        mask = torch.tensor([1.0, 1.0, 0.0 if self.planar else 1.0])  # a ground robot's z: noise
        self.register_buffer("axis_mask", mask, persistent=False)
        self.num_directions = len(dirs)
        pairs = seq_len * (seq_len - 1) // 2
        width = seq_len * 23 + pairs * (4 + self.num_directions) + change
        self.mlp = nn.Sequential(
            nn.Linear(width, 2 * dim),
            nn.ReLU(inplace=True),
            nn.Linear(2 * dim, dim),
            nn.ReLU(inplace=True),
        )
        self.num_features = dim

    def base_position(self, geo: Tensor, ndim: int) -> Tensor:
        """The geometric position estimate at the last frame, ``(B, ndim)`` grid units: the
        central foreground point, else the floor contact, else 0 (then the head must learn)."""
        last = geo[:, -1].float()
        point = self.grid(last[:, POINT])
        floor = self.grid(torch.cat([last[:, FLOOR], torch.zeros_like(last[:, :1])], -1))
        pv, fv = last[:, P_VALID : P_VALID + 1], last[:, F_VALID : F_VALID + 1]
        base = pv * point + (1 - pv) * fv * floor
        return base[:, :ndim]

    def bearings(self, geo: Tensor) -> Tensor:
        """``(B, T, 2)`` unit vectors from the camera to the expert in the world's x-y plane
        (to the central foreground point, else the floor contact), one per frame."""
        geo = geo.float()
        pv, fv = geo[..., P_VALID : P_VALID + 1], geo[..., F_VALID : F_VALID + 1]
        point = pv * geo[..., POINT][..., :2] + (1 - pv) * fv * geo[..., FLOOR]
        d = point - geo[..., CAMERA][..., :2]
        return d / torch.sqrt((d**2).sum(-1, keepdim=True) + 1e-6)

    def motion_evidence(self, geo: Tensor) -> Tensor:
        """``(B, n_directions)`` evidence of the motion from the first to the last frame."""
        return self._pairs(geo.float())[1][-1]

    def speeds(self, geo: Tensor) -> Tensor:
        """``(B, pairs)`` distance (dm) the central point moved between each pair of frames."""
        return torch.cat([f[:, -1:] for f in self._pairs(geo.float())[0]], dim=1)

    @staticmethod
    def flow(geo: Tensor) -> Tensor:
        """``(B, 3 (T-1))`` the foreground's optical flow from each crop to the next."""
        return geo[:, 1:, FLOW].float().flatten(1)

    def _pairs(self, geo: Tensor) -> tuple[list[Tensor], list[Tensor]]:
        """Per frame pair (i < j): [dx, dy, dz (dm), speed] and the direction evidence."""
        pv = geo[..., P_VALID]
        feats, evidence = [], []
        t_len = geo.shape[1]
        for i in range(t_len):
            for j in range(i + 1, t_len):
                both = (pv[:, i] * pv[:, j]).unsqueeze(1)
                d = (geo[:, j, POINT] - geo[:, i, POINT]) * both * self.axis_mask  # metres
                evidence.append(self.direction_evidence(d))
                feats.append(torch.cat([10 * d, 10 * d.norm(dim=1, keepdim=True)], 1))
        return feats, evidence

    def direction_evidence(self, d: Tensor) -> Tensor:
        """``(B, 3)`` displacement (metres) -> ``(B, n_directions)`` evidence per direction
        class (see :func:`direction_evidence`)."""
        return direction_evidence(d * self.axis_mask, self.dirs, self.MOTION_SCALE)

    def forward(self, geo: Tensor, change: Tensor | None = None) -> Tensor:
        """``change``: optional ``(B, k)`` appearance-change features (see
        :func:`appearance_change`)."""
        geo = geo.float()
        pv, fv = geo[..., P_VALID : P_VALID + 1], geo[..., F_VALID : F_VALID + 1]
        point = self.grid(geo[..., POINT]) / self.size * pv
        raw = self.grid(geo[..., RAW]) / self.size * pv
        floor3 = torch.cat([geo[..., FLOOR], torch.zeros_like(pv)], -1)
        floor = (self.grid(floor3) / self.size)[..., :2] * fv
        cam = self.grid(geo[..., CAMERA]) / self.size
        steps = torch.cat([point, raw, floor, geo[..., 8:17], cam, geo[..., FLOW]], -1)  # (B,T,23)
        feats, evidence = self._pairs(geo)
        parts = [steps.flatten(1), *feats, *evidence]
        if change is not None:
            parts.append(change.float())
        return self.mlp(torch.cat(parts, dim=1))


def signed_axes(names: tuple[str, ...]) -> Tensor:
    """``(n, 3)`` unit vectors of class names ending in a signed world axis (``"+x"``,
    ``"point-z"``, ...); zero rows for other names."""
    out = torch.zeros(len(names), 3)
    for k, name in enumerate(names):
        if len(name) >= 2 and name[-2] in "+-" and name[-1] in "xyz":
            out[k, "xyz".index(name[-1])] = 1.0 if name[-2] == "+" else -1.0
    return out


def direction_evidence(d: Tensor, dirs: Tensor, scale: float) -> Tensor:
    """``(B, 3)`` vector (metres) -> ``(B, n)``: its cosine to each class direction ``dirs``
    ``(n, 3)``, gated by its length (``g = |d| / sqrt(|d|^2 + scale^2)``), so that a vector
    much shorter than ``scale`` gives little evidence."""
    norm = d.norm(dim=1, keepdim=True)
    gate = norm / torch.sqrt(norm**2 + scale**2)
    unit = d / torch.sqrt(norm**2 + 1e-12)
    return gate * (unit @ dirs.T)


def appearance_change(crops: Tensor, max_depth: float) -> Tensor:
    """How much the expert's pixels change between consecutive crops: ``(B, 2 (T-1))``.

    Per frame pair: the mean absolute RGB change over the foreground of the later crop
    (x20: a still robot gives about 0.15, one turning on the spot 0.7, one driving 1.3 on
    the simulated patrol), and the mean absolute depth change (decimetres) where both
    crops have a reading. A turn on the spot moves no point of the track but changes the
    robot's look; a stop changes neither.
    """
    rgb, depth, fg = crops[:, :, :3].float(), crops[:, :, 3].float(), crops[:, :, 4].float()
    d_rgb = (rgb[:, 1:] - rgb[:, :-1]).abs().mean(2)  # (B, T-1, h, w)
    both = ((depth[:, 1:] > 0) & (depth[:, :-1] > 0)).float() * fg[:, 1:]
    d_depth = (depth[:, 1:] - depth[:, :-1]).abs() * max_depth * 10
    mask = fg[:, 1:]
    rgb_change = (d_rgb * mask).sum((2, 3)) / mask.sum((2, 3)).clamp_min(1.0)
    depth_change = (d_depth * both).sum((2, 3)) / both.sum((2, 3)).clamp_min(1.0)
    return torch.cat([20 * rgb_change, depth_change.clamp_max(10.0)], dim=1)


def shape_moments(
    world: Tensor, weight: Tensor, bearing: Tensor, scale: Tensor, bands: int, height: float
) -> Tensor:
    """The expert's 3D shape seen from the camera, per crop: ``(B, T, 3 bands)``.

    ``world`` ``(B, T, 3, h, w)`` are the crops' world coordinates (grid units; a planar
    task's z in metres), ``weight`` ``(B, T, h, w)`` the expert's pixels (foreground with a
    depth reading), ``bearing`` ``(B, T, 2)`` the unit line of sight to the expert in the x-y
    plane, ``scale`` ``(3,)`` the grid's metres per unit. The pixels are spread over
    ``bands`` height bands from the floor to ``height`` metres (triangular weights, so a
    pixel counts in the two nearest bands; one below the lowest band's centre or above the
    highest's counts in that band only); per band: its share of the pixels, and the mean
    x-y offset (decimetres) of its pixels from the mean of all of them, along the line of
    sight and across it (positive to the left). A TurtleBot is nearly round, but its Kinect
    sits toward the front between the middle and the top plate: that band's offset points
    to the robot's front, which a crop of 23 x 34 pixels hardly shows, while the
    back-projected pixels place it to a few centimetres (the near side's visibility adds
    the same offset along the line of sight whatever the heading). Plain tensor arithmetic,
    so it exports to ONNX.
    """
    b, t, _, h, w_ = world.shape
    w = weight.float().reshape(b * t, 1, h, w_)
    p = world.float().reshape(b * t, 3, h, w_) * scale.view(1, 3, 1, 1)  # metres (x, y); z
    # 2 x 2 pixels pooled (weighted; an odd last row or column dropped): a quarter of the
    # cost, the moments nearly the same (the crops are upsampled from smaller boxes)
    p, w = F.avg_pool2d(p * w, 2), F.avg_pool2d(w, 2)
    p = p / w.clamp_min(1e-6)
    w, p = w.flatten(1), p.flatten(2)  # (N, hw), (N, 3, hw)
    n = w.sum(1).clamp_min(1e-6)  # (N,)
    mean = (p[:, :2] * w.unsqueeze(1)).sum(2) / n.unsqueeze(1)  # (N, 2)
    z = (p[:, 2] / height * bands - 0.5).clamp(0.0, bands - 1.0)  # (N, hw) band coordinate
    centres = torch.arange(bands, device=z.device, dtype=z.dtype).view(1, bands, 1)
    member = (1 - (z.unsqueeze(1) - centres).abs()).clamp_min(0.0) * w.unsqueeze(1)  # (N,K,hw)
    nk = member.sum(2)  # (N, K)
    moment = torch.bmm(member, p[:, :2].transpose(1, 2))  # (N, K, 2)
    off = (moment - nk.unsqueeze(-1) * mean.unsqueeze(1)) / (nk.unsqueeze(-1) + 0.25)
    ray = bearing.float().reshape(b * t, 1, 2)
    along = (off * ray).sum(-1)  # (N, K) metres
    across = ray[..., 0] * off[..., 1] - ray[..., 1] * off[..., 0]
    out = torch.cat([nk / n.unsqueeze(1), 10 * along, 10 * across], dim=-1)
    return out.reshape(b, t, 3 * bands)


def to_world_heading(relative: Tensor, bearing: Tensor) -> Tensor:
    """``(..., 2)`` heading vectors relative to the line of sight -> the world's x-y frame:
    rotated by the line's bearing (unit vectors ``(..., 2)``), lengths kept."""
    c, s = bearing[..., 0], bearing[..., 1]
    x, y = relative[..., 0], relative[..., 1]
    return torch.stack([c * x - s * y, s * x + c * y], dim=-1)


def rotation_between(heading: Tensor) -> Tensor:
    """``(B, T, 2)`` heading vectors -> ``(B, 2 (T-1))``: for each consecutive pair the cross
    product (positive: counter-clockwise, a left turn) and the dot product."""
    a, b = heading[:, :-1], heading[:, 1:]
    cross = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    dot = (a * b).sum(-1)
    return torch.cat([cross, dot], dim=1)


def cell_log_likelihood(p: Tensor, n: int, sigma: float, floor: float = 1e-6) -> Tensor:
    """``(B,)`` continuous grid coordinate -> ``(B, n)`` log-probability that a Gaussian of
    width ``sigma`` (cells) about it falls in each cell (the first and the last cell extend
    to infinity; probabilities floored at ``floor``). Float32, whatever the input's dtype."""
    p = p.float().unsqueeze(1)
    edges = torch.arange(1, n, device=p.device, dtype=torch.float32)  # inner boundaries
    cdf = 0.5 * (1 + torch.erf((edges - p) / (sigma * math.sqrt(2.0))))  # (B, n - 1)
    zeros, ones = torch.zeros_like(p), torch.ones_like(p)
    cdf = torch.cat([zeros, cdf, ones], 1)  # (B, n + 1)
    return (cdf[:, 1:] - cdf[:, :-1]).clamp_min(floor).log()


def soft_one_hot(p: Tensor, n: int, sigma: float) -> Tensor:
    """``(B,)`` continuous grid coordinate -> ``(B, n)`` Gaussian bumps at the cell centres."""
    centres = torch.arange(n, device=p.device, dtype=p.dtype) + 0.5
    return torch.exp(-((p.unsqueeze(1) - centres) ** 2) / (2 * sigma**2))
