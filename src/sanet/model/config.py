"""ModelConfig: every size and switch of the SA-Net network, validated up front.

The config is saved beside every checkpoint (see ``sanet.model.io``), so a model can be
rebuilt from its ``config.json`` alone. Feature-map sizes are computed here from the
input sizes with the usual conv/pool arithmetic, so a frame or crop that is too small
for the pooling pyramid fails at config time with a message naming the layer, instead
of deep inside ``forward``.

Reading of the paper (Section 3) where it is ambiguous:

* Coordinate stream. "Five convs, 32 filters 3x9, stride 3x3" plus three pools with
  strides 3, 3, 2 would shrink a 640x480 frame to nothing, so the convs use stride 1 and
  'same' padding and the downsampling happens in the pools (4x4/s3, 2x2/s3, 2x2/s2 after
  conv 1, 3 and 5), as in the later public port by the paper's lab. The 3x9 kernel is
  read as 3 rows by 9 columns (H x W).
* Crops. "150x100" is read as W x H, i.e. ``crop_size = (100, 150)`` as (H, W).
* Crop convs (TD-Conv and ConvLSTM, 3x3 stride 2) use padding 1, so each halves the map
  (rounding up); the TD max-pool (4x4/s3) uses no padding.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any, ClassVar

from sanet import heads as aux
from sanet.robots import default_ground_robot
from sanet.settings import from_dict

KEYPOINT_STEMS = ("half", "full")  # PlusConfig.keypoint_stem, see sanet.model.keypoint
YAW_INPUTS = ("crops", "shape", "both")  # PlusConfig.yaw_from


def conv_out(n: int, kernel: int, stride: int = 1, padding: int = 0) -> int:
    """Output length of a conv or pool along one axis (PyTorch floor arithmetic)."""
    return (n + 2 * padding - kernel) // stride + 1


def _drop_fixed(d: dict[str, Any], fixed: dict[str, Any]) -> dict[str, Any]:
    """A stored config without the settings ``fixed`` holds at the value now built in; one
    that set another value is a model this version of sanet does not build."""
    d = dict(d)
    for key, value in fixed.items():
        if key in d and d.pop(key) != value:
            raise ValueError(
                f"PlusConfig.{key}: a model built with another value than {value!r} is not "
                "one this version of sanet builds"
            )
    return d


@dataclass
class PlusConfig:
    """What the ``sanet+`` recogniser adds to the paper's streams; each part can be switched
    off, so its contribution is measured by ablation. Why each part is there:
    ``docs/design/sanet_plus.md`` and, for the arm's heads, ``docs/design/keypoint.md``.

    Attributes:
        world_coords: per-pixel world coordinates (grid units; back-projected from depth
            through the calibration) as input channels of the frame and the crops.
        foreground: the foreground channel (depth or colour differs from the background).
        motion: the differences of consecutive crops (RGB-D) as channels of the crops.
        box_geometry: the per-frame box geometry (back-projected central foreground point,
            floor contact, their displacements between frames) through an MLP to every head.
        position_head: regress the expert's continuous position (grid units) from the
            geometry and coordinate features; a soft one-hot of it per axis feeds the
            coordinate heads. Needs ``box_geometry``.
        stream_dropout: in training, the share of samples, in [0, 1), whose image-state
            features (the coordinate and orientation streams) are zeroed before fusion, so
            that every head also learns to work from the calibrated evidence alone (the image
            streams otherwise memorise the training views and overrule the geometry on new
            episodes).
        yaw_head: regress the expert's continuous yaw in every crop (planar tasks; other
            tasks' orientation is not a yaw, and the switch does nothing there). The crop
            features give the yaw relative to the camera's line of sight to the expert (what
            a crop shows: the same look means the same relative yaw from any vantage point),
            the calibrated bearing of that line turns it into a world heading, a
            ``(cos, sin)`` vector whose length is the model's confidence; its dot product with
            each class heading is added to the theta logits, and the rotation between
            consecutive crops (their cross and dot products) to the action's activity
            evidence. Trained on every crop's labelled yaw (squared error of the vector).
            Needs ``box_geometry``. On by default, reading the shape moments (``yaw_from``);
            why: ``docs/design/sanet_plus.md``. A checkpoint config without the key reads
            back with it off.
        yaw_from: what the yaw head reads: ``"crops"`` (the orientation stream's per-crop
            features), ``"shape"`` (the expert's back-projected pixels' height-band moments,
            :func:`~sanet.model.geometry.shape_moments`: where its parts sit about its
            centre, along and across the line of sight; the default) or ``"both"``. A
            checkpoint config without the key reads back with ``"crops"``.
        shape_bands: height bands of the shape moments (>= 1).
        shape_height: metres from the floor the shape moments' bands span (> 0): a robot's
            height plus 10 %, rounded up to 10 cm (:meth:`shape_height_for`; training sets it
            from the data set's robot, the default from the default ground robot's,
            :func:`~sanet.robots.default_ground_robot`).
        keypoint_head: find the labelled point in every crop with a learnt spatial
            soft-argmax over the expert's pixels, read in the crop's world coordinates
            (:mod:`sanet.model.keypoint`); its point at ``t`` replaces the central foreground
            point as the position head's base, its motion from ``t-1`` to ``t`` is direct
            evidence of the action, and the direction to it from a second learnt point (the
            pointing, trained on the labelled class's axis) is direct evidence of theta and
            the direction of a learnt reach added to the base. For cartesian tasks only (an
            arm's tool centre point is at the end of the arm, far from its median pixel); a
            planar robot's centre is what the central point, pushed by the surface offset,
            already finds (to 3 cm), and the switch does nothing there. Needs
            ``box_geometry``. A checkpoint config without the key reads back with it off.
        keypoint_stem: the keypoint head's first layers (:class:`~sanet.model.keypoint.
            KeypointHead`): ``"half"`` (the default) halves the crop in its first conv,
            ``"full"`` convolves the crop at its own size first, at three times the cost
            (``docs/design/keypoint.md``). A checkpoint config without the key reads back
            with ``"full"``.
        keypoint_film: modulate the keypoint head's last hidden features per channel by the
            orientation stream's features (FiLM), so that which end of the expert its heat
            maps follow can depend on the whole sample, not on the ~6 cm its layers see
            (without it, an arm's gripper pointing up is read at its bottom, 10 cm below
            the tool centre point, on training samples too). The features are read
            detached: the keypoint's loss trains the modulation, not the orientation
            stream. On by default (``docs/design/keypoint.md``). A checkpoint config
            without the key reads back with it off.
        moving_head: for tasks without a stop action (the arm), an output ``moving`` (two
            classes, still and moving between ``t-1`` and ``t`` at the action labels' speed
            threshold) read from the motion cues that feed the action head; the sequence
            decoder keeps the previous action on a still frame and takes its action
            evidence as none (such a frame's label is the last motion's, which its three
            crops cannot show). It reads the cues detached: a read-out for the decoder
            trains nothing it reads. On by default (``docs/design/keypoint.md``). Needs
            ``box_geometry``. A checkpoint config without the key reads back with it off.
        prev_action: an output ``prev_action``: the action of frame ``t-1`` (the motion
            ``t-2 -> t-1``, the middle of the sample's three crops), read from the same fused
            features and motion cues as the action. The label of frame ``t-1`` is the motion
            into it; the sample of ``t-1`` sees that motion at the end of its crops, the sample
            of ``t`` sees it between a crop before and a crop after, so an action that has just
            begun or ended is told from the frames on both sides. The sequence decoder adds
            it to the evidence of frame ``t-1`` (offline, and live with a lag). Trained where the
            cache has the same track's sample at ``t-1``. Needs ``box_geometry`` and three
            crops. For tasks with a stop action only: a task without one (the arm) labels a
            still frame with the last motion's action, which no crop shows, and the switch
            does nothing there. On by default (``docs/design/sanet_plus.md``). A checkpoint
            config without the key reads back with it off.
        cell_likelihood: add to each coordinate head's logits the log-probability that the
            regressed position (detached: the regression is trained by its own loss only),
            with a Gaussian error of ``cell_sigma`` cells, lies in each cell, so that the
            position decides the cell unless it is near a boundary, where the head's learnt
            evidence can tip it. For planar tasks only (an arm's regressed position is a
            worse cell than its heads, ``docs/design/sanet_plus.md``); the switch does
            nothing elsewhere. Needs ``position_head``. A checkpoint config without the key
            reads back with it off.
        cell_sigma: the position's error (cells, > 0) that ``cell_likelihood`` assumes.
        frame_pool: the coordinate stream sees the frame's input channels average-pooled by
            this integer factor (>= 1; 1: at the frame's size, as the paper's network does).
            The size presets set it so that the stream sees about 30 x 40
            (``sanet.training.config.preset_frame_pool``; why:
            ``docs/design/sanet_plus.md``); a checkpoint config without the key reads back
            with 1.
        geo_dim: width of the geometry features (>= 1).
        rbf_sigma: width (cells, > 0) of the soft one-hot of the regressed position.
        aux_heads: registered auxiliary heads (:mod:`sanet.heads`) beyond ``moving`` and
            ``prev_action`` for the model to build, by name; each reads the motion cues.
            Needs ``box_geometry``.
        pose_sigma: a head that predicts the standard deviation of the regressed position
            (per axis) and heading (the ``pose_logstd`` output), trained by their likelihood
            (Gaussian for the position, von Mises for the heading) on features it does not
            train, so the other outputs are the same with it or without it. Needs
            ``position_head``. A checkpoint config without the key reads back with it off.
        max_depth: metres the depth channel's 1.0 stands for (the samples' ``max_depth``).
    """

    # version 0 -> 1: a key a stored config lacks takes the value that rebuilds the model
    # it was written for (the part off, the full stem, the unpooled frame, the crops' yaw);
    # 1 -> 2: settings that are no longer knobs go, where they have the value now built in
    MIGRATIONS: ClassVar[tuple] = (
        lambda d: {
            "yaw_head": False,
            "keypoint_head": False,
            "cell_likelihood": False,
            "frame_pool": 1,
            "keypoint_stem": "full",
            "keypoint_film": False,
            "moving_head": False,
            "prev_action": False,
            "yaw_from": "crops",
            "pose_sigma": False,
            **d,
        },
        lambda d: _drop_fixed(d, {"coordconv": False, "position_weight": 1.0, "yaw_weight": 1.0}),
    )

    world_coords: bool = True
    foreground: bool = True
    motion: bool = True
    box_geometry: bool = True
    position_head: bool = True
    yaw_head: bool = True
    yaw_from: str = "shape"
    shape_bands: int = 12
    shape_height: float = field(
        default_factory=lambda: PlusConfig.shape_height_for(default_ground_robot().height)
    )
    keypoint_head: bool = True
    keypoint_stem: str = "half"
    keypoint_film: bool = True
    moving_head: bool = True
    prev_action: bool = True
    cell_likelihood: bool = True
    stream_dropout: float = 0.5
    geo_dim: int = 64
    rbf_sigma: float = 0.3
    cell_sigma: float = 0.1
    frame_pool: int = 1
    aux_heads: tuple[str, ...] = ()
    pose_sigma: bool = True
    max_depth: float = 8.0

    @staticmethod
    def shape_height_for(robot_height: float) -> float:
        """The span of the shape bands for a robot ``robot_height`` metres tall."""
        return math.ceil(round(robot_height * 1.1 * 10, 6)) / 10

    def __post_init__(self) -> None:
        for name in (
            "world_coords",
            "foreground",
            "motion",
            "box_geometry",
            "position_head",
            "yaw_head",
            "keypoint_head",
            "keypoint_film",
            "moving_head",
            "prev_action",
            "cell_likelihood",
        ):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"plus.{name} must be a bool, got {getattr(self, name)!r}")
        if self.position_head and not self.box_geometry:
            raise ValueError("plus.position_head needs plus.box_geometry")
        if self.yaw_head and not self.box_geometry:
            raise ValueError("plus.yaw_head needs plus.box_geometry")
        if self.keypoint_head and not self.box_geometry:
            raise ValueError("plus.keypoint_head needs plus.box_geometry")
        if self.prev_action and not self.box_geometry:
            raise ValueError("plus.prev_action needs plus.box_geometry")
        if self.moving_head and not self.box_geometry:
            raise ValueError("plus.moving_head needs plus.box_geometry")
        if self.aux_heads and not self.box_geometry:
            raise ValueError("plus.aux_heads needs plus.box_geometry")
        for name in self.aux_heads:
            if aux.get(name).build is None:
                raise ValueError(f"plus.aux_heads: {name!r} is built by its own switch")
        if self.keypoint_stem not in KEYPOINT_STEMS:
            raise ValueError(
                f"plus.keypoint_stem must be one of {KEYPOINT_STEMS}, got {self.keypoint_stem!r}"
            )
        if self.yaw_from not in YAW_INPUTS:
            raise ValueError(f"plus.yaw_from must be one of {YAW_INPUTS}, got {self.yaw_from!r}")
        if self.shape_bands < 1 or self.shape_height <= 0:
            raise ValueError(
                f"plus.shape_bands must be >= 1 and plus.shape_height > 0 m, got "
                f"{self.shape_bands} and {self.shape_height}"
            )
        if self.cell_likelihood and not self.position_head:
            raise ValueError("plus.cell_likelihood needs plus.position_head")
        if not 0 <= self.stream_dropout < 1:
            raise ValueError(f"plus.stream_dropout must be in [0, 1), got {self.stream_dropout}")
        if self.geo_dim < 1 or self.rbf_sigma <= 0 or self.cell_sigma <= 0:
            raise ValueError("plus.geo_dim >= 1, rbf_sigma > 0 and cell_sigma > 0 needed")
        if self.max_depth <= 0:
            raise ValueError(f"plus.max_depth must be positive, got {self.max_depth}")
        if not isinstance(self.frame_pool, int) or isinstance(self.frame_pool, bool):
            raise ValueError(f"plus.frame_pool must be an integer, got {self.frame_pool!r}")
        if self.frame_pool < 1:
            raise ValueError(f"plus.frame_pool must be >= 1, got {self.frame_pool}")


ARCHS = ("paper", "sanet+")


@dataclass
class ModelConfig:
    """Sizes and ablation switches of SA-Net.

    Attributes:
        frame_size: (H, W) of the full frame fed to the coordinate stream.
        crop_size: (H, W) of each detected-expert crop fed to the orientation and action
            streams (the paper's 150x100 read as W x H).
        in_chans: channels of every input tensor as the data pipeline delivers it: 4 for
            RGB-D (depth last), 3 for RGB.
        seq_len: number of crops per sample (t-2, t-1, t).
        filters: conv filters in every stream (32 in the paper).
        coord_kernel: (kh, kw) of the five coordinate convs (3x9 in the paper).
        coord_pools: (kernel, stride) of the square max-pools after conv 1, 3 and 5.
        crop_kernel: kernel of the TD-Convs and ConvLSTMs (3 in the paper).
        crop_stride: stride of the TD-Convs and ConvLSTM input convs (2 in the paper).
        crop_pool: (kernel, stride) of the TD max-pool in the shared crop encoder.
        fc_dim: width of every fully connected layer.
        dropout: dropout probability after every hidden FC layer.
        batch_norm: batch normalisation after every conv of the coordinate stream and the
            crop encoder. Not in the paper; it makes training converge in a few CPU epochs
            instead of stalling on the majority classes (``docs/design/training.md``).
        depth_mask: append a depth-validity channel (1 where depth > 0) to every input,
            so the net can tell "no reading" (depth 0) from "very near".
        use_relative: ablation switch; False removes the relative-distance heads
            (dX, dY[, dZ]) and their logits are no longer fed to the coordinate FC.
        use_temporal: ablation switch; False keeps only the crop at time t, so the
            orientation and action streams see a sequence of length 1.
        use_depth: ablation switch; False drops the depth channel from every input
            (the model slices it off, the data pipeline is unchanged).
        use_detection: ablation switch for the data pipeline only; False means the
            "crops" are resized full frames instead of detected boxes. The network is
            the same either way.
        plus: ``None`` for the paper's network; a :class:`PlusConfig` for ``sanet+``, the
            same streams with the calibrated inputs (see :mod:`sanet.model.sanet_plus`).
    """

    frame_size: tuple[int, int] = (240, 320)
    crop_size: tuple[int, int] = (100, 150)
    in_chans: int = 4
    seq_len: int = 3
    filters: int = 32
    coord_kernel: tuple[int, int] = (3, 9)
    coord_pools: tuple[tuple[int, int], ...] = ((4, 3), (2, 3), (2, 2))
    crop_kernel: int = 3
    crop_stride: int = 2
    crop_pool: tuple[int, int] = (4, 3)
    fc_dim: int = 256
    dropout: float = 0.25
    batch_norm: bool = True
    depth_mask: bool = True
    use_relative: bool = True
    use_temporal: bool = True
    use_depth: bool = True
    use_detection: bool = True
    plus: PlusConfig | None = None

    def __post_init__(self) -> None:
        if isinstance(self.plus, dict):
            self.plus = PlusConfig(**self.plus)
        for name in ("frame_size", "crop_size", "coord_kernel", "crop_pool"):
            _check_pair(name, getattr(self, name))
        if len(self.coord_pools) != 3:
            raise ValueError(
                f"coord_pools must hold 3 (kernel, stride) pairs, got {self.coord_pools}"
            )
        for pool in self.coord_pools:
            _check_pair("coord_pools", pool)
        if any(k % 2 == 0 for k in self.coord_kernel):
            raise ValueError(
                f"coord_kernel must be odd for 'same' padding, got {self.coord_kernel}"
            )
        for name in ("seq_len", "filters", "crop_kernel", "crop_stride", "fc_dim"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        if self.crop_kernel % 2 == 0:
            raise ValueError(f"crop_kernel must be odd, got {self.crop_kernel}")
        if self.in_chans not in (3, 4):
            raise ValueError(f"in_chans must be 3 (RGB) or 4 (RGB-D), got {self.in_chans!r}")
        if self.use_depth and self.in_chans != 4:
            raise ValueError("use_depth=True needs in_chans=4 (RGB-D inputs, depth last)")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"dropout must be in [0, 1), got {self.dropout!r}")
        for name in (
            "batch_norm",
            "depth_mask",
            "use_relative",
            "use_temporal",
            "use_depth",
            "use_detection",
        ):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be a bool, got {getattr(self, name)!r}")
        self.feature_shapes()  # raises if any map collapses

    # -- derived sizes --------------------------------------------------------------
    @property
    def arch(self) -> str:
        return "paper" if self.plus is None else "sanet+"

    @property
    def net_in_chans(self) -> int:
        """Channels the first conv of each stream sees, after slicing and masking."""
        if not self.use_depth:
            return 3
        return self.in_chans + int(self.depth_mask)

    @property
    def time_steps(self) -> int:
        """Length of the crop sequence the orientation/action streams actually use."""
        return self.seq_len if self.use_temporal else 1

    @property
    def coordinate_frame_size(self) -> tuple[int, int]:
        """(H, W) the coordinate stream's convolutions see (``sanet+``: after ``frame_pool``)."""
        p = self.plus.frame_pool if self.plus is not None else 1
        h, w = self.frame_size
        return _checked("frame pool", h // p, w // p, self)

    def feature_shapes(self) -> dict[str, tuple[int, int, int]]:
        """(C, H, W) of the feature map at the end of each conv trunk.

        ``coordinate``: after the 3rd coordinate pool; ``crop_encoder``: after the shared
        TD max-pool; ``orientation``: after the orientation TD-Conv; ``action``: after the
        second ConvLSTM. Raises ValueError naming the layer where a size drops below 1.
        """
        c = self.filters
        h, w = self.coordinate_frame_size
        for i, (k, s) in enumerate(self.coord_pools):
            h, w = _checked(f"coordinate pool {i + 1}", conv_out(h, k, s), conv_out(w, k, s), self)
        coord = (c, h, w)

        k, s, p = self.crop_kernel, self.crop_stride, self.crop_kernel // 2
        h, w = self.crop_size
        for name in ("crop TD-Conv 1", "crop TD-Conv 2"):
            h, w = _checked(name, conv_out(h, k, s, p), conv_out(w, k, s, p), self)
        pk, ps = self.crop_pool
        h, w = _checked("crop TD max-pool", conv_out(h, pk, ps), conv_out(w, pk, ps), self)
        enc = (c, h, w)
        orient = (
            c,
            *_checked("orientation TD-Conv", conv_out(h, k, s, p), conv_out(w, k, s, p), self),
        )
        for name in ("ConvLSTM 1", "ConvLSTM 2"):
            h, w = _checked(name, conv_out(h, k, s, p), conv_out(w, k, s, p), self)
        return {
            "coordinate": coord,
            "crop_encoder": enc,
            "orientation": orient,
            "action": (c, h, w),
        }

    # -- (de)serialisation ----------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ModelConfig:
        """Rebuild from ``to_dict`` output (e.g. read back from JSON, lists for tuples),
        through the one typed reader (:func:`sanet.settings.from_dict`)."""
        return from_dict(cls, d)


def _check_pair(name: str, value: Any) -> None:
    ok = isinstance(value, tuple | list) and len(value) == 2
    if not ok or not all(isinstance(v, int) and not isinstance(v, bool) and v >= 1 for v in value):
        raise ValueError(f"{name} must be a pair of positive integers, got {value!r}")


def _checked(layer: str, h: int, w: int, cfg: ModelConfig) -> tuple[int, int]:
    if h < 1 or w < 1:
        raise ValueError(
            f"{layer} output would be {h}x{w}: frame_size {cfg.frame_size} / crop_size "
            f"{cfg.crop_size} is too small for the configured kernels and pools"
        )
    return h, w
